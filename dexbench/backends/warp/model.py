"""One MuJoCo model for every object of a vector env, and the per-world rows that make world ``w`` run its object.

Layout of the collision geometry: the compiled model is the hand scene of the object with the most convex
pieces (``K`` of them), so the object body carries ``K`` mesh geoms ``object:hull000 ..``. Every other
object's pieces are stored as mesh assets only (no geom; compiled with convex inertia so MuJoCo keeps their
convex hull graphs, vertices equal to their own scene's to float32 rounding). Each world points its ``K``
piece geoms at its object's meshes through batched ``geom_dataid``; an object with fewer pieces pads the rest
with ``geom_dataid = -1``, which MuJoCo Warp treats as absent in that world (culled in the broadphase, never
collided). Padding costs no geometry (no piece is merged or capped), only broadphase work: every world tests
``K`` piece slots against the hand.

The per-world rows are taken from each object's own compiled scene (so they are the CPU backend's values):
``geom_dataid``, ``geom_size``, ``geom_aabb``, ``geom_rbound``, ``geom_pos``, ``geom_quat`` of the piece
geoms; ``body_mass``, ``body_inertia``, ``body_ipos``, ``body_iquat``, ``body_subtreemass``,
``body_invweight0`` of every body and ``dof_invweight0`` (the object's differ per object). Per-object tables
live on the device; a reset gathers each world's rows from its object index.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from dexbench import scene
from dexbench.scene_cache import ObjectSim

#: Model fields set per world (MuJoCo Warp's batched ``*`` fields).
GEOM_FIELDS = ("geom_dataid", "geom_size", "geom_aabb", "geom_rbound", "geom_pos", "geom_quat")
BODY_FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass", "body_invweight0")
DOF_FIELDS = ("dof_invweight0",)
WORLD_FIELDS = GEOM_FIELDS + BODY_FIELDS + DOF_FIELDS
PIECE = "object:hull{:03d}"
STORED = "stored:{}:{:03d}"


def piece_count(sim: ObjectSim) -> int:
    """Convex pieces of ``sim``'s object (mesh geoms named ``object:hullNNN``)."""
    model = sim.model
    return sum(1 for g in sim.indices.geoms.tolist() if model.geom(g).name.startswith("object:hull"))


def _host_rows(model: mujoco.MjModel, field: str) -> np.ndarray:
    """``field`` of a host model in MuJoCo Warp's per-world layout (one world, no leading axis)."""
    value = np.array(getattr(model, field))
    if field == "geom_aabb":
        return value.reshape(model.ngeom, 2, 3)
    if field == "body_invweight0":
        return value.reshape(model.nbody, 2)
    return value


@dataclass(frozen=True)
class ObjectRows:
    """One object's per-world rows (``WORLD_FIELDS`` -> array in the world model's layout)."""

    name: str
    pieces: int
    rows: dict[str, np.ndarray]


class WorldModel:
    """The shared host model of ``sims``' objects and each object's per-world rows.

    Args:
        sims: the objects (one scene each, all with the same hand); order fixes the object indices.
    """

    def __init__(self, sims: Sequence[ObjectSim]) -> None:
        if not sims:
            raise ValueError("a world model needs at least one object")
        self.sims = list(sims)
        self.names = [s.name for s in self.sims]
        self.index = {name: i for i, name in enumerate(self.names)}
        counts = [piece_count(s) for s in self.sims]
        template = self.sims[int(np.argmax(counts))]
        self.pieces = max(counts)
        hand = template.object_model.hand
        mjspec = scene.build_mjspec(template.object_model.geometry, hand)
        for sim in self.sims:
            if sim is template:
                continue
            for i, path in enumerate(sim.object_model.geometry.collision_meshes):
                mesh = mjspec.add_mesh(name=STORED.format(sim.name, i), file=str(path))
                mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX  # keeps the hull graph
        self.model = scene.rest_pose(mjspec.compile(), hand)
        self.template = template.name
        self.piece_geoms = np.array([self.model.geom(PIECE.format(k)).id for k in range(self.pieces)])
        self._check_layout()
        self.objects = [self._rows(sim, count) for sim, count in zip(self.sims, counts, strict=True)]

    def _check_layout(self) -> None:
        m = self.model
        for sim in self.sims:
            o = sim.model
            if (o.nq, o.nv, o.nu, o.na, o.nbody, o.nmocap) != (m.nq, m.nv, m.nu, m.na, m.nbody, m.nmocap):
                raise RuntimeError(f"{sim.name}: its scene's layout differs from the world model's")
            if np.any(o.body_ipos[sim.indices.body] != 0.0):
                raise RuntimeError(f"{sim.name}: object body origin is not its centre of mass")

    def _mesh_ids(self, sim: ObjectSim, count: int) -> list[int]:
        if sim.name == self.template:
            return [int(self.model.geom_dataid[g]) for g in self.piece_geoms[:count]]
        return [self.model.mesh(STORED.format(sim.name, k)).id for k in range(count)]

    def _rows(self, sim: ObjectSim, count: int) -> ObjectRows:
        """``sim``'s rows: its own scene's values for its pieces, absent pads, its bodies' mass properties."""
        own, m = sim.model, self.model
        rows = {f: _host_rows(m, f) for f in GEOM_FIELDS}
        ids = self._mesh_ids(sim, count)
        for k, geom in enumerate(self.piece_geoms.tolist()):
            if k < count:
                src = own.geom(PIECE.format(k)).id
                for f in GEOM_FIELDS[1:]:
                    rows[f][geom] = _host_rows(own, f)[src]
                rows["geom_dataid"][geom] = ids[k]
            else:
                rows["geom_dataid"][geom] = -1
                for f in ("geom_size", "geom_aabb", "geom_rbound"):
                    rows[f][geom] = 0.0
        for f in BODY_FIELDS + DOF_FIELDS:
            rows[f] = _host_rows(own, f)
        return ObjectRows(sim.name, count, rows)

    def table(self, field: str) -> np.ndarray:
        """``field``'s rows of every object, stacked (objects first)."""
        return np.stack([obj.rows[field] for obj in self.objects])

    def mesh_bounds(self, name: str) -> np.ndarray:
        """Bounds (2, 3) of object ``name``'s collision vertices in its body frame, from the world model's rows."""
        obj = self.objects[self.index[name]]
        m = self.model
        points = []
        for k in range(obj.pieces):
            geom = int(self.piece_geoms[k])
            mesh = int(obj.rows["geom_dataid"][geom])
            verts = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, obj.rows["geom_quat"][geom])
            points.append(verts @ rot.reshape(3, 3).T + obj.rows["geom_pos"][geom])
        pts = np.concatenate(points)
        return np.stack([pts.min(axis=0), pts.max(axis=0)])
