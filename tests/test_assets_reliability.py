"""Hostile inputs to the asset cache (cleanup, edited metadata, limits, text), several variants each.

Cleanup: ``verify_cache`` removes only folders carrying the pipeline's marker. Metadata: edits are caught by the
checksum record; unverified entries are keyed by their actual bytes. Sources: HTTP (size cap, truncated bodies,
silent and dripping servers, all on 127.0.0.1) and unwritable caches. Workers: ``prepare_many`` workers exit
when their parent is killed with SIGKILL.
"""

# Fixtures are imported from assets_helpers, which pyflakes sees as unused / redefined:
# ruff: noqa: F401, F811
from __future__ import annotations

import http.server
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from assets_helpers import REPO, SHARED_MESHES, asset_env, needs_meshes

import dexbench_assets as da
import dexbench_assets.source as source_mod

pytestmark = needs_meshes
HULL = da.PipelineParams(collision="convex_hull")
MARKER = ".dexbench-asset"


def _mark(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    (path / MARKER).write_text("dexbench_assets cache folder\n")
    return path


# ----------------------------------------------------------------------------------- cleanup: verify


def test_verify_leaves_foreign_folders_alone(asset_env: Path) -> None:
    asset = da.prepare(da.request_for_object("cube"), HULL, progress=False)
    foreign = asset_env / "mug-0123456789abcdef"  # named like an entry, not ours
    foreign.mkdir()
    (foreign / "holiday.jpg").write_bytes(b"precious")
    no_meta = asset_env / "user_stuff-fedcba9876543210"
    no_meta.mkdir()
    old_tmp = asset_env / ".tmp-mug-0123456789abcdef-x"  # an old temp-like folder of someone else
    old_tmp.mkdir()
    (old_tmp / "notes.txt").write_text("mine")
    os.utime(old_tmp, (time.time() - 7 * 86400,) * 2)
    trash_like = asset_env / ".trash-whatever"
    trash_like.mkdir()
    problems = da.verify_cache()
    assert sorted(p.split(":")[0] for p in problems) == sorted([str(foreign), str(no_meta)])
    assert all("left alone" in p for p in problems)
    for kept in (foreign / "holiday.jpg", no_meta, old_tmp / "notes.txt", trash_like, asset.visual_mesh):
        assert kept.exists()


def test_verify_removes_only_its_own_corrupt_entries(asset_env: Path) -> None:
    good = da.prepare(da.request_for_object("cube"), HULL, progress=False)
    bad = da.prepare(da.request_for_object("pyramid"), HULL, progress=False)
    (bad.directory / "checksums.json").write_text("{")  # ours (marker) and corrupt
    ours_tmp = _mark(asset_env / f".tmp-mug-{'a' * 16}-crashed")
    os.utime(ours_tmp, (time.time() - 7 * 86400,) * 2)
    other_version = _mark(asset_env / f"mug-{'b' * 16}")
    (other_version / "metadata.json").write_text(json.dumps({"pipeline_version": 1, "name": "mug"}))
    from dexbench_assets.keys import key_of

    payload = {"pipeline_version": 1, "params": {"collision": "coacd"}}  # a pre-marker (v1) entry of ours
    v1 = asset_env / f"mug-{key_of(payload)}"
    v1.mkdir()
    (v1 / "metadata.json").write_text(
        json.dumps({"pipeline_version": 1, "name": "mug", "key": key_of(payload), "key_payload": payload})
    )
    problems = da.verify_cache()
    assert any(str(v1) in p and "pipeline version 1" in p and "kept" in p for p in problems) and v1.exists()
    assert any(str(bad.directory) in p and "(removed)" in p for p in problems)
    assert any(str(other_version) in p and "pipeline version 1" in p and "kept" in p for p in problems)
    assert not bad.directory.exists() and not ours_tmp.exists()
    assert other_version.exists() and good.visual_mesh.exists()
    assert da.verify_cache(remove=False) == [p for p in da.verify_cache(remove=False)]  # stable, nothing removed
    assert other_version.exists()


# ---------------------------------------------------------------------------------- metadata is covered


def _edit_metadata(asset: da.PreparedAsset, edit: Callable[[dict], None]) -> None:
    path = asset.directory / "metadata.json"
    md = json.loads(path.read_text())
    edit(md)
    path.write_text(json.dumps(md, indent=1, sort_keys=True) + "\n")


@pytest.mark.parametrize(
    "edit",
    [
        lambda md: md.update(mass=md["mass"] * 3),
        lambda md: md.update(center_of_mass=[c + 0.01 for c in md["center_of_mass"]]),
        lambda md: md["inertia"][0].__setitem__(0, md["inertia"][0][0] * 2),
        lambda md: md.update(collision_meshes=md["collision_meshes"][:0] + ["visual.stl"]),
        lambda md: md.update(density=567.0 * 2),
        lambda md: md.update(note="an added field"),
    ],
    ids=["mass_x3", "com_moved", "inertia", "collision_swapped", "density", "added_field"],
)
def test_edited_metadata_is_detected_and_rebuilt(asset_env: Path, edit: Callable[[dict], None]) -> None:
    req = da.request_for_object("cube")
    asset = da.prepare(req, HULL, progress=False)
    original = asset.metadata
    _edit_metadata(asset, edit)
    assert da.cache_status([req], HULL) == [("cube", "corrupt")]
    assert da.cached_asset(req, HULL) is None
    assert any("metadata.json" in p for p in da.verify_cache(remove=False))
    with pytest.warns(da.CacheWarning, match="corrupt"):
        rebuilt = da.prepare(req, HULL, progress=False)
    assert rebuilt.metadata["mass"] == original["mass"]
    assert rebuilt.metadata["center_of_mass"] == original["center_of_mass"]


def test_forged_verified_flag_is_refused_even_with_fixed_checksums(asset_env: Path) -> None:
    req = da.request_for_object("banana")  # a stand-in file: unverified, allowed by the test env
    asset = da.prepare(req, HULL, progress=False)
    assert asset.metadata["verified"] is False
    _edit_metadata(asset, lambda md: md.update(verified=True))
    assert da.cached_asset(req, HULL) is None
    # A forger who also rewrites checksums.json still contradicts the recorded source checksum.
    record_path = asset.directory / "checksums.json"
    record = json.loads(record_path.read_text())
    from dexbench_assets.fsops import sha256_file

    meta = asset.directory / "metadata.json"
    record["files"]["metadata.json"] = {"sha256": sha256_file(meta), "size": meta.stat().st_size}
    record_path.write_text(json.dumps(record))
    assert da.cached_asset(req, HULL) is None
    assert "contradicts" in " ".join(da.verify_cache(remove=False))


def test_unverified_entries_are_keyed_by_actual_bytes(
    asset_env: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = tmp_path / "src"
    shutil.copytree(SHARED_MESHES / "contactdb_objects", src / "contactdb_objects")
    cube = src / "contactdb_objects/cube.stl"
    right = cube.read_bytes()
    wrong = bytearray(right)
    wrong[10] ^= 0xFF  # header byte: same mesh, different checksum
    cube.write_bytes(bytes(wrong))
    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", str(src))
    monkeypatch.setenv("DEXBENCH_ALLOW_UNVERIFIED", "cube")
    req = da.request_for_object("cube")
    unverified = da.prepare(req, HULL, progress=False)
    assert unverified.metadata["verified"] is False
    assert unverified.directory.name != f"cube-{da.entry_key(req, HULL)}"  # not under the verified key
    cube.write_bytes(right)  # the right file becomes available: it is used, not the old wrong one
    assert da.cached_asset(req, HULL) is None
    fixed = da.prepare(req, HULL, progress=False)
    assert fixed.metadata["verified"] is True and fixed.directory.name == f"cube-{da.entry_key(req, HULL)}"
    cube.write_bytes(bytes(wrong))  # and back: the unverified entry is found again by its bytes
    assert da.cached_asset(req, HULL) == unverified
    monkeypatch.setenv("DEXBENCH_ALLOW_UNVERIFIED", "")  # opt-in withdrawn: only the verified entry is served
    assert da.cached_asset(req, HULL) == fixed
    shutil.rmtree(fixed.directory)
    assert da.cached_asset(req, HULL) is None
    with pytest.raises(da.ChecksumMismatchError):
        da.prepare(req, HULL, progress=False)


# ------------------------------------------------------------------------------------------ HTTP source


@contextmanager
def _server(handler: Callable[[socket.socket], None]) -> Iterator[str]:
    """A raw TCP server on 127.0.0.1 running ``handler(conn)`` per connection; yields its base URL."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    sock.listen(16)
    sock.settimeout(0.2)
    stop = threading.Event()
    conns: list[socket.socket] = []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
            except (TimeoutError, OSError):
                continue
            conns.append(conn)
            threading.Thread(target=_safe, args=(handler, conn, stop), daemon=True).start()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{sock.getsockname()[1]}/"
    finally:
        stop.set()
        thread.join(timeout=5)
        for c in conns:
            c.close()
        sock.close()


def _safe(handler: Callable[[socket.socket], None], conn: socket.socket, stop: threading.Event) -> None:
    try:
        conn.recv(65536)
        handler(conn) if not stop.is_set() else None
    except OSError:
        pass


def _cube_bytes() -> bytes:
    return (SHARED_MESHES / "contactdb_objects/cube.stl").read_bytes()


def _respond(conn: socket.socket, body: bytes, length: int | None = None) -> None:
    head = f"HTTP/1.1 200 OK\r\nContent-Length: {len(body) if length is None else length}\r\n\r\n"
    conn.sendall(head.encode() + body)
    conn.close()


@pytest.fixture
def fast_http(monkeypatch: pytest.MonkeyPatch) -> None:
    """Short timeouts so hostile-server tests take seconds (the defaults are checked separately)."""
    monkeypatch.setattr(source_mod, "HTTP_TIMEOUT_S", 0.5)
    monkeypatch.setattr(source_mod, "HTTP_TOTAL_TIMEOUT_S", 2.0)


def test_default_http_budget_is_well_under_the_old_184_s() -> None:
    assert source_mod.HTTP_TOTAL_TIMEOUT_S <= 60 and source_mod.HTTP_TIMEOUT_S <= source_mod.HTTP_TOTAL_TIMEOUT_S
    assert source_mod.MAX_DOWNLOAD_BYTES <= 256 * 1024 * 1024


@pytest.mark.parametrize("mode", ["silent", "drip", "headers_then_silent"])
def test_silent_or_dripping_server_fails_within_the_total_timeout(
    asset_env: Path, monkeypatch: pytest.MonkeyPatch, fast_http: None, mode: str
) -> None:
    def handler(conn: socket.socket) -> None:
        if mode == "silent":
            time.sleep(30)
        elif mode == "drip":  # never silent for a whole socket timeout, never done
            conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 1000000\r\n\r\n")
            for _ in range(300):
                conn.sendall(b"x")
                time.sleep(0.1)
        else:
            conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 684\r\n\r\n")
            time.sleep(30)

    with _server(handler) as url:
        monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", url)
        start = time.monotonic()
        with pytest.raises(da.MissingSourceError, match="cube") as err:
            da.prepare(da.request_for_object("cube"), HULL, progress=False)
        elapsed = time.monotonic() - start
    assert elapsed < 2.0 + 1.5, elapsed
    assert "\n" not in str(err.value) and "2 s at most" in str(err.value)
    assert not [p for p in asset_env.glob("*") if p.name != ".locks"]


@pytest.mark.parametrize("announced", [True, False])
def test_oversized_body_is_refused(
    asset_env: Path, monkeypatch: pytest.MonkeyPatch, fast_http: None, announced: bool
) -> None:
    monkeypatch.setattr(source_mod, "MAX_DOWNLOAD_BYTES", 100_000)
    body = b"x" * 300_000

    def handler(conn: socket.socket) -> None:
        if announced:
            _respond(conn, body)
        else:  # no Content-Length: read until close
            conn.sendall(b"HTTP/1.1 200 OK\r\nConnection: close\r\n\r\n" + body)
            conn.close()

    with _server(handler) as url:
        monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", url)
        with pytest.raises(da.MissingSourceError, match="100,000-byte cap"):
            da.prepare(da.request_for_object("cube"), HULL, progress=False)


def test_truncated_body_is_an_asset_error_and_retried(
    asset_env: Path, monkeypatch: pytest.MonkeyPatch, fast_http: None
) -> None:
    data = _cube_bytes()
    calls: list[int] = []

    def always_short(conn: socket.socket) -> None:
        calls.append(1)
        _respond(conn, data[: len(data) // 2], length=len(data))

    with _server(always_short) as url:
        monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", url)
        with pytest.raises(da.MissingSourceError, match="closed .* bytes before the end"):
            da.prepare(da.request_for_object("cube"), HULL, progress=False)
    assert len(calls) == source_mod.HTTP_ATTEMPTS

    def short_once(conn: socket.socket) -> None:
        calls.append(2)
        _respond(conn, data if calls.count(2) > 1 else data[:100], length=len(data))

    with _server(short_once) as url:
        monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", url)
        asset = da.prepare(da.request_for_object("cube"), HULL, progress=False)
    assert asset.metadata["verified"] is True and calls.count(2) == 2


# ------------------------------------------------------------------------------------- unwritable cache


@pytest.mark.parametrize("home", ["/sys/dexbench_home", "/proc/self/dexbench_home"])
def test_uncreatable_home_is_a_clear_error(monkeypatch: pytest.MonkeyPatch, home: str) -> None:
    monkeypatch.setenv("DEXBENCH_HOME", home)
    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", str(SHARED_MESHES))
    with pytest.raises(da.CacheAccessError) as err:
        da.prepare(da.request_for_object("cube"), HULL, progress=False)
    assert home in str(err.value) and "DEXBENCH_HOME" in str(err.value) and "\n" not in str(err.value)
    assert da.cache_status([da.request_for_object("cube")], HULL) == [("cube", "missing")]
    assert da.verify_cache() == []


def test_read_only_home_serves_ready_entries_and_refuses_builds(
    asset_env: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ready = da.prepare(da.request_for_object("cube"), HULL, progress=False)
    real_mkdtemp, real_mkdir = __import__("tempfile").mkdtemp, Path.mkdir

    def ro_mkdtemp(*args: object, **kwargs: object) -> str:
        raise OSError(30, "Read-only file system")

    def ro_mkdir(self: Path, *args: object, **kwargs: object) -> None:
        if str(self).startswith(str(asset_env)) and not self.exists():
            raise OSError(30, "Read-only file system")
        return real_mkdir(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr("tempfile.mkdtemp", ro_mkdtemp)
    monkeypatch.setattr(Path, "mkdir", ro_mkdir)
    shutil.rmtree(asset_env / ".locks")
    assert da.prepare(da.request_for_object("cube"), HULL, progress=False) == ready  # no write needed
    with pytest.raises(da.CacheAccessError, match=r"Read-only file system.*DEXBENCH_HOME") as err:
        da.prepare(da.request_for_object("pyramid"), HULL, progress=False)
    assert str(asset_env) in str(err.value)
    assert real_mkdtemp  # restored by monkeypatch


def test_read_only_home_with_chmod(asset_env: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root ignores file modes")
    ready = da.prepare(da.request_for_object("cube"), HULL, progress=False)
    asset_env.chmod(0o555)
    try:
        assert da.prepare(da.request_for_object("cube"), HULL, progress=False) == ready
        with pytest.raises(da.CacheAccessError, match="DEXBENCH_HOME"):
            da.prepare(da.request_for_object("pyramid"), HULL, progress=False)
    finally:
        asset_env.chmod(0o755)


# ----------------------------------------------------------------------------------------------- orphans


def _children(pid: int) -> set[int]:
    """All descendants of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            parents[int(stat.parent.name)] = int(fields[1])
        except (OSError, IndexError, ValueError):
            continue
    out, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - out
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _kill_and_check(code: str, env: dict[str, str], kill_signal: int, settle_s: float) -> None:
    parent = subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while len(_children(parent.pid)) < 3 and time.monotonic() < deadline:  # forkserver + 2 workers
        time.sleep(0.2)
    workers = _children(parent.pid)
    assert len(workers) >= 3, "workers did not start"
    time.sleep(settle_s)
    os.kill(parent.pid, kill_signal)
    parent.wait(timeout=30)
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [p for p in workers if _alive(p)], "workers outlived their parent"


_PREPARE_MANY = (
    "import dexbench_assets as da\n"
    "reqs = [da.request_for_object(n) for n in {names!r}]\n"
    "da.prepare_many(reqs, da.PipelineParams(collision={collision!r}), jobs=2, progress=False)\n"
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("kill_signal", [signal.SIGKILL, signal.SIGTERM])
def test_workers_exit_when_parent_is_killed(asset_env: Path, kill_signal: int) -> None:
    """Workers stuck on a silent server die within seconds of their parent."""

    def silent(conn: socket.socket) -> None:
        time.sleep(60)

    with _server(silent) as url:
        code = _PREPARE_MANY.format(names=("cube", "pyramid", "can", "mug"), collision="convex_hull")
        env = {**os.environ, "DEXBENCH_HOME": str(asset_env), "DEXBENCH_ASSET_SOURCE": url, "PYTHONPATH": str(REPO)}
        _kill_and_check(code, env, kill_signal, settle_s=0.5)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_in_coacd_exit_when_parent_is_killed(asset_env: Path) -> None:
    """The `assets prepare --jobs 2` case: workers inside CoACD (holding the GIL) die with a SIGKILLed parent."""
    code = _PREPARE_MANY.format(names=("mug", "scissors"), collision="coacd")  # CoACD: >= 7 s CPU each
    env = {
        **os.environ,
        "DEXBENCH_HOME": str(asset_env),
        "DEXBENCH_ASSET_SOURCE": str(SHARED_MESHES),
        "PYTHONPATH": str(REPO),
    }
    _kill_and_check(code, env, signal.SIGKILL, settle_s=2.0)
    assert not list(asset_env.glob("mug-*")) and not list(asset_env.glob("scissors-*"))  # killed, not finished
