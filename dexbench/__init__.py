"""dexbench: object generalization in dexterous in-hand manipulation (Shadow hand, 114 objects)."""

from dexbench.custom import register_object, register_persisted
from dexbench.envs.config import RotateConfig
from dexbench.envs.rotate import DexRotateEnv, ResetError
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

__version__ = "0.1.0"

__all__ = [
    "ALL_OBJECTS",
    "ENV_VERSION",
    "OBJECTS",
    "SPLITS",
    "TEST_OBJECTS",
    "TRAIN_OBJECTS",
    "DexRotateEnv",
    "ObjectSpec",
    "ResetError",
    "RotateConfig",
    "UnknownObjectError",
    "env_id",
    "get_object",
    "register_all",
    "register_object",
]

register_all()
register_persisted()
