"""Where a robot hand's model files come from, and how they are fetched and verified (as the object meshes are).

A :class:`HandSource` lists a model folder's files in a public repository, each at a pinned commit with its git
blob SHA-1. :func:`hand_folder` returns a local folder holding them: ``$DEXBENCH_HAND_SOURCE/<folder>`` when the
variable names a local copy (checked file by file, used in place), else the cache's copy, fetched from
GitHub at the pinned commits on first use and verified before it is used. Files marked optional (visual meshes
without a pinned checksum) are used when a local copy has them and never fetched: a hand builds without them.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import tempfile
from dataclasses import dataclass

from .errors import ChecksumMismatchError, MissingSourceError
from .fsio import atomic_write_bytes
from .fsops import cache_root
from .source import _fetch_url, _read_local, git_blob_sha1

ENV_HAND_SOURCE = "DEXBENCH_HAND_SOURCE"


@dataclass(frozen=True)
class HandFile:
    """One file of a hand model: its path in the model folder, the commit it is pinned at, its blob SHA-1.

    ``git_sha1`` ``None``: an optional file (a visual mesh with no pinned checksum), used when present locally.
    """

    path: str
    commit: str
    git_sha1: str | None

    @property
    def optional(self) -> bool:
        """Whether the hand builds without it."""
        return self.git_sha1 is None


@dataclass(frozen=True)
class HandSource:
    """A hand model's folder in a public repository (``repo``, ``folder``) and its files."""

    repo: str
    folder: str
    files: tuple[HandFile, ...]
    licence: str

    def url(self, file: HandFile) -> str:
        """The raw GitHub URL of ``file`` at its pinned commit."""
        return f"https://raw.githubusercontent.com/{self.repo}/{file.commit}/{self.folder}/{file.path}"

    @property
    def required(self) -> tuple[HandFile, ...]:
        """The files the physics needs (every one verified)."""
        return tuple(f for f in self.files if not f.optional)


def _fix(source: HandSource) -> str:
    return (
        f"Set {ENV_HAND_SOURCE} to a folder holding {source.folder}/ of {source.repo} (its files at the commits "
        "dexbench pins), or check your network connection."
    )


def _verify(source: HandSource, file: HandFile, data: bytes, where: str) -> None:
    actual = git_blob_sha1(data)
    if actual != file.git_sha1:
        raise ChecksumMismatchError(
            f"checksum mismatch for hand file {file.path}: {where} has git blob SHA-1 {actual}, expected "
            f"{file.git_sha1} (the file at {source.repo}@{file.commit}); replace it with that version. " + _fix(source)
        )


def _local(source: HandSource, root: pathlib.Path) -> pathlib.Path:
    folder = root / pathlib.Path(source.folder).name
    if not folder.is_dir():
        raise MissingSourceError(
            f"{ENV_HAND_SOURCE}={root}: no folder {folder.name}/ there (expected {folder}). " + _fix(source)
        )
    for file in source.required:
        path = folder / file.path
        if not path.is_file():
            raise MissingSourceError(f"hand file {file.path} not found: expected {path}. " + _fix(source))
        _verify(source, file, _read_local(path, f"hand file {file.path}"), str(path))
    return folder


def _cached(source: HandSource) -> pathlib.Path:
    digest = git_blob_sha1("".join(f"{f.path}@{f.commit}:{f.git_sha1}\n" for f in source.required).encode())[:12]
    folder = cache_root() / "hands" / f"{pathlib.Path(source.folder).name}-{digest}"
    if all((folder / f.path).is_file() for f in source.required):
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        for file in source.required:
            data = _fetch_url(source.url(file), file.path, f"hand file {file.path}", _fix(source))
            _verify(source, file, data, source.url(file))
            (tmp / file.path).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(tmp / file.path, data)
        if folder.exists():  # a partial copy: replaced whole
            shutil.rmtree(folder)
        os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def hand_folder(source: HandSource) -> pathlib.Path:
    """A local folder holding ``source``'s files, verified (see the module doc)."""
    value = os.environ.get(ENV_HAND_SOURCE, "").strip()
    if value:
        if not value.isprintable() or len(value) > 4096:
            raise MissingSourceError(f"{ENV_HAND_SOURCE} holds control characters or is over 4096 characters")
        return _local(source, pathlib.Path(value).expanduser())
    return _cached(source)


def missing_optional(source: HandSource, folder: pathlib.Path) -> tuple[str, ...]:
    """The optional files (visual meshes) ``folder`` lacks."""
    return tuple(f.path for f in source.files if f.optional and not (folder / f.path).is_file())


__all__ = ["ENV_HAND_SOURCE", "HandFile", "HandSource", "hand_folder", "missing_optional"]
