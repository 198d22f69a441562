"""Bad actions, configs and API inputs to the envs are one-line errors, the same on every path."""

import gymnasium as gym
import numpy as np
import pytest
from hostile_helpers import _ArrayRaises, needs_meshes

import dexbench
from dexbench.env_settings import EnvSettings
from dexbench.eval import EvalSettings, PolicyError, evaluate
from dexbench.eval.sandbox import checked_action


@pytest.mark.parametrize(
    "action, words",
    [
        (_ArrayRaises(), "non-numeric"),
        ([10**400] * 20, "too large"),
        (np.ones(20) * (1 + 1j), "complex"),
        ([1 + 0j] * 20, "complex"),
        (np.ones(20, bool), "boolean"),
        (["a"] * 20, "non-numeric"),
    ],
)
def test_bad_actions_are_policy_errors(action, words):
    with pytest.raises(PolicyError, match=words):
        checked_action("p", action, (20,))


def test_huge_finite_actions_are_clipped_not_called_non_finite():
    action = checked_action("p", np.full(20, 1e308), (20,))
    assert np.all(action == 1.0) and np.all(np.isfinite(action.astype(np.float32)))
    with pytest.raises(PolicyError, match="non-finite"):
        checked_action("p", np.full(20, np.inf), (20,))


@pytest.mark.parametrize("value", [(-1e308, 1e308), (0.0, 1e7), (-1e6 - 1, 0.0)])
def test_huge_angle_ranges_are_config_errors(value):
    from dexbench.tasks.reorient import ReorientConfig
    from dexbench.tasks.rotate import RotateConfig

    with pytest.raises(ValueError, match="init_yaw_range"):
        RotateConfig(init_yaw_range=value)
    with pytest.raises(ValueError, match="goal_angle_range"):
        ReorientConfig(goal_angle_range=value)


@needs_meshes
def test_env_inputs_single_and_vector_agree():
    env = dexbench.DexHandEnv("cube", collision="convex_hull")
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(20))  # a raw env stepped before reset used to report success
    for seed in (True, False, 1.5, -1):
        with pytest.raises(TypeError, match="seed"):
            env.reset(seed=seed)
    vec = dexbench.DexHandVectorEnv(num_envs=2, object_name="cube", collision="convex_hull")
    for seed in (True, 1.5):
        with pytest.raises(TypeError, match="seed"):
            vec.reset(seed=seed)
    vec.close()
    env.reset(seed=3)
    env.step(np.zeros(20))
    with pytest.raises((TypeError, ValueError), match="max_episode_steps"):
        gym.make("DexRotate-cube-v2", collision="convex_hull", max_episode_steps=2.5)
    with pytest.raises(ValueError, match="max_episode_steps"):
        dexbench.DexHandVectorEnv(num_envs=1, object_name="cube", collision="convex_hull", max_episode_steps=2.5)


def test_task_spec_steps_must_be_integers():
    import dataclasses

    from dexbench.tasks import get_task

    with pytest.raises(ValueError, match="max_episode_steps"):
        dataclasses.replace(get_task("rotate"), max_episode_steps=2.5)


@needs_meshes
def test_api_conveniences():
    settings = EvalSettings(episodes=1, max_steps=2, env=EnvSettings(collision="convex_hull"))
    assert settings.make_kwargs() == {"collision": "convex_hull"}
    (record,) = evaluate("zero", "cube", settings)  # one name is one object, not five letters
    assert record["object"] == "cube" and len(record["asset_sha256"]) == 64
