"""The LEAP hand through the hand spec: every task on it, its model source verified, the Shadow hand unchanged."""

import os
import shutil
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dexbench
from dexbench.env_settings import EnvSettings
from dexbench.hands import HANDS, get_hand
from dexbench.hands import leap as leap_module
from dexbench.tasks import rotate
from dexbench_assets.errors import ChecksumMismatchError, MissingSourceError
from dexbench_assets.hand_source import hand_folder

HAND_SOURCE = Path(os.environ.get("DEXBENCH_HAND_SOURCE", "")).expanduser()
needs_leap = pytest.mark.skipif(
    not (HAND_SOURCE / "leap_hand" / "right_hand.xml").is_file(),
    reason="the LEAP hand's model: set DEXBENCH_HAND_SOURCE to a copy of MuJoCo Menagerie (<repo>/../shared/hands)",
)
pytestmark = [pytest.mark.needs_meshes, needs_leap]
TASKS = ("DexRotate", "DexReorient")
OBJECTS = ("cube", "mug", "knife")


@pytest.fixture(autouse=True)
def _quiet_visuals():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="the leap hand's model folder lacks")
        yield


def test_hands_lists_shadow_and_leap():
    assert list(dexbench.HANDS) == list(HANDS) == ["shadow", "leap"]
    leap = get_hand("leap")
    assert leap.action_dim == 16 and len(leap.joints) == 16 and leap.palm_surface_z == get_hand("shadow").palm_surface_z


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("name", OBJECTS)
@pytest.mark.parametrize("hand", list(HANDS))
def test_every_task_makes_steps_and_batches_on_every_hand(task, name, hand):
    """check_env, 50 random steps without NaN, point clouds, and make_vec bit for bit against the single env."""
    spec = get_hand(hand)
    env = gym.make(f"{task}-{name}-v2", hand=hand, collision="convex_hull")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert obs["observation"].shape == (2 * len(spec.joints) + 13,) and env.action_space.shape == (spec.action_dim,)
    for _ in range(50):
        obs, reward, *_ = env.step(env.action_space.sample())
        assert np.isfinite(obs["observation"]).all() and np.isfinite(reward)
    clouds = dexbench.PointCloudObservation(gym.make(f"{task}-{name}-v2", hand=hand, collision="convex_hull"))
    cloud_obs, _ = clouds.reset(seed=1)
    assert np.isfinite(cloud_obs["point_cloud"]).all() and cloud_obs["point_cloud"].shape[0] > 0
    vec = gym.make_vec(
        f"{task}-{name}-v2", num_envs=2, vectorization_mode="vector_entry_point", hand=hand, collision="convex_hull"
    )
    single, _ = env.reset(seed=5)
    batched, _ = vec.reset(seed=[5, 6])
    rng = np.random.default_rng(0)
    for _ in range(10):
        np.testing.assert_array_equal(single["observation"], batched["observation"][0])
        actions = rng.uniform(-1, 1, (2, spec.action_dim)).astype(np.float32)
        single, *_ = env.step(actions[0])
        batched, *_ = vec.step(actions)
    np.testing.assert_array_equal(single["observation"], batched["observation"][0])
    for e in (env, clouds, vec):
        e.close()


def _trace(seed: int, steps: int) -> tuple[np.ndarray, int]:
    """The observations of a seeded random-action episode on the LEAP hand, and its scene's geom count."""
    env = gym.make("DexRotate-mug-v2", hand="leap", collision="convex_hull")
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs["observation"]]
    for _ in range(steps):
        out.append(env.step(env.action_space.sample())[0]["observation"])
    return np.stack(out), env.unwrapped.model.ngeom


def test_seeded_determinism_on_leap():
    np.testing.assert_array_equal(_trace(7, 20)[0], _trace(7, 20)[0])


def test_the_hands_mass_and_inertia_are_the_models():
    """Every LEAP body's mass and diagonal inertia in our scene are the ones right_hand.xml states."""
    env = gym.make("DexRotate-cube-v2", hand="leap", collision="convex_hull")
    model = env.unwrapped.model
    tree = ET.parse(HAND_SOURCE / "leap_hand" / "right_hand.xml")
    stated = {b.get("name"): b.find("inertial") for b in tree.iter("body") if b.find("inertial") is not None}
    assert len(stated) == 17  # the palm and 16 links
    for name, inertial in stated.items():
        body = model.body(name)
        assert body.mass[0] == pytest.approx(float(inertial.get("mass")), rel=1e-9), name
        diag = sorted(float(x) for x in inertial.get("diaginertia").split())
        assert sorted(body.inertia) == pytest.approx(diag, rel=1e-6), name
    assert sum(model.body(n).mass[0] for n in stated) == pytest.approx(0.746, abs=1e-3)


def _with_visual_meshes(tmp_path: Path) -> Path:
    """A copy of the hand's folder with small stand-in visual meshes (a tetrahedron each)."""
    folder = tmp_path / "menagerie"
    shutil.copytree(HAND_SOURCE / "leap_hand", folder / "leap_hand")
    tetra = "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    for file in leap_module.SOURCE.files:
        if file.optional:
            (folder / "leap_hand" / file.path).write_text(tetra)
    return folder


def test_visual_meshes_change_the_look_not_the_physics(tmp_path, monkeypatch):
    """With its visual meshes the hand has its visual geoms; without them it says so once; trajectories match."""
    from dexbench import scene, scene_cache

    def trajectory() -> tuple[np.ndarray, int]:
        return _trace(2, 15)

    def fresh(source: Path) -> None:
        monkeypatch.setenv("DEXBENCH_HAND_SOURCE", str(source))
        leap_module.model_folder.cache_clear()
        scene_cache.clear_cache()
        scene._SAID.discard("leap")

    fresh(HAND_SOURCE)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        bare, bare_geoms = trajectory()
        trajectory()
    assert len([w for w in said if "lacks its 8 visual meshes" in str(w.message)]) == 1
    fresh(_with_visual_meshes(tmp_path))
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        full, full_geoms = trajectory()
    assert not [w for w in said if "visual meshes" in str(w.message)]
    assert full_geoms == bare_geoms + 17  # the 17 visual geoms
    np.testing.assert_array_equal(full, bare)
    fresh(HAND_SOURCE)


def test_a_changed_or_missing_model_file_is_one_line(tmp_path, monkeypatch):
    folder = _with_visual_meshes(tmp_path)
    monkeypatch.setenv("DEXBENCH_HAND_SOURCE", str(folder))
    assert hand_folder(leap_module.SOURCE) == folder / "leap_hand"
    (folder / "leap_hand" / "assets" / "tip.obj").write_text("v 0 0 0\n")
    with pytest.raises(ChecksumMismatchError, match="tip.obj.*expected 7765ae25"):
        hand_folder(leap_module.SOURCE)
    (folder / "leap_hand" / "assets" / "tip.obj").unlink()
    with pytest.raises(MissingSourceError, match="hand file assets/tip.obj not found"):
        hand_folder(leap_module.SOURCE)
    monkeypatch.setenv("DEXBENCH_HAND_SOURCE", str(tmp_path / "nowhere"))
    with pytest.raises(MissingSourceError, match="no folder leap_hand/"):
        hand_folder(leap_module.SOURCE)


def test_results_and_settings_record_the_hand():
    from dexbench.eval import EvalSettings, evaluate
    from dexbench.eval.protocol import TRACKS, track_for

    leap = EnvSettings(collision="convex_hull", hand="leap")
    assert leap.to_json() == {"collision": "convex_hull", "hand": "leap"}
    assert EnvSettings(collision="convex_hull").to_json() == {"collision": "convex_hull"}  # Shadow: unchanged
    assert track_for(leap) == "full" and not TRACKS["hull"].admits(5, 100, leap)  # the tracks are the Shadow hand's
    (record,) = evaluate("zero", ["cube"], EvalSettings(episodes=1, max_steps=3, env=leap))
    assert record["env_id"] == "DexRotate-cube-v2" and len(record["runs"][0]["final_rotation_error"]) == 1


def test_the_clis_take_the_hand(tmp_path, capsys):
    """``dexbench eval --hand leap`` records the hand (unranked: the tracks are the Shadow hand's); ``dexbench
    train --hand leap`` resolves a LEAP recipe."""
    import json

    from dexbench.cli import main

    out = tmp_path / "r.json"
    argv = ["eval", "--policy", "zero", "--objects", "cube", "--collision", "convex_hull", "--hand", "leap"]
    assert main([*argv, "--episodes", "1", "--max-steps", "2", "--quiet", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["evaluation"]["env_kwargs"] == {"collision": "convex_hull", "hand": "leap"}
    assert "hand=leap from --hand" in capsys.readouterr().err
    pytest.importorskip("stable_baselines3")
    from baselines.cli import _objects, _recipe
    from dexbench.cli import build_parser

    args = build_parser().parse_args(["train", "multitask", "--budget", "lite2", "--hand", "leap"])
    assert _recipe(args, len(_objects(args))).env() == EnvSettings(
        collision="convex_hull", config=rotate.EITHER_WAY, hand="leap"
    )


def test_the_leaderboard_has_a_table_per_hand():
    """The committed LEAP references sit in their own sub-table of the hull track, unranked; the Shadow rows stay."""
    from dexbench.eval.leaderboard import is_ranked
    from dexbench.eval.tables import build_sections
    from dexbench.eval.validation import load_result, result_env

    root = Path(__file__).resolve().parents[1] / "leaderboard" / "entries"
    leap = [p for p in root.glob("*.json") if result_env(load_result(p)).hand == "leap"]
    assert len(leap) >= 4 and not any(is_ranked(load_result(p)) for p in leap)
    leap = [p for p in leap if load_result(p).get("track") == "hull"]
    assert len(leap) == 4  # random and zero, test and train
    body = {key: text for key, _, text in build_sections(root)}[("rotate", "hull")]
    shadow, _, leap_part = body.partition("### LEAP hand")
    assert "| 1 | random |" in shadow and all(p.name in leap_part for p in leap) and "random (LEAP hand)" in leap_part


def test_the_vector_env_renders_the_leap_hand_as_the_single_env():
    kwargs = {"hand": "leap", "collision": "convex_hull", "render_mode": "rgb_array", "width": 96, "height": 96}
    vec = gym.make_vec("DexRotate-cube-v2", num_envs=1, vectorization_mode="vector_entry_point", **kwargs)
    env = gym.make("DexRotate-cube-v2", **kwargs)
    vec.reset(seed=0)
    env.reset(seed=0)
    np.testing.assert_array_equal(vec.render()[0], env.render())


def test_a_failed_hand_download_names_the_hand_source(tmp_path, monkeypatch):
    """Without a local copy the model is fetched; a failed fetch is one line naming the hand file and the fix."""
    import urllib.error
    import urllib.request

    def offline(*args, **kwargs):
        raise urllib.error.URLError("offline")

    monkeypatch.delenv("DEXBENCH_HAND_SOURCE")
    monkeypatch.setenv("DEXBENCH_HOME", str(tmp_path / "home"))
    monkeypatch.setattr(urllib.request, "urlopen", offline)
    with pytest.raises(MissingSourceError) as err:
        hand_folder(leap_module.SOURCE)
    message = str(err.value)
    assert "hand file right_hand.xml" in message and "DEXBENCH_HAND_SOURCE" in message
    assert "mesh of object" not in message and "\n" not in message
