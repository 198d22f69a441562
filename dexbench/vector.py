"""Vector-env builders that assign objects to sub-envs the way the paper trains: each object its own envs."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Literal

import gymnasium as gym

from dexbench.objects import objects_of
from dexbench.registration import env_id

Wrapper = Callable[[gym.Env], gym.Env]


def assign_objects(split_or_ids: str | Sequence[str], num_envs: int | None = None) -> list[str]:
    """Object of each sub-env: every object gets ``num_envs / n_objects`` consecutive sub-envs.

    ``split_or_ids`` is a split name, one object name, or a list of object names (or ``DexRotate-*-v0``
    ids). ``num_envs`` defaults to one env per object and must be a multiple of the object count.
    """
    if isinstance(split_or_ids, str):
        names = objects_of(_strip_id(split_or_ids))
    else:
        names = objects_of([_strip_id(x) for x in split_or_ids])
    if len(set(names)) != len(names):
        raise ValueError("objects must be distinct")
    n = len(names) if num_envs is None else int(num_envs)
    if n < 1 or n % len(names):
        raise ValueError(f"num_envs ({n}) must be a positive multiple of the object count ({len(names)})")
    per_object = n // len(names)
    return [name for name in names for _ in range(per_object)]


def _strip_id(value: str) -> str:
    if value.startswith("DexRotate-") and value.rsplit("-", 1)[-1].startswith("v"):
        return value[len("DexRotate-") : value.rindex("-")]
    return value


def _env_fn(object_name: str, wrappers: Sequence[Wrapper], env_kwargs: dict[str, Any]) -> Callable[[], gym.Env]:
    def make() -> gym.Env:
        import dexbench  # noqa: F401  (registers the ids in a fresh worker process)

        env = gym.make(env_id(object_name), **env_kwargs)
        for wrap in wrappers:
            env = wrap(env)
        return env

    return make


def make_vec(
    split_or_ids: str | Sequence[str],
    num_envs: int | None = None,
    vectorization: Literal["async", "sync"] = "async",
    wrappers: Sequence[Wrapper] = (),
    seed: int | None = None,
    **env_kwargs: Any,
) -> gym.vector.VectorEnv:
    """A gymnasium vector env of single-object DexRotate envs (see :func:`assign_objects`).

    ``wrappers`` are applied to each sub-env in order (e.g. ``functools.partial(PointCloudObservation)``);
    ``env_kwargs`` go to every ``gymnasium.make`` (``collision``, ``reward_type``, ``config``...). With a
    ``seed`` the vector env is reset once with it (sub-env ``i`` gets ``seed + i``) and its action space is
    seeded, so everything after is deterministic. ``vector_env.dexbench_objects`` lists each sub-env's object.
    """
    if vectorization not in ("async", "sync"):
        raise ValueError(f"vectorization must be 'async' or 'sync', got {vectorization!r}")
    objects = assign_objects(split_or_ids, num_envs)
    fns = [_env_fn(name, tuple(wrappers), dict(env_kwargs)) for name in objects]
    vec_cls = gym.vector.AsyncVectorEnv if vectorization == "async" else gym.vector.SyncVectorEnv
    envs = vec_cls(fns)
    envs.dexbench_objects = tuple(objects)
    if seed is not None:
        envs.reset(seed=seed)
        envs.action_space.seed(seed)
    return envs


def make_sb3_vec_env(
    split_or_ids: str | Sequence[str],
    num_envs: int | None = None,
    vectorization: Literal["subproc", "dummy"] = "subproc",
    wrappers: Sequence[Wrapper] = (),
    seed: int | None = None,
    **env_kwargs: Any,
):
    """A Stable-Baselines3 ``VecEnv`` (``SubprocVecEnv`` or ``DummyVecEnv``) with the same assignment.

    Each sub-env is wrapped in SB3's ``Monitor`` (episode returns and ``is_success``); ``seed`` is passed to
    ``VecEnv.seed`` (sub-env ``i`` gets ``seed + i`` at the next reset). Needs ``stable-baselines3``.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vectorization not in ("subproc", "dummy"):
        raise ValueError(f"vectorization must be 'subproc' or 'dummy', got {vectorization!r}")
    objects = assign_objects(split_or_ids, num_envs)
    monitor = (lambda env: Monitor(env, info_keywords=("is_success",)),)
    fns = [_env_fn(name, (*wrappers, *monitor), dict(env_kwargs)) for name in objects]
    vec = SubprocVecEnv(fns, start_method="forkserver") if vectorization == "subproc" else DummyVecEnv(fns)
    vec.dexbench_objects = tuple(objects)
    if seed is not None:
        vec.seed(seed)
        vec.action_space.seed(seed)
    return vec
