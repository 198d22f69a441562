"""The build pipeline: process one source file and write a complete, checksummed entry into a temp folder.

The build knows nothing of keys' lookup, locks or publication (see :mod:`dexbench_assets.cache`).
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import time
import warnings
from importlib import metadata as importlib_metadata
from typing import Any

import numpy as np

from .errors import MeshWarning
from .fsops import fsync_dir, fsync_file, make_build_dir, removed_on_error, sha256_file
from .metadata import CHECKSUMS_FORMAT, CHECKSUMS_NAME, ENTRY_FORMAT, METADATA_NAME, VERTICES_NAME, VISUAL_NAME
from .params import PipelineParams
from .processing import ProcessResult, process_mesh, write_binary_stl
from .records import PIPELINE_VERSION, MeshRequest
from .source import SourceFile


def _library_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for dist in ("trimesh", "coacd", "numpy", "scipy", "mujoco"):
        try:
            out[dist] = importlib_metadata.version(dist)
        except importlib_metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _process(request: MeshRequest, params: PipelineParams, src: SourceFile) -> tuple[ProcessResult, float]:
    origin = request.relpath or request.local_path or "x.stl"
    suffix = pathlib.PurePosixPath(origin).suffix.lstrip(".") or "stl"
    start = time.perf_counter()
    res = process_mesh(
        src.data,
        src.location,
        params,
        mesh_scale=request.mesh_scale,
        apply_fit_rule=request.apply_fit_rule,
        density=request.density,
        file_type=suffix,
    )
    if request.local_path is not None and not res.repair["watertight"]:
        warnings.warn(
            f"mesh file {src.location} is not watertight: its mass is MuJoCo's legacy volume of its triangles "
            "(unsigned tetrahedra to a centre point), not a solid's; close the mesh for a physical mass",
            MeshWarning,
            stacklevel=4,
        )
    return res, time.perf_counter() - start


def _write_files(tmp: pathlib.Path, res: ProcessResult) -> tuple[list[str], list[str]]:
    """Write the meshes and compiled vertices; return (collision file names, all file names)."""
    write_binary_stl(res.visual, tmp / VISUAL_NAME)
    collision = []
    for i, hull in enumerate(res.hulls):
        collision.append(f"collision_{i:03d}.stl")
        write_binary_stl(hull, tmp / collision[-1])
    buf = io.BytesIO()
    np.savez(buf, vertices=res.compiled.vertices, normals=res.compiled.normals)
    (tmp / VERTICES_NAME).write_bytes(buf.getvalue())
    return collision, [VISUAL_NAME, *collision, VERTICES_NAME]


def _source_fields(request: MeshRequest, src: SourceFile) -> dict[str, Any]:
    return {
        "kind": "user" if request.local_path is not None else "benchmark",
        "source": src.location,
        "source_relpath": request.relpath,
        "source_git_sha1": src.git_sha1,
        "expected_git_sha1": request.git_sha1,
        "verified": src.verified,
    }


def _geometry_fields(res: ProcessResult, collision: list[str]) -> dict[str, Any]:
    visual = res.visual
    return {
        "fit_scale": res.fit_scale,
        "hull_count": len(res.hulls),
        "vertex_counts": [len(h.vertices) for h in res.hulls],
        "collision_volume": float(sum(h.volume for h in res.hulls)),
        "visual_vertices": len(visual.vertices),
        "visual_faces": len(visual.faces),
        "visual_watertight": bool(visual.is_watertight),
        "visual_volume": float(visual.volume) if visual.is_watertight else None,
        "compiled_vertices": len(res.compiled.vertices),
        "repair": res.repair,
        "extents": visual.extents.tolist(),
        "bounds": visual.bounds.tolist(),
        **res.compiled.mass_properties(),
        "collision_mass_properties": res.pieces_mass,
        "visual_mesh": VISUAL_NAME,
        "collision_meshes": collision,
        "vertices_file": VERTICES_NAME,
    }


def entry_metadata(
    request: MeshRequest,
    params: PipelineParams,
    src: SourceFile,
    payload: dict[str, Any],
    key: str,
    res: ProcessResult,
    collision: list[str],
    timings: dict[str, float],
) -> dict[str, Any]:
    """The ``metadata.json`` document of an entry (schema: :data:`dexbench_assets.metadata.METADATA_FIELDS`)."""
    return {
        "format": ENTRY_FORMAT,
        "name": request.name,
        "pipeline_version": PIPELINE_VERSION,
        "key": key,
        "key_payload": payload,
        **_source_fields(request, src),
        "mesh_scale": list(request.mesh_scale),
        "apply_fit_rule": request.apply_fit_rule,
        "density": request.density,
        "params": params.as_dict(),
        **_geometry_fields(res, collision),
        "library_versions": _library_versions(),
        "timings": timings,
        "created_unix": time.time(),
    }


def _write_json(path: pathlib.Path, doc: Any) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, sort_keys=True, allow_nan=False)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())


def write_checksums(tmp: pathlib.Path, names: list[str]) -> None:
    """Write the checksum record of ``names`` (fsynced first); written last, it marks a complete entry."""
    files = {}
    for name in names:
        fsync_file(tmp / name)
        files[name] = {"sha256": sha256_file(tmp / name), "size": (tmp / name).stat().st_size}
    _write_json(tmp / CHECKSUMS_NAME, {"format": CHECKSUMS_FORMAT, "files": files})


def build_entry(
    request: MeshRequest,
    params: PipelineParams,
    src: SourceFile,
    payload: dict[str, Any],
    key: str,
    root: pathlib.Path,
) -> pathlib.Path:
    """Process ``src`` and write a complete entry into a fresh temp folder under ``root``; return that folder."""
    start = time.perf_counter()
    res, process_s = _process(request, params, src)
    tmp = make_build_dir(root, request.name, key)
    with removed_on_error(tmp):
        collision, names = _write_files(tmp, res)
        timings = {"process_s": process_s, "coacd_s": res.coacd_seconds, "total_s": time.perf_counter() - start}
        md = entry_metadata(request, params, src, payload, key, res, collision, timings)
        _write_json(tmp / METADATA_NAME, md)
        write_checksums(tmp, [METADATA_NAME, *names])
        fsync_dir(tmp)
    return tmp
