"""The original code's object scene rebuilt on mujoco 4: the same hand, the object as its XML declared it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from dexbench.envs.reset_stages import penetration_depth
from dexbench.hands import shadow as hand
from dexbench_assets import load_manifest

#: ``<body name="object" pos="1 0.87 0.2">`` in every ``dex_envs/assets/hand/manipulate_<name>.xml`` (geometry-dex).
ORIGINAL_BODY_POS = (1.0, 0.87, 0.2)
#: ``density="567"`` on the object geom of every original XML.
ORIGINAL_DENSITY = 567.0


def manifest_objects() -> dict[str, dict[str, Any]]:
    """The 114 objects' manifest entries (mesh path, mesh_scale, geom_euler, density), by name."""
    return {o["name"]: o for o in load_manifest()["objects"]}


def mesh_root() -> Path:
    """Folder of the source STLs (``$DEXBENCH_ASSET_SOURCE``), checked to exist."""
    value = os.environ.get("DEXBENCH_ASSET_SOURCE")
    if not value or not Path(value).is_dir():
        raise SystemExit(
            f"DEXBENCH_ASSET_SOURCE={value!r} is not a folder; point it at the source meshes"
            " (geometry-dex's dex_envs/assets/stls/hand)"
        )
    return Path(value)


def _add_object_mesh(spec: mujoco.MjSpec, entry: dict[str, Any], root: Path, legacy: bool = True) -> str:
    mesh = spec.add_mesh(name="object:mesh", file=str(root / entry["mesh"]))
    mesh.scale = list(entry["mesh_scale"])
    if legacy:
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_LEGACY  # MuJoCo 1.50's only rule
    return "object:mesh"


def one_geom_model(entry: dict[str, Any], root: Path) -> mujoco.MjModel:
    """The object alone: one mesh geom (scale, euler, density 567, legacy inertia) on a free body at the origin."""
    spec = mujoco.MjSpec()
    name = _add_object_mesh(spec, entry, root)
    body = spec.worldbody.add_body(name="object")
    body.add_freejoint()
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=name,
        density=float(entry["density"]),
        quat=_euler_quat(entry["geom_euler"]),
    )
    return spec.compile()


def original_scene(entry: dict[str, Any], root: Path) -> mujoco.MjModel:
    """Hand + the object body at the original pose: mesh origin at ``ORIGINAL_BODY_POS``, full-mesh hull collision."""
    folder = hand.assets_dir()
    spec = mujoco.MjSpec.from_file(str(folder / hand.SCENE_XML))
    spec.meshdir = str((folder / spec.meshdir).resolve())
    spec.texturedir = str((folder / spec.texturedir).resolve())
    for body_name in hand.SHADOW.template_object_bodies:
        spec.delete(spec.body(body_name))
    spec.nconmax, spec.njmax = -1, -1
    name = _add_object_mesh(spec, entry, root)
    body = spec.worldbody.add_body(name="object", pos=list(ORIGINAL_BODY_POS))
    body.add_freejoint(name="object:joint")
    body.add_geom(
        name="object",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=name,
        condim=4,
        density=ORIGINAL_DENSITY,
        quat=_euler_quat(entry["geom_euler"]),
    )
    return spec.compile()


def _euler_quat(euler: list[float]) -> list[float]:
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.asarray(euler, dtype=np.float64), "xyz")
    return quat.tolist()


def deepest_penetration(model: mujoco.MjModel, data: mujoco.MjData, body_id: int) -> float:
    """Deepest penetration (m, >= 0) between the body's geoms and anything else (the env's own measure)."""
    return penetration_depth(data, np.flatnonzero(model.geom_bodyid == body_id))
