"""Result JSON (schema version 4): build it from harness output and write it atomically.

A result holds R training runs (one policy each) of one method on one task family, each evaluated on every
object of a split with the protocol's fixed episode seeds. Its format (version, JSON Schema, older versions) is
:mod:`dexbench.eval.schema`; its derived numbers (summaries, aggregates) are :mod:`dexbench.eval.aggregates`;
reading and checking a file is :mod:`dexbench.eval.validation` (re-exported here).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import json
import platform
import subprocess
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from dexbench.eval.aggregates import compute_aggregates, object_summary
from dexbench.eval.protocol import BOOTSTRAP, DEFAULT_TRACK, protocol_record
from dexbench.eval.schema import SCHEMA_VERSION, objects_sha256, result_schema
from dexbench.eval.settings import EvalSettings
from dexbench.eval.validation import (
    Issue,
    ResultValidationError,
    load_result,
    parse_result,
    schema_issues,
    semantic_issues,
    validate_result,
)
from dexbench.objects import SPLITS
from dexbench.tasks import get_task
from dexbench_assets.fsio import atomic_write_json, atomic_write_text

#: Where the running dexbench code lives (its git checkout, when it is one): the default ``code`` record.
CODE_DIR = Path(str(importlib.util.find_spec("dexbench").origin)).resolve().parents[1]
#: Keys that vary between identical evaluations (excluded when comparing runs).
VOLATILE_KEYS = ("timestamp", "timing")


def _git_info(path: Path) -> dict[str, Any]:
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(path), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    remote = git("config", "--get", "remote.origin.url") or "local"
    return {
        "repository": remote if remote.isprintable() and len(remote) <= 500 else "local",
        "commit": commit or None,
        "dirty": None if status is None else bool(status),
    }


def _library_versions() -> dict[str, str]:
    import gymnasium
    import mujoco

    versions = {
        "mujoco": mujoco.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    from importlib.metadata import PackageNotFoundError, version

    for dist, key in (("stable-baselines3", "stable_baselines3"), ("torch", "torch")):
        try:  # installed versions, read without importing (workers may be the only importers)
            versions[key] = version(dist)
        except PackageNotFoundError:
            pass
    return versions


def env_config(settings: EvalSettings) -> dict[str, Any]:
    """The effective task config of the evaluation envs (the task's config class with any ``config`` override)."""
    return json.loads(json.dumps(settings.env.task_config.to_dict()))


@dataclass(frozen=True)
class RunRecord:
    """One training run of a submission: its policy spec and declared training facts."""

    policy: str
    training_seed: int | None = None
    training_env_steps: int = 0
    model_sha256: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class MethodInfo:
    """What the leaderboard shows about a method (declared by the submitter or read from policy cards)."""

    name: str
    algorithm: str
    training_objects: str | list[str] = "none"
    hyperparameters: dict[str, Any] = dataclasses.field(default_factory=dict)


def build_result(
    per_object: list[dict[str, Any]],
    settings: EvalSettings,
    *,
    split: str,
    method: MethodInfo,
    runs: list[RunRecord],
    compute_notes: str | None = None,
    command: str = "",
    timing: dict[str, Any] | None = None,
    code_dir: Path | None = None,
    track: str = DEFAULT_TRACK,
) -> dict[str, Any]:
    """Assemble a result document (schema: :func:`result_schema`) from :func:`~dexbench.eval.evaluate` output."""
    from dexbench import __version__
    from dexbench_assets import PIPELINE_VERSION

    task = get_task(settings.task)
    names = [entry["object"] for entry in per_object]
    results = [{"asset_sha256": None, **copy.deepcopy(entry), "summary": object_summary(entry)} for entry in per_object]
    doc = {
        "schema_version": SCHEMA_VERSION,
        "benchmark": {"name": "dexbench", "version": __version__},
        "protocol": protocol_record(),
        "track": track,
        "task": {
            "family": task.name,
            "env_ids": [task.env_id(n) for n in names],
            "env_version": task.version,
            "split": split,
            "objects_sha256": objects_sha256(names if split == "custom" else SPLITS[split]),
        },
        "method": {
            "name": method.name,
            "algorithm": method.algorithm,
            "observation": settings.observation,
            "training_objects": method.training_objects,
            "hyperparameters": method.hyperparameters,
        },
        "runs": [run.to_dict() for run in runs],
        "assets": {"pipeline_version": PIPELINE_VERSION, "collision": settings.collision},
        "code": _git_info(code_dir or CODE_DIR),
        "compute": {"notes": compute_notes} if compute_notes else {},
        "evaluation": {
            "episodes_per_object": settings.episodes,
            "max_steps": settings.max_steps,
            "env_kwargs": settings.make_kwargs(),
            "env_config": env_config(settings),
            "point_cloud": settings.point_cloud,
            "command": command,
        },
        "results": results,
        "aggregates": compute_aggregates(results),
        "libraries": _library_versions(),
        "timestamp": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if timing:
        doc["timing"] = timing
    return doc


#: The one atomic writer (``dexbench_assets.fsio``) under the names this package has exported.
write_text_atomic = atomic_write_text


write_json_atomic = atomic_write_json


def comparable(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` without the keys that differ between identical runs (timestamp, timing)."""
    return {k: v for k, v in doc.items() if k not in VOLATILE_KEYS}


__all__ = [
    "BOOTSTRAP",
    "SCHEMA_VERSION",
    "Issue",
    "MethodInfo",
    "ResultValidationError",
    "RunRecord",
    "build_result",
    "comparable",
    "compute_aggregates",
    "env_config",
    "load_result",
    "object_summary",
    "objects_sha256",
    "parse_result",
    "result_schema",
    "schema_issues",
    "semantic_issues",
    "validate_result",
    "write_json_atomic",
    "write_text_atomic",
]
