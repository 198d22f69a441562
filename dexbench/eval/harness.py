"""The evaluation protocol: per object, E episodes for each of S seeds; success = success at the last step.

Work is split into units (object, seed), each run in a fresh env with its own seeds, so results do not
depend on how many processes run them (``jobs``) or in which order they finish.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from multiprocessing import get_all_start_methods, get_context
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from dexbench.envs.config import CollisionMode
from dexbench.eval.policy import load_policy_factory
from dexbench.registration import env_id

ObservationType = Literal["state", "point_cloud"]
OBSERVATION_TYPES: tuple[ObservationType, ...] = ("state", "point_cloud")


@dataclass(frozen=True)
class EvalSettings:
    """Evaluation protocol settings (defaults: the paper's).

    Attributes:
        seeds: evaluation seeds; each seed runs ``episodes`` episodes per object.
        episodes: episodes per seed and object.
        max_steps: steps per episode.
        collision: collision geometry of the envs.
        observation: ``state`` or ``point_cloud`` (adds :class:`~dexbench.PointCloudObservation`).
        num_points: points per cloud with ``point_cloud``.
        extra_env_kwargs: further ``gymnasium.make`` kwargs of every env (e.g. ``reward_type``); keep empty
            for leaderboard runs.
    """

    seeds: tuple[int, ...] = (0, 1, 2)
    episodes: int = 5
    max_steps: int = 100
    collision: CollisionMode = "coacd"
    observation: ObservationType = "state"
    num_points: int = 128
    extra_env_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and non-empty, got {self.seeds}")
        if self.episodes < 1 or self.max_steps < 1:
            raise ValueError("episodes and max_steps must be >= 1")
        if self.observation not in OBSERVATION_TYPES:
            raise ValueError(f"observation must be one of {OBSERVATION_TYPES}, got {self.observation!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        out = asdict(self)
        out["seeds"] = list(self.seeds)
        return out


def episode_seed(seed: int, episode: int) -> int:
    """Seed of ``env.reset`` for episode ``episode`` of evaluation seed ``seed``."""
    return int(seed) * 100_003 + int(episode)


def policy_seed(seed: int, object_name: str) -> int:
    """Seed handed to the policy factory for one (object, seed) unit (stable across runs and machines)."""
    return zlib.crc32(f"{object_name}:{seed}".encode())


def make_eval_env(object_name: str, settings: EvalSettings) -> gym.Env:
    """The env one unit runs in: ``DexRotate-<object>-v0`` (+ point clouds if asked)."""
    import dexbench  # noqa: F401  (registers ids in worker processes)
    from dexbench.wrappers import PointCloudObservation

    env = gym.make(
        env_id(object_name),
        collision=settings.collision,
        max_episode_steps=settings.max_steps,
        **settings.extra_env_kwargs,
    )
    if settings.observation == "point_cloud":
        env = PointCloudObservation(env, num_points=settings.num_points)
    return env


def evaluate_unit(policy_spec: str, object_name: str, seed: int, settings: EvalSettings) -> dict[str, Any]:
    """Run ``settings.episodes`` episodes of one object under one seed; raw counts and final errors."""
    env = make_eval_env(object_name, settings)
    policy = load_policy_factory(policy_spec)(env.observation_space, env.action_space, policy_seed(seed, object_name))
    successes = successes_any = drops = 0
    final_errors = []
    for episode in range(settings.episodes):
        obs, info = env.reset(seed=episode_seed(seed, episode))
        policy.reset()
        any_success = dropped = False
        for _ in range(settings.max_steps):
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            any_success |= bool(info["is_success"])
            dropped |= bool(info["dropped"])
            if terminated or truncated:
                break
        successes += bool(info["is_success"])
        successes_any += any_success
        drops += dropped
        final_errors.append(float(info["rotation_error"]))
    env.close()
    return {
        "object": object_name,
        "seed": int(seed),
        "episodes": settings.episodes,
        "successes": successes,
        "successes_any_step": successes_any,
        "drops": drops,
        "final_rotation_error": final_errors,
    }


def _init_worker() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def evaluate(
    policy_spec: str,
    objects: Sequence[str],
    settings: EvalSettings = EvalSettings(),
    jobs: int = 1,
    progress: Callable[[int, int], None] | bool = False,
) -> list[dict[str, Any]]:
    """Evaluate a policy on ``objects``; returns one record per object with its per-seed units, in order.

    ``progress=True`` shows a tqdm bar; a callable gets ``(done, total)`` after each unit.
    """
    load_policy_factory(policy_spec)  # fail fast on a bad spec, before starting workers
    units = [(name, seed) for name in objects for seed in settings.seeds]
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(units), desc="dexbench eval", unit="unit")

    def advance(done: int) -> None:
        if bar is not None:
            bar.update(1)
        elif callable(progress):
            progress(done, len(units))

    results: dict[tuple[str, int], dict[str, Any]] = {}
    if jobs <= 1:
        for i, (name, seed) in enumerate(units):
            results[(name, seed)] = evaluate_unit(policy_spec, name, seed, settings)
            advance(i + 1)
    else:
        ctx = get_context("forkserver" if "forkserver" in get_all_start_methods() else "spawn")  # no fork: threads
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker) as pool:
            futures = {pool.submit(evaluate_unit, policy_spec, n, s, settings): (n, s) for n, s in units}
            for i, future in enumerate(as_completed(futures)):
                results[futures[future]] = future.result()
                advance(i + 1)
    if bar is not None:
        bar.close()
    return [
        {"object": name, "env_id": env_id(name), "seeds": [_strip(results[(name, s)]) for s in settings.seeds]}
        for name in objects
    ]


def _strip(unit: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in unit.items() if k != "object"}


def score_matrix(per_object: list[dict[str, Any]], key: str = "successes") -> np.ndarray:
    """``(n_seeds, n_objects)`` matrix of per-seed rates of ``key`` (``successes``, ``drops``, ...)."""
    return np.array(
        [[unit[key] / unit["episodes"] for unit in entry["seeds"]] for entry in per_object], dtype=np.float64
    ).T
