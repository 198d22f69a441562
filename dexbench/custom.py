"""Custom objects: a user's mesh through the same pipeline, registered as ``<Task>-<name>-v<N>`` for every task.

``register_object`` works for the current process; with ``persist=True`` (``dexbench assets add``) the
mesh is copied into the cache root and listed in ``custom_objects.json`` there (read-modify-write under a
file lock), so ``import dexbench`` in later processes registers the id again. Reading the registry at import
never fails and never writes: a bad entry, or a registry file of the wrong shape, is skipped with a warning
naming the file.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path
from typing import Any

from dexbench.objects import OBJECTS, SPLITS, ObjectSpec, add_custom_object
from dexbench.registration import register_object_envs
from dexbench_assets import (
    COLLISION_MODES,
    AssetError,
    CollisionMode,
    InvalidMeshError,
    InvalidNameError,
    PipelineParams,
    cache_root,
    check_name,
    git_blob_sha1,
)
from dexbench_assets.fsio import atomic_write_bytes, atomic_write_json
from dexbench_assets.fsops import access_error, named_lock, writable_root

REGISTRY_FILE = "custom_objects.json"
#: ``custom_objects.json["format"]``: a registry without it, or with another value, is refused (ignored with one
#: line at import).
REGISTRY_FORMAT = "dexbench-custom-objects/1"
#: Names a custom object may not take: split names (``dexbench eval --split``) and the custom split itself.
RESERVED_NAMES = frozenset([*SPLITS, "custom"])


class RegistryWarning(UserWarning):
    """An entry of the custom-object registry (or the whole file) was skipped."""


def _registry_path() -> Path:
    return cache_root() / REGISTRY_FILE


def check_custom_name(name: object) -> str:
    """Validate a custom object's name (``NAME_RE``: 1-64 of ``[a-z0-9_]``, not a benchmark object or split)."""
    check_name(name)
    assert isinstance(name, str)
    if name in OBJECTS:
        raise InvalidNameError(f"{name!r} is one of the 114 benchmark objects; pick another name")
    if name in RESERVED_NAMES:
        raise InvalidNameError(f"{name!r} is a split name ({', '.join(sorted(RESERVED_NAMES))}); pick another name")
    return name


def _check_euler(geom_euler: Any) -> tuple[float, float, float]:
    try:
        euler = tuple(float(v) for v in geom_euler)
    except (TypeError, ValueError) as err:
        raise ValueError(f"geom_euler must be 3 numbers (radians), got {geom_euler!r}") from err
    if len(euler) != 3 or not all(math.isfinite(v) for v in euler):
        raise ValueError(f"geom_euler must be 3 finite numbers (radians), got {geom_euler!r}")
    return euler  # type: ignore[return-value]


def _spec(name: str, mesh_path: Path, geom_euler: tuple[float, float, float]) -> ObjectSpec:
    return ObjectSpec(
        name=name,
        split="custom",
        dataset="custom",
        mesh=None,
        mesh_scale=(1.0, 1.0, 1.0),
        geom_euler=geom_euler,
        density=567.0,
        local_path=str(mesh_path),
    )


def _read_registry(path: Path) -> dict[str, Any]:
    """The registry's ``objects`` mapping; ``ValueError`` (one line, naming the file) if it is unusable."""
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:  # a document nested too deep for the parser: never an import-time crash
        raise ValueError(
            f"{path} is nested too deeply to be a registry; delete it and re-add your custom objects"
        ) from None
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ValueError(f"{path} is not valid JSON ({err}); delete it and re-add your custom objects") from err
    if isinstance(data, dict) and data.get("format") != REGISTRY_FORMAT:
        raise ValueError(
            f"{path} has format {data.get('format')!r}; this dexbench reads {REGISTRY_FORMAT!r} (upgrade dexbench,"
            " or delete the file and re-add your custom objects)"
        )
    objects = data.get("objects") if isinstance(data, dict) else None
    if not isinstance(objects, dict):
        raise ValueError(f"{path} is not a custom-object registry (no 'objects' mapping); delete it and re-add")
    return objects


def _store_mesh(root: Path, name: str, source: Path) -> tuple[Path, bool]:
    """Copy the user's mesh into ``<root>/custom`` (atomically; content-addressed); (path, newly written)."""
    _check_size(source)
    data = source.read_bytes()
    store = root / "custom" / f"{name}-{git_blob_sha1(data)[:12]}{source.suffix.lower()}"
    try:
        store.parent.mkdir(parents=True, exist_ok=True)
        if store.exists():
            return store, False
        atomic_write_bytes(store, data)
    except OSError as err:
        raise access_error(root, err, "store the custom mesh") from err
    return store, True


def _check_size(source: Path) -> None:
    from dexbench_assets.source import MAX_LOCAL_BYTES

    size = source.stat().st_size
    if size > MAX_LOCAL_BYTES:
        raise InvalidMeshError(
            f"custom mesh {source} is {size:,} bytes, over the {MAX_LOCAL_BYTES:,}-byte limit; simplify the mesh first"
        )


def _persist(name: str, source: Path, euler: tuple[float, float, float], root: Path, replace: bool) -> Path:
    """Store the mesh and add ``name`` to the registry under its lock (concurrent adds all survive).

    On any failure the mesh copy made here is removed again and the registry is left as it was.
    """
    path = root / REGISTRY_FILE
    with named_lock(root, "custom_objects"):
        objects = _read_registry(path)
        if name in objects and not replace:
            raise InvalidNameError(_exists(name, objects[name]))
        stored, new = _store_mesh(root, name, source)
        objects[name] = {"mesh": str(stored), "geom_euler": list(euler)}
        try:
            atomic_write_json(path, {"format": REGISTRY_FORMAT, "objects": dict(sorted(objects.items()))})
        except BaseException as err:
            if new:
                stored.unlink(missing_ok=True)
            if isinstance(err, OSError):
                raise access_error(root, err, "write the custom-object registry") from err
            raise
    return stored


def register_object(
    name: str,
    mesh_path: str | os.PathLike,
    *,
    geom_euler: tuple[float, float, float] = (0.0, 0.0, 0.0),
    collision: CollisionMode = "coacd",
    persist: bool = False,
    replace: bool = False,
) -> str:
    """Run ``mesh_path`` through the asset pipeline and register its ids (every task); returns the DexRotate id.

    The mesh gets the paper's fit rule (uniform scale so its shortest side <= 0.065 m and its longest
    <= 0.130 m), repair and collision geometry; its mass is MuJoCo's legacy rule at density 567 (a
    non-watertight mesh gets a :class:`dexbench_assets.MeshWarning`). Every argument is checked, and the mesh
    prepared, before anything is stored: a failed call leaves no mesh copy and no registry change.

    Raises:
        dexbench_assets.InvalidNameError: bad or reserved name. ValueError: bad ``geom_euler``/``collision``.
        FileNotFoundError, dexbench_assets.InvalidMeshError: the mesh file is missing or unusable.
        dexbench_assets.CacheAccessError: the cache cannot be written.

    With ``persist=True``, a name already in the registry is refused unless ``replace=True``
    (``dexbench assets add --replace``).
    """
    check_custom_name(name)
    euler = _check_euler(geom_euler)
    if collision not in COLLISION_MODES:
        raise ValueError(f"collision must be one of {', '.join(COLLISION_MODES)}, got {collision!r}")
    source = Path(mesh_path).expanduser().resolve()
    if not source.is_file():
        raise FileNotFoundError(f"custom mesh for {name!r} not found: {source}")
    _check_size(source)
    spec = _spec(name, source, euler)
    if persist:
        objects = _read_registry(_registry_path())  # an unusable registry is refused before any work
        if name in objects and not replace:
            raise InvalidNameError(_exists(name, objects[name]))
    from dexbench_assets import prepare  # the build pipeline (trimesh, MuJoCo) loads only when needed

    prepare(spec.mesh_request(), PipelineParams(collision=collision))  # fail early on an unusable mesh
    if persist:
        spec = _spec(name, _persist(name, source, euler, writable_root(), replace), euler)
    add_custom_object(spec)
    return register_object_envs(name)[0]


def _exists(name: str, entry: Any) -> str:
    mesh = entry.get("mesh") if isinstance(entry, dict) else None
    return (
        f"custom object {name!r} already exists (mesh {mesh}); pick another name, or replace it with "
        "`dexbench assets add --replace`"
    )


#: Registry warnings already shown by this process (each is shown once).
_WARNED: set[str] = set()


def _warn_once(message: str) -> None:
    """One line on stderr per distinct problem and process (no source line: the problem is in a data file)."""
    if message in _WARNED:
        return
    _WARNED.add(message)
    warnings.warn_explicit(message, RegistryWarning, filename="dexbench", lineno=0, module="dexbench")


def _entry_spec(name: Any, entry: Any) -> ObjectSpec:
    """The spec of one registry entry; ``ValueError``/``AssetError`` saying why it is unusable."""
    check_custom_name(name)
    if not isinstance(entry, dict) or not isinstance(entry.get("mesh"), str):
        raise ValueError("entry is not an object with a 'mesh' path")
    if not Path(entry["mesh"]).is_file():
        raise ValueError(f"its mesh file {entry['mesh']} is missing; add the object again (dexbench assets add)")
    return _spec(name, Path(entry["mesh"]), _check_euler(entry.get("geom_euler", (0.0, 0.0, 0.0))))


def register_persisted() -> list[str]:
    """Register the custom objects saved by ``dexbench assets add`` (no asset work, no writes, never raises)."""
    path = _registry_path()
    try:
        objects = _read_registry(path)
    except ValueError as err:
        _warn_once(f"dexbench: ignoring the custom-object registry: {err}")
        return []
    ids = []
    for name, entry in sorted(objects.items()):
        try:
            spec = _entry_spec(name, entry)
            add_custom_object(spec)
            ids += register_object_envs(spec.name)
        except (ValueError, AssetError) as err:
            _warn_once(f"dexbench: {path}: skipping custom object {name!r}: {err}")
    return ids
