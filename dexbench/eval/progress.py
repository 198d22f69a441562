"""Per-unit progress of an evaluation, written atomically beside its ``--out`` so a re-run resumes.

The file (``.<out name>.progress.json``) holds a fingerprint of what is evaluated (policies with the digest of
every file they read, model and code; objects, settings, protocol, env version, and the dexbench, MuJoCo and
asset pipeline versions: :func:`dexbench.eval.resume.evaluation_identity`) and the finished units. A re-run
with the same fingerprint skips those units; any other fingerprint starts afresh (the stale progress is
replaced). A saved unit that is not what the harness writes (a mangled or hand-made one) is dropped, with a
message, and run again. Units are deterministic, so a resumed evaluation gives the same results as an
uninterrupted one.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dexbench_assets.fsio import atomic_write_json

FORMAT = "dexbench-eval-progress/1"


def progress_path(out: str | Path) -> Path:
    """The progress file of the result ``out``."""
    out = Path(out)
    return out.with_name(f".{out.name}.progress.json")


def fingerprint(identity: Any) -> str:
    """sha256 of a JSON-able description of an evaluation."""
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()


class Progress:
    """Finished units of one evaluation, keyed ``"<run>/<object>"``; ``path=None`` keeps them in memory only."""

    def __init__(self, path: Path | None, key: str, checker: Callable[[str, Any], str | None] | None = None) -> None:
        """``checker(name, unit)``: why a saved unit is unusable (``None``: usable); unusable ones run again."""
        self.path, self.key, self.checker = path, key, checker
        self.units: dict[str, dict[str, Any]] = self._load()

    def _load(self) -> dict[str, dict[str, Any]]:
        if self.path is None or not self.path.is_file():
            return {}
        try:
            from dexbench.eval.card import strict_json_loads

            doc = strict_json_loads(self.path.read_bytes())
            if doc.get("format") == FORMAT and doc.get("fingerprint") == self.key and isinstance(doc["units"], dict):
                units = self._usable(doc["units"])
                print(f"dexbench: resuming from {self.path} ({len(units)} unit(s) done)", file=sys.stderr)
                return units
        except (OSError, ValueError, RecursionError, KeyError, AttributeError, TypeError):
            pass
        print(f"dexbench: {self.path} is from another evaluation; starting afresh", file=sys.stderr)
        return {}

    def _usable(self, units: dict[str, Any]) -> dict[str, dict[str, Any]]:
        kept = {}
        for name, unit in units.items():
            problem = self.checker(name, unit) if self.checker else None
            if problem is None:
                kept[name] = unit
            else:
                print(
                    f"dexbench: {self.path}: unit {name[:100]!r} is not one the harness writes ({problem}); "
                    "running it again",
                    file=sys.stderr,
                )
        return kept

    def add(self, name: str, unit: dict[str, Any]) -> None:
        """Record one finished unit (and save, atomically)."""
        self.units[name] = unit
        if self.path is not None:
            atomic_write_json(self.path, {"format": FORMAT, "fingerprint": self.key, "units": self.units}, indent=None)

    def remove(self) -> None:
        """Delete the progress file (after the result is written)."""
        if self.path is not None:
            self.path.unlink(missing_ok=True)
