"""Mesh processing: load, validate, scale, repair, collision hulls, and MuJoCo's mass properties of the mesh."""

from __future__ import annotations

import io
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from .errors import InvalidMeshError
from .inertia import CompiledMesh, compile_mesh

#: Custom meshes are scaled down (never up) so that their shortest extent is at most this (metres).
FIT_SHORTEST_M = 0.065
#: ... and their longest extent at most this (metres).
FIT_LONGEST_M = 0.130
#: Fit scales this close to 1 are rounding in float32 mesh files: they are treated as exactly 1.
FIT_TOLERANCE = 1e-5
#: Convex pieces with less volume than this fraction of the total are dropped (slivers MuJoCo rejects).
MIN_PIECE_VOLUME_FRACTION = 1e-6
#: Absolute floor on a mesh's convex-hull volume (m^3); below it the mesh is considered flat.
MIN_VOLUME_M3 = 1e-12
#: MuJoCo refuses STL meshes with more triangles than this.
MAX_FACES = 200_000


@dataclass
class ProcessResult:
    """Output of :func:`process_mesh`."""

    visual: trimesh.Trimesh
    hulls: list[trimesh.Trimesh]
    compiled: CompiledMesh
    fit_scale: float
    coacd_seconds: float
    repair: dict[str, Any] = field(default_factory=dict)
    pieces_mass: dict[str, Any] = field(default_factory=dict)


def load_mesh(data: bytes, label: str, file_type: str = "stl") -> trimesh.Trimesh:
    """Parse mesh bytes into a single triangle mesh.

    Args:
        data: file contents.
        label: file name or URL, used in error messages.
        file_type: trimesh file type (extension without dot).

    Raises:
        InvalidMeshError: the data is empty, unreadable, or has no finite triangles.
    """
    if len(data) == 0:
        raise InvalidMeshError(f"mesh file {label} is empty (0 bytes)")
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=file_type.lower(), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many different types on garbage
        raise InvalidMeshError(f"mesh file {label} could not be read as {file_type}: {exc}") from exc
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geoms) if geoms else trimesh.Trimesh()
    if not isinstance(loaded, trimesh.Trimesh):
        raise InvalidMeshError(f"mesh file {label} holds no triangle mesh (got {type(loaded).__name__})")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if len(faces) == 0 or len(vertices) < 4:
        raise InvalidMeshError(
            f"mesh file {label} has no usable triangles ({len(vertices)} vertices, {len(faces)} faces)"
        )
    if not np.isfinite(vertices).all():
        raise InvalidMeshError(f"mesh file {label} has non-finite (NaN or inf) vertex coordinates")
    if len(faces) > MAX_FACES:
        raise InvalidMeshError(
            f"mesh file {label} has {len(faces):,} triangles; MuJoCo loads at most {MAX_FACES:,}: decimate it "
            "(e.g. trimesh's simplify_quadric_decimation or Blender's Decimate) and add it again"
        )
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def repair_mesh(mesh: trimesh.Trimesh, label: str) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Merge vertices, drop degenerate/duplicate faces, make winding consistent and normals outward.

    Raises:
        InvalidMeshError: nothing is left after removing degenerate faces, or the mesh has no volume.
    """
    info: dict[str, Any] = {"input_vertices": len(mesh.vertices), "input_faces": len(mesh.faces)}
    mesh = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=True)  # merges vertices
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise InvalidMeshError(f"mesh file {label} is degenerate: every triangle has zero area")
    hull_volume = _hull_volume(mesh.vertices)
    if hull_volume < MIN_VOLUME_M3:
        raise InvalidMeshError(
            f"mesh file {label} has zero volume (flat or degenerate; convex hull volume {hull_volume:.3g} m^3)"
        )
    trimesh.repair.fix_normals(mesh, multibody=True)
    inverted = False
    if mesh.volume < 0:  # fix_normals leaves inward normals on open meshes (chips_can, d_marbles)
        mesh.invert()
        inverted = True
    info.update(
        output_vertices=len(mesh.vertices),
        output_faces=len(mesh.faces),
        watertight=bool(mesh.is_watertight),
        winding_consistent=bool(mesh.is_winding_consistent),
        inverted=inverted,
    )
    return mesh, info


def _hull_volume(points: np.ndarray) -> float:
    try:
        with np.errstate(invalid="ignore", divide="ignore"):
            return float(trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64)).volume)
    except Exception:  # qhull fails on flat / collinear input
        return 0.0


def fit_scale(extents: Sequence[float]) -> float:
    """Uniform scale that fits a mesh with these extents into the benchmark's size rule (never > 1)."""
    ext = np.sort(np.asarray(extents, dtype=np.float64))
    scale = float(min(1.0, FIT_SHORTEST_M / ext[0], FIT_LONGEST_M / ext[-1]))
    return 1.0 if scale >= 1.0 - FIT_TOLERANCE else scale


def farthest_point_indices(points: np.ndarray, count: int) -> np.ndarray:
    """Deterministic farthest-point sampling; starts at the point farthest from the centroid."""
    points = np.asarray(points, dtype=np.float64)
    if count >= len(points):
        return np.arange(len(points))
    first = int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))
    chosen = [first]
    dist = np.linalg.norm(points - points[first], axis=1)
    for _ in range(count - 1):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(points - points[nxt], axis=1))
    return np.sort(np.asarray(chosen))


def capped_hull(points: np.ndarray, max_vertices: int | None) -> trimesh.Trimesh | None:
    """Convex hull of ``points`` with at most ``max_vertices`` vertices (None: uncapped); None if degenerate."""
    try:
        hull = trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64))
    except Exception:
        return None
    if max_vertices is not None and len(hull.vertices) > max_vertices:
        idx = farthest_point_indices(hull.vertices, max_vertices)
        try:
            hull = trimesh.convex.convex_hull(hull.vertices[idx])
        except Exception:
            return None
    if len(hull.faces) < 4 or not np.isfinite(hull.volume) or hull.volume <= 0:
        return None
    return hull


#: Seconds one CoACD decomposition may take (env ``DEXBENCH_COACD_TIMEOUT``; ``0``: no limit). The slowest
#: benchmark object takes ~140 s on one core here.
ENV_COACD_TIMEOUT = "DEXBENCH_COACD_TIMEOUT"
DEFAULT_COACD_TIMEOUT = 1800.0


def coacd_timeout() -> float | None:
    """The CoACD time limit in seconds (``None``: none), from :data:`ENV_COACD_TIMEOUT`."""
    raw = os.environ.get(ENV_COACD_TIMEOUT, "").strip()
    if not raw:
        return DEFAULT_COACD_TIMEOUT
    try:
        value = float(raw)
    except ValueError:
        raise InvalidMeshError(
            f"{ENV_COACD_TIMEOUT}={raw!r}: give the seconds one CoACD run may take, or 0 for no limit"
        ) from None
    if not math.isfinite(value) or value < 0:
        raise InvalidMeshError(f"{ENV_COACD_TIMEOUT}={raw!r}: give a non-negative number of seconds (0: no limit)")
    return value or None


def coacd_pieces(mesh: trimesh.Trimesh, params: Any, label: str = "mesh") -> list[np.ndarray]:
    """Run CoACD on ``mesh`` with the knobs of ``params``; return each piece's vertices.

    With a time limit (:func:`coacd_timeout`) the run happens in a child Python process, killed at the limit with
    an error naming it (the child imports nothing of the caller's script); without one, in this process.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    limit = coacd_timeout()
    if limit is None:
        return _run_coacd(vertices, faces, params)
    import dataclasses
    import json
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="dexbench-coacd-") as tmp:
        folder = Path(tmp)
        np.savez(folder / "mesh.npz", vertices=vertices, faces=faces)
        (folder / "params.json").write_text(json.dumps(dataclasses.asdict(params)))
        code = "import sys; from dexbench_assets.processing import _coacd_child; _coacd_child(sys.argv[1])"
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]),
        }
        try:
            done = subprocess.run(
                [sys.executable, "-c", code, tmp], capture_output=True, text=True, env=env, timeout=limit, check=False
            )
        except subprocess.TimeoutExpired:
            raise InvalidMeshError(
                f"CoACD on {label} ran past its time limit of {limit:g} s; raise "
                f"{ENV_COACD_TIMEOUT} (seconds, 0: none) or use collision='convex_hull'"
            ) from None
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
            raise InvalidMeshError(f"CoACD on {label} failed: {last}")
        with np.load(folder / "pieces.npz") as pieces:
            return [pieces[f"p{i}"] for i in range(len(pieces.files))]


def _coacd_child(folder: str) -> None:
    """The child process's side of :func:`coacd_pieces`: read the mesh and params, write the pieces."""
    import json
    from types import SimpleNamespace

    with np.load(Path(folder) / "mesh.npz") as mesh:
        vertices, faces = mesh["vertices"], mesh["faces"]
    params = SimpleNamespace(**json.loads((Path(folder) / "params.json").read_text()))
    parts = _run_coacd(vertices, faces, params)
    np.savez(Path(folder) / "pieces.npz", **{f"p{i}": v for i, v in enumerate(parts)})


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, params: Any) -> list[np.ndarray]:
    import coacd

    coacd.set_log_level("error")
    cmesh = coacd.Mesh(vertices, faces)
    parts = coacd.run_coacd(
        cmesh,
        threshold=params.coacd_threshold,
        max_convex_hull=params.coacd_max_convex_hull,
        preprocess_mode=params.coacd_preprocess_mode,
        preprocess_resolution=params.coacd_preprocess_resolution,
        resolution=params.coacd_resolution,
        mcts_nodes=params.coacd_mcts_nodes,
        mcts_iterations=params.coacd_mcts_iterations,
        mcts_max_depth=params.coacd_mcts_max_depth,
        pca=params.coacd_pca,
        merge=params.coacd_merge,
        decimate=False,
        seed=params.coacd_seed,
    )
    return [np.asarray(v, dtype=np.float64) for v, _f in parts]


def collision_hulls(mesh: trimesh.Trimesh, params: Any, label: str) -> tuple[list[trimesh.Trimesh], float]:
    """Convex collision pieces of ``mesh`` for ``params``.

    ``convex_hull``: the convex hull of the full mesh (what MuJoCo collides a mesh geom with), uncapped unless
    ``params.max_hull_vertices`` is set (env v0's 64-vertex hull).
    ``coacd``: CoACD's pieces (each capped to ``params.max_hull_vertices`` if set); slivers are dropped.

    Returns:
        The hulls and the seconds spent in CoACD (0 for ``convex_hull``).
    """
    if params.collision == "convex_hull":
        hull = capped_hull(mesh.vertices, params.max_hull_vertices)
        if hull is None:
            raise InvalidMeshError(f"mesh file {label} has no convex hull with volume (flat mesh?)")
        return [hull], 0.0
    start = time.perf_counter()
    pieces = coacd_pieces(mesh, params, label)
    seconds = time.perf_counter() - start
    hulls = [h for h in (capped_hull(p, params.max_hull_vertices) for p in pieces) if h is not None]
    if hulls:
        total = sum(h.volume for h in hulls)
        hulls = [h for h in hulls if h.volume >= MIN_PIECE_VOLUME_FRACTION * total]
    if not hulls:  # CoACD gave nothing usable: fall back to the single convex hull
        fallback = capped_hull(mesh.vertices, params.max_hull_vertices)
        if fallback is None:
            raise InvalidMeshError(f"mesh file {label} has no convex hull with volume (flat mesh?)")
        hulls = [fallback]
    return hulls, seconds


def process_mesh(
    data: bytes,
    label: str,
    params: Any,
    *,
    mesh_scale: Sequence[float] = (1.0, 1.0, 1.0),
    apply_fit_rule: bool = False,
    density: float = 567.0,
    file_type: str = "stl",
) -> ProcessResult:
    """Full processing of one source file: load, validate, scale, fit, mass properties, repair, decompose.

    Mass, centre of mass, inertia and the compiled vertices come from MuJoCo's legacy inertia of the full
    scaled source mesh (as loaded, before repair), as in the original; see :mod:`dexbench_assets.inertia`.
    """
    raw = load_mesh(data, label, file_type)
    scale = np.asarray(mesh_scale, dtype=np.float64)
    mesh = raw.copy()
    mesh.apply_transform(np.diag([*scale, 1.0]))
    factor = 1.0
    if apply_fit_rule:
        ext = mesh.extents
        if np.min(ext) <= 0:
            raise InvalidMeshError(f"mesh file {label} is flat (extents {ext.tolist()})")
        factor = fit_scale(ext)
        if factor != 1.0:
            mesh.apply_scale(factor)
    mesh, info = repair_mesh(mesh, label)
    compiled = compile_mesh(binary_stl(raw), scale * factor, density, label)
    hulls, seconds = collision_hulls(mesh, params, label)
    return ProcessResult(
        visual=mesh,
        hulls=hulls,
        compiled=compiled,
        fit_scale=factor,
        coacd_seconds=seconds,
        repair=info,
        pieces_mass=pieces_mass_properties(hulls, density),
    )


def pieces_mass_properties(hulls: Sequence[trimesh.Trimesh], density: float) -> dict[str, Any]:
    """Mass, centre of mass and inertia about it (mesh frame) summed over convex pieces at ``density``.

    The ``collision-pieces`` mass rule of env v0 (:data:`dexbench.dynamics.V0`), from the pieces in float64 as
    the pipeline builds them (recorded in the entry's metadata as ``collision_mass_properties``).
    """
    masses = np.array([density * h.volume for h in hulls])
    coms = np.array([h.center_mass for h in hulls])
    total = float(masses.sum())
    com = (masses[:, None] * coms).sum(axis=0) / total
    inertia = np.zeros((3, 3))
    for h, m, c in zip(hulls, masses, coms, strict=True):
        d = c - com
        inertia += density * np.asarray(h.moment_inertia) + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    inertia = 0.5 * (inertia + inertia.T)
    return {"mass": total, "center_of_mass": com.tolist(), "inertia": inertia.tolist()}


def binary_stl(mesh: trimesh.Trimesh) -> bytes:
    """A deterministic binary STL of ``mesh`` (fixed header, float32, normals from the faces)."""
    tris = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    norm = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, norm, out=np.zeros_like(normals), where=norm > 0)
    record = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    out = np.zeros(len(tris), dtype=record)
    out["n"] = normals
    out["v"] = tris
    header = b"dexbench binary STL".ljust(80, b" ")
    return header + np.uint32(len(tris)).tobytes() + out.tobytes()


def write_binary_stl(mesh: trimesh.Trimesh, path: Path) -> None:
    """Write :func:`binary_stl` of ``mesh`` to ``path``."""
    with open(path, "wb") as fh:
        fh.write(binary_stl(mesh))
