"""Batched observations, rotation errors and infos, bit-identical to N single ``DexRotateEnv`` calls.

The single env computes its rotation error with :func:`dexbench.rotations.quat_angle_scalar` (Python
floats). The same sums in the same order on float64 columns give the same bits; ``acos`` goes through
``math.acos`` per sub-env (numpy's ``arccos`` may be a SIMD approximation that differs in the last bit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dexbench.batched.pool import SimPool, copy_rows
from dexbench.layout import OBS_DIM, OBS_LAYOUT

#: Observation columns filled from each state slice (the single env concatenates them in this order).
HAND_QPOS = OBS_LAYOUT.hand_qpos.slice
HAND_QVEL = OBS_LAYOUT.hand_qvel.slice
OBJECT_QPOS = slice(OBS_LAYOUT.object_pos.start, OBS_LAYOUT.object_quat.stop)
OBJECT_QVEL = slice(OBS_LAYOUT.object_linvel.start, OBS_LAYOUT.object_angvel.stop)

#: Keys of every info dict, as the single env's ``_info``.
INFO_KEYS = ("is_success", "rotation_error", "dropped", "object")


def gather_state(pool: SimPool, goals: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Fresh observation arrays of every sub-env (``OBS_LAYOUT`` order) and each object's COM height.

    Every scene has the hand's layout (same state slices; checked when an object is loaded), so each
    object's batch contributes its rows with three gathers and the columns are assembled once.
    """
    n = pool.num_envs
    groups = pool.groups()
    if len(groups) == 1 and next(iter(groups.values())).size == n:
        ob = pool.batches[next(iter(groups))]
        qpos, qvel, height = ob.qpos, ob.qvel, ob.xipos[:, ob.sim.layout.body, 2]
    else:
        qpos, qvel, height = _gather_rows(pool, groups, n)
    parts = next(iter(pool.batches.values())).sim.slices if pool.batches else None
    observation = np.zeros((n, OBS_DIM))  # zeros for sub-envs never reset
    if parts is not None:
        observation[:, HAND_QPOS] = qpos[:, parts.hand_qpos]
        observation[:, HAND_QVEL] = qvel[:, parts.hand_qvel]
        observation[:, OBJECT_QPOS] = qpos[:, parts.object_qpos]
        observation[:, OBJECT_QVEL] = qvel[:, parts.object_qvel]
    quat = observation[:, OBS_LAYOUT.object_quat.slice].copy()
    return {"observation": observation, "achieved_goal": quat, "desired_goal": goals.copy()}, height


def _gather_rows(pool: SimPool, groups: dict[str, np.ndarray], n: int) -> tuple[np.ndarray, ...]:
    """qpos, qvel rows and object heights of every sub-env, from each object's batch."""
    first = next(iter(pool.batches.values()))
    qpos, qvel, height = np.zeros((n, first.qpos.shape[1])), np.zeros((n, first.qvel.shape[1])), np.zeros(n)
    for name, rows in groups.items():
        ob = pool.batches[name]
        copy_rows(qpos, ob.qpos, rows)
        copy_rows(qvel, ob.qvel, rows)
        copy_rows(height, ob.xipos[:, ob.sim.layout.body, 2], rows)
    return qpos, qvel, height


def rotation_error(achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """Per-row angle (rad) between quaternions, bit-identical to ``quat_angle_scalar`` row by row."""
    a0, a1, a2, a3 = achieved.T
    b0, b1, b2, b3 = desired.T
    dot = np.abs(a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3)
    norms = np.sqrt((a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3) * (b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3))
    ratio = dot / norms
    ratio = np.where(ratio < 1.0, ratio, 1.0)  # min(1.0, x) as Python evaluates it
    return np.array([2.0 * math.acos(v) for v in ratio.tolist()])


def batch_infos(
    angle: np.ndarray,
    height: np.ndarray,
    objects: Sequence[str],
    threshold: float,
    drop_height: float,
    mask: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Gymnasium vector infos (each key with its ``_key`` mask), as ``SyncVectorEnv`` merges single infos.

    ``mask`` (bool, (N,)) keeps only those sub-envs' entries; the others hold ``False``/``0.0``/``None`` as
    ``VectorEnv._add_info`` leaves them.
    """
    n = len(objects)
    mask = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    names = np.full(n, None, dtype=object)
    names[mask] = np.asarray(objects, dtype=object)[mask]
    values = {
        "is_success": (angle < threshold) & mask,
        "rotation_error": np.where(mask, angle, 0.0),
        "dropped": (height < drop_height) & mask,  # stages.dropped, vectorised
        "object": names,
    }
    infos: dict[str, np.ndarray] = {}
    for key in INFO_KEYS:
        infos[key], infos[f"_{key}"] = values[key], mask.copy()
    return infos


def single_obs(obs: dict[str, np.ndarray], index: int) -> dict[str, np.ndarray]:
    """Sub-env ``index``'s observation as the single env returns it (fresh arrays)."""
    return {key: np.array(value[index]) for key, value in obs.items()}


def single_info(infos: dict[str, np.ndarray], index: int) -> dict[str, object]:
    """Sub-env ``index``'s info dict with the single env's Python types."""
    return {
        "is_success": bool(infos["is_success"][index]),
        "rotation_error": float(infos["rotation_error"][index]),
        "dropped": bool(infos["dropped"][index]),
        "object": infos["object"][index],
    }
