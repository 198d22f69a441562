"""The cache's public API: find, build-and-publish (under a per-entry lock), status and verification.

Entries are content-addressed (:mod:`dexbench_assets.keys`), built by :mod:`dexbench_assets.build` into a
temp folder and published by an atomic rename; :mod:`dexbench_assets.entries` validates them on every load.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import shutil
import sys
import time
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import filelock

from .build import build_entry
from .entries import check_entry, load_entry
from .errors import CacheAccessError, CacheWarning, MissingSourceError
from .fsops import (
    LOCK_DIR,
    TMP_PREFIX,
    TRASH_PREFIX,
    access_error,
    cache_root,
    clean_temps,
    entry_lock,
    fsync_dir,
    is_abandoned_temp,
    is_ours,
    remove_tree,
    writable_root,
)
from .keys import ENTRY_RE, key_of, key_payload
from .metadata import METADATA_NAME, InvalidEntry, read_json
from .params import PipelineParams
from .records import PIPELINE_VERSION, MeshRequest, PreparedAsset
from .source import SourceFile, asset_source, is_unverified_allowed, is_url, read_source

#: The default pipeline parameters (a frozen, shared instance).
DEFAULT_PARAMS = PipelineParams()


def resolve(
    request: MeshRequest, params: PipelineParams, *, fetch: bool
) -> tuple[dict[str, Any], str, SourceFile | None]:
    """The key payload, key and (when it had to be read) source file of ``request``.

    A verified benchmark object is keyed by its expected checksum without reading it. A custom mesh, and a
    benchmark object allowed to be unverified, are keyed by the checksum of their actual bytes, so a wrong file
    never shadows the right one. For an http(s) source that means a download; with ``fetch=False`` such an
    object is looked up under its verified key only.
    """
    source = None
    if request.local_path is not None:
        source = read_source(request)
    elif is_unverified_allowed(request.name) and (fetch or not is_url(asset_source())):
        source = read_source(request)
    payload = key_payload(request, params, source.git_sha1 if source is not None else request.git_sha1)
    return payload, key_of(payload), source


@contextlib.contextmanager
def _entry_locked(root: pathlib.Path, name: str, key: str, progress: bool) -> Iterator[None]:
    lock = entry_lock(root, name, key)
    try:
        try:
            lock.acquire(timeout=0.05)
        except filelock.Timeout:
            if progress:
                print(f"dexbench: waiting for another process preparing {name}...", file=sys.stderr, flush=True)
            lock.acquire()
    except OSError as exc:
        raise access_error(root, exc, "take the entry lock") from exc
    try:
        yield
    finally:
        lock.release()


def _publish(tmp: pathlib.Path, final: pathlib.Path, name: str, key: str) -> PreparedAsset:
    try:
        os.rename(tmp, final)
    except OSError:
        # Someone else published first (only possible without the lock, e.g. on a lock-less filesystem).
        state, theirs, _ = check_entry(final, name, key)
        if state == "ready" and theirs is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            return theirs
        remove_tree(final)
        os.rename(tmp, final)
    fsync_dir(final.parent)
    return load_entry(final, name, key)


def _make_room(final: pathlib.Path, state: str, reason: str) -> None:
    """Clear the way for a build at ``final`` (never removes a folder this pipeline did not create)."""
    if state == "foreign":
        raise CacheAccessError(f"{final} is in the way and was not created by dexbench_assets: move it away")
    if state == "corrupt":
        warnings.warn(f"dexbench: cache entry {final} is corrupt ({reason}); rebuilding", CacheWarning, 4)
    if state != "missing":
        remove_tree(final)


def _build_locked(
    request: MeshRequest,
    params: PipelineParams,
    resolved: tuple[dict[str, Any], str, SourceFile | None],
    root: pathlib.Path,
    progress: bool,
) -> PreparedAsset:
    payload, key, source = resolved
    final = root / f"{request.name}-{key}"
    state, asset, reason = check_entry(final, request.name, key)
    if asset is not None:
        return asset
    clean_temps(root, request.name, key)
    _make_room(final, state, reason)
    start = time.perf_counter()
    if progress:
        print(f"dexbench: preparing {request.name} ({params.collision})...", end="", file=sys.stderr, flush=True)
    try:
        tmp = build_entry(request, params, source or read_source(request), payload, key, root)
        asset = _publish(tmp, final, request.name, key)
    except BaseException:
        if progress:
            print(" failed", file=sys.stderr, flush=True)
        raise
    if progress:
        print(f" done in {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
    return asset


def prepare(request: MeshRequest, params: PipelineParams = DEFAULT_PARAMS, *, progress: bool = True) -> PreparedAsset:
    """Return the valid cached asset for ``request``, building and publishing it first if needed.

    A corrupt entry is removed and rebuilt with a :class:`CacheWarning`. A ready entry is served from a
    read-only cache; building needs a writable one.

    Raises:
        MissingSourceError, ChecksumMismatchError, InvalidMeshError: the source cannot be used.
        CacheAccessError: the cache folder cannot be written (a file, read-only, a foreign folder in the way).
    """
    resolved = resolve(request, params, fetch=True)
    key = resolved[1]
    _, asset, _ = check_entry(cache_root() / f"{request.name}-{key}", request.name, key)
    if asset is not None:
        return asset
    root = writable_root()
    with _entry_locked(root, request.name, key, progress):
        try:
            return _build_locked(request, params, resolved, root, progress)
        except OSError as exc:  # source problems are AssetErrors already: this is the cache folder
            raise access_error(root, exc, "write a new entry") from exc


def cached_asset(request: MeshRequest, params: PipelineParams = DEFAULT_PARAMS) -> PreparedAsset | None:
    """The valid cached entry for ``request`` or None; never builds or downloads (a local file is hashed)."""
    try:
        _, key, _ = resolve(request, params, fetch=False)
    except MissingSourceError:
        return None
    _, asset, _ = check_entry(cache_root() / f"{request.name}-{key}", request.name, key)
    return asset


def cache_status(requests: Sequence[MeshRequest], params: PipelineParams = DEFAULT_PARAMS) -> list[tuple[str, str]]:
    """``(name, "ready" | "missing" | "corrupt")`` for each request, in order; never builds or removes.

    An entry built from an unverified file that is no longer allowed counts as ``"missing"``; a foreign folder
    in an entry's place as ``"corrupt"``.
    """
    out = []
    for req in requests:
        try:
            _, key, _ = resolve(req, params, fetch=False)
        except MissingSourceError:
            out.append((req.name, "missing"))
            continue
        state, _, _ = check_entry(cache_root() / f"{req.name}-{key}", req.name, key)
        out.append((req.name, {"stale": "missing", "foreign": "corrupt"}.get(state, state)))
    return out


def verify_cache(params: PipelineParams | None = None, *, remove: bool = True) -> list[str]:
    """Re-check every entry under the cache root (full file hashes); return the problems found.

    Only folders this pipeline created (its marker file) are ever removed: entries of this pipeline version
    that fail their checksums, and abandoned build leftovers. Anything else named like an entry is reported and
    left alone, as are entries of other pipeline versions (another installed version may use them).

    Args:
        params: only check entries built with these params (all entries if None).
        remove: remove our corrupt entries and our abandoned temp folders.
    """
    root = cache_root()
    if root.exists() and not root.is_dir():
        raise CacheAccessError(f"the cache root {root} is a file, not a folder: set DEXBENCH_HOME to a folder")
    if not root.is_dir():
        return []
    problems: list[str] = []
    for path in sorted(root.iterdir()):
        if not path.is_dir() or path.name == LOCK_DIR:
            continue
        if path.name.startswith((TMP_PREFIX, TRASH_PREFIX)):
            if remove and is_abandoned_temp(root, path):
                shutil.rmtree(path, ignore_errors=True)
            continue
        m = ENTRY_RE.fullmatch(path.name)
        if m is not None:
            problems += _verify_entry(root, path, m["name"], m["key"], params, remove)
    return problems


def _verify_entry(
    root: pathlib.Path, path: pathlib.Path, name: str, key: str, params: PipelineParams | None, remove: bool
) -> list[str]:
    md = _readable_metadata(path)
    if not is_ours(path):
        if _is_v1_entry(path, md):
            return [f"{path}: built by pipeline version 1 (this is {PIPELINE_VERSION}); kept"]
        return [f"{path}: not created by dexbench_assets (no marker file); left alone"]
    if params is not None and md is not None and md.get("params") != params.as_dict():
        return []
    if md is not None and md.get("pipeline_version") != PIPELINE_VERSION:
        return [f"{path}: built by pipeline version {md.get('pipeline_version')} (this is {PIPELINE_VERSION}); kept"]
    try:
        load_entry(path, name, key)
        return []
    except InvalidEntry as exc:
        problem = f"{path}: {exc}"
    if remove:
        with _entry_locked(root, name, key, progress=False):
            if check_entry(path, name, key)[0] == "corrupt":
                remove_tree(path)
                problem += " (removed)"
    return [problem]


def _is_v1_entry(path: pathlib.Path, md: dict[str, Any] | None) -> bool:
    """Whether an unmarked folder is an entry of pipeline v1 (before markers): its name and key agree."""
    if md is None or md.get("pipeline_version") != 1 or not isinstance(md.get("key_payload"), dict):
        return False
    return path.name == f"{md.get('name')}-{md.get('key')}" and key_of(md["key_payload"]) == md.get("key")


def _readable_metadata(path: pathlib.Path) -> dict[str, Any] | None:
    try:
        md = read_json(path / METADATA_NAME)
    except InvalidEntry:
        return None
    return md if isinstance(md, dict) else None
