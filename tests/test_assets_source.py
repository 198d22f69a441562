"""Source location, fetching and checksum verification of the asset pipeline."""

# Fixtures are imported from assets_helpers, which pyflakes sees as unused / redefined:
# ruff: noqa: F401, F811
from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from assets_helpers import SHARED_MESHES, asset_env, http_server, needs_meshes

import dexbench_assets as da

pytestmark = needs_meshes


def test_git_blob_sha1_matches_git() -> None:
    # `printf 'hello\n' | git hash-object --stdin`
    assert da.git_blob_sha1(b"hello\n") == "ce013625030ba8dba906f756967f9e9ca394464a"
    cube = da.request_for_object("cube")
    assert da.git_blob_sha1((SHARED_MESHES / cube.relpath).read_bytes()) == cube.git_sha1


def test_constants_and_manifest() -> None:
    assert da.DEFAULT_BASE_URL.startswith("https://raw.githubusercontent.com/huangwl18/geometry-dex/")
    assert da.UPSTREAM_COMMIT in da.DEFAULT_BASE_URL
    manifest = da.load_manifest()
    assert len(manifest["objects"]) == 114
    assert manifest["upstream"]["commit"] == da.UPSTREAM_COMMIT
    req = da.request_for_object("knife")
    assert req.mesh_scale == (1.2, 1.2, 4.0) and req.relpath == "contactdb_objects/knife.stl"
    with pytest.raises(KeyError, match="unknown object 'mugg'.*mug"):
        da.request_for_object("mugg")


def test_asset_source_default(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DEXBENCH_ASSET_SOURCE", raising=False)
    assert da.asset_source() == da.DEFAULT_BASE_URL


def _altered_source(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    (src / "contactdb_objects").mkdir(parents=True)
    data = bytearray((SHARED_MESHES / "contactdb_objects/cube.stl").read_bytes())
    data[10] ^= 0xFF  # inside the 80-byte STL header: still a valid mesh, different checksum
    (src / "contactdb_objects/cube.stl").write_bytes(bytes(data))
    return src


def test_checksum_mismatch_and_opt_in(asset_env: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = _altered_source(tmp_path)
    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", str(src))
    req = da.request_for_object("cube")
    actual = da.git_blob_sha1((src / req.relpath).read_bytes())
    with pytest.raises(da.ChecksumMismatchError) as err:
        da.prepare(req, progress=False)
    msg = str(err.value)
    assert req.git_sha1 in msg and actual in msg and "cube" in msg
    assert "DEXBENCH_ALLOW_UNVERIFIED" in msg and str(src / req.relpath) in msg
    assert da.cache_status([req]) == [("cube", "missing")]

    monkeypatch.setenv("DEXBENCH_ALLOW_UNVERIFIED", "foo, cube")
    asset = da.prepare(req, progress=False)
    assert asset.metadata["verified"] is False
    assert asset.metadata["source_git_sha1"] == actual
    assert da.cache_status([req]) == [("cube", "ready")]

    # Withdrawing the opt-in makes the unverified entry unusable again.
    monkeypatch.setenv("DEXBENCH_ALLOW_UNVERIFIED", "")
    assert da.cached_asset(req) is None
    with pytest.raises(da.ChecksumMismatchError):
        da.prepare(req, progress=False)

    monkeypatch.setenv("DEXBENCH_ALLOW_UNVERIFIED", "*")
    assert da.prepare(req, progress=False).metadata["verified"] is False


def test_stand_ins_need_opt_in(asset_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DEXBENCH_ALLOW_UNVERIFIED", "")
    with pytest.raises(da.ChecksumMismatchError, match="banana"):
        da.prepare(da.request_for_object("banana"), da.PipelineParams(collision="convex_hull"), progress=False)


def test_missing_local_file(asset_env: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    empty = tmp_path / "empty_source"
    empty.mkdir()
    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", str(empty))
    with pytest.raises(da.MissingSourceError) as err:
        da.prepare(da.request_for_object("mug"), progress=False)
    assert str(empty / "contactdb_objects/mug.stl") in str(err.value)
    assert "DEXBENCH_ASSET_SOURCE" in str(err.value)

    custom = da.MeshRequest(name="mine", local_path=str(tmp_path / "nope.stl"))
    with pytest.raises(da.MissingSourceError, match="nope.stl"):
        da.prepare(custom, progress=False)
    assert da.cache_status([custom]) == [("mine", "missing")]


def test_file_url_source(asset_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", SHARED_MESHES.as_uri())
    asset = da.prepare(da.request_for_object("cube"), da.PipelineParams(collision="convex_hull"), progress=False)
    assert asset.metadata["verified"] is True


def test_http_source_and_404(asset_env: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    with http_server(SHARED_MESHES) as url:
        monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", url)
        assert da.asset_source() == url
        req = da.request_for_object("cube")
        asset = da.prepare(req, da.PipelineParams(collision="convex_hull"), progress=False)
        assert asset.metadata["verified"] is True
        assert asset.metadata["source"] == url + req.relpath
        assert asset.metadata["source_git_sha1"] == req.git_sha1

        missing = da.MeshRequest(name="ghost", relpath="ycb_objects/ghost.stl", git_sha1="0" * 40)
        with pytest.raises(da.MissingSourceError) as err:
            da.prepare(missing, progress=False)
        msg = str(err.value)
        assert "404" in msg and url + "ycb_objects/ghost.stl" in msg and "ghost" in msg
        assert "DEXBENCH_ASSET_SOURCE" in msg

    # An altered file served over HTTP is refused as well.
    src = _altered_source(tmp_path)
    shutil.rmtree(asset_env)
    with http_server(src) as url:
        monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", url)
        with pytest.raises(da.ChecksumMismatchError, match=url):
            da.prepare(da.request_for_object("cube"), progress=False)


def test_connection_refused_is_clear(asset_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import socket

    with socket.socket() as s:  # a port with nobody listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr("dexbench_assets.source.HTTP_ATTEMPTS", 1)
    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", f"http://127.0.0.1:{port}/meshes")
    with pytest.raises(da.MissingSourceError, match=rf"127\.0\.0\.1:{port}/meshes/contactdb_objects/cube\.stl"):
        da.prepare(da.request_for_object("cube"), progress=False)


def test_request_validation(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="name"):
        da.MeshRequest(name="Bad Name", local_path="/x.stl")
    with pytest.raises(ValueError, match="exactly one"):
        da.MeshRequest(name="x")
    with pytest.raises(ValueError, match="git_sha1"):
        da.MeshRequest(name="x", relpath="a/b.stl")
    with pytest.raises(ValueError, match="relpath"):
        da.MeshRequest(name="x", relpath="../b.stl", git_sha1="0" * 40)
    with pytest.raises(ValueError, match="mesh_scale"):
        da.MeshRequest(name="x", local_path="/x.stl", mesh_scale=(1.0, 0.0, 1.0))
    req = da.MeshRequest(name="x", local_path=str(tmp_path / "m.stl"), mesh_scale=[1, 2, 3])  # type: ignore[arg-type]
    assert req.mesh_scale == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="collision"):
        da.PipelineParams(collision="vhacd")  # type: ignore[arg-type]
