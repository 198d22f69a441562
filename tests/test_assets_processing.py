"""Mesh processing: validation, fit rule, repair, collision geometry, MuJoCo loadability, determinism."""

# Fixtures are imported from assets_helpers, which pyflakes sees as unused / redefined:
# ruff: noqa: F401, F811
from __future__ import annotations

import hashlib
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh
from assets_helpers import SHARED_MESHES, asset_env, needs_meshes, unique_vertex_count, write_stl

import dexbench_assets as da
from dexbench_assets.processing import capped_hull, farthest_point_indices, fit_scale, load_mesh

HULL = da.PipelineParams(collision="convex_hull")


def _load(path: Path) -> trimesh.Trimesh:
    return trimesh.load(path, file_type="stl", force="mesh")


def test_fit_rule_scales_big_custom_box_down(asset_env: Path, tmp_path: Path) -> None:
    path = write_stl(trimesh.creation.box(extents=(1.0, 0.5, 0.2)), tmp_path / "big_box.stl")
    req = da.MeshRequest(name="big_box", local_path=str(path), apply_fit_rule=True)
    asset = da.prepare(req, HULL, progress=False)
    ext = np.sort(asset.metadata["extents"])
    assert ext[-1] == pytest.approx(0.130, abs=1e-6)
    assert ext[0] <= 0.065 + 1e-9
    assert asset.metadata["fit_scale"] == pytest.approx(0.13)
    assert asset.metadata["verified"] is None and asset.metadata["kind"] == "user"
    assert asset.metadata["source_git_sha1"] == da.git_blob_sha1(path.read_bytes())
    assert np.sort(_load(asset.visual_mesh).extents)[-1] == pytest.approx(0.130, abs=1e-6)
    # the fit rule is applied after mesh_scale; a flat-ish plate is limited by its shortest side
    req2 = da.MeshRequest(name="plate", local_path=str(path), mesh_scale=(0.1, 0.2, 1.0), apply_fit_rule=True)
    ext2 = np.sort(da.prepare(req2, HULL, progress=False).metadata["extents"])
    assert ext2[-1] <= 0.130 + 1e-9 and ext2[0] <= 0.065 + 1e-9
    assert max(ext2[-1] / 0.130, ext2[0] / 0.065) == pytest.approx(1.0)


def test_fit_rule_never_scales_up(asset_env: Path, tmp_path: Path) -> None:
    path = write_stl(trimesh.creation.box(extents=(0.01, 0.02, 0.03)), tmp_path / "small.stl")
    asset = da.prepare(da.MeshRequest(name="small", local_path=str(path), apply_fit_rule=True), HULL, progress=False)
    assert asset.metadata["fit_scale"] == 1.0
    assert asset.metadata["extents"] == pytest.approx([0.01, 0.02, 0.03], abs=1e-7)


@needs_meshes
def test_shipped_meshes_unchanged_by_fit_rule(asset_env: Path) -> None:
    manifest = da.load_manifest()
    for obj in manifest["objects"][::10]:
        mesh = _load(SHARED_MESHES / obj["mesh"])
        assert fit_scale(mesh.extents) == 1.0, obj["name"]
    # Benchmark requests: only the manifest's mesh_scale is applied (knife: 1.2, 1.2, 4.0)
    knife = da.request_for_object("knife")
    raw = _load(SHARED_MESHES / knife.relpath)
    asset = da.prepare(knife, HULL, progress=False)
    assert asset.metadata["fit_scale"] == 1.0
    assert asset.metadata["extents"] == pytest.approx(raw.extents * np.array(knife.mesh_scale), rel=1e-5)
    expected_bounds = (raw.bounds * np.array(knife.mesh_scale)).ravel()
    assert np.ravel(asset.metadata["bounds"]) == pytest.approx(expected_bounds, abs=1e-6)
    # and the same mesh with the fit rule requested is still not rescaled
    cube = da.request_for_object("cube")
    fitted = da.MeshRequest(name="cube", relpath=cube.relpath, git_sha1=cube.git_sha1, apply_fit_rule=True)
    assert da.prepare(fitted, HULL, progress=False).metadata["fit_scale"] == 1.0


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "empty"),
        (bytes(range(256)) * 7, "could not be read|no usable triangles"),
        (b"solid x\nthis is not an stl\nendsolid x\n", "could not be read|no usable triangles"),
    ],
    ids=["empty", "garbage", "bad-ascii"],
)
def test_invalid_files_raise(asset_env: Path, tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "bad.stl"
    path.write_bytes(content)
    with pytest.raises(da.InvalidMeshError, match=match) as err:
        da.prepare(da.MeshRequest(name="bad", local_path=str(path)), HULL, progress=False)
    assert str(path) in str(err.value)
    assert not [p for p in asset_env.iterdir() if not p.name.startswith(".")]


def test_flat_mesh_raises(asset_env: Path, tmp_path: Path) -> None:
    flat = trimesh.Trimesh(
        vertices=[[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0], [0.05, 0.05, 0]],
        faces=[[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]],
        process=False,
    )
    path = write_stl(flat, tmp_path / "flat.stl")
    with pytest.raises(da.InvalidMeshError, match="zero volume|flat") as err:
        da.prepare(da.MeshRequest(name="flat", local_path=str(path)), progress=False)
    assert "flat.stl" in str(err.value)


def test_nonfinite_vertices_raise() -> None:
    mesh = trimesh.creation.box()
    mesh.vertices[0] = [np.nan, 0, 0]
    data = mesh.export(file_type="stl")
    with pytest.raises(da.InvalidMeshError, match="non-finite"):
        load_mesh(data, "nan.stl")


def test_other_formats_and_scene_load(asset_env: Path, tmp_path: Path) -> None:
    path = tmp_path / "two.obj"
    a = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    b = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    b.apply_translation((0.05, 0, 0))
    path.write_text(trimesh.Scene([a, b]).export(file_type="obj"))
    asset = da.prepare(da.MeshRequest(name="two_boxes", local_path=str(path)), HULL, progress=False)
    assert asset.metadata["visual_faces"] == 24


@needs_meshes
def test_inward_normals_are_fixed(asset_env: Path) -> None:
    asset = da.prepare(da.request_for_object("d_marbles"), HULL, progress=False)
    visual = _load(asset.visual_mesh)
    assert visual.volume > 0
    raw = _load(SHARED_MESHES / "ycb_objects/d_marbles.stl")
    assert raw.volume < 0


def test_farthest_point_sampling_deterministic_and_capped() -> None:
    pts = trimesh.creation.icosphere(subdivisions=4).vertices
    idx = farthest_point_indices(pts, 32)
    assert len(idx) == 32 and np.array_equal(idx, farthest_point_indices(pts, 32))
    hull = capped_hull(pts, 32)
    assert hull is not None and len(hull.vertices) <= 32 and hull.is_watertight
    assert hull.volume > 0.8 * (4 / 3 * np.pi)  # still a good sphere


def _compile_with_meshes(paths: list[Path], maxhullvert: int | None = None) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="obj", pos=[0, 0, 0.1])
    body.add_freejoint()
    for i, path in enumerate(paths):
        mesh = spec.add_mesh(name=f"m{i}", file=str(path))
        if maxhullvert:
            mesh.maxhullvert = maxhullvert
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"m{i}", density=567.0)
    return spec.compile()


@needs_meshes
@pytest.mark.parametrize("collision", ["convex_hull", "coacd"])
def test_outputs_load_in_mujoco_and_respect_cap(asset_env: Path, collision: str) -> None:
    params = da.PipelineParams(collision=collision, max_hull_vertices=24)  # type: ignore[arg-type]
    asset = da.prepare(da.request_for_object("small_marker"), params, progress=False)
    md = asset.metadata
    cap = 24 if collision == "coacd" else None  # the cap applies to CoACD pieces only
    if collision == "convex_hull":
        assert md["hull_count"] == 1
    else:
        assert md["hull_count"] >= 2
    for path, count in zip(asset.collision_meshes, md["vertex_counts"], strict=True):
        assert unique_vertex_count(path) == count
        assert cap is None or count <= cap
    model = _compile_with_meshes(list(asset.collision_meshes))
    assert model.nmesh == md["hull_count"]
    assert cap is None or int(model.mesh_vertnum.max()) <= cap
    assert model.body_mass[1] == pytest.approx(567.0 * md["collision_volume"], rel=2e-3)
    visual = _compile_with_meshes([asset.visual_mesh])
    assert visual.nmesh == 1


@needs_meshes
def test_convex_hull_is_uncapped_full_hull(asset_env: Path) -> None:
    asset = da.prepare(da.request_for_object("mug"), HULL, progress=False)
    raw_hull = _load(SHARED_MESHES / "contactdb_objects/mug.stl").convex_hull
    assert len(raw_hull.vertices) > 64  # the old cap
    assert unique_vertex_count(asset.collision_meshes[0]) == len(raw_hull.vertices)
    assert asset.metadata["collision_volume"] == pytest.approx(raw_hull.volume, rel=1e-6)
    model = _compile_with_meshes(list(asset.collision_meshes))
    assert int(model.mesh_vertnum[0]) == len(raw_hull.vertices)  # MuJoCo's hull of it is the same hull


@needs_meshes
def test_coacd_is_deterministic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", str(SHARED_MESHES))
    digests = []
    for run in range(2):
        monkeypatch.setenv("DEXBENCH_HOME", str(tmp_path / f"home{run}"))
        assets = [da.prepare(da.request_for_object(n), progress=False) for n in ("cube", "small_marker")]
        digests.append(
            [hashlib.sha256(p.read_bytes()).hexdigest() for a in assets for p in (a.visual_mesh, *a.collision_meshes)]
        )
        assert assets[1].metadata["hull_count"] >= 2
    assert digests[0] == digests[1]


def test_coacd_runs_under_a_time_limit(monkeypatch):
    """CoACD runs in a child process killed at DEXBENCH_COACD_TIMEOUT, with an error naming the variable."""
    import time

    import numpy as np
    import trimesh

    from dexbench_assets.errors import InvalidMeshError
    from dexbench_assets.params import PipelineParams
    from dexbench_assets.processing import _run_coacd, coacd_pieces

    mesh = trimesh.creation.annulus(0.02, 0.04, 0.03)
    params = PipelineParams()
    inline = _run_coacd(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), params)
    child = coacd_pieces(mesh, params, "annulus")
    assert len(child) == len(inline) and all(np.array_equal(a, b) for a, b in zip(child, inline, strict=True))
    monkeypatch.setenv("DEXBENCH_COACD_TIMEOUT", "0.05")
    start = time.perf_counter()
    with pytest.raises(
        InvalidMeshError,
        match=r"CoACD on annulus ran past its time limit of 0.05 s; raise "
        r"DEXBENCH_COACD_TIMEOUT",
    ):
        coacd_pieces(mesh, params, "annulus")
    assert time.perf_counter() - start < 10
    for bad in ("soon", "-1", "nan"):
        monkeypatch.setenv("DEXBENCH_COACD_TIMEOUT", bad)
        with pytest.raises(InvalidMeshError, match="DEXBENCH_COACD_TIMEOUT="):
            coacd_pieces(mesh, params, "annulus")
