"""The Lite track: its frozen definition, its rules in eval and on the leaderboard, and its committed references
(checkpoints that re-score to the committed per-object results exactly)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from dexbench.cli import main
from dexbench.eval.leaderboard import entry_name, is_ranked, superseded
from dexbench.eval.policy import model_sha256
from dexbench.eval.protocol import LITE1_ENV, LITE2_ENV, TRACKS
from dexbench.eval.tables import build_sections
from dexbench.eval.validation import ResultValidationError, load_result, result_env, validate_result
from dexbench.hands import DEFAULT_HAND
from dexbench.objects import LITE_TRAIN_OBJECTS, SPLITS, TRAIN_OBJECTS
from dexbench.tasks import rotate

ROOT = Path(__file__).resolve().parents[1]
ENTRIES = ROOT / "leaderboard" / "entries"
CHECKPOINTS = ROOT / "leaderboard" / "checkpoints" / "lite"
MANIFEST = ROOT.parent / "shared" / "objects" / "manifest.json"


def test_lite_definition_is_frozen():
    spec = TRACKS["lite"]
    assert len(LITE_TRAIN_OBJECTS) == len(set(LITE_TRAIN_OBJECTS)) == 10
    assert set(LITE_TRAIN_OBJECTS) <= set(TRAIN_OBJECTS) and SPLITS["lite"] is LITE_TRAIN_OBJECTS
    assert spec.training_objects == LITE_TRAIN_OBJECTS and spec.max_training_env_steps == 500_000
    assert spec.tasks == ("rotate",) and spec.ranked_splits == ("test", "lite") and spec.version == 2
    assert (spec.episodes, spec.max_steps, spec.env) == (5, 100, LITE2_ENV)
    assert LITE2_ENV.to_json() == {
        "collision": "convex_hull",
        "config": {"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.4, 0.8], "goal_mode": "relative_either_way"},
    }
    (v1,) = spec.past
    assert (v1.version, v1.max_training_env_steps) == (1, 100_000)
    assert v1.env is LITE1_ENV and LITE1_ENV.config == rotate.EASY  # the preset, referenced
    assert LITE1_ENV.to_json() == {
        "collision": "convex_hull",
        "config": {"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.3, 0.5]},
    }


def test_tracks_are_frozen_values():
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        TRACKS["lite"].version = 3
    with pytest.raises(TypeError):
        TRACKS["new"] = TRACKS["lite"]  # the mapping is read-only


@pytest.mark.skipif(not MANIFEST.is_file(), reason="needs the object manifest of the mesh mirror")
def test_lite_objects_follow_their_rule():
    """Elongation deciles of the 85 training objects (longest over shortest extent, ties by name)."""
    objects = [o for o in json.loads(MANIFEST.read_text())["objects"] if o["split"] == "train"]
    objects.sort(key=lambda o: (o["extents_sorted_m"][2] / o["extents_sorted_m"][0], o["name"]))
    ranks = [round(i * (len(objects) - 1) / 9) for i in range(10)]
    assert tuple(objects[r]["name"] for r in ranks) == LITE_TRAIN_OBJECTS


def test_training_rules():
    assert TRACKS["lite"].training_issues("lite", [500_000, 90_000]) == []
    assert TRACKS["lite"].training_issues("none", [0]) == []
    assert TRACKS["lite"].training_issues(["can", "knife"], [1]) == []
    (objects,) = TRACKS["lite"].training_issues(["can", "cube"], [1])
    assert "cube" in objects and "10 training objects" in objects
    (budget,) = TRACKS["lite"].training_issues("lite", [500_000, 500_001])
    assert "500,001" in budget and "500,000" in budget
    assert len(TRACKS["lite"].training_issues("train", [10**6])) == 2
    assert TRACKS["full"].training_issues("train", [10**9]) == []  # the full track has no training rules


@pytest.mark.needs_meshes
@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--training-objects", "train"], "outside the lite track's 10 training objects"),
        (["--training-env-steps", "600000"], "allows 500,000"),
        (["--task", "reorient"], "ranks the rotate task only"),
    ],
)
def test_eval_refuses_what_breaks_the_track_before_any_work(tmp_path, capsys, extra, needle):
    out = tmp_path / "r.json"
    code = main(["eval", "--policy", "random", "--track", "lite", "--objects", "can", "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2 and needle in err and len(err.splitlines()) == 1 and not out.exists(), err


@pytest.mark.needs_meshes
def test_eval_on_the_lite_track_takes_its_settings(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                "random",
                "--track",
                "lite",
                "--objects",
                "can",
                "--episodes",
                "1",
                "--max-steps",
                "3",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    doc = load_result(out)
    assert doc["track"] == "lite" and doc["evaluation"]["env_kwargs"] == LITE2_ENV.to_json()
    assert "track lite" in capsys.readouterr().err and not is_ranked(doc)  # a custom list, 1 episode


def _lite_entries() -> dict[str, dict]:
    return {p.name: load_result(p) for p in sorted(ENTRIES.glob("*.json")) if load_result(p).get("track") == "lite"}


V1_METHODS = {
    "random",
    "vanilla multi-task (DDPG+HER)",
    "geometry-aware multi-task (DDPG+HER)",
    "geometry-aware multi-task clean (DDPG+HER)",
}


def _v1_entries() -> dict[str, dict]:
    return {name: doc for name, doc in _lite_entries().items() if "--lite-v1-" in name}


def test_lite_v1_references_stay_readable_superseded_and_unranked():
    entries = _v1_entries()
    assert {d["method"]["name"] for d in entries.values()} == V1_METHODS
    assert len(entries) == 2 * len(V1_METHODS)  # the held-out split and the training objects
    for name, doc in entries.items():
        assert not is_ranked(doc) and superseded(doc) == "Lite track v1, superseded by v2", name
        assert entry_name(doc) == name
        assert len(doc["runs"]) >= 3 and doc["task"]["split"] in ("test", "lite"), name
        for run in doc["runs"]:
            if run["policy"] in ("random", "zero"):
                continue
            folder = ROOT / Path(run["policy"]).parent
            assert folder.parent == CHECKPOINTS and (folder / "dexbench_policy.json").is_file(), run["policy"]
            assert (folder / "model.zip").stat().st_size <= 2_000_000
            assert model_sha256(str(folder / "model.zip")) == run["model_sha256"]  # the evaluated file, unchanged


def test_lite_table_lists_the_v1_references_as_superseded():
    sections = {key: body for key, _, body in build_sections(ENTRIES)}
    assert ("reorient", "lite") not in sections
    body = sections[("rotate", "lite")].replace("\\(", "(").replace("\\)", ")").replace("\\+", "+")
    for name in V1_METHODS:
        assert f"| {name} | lite |" in body and f"| {name} | test |" in body, name  # the unranked table
    assert body.count("Lite track v1, superseded by v2") == len(_v1_entries())


def test_a_lite_result_on_another_task_is_invalid():
    doc = copy.deepcopy(next(iter(_lite_entries().values())))
    doc["task"]["family"] = "reorient"
    with pytest.raises(ResultValidationError, match="no table for task 'reorient'"):
        validate_result(doc)


def rescore_exactly(tmp_path, name: str, doc: dict, n_objects: int) -> None:
    """Re-evaluate run 0's checkpoint of ``doc`` on its first objects: the committed results, exactly.

    Nothing the entry declares skips it: its engine must be the track's, and so must this install's.
    """
    import mujoco

    assert doc["libraries"]["mujoco"] == TRACKS["lite"].mujoco, name
    assert mujoco.__version__ == TRACKS["lite"].mujoco, f"this install runs mujoco {mujoco.__version__}"
    run = doc["runs"][0]
    objects = [r["object"] for r in doc["results"]][:n_objects]
    out = tmp_path / "rescore.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                str(ROOT / Path(run["policy"]).parent),
                "--track",
                "lite",
                "--objects",
                *objects,
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    again = {r["object"]: r["runs"][0] for r in load_result(out)["results"]}
    for entry in doc["results"][:n_objects]:
        committed = {k: v for k, v in entry["runs"][0].items() if k != "run"}
        assert {k: v for k, v in again[entry["object"]].items() if k != "run"} == committed, (name, entry["object"])


@pytest.mark.needs_meshes
def test_a_committed_checkpoint_rescores_exactly(tmp_path):
    """A Lite v1 reference checkpoint on three held-out objects (read under the track's version 2: its card's)."""
    name, doc = next(
        (n, d)
        for n, d in _v1_entries().items()
        if d["method"]["name"].startswith("vanilla") and d["task"]["split"] == "test"
    )
    rescore_exactly(tmp_path, name, doc, 3)


def test_score_dict_of_the_lite_entries(tmp_path, capsys):
    import numpy as np

    from dexbench.eval.stats import iqm

    files = sorted(str(p) for p in ENTRIES.glob("*--lite-v1-test.json"))
    out = tmp_path / "scores.json"
    assert main(["leaderboard", "scores", *files, "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "dexbench-scores/1" and doc["track"] == "lite" and len(doc["objects"]) == 29
    for path in files:
        entry = load_result(path)
        scores = np.asarray(doc["scores"][entry["method"]["name"]])
        assert scores.shape == (len(entry["runs"]), 29)
        assert iqm(scores) == pytest.approx(entry["aggregates"]["final_success"]["iqm"]["estimate"], abs=1e-12)
    mixed = [files[0], str(ENTRIES / "random--test.json")]
    assert main(["leaderboard", "scores", *mixed]) == 2
    assert "one track's" in capsys.readouterr().err


@pytest.mark.needs_meshes
def test_the_python_api_takes_a_checkpoint_folder():
    from dexbench.eval import EvalSettings, evaluate

    settings = EvalSettings(episodes=1, max_steps=3, env=LITE1_ENV)
    (entry,) = evaluate(str(CHECKPOINTS / "multitask-lite-s0"), ["can"], settings)
    assert entry["object"] == "can" and entry["runs"][0]["episodes"] == 1


# ------------------------------------------------------------------------------ the current version's references
CHECKPOINTS_V2 = ROOT / "leaderboard" / "checkpoints" / "lite-v2"
#: The Lite v2 reference methods committed so far (the quirks variant's runs join them as they finish).
V2_METHODS = {
    "random",
    "vanilla multi-task (DDPG+HER)",
    "geometry-aware multi-task clean (DDPG+HER)",
    "architecture control (DDPG+HER)",
    "geometry-aware multi-task (DDPG+HER)",
}


def _v2_entries() -> dict[str, dict]:
    """The Lite v2 entries of the track's hand (another hand's, such as the LEAP pilot's, are unranked there)."""
    return {
        name: doc
        for name, doc in _lite_entries().items()
        if not superseded(doc) and result_env(doc).hand == DEFAULT_HAND
    }


def test_lite_v2_references_are_ranked_with_their_checkpoints():
    entries = _v2_entries()
    assert V2_METHODS <= {d["method"]["name"] for d in entries.values()}
    for name, doc in entries.items():
        assert is_ranked(doc) and doc["evaluation"]["env_kwargs"] == LITE2_ENV.to_json(), name
        assert doc["task"]["split"] in ("test", "lite") and doc["libraries"]["mujoco"] == TRACKS["lite"].mujoco
        for run in doc["runs"]:
            if run["policy"] in ("random", "zero"):
                continue
            folder = ROOT / Path(run["policy"]).parent
            assert folder.parent == CHECKPOINTS_V2 and (folder / "dexbench_policy.json").is_file(), run["policy"]
            assert model_sha256(str(folder / "model.zip")) == run["model_sha256"]
            card = json.loads((folder / "dexbench_policy.json").read_text())
            config = card["hyperparameters"]["config"]
            assert card["loader"] == "dexddpg-actor" and config["total_env_steps"] <= 500_000
            if card["observation"] == "point_cloud":  # the geometry-aware references: 128 points, cached, fixed goal
                assert config["num_points"] >= 128 and config["point_features"] == "cached"
                assert card["point_cloud"]["goal_pose"] == "fixed"
