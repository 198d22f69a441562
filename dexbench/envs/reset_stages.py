"""The reset of a dexbench env in stages, as functions a batched env can reproduce exactly.

One reset (``DexHandEnv.reset``) is, for the env's task family ``task``::

    for attempt in range(config.max_reset_attempts):
        sample = task.sample_pose(rng, config, spawn_frame)      # the task's per-attempt draws
        mj_resetData(model, data)
        if place_object(model, data, indices, sample, config):    # pose + penetration lift
            settle(model, data, ctrl_center, config)              # zero action, settle_steps control steps
            if settled(data, indices, config):                    # finite, not dropped, not penetrating
                break
    goal = task.sample_goal(rng, config, sample.quat)            # the task's goal draws
    finish(model, data, indices, goal, marker_pos)                # goal marker, mj_forward

The RNG draw order on the env's ``np_random`` is the task's (part of its env version's contract; each task
module's docstring states it: :mod:`dexbench.tasks.rotate`, :mod:`dexbench.tasks.reorient`). A rejected attempt
has made its draws and the next attempt draws afresh. The spawn point is a reset-time value
(:class:`~dexbench.tasks.base.SpawnFrame`, from the prepared geometry); the compiled model holds a placeholder.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dexbench.scene_cache import ObjectIndices
from dexbench.tasks.base import AttemptSample, TaskConfig

#: Most lifts tried to move a spawned object out of penetration before the attempt is rejected.
MAX_LIFTS = 10
#: An attempt is accepted only if, after the settle steps, the object penetrates the hand by at most this share
#: of ``max_penetration``: the margin keeps the documented limit after ``reset`` whatever the engine version's
#: contact dynamics (the accepted state's final ``mj_forward`` sees contacts one substep later).
SETTLED_PENETRATION_SHARE = 0.8


def penetration_depth(data: mujoco.MjData, object_geoms: np.ndarray) -> float:
    """Deepest penetration (m, >= 0) between the object and anything else in the current contacts."""
    if data.ncon == 0:
        return 0.0
    geoms = data.contact.geom[: data.ncon]
    involved = np.isin(geoms, object_geoms).any(axis=1)
    dist = data.contact.dist[: data.ncon][involved]
    return float(max(0.0, -dist.min())) if dist.size else 0.0


def place_object(
    model: mujoco.MjModel, data: mujoco.MjData, indices: ObjectIndices, sample: AttemptSample, config: TaskConfig
) -> bool:
    """Put the object at the sampled pose and lift it out of any penetration deeper than the tolerance.

    Each lift raises the object by the current depth plus ``spawn_clearance`` and runs ``mj_forward``;
    False after :data:`MAX_LIFTS` forward passes without an accepted pose.
    """
    data.qpos[indices.qpos] = np.concatenate([sample.position, sample.quat])
    for _ in range(MAX_LIFTS):
        mujoco.mj_forward(model, data)
        depth = penetration_depth(data, indices.geoms)
        if depth <= config.max_penetration:
            return True
        data.qpos[indices.qpos.start + 2] += depth + config.spawn_clearance
    return False


def settle(model: mujoco.MjModel, data: mujoco.MjData, ctrl_center: np.ndarray, config: TaskConfig) -> None:
    """Hold the zero action (actuator centres) for ``settle_steps`` control steps."""
    data.ctrl[:] = ctrl_center
    for _ in range(config.settle_steps):
        mujoco.mj_step(model, data, nstep=config.n_substeps)


def dropped(data: mujoco.MjData, indices: ObjectIndices, config: TaskConfig) -> bool:
    """Whether the object's centre of mass is below ``drop_height``."""
    return bool(data.xipos[indices.body, 2] < config.drop_height)


def settled(data: mujoco.MjData, indices: ObjectIndices, config: TaskConfig, depth_check: bool = True) -> bool:
    """Accept an attempt: finite state, not dropped, and the object no deeper in the hand than the limit allows.

    The penetration is read from the contacts of the last settle substep and must be at most
    :data:`SETTLED_PENETRATION_SHARE` of ``max_penetration``. Placement keeps the object within
    ``max_penetration`` of the hand, but the settle steps can press it deeper for a moment (it lands while the
    fingers move to the zero action): such an attempt is rejected, so the documented limit holds after
    ``reset`` with a margin. ``depth_check=False`` (env versions before v2) skips that last test.
    """
    finite = bool(np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all())
    if not finite or dropped(data, indices, config):
        return False
    if not depth_check:
        return True
    return penetration_depth(data, indices.geoms) <= SETTLED_PENETRATION_SHARE * config.max_penetration


def finish(
    model: mujoco.MjModel, data: mujoco.MjData, indices: ObjectIndices, goal: np.ndarray, marker_pos: np.ndarray
) -> None:
    """Pose the goal marker (``goal`` orientation at ``marker_pos``) and recompute the derived quantities."""
    data.mocap_pos[indices.mocap] = marker_pos
    data.mocap_quat[indices.mocap] = goal
    mujoco.mj_forward(model, data)
