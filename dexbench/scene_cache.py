"""Prepared assets -> compiled MuJoCo scenes, cached per process, and the per-object facts every env reads.

:func:`object_model` compiles one scene per object and collision mode; :func:`object_sim` derives, once per
object, what the single env and every vector backend read and write in that scene (state slices, the object's
indices, the control map, the spawn frame). Both kinds of env take these from here, so they cannot disagree.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, NamedTuple

import mujoco
import numpy as np

from dexbench import scene
from dexbench.dynamics import CURRENT, Dynamics
from dexbench.geometry import COLLISION_MODES, CollisionMode, ObjectGeometry, check_collision_mode, load_geometry
from dexbench.hands import HandSpec
from dexbench.hands.shadow import SHADOW
from dexbench.objects import ObjectSpec, get_object
from dexbench.tasks.base import SpawnFrame

__all__ = [
    "COLLISION_MODES",
    "ObjectIndices",
    "ObjectModel",
    "ObjectSim",
    "StateSlices",
    "clear_cache",
    "object_model",
    "object_sim",
    "state_slices",
]


@dataclass(frozen=True)
class ObjectModel:
    """A compiled scene for one object.

    Attributes:
        object_spec: the object (name, split, mesh facts).
        geometry: its prepared geometry and mass properties.
        model: the compiled ``MjModel`` (shared: never mutate it).
        hand: the hand of the scene.
    """

    object_spec: ObjectSpec
    geometry: ObjectGeometry
    model: mujoco.MjModel
    hand: HandSpec = SHADOW

    @property
    def asset_metadata(self) -> dict[str, Any]:
        """The prepared asset's metadata (source checksum, verified flag, hull counts, ...)."""
        return dict(self.geometry.metadata)


_CACHE: dict[tuple[str, str, Dynamics, str], ObjectModel] = {}
_SIMS: dict[tuple[str, str, float, Dynamics, str], ObjectSim] = {}
_LOCK = threading.Lock()


def object_model(
    name: str, collision: CollisionMode = "coacd", dynamics: Dynamics = CURRENT, hand: HandSpec = SHADOW
) -> ObjectModel:
    """The compiled scene of object ``name`` under an env version's ``dynamics``; cached per process.

    Prepares its asset first if needed.
    """
    check_collision_mode(collision)
    object_spec = get_object(name)
    key = (object_spec.name, collision, dynamics, hand.name)
    with _LOCK:
        cached = _CACHE.get(key)
        if cached is None:
            geometry = load_geometry(object_spec.name, collision, dynamics)
            cached = _CACHE[key] = ObjectModel(object_spec, geometry, scene.build_model(geometry, hand), hand)
        return cached


def clear_cache() -> None:
    """Forget every compiled model and loaded geometry of this process (tests; after re-preparing assets)."""
    from dexbench import geometry

    with _LOCK:
        _CACHE.clear()
        _SIMS.clear()
    geometry.clear_cache()


class StateSlices(NamedTuple):
    """Where the hand's and the object's joints live in ``qpos`` / ``qvel``."""

    hand_qpos: slice
    hand_qvel: slice
    object_qpos: slice
    object_qvel: slice


def _contiguous(adr: np.ndarray) -> bool:
    return bool(np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr))))


def state_slices(model: mujoco.MjModel, hand: HandSpec = SHADOW) -> StateSlices:
    """qpos/qvel slices of the 24 hand joints and of the object's free joint, checked to be contiguous."""
    qpos_adr = np.array([model.joint(j).qposadr[0] for j in hand.joints])
    dof_adr = np.array([model.joint(j).dofadr[0] for j in hand.joints])
    if not (_contiguous(qpos_adr) and _contiguous(dof_adr)):
        raise RuntimeError("hand joints are not contiguous in qpos/qvel; the hand model changed")
    obj = model.joint(scene.OBJECT_JOINT)
    q0, d0, n = int(obj.qposadr[0]), int(obj.dofadr[0]), len(hand.joints)
    return StateSlices(
        slice(int(qpos_adr[0]), int(qpos_adr[0]) + n),
        slice(int(dof_adr[0]), int(dof_adr[0]) + n),
        slice(q0, q0 + 7),
        slice(d0, d0 + 6),
    )


@dataclass(frozen=True)
class ObjectIndices:
    """Where one scene keeps the object: its free joint in ``qpos``, its body, its geoms, the goal marker.

    Attributes:
        qpos: slice of the object's free joint (position 3, quaternion 4) in ``qpos``.
        body: object body id.
        geoms: ids of the object's geoms.
        mocap: mocap index of the goal marker.
    """

    qpos: slice
    body: int
    geoms: np.ndarray
    mocap: int


@dataclass(frozen=True)
class ObjectSim:
    """One object's compiled scene and the indices and constants every env reads and writes in it.

    Attributes:
        name: object name.
        object_model: the compiled scene and prepared geometry (shared per process; never mutated).
        slices: qpos/qvel slices of the hand joints and of the object's free joint.
        indices: where the scene keeps the object (free joint, body, geoms, goal marker).
        ctrl_center: centre of each actuator's control range (the zero action).
        ctrl_half: half width of each actuator's control range.
        spawn: the spawn frame the task's pose sampler starts from (nominal spawn point, bounding box).
        marker_pos: where the goal marker is put at reset (beside the nominal spawn point).
    """

    name: str
    object_model: ObjectModel
    slices: StateSlices
    indices: ObjectIndices
    ctrl_center: np.ndarray
    ctrl_half: np.ndarray
    spawn: SpawnFrame
    marker_pos: np.ndarray

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled model (shared: never mutate it)."""
        return self.object_model.model

    @property
    def spawn_pos(self) -> tuple[float, float, float]:
        """Nominal spawn position of the object's centre of mass (world, unrotated, before noise)."""
        return self.spawn.position

    def ctrl(self, actions: np.ndarray) -> np.ndarray:
        """Controls of (batches of) actions: ``centre + clip(a, -1, 1) * half_range`` per actuator."""
        return self.ctrl_center + np.clip(actions, -1.0, 1.0) * self.ctrl_half


def _derive_sim(obj: ObjectModel, spawn_clearance: float) -> ObjectSim:
    m, hand = obj.model, obj.hand
    act_ids = np.array([m.actuator(a).id for a in hand.actuators])
    if not np.array_equal(act_ids, np.arange(hand.action_dim)):
        raise RuntimeError(f"actuator order differs from the {hand.name} hand spec's; the hand model changed")
    lo, hi = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
    slices = state_slices(m, hand)
    body = m.body(scene.OBJECT_BODY).id
    indices = ObjectIndices(
        qpos=slices.object_qpos,
        body=body,
        geoms=np.flatnonzero(m.geom_bodyid == body),
        mocap=int(m.body_mocapid[m.body(scene.TARGET_BODY).id]),
    )
    geometry = obj.geometry
    lo_b, hi_b = np.asarray(geometry.bounds[0]), np.asarray(geometry.bounds[1])
    box = np.array([[x, y, z] for x in (lo_b[0], hi_b[0]) for y in (lo_b[1], hi_b[1]) for z in (lo_b[2], hi_b[2])])
    spawn = SpawnFrame(geometry.spawn_position(spawn_clearance, hand.palm_point), geometry.mesh_to_body(box),
                       hand.palm_surface_z)  # fmt: skip
    return ObjectSim(
        name=obj.object_spec.name,
        object_model=obj,
        slices=slices,
        indices=indices,
        ctrl_center=(hi + lo) / 2.0,
        ctrl_half=(hi - lo) / 2.0,
        spawn=spawn,
        marker_pos=np.asarray(spawn.position) + np.asarray(hand.goal_marker_offset),
    )


def object_sim(
    name: str, collision: CollisionMode, spawn_clearance: float, dynamics: Dynamics = CURRENT, hand: HandSpec = SHADOW
) -> ObjectSim:
    """The :class:`ObjectSim` of ``name`` on ``hand`` (compiles its scene on first use in this process); cached."""
    obj = object_model(name, collision, dynamics, hand)
    key = (obj.object_spec.name, collision, float(spawn_clearance), dynamics, hand.name)
    with _LOCK:
        sim = _SIMS.get(key)
        if sim is None:
            sim = _SIMS[key] = _derive_sim(obj, spawn_clearance)
        return sim
