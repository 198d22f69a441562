"""Where source meshes come from, how they are fetched, and how they are verified."""

from __future__ import annotations

import hashlib
import os
import pathlib
import time
import urllib.parse
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .errors import ChecksumMismatchError, MissingSourceError

if TYPE_CHECKING:  # http.client / urllib.request load only for downloads (import time)
    import http.client
from .records import DEFAULT_BASE_URL, UPSTREAM_COMMIT, UPSTREAM_REPO, MeshRequest

ENV_SOURCE = "DEXBENCH_ASSET_SOURCE"
ENV_ALLOW_UNVERIFIED = "DEXBENCH_ALLOW_UNVERIFIED"
#: Seconds one socket operation of a download may block.
HTTP_TIMEOUT_S = 10.0
#: Seconds all attempts of one download may take together (a silent server fails within this).
HTTP_TOTAL_TIMEOUT_S = 40.0
HTTP_ATTEMPTS = 3
#: Largest mesh file accepted from an http(s) source (a 200k-triangle binary STL is ~10 MB).
MAX_DOWNLOAD_BYTES = 64 * 1024 * 1024
#: Largest local mesh file read (checked before reading: the file is read whole into memory).
MAX_LOCAL_BYTES = 256 * 1024 * 1024
_CHUNK = 1 << 16


def git_blob_sha1(data: bytes) -> str:
    """Git's blob SHA-1 of ``data`` (sha1 of ``b"blob <size>"``, a NUL byte, then ``data``)."""
    h = hashlib.sha1(b"blob %d\0" % len(data))
    h.update(data)
    return h.hexdigest()


def asset_source() -> str:
    """``$DEXBENCH_ASSET_SOURCE`` (folder, file:// URL or http(s) base URL), else the pinned upstream URL.

    Raises:
        MissingSourceError: the variable holds control characters or an unparsable URL (the message names it).
    """
    value = os.environ.get(ENV_SOURCE, "").strip()
    if value and (not value.isprintable() or len(value) > 4096):
        raise MissingSourceError(
            f"{ENV_SOURCE} holds control characters or is over 4096 characters; set it to "
            "a folder, a file:// URL or an http(s) base URL"
        )
    if value:
        _split(value)
    return value or DEFAULT_BASE_URL


def _split(source: str) -> urllib.parse.SplitResult:
    """``urlsplit`` with a one-line error naming the variable for a malformed URL (e.g. ``http://[x``)."""
    try:
        parts = urllib.parse.urlsplit(source)
        parts.port  # noqa: B018 - raises ValueError for a bad port
    except ValueError as err:
        raise MissingSourceError(
            f"{ENV_SOURCE}={source[:200]!r} is not a valid folder or URL ({err}); set it to "
            "a folder, a file:// URL or an http(s) base URL"
        ) from None
    return parts


def allowed_unverified() -> frozenset[str]:
    """Object names listed in ``$DEXBENCH_ALLOW_UNVERIFIED`` (``*`` allows all)."""
    raw = os.environ.get(ENV_ALLOW_UNVERIFIED, "")
    return frozenset(p.strip() for p in raw.split(",") if p.strip())


def is_unverified_allowed(name: str) -> bool:
    """Whether the user opted in to using an unverified file for object ``name``."""
    allowed = allowed_unverified()
    return "*" in allowed or name in allowed


def is_url(source: str) -> bool:
    """Whether a source is an http(s) URL."""
    return _split(source).scheme.lower() in ("http", "https")


def _local_root(source: str) -> pathlib.Path:
    if source.lower().startswith("file:"):
        import urllib.request

        parts = urllib.parse.urlsplit(source)
        return pathlib.Path(urllib.request.url2pathname(parts.path))
    return pathlib.Path(source).expanduser()


@dataclass(frozen=True)
class SourceFile:
    """Bytes of one source mesh plus where they came from and whether they were verified."""

    data: bytes
    location: str
    git_sha1: str
    verified: bool | None  # None: user mesh with no expected checksum


_FIX = (
    f"Set {ENV_SOURCE} to a folder holding the geometry-dex meshes (the folder dex_envs/assets/stls/hand/ of "
    f"{UPSTREAM_REPO} at commit {UPSTREAM_COMMIT}), or check your network connection."
)


def locate(request: MeshRequest, source: str | None = None) -> str:
    """The path or URL the request's source file is read from."""
    if request.local_path is not None:
        return request.local_path
    source = asset_source() if source is None else source
    assert request.relpath is not None
    if is_url(source):
        return source.rstrip("/") + "/" + urllib.parse.quote(request.relpath)
    return str(_local_root(source) / request.relpath)


class _TooLarge(Exception):
    pass


def _read_capped(resp: http.client.HTTPResponse, url: str, deadline: float) -> bytes:
    """Read a response body in chunks, refusing bodies over the cap and stopping at the deadline."""
    import http.client

    length = resp.headers.get("Content-Length")
    if length is not None and length.isdigit() and int(length) > MAX_DOWNLOAD_BYTES:
        raise _TooLarge(f"{url} announces {int(length):,} bytes")
    chunks, total = [], 0
    while chunk := resp.read1(_CHUNK):  # what has arrived (read() would wait for a full chunk)
        total += len(chunk)
        if total > MAX_DOWNLOAD_BYTES:
            raise _TooLarge(f"{url} sent more than {MAX_DOWNLOAD_BYTES:,} bytes")
        if time.monotonic() > deadline:
            raise TimeoutError(f"download exceeded {HTTP_TOTAL_TIMEOUT_S:g} s")
        chunks.append(chunk)
    if length is not None and length.isdigit() and total < int(length):
        raise http.client.IncompleteRead(b"", int(length) - total)
    return b"".join(chunks)


def _fetch_url(url: str, name: str, what: str | None = None, fix: str = _FIX) -> bytes:
    """Download ``url`` with retries, a per-operation and a total timeout, and a size cap.

    ``what``: the file in messages (default: ``the mesh of object <name>``); ``fix``: the sentence that ends them.
    """
    what = what or f"the mesh of object {name!r}"
    import http.client
    import urllib.error
    import urllib.request

    deadline = time.monotonic() + HTTP_TOTAL_TIMEOUT_S
    last: BaseException | None = None
    for attempt in range(HTTP_ATTEMPTS):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        try:
            with urllib.request.urlopen(url, timeout=min(HTTP_TIMEOUT_S, remaining)) as resp:
                return _read_capped(resp, url, deadline)
        except _TooLarge as exc:
            raise MissingSourceError(
                f"refusing {what}: {exc}, over the {MAX_DOWNLOAD_BYTES:,}-byte cap. " + fix
            ) from exc
        except urllib.error.HTTPError as exc:
            if 300 <= exc.code < 400:  # a redirect loop, or a redirect urllib will not follow: not retried
                raise MissingSourceError(
                    f"could not fetch {what}: HTTP {exc.code}, too many redirects or a "
                    f"redirect that cannot be followed, for {url}. " + fix
                ) from exc
            if 400 <= exc.code < 500:
                raise MissingSourceError(
                    f"could not fetch {what}: HTTP {exc.code} {exc.reason} for {url}. " + fix
                ) from exc
            last = exc
        except (urllib.error.URLError, http.client.HTTPException, TimeoutError, ConnectionError, OSError) as exc:
            last = exc  # IncompleteRead is an HTTPException: retried
        time.sleep(min(0.5 * (attempt + 1), max(0.0, deadline - time.monotonic())))
    reason = getattr(last, "reason", last) or f"no answer within {HTTP_TOTAL_TIMEOUT_S:g} s"
    reason = (str(reason).splitlines() or [""])[0][:300]
    if isinstance(last, http.client.IncompleteRead):
        reason = f"the connection closed {last.expected} bytes before the end of the file"
    raise MissingSourceError(
        f"could not fetch {what} from {url} ({HTTP_ATTEMPTS} attempts, "
        f"{HTTP_TOTAL_TIMEOUT_S:g} s at most): {reason}. " + fix
    ) from last


def _read_local(path: pathlib.Path, what: str) -> bytes:
    """A local mesh file's bytes, refusing one over :data:`MAX_LOCAL_BYTES` before reading it."""
    try:
        size = path.stat().st_size
        if size > MAX_LOCAL_BYTES:
            raise MissingSourceError(
                f"{what} {path} is {size:,} bytes, over the {MAX_LOCAL_BYTES:,}-byte limit of "
                "a mesh file; simplify the mesh first"
            )
        return path.read_bytes()
    except OSError as exc:
        raise MissingSourceError(f"cannot read {what} at {path}: {exc}") from exc


def read_source(request: MeshRequest, source: str | None = None) -> SourceFile:
    """Fetch and verify the request's source file.

    Raises:
        MissingSourceError: the file does not exist / cannot be downloaded.
        ChecksumMismatchError: the file's git blob SHA-1 differs from the expected one and the object is not
            listed in ``$DEXBENCH_ALLOW_UNVERIFIED``.
    """
    location = locate(request, source)
    if request.local_path is not None:
        path = pathlib.Path(location)
        if not path.is_file():
            raise MissingSourceError(f"mesh file of custom object {request.name!r} not found: {path}")
        data = _read_local(path, f"the mesh file of custom object {request.name!r}")
        return SourceFile(data, location, git_blob_sha1(data), None)
    if is_url(location):
        data = _fetch_url(location, request.name)
    else:
        path = pathlib.Path(location)
        if not path.is_file():
            root = _local_root(asset_source() if source is None else source)
            where = "" if root.is_dir() else f" (the source folder {root} does not exist)"
            raise MissingSourceError(
                f"mesh file of object {request.name!r} not found: expected {path}{where}. "
                f"It is {request.relpath} in the pinned upstream folder {DEFAULT_BASE_URL}. " + _FIX
            )
        data = _read_local(path, f"the mesh file of object {request.name!r}")
    actual = git_blob_sha1(data)
    verified = actual == request.git_sha1
    if not verified and not is_unverified_allowed(request.name):
        raise ChecksumMismatchError(
            f"checksum mismatch for object {request.name!r}: {location} has git blob SHA-1 {actual}, "
            f"expected {request.git_sha1} (the file at {UPSTREAM_REPO}@{UPSTREAM_COMMIT}). "
            f"Re-download it from {DEFAULT_BASE_URL}{request.relpath}, or, if you trust this file, "
            f"opt in with {ENV_ALLOW_UNVERIFIED}={request.name} (comma-separated names, or * for all)."
        )
    return SourceFile(data, location, actual, verified)
