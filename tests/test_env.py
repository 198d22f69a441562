import copy
import os
import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.spatial.transform import Rotation

import dexbench
from dexbench import env_id
from dexbench.envs import reset_stages as stages
from dexbench.envs.hand_env import DexRotateEnv
from dexbench.hands import shadow as hand
from dexbench.layout import OBS_DIM, OBS_LAYOUT
from dexbench.presets import EASY
from dexbench.tasks.rotate import RotateConfig

pytestmark = pytest.mark.needs_meshes


def _rollout(env, seed, steps=15, action_seed=123):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    frames = [obs["observation"].copy(), obs["desired_goal"].copy()]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 20).astype(np.float32))
        frames += [obs["observation"].copy(), np.array([reward, info["rotation_error"]])]
    return np.concatenate(frames)


@pytest.mark.parametrize(
    ("name", "collision"),
    [("cube", "coacd"), ("bleach_cleanser", "coacd"), ("knife", "convex_hull")],
)
def test_check_env(name, collision):
    env = gym.make(env_id(name), collision=collision)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_spaces_and_observation_layout():
    env = gym.make(env_id("bleach_cleanser"))
    u = env.unwrapped
    assert env.action_space == gym.spaces.Box(-1, 1, (20,), np.float32)
    assert env.observation_space["observation"].shape == (OBS_DIM,) == (61,)
    assert [b.name for b in OBS_LAYOUT] == [
        "hand_qpos",
        "hand_qvel",
        "object_pos",
        "object_quat",
        "object_linvel",
        "object_angvel",
    ]
    assert [b.size for b in OBS_LAYOUT] == [24, 24, 3, 4, 3, 3]
    assert env.observation_space["achieved_goal"].shape == (4,)
    assert env.observation_space["desired_goal"].shape == (4,)
    obs, info = env.reset(seed=3)
    assert set(info) == {"is_success", "rotation_error", "dropped", "object"}
    assert info["object"] == "bleach_cleanser" and u.object_name == "bleach_cleanser"
    o = obs["observation"]
    d, m = u.data, u.model
    joint_q = [d.qpos[m.joint(j).qposadr[0]] for j in hand.JOINTS]
    joint_v = [d.qvel[m.joint(j).dofadr[0]] for j in hand.JOINTS]
    L = OBS_LAYOUT
    np.testing.assert_array_equal(o[L.hand_qpos.slice], joint_q)
    np.testing.assert_array_equal(o[L.hand_qvel.slice], joint_v)
    body = m.body("object").id
    np.testing.assert_allclose(o[L.object_pos.slice], d.xipos[body], atol=1e-12)  # centre of mass
    np.testing.assert_array_equal(o[L.object_quat.slice], d.xquat[body])
    np.testing.assert_array_equal(obs["achieved_goal"], o[L.object_quat.slice])
    np.testing.assert_allclose(np.linalg.norm(obs["desired_goal"]), 1.0)
    goal = obs["desired_goal"]
    assert goal[1] == 0.0 and goal[2] == 0.0  # a yaw about z
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)  # world-aligned at the COM
    np.testing.assert_allclose(o[L.object_linvel.slice], vel[3:], atol=1e-9)
    np.testing.assert_array_equal(o[L.object_angvel.slice], d.qvel[m.joint("object:joint").dofadr[0] + 3 :][:3])
    assert not info["dropped"]
    assert all(np.isfinite(v).all() for v in obs.values())


def test_action_maps_to_ctrlrange():
    env = DexRotateEnv("cube", collision="convex_hull")
    env.reset(seed=0)
    lo, hi = env.model.actuator_ctrlrange.T
    env.step(np.zeros(20))
    np.testing.assert_allclose(env.data.ctrl, (lo + hi) / 2)
    env.step(np.ones(20))
    np.testing.assert_allclose(env.data.ctrl, hi)
    env.step(-np.ones(20) * 5)  # clipped to the action space
    np.testing.assert_allclose(env.data.ctrl, lo)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(19))


def test_timing_and_truncation():
    env = gym.make(env_id("cube"), collision="convex_hull")
    u = env.unwrapped
    assert u.model.opt.timestep == 0.002 and u.config.n_substeps == 20
    env.reset(seed=0)
    t0 = u.data.time
    for step in range(100):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == 99)
    assert u.data.time - t0 == pytest.approx(100 * 20 * 0.002)


def test_seeded_determinism_bit_for_bit():
    a = _rollout(DexRotateEnv("cube", collision="coacd"), seed=7)
    b = _rollout(DexRotateEnv("cube", collision="coacd"), seed=7)
    c = _rollout(DexRotateEnv("cube", collision="coacd"), seed=8)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
    env = DexRotateEnv("cube", collision="coacd")
    assert _rollout(env, seed=7).tobytes() == _rollout(env, seed=7).tobytes()  # reset fully re-seeds


def test_reset_distribution():
    env = DexRotateEnv("cube", collision="convex_hull")
    goals, starts = [], []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert not info["dropped"]
        goals.append(obs["desired_goal"])
        starts.append(obs["achieved_goal"])
    yaws = [2 * np.arctan2(g[3], g[0]) for g in goals]
    assert np.ptp(yaws) > 2.0  # spread over the circle
    assert len({round(float(y), 6) for y in yaws}) == 12


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))])
def test_pickle_and_deepcopy_continue_identically(clone):
    env = DexRotateEnv("bleach_cleanser", collision="convex_hull")
    env.reset(seed=5)
    for _ in range(3):
        env.step(env.action_space.sample())
    twin = clone(env)
    actions = np.random.default_rng(0).uniform(-1, 1, (5, 20))
    for a in actions:
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        assert o1["observation"].tobytes() == o2["observation"].tobytes() and r1 == r2
    assert env.reset(seed=None)[0]["desired_goal"].tobytes() == twin.reset(seed=None)[0]["desired_goal"].tobytes()


def _independent_angle(q1, q2):
    r1 = Rotation.from_quat(q1[..., [1, 2, 3, 0]])
    r2 = Rotation.from_quat(q2[..., [1, 2, 3, 0]])
    return (r1.inv() * r2).magnitude()


def test_compute_reward_batched_matches_independent_angle():
    env = DexRotateEnv("cube", collision="convex_hull")
    dense = DexRotateEnv("cube", collision="convex_hull", reward_type="dense")
    rng = np.random.default_rng(0)
    q1 = Rotation.random(256, random_state=1).as_quat()[:, [3, 0, 1, 2]]
    small = Rotation.from_rotvec(rng.normal(size=(256, 3)) * 0.06)
    q2 = (Rotation.from_quat(q1[:, [1, 2, 3, 0]]) * small).as_quat()[:, [3, 0, 1, 2]]
    q2[::2] *= -1  # q and -q are the same orientation
    expected = _independent_angle(q1, q2)
    assert 0 < (expected < 0.1).mean() < 1  # both outcomes present
    reward = env.compute_reward(q1, q2, None)
    assert reward.shape == (256,)
    np.testing.assert_array_equal(reward, (expected < 0.1).astype(np.float64))
    np.testing.assert_allclose(dense.compute_reward(q1, q2, None), -expected, atol=1e-6)
    np.testing.assert_allclose(dense.compute_reward(q1, -q1, None), 0.0, atol=1e-6)
    assert env.compute_reward(q1[0], -q1[0], {}) == 1.0


def test_step_reward_consistent_with_compute_reward():
    for reward_type in ("sparse", "dense"):
        env = DexRotateEnv("cube", collision="convex_hull", reward_type=reward_type)
        env.reset(seed=1)
        obs, reward, _, _, info = env.step(env.action_space.sample())
        assert reward == pytest.approx(env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        assert info["rotation_error"] == pytest.approx(
            _independent_angle(obs["achieved_goal"], obs["desired_goal"]), abs=1e-6
        )


def test_success_when_object_at_goal():
    # The goal is yaw 0 and the object starts at yaw 0; the settle steps of the reset turn it a little (by an amount
    # that depends on the seed and on the MuJoCo version), so the test reads where it rests instead of assuming it.
    from dexbench.rotations import quat_angle_scalar, yaw_quat

    env = DexRotateEnv(
        "cube", collision="convex_hull", config={"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.0, 0.0]}
    )
    np.testing.assert_allclose(env.reset(seed=2)[0]["desired_goal"], [1, 0, 0, 0])
    obs, reward, _, _, info = env.step(np.zeros(20))
    error = quat_angle_scalar(obs["achieved_goal"], obs["desired_goal"])
    assert info["rotation_error"] == pytest.approx(error, abs=1e-12)
    assert info["is_success"] == (error < 0.1) and reward == float(error < 0.1)
    achieved = obs["achieved_goal"]
    assert env.compute_reward(achieved, achieved, {}) == 1.0  # at its goal: success, reward 1
    turned = np.empty(4)
    mujoco.mju_mulQuat(turned, yaw_quat(0.2), achieved)  # 0.2 rad of yaw away: beyond the 0.1 rad threshold
    assert env.compute_reward(achieved, turned, {}) == 0.0


def test_config_overrides_and_errors():
    env = gym.make(env_id("cube"), collision="convex_hull", config={"goal_yaw_range": [0.0, 0.0]})
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["desired_goal"], [1, 0, 0, 0])
    with pytest.raises(TypeError, match="unknown RotateConfig field"):
        RotateConfig.from_value({"goal_range": 1})
    with pytest.raises(ValueError, match="reward_type"):
        DexRotateEnv("cube", reward_type="shaped")
    with pytest.raises(ValueError, match="collision"):
        DexRotateEnv("cube", collision="mesh")
    with pytest.raises(dexbench.UnknownObjectError, match="bleach_cleanser"):
        DexRotateEnv("bleach_cleanr")


def test_reset_error_is_bounded_and_clear(monkeypatch):
    # An object that never settles (every attempt rejected): reset must give up after the configured attempts.
    calls = []
    monkeypatch.setattr(stages, "settled", lambda *args: calls.append(1) and False)
    env = DexRotateEnv("cube", collision="convex_hull", config={"max_reset_attempts": 3})
    with pytest.raises(dexbench.ResetError, match="3 attempts"):
        env.reset(seed=0)
    assert len(calls) == 3


@pytest.mark.parametrize("name", ["power_drill", "bowl", "pan"])
def test_no_penetration_at_spawn(name):
    env = DexRotateEnv(name, collision="convex_hull")
    m, d, layout = env.model, env.data, env.object_indices
    rng = np.random.default_rng(0)
    for yaw in np.linspace(-np.pi, np.pi, 6, endpoint=False):
        mujoco.mj_resetData(m, d)
        pos = np.asarray(env.spawn_pos) + rng.normal(0, 0.005, 3)
        sample = stages.AttemptSample(pos, np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]))
        assert stages.place_object(m, d, layout, sample, env.config)
        assert stages.penetration_depth(d, layout.geoms) <= 0.001
        assert d.qpos[layout.qpos.start + 2] >= pos[2]  # only ever lifted


@pytest.mark.skipif(os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"), reason="needs MUJOCO_GL=egl|osmesa")
def test_render_rgb_array_shows_goal_marker():
    env = gym.make(env_id("cube"), collision="convex_hull", render_mode="rgb_array", width=96, height=80)
    env.reset(seed=0)
    try:
        frame = env.render()
    except mujoco.FatalError as err:  # no usable GL context on this machine
        pytest.skip(f"offscreen GL unavailable: {err}")
    assert frame.shape == (80, 96, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    u = env.unwrapped
    assert u.model.geom_rgba[u.model.geom("target:visual").id, 3] < 1.0  # translucent goal copy
    env.close()


def test_named_cameras_and_depth():
    from dexbench.scene import CAMERAS

    env = gym.make(env_id("cube"), collision="convex_hull", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    try:
        frames = {name: env.unwrapped.render(camera=name) for name in CAMERAS}
    except mujoco.FatalError as err:
        pytest.skip(f"offscreen GL unavailable: {err}")
    assert set(frames) == {"default", "top", "side", "front"}
    assert all(f.shape == (48, 64, 3) and f.std() > 5 for f in frames.values())
    assert not np.array_equal(frames["top"], frames["side"])  # different views
    assert np.array_equal(frames["default"], env.render())  # render() is the default camera
    with pytest.raises(ValueError, match="known: \\['default', 'front', 'side', 'top'\\]"):
        env.unwrapped.render(camera="birdseye")
    env.close()
    depth = gym.make(env_id("cube"), collision="convex_hull", render_mode="depth_array", width=64, height=48)
    depth.reset(seed=0)
    image = depth.render()
    assert image.shape == (48, 64) and image.dtype == np.float32
    assert 0.1 < float(image.min()) < float(image.max())  # metres: the palm is nearer than the floor
    depth.close()


def test_easy_preset_needs_a_turn():
    env = gym.make(env_id("cube"), collision="convex_hull", config=EASY)
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        yaw = 2 * np.arctan2(obs["desired_goal"][3], obs["desired_goal"][0])
        assert 0.3 <= yaw <= 0.5
        assert info["rotation_error"] > 0.15  # zero action leaves the object near yaw 0: not a success


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"success_threshold": -1}, "success_threshold"),
        ({"success_threshold": 0.0}, "success_threshold"),
        ({"success_threshold": 3.2}, "success_threshold"),
        ({"success_threshold": float("nan")}, "success_threshold"),
        ({"drop_height": -100}, "drop_height"),
        ({"drop_height": 0.2}, "drop_height"),
        ({"drop_height": float("inf")}, "drop_height"),
        ({"position_noise": 10}, "position_noise"),
        ({"position_noise": -0.001}, "position_noise"),
        ({"spawn_clearance": 1.0}, "spawn_clearance"),
        ({"max_penetration": -1e-3}, "max_penetration"),
        ({"n_substeps": 0}, "n_substeps"),
        ({"n_substeps": -3}, "n_substeps"),
        ({"settle_steps": -1}, "settle_steps"),
        ({"max_reset_attempts": 0}, "max_reset_attempts"),
        ({"init_yaw_range": [0.0, 1.0, 2.0]}, "init_yaw_range"),
        ({"init_yaw_range": [1.0]}, "init_yaw_range"),
        ({"goal_yaw_range": [0.0, float("inf")]}, "goal_yaw_range"),
        ({"goal_yaw_range": [1.0, -1.0]}, "goal_yaw_range"),
        ({"goal_yaw_range": "ab"}, "goal_yaw_range"),
    ],
)
def test_config_rejects_out_of_range_values(overrides, field):
    with pytest.raises(ValueError, match=f"RotateConfig.{field} must be") as err:
        RotateConfig.from_value(overrides)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"n_substeps": 20.0}, "n_substeps"),
        ({"n_substeps": "20"}, "n_substeps"),
        ({"n_substeps": True}, "n_substeps"),
        ({"settle_steps": 2.5}, "settle_steps"),
        ({"success_threshold": "0.1"}, "success_threshold"),
        ({"position_noise": None}, "position_noise"),
        ({"goal_yaw_range": [0.0, "1"]}, "goal_yaw_range"),
        ({"init_yaw_range": [False, True]}, "init_yaw_range"),
    ],
)
def test_config_rejects_wrong_types(overrides, field):
    with pytest.raises(TypeError, match=f"RotateConfig.{field} must be"):
        RotateConfig.from_value(overrides)


def test_config_accepts_edges_and_round_trips():
    cfg = RotateConfig(n_substeps=1, position_noise=0.05, drop_height=0.0, goal_yaw_range=(0, 0), settle_steps=0)
    assert cfg.goal_yaw_range == (0.0, 0.0) and isinstance(cfg.goal_yaw_range[0], float)
    assert RotateConfig.from_value(cfg.to_dict()) == cfg
    assert RotateConfig.from_value(EASY).goal_yaw_range == (0.3, 0.5)
    with pytest.raises(TypeError, match="config must be"):
        RotateConfig.from_value([("n_substeps", 20)])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", [[0], [3, 19], list(range(20))])
def test_non_finite_action_raises_naming_indices(bad, where):
    env = DexRotateEnv("cube", collision="convex_hull")
    env.reset(seed=0)
    before = env.data.qpos.copy()
    action = np.zeros(20)
    action[where] = bad
    with pytest.raises(ValueError, match=rf"indices \[{', '.join(map(str, where))}\]"):
        env.step(action)
    np.testing.assert_array_equal(env.data.qpos, before)  # nothing was stepped
    env.step(np.zeros(20))  # the env is still usable


def test_reset_options_on_a_single_object_env():
    env = DexRotateEnv("cube", collision="convex_hull")
    env.reset(seed=0, options={"object": "cube"})  # its own object: fine
    env.reset(seed=0, options={})
    for options, match in [
        ({"object": "mug"}, "only has 'cube'"),
        ({"object": "not_an_object"}, "only has 'cube'"),
        ({"objects": "cube"}, "unknown reset option"),
        ({"seed": 3}, "unknown reset option"),
    ]:
        with pytest.raises(ValueError, match=match):
            env.reset(seed=0, options=options)


def test_reset_options_on_a_multi_object_env():
    env = dexbench.DexRotateMultiEnv(["cube", "mug"], collision="convex_hull")
    assert env.reset(seed=0, options={"object": "mug"})[1]["object"] == "mug"
    with pytest.raises(ValueError, match="not one of this env's 2 objects"):
        env.reset(options={"object": "knife"})
    with pytest.raises(dexbench.UnknownObjectError, match="did you mean"):
        env.reset(options={"object": "mugg"})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"object": "cube", "colour": "red"})


def test_spawn_is_a_reset_time_value():
    # One compiled model serves every spawn clearance; the marker sits beside the spawn point after reset.
    near = DexRotateEnv("cube", collision="convex_hull", config={"spawn_clearance": 0.0})
    far = DexRotateEnv("cube", collision="convex_hull", config={"spawn_clearance": 0.02})
    assert near.model is far.model
    assert far.spawn_pos[2] - near.spawn_pos[2] == pytest.approx(0.02)
    far.reset(seed=0)
    marker = far.data.mocap_pos[far.object_indices.mocap]
    np.testing.assert_allclose(marker, np.asarray(far.spawn_pos) + hand.SHADOW.goal_marker_offset)


def test_readme_observation_row_follows_the_layout():
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    row = next(line for line in readme.splitlines() if line.startswith("| observation |"))
    named = re.findall(r"`(\w+)` \((\d+)", row.split("`achieved_goal`")[0])
    assert named[0] == ("observation", str(OBS_DIM))
    assert named[1:] == [(b.name, str(b.size)) for b in OBS_LAYOUT]


@pytest.mark.parametrize("rejected", [0, 2])
def test_reset_rng_draw_order_is_the_documented_one(monkeypatch, rejected):
    # Per attempt: 3 normals (position noise), 1 uniform (initial yaw); then 1 uniform (goal yaw). Nothing else.
    accept = stages.settled
    verdicts = iter([False] * rejected)
    monkeypatch.setattr(stages, "settled", lambda *args: next(verdicts, None) is None and accept(*args))
    env = DexRotateEnv("cube", collision="convex_hull")
    obs, _ = env.reset(seed=5)
    rng = gym.utils.seeding.np_random(5)[0]
    cfg = env.config
    for _ in range(rejected + 1):
        rng.normal(0.0, cfg.position_noise, size=3)
        rng.uniform(*cfg.init_yaw_range)
    goal_yaw = rng.uniform(*cfg.goal_yaw_range)
    np.testing.assert_array_equal(obs["desired_goal"], [np.cos(goal_yaw / 2), 0.0, 0.0, np.sin(goal_yaw / 2)])
    assert env.np_random.bit_generator.state == rng.bit_generator.state


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"object_name": None}, TypeError, "object name must be a string"),
        ({"object_name": 123}, TypeError, "object name must be a string"),
        ({"object_name": "cube\n"}, dexbench.UnknownObjectError, "did you mean cube"),
        ({"collision": None}, ValueError, "collision must be one of"),
        ({"reward_type": None}, ValueError, "reward_type must be one of"),
        ({"width": "a"}, ValueError, "width must be an integer"),
        ({"height": 0}, ValueError, "height must be an integer"),
        ({"width": 2.5}, ValueError, "width must be an integer"),
        ({"config": "easy"}, TypeError, "config must be"),
    ],
)
def test_constructor_errors_name_the_argument(kwargs, error, match):
    with pytest.raises(error, match=match):
        DexRotateEnv(**{"collision": "convex_hull", **kwargs})


@pytest.mark.parametrize(
    ("action", "match"),
    [("abc", "array of numbers"), (None, "shape"), (np.zeros((1, 20)), "shape"), ([{}] * 20, "array of numbers")],
)
def test_malformed_actions_raise_value_error(action, match):
    env = DexRotateEnv("cube", collision="convex_hull")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


@pytest.mark.parametrize("options", ["object", 5, ["object"]])
def test_reset_options_must_be_a_dict(options):
    for env in (
        DexRotateEnv("cube", collision="convex_hull"),
        dexbench.DexRotateMultiEnv(["cube"], collision="convex_hull"),
    ):
        with pytest.raises(TypeError, match="options must be a dict"):
            env.reset(seed=0, options=options)


def test_multi_env_draws_the_object_first():
    env = dexbench.DexRotateMultiEnv(["cube", "mug", "knife"], collision="convex_hull")
    obs, info = env.reset(seed=9)
    rng = gym.utils.seeding.np_random(9)[0]
    assert info["object"] == env.objects[int(rng.integers(3))]
    single = DexRotateEnv(info["object"], collision="convex_hull")
    single.reset(seed=0)
    single.np_random.bit_generator.state = rng.bit_generator.state  # the stream after the object draw
    twin, _ = single.reset()
    assert twin["observation"].tobytes() == obs["observation"].tobytes()
    with pytest.raises(TypeError, match="objects must be"):
        dexbench.DexRotateMultiEnv(5)
