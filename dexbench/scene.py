"""Build the MuJoCo model in code: a hand's template scene plus one prepared object and its goal marker.

The object body and the goal marker are compiled at a placeholder position (:func:`placeholder_pos`): where
the object spawns is a reset-time value (``ObjectGeometry.spawn_position`` + noise), so one compiled model
serves every spawn setting. Reset writes the object's free joint and moves the marker (``mocap_pos``).
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np

from dexbench.geometry import ObjectGeometry
from dexbench.hands import HandSpec
from dexbench.hands.shadow import SHADOW

#: Names of the elements this module adds.
OBJECT_BODY = "object"
OBJECT_JOINT = "object:joint"
TARGET_BODY = "target"
OBJECT_RGBA = (0.85, 0.55, 0.3, 1.0)
TARGET_RGBA = (0.2, 0.45, 1.0, 0.5)
#: Damping of the object's free joint, as in the original scene.
OBJECT_JOINT_DAMPING = 0.01
#: The object's own contact parameters, on every hand (MuJoCo's defaults, which the Shadow hand's scene keeps): a
#: hand model's default class (the LEAP hand's: friction 0.2, a stiff ``solref``) never reaches the object, so the
#: object is the same on both hands and only the hand differs.
OBJECT_FRICTION = (1.0, 0.005, 0.0001)
OBJECT_SOLREF = (0.02, 1.0)
OBJECT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
#: Height above the palm point where the object body (and, offset, the marker) sit in the compiled model; reset
#: moves both.
PLACEHOLDER_HEIGHT = 0.05


def placeholder_pos(hand: HandSpec = SHADOW) -> tuple[float, float, float]:
    """Where the object body sits in a compiled scene of ``hand`` (before any reset)."""
    x, y, z = hand.palm_point
    return (x, y, z + PLACEHOLDER_HEIGHT)


def _principal_inertia(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonalise a symmetric inertia tensor: (principal moments, quaternion of the principal axes)."""
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.reshape(-1))
    return np.maximum(moments, 1e-12), quat


def _template_mjspec(hand: HandSpec) -> mujoco.MjSpec:
    folder = hand.model_folder()
    mjspec = mujoco.MjSpec.from_file(str(folder / hand.scene_xml))
    mjspec.meshdir = str((folder / mjspec.meshdir).resolve())
    mjspec.texturedir = str((folder / mjspec.texturedir).resolve())
    for name in hand.template_object_bodies:
        mjspec.delete(mjspec.body(name))
    if hand.mount is not None:
        body, pos = hand.mount
        mjspec.body(body).pos = list(pos)
    if hand.visual_class is not None and hand.optional_meshes():
        _drop_visuals(mjspec, hand)
    # Size contact/constraint buffers from the arena instead of the template's fixed njmax/nconmax: objects
    # with many convex pieces make more contacts than the template's block.
    mjspec.nconmax = -1
    mjspec.njmax = -1
    return mjspec


_SAID: set[str] = set()


def _drop_visuals(mjspec: mujoco.MjSpec, hand: HandSpec) -> None:
    """Leave out the visual-only geoms (and their meshes) of a model folder without its visual meshes."""
    for geom in list(mjspec.geoms):
        if geom.classname.name == hand.visual_class:
            mjspec.delete(geom)
    used = {g.meshname for g in mjspec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH}
    for mesh in list(mjspec.meshes):
        if mesh.name not in used:
            mjspec.delete(mesh)
    if hand.name not in _SAID:
        _SAID.add(hand.name)
        missing = hand.optional_meshes()
        warnings.warn(
            f"the {hand.name} hand's model folder lacks its {len(missing)} visual meshes ({', '.join(missing[:3])}"
            f"{', ...' if len(missing) > 3 else ''}): it renders its collision geometry; the physics is the same",
            stacklevel=3,
        )


def _add_object_body(mjspec: mujoco.MjSpec, obj: ObjectGeometry, hull_names: list[str], hand: HandSpec) -> None:
    geom_quat, rot = obj.geom_quat(), obj.geom_rotation()
    geom_pos = obj.mesh_to_body(np.zeros(3))  # the body origin sits at the centre of mass
    body = mjspec.worldbody.add_body(name=OBJECT_BODY, pos=list(placeholder_pos(hand)))
    body.add_joint(name=OBJECT_JOINT, type=mujoco.mjtJoint.mjJNT_FREE, damping=OBJECT_JOINT_DAMPING)
    moments, iquat = _principal_inertia(rot @ np.asarray(obj.inertia) @ rot.T)
    body.explicitinertial = True
    body.mass = float(obj.mass)
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = iquat
    body.inertia = moments
    body.add_geom(
        name="object:visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="object:visual",
        pos=geom_pos,
        quat=geom_quat,
        contype=0,
        conaffinity=0,
        group=1,
        density=0,
        rgba=list(OBJECT_RGBA),
    )
    for name in hull_names:
        body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=name,
            pos=geom_pos,
            quat=geom_quat,
            condim=4,
            friction=list(OBJECT_FRICTION),
            solref=list(OBJECT_SOLREF),
            solimp=list(OBJECT_SOLIMP),
            group=3,
            density=0,
            rgba=[0.4, 0.4, 0.9, 0.3],
        )
    body.add_site(name="object:center", size=[0.005, 0.005, 0.005], rgba=[1, 0, 0, 0])


def _add_goal_marker(mjspec: mujoco.MjSpec, obj: ObjectGeometry, hand: HandSpec) -> None:
    marker_pos = np.asarray(placeholder_pos(hand)) + np.asarray(hand.goal_marker_offset)
    target = mjspec.worldbody.add_body(name=TARGET_BODY, pos=marker_pos, mocap=True)
    target.add_geom(
        name="target:visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="object:visual",
        pos=obj.mesh_to_body(np.zeros(3)),
        quat=obj.geom_quat(),
        contype=0,
        conaffinity=0,
        group=2,
        density=0,
        rgba=list(TARGET_RGBA),
    )


def build_mjspec(obj: ObjectGeometry, hand: HandSpec = SHADOW) -> mujoco.MjSpec:
    """The full scene as an ``MjSpec``: ``hand``, object (free body) and a mocap goal marker."""
    mjspec = _template_mjspec(hand)
    visual = mjspec.add_mesh(name="object:visual", file=str(obj.visual_mesh))
    visual.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # rendering only; never used for mass
    hull_names = []
    for i, path in enumerate(obj.collision_meshes):
        hull_names.append(f"object:hull{i:03d}")
        mjspec.add_mesh(name=hull_names[-1], file=str(path))
    _add_object_body(mjspec, obj, hull_names, hand)
    _add_goal_marker(mjspec, obj, hand)
    return mjspec


def build_model(obj: ObjectGeometry, hand: HandSpec = SHADOW) -> mujoco.MjModel:
    """Compile the scene for ``obj`` on ``hand``; see :func:`build_mjspec`.

    A hand that rests at the zero action (``HandSpec.rest_at_zero_action``) gets its actuated joints' ``qpos0``
    (what every reset starts from) at their actuators' range centres.
    """
    return rest_pose(build_mjspec(obj, hand).compile(), hand)


def rest_pose(model: mujoco.MjModel, hand: HandSpec) -> mujoco.MjModel:
    """``model`` with ``hand``'s reset pose (``qpos0``, what every reset starts from).

    A hand that rests at the zero action (``HandSpec.rest_at_zero_action``) gets its actuated joints at their
    actuators' range centres; any other is unchanged.
    """
    if hand.rest_at_zero_action:
        for name in hand.actuators:
            actuator = model.actuator(name)
            joint = model.joint(int(actuator.trnid[0]))
            model.qpos0[joint.qposadr[0]] = float(np.mean(actuator.ctrlrange))
    return model


#: Named render cameras (``env.render(camera=name)``): free cameras as (look-at offset from the palm's object
#: position in metres, distance, azimuth, elevation in degrees). ``default`` shows the palm and the goal marker
#: beside it; ``top`` looks straight down on the palm; ``side`` and ``front`` look across it at object height.
CAMERAS: dict[str, tuple[tuple[float, float, float], float, float, float]] = {
    "default": ((0.07, 0.03, 0.17), 0.5, 55.0, -25.0),
    "top": ((0.0, 0.0, 0.12), 0.35, 90.0, -89.9),
    "side": ((0.0, 0.0, 0.12), 0.35, 0.0, -10.0),
    "front": ((0.0, 0.0, 0.12), 0.35, 90.0, -10.0),
}


def render_camera(name: str = "default", hand: HandSpec = SHADOW) -> mujoco.MjvCamera:
    """The free camera ``name`` of :data:`CAMERAS` (``ValueError`` naming the known ones for another name)."""
    if name not in CAMERAS:
        raise ValueError(f"camera {name!r:.40} is not a dexbench camera; known: {sorted(CAMERAS)}")
    (dx, dy, z), distance, azimuth, elevation = CAMERAS[name]
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (hand.object_xy[0] + dx, hand.object_xy[1] + dy, z)
    camera.distance, camera.azimuth, camera.elevation = distance, azimuth, elevation
    return camera
