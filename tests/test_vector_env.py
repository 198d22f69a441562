"""DexRotateVectorEnv: sub-env i is the single env bit for bit (the referee), and the vector-env contract."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import dexbench
from dexbench import DexRotateMultiEnv, PointCloudObservation
from dexbench.backends import BACKENDS
from dexbench.registration import ENTRY_POINT, MAX_EPISODE_STEPS
from dexbench.vector import BatchedPointCloudObservation, DexRotateVectorEnv
from dexbench.vector.checker import check_vector_env

pytestmark = pytest.mark.needs_meshes
OBJECTS = ["cube", "mug", "dice", "banana"]
VECTOR_ENTRY_POINT = "dexbench.vector.env:DexRotateVectorEnv"


def single(name, steps, **kwargs):
    return lambda: gym.make(dexbench.env_id(name), collision="convex_hull", max_episode_steps=steps, **kwargs)


def assert_same_obs(a, b, where=""):
    assert a.keys() == b.keys(), where
    for key in b:
        assert a[key].dtype == b[key].dtype and a[key].tobytes() == b[key].tobytes(), f"{where}: {key} differs"


def assert_same_infos(a, b, where=""):
    assert a.keys() == b.keys(), f"{where}: info keys {sorted(a)} vs {sorted(b)}"
    for key in b:
        if key == "final_obs":
            for i in np.flatnonzero(b["_final_obs"]):
                assert_same_obs(a[key][i], b[key][i], f"{where} final_obs[{i}]")
        elif isinstance(b[key], dict):
            assert_same_infos(a[key], b[key], f"{where} {key}")
        else:
            assert a[key].dtype == b[key].dtype and a[key].tolist() == b[key].tolist(), f"{where}: info {key}"


def run_both(venv, ref, steps, seed=3, actions_seed=0):
    """Reset both with ``seed`` and step both with the same random actions; compare every return."""
    assert_same_obs(*(env.reset(seed=seed)[0] for env in (venv, ref)), "reset")
    rng = np.random.default_rng(actions_seed)
    for t in range(steps):
        actions = rng.uniform(-1.2, 1.2, (venv.num_envs, 20)).astype(np.float32)
        (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = venv.step(actions), ref.step(actions)
        assert_same_obs(o1, o2, f"step {t}")
        assert r1.tobytes() == r2.tobytes() and te1.tolist() == te2.tolist() and tr1.tolist() == tr2.tolist(), t
        assert_same_infos(i1, i2, f"step {t}")


@pytest.mark.parametrize("names", [OBJECTS, ["mug"] * 4], ids=["four-objects", "one-object"])
@pytest.mark.parametrize("nthread", [1, 2])
def test_sub_envs_match_single_envs_bit_for_bit_across_autoresets(nthread, names):
    """Several objects: batches on lanes; one object: its batch's thread pool and placements split over lanes."""
    venv = DexRotateVectorEnv(4, object_name=names, collision="convex_hull", nthread=nthread, max_episode_steps=5)
    ref = gym.vector.SyncVectorEnv([single(name, 5) for name in names])
    run_both(venv, ref, steps=13)  # two autoresets per sub-env
    assert venv.sub_env_objects == tuple(names)
    venv.close()


@pytest.mark.parametrize("nthread", [1, 2])
def test_same_step_final_obs_and_infos_match(nthread):
    kwargs = dict(autoreset_mode=AutoresetMode.SAME_STEP)
    venv = DexRotateVectorEnv(
        3, object_name=OBJECTS[:3], collision="convex_hull", nthread=nthread, max_episode_steps=4, **kwargs
    )
    ref = gym.vector.SyncVectorEnv([single(name, 4) for name in OBJECTS[:3]], **kwargs)
    run_both(venv, ref, steps=9)
    venv.close()


@pytest.mark.parametrize("sampling", ["uniform", "round_robin"])
def test_multi_object_draw_per_reset_matches_multi_env(sampling, monkeypatch):
    from dexbench.backends.cpu import batches as pool

    monkeypatch.setattr(pool, "KEEP_IDLE", 0)  # batches of objects left behind are dropped and made again
    few = ["cube", "mug", "dice"]
    venv = DexRotateVectorEnv(
        3, objects=few, object_sampling=sampling, collision="convex_hull", nthread=2, max_episode_steps=3
    )
    ref = gym.vector.SyncVectorEnv(
        [
            lambda: gym.wrappers.TimeLimit(DexRotateMultiEnv(few, object_sampling=sampling, collision="convex_hull"), 3)
            for _ in range(3)
        ]
    )
    seen = set()
    assert_same_obs(venv.reset(seed=11)[0], ref.reset(seed=11)[0])
    for _ in range(4):  # 4 episodes of 3 steps: objects redrawn at every autoreset
        for _ in range(4):
            a = np.random.default_rng(len(seen)).uniform(-1, 1, (3, 20))
            (o1, *_, i1), (o2, *_, i2) = venv.step(a), ref.step(a)
            assert_same_obs(o1, o2)
            assert_same_infos(i1, i2)
            seen.update(venv.sub_env_objects)
    assert seen == set(few)
    venv.close()


def test_object_option_and_models_compiled_once():
    venv = DexRotateVectorEnv(2, objects=["cube", "mug"], collision="convex_hull", nthread=1)
    _, infos = venv.reset(seed=0, options={"object": "mug"})
    assert list(infos["object"]) == ["mug", "mug"]
    _, infos = venv.reset(options={"object": ["cube", None], "reset_mask": np.array([True, False])})
    assert list(infos["object"]) == ["cube", None] and venv.sub_env_objects == ("cube", "mug")
    assert venv.get_model(0) is dexbench.scene_cache.object_model("cube", "convex_hull").model
    with pytest.raises(ValueError, match="not one of"):
        venv.reset(options={"object": "dice"})
    fixed = DexRotateVectorEnv(2, object_name="cube", collision="convex_hull", nthread=1)
    with pytest.raises(ValueError, match="multi-object"):
        fixed.reset(options={"object": "cube"})
    with pytest.raises(ValueError, match="unknown reset option"):
        fixed.reset(options={"objekt": "cube"})


def test_partial_reset_with_per_sub_env_seeds_matches_single_envs():
    """The eval harness's pattern: fixed seeds per episode on any sub-env via reset_mask."""
    venv = DexRotateVectorEnv(3, object_name="cube", collision="convex_hull", nthread=2)
    obs, _ = venv.reset(seed=[10, 20, 30])
    for _ in range(2):
        obs, *_ = venv.step(np.zeros((3, 20)))
    mask = np.array([False, True, False])
    again, infos = venv.reset(seed=[None, 77, None], options={"reset_mask": mask})
    alone = gym.make(dexbench.env_id("cube"), collision="convex_hull")
    single_obs, single_info = alone.reset(seed=77)
    assert again["observation"][1].tobytes() == single_obs["observation"].tobytes()
    assert again["desired_goal"][1].tobytes() == single_obs["desired_goal"].tobytes()
    for i in (0, 2):
        assert again["observation"][i].tobytes() == obs["observation"][i].tobytes()
    assert infos["_rotation_error"].tolist() == mask.tolist()
    assert infos["rotation_error"][1] == single_info["rotation_error"] and infos["object"][0] is None
    with pytest.raises(TypeError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, False, True]})
    with pytest.raises(ValueError, match="at least one"):
        venv.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_seeding_as_sync_vector_env():
    venv = DexRotateVectorEnv(2, object_name="cube", collision="convex_hull", nthread=1)
    by_int, _ = venv.reset(seed=5)
    by_list, _ = venv.reset(seed=[5, 6])
    assert by_int["observation"].tobytes() == by_list["observation"].tobytes()
    unseeded = [venv.reset()[0]["desired_goal"].tobytes() for _ in range(2)]
    assert unseeded[0] != unseeded[1]
    with pytest.raises(ValueError, match="num_envs=2"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(TypeError, match="seed"):
        venv.reset(seed="0")


def test_non_finite_actions_raise_and_change_nothing():
    venv = DexRotateVectorEnv(2, object_name="cube", collision="convex_hull", nthread=2)
    venv.reset(seed=0)
    actions = np.zeros((2, 20))
    actions[1, 3] = np.nan
    actions[0, 7] = np.inf
    with pytest.raises(ValueError, match=r"\[0, 7\], \[1, 3\]"):
        venv.step(actions)
    ref = gym.vector.SyncVectorEnv([single("cube", 100)] * 2)
    ref.reset(seed=0)
    assert_same_obs(venv.step(np.zeros((2, 20)))[0], ref.step(np.zeros((2, 20)))[0])  # nothing was stepped
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 20)))


def test_spaces_match_single_env_and_checker_passes():
    venv = DexRotateVectorEnv(3, object_name="cube", collision="convex_hull", nthread=2, max_episode_steps=3)
    env = gym.make(dexbench.env_id("cube"), collision="convex_hull")
    assert venv.single_observation_space == env.observation_space
    assert venv.single_action_space == env.action_space
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.get_attr("object_name") == ("cube",) * 3 and venv.get_attr("reward_type") == ("sparse",) * 3
    q = np.array([[1.0, 0, 0, 0]])
    assert venv.call("compute_reward", q, q, None)[0].tolist() == env.unwrapped.compute_reward(q, q, None).tolist()
    check_vector_env(venv, seed=1, max_steps=10)
    venv.close()
    assert venv.closed
    with pytest.raises(RuntimeError, match="closed"):
        venv.step(np.zeros((3, 20)))
    venv.close()  # idempotent


def test_disabled_autoreset_needs_explicit_reset():
    venv = DexRotateVectorEnv(
        2, object_name="cube", collision="convex_hull", nthread=1, max_episode_steps=2, autoreset_mode="Disabled"
    )
    venv.reset(seed=0)
    venv.step(np.zeros((2, 20)))
    *_, truncated, _ = venv.step(np.zeros((2, 20)))
    assert truncated.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        venv.step(np.zeros((2, 20)))
    venv.reset(options={"reset_mask": np.array([True, True])})
    venv.step(np.zeros((2, 20)))


def test_constructor_errors():
    with pytest.raises(ValueError, match="num_envs"):
        DexRotateVectorEnv(0)
    with pytest.raises(ValueError, match="not both"):
        DexRotateVectorEnv(2, object_name="cube", objects="test")
    with pytest.raises(ValueError, match="2 names"):
        DexRotateVectorEnv(2, object_name=["cube"], collision="convex_hull")
    with pytest.raises(ValueError, match="nthread"):
        DexRotateVectorEnv(2, collision="convex_hull", nthread=0)
    with pytest.raises(KeyError, match="did you mean"):
        DexRotateVectorEnv(2, object_name="mugg", collision="convex_hull")
    with pytest.raises(ValueError, match="autoreset|AutoresetMode|not a valid"):
        DexRotateVectorEnv(2, collision="convex_hull", autoreset_mode="Sometimes")
    with pytest.raises(ValueError, match="collision"):
        DexRotateVectorEnv(2, collision="hull")
    with pytest.raises(ValueError, match="width"):
        DexRotateVectorEnv(2, collision="convex_hull", width=0)


def test_make_vec_vector_entry_point():
    test_id = "DexRotateVecTest-cube-v0"
    if test_id not in gym.registry:
        gym.register(
            test_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"object_name": "cube"},
        )
    ids = [test_id] + [i for i in (dexbench.env_id("cube"), dexbench.env_id("Train")) if gym.spec(i).vector_entry_point]
    for env_id in ids:
        venv = gym.make_vec(
            env_id, num_envs=2, vectorization_mode="vector_entry_point", nthread=2, collision="convex_hull"
        )
        assert isinstance(venv.unwrapped, DexRotateVectorEnv) and venv.unwrapped.nthread == 2
        assert venv.unwrapped.max_episode_steps == MAX_EPISODE_STEPS
        obs, infos = venv.reset(seed=0)
        assert obs["observation"].shape == (2, 61) and infos["object"][0] is not None
        venv.close()


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_batched_point_clouds_match_wrapper(mode):
    names = ["cube", "mug"]
    venv = BatchedPointCloudObservation(
        DexRotateVectorEnv(
            2, object_name=names, collision="convex_hull", nthread=2, max_episode_steps=3, autoreset_mode=mode
        ),
        num_points=24,
    )
    ref = gym.vector.SyncVectorEnv(
        [lambda n=n: PointCloudObservation(single(n, 3)(), num_points=24) for n in names], autoreset_mode=mode
    )
    assert venv.single_observation_space == ref.single_observation_space
    run_both(venv, ref, steps=7, seed=9)
    mask = np.array([True, False])
    a, _ = venv.reset(seed=[4, None], options={"reset_mask": mask})
    b, _ = ref.reset(seed=[4, None], options={"reset_mask": mask})
    assert_same_obs(a, b, "masked reset")
    venv.close()


def test_get_data_and_render():
    venv = DexRotateVectorEnv(
        2, object_name=["cube", "mug"], collision="convex_hull", nthread=1, render_mode="rgb_array", width=64, height=48
    )
    obs, _ = venv.reset(seed=0)
    data = venv.get_data(1)
    assert data.qpos[:24].tobytes() == obs["observation"][1, :24].tobytes()
    with pytest.raises(IndexError):
        venv.get_data(2)
    try:
        frames = venv.render()
    except Exception as exc:  # noqa: BLE001  (no GL on this machine)
        pytest.skip(f"no offscreen GL: {exc}")
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].any()
    venv.close()


def test_reset_retries_match_single_env_and_are_bounded(monkeypatch):
    """Rejected attempts redraw as the single env does (bit for bit); a sub-env that never settles raises."""
    from dexbench.envs import reset_stages as stages
    from dexbench.envs.hand_env import ResetError

    original = stages.place_object

    def flaky(model, data, layout, sample, config):  # rejects about half the attempts, decided by the draws
        return sample.position[1] > 0.87 and original(model, data, layout, sample, config)

    monkeypatch.setattr(stages, "place_object", flaky)
    venv = DexRotateVectorEnv(3, object_name=OBJECTS[:3], collision="convex_hull", nthread=2, max_episode_steps=3)
    ref = gym.vector.SyncVectorEnv([single(name, 3) for name in OBJECTS[:3]])
    run_both(venv, ref, steps=7, seed=21)
    monkeypatch.setattr(stages, "place_object", lambda *args: False)
    failing = DexRotateVectorEnv(2, object_name="cube", collision="convex_hull", config={"max_reset_attempts": 3})
    with pytest.raises(ResetError, match=r"sub-env 0 \(cube\).*3 attempts"):
        failing.reset(seed=0)


@pytest.mark.parametrize("kwargs", [{"objects": ["cube", "mug"]}, {"object_name": ["dice", "cube", "mug"]}])
def test_checker_on_multi_object_envs(kwargs):
    venv = DexRotateVectorEnv(3, collision="convex_hull", nthread=2, max_episode_steps=2, **kwargs)
    check_vector_env(venv, seed=2, max_steps=5)
    venv.close()


@pytest.mark.parametrize("task", list(dexbench.TASKS))
@pytest.mark.parametrize("backend", [pytest.param(b, marks=pytest.mark.warp) if b == "warp" else b for b in BACKENDS])
def test_every_backend_passes_the_vector_env_contract(backend, task):
    for kwargs in ({"object_name": ["cube", "dice"]}, {"objects": ["cube", "dice", "mug"]}):
        venv = dexbench.DexHandVectorEnv(
            2, collision="convex_hull", task=task, backend=backend, nthread=2, max_episode_steps=4, **kwargs
        )
        assert venv.backend.name == backend and venv.task.name == task
        assert venv.single_observation_space == gym.make(dexbench.env_id("cube", task)).observation_space
        check_vector_env(venv, seed=3, max_steps=5)
        venv.close()


def test_unknown_backend_is_refused_before_any_work():
    with pytest.raises(ValueError, match=r"backend must be one of \['cpu', 'warp'\], got 'gpu'"):
        gym.make_vec(dexbench.env_id("cube"), num_envs=2, vectorization_mode="vector_entry_point", backend="gpu")


def test_backend_options_are_checked_against_the_backend():
    with pytest.raises(ValueError, match=r"backend 'cpu' takes no option\(s\) \['device'\]"):
        dexbench.DexHandVectorEnv(2, object_name="cube", collision="convex_hull", backend_options={"device": "cpu"})
    with pytest.raises(TypeError, match="backend_options must be a dict"):
        dexbench.DexHandVectorEnv(2, object_name="cube", collision="convex_hull", backend_options=["device"])
