"""Register every ``<Task>-<object>-v<N>`` id from data: one loop over task families x objects.

Registering is cheap (no asset, no MuJoCo; kwargs are plain JSON): ``import dexbench`` does it for the 114
benchmark objects and the multi-object ids of every family in :data:`dexbench.tasks.TASKS`, then for the
custom objects saved by ``dexbench assets add`` (:func:`dexbench.register_persisted`).

Conventions:

- ``gymnasium.register_envs(dexbench)`` after ``import dexbench`` says why the import is there (linters flag
  a bare unused import); it does nothing else.
- ``gymnasium.make("dexbench:DexRotate-cube-v2")`` imports dexbench first (gymnasium's ``module:id`` form),
  so a script or a config file needs no import at all.
- Namespace: none. The ids stay un-namespaced (``DexRotate-cube-v2``, as Gymnasium-Robotics' and ManiSkill's
  are): every id starts with its family's ``Dex<Family>-`` prefix, which no other package registers, and the
  id is what result files, policy cards and the leaderboard record, so one spelling per env keeps them
  comparable. ``dexbench:`` is the package qualifier where one is wanted.
- Vector envs: every id has a ``vector_entry_point`` (the batched :class:`dexbench.DexHandVectorEnv`).
  ``gymnasium.make_vec(id, n)`` builds it; gymnasium refuses ``wrappers=[...]`` with that mode, so wrap the
  vector env instead (``gymnasium.wrappers.vector.*``), or pass ``vectorization_mode="sync"`` (or
  ``"async"``) to get per-sub-env ``wrappers`` on ``n`` single envs.
"""

from __future__ import annotations

import gymnasium as gym

from dexbench.objects import ALL_OBJECTS
from dexbench.tasks import DEFAULT_TASK, TASKS, TaskSpec, get_task

#: Version of every DexRotate id (each family's version is ``dexbench.tasks.get_task(name).version``).
ENV_VERSION = TASKS[DEFAULT_TASK].version
#: Control steps per episode of every family (the time limit).
MAX_EPISODE_STEPS = TASKS[DEFAULT_TASK].max_episode_steps
ENTRY_POINT = "dexbench.envs.hand_env:DexHandEnv"
MULTI_ENTRY_POINT = "dexbench.envs.multi:DexHandMultiEnv"
#: ``gymnasium.make_vec(id, num_envs=N)`` builds this batched env (imported only when ``make_vec`` is called).
VECTOR_ENTRY_POINT = "dexbench.vector.env:DexHandVectorEnv"
#: Multi-object ids and the split each one covers.
MULTI_ENVS = {"Train": "train", "Test": "test", "All": "all"}


def env_id(object_name: str, task: str | TaskSpec = DEFAULT_TASK, version: int | None = None) -> str:
    """The gymnasium id of ``task`` on ``object_name`` (or a multi-object label: Train, Test, All).

    ``version`` defaults to the family's current version: ``env_id("cube", "reorient") == "DexReorient-cube-v2"``.
    """
    return get_task(task).env_id(object_name, version)


def _register(entry_point: str, spec: TaskSpec, label: str, kwargs: dict, past: bool = True) -> list[str]:
    """Register ``label``'s id of every makeable version of ``spec`` (``past=False``: the current one only).

    The current version's id has the vector entry point.
    Each id's kwargs carry what the id fixes (``_registered``): ``make`` kwargs contradicting it are refused.
    """
    ids = []
    for version in spec.dynamics if past else (spec.version,):
        env = spec.env_id(label, version)
        ids.append(env)
        if env in gym.registry:
            continue
        current = version == spec.version
        fixed = {**kwargs, **({} if current else {"version": version})}
        gym.register(
            id=env,
            entry_point=entry_point,
            vector_entry_point=VECTOR_ENTRY_POINT if current else None,
            max_episode_steps=spec.max_episode_steps,
            kwargs={
                "task": spec.name,
                **fixed,
                "_registered": {"id": env, "task": spec.name, "version": version, **kwargs},
            },
        )
    return ids


def register_object_envs(object_name: str, past: bool = False) -> list[str]:
    """Register ``<Task>-<object_name>-v<N>`` of every task family (idempotent); the ids.

    ``past``: also every makeable past version (the benchmark objects' released ids; a custom object has only
    the current version's).
    """
    return [
        i
        for spec in TASKS.values()
        for i in _register(ENTRY_POINT, spec, object_name, {"object_name": object_name}, past)
    ]


def register_all() -> list[str]:
    """Register every family's ids (all makeable versions) of the 114 benchmark objects and of the splits."""
    ids = [i for name in ALL_OBJECTS for i in register_object_envs(name, past=True)]
    for spec in TASKS.values():
        for label, split in MULTI_ENVS.items():
            ids += _register(MULTI_ENTRY_POINT, spec, label, {"objects": split})
    return ids
