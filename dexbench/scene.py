"""Build the MuJoCo model in code: the Shadow hand template plus one prepared object and its goal marker."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from dexbench import hand

#: Names of the elements this module adds.
OBJECT_BODY = "object"
OBJECT_JOINT = "object:joint"
TARGET_BODY = "target"
OBJECT_RGBA = (0.85, 0.55, 0.3, 1.0)
TARGET_RGBA = (0.3, 0.8, 0.4, 0.45)
#: Damping of the object's free joint, as in the original scene.
OBJECT_JOINT_DAMPING = 0.01


@dataclass(frozen=True)
class ObjectGeometry:
    """What the scene needs of a prepared object (all in the mesh frame, metres, kg).

    Attributes:
        name: object name.
        visual_mesh: full-resolution mesh file (rendering only).
        collision_meshes: convex pieces (collision only).
        geom_euler: rotation put on every object geom (MuJoCo ``xyz`` euler, radians).
        mass: total mass.
        center_of_mass: centre of mass in the mesh frame.
        inertia: 3x3 inertia tensor about the centre of mass, mesh frame.
        bounds: axis-aligned bounds of the visual mesh in the mesh frame, ``[[min], [max]]``.
    """

    name: str
    visual_mesh: Path
    collision_meshes: tuple[Path, ...]
    geom_euler: tuple[float, float, float]
    mass: float
    center_of_mass: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]]

    def geom_rotation(self) -> np.ndarray:
        """Rotation matrix of the geom frame relative to the object body."""
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, euler_to_quat(self.geom_euler))
        return mat.reshape(3, 3)

    def mesh_to_body(self, points: np.ndarray) -> np.ndarray:
        """Map points (..., 3) from the mesh frame to the object body frame.

        The body's origin is the object's centre of mass (the mesh is shifted by ``-center_of_mass``) and
        its axes are the mesh axes turned by ``geom_euler``.
        """
        return (np.asarray(points) - np.asarray(self.center_of_mass)) @ self.geom_rotation().T

    def body_frame_bounds(self) -> np.ndarray:
        """Axis-aligned bounds (2, 3) of the visual mesh's bounding box in the body frame."""
        lo, hi = np.asarray(self.bounds[0]), np.asarray(self.bounds[1])
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        rotated = self.mesh_to_body(corners)
        return np.stack([rotated.min(axis=0), rotated.max(axis=0)])


def euler_to_quat(euler: Sequence[float]) -> np.ndarray:
    """MuJoCo's default (intrinsic ``xyz``) euler angles to a unit quaternion (w, x, y, z)."""
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.asarray(euler, dtype=np.float64), "xyz")
    return quat


def _principal_inertia(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonalise a symmetric inertia tensor: (principal moments, quaternion of the principal axes)."""
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.reshape(-1))
    return np.maximum(moments, 1e-12), quat


def _template_spec() -> mujoco.MjSpec:
    folder = hand.assets_dir()
    spec = mujoco.MjSpec.from_file(str(folder / hand.SCENE_XML))
    spec.meshdir = str((folder / spec.meshdir).resolve())
    spec.texturedir = str((folder / spec.texturedir).resolve())
    for name in hand.TEMPLATE_OBJECT_BODIES:
        spec.delete(spec.body(name))
    # Size contact/constraint buffers from the arena instead of the template's fixed njmax/nconmax: objects
    # with many convex pieces make more contacts than the template's block.
    spec.nconmax = -1
    spec.njmax = -1
    return spec


def build_spec(obj: ObjectGeometry, spawn_pos: Sequence[float]) -> mujoco.MjSpec:
    """The full scene as an ``MjSpec``: hand, object (free body) at ``spawn_pos`` and a mocap goal marker."""
    spec = _template_spec()
    geom_quat = euler_to_quat(obj.geom_euler)
    rot = obj.geom_rotation()
    geom_pos = obj.mesh_to_body(np.zeros(3))  # the body origin sits at the centre of mass

    visual = spec.add_mesh(name="object:visual", file=str(obj.visual_mesh))
    visual.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # rendering only; never used for mass
    hull_names = []
    for i, path in enumerate(obj.collision_meshes):
        hull_names.append(f"object:hull{i:03d}")
        spec.add_mesh(name=hull_names[-1], file=str(path))

    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=list(spawn_pos))
    body.add_joint(name=OBJECT_JOINT, type=mujoco.mjtJoint.mjJNT_FREE, damping=OBJECT_JOINT_DAMPING)
    moments, iquat = _principal_inertia(rot @ np.asarray(obj.inertia) @ rot.T)
    body.explicitinertial = True
    body.mass = float(obj.mass)
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = iquat
    body.inertia = moments
    body.add_geom(
        name="object:visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object:visual", pos=geom_pos, quat=geom_quat,
        contype=0, conaffinity=0, group=1, density=0, rgba=list(OBJECT_RGBA),
    )  # fmt: skip
    for name in hull_names:
        body.add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, pos=geom_pos, quat=geom_quat,
            condim=4, group=3, density=0, rgba=[0.4, 0.4, 0.9, 0.3],
        )  # fmt: skip
    body.add_site(name="object:center", size=[0.005, 0.005, 0.005], rgba=[1, 0, 0, 0])

    marker_pos = np.asarray(spawn_pos) + np.asarray(hand.GOAL_MARKER_OFFSET)
    target = spec.worldbody.add_body(name=TARGET_BODY, pos=marker_pos, mocap=True)
    target.add_geom(
        name="target:visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object:visual", pos=geom_pos, quat=geom_quat,
        contype=0, conaffinity=0, group=2, density=0, rgba=list(TARGET_RGBA),
    )  # fmt: skip
    return spec


def build_model(obj: ObjectGeometry, spawn_pos: Sequence[float]) -> mujoco.MjModel:
    """Compile the scene for ``obj``; see :func:`build_spec`."""
    return build_spec(obj, spawn_pos).compile()
