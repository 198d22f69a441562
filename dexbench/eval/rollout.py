"""The episode runners of one unit (run, object): one env after another, lockstep envs, or a batched vector env.

Episode ``e`` on an object is reset with the protocol's fixed seed (:func:`~dexbench.eval.protocol.episode_seed`)
whatever the run, so a unit's result does not depend on where or when it runs. Success = success at the last step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from dexbench.eval.policy import Policy
from dexbench.eval.protocol import episode_seeds
from dexbench.eval.provenance import asset_sha256
from dexbench.eval.sandbox import PolicyLike, checked_action, guarded, make_policy, policy_label
from dexbench.eval.settings import EvalSettings, make_eval_env


def evaluate_unit(policy: PolicyLike, run: int, object_name: str, settings: EvalSettings) -> dict[str, Any]:
    """Run ``settings.episodes`` episodes of one run on one object; raw counts and final errors.

    A policy with ``act_batch`` runs the episodes side by side, one batched call per step for all of them: as
    the sub-envs of one :class:`~dexbench.DexHandVectorEnv` of the task when it is available, else in
    lockstep over one env per episode (the same calls, the same results). Others run the episodes one after
    the other in a single env. The choice depends only on the policy, never on ``jobs``.
    """
    label, seeds = policy_label(policy), episode_seeds(object_name, settings.episodes)
    envs = [make_eval_env(object_name, settings) for _ in seeds]
    try:
        agent = make_policy(policy, envs[0], run, object_name)
        if not callable(getattr(agent, "act_batch", None)):
            episodes = [_episode(agent, envs[0], seed, settings.max_steps, label) for seed in seeds]
        elif vector_env_class() is not None:
            episodes = _vector_episodes(agent, object_name, settings, seeds, label)
        else:
            episodes = _batched_episodes(agent, LockstepEnvs(envs), seeds, label)
        digest = asset_sha256(envs[0])
    finally:
        for env in envs:
            env.close()
    return {**_unit_record(run, settings.episodes, episodes), "asset_sha256": digest}


def vector_env_class() -> Any:
    """``DexHandVectorEnv``, or ``None`` when the batched backend cannot be imported."""
    try:
        from dexbench import DexHandVectorEnv
    except ImportError:
        return None
    return DexHandVectorEnv


class LockstepEnvs:
    """One env per episode stepped together: the vector env's interface (``Disabled`` autoreset) in Python."""

    def __init__(self, envs: list[gym.Env]) -> None:
        self.envs = envs
        self.single_action_space = envs[0].action_space

    @staticmethod
    def _stack(items: list[Any]) -> Any:
        if isinstance(items[0], dict):
            return {k: np.stack([item[k] for item in items]) for k in items[0]}
        return np.stack(items)

    def reset(self, seed: list[int]) -> tuple[Any, dict[str, np.ndarray]]:
        """Reset env ``i`` with ``seed[i]``."""
        results = [env.reset(seed=s) for env, s in zip(self.envs, seed, strict=True)]
        return self._stack([r[0] for r in results]), self._infos([r[1] for r in results])

    def step(self, actions: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step every env with its row of ``actions``."""
        results = [env.step(a) for env, a in zip(self.envs, actions, strict=True)]
        return (
            self._stack([r[0] for r in results]),
            np.array([r[1] for r in results]),
            np.array([r[2] for r in results]),
            np.array([r[3] for r in results]),
            self._infos([r[4] for r in results]),
        )

    @staticmethod
    def _infos(infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
        keys = ("is_success", "dropped", "rotation_error")
        return {k: np.array([info[k] for info in infos]) for k in keys if k in infos[0]}


def _vector_episodes(
    agent: Policy, object_name: str, settings: EvalSettings, seeds: list[int], label: str
) -> list[tuple[bool, bool, bool, float]]:
    vec = vector_env_class()(
        num_envs=len(seeds),
        task=settings.task,
        object_name=object_name,
        max_episode_steps=settings.max_steps,
        nthread=1,
        autoreset_mode="Disabled",
        **settings.make_kwargs(),
    )
    if settings.observation == "point_cloud":
        from dexbench.vector.point_cloud import BatchedPointCloudObservation

        vec = BatchedPointCloudObservation(vec, settings=settings.point_cloud)
    try:
        return _batched_episodes(agent, vec, seeds, label)
    finally:
        vec.close()


def _batched_episodes(agent: Policy, vec: Any, seeds: list[int], label: str) -> list[tuple[bool, bool, bool, float]]:
    """All episodes of a unit at once: sub-env ``i`` is reset with ``seeds[i]``, one ``act_batch`` per step."""
    obs, info = vec.reset(seed=seeds)
    guarded(label, "reset()", agent.reset)
    n = len(seeds)
    any_success, dropped, done = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    while not done.all():
        actions = checked_action(
            label, guarded(label, "act_batch()", agent.act_batch, obs), (n, *vec.single_action_space.shape)
        )
        obs, _, terminated, truncated, info = vec.step(actions.astype(vec.single_action_space.dtype))
        any_success |= info["is_success"].astype(bool)
        dropped |= info["dropped"].astype(bool)
        done |= terminated | truncated
    return [
        (bool(info["is_success"][i]), bool(any_success[i]), bool(dropped[i]), float(info["rotation_error"][i]))
        for i in range(n)
    ]


def _unit_record(run: int, n_episodes: int, episodes: list[tuple[bool, bool, bool, float]]) -> dict[str, Any]:
    return {
        "run": int(run),
        "episodes": n_episodes,
        "successes": sum(e[0] for e in episodes),
        "successes_any_step": sum(e[1] for e in episodes),
        "drops": sum(e[2] for e in episodes),
        "final_rotation_error": [e[3] for e in episodes],
    }


def _episode(agent: Policy, env: gym.Env, seed: int, max_steps: int, label: str) -> tuple[bool, bool, bool, float]:
    obs, info = env.reset(seed=seed)
    guarded(label, "reset()", agent.reset)
    any_success = dropped = False
    for _ in range(max_steps):
        action = checked_action(label, guarded(label, "act()", agent.act, obs), env.action_space.shape)
        obs, _, terminated, truncated, info = env.step(action.astype(env.action_space.dtype))
        any_success |= bool(info["is_success"])
        dropped |= bool(info["dropped"])
        if terminated or truncated:
            break
    return bool(info["is_success"]), any_success, dropped, float(info["rotation_error"])


def preflight(policies: Sequence[PolicyLike], object_name: str, settings: EvalSettings) -> None:
    """Load every run's policy and take one action on ``object_name``: fail before any long work."""
    env = make_eval_env(object_name, settings)
    try:
        obs, _ = env.reset(seed=episode_seeds(object_name, 1)[0])
        for run, policy in enumerate(policies):
            agent = make_policy(policy, env, run, object_name)
            label = policy_label(policy)
            guarded(label, "reset()", agent.reset)
            checked_action(label, guarded(label, "act()", agent.act, obs), env.action_space.shape)
    finally:
        env.close()


__all__ = ["LockstepEnvs", "evaluate_unit", "preflight", "vector_env_class"]
