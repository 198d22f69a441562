"""Output paths of the commands that write files: checked before any work and again just before writing.

A result or table is written atomically (a temporary file renamed over the target), which would replace
whatever the target is. So a target must be a regular file or not exist yet; it may not be a link, a device,
a FIFO or a socket, nor one of the command's own inputs (a policy's model file, card or code), nor a file of
a leaderboard's own data (``entries/``, ``reported/``, ``schema.json``), nor inside the installed packages
(``dexbench``, ``dexbench_assets``: their own schema and manifests). ``-`` writes to standard output.
"""

from __future__ import annotations

import os
import stat
import sys
from collections.abc import Iterable
from pathlib import Path

from dexbench_assets.fsio import atomic_write_text

#: The output name that means standard output.
STDOUT = "-"
#: What a leaderboard folder holds that no command output may replace (besides ``schema.json`` for ``schema``).
LEADERBOARD_DATA = ("entries", "reported")


def is_stdout(out: str | os.PathLike[str] | None) -> bool:
    """Whether an output path is ``-`` (standard output)."""
    return out is not None and os.fspath(out) == STDOUT


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def leaderboard_data_of(out: Path) -> Path | None:
    """The leaderboard folder whose own data ``out`` would replace (``entries/``, ``reported/``, ``schema.json``)."""
    target = out.parent.resolve() / out.name
    for folder in target.parents:
        if (folder / "entries").is_dir() and (folder / "schema.json").is_file():
            if target == folder / "schema.json" or any(folder / d in target.parents for d in LEADERBOARD_DATA):
                return folder
    return None


def _package_of(out: Path) -> Path | None:
    """The installed package folder (``dexbench``, ``dexbench_assets``: their schema and manifests) of ``out``."""
    import importlib.util

    target = out.parent.resolve() / out.name
    for name in ("dexbench", "dexbench_assets"):
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            continue
        for location in spec.submodule_search_locations:
            if Path(location).resolve() in target.parents:
                return Path(location).resolve()
    return None


def check_out_path(
    out: str | os.PathLike[str], flag: str = "--out", *, inputs: Iterable[Path] = (), allow: Iterable[Path] = ()
) -> None:
    """Refuse an output path whose replacement would destroy something (see the module doc); ``-`` is fine.

    ``inputs``: files the command reads (the output may not be one of them); ``allow``: leaderboard files this
    command is meant to write (``leaderboard schema --out leaderboard/schema.json``).
    """
    if is_stdout(out):
        return
    out = Path(out)
    if os.path.islink(out):
        raise ValueError(
            f"{flag} {out} is a symbolic link; give the path of a regular file (writing would replace the link)"
        )
    try:
        st = os.stat(out)
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise ValueError(f"{flag} {out}: cannot be checked ({err.strerror or err})") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{flag} {out} is a directory; give a file path")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ValueError(
            f"{flag} {out} is not a regular file (a device, FIFO or socket); give a regular file's "
            f"path, or {STDOUT} for standard output"
        )
    if not out.parent.is_dir():
        raise ValueError(f"{flag} {out}: folder {out.parent} does not exist (or is not a folder)")
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {out}: folder {out.parent} is not writable")
    if st is not None and not os.access(out, os.W_OK):
        raise ValueError(f"{flag} {out} exists and is not writable")
    for path in inputs:
        if st is not None and Path(path).exists() and _same_file(out, Path(path)):
            raise ValueError(f"{flag} {out} is an input of this command ({path}); give another output path")
    package = _package_of(out)
    if package is not None:
        raise ValueError(
            f"{flag} {out} is inside the installed {package.name} package ({package}); write somewhere else"
        )
    if any(out.parent.resolve() / out.name == Path(a).parent.resolve() / Path(a).name for a in allow):
        return
    board = leaderboard_data_of(out)
    if board is not None:
        raise ValueError(
            f"{flag} {out} is part of the leaderboard's own data in {board}; write somewhere else "
            "(entries are added with `dexbench leaderboard submit`)"
        )


def write_output(
    out: str | os.PathLike[str],
    text: str,
    flag: str = "--out",
    *,
    inputs: Iterable[Path] = (),
    allow: Iterable[Path] = (),
) -> None:
    """Write ``text`` to ``out`` (atomically) or to standard output for ``-``, re-checking the path first."""
    if is_stdout(out):
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    inputs = list(inputs)
    check_out_path(out, flag, inputs=inputs, allow=allow)  # again: the path may have changed during the work
    atomic_write_text(out, text)


def path_lock(path: str | os.PathLike[str], timeout: float = 0.0):  # noqa: ANN201 - a filelock.FileLock
    """An inter-process lock of one output path (in the temporary folder: nothing is left beside the user's file).

    ``timeout`` 0: fail at once when another process holds it (``filelock.Timeout``); the caller says which.
    """
    import hashlib
    import tempfile

    import filelock

    target = Path(path).parent.resolve() / Path(path).name
    digest = hashlib.sha256(str(target).encode()).hexdigest()[:20]
    return filelock.FileLock(str(Path(tempfile.gettempdir()) / f"dexbench-{digest}.lock"), timeout=timeout)


__all__ = ["STDOUT", "check_out_path", "is_stdout", "leaderboard_data_of", "path_lock", "write_output"]
