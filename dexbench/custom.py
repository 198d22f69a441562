"""Custom objects: a user's mesh through the same pipeline, registered as ``DexRotate-<name>-v0``.

``register_object`` works for the current process; with ``persist=True`` (``dexbench assets add``) the
mesh is copied into the cache root and listed in ``custom_objects.json`` there, so ``import dexbench`` in
later processes registers the id again.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from dexbench.envs.config import CollisionMode
from dexbench.objects import NAME_PATTERN, OBJECTS, ObjectSpec, add_custom_object
from dexbench.registration import register_rotate_env
from dexbench_assets import PipelineParams, cache_root, git_blob_sha1, prepare

REGISTRY_FILE = "custom_objects.json"


def _registry_path() -> Path:
    return cache_root() / REGISTRY_FILE


def _read_registry() -> dict[str, dict]:
    path = _registry_path()
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise RuntimeError(f"{path} is not valid JSON ({err}); delete it and re-add your custom objects") from err
    return data.get("objects", {})


def _write_registry(objects: dict[str, dict]) -> None:
    path = _registry_path()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".custom_objects-", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump({"objects": objects}, f, indent=1, sort_keys=True)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _spec(name: str, mesh_path: Path, geom_euler: tuple[float, float, float]) -> ObjectSpec:
    return ObjectSpec(
        name=name, split="custom", dataset="custom", mesh=None, mesh_scale=(1.0, 1.0, 1.0),
        geom_euler=geom_euler, density=567.0, local_path=str(mesh_path),
    )  # fmt: skip


def register_object(
    name: str,
    mesh_path: str | os.PathLike,
    *,
    geom_euler: tuple[float, float, float] = (0.0, 0.0, 0.0),
    collision: CollisionMode = "coacd",
    persist: bool = False,
) -> str:
    """Run ``mesh_path`` through the asset pipeline and register ``DexRotate-<name>-v0``; returns the id.

    The mesh gets the paper's fit rule (uniform scale so its shortest side <= 0.065 m and its longest
    <= 0.130 m), repair and convex decomposition. An unusable mesh raises ``dexbench_assets.InvalidMeshError``.
    """
    if not NAME_PATTERN.match(name):
        raise ValueError(f"object name {name!r} must match {NAME_PATTERN.pattern} (lowercase, digits, '_')")
    if name in OBJECTS:
        raise ValueError(f"{name!r} is one of the 114 benchmark objects; pick another name")
    source = Path(mesh_path).expanduser().resolve()
    if not source.is_file():
        raise FileNotFoundError(f"custom mesh for {name!r} not found: {source}")
    if persist:
        data = source.read_bytes()
        store = cache_root() / "custom" / f"{name}-{git_blob_sha1(data)[:12]}{source.suffix.lower()}"
        store.parent.mkdir(parents=True, exist_ok=True)
        if not store.exists():
            tmp = store.with_name(store.name + ".tmp")
            shutil.copyfile(source, tmp)
            os.replace(tmp, store)
        source = store
    spec = _spec(name, source, tuple(float(v) for v in geom_euler))
    prepare(spec.mesh_request(), PipelineParams(collision=collision))  # fail early on an unusable mesh
    add_custom_object(spec)
    if persist:
        objects = _read_registry()
        objects[name] = {"mesh": str(source), "geom_euler": list(spec.geom_euler)}
        _write_registry(objects)
    return register_rotate_env(name)


def register_persisted() -> list[str]:
    """Register the custom objects saved by ``dexbench assets add`` (no asset work at import)."""
    ids = []
    try:
        objects = _read_registry()
    except RuntimeError as err:
        import warnings

        warnings.warn(str(err), stacklevel=2)
        return ids
    for name, entry in sorted(objects.items()):
        if name in OBJECTS or not NAME_PATTERN.match(name):
            continue
        add_custom_object(_spec(name, Path(entry["mesh"]), tuple(entry.get("geom_euler", (0.0, 0.0, 0.0)))))
        ids.append(register_rotate_env(name))
    return ids
