"""dexbench: object generalization in dexterous in-hand manipulation (Shadow hand, 114 objects).

Example::

    import gymnasium as gym
    import dexbench

    gym.register_envs(dexbench)                    # registers the ids; keeps linters from flagging the import
    env = gym.make("DexRotate-mug-v2")             # or "dexbench:DexRotate-mug-v2" without the import
    obs, info = env.reset(seed=0)
    for _ in range(100):                           # 100 steps per episode, never terminated
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    print(info["is_success"], info["rotation_error"])

    envs = gym.make_vec("DexRotate-Train-v2", num_envs=8)    # batched: sub-envs step in one call

Ids: ``dexbench.env_id(name, task)`` gives ``DexRotate-<object>-v2`` (a goal yaw, the paper's task) or
``DexReorient-<object>-v2`` (a goal in SO(3)) for each of :data:`ALL_OBJECTS` (114), split into
:data:`TRAIN_OBJECTS` (85) and :data:`TEST_OBJECTS` (29); ``DexRotate-Train-v2``, ``-Test-v2`` and ``-All-v2``
switch object at reset. Task families: :data:`TASKS`. A first use of an object prepares its mesh (fetched,
verified, decomposed and cached; see ``dexbench assets --help``). Evaluate a policy with ``dexbench eval``.

``import dexbench`` is cheap and writes nothing: it registers the gymnasium ids (strings only) and loads the
env classes, MuJoCo and the asset pipeline on first use of the names below (PEP 562 lazy attributes).
Custom objects saved by ``dexbench assets add`` are registered at import by :func:`register_persisted`, which
only reads the registry file (a bad file or entry is skipped with a warning naming the file, never fatal).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from dexbench import presets
from dexbench._version import __version__
from dexbench.hands import HANDS
from dexbench.layout import OBS_LAYOUT
from dexbench.objects import (
    ALL_OBJECTS,
    OBJECTS,
    SPLITS,
    TEST_OBJECTS,
    TRAIN_OBJECTS,
    ObjectSpec,
    UnknownObjectError,
    get_object,
)
from dexbench.registration import ENV_VERSION, env_id, register_all
from dexbench.tasks import TASKS, TaskSpec, get_task

if TYPE_CHECKING:
    from dexbench.custom import register_object, register_persisted
    from dexbench.env_settings import EnvSettings
    from dexbench.envs.hand_env import DexHandEnv, DexRotateEnv, ResetError
    from dexbench.envs.multi import DexHandMultiEnv, DexRotateMultiEnv
    from dexbench.tasks.reorient import ReorientConfig
    from dexbench.tasks.rotate import RotateConfig
    from dexbench.vector.builders import assign_objects, make_sb3_vec_env, make_vec
    from dexbench.vector.env import DexHandVectorEnv, DexRotateVectorEnv
    from dexbench.vector.point_cloud import BatchedPointCloudObservation
    from dexbench.wrappers.point_cloud import PointCloudObservation, PointCloudSettings

#: Public names loaded on first access, and the module each comes from.
_LAZY = {
    "EnvSettings": "dexbench.env_settings",
    "DexHandEnv": "dexbench.envs.hand_env",
    "DexRotateEnv": "dexbench.envs.hand_env",
    "ResetError": "dexbench.envs.hand_env",
    "DexHandMultiEnv": "dexbench.envs.multi",
    "DexRotateMultiEnv": "dexbench.envs.multi",
    "RotateConfig": "dexbench.tasks.rotate",
    "ReorientConfig": "dexbench.tasks.reorient",
    "PointCloudObservation": "dexbench.wrappers.point_cloud",
    "PointCloudSettings": "dexbench.wrappers.point_cloud",
    "DexHandVectorEnv": "dexbench.vector.env",
    "DexRotateVectorEnv": "dexbench.vector.env",
    "BatchedPointCloudObservation": "dexbench.vector.point_cloud",
    "assign_objects": "dexbench.vector.builders",
    "make_sb3_vec_env": "dexbench.vector.builders",
    "make_vec": "dexbench.vector.builders",
    "register_object": "dexbench.custom",
    "register_persisted": "dexbench.custom",
}

__all__ = [
    "ALL_OBJECTS",
    "ENV_VERSION",
    "HANDS",
    "OBJECTS",
    "OBS_LAYOUT",
    "SPLITS",
    "TASKS",
    "TEST_OBJECTS",
    "TRAIN_OBJECTS",
    "BatchedPointCloudObservation",
    "DexHandEnv",
    "DexHandMultiEnv",
    "DexHandVectorEnv",
    "DexRotateEnv",
    "DexRotateMultiEnv",
    "DexRotateVectorEnv",
    "EnvSettings",
    "ObjectSpec",
    "PointCloudObservation",
    "PointCloudSettings",
    "ReorientConfig",
    "ResetError",
    "RotateConfig",
    "TaskSpec",
    "UnknownObjectError",
    "__version__",
    "assign_objects",
    "env_id",
    "get_object",
    "get_task",
    "make_sb3_vec_env",
    "make_vec",
    "presets",
    "register_all",
    "register_object",
    "register_persisted",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'dexbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


register_all()
importlib.import_module("dexbench.custom").register_persisted()  # read only; never raises
