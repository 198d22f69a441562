"""Content-addressed, atomically published cache of prepared assets, and the prepare entry points."""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing as mp
import os
import pathlib
import re
import shutil
import sys
import tempfile
import time
import uuid
import warnings
from collections.abc import Sequence
from importlib import metadata as importlib_metadata
from typing import Any

import filelock

from .errors import AssetError, CacheWarning, MissingSourceError
from .processing import mass_properties, process_mesh, write_binary_stl
from .source import (
    ENV_ALLOW_UNVERIFIED,
    ENV_SOURCE,
    _is_url,
    asset_source,
    git_blob_sha1,
    is_unverified_allowed,
    read_source,
)
from .spec import PIPELINE_VERSION, MeshRequest, PipelineParams, PreparedAsset

ENV_HOME = "DEXBENCH_HOME"
#: The default pipeline parameters (a frozen, shared instance).
DEFAULT_PARAMS = PipelineParams()
METADATA_NAME = "metadata.json"
VISUAL_NAME = "visual.stl"
_ENTRY_RE = re.compile(r"^(?P<name>[a-z0-9_]+)-(?P<key>[0-9a-f]{16})$")
_TMP_PREFIX = ".tmp-"
_TRASH_PREFIX = ".trash-"
_LOCK_DIR = ".locks"
#: Leftover temp dirs older than this are removed by :func:`verify_cache` even without their lock.
_STALE_TMP_S = 24 * 3600.0


def cache_root() -> pathlib.Path:
    """Cache root: ``$DEXBENCH_HOME`` or the platform user cache dir for ``dexbench``; created on demand."""
    env = os.environ.get(ENV_HOME, "").strip()
    if env:
        root = pathlib.Path(env).expanduser()
    else:
        import platformdirs

        root = pathlib.Path(platformdirs.user_cache_dir("dexbench"))
    root.mkdir(parents=True, exist_ok=True)
    return root


# --------------------------------------------------------------------------------------------- keys


def _key_payload(request: MeshRequest, params: PipelineParams) -> dict[str, Any]:
    if request.local_path is not None:
        path = pathlib.Path(request.local_path)
        if not path.is_file():
            raise MissingSourceError(f"mesh file of custom object {request.name!r} not found: {path}")
        source_sha = git_blob_sha1(path.read_bytes())
    else:
        source_sha = request.git_sha1
    return {
        "source_git_sha1": source_sha,
        "mesh_scale": list(request.mesh_scale),
        "density": request.density,
        "apply_fit_rule": request.apply_fit_rule,
        "params": params.as_dict(),
        "pipeline_version": PIPELINE_VERSION,
    }


def _key_of(payload: dict[str, Any]) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def entry_key(request: MeshRequest, params: PipelineParams = DEFAULT_PARAMS) -> str:
    """The 16-hex-digit cache key of ``request`` processed with ``params``."""
    return _key_of(_key_payload(request, params))


# --------------------------------------------------------------------------------------- validation


class _Invalid(Exception):
    """An entry directory exists but must not be used (reason in args[0])."""


def _sha256_file(path: pathlib.Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _load_entry(directory: pathlib.Path, name: str | None = None, key: str | None = None) -> PreparedAsset:
    """Validate an entry directory fully (metadata, key, every file's size and sha256)."""
    meta_path = directory / METADATA_NAME
    try:
        md = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise _Invalid("metadata.json is missing") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _Invalid(f"metadata.json is unreadable: {exc}") from exc
    if not isinstance(md, dict):
        raise _Invalid("metadata.json is not an object")
    try:
        if md["pipeline_version"] != PIPELINE_VERSION:
            raise _Invalid(f"pipeline version {md['pipeline_version']} != {PIPELINE_VERSION}")
        if name is not None and md["name"] != name:
            raise _Invalid(f"metadata names {md['name']!r}, expected {name!r}")
        if key is not None and md["key"] != key:
            raise _Invalid(f"metadata key {md['key']} != {key}")
        if directory.name != f"{md['name']}-{md['key']}":
            raise _Invalid("directory name does not match metadata name/key")
        if _key_of(md["key_payload"]) != md["key"]:
            raise _Invalid("metadata key does not match its key payload")
        files = md["files"]
        visual = md["visual_mesh"]
        collision = list(md["collision_meshes"])
        if visual not in files or not collision or any(c not in files for c in collision):
            raise _Invalid("metadata lists mesh files without checksums")
        for rel, info in files.items():
            if "/" in rel or "\\" in rel or rel.startswith("."):
                raise _Invalid(f"bad file name in metadata: {rel!r}")
            path = directory / rel
            try:
                size = path.stat().st_size
            except FileNotFoundError as exc:
                raise _Invalid(f"{rel} is missing") from exc
            if size != info["size"]:
                raise _Invalid(f"{rel} has {size} bytes, expected {info['size']} (truncated?)")
            if _sha256_file(path) != info["sha256"]:
                raise _Invalid(f"{rel} sha256 does not match metadata")
    except (KeyError, TypeError) as exc:
        raise _Invalid(f"metadata.json lacks field {exc}") from exc
    return PreparedAsset(
        name=md["name"],
        directory=directory,
        visual_mesh=directory / visual,
        collision_meshes=tuple(directory / c for c in collision),
        metadata=md,
    )


def _usable_unverified(asset: PreparedAsset) -> str | None:
    """Why an entry built from an unverified file may not be used now (None = usable)."""
    md = asset.metadata
    if md.get("verified") is not False:
        return None
    if not is_unverified_allowed(asset.name):
        return f"built from an unverified file and {asset.name!r} is not in ${ENV_ALLOW_UNVERIFIED}"
    source = md.get("source", "")
    if source and not _is_url(source):
        path = pathlib.Path(source)
        if path.is_file() and git_blob_sha1(path.read_bytes()) != md.get("source_git_sha1"):
            return f"its unverified source file {path} has changed"
    return None


def _check(directory: pathlib.Path, name: str, key: str) -> tuple[str, PreparedAsset | None, str]:
    """Return (state, asset, reason): state is ready / missing / corrupt / stale."""
    if not directory.exists():
        return "missing", None, "not built"
    try:
        asset = _load_entry(directory, name, key)
    except _Invalid as exc:
        return "corrupt", None, str(exc)
    reason = _usable_unverified(asset)
    if reason:
        return "stale", None, reason
    return "ready", asset, ""


# ------------------------------------------------------------------------------------- filesystem


def _fsync_dir(path: pathlib.Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove_tree(path: pathlib.Path) -> None:
    """Remove a directory: rename it out of the way first so it never looks like a half-valid entry."""
    if not path.exists():
        return
    trash = path.with_name(f"{_TRASH_PREFIX}{path.name}-{uuid.uuid4().hex[:8]}")
    try:
        os.rename(path, trash)
    except OSError:
        trash = path
    shutil.rmtree(trash, ignore_errors=True)


def _lock(root: pathlib.Path, name: str, key: str) -> filelock.FileLock:
    lock_dir = root / _LOCK_DIR
    lock_dir.mkdir(parents=True, exist_ok=True)
    return filelock.FileLock(str(lock_dir / f"{name}-{key}.lock"))


def _clean_temps(root: pathlib.Path, name: str, key: str) -> None:
    """Remove leftovers of crashed builds of this entry (call with the entry's lock held)."""
    for prefix in (f"{_TMP_PREFIX}{name}-{key}-", f"{_TRASH_PREFIX}{name}-{key}-"):
        for p in root.glob(prefix + "*"):
            shutil.rmtree(p, ignore_errors=True)


def _write_json(path: pathlib.Path, obj: Any) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(obj, fh, indent=1, sort_keys=True)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())


def _library_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for dist in ("trimesh", "coacd", "numpy", "scipy", "mujoco"):
        try:
            out[dist] = importlib_metadata.version(dist)
        except importlib_metadata.PackageNotFoundError:
            out[dist] = None
    return out


# ------------------------------------------------------------------------------------------ build


def _build(
    request: MeshRequest, params: PipelineParams, payload: dict[str, Any], key: str, root: pathlib.Path
) -> pathlib.Path:
    """Fetch, verify, process and write a complete entry into a fresh temp dir; return the temp dir."""
    t_start = time.perf_counter()
    src = read_source(request)
    if request.local_path is not None and src.git_sha1 != payload["source_git_sha1"]:
        raise AssetError(f"mesh file {src.location} of {request.name!r} changed while being prepared; retry")
    label = src.location
    origin = request.relpath or request.local_path or "x.stl"
    suffix = pathlib.PurePosixPath(origin).suffix.lstrip(".") or "stl"
    t_proc = time.perf_counter()
    res = process_mesh(
        src.data,
        label,
        params,
        mesh_scale=request.mesh_scale,
        apply_fit_rule=request.apply_fit_rule,
        file_type=suffix,
    )
    process_s = time.perf_counter() - t_proc
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f"{_TMP_PREFIX}{request.name}-{key}-", dir=root))
    try:
        os.chmod(tmp, 0o755)
        write_binary_stl(res.visual, tmp / VISUAL_NAME)
        collision = []
        for i, hull in enumerate(res.hulls):
            fname = f"collision_{i:03d}.stl"
            write_binary_stl(hull, tmp / fname)
            collision.append(fname)
        files = {}
        for fname in [VISUAL_NAME, *collision]:
            path = tmp / fname
            with open(path, "rb+") as fh:
                os.fsync(fh.fileno())
            files[fname] = {"sha256": _sha256_file(path), "size": path.stat().st_size}
        visual = res.visual
        md: dict[str, Any] = {
            "name": request.name,
            "pipeline_version": PIPELINE_VERSION,
            "key": key,
            "key_payload": payload,
            "kind": "user" if request.local_path is not None else "benchmark",
            "source": src.location,
            "source_relpath": request.relpath,
            "source_git_sha1": src.git_sha1,
            "expected_git_sha1": request.git_sha1,
            "verified": src.verified,
            "mesh_scale": list(request.mesh_scale),
            "apply_fit_rule": request.apply_fit_rule,
            "fit_scale": res.fit_scale,
            "density": request.density,
            "params": params.as_dict(),
            "hull_count": len(res.hulls),
            "vertex_counts": [len(h.vertices) for h in res.hulls],
            "visual_vertices": len(visual.vertices),
            "visual_faces": len(visual.faces),
            "visual_watertight": bool(visual.is_watertight),
            "visual_volume": float(visual.volume) if visual.is_watertight else None,
            "repair": res.repair,
            "extents": visual.extents.tolist(),
            "bounds": visual.bounds.tolist(),
            **mass_properties(res.hulls, request.density),
            "library_versions": _library_versions(),
            "timings": {
                "fetch_s": t_proc - t_start,
                "process_s": process_s,
                "coacd_s": res.coacd_seconds,
                "total_s": time.perf_counter() - t_start,
            },
            "visual_mesh": VISUAL_NAME,
            "collision_meshes": collision,
            "files": files,
            "created_unix": time.time(),
        }
        _write_json(tmp / METADATA_NAME, md)  # written last: its presence marks a complete entry
        _fsync_dir(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return tmp


def _publish(tmp: pathlib.Path, final: pathlib.Path, name: str, key: str) -> PreparedAsset:
    try:
        os.rename(tmp, final)
    except OSError:
        # Someone else published first (only possible without the lock, e.g. on a lock-less filesystem).
        state, theirs, _ = _check(final, name, key)
        if state == "ready" and theirs is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            return theirs
        _remove_tree(final)
        os.rename(tmp, final)
    _fsync_dir(final.parent)
    return _load_entry(final, name, key)


def prepare(request: MeshRequest, params: PipelineParams = DEFAULT_PARAMS, *, progress: bool = True) -> PreparedAsset:
    """Return the valid cached asset for ``request``, building and publishing it first if needed.

    A corrupt entry is removed and rebuilt with a :class:`CacheWarning`.

    Raises:
        MissingSourceError, ChecksumMismatchError, InvalidMeshError: the source cannot be used.
    """
    root = cache_root()
    payload = _key_payload(request, params)
    key = _key_of(payload)
    final = root / f"{request.name}-{key}"
    state, asset, _ = _check(final, request.name, key)
    if asset is not None:
        return asset
    lock = _lock(root, request.name, key)
    try:
        lock.acquire(timeout=0.05)
    except filelock.Timeout:
        if progress:
            msg = f"dexbench: waiting for another process preparing {request.name}..."
            print(msg, file=sys.stderr, flush=True)
        lock.acquire()
    try:
        state, asset, reason = _check(final, request.name, key)
        if asset is not None:
            return asset
        _clean_temps(root, request.name, key)
        if state == "corrupt":
            warnings.warn(f"dexbench: cache entry {final} is corrupt ({reason}); rebuilding", CacheWarning, 2)
        if state != "missing":
            _remove_tree(final)
        start = time.perf_counter()
        if progress:
            msg = f"dexbench: preparing {request.name} ({params.collision})..."
            print(msg, end="", file=sys.stderr, flush=True)
        try:
            tmp = _build(request, params, payload, key, root)
            asset = _publish(tmp, final, request.name, key)
        except BaseException:
            if progress:
                print(" failed", file=sys.stderr, flush=True)
            raise
        if progress:
            print(f" done in {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
        return asset
    finally:
        lock.release()


def cached_asset(request: MeshRequest, params: PipelineParams = DEFAULT_PARAMS) -> PreparedAsset | None:
    """The valid cached entry for ``request`` or None; never builds (a custom mesh's file is hashed)."""
    try:
        payload = _key_payload(request, params)
    except MissingSourceError:
        return None
    key = _key_of(payload)
    _, asset, _ = _check(cache_root() / f"{request.name}-{key}", request.name, key)
    return asset


def cache_status(requests: Sequence[MeshRequest], params: PipelineParams = DEFAULT_PARAMS) -> list[tuple[str, str]]:
    """``(name, "ready" | "missing" | "corrupt")`` for each request, in order; never builds or removes.

    An entry built from an unverified file that is no longer allowed counts as ``"missing"``.
    """
    root = cache_root()
    out = []
    for req in requests:
        try:
            key = _key_of(_key_payload(req, params))
        except MissingSourceError:
            out.append((req.name, "missing"))
            continue
        state, _, _ = _check(root / f"{req.name}-{key}", req.name, key)
        out.append((req.name, "missing" if state == "stale" else state))
    return out


def verify_cache(params: PipelineParams | None = None, *, remove: bool = True) -> list[str]:
    """Re-check every entry under the cache root (full file hashes); return the problems found.

    Args:
        params: only check entries built with these params (all entries if None).
        remove: remove corrupt and outdated entries, and stale leftovers of crashed builds.
    """
    root = cache_root()
    problems: list[str] = []
    for path in sorted(root.iterdir()):
        if not path.is_dir():
            continue
        if path.name.startswith((_TMP_PREFIX, _TRASH_PREFIX)):
            if remove and _is_abandoned(root, path):
                shutil.rmtree(path, ignore_errors=True)
            continue
        m = _ENTRY_RE.match(path.name)
        if not m:
            continue
        name, key = m["name"], m["key"]
        try:
            asset = _load_entry(path, name, key)
        except _Invalid as exc:
            if params is not None and not _params_match(path, params):
                continue
            problems.append(f"{path}: {exc}" + (" (removed)" if remove else ""))
            if remove:
                with _lock(root, name, key):
                    if path.exists():
                        try:
                            _load_entry(path, name, key)
                        except _Invalid:
                            _remove_tree(path)
            continue
        if params is not None and asset.metadata.get("params") != params.as_dict():
            continue
    return problems


def _params_match(path: pathlib.Path, params: PipelineParams) -> bool:
    try:
        md = json.loads((path / METADATA_NAME).read_text(encoding="utf-8"))
        return md.get("params") == params.as_dict()
    except Exception:
        return True  # unreadable metadata: cannot tell, treat as a problem for every params


def _is_abandoned(root: pathlib.Path, path: pathlib.Path) -> bool:
    """Whether a temp/trash dir belongs to no running build (its entry lock is free, or it is very old)."""
    rest = path.name.split("-", 1)[1] if "-" in path.name else ""
    m = re.match(r"^([a-z0-9_]+)-([0-9a-f]{16})-", rest)
    try:
        age = time.time() - path.stat().st_mtime
    except OSError:
        return False
    if age > _STALE_TMP_S:
        return True
    if not m:
        return False
    lock = _lock(root, m[1], m[2])
    try:
        lock.acquire(timeout=0)
    except filelock.Timeout:
        return False
    lock.release()
    return True


# ---------------------------------------------------------------------------------- prepare_many


_ENV_PASSED = (ENV_HOME, ENV_SOURCE, ENV_ALLOW_UNVERIFIED)


def _worker(request: MeshRequest, params: PipelineParams, env: dict[str, str | None]) -> PreparedAsset:
    for k, v in env.items():  # forkserver children inherit the server's environment, not the caller's
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    return prepare(request, params, progress=False)


def _mp_context() -> mp.context.BaseContext:
    methods = mp.get_all_start_methods()
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


def prepare_many(
    requests: Sequence[MeshRequest],
    params: PipelineParams = DEFAULT_PARAMS,
    *,
    jobs: int = 1,
    progress: bool = True,
) -> list[PreparedAsset]:
    """Prepare several requests (in ``jobs`` worker processes); results are in input order.

    Raises:
        AssetError: after every other request has finished, if any failed; names each failure and why.
    """
    from tqdm.auto import tqdm

    requests = list(requests)
    results: list[PreparedAsset | None] = [None] * len(requests)
    todo = []
    for i, req in enumerate(requests):
        asset = cached_asset(req, params)
        if asset is None:
            todo.append(i)
        else:
            results[i] = asset
    failures: dict[int, BaseException] = {}
    bar = tqdm(
        total=len(requests),
        initial=len(requests) - len(todo),
        desc="dexbench: preparing objects",
        unit="obj",
        disable=not progress,
        file=sys.stderr,
    )
    try:
        if jobs <= 1 or len(todo) <= 1:
            for i in todo:
                bar.set_postfix_str(requests[i].name)
                try:
                    results[i] = prepare(requests[i], params, progress=False)
                except Exception as exc:
                    failures[i] = exc
                bar.update()
        else:
            env = {k: os.environ.get(k) for k in _ENV_PASSED}
            env[ENV_HOME] = str(cache_root())
            env[ENV_SOURCE] = asset_source()
            pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=_mp_context())
            try:
                futures = {pool.submit(_worker, requests[i], params, env): i for i in todo}
                for fut in cf.as_completed(futures):
                    i = futures[fut]
                    try:
                        results[i] = fut.result()
                    except Exception as exc:
                        failures[i] = exc
                    bar.set_postfix_str(requests[i].name)
                    bar.update()
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown(wait=True)
    finally:
        bar.close()
    if failures:
        lines = [f"  {requests[i].name}: {type(e).__name__}: {e}" for i, e in sorted(failures.items())]
        head = f"failed to prepare {len(failures)} of {len(requests)} objects:\n"
        raise AssetError(head + "\n".join(lines))
    return [r for r in results if r is not None]
