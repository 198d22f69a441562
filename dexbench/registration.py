"""Register every ``DexRotate-<object>-v0`` id from data (one loop; kwargs are plain JSON)."""

from __future__ import annotations

import gymnasium as gym

from dexbench.objects import ALL_OBJECTS

ENV_VERSION = 0
MAX_EPISODE_STEPS = 100
ENTRY_POINT = "dexbench.envs.rotate:DexRotateEnv"
MULTI_ENTRY_POINT = "dexbench.envs.multi:DexRotateMultiEnv"
#: ``DexRotateEasy-<object>-v0``: an easier variant for learning checks on a CPU budget. The object starts at
#: yaw 0 and the goal is a yaw in [0.3, 0.5] rad: always a short turn the same way, so the all-zeros policy
#: almost never succeeds but a learner can. Not part of the benchmark protocol.
EASY_FAMILY = "DexRotateEasy"
EASY_CONFIG = {"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.3, 0.5]}
#: Multi-object ids and the split each one covers.
MULTI_ENVS = {"Train": "train", "Test": "test", "All": "all"}


def env_id(object_name: str, version: int = ENV_VERSION) -> str:
    """The gymnasium id of the rotate task on ``object_name``."""
    return f"DexRotate-{object_name}-v{version}"


def register_rotate_env(object_name: str) -> str:
    """Register ``DexRotate-<object_name>-v0`` (idempotent) and return its id."""
    env = env_id(object_name)
    if env not in gym.registry:
        gym.register(
            id=env,
            entry_point=ENTRY_POINT,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"object_name": object_name},
        )
    return env


def register_all() -> list[str]:
    """Register the ids of all 114 benchmark objects and the multi-object ids over the splits."""
    ids = [register_rotate_env(name) for name in ALL_OBJECTS]
    for name in ALL_OBJECTS:
        easy = f"{EASY_FAMILY}-{name}-v{ENV_VERSION}"
        if easy not in gym.registry:
            gym.register(id=easy, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS,
                         kwargs={"object_name": name, "config": EASY_CONFIG})  # fmt: skip
        ids.append(easy)
    for label, split in MULTI_ENVS.items():
        env = env_id(label)
        if env not in gym.registry:
            gym.register(
                id=env, entry_point=MULTI_ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS, kwargs={"objects": split}
            )
        ids.append(env)
    return ids
