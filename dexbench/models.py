"""Prepared assets -> compiled MuJoCo models, cached per process (one per object and collision mode)."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dexbench import hand
from dexbench.envs.config import CollisionMode
from dexbench.objects import ObjectSpec, get_object
from dexbench.scene import ObjectGeometry, build_model
from dexbench_assets import PipelineParams, PreparedAsset, prepare

#: World z (m) of the palm's upper surface under the object's nominal (x, y).
PALM_SURFACE_Z = 0.15

COLLISION_MODES: tuple[CollisionMode, ...] = ("coacd", "convex_hull")


@dataclass(frozen=True)
class ObjectModel:
    """A compiled scene for one object.

    Attributes:
        spec: the object.
        geometry: its prepared geometry and mass properties.
        model: the compiled ``MjModel`` (shared: never mutate it).
        spawn_pos: nominal spawn position of the object's centre of mass (before noise).
        asset_metadata: the prepared asset's metadata (source checksum, verified flag, hull counts, ...).
    """

    spec: ObjectSpec
    geometry: ObjectGeometry
    model: mujoco.MjModel
    spawn_pos: tuple[float, float, float]
    asset_metadata: dict[str, Any]


def geometry_from_asset(asset: PreparedAsset, spec: ObjectSpec) -> ObjectGeometry:
    """The scene's view of a prepared asset."""
    meta = asset.metadata
    return ObjectGeometry(
        name=spec.name,
        visual_mesh=Path(asset.visual_mesh),
        collision_meshes=tuple(Path(p) for p in asset.collision_meshes),
        geom_euler=tuple(float(v) for v in spec.geom_euler),
        mass=float(meta["mass"]),
        center_of_mass=tuple(float(v) for v in meta["center_of_mass"]),
        inertia=tuple(tuple(float(v) for v in row) for row in meta["inertia"]),
        bounds=tuple(tuple(float(v) for v in row) for row in meta["bounds"]),
    )


def spawn_position(geometry: ObjectGeometry, clearance: float) -> tuple[float, float, float]:
    """Nominal spawn point: above the palm with ``clearance`` under the object's lowest point (any yaw)."""
    z_min = float(geometry.body_frame_bounds()[0, 2])
    return (hand.OBJECT_XY[0], hand.OBJECT_XY[1], PALM_SURFACE_Z + clearance - z_min)


_CACHE: dict[tuple[str, str, float], ObjectModel] = {}
_LOCK = threading.Lock()


def object_model(name: str, collision: CollisionMode = "coacd", clearance: float = 0.005) -> ObjectModel:
    """The compiled scene for object ``name`` (prepares its asset first if needed); cached per process."""
    if collision not in COLLISION_MODES:
        raise ValueError(f"collision must be one of {COLLISION_MODES}, got {collision!r}")
    spec = get_object(name)
    key = (name, collision, float(clearance))
    with _LOCK:
        cached = _CACHE.get(key)
        if cached is not None:
            return cached
        asset = prepare(spec.mesh_request(), PipelineParams(collision=collision))
        geometry = geometry_from_asset(asset, spec)
        pos = spawn_position(geometry, clearance)
        model = build_model(geometry, pos)
        result = ObjectModel(spec, geometry, model, pos, dict(asset.metadata))
        _CACHE[key] = result
        return result


def clear_cache() -> None:
    """Forget every compiled model of this process (tests; after re-preparing assets)."""
    with _LOCK:
        _CACHE.clear()


def hand_joint_slices(model: mujoco.MjModel) -> tuple[slice, slice, slice, slice]:
    """qpos/qvel slices of the 24 hand joints and of the object's free joint, checked to be contiguous."""
    qpos_adr = np.array([model.joint(j).qposadr[0] for j in hand.JOINTS])
    dof_adr = np.array([model.joint(j).dofadr[0] for j in hand.JOINTS])
    n = len(hand.JOINTS)
    if not (np.array_equal(qpos_adr, np.arange(qpos_adr[0], qpos_adr[0] + n))
            and np.array_equal(dof_adr, np.arange(dof_adr[0], dof_adr[0] + n))):  # fmt: skip
        raise RuntimeError("hand joints are not contiguous in qpos/qvel; the hand model changed")
    obj = model.joint("object:joint")
    q0, d0 = int(obj.qposadr[0]), int(obj.dofadr[0])
    return (
        slice(int(qpos_adr[0]), int(qpos_adr[0]) + n),
        slice(int(dof_adr[0]), int(dof_adr[0]) + n),
        slice(q0, q0 + 7),
        slice(d0, d0 + 6),
    )
