"""Invariants every registered id must satisfy (in the style of dm_control's ``suite_test.py``).

For each hand, each task family, each of the 114 single-object ids and the multi-object ids: gymnasium's
``check_env``, seeded
determinism bit for bit (across env instances and across resets of one instance), no observation memory
shared between calls or with the simulator, a randomised initial state across seeds, finite values, and
the info contract. The fast tier runs them on ``collision="convex_hull"`` for every id (each asset is quick
to prepare); the ``coacd`` tier (``pytest -m coacd``) runs the single-object checks on CoACD geometry for its
objects (``tests/conftest.py``), preparing their assets.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dexbench import ALL_OBJECTS, HANDS, TASKS, env_id
from dexbench.registration import MULTI_ENVS

pytestmark = pytest.mark.needs_meshes
INFO_KEYS = {"is_success", "rotation_error", "dropped", "object"}
STEPS = 5


#: Every hand; the LEAP hand's model needs its source (``DEXBENCH_HAND_SOURCE``, the offline copy in CI).
HAND_PARAMS = [
    pytest.param(
        name,
        marks=pytest.mark.skipif(
            name == "leap"
            and not (Path(os.environ.get("DEXBENCH_HAND_SOURCE", "")) / "leap_hand" / "right_hand.xml").is_file(),
            reason="the LEAP hand's model: set DEXBENCH_HAND_SOURCE",
        ),
    )
    for name in HANDS
]


def _make(env_name: str, collision: str, task: str, hand: str = "shadow") -> gym.Env:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="the leap hand's model folder lacks")
        return gym.make(env_id(env_name, task), collision=collision, hand=hand)


def _rollout(env: gym.Env, seed: int) -> tuple[bytes, list[str]]:
    """Bytes of a seeded trajectory (observations, goals, rewards, infos) and the objects it visited."""
    actions = np.random.default_rng(seed).uniform(-1, 1, (STEPS, *env.action_space.shape)).astype(np.float32)
    obs, info = env.reset(seed=seed)
    parts, objects = [obs["observation"], obs["desired_goal"]], [info["object"]]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        parts += [obs["observation"], obs["achieved_goal"], np.array([reward, info["rotation_error"]])]
        assert not terminated and not truncated
    return np.concatenate(parts).tobytes(), objects


def _check_values(env: gym.Env, obs: dict, info: dict) -> None:
    u = env.unwrapped
    assert env.observation_space.contains(obs)
    assert all(np.isfinite(v).all() for v in obs.values())
    assert set(info) == INFO_KEYS and info["object"] == u.object_name
    assert isinstance(info["is_success"], bool) and np.isfinite(info["rotation_error"])
    assert 0.0 <= info["rotation_error"] <= np.pi
    for value in obs.values():  # the caller owns what it gets: nothing aliases the simulator's buffers
        for buffer in (u.data.qpos, u.data.qvel, u.data.mocap_quat, u.data.xquat):
            assert not np.shares_memory(value, buffer)


def _check_invariants(
    env_name: str, collision: str = "convex_hull", task: str = "rotate", hand: str = "shadow"
) -> None:
    env = _make(env_name, collision, task, hand)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*infinity")
        check_env(env.unwrapped, skip_render_check=True)  # also checks that no two calls share returned data
    first, objects = _rollout(env, seed=11)
    twin_bytes, twin_objects = _rollout(_make(env_name, collision, task, hand), seed=11)
    assert first == twin_bytes and objects == twin_objects, "same seed, another env instance: another trajectory"
    assert _rollout(env, seed=11)[0] == first, "a seeded reset does not fully re-seed the env"
    starts = [env.reset(seed=seed)[0] for seed in (1, 2)]
    assert not np.array_equal(starts[0]["observation"], starts[1]["observation"]), "initial state ignores the seed"
    assert not np.array_equal(starts[0]["desired_goal"], starts[1]["desired_goal"]), "goal ignores the seed"
    obs, info = env.reset(seed=3)
    _check_values(env, obs, info)
    for value in obs.values():
        value[:] = np.nan  # the caller may scribble on what it got: the env must not see it
    for _ in range(STEPS):
        step_obs, reward, _, _, info = env.step(env.action_space.sample())
        _check_values(env, step_obs, info)
        assert reward in (0.0, 1.0)
    env.close()


@pytest.mark.parametrize("hand", HAND_PARAMS)
@pytest.mark.parametrize("task", list(TASKS))
@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_single_object_id(name: str, task: str, hand: str) -> None:
    _check_invariants(name, task=task, hand=hand)


@pytest.mark.parametrize("hand", HAND_PARAMS)
@pytest.mark.parametrize("task", list(TASKS))
@pytest.mark.parametrize("label", sorted(MULTI_ENVS))
def test_multi_object_id(label: str, task: str, hand: str) -> None:
    _check_invariants(label, task=task, hand=hand)


@pytest.mark.coacd
@pytest.mark.parametrize("hand", HAND_PARAMS)
@pytest.mark.parametrize("task", list(TASKS))
def test_single_object_id_on_coacd(coacd_object: str, task: str, hand: str) -> None:
    _check_invariants(coacd_object, "coacd", task, hand)
