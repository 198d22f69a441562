"""RotateConfig.goal_mode: goals relative to the start (the Lite v2 track's), the default unchanged."""

import math

import gymnasium as gym
import numpy as np
import pytest

import dexbench
from dexbench.rotations import yaw_quat
from dexbench.tasks import rotate
from dexbench.vector import DexRotateVectorEnv

RELATIVE = {"init_yaw_range": [-math.pi, math.pi], "goal_yaw_range": [0.4, 0.8], "goal_mode": "relative_either_way"}


def _yaw_of(quat):
    return 2.0 * math.atan2(quat[3], quat[0])


def _wrapped(angle):
    return (angle + math.pi) % (2 * math.pi) - math.pi


def test_absolute_is_the_default_and_draws_as_before():
    cfg = rotate.RotateConfig()
    assert cfg.goal_mode == "absolute"
    ours, ref = np.random.default_rng(5), np.random.default_rng(5)
    goal = rotate.sample_goal(ours, cfg, yaw_quat(1.0))
    np.testing.assert_array_equal(goal, yaw_quat(ref.uniform(-math.pi, math.pi)))
    assert ours.random() == ref.random()  # one draw, as every version so far


@pytest.mark.parametrize("mode", ["relative", "relative_either_way"])
def test_relative_goals_are_offsets_from_the_drawn_start(mode):
    cfg = rotate.RotateConfig(goal_yaw_range=(0.4, 0.8), goal_mode=mode)
    rng = np.random.default_rng(0)
    offsets = [_wrapped(_yaw_of(rotate.sample_goal(rng, cfg, yaw_quat(s))) - s) for s in rng.uniform(-3, 3, 400)]
    magnitudes = np.abs(offsets)
    assert magnitudes.min() >= 0.4 - 1e-12 and magnitudes.max() <= 0.8 + 1e-12
    negative = np.mean(np.asarray(offsets) < 0)
    assert negative == 0.0 if mode == "relative" else 0.4 < negative < 0.6


def test_a_bad_goal_mode_is_one_line_naming_the_field():
    with pytest.raises(ValueError, match=r"goal_mode must be one of \['absolute', 'relative', 'relative_either_way'\]"):
        rotate.RotateConfig(goal_mode="sideways")


@pytest.mark.needs_meshes
def test_relative_goal_of_the_env_is_set_from_its_accepted_attempt():
    env = gym.make(dexbench.env_id("cube"), collision="convex_hull", config=RELATIVE)
    for seed in range(5):
        env.reset(seed=seed)
        base = env.unwrapped
        offset = abs(_wrapped(_yaw_of(base.goal) - _yaw_of(base._start_quat)))
        assert 0.4 - 1e-9 <= offset <= 0.8 + 1e-9
    env.close()


@pytest.mark.needs_meshes
def test_the_vector_env_draws_relative_goals_as_the_single_env():
    names = ["cube", "mug", "cube"]
    venv = DexRotateVectorEnv(3, object_name=names, collision="convex_hull", config=RELATIVE, max_episode_steps=3)
    obs, _ = venv.reset(seed=11)
    for i, name in enumerate(names):
        env = gym.make(dexbench.env_id(name), collision="convex_hull", config=RELATIVE, max_episode_steps=3)
        single, _ = env.reset(seed=11 + i)
        assert single["desired_goal"].tobytes() == obs["desired_goal"][i].tobytes()
        env.close()
    venv.close()
