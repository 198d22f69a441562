"""Result JSON: build it from harness output, write it atomically, and validate it (schema + semantics).

Every validation problem names the JSON path (``$.results[3].seeds[0].successes``) and the rule broken.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import platform
import subprocess
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from dexbench.eval import stats
from dexbench.eval.harness import EvalSettings, score_matrix
from dexbench.objects import SPLITS, UnknownObjectError, get_object
from dexbench.registration import ENV_VERSION, env_id

SCHEMA_VERSION = 1
BOOTSTRAP = {"method": "stratified_over_seeds_per_object", "reps": stats.DEFAULT_REPS, "seed": stats.DEFAULT_SEED,
             "level": stats.DEFAULT_LEVEL}  # fmt: skip
#: Env versions a result may name (the contract versions of DexRotate ids).
KNOWN_ENV_VERSIONS = (ENV_VERSION,)
#: Keys that vary between identical evaluations (excluded when comparing runs).
VOLATILE_KEYS = ("timestamp", "timing")
TOLERANCE = 1e-9
CONSISTENT = "aggregates consistent with raw counts"


@cache
def result_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a result file (also at ``leaderboard/schema.json``)."""
    return json.loads(resources.files("dexbench.eval").joinpath("result_schema.json").read_text())


def objects_sha256(names: list[str] | tuple[str, ...]) -> str:
    """sha256 of the comma-joined object names (in the given order)."""
    return hashlib.sha256(",".join(names).encode()).hexdigest()


def _git_info(path: Path) -> dict[str, Any]:
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(path), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {
        "repository": git("config", "--get", "remote.origin.url") or "local",
        "commit": commit or None,
        "dirty": None if status is None else bool(status),
    }


def _library_versions() -> dict[str, str]:
    import gymnasium
    import mujoco

    versions = {"mujoco": mujoco.__version__, "gymnasium": gymnasium.__version__, "python": platform.python_version(),
                "numpy": np.__version__}  # fmt: skip
    from importlib.metadata import PackageNotFoundError, version

    for dist, key in (("stable-baselines3", "stable_baselines3"), ("torch", "torch")):
        try:  # installed versions, read without importing (workers may be the only importers)
            versions[key] = version(dist)
        except PackageNotFoundError:
            pass
    return versions


def _rate_metric(scores: np.ndarray, bootstrap: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for name, metric in stats.METRICS.items():
        ci = stats.stratified_bootstrap_ci(scores, metric, reps=bootstrap["reps"], level=bootstrap["level"],
                                           seed=bootstrap["seed"])  # fmt: skip
        out[name] = {"estimate": ci.estimate, "ci": [ci.low, ci.high]}
    return out


def object_summary(entry: dict[str, Any]) -> dict[str, float]:
    """Per-object rates over all seeds and episodes, from raw counts."""
    episodes = sum(u["episodes"] for u in entry["seeds"])
    errors = [e for u in entry["seeds"] for e in u["final_rotation_error"]]
    return {
        "final_success": sum(u["successes"] for u in entry["seeds"]) / episodes,
        "any_step_success": sum(u["successes_any_step"] for u in entry["seeds"]) / episodes,
        "drop_rate": sum(u["drops"] for u in entry["seeds"]) / episodes,
        "final_rotation_error_mean": float(np.mean(errors)),
    }


def compute_aggregates(results: list[dict[str, Any]], bootstrap: dict[str, Any] = BOOTSTRAP) -> dict[str, Any]:
    """Split-level aggregates (mean and IQM with stratified-bootstrap CIs) from per-object raw counts."""
    return {
        "bootstrap": dict(bootstrap),
        "final_success": _rate_metric(score_matrix(results, "successes"), bootstrap),
        "any_step_success": _rate_metric(score_matrix(results, "successes_any_step"), bootstrap),
        "drop_rate": _rate_metric(score_matrix(results, "drops"), bootstrap),
        "final_rotation_error_mean": float(
            np.mean([e for r in results for u in r["seeds"] for e in u["final_rotation_error"]])
        ),
    }


def build_result(
    per_object: list[dict[str, Any]],
    settings: EvalSettings,
    *,
    split: str,
    policy: str,
    method_name: str,
    algorithm: str,
    training_objects: str | list[str] = "none",
    hyperparameters: dict[str, Any] | None = None,
    training_env_steps: int = 0,
    compute_notes: str | None = None,
    command: str = "",
    timing: dict[str, Any] | None = None,
    code_dir: Path | None = None,
) -> dict[str, Any]:
    """Assemble a result document (see ``leaderboard/schema.json``) from :func:`~dexbench.eval.evaluate` output."""
    from dexbench import __version__

    names = [entry["object"] for entry in per_object]
    results = [{**copy.deepcopy(entry), "summary": object_summary(entry)} for entry in per_object]
    compute: dict[str, Any] = {"training_env_steps": int(training_env_steps)}
    if compute_notes:
        compute["notes"] = compute_notes
    doc = {
        "schema_version": SCHEMA_VERSION,
        "benchmark": {"name": "dexbench", "version": __version__},
        "task": {
            "env_ids": [env_id(n) for n in names],
            "env_version": ENV_VERSION,
            "split": split,
            "objects_sha256": objects_sha256(names if split == "custom" else SPLITS[split]),
            "collision": settings.collision,
        },
        "method": {
            "name": method_name,
            "algorithm": algorithm,
            "observation": settings.observation,
            "training_objects": training_objects,
            "hyperparameters": hyperparameters or {},
            "policy": policy,
        },
        "code": _git_info(code_dir or Path.cwd()),
        "compute": compute,
        "evaluation": {
            "seeds": list(settings.seeds),
            "episodes_per_seed": settings.episodes,
            "max_steps": settings.max_steps,
            "success": "last_step",
            "command": command,
        },
        "results": results,
        "aggregates": compute_aggregates(results),
        "libraries": _library_versions(),
        "timestamp": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    if timing:
        doc["timing"] = timing
    return doc


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temp file + rename (a crash never leaves a half file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 would make shared result files unreadable to others
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, doc: dict[str, Any]) -> None:
    """Write ``doc`` as JSON (NaN refused) atomically."""
    write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


# ------------------------------------------------------------------------------------------ validation
@dataclass(frozen=True)
class Issue:
    """One validation problem: where (JSON path) and which rule."""

    path: str
    rule: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message} [rule: {self.rule}]"


class ResultValidationError(ValueError):
    """A result file that breaks the schema or a semantic rule; ``issues`` lists every problem."""

    def __init__(self, source: str, issues: list[Issue]) -> None:
        self.issues = issues
        lines = "\n".join(f"  {issue}" for issue in issues)
        super().__init__(f"{source}: {len(issues)} problem(s)\n{lines}")


def _json_path(parts: Any) -> str:
    path = "$"
    for part in parts:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} (NaN/Infinity are not valid JSON numbers)")


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    for key, value in pairs:
        if key in seen:
            raise ValueError(f"duplicate key {key!r}")
        seen[key] = value
    return seen


def parse_result(text: str, source: str = "<result>") -> dict[str, Any]:
    """Parse strictly: no NaN/Infinity, no duplicate keys; errors raise :class:`ResultValidationError`."""
    try:
        return json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_no_duplicate_keys)
    except ValueError as err:
        raise ResultValidationError(source, [Issue("$", "strict JSON", str(err))]) from err


def schema_issues(doc: Any) -> list[Issue]:
    """Problems against the JSON Schema."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(result_schema(), format_checker=jsonschema.FormatChecker())
    return [
        Issue(_json_path(err.absolute_path), f"schema: {err.validator}", err.message)
        for err in sorted(validator.iter_errors(doc), key=lambda e: list(map(str, e.absolute_path)))
    ]


def semantic_issues(doc: dict[str, Any]) -> list[Issue]:
    """Rules JSON Schema cannot express (call on a schema-valid document)."""
    issues: list[Issue] = []
    add = issues.append
    task, evaluation, results = doc["task"], doc["evaluation"], doc["results"]
    version = task["env_version"]
    if version not in KNOWN_ENV_VERSIONS:
        add(Issue("$.task.env_version", "known env version",
                  f"DexRotate v{version} does not exist (known: {list(KNOWN_ENV_VERSIONS)})"))  # fmt: skip
    names = [r["object"] for r in results]
    seen: set[str] = set()
    for i, name in enumerate(names):
        if name in seen:
            add(Issue(f"$.results[{i}].object", "each object exactly once", f"object {name!r} appears again"))
        seen.add(name)
        try:
            get_object(name)
        except UnknownObjectError:
            add(Issue(f"$.results[{i}].object", "known object", f"unknown object {name!r}"))
    split = task["split"]
    if split != "custom":
        expected = SPLITS[split]
        missing = [n for n in expected if n not in seen]
        extra = sorted(seen - set(expected))
        if missing:
            add(Issue("$.results", "every object of the split", f"missing {len(missing)} {split} object(s): "
                      f"{', '.join(missing[:8])}{' ...' if len(missing) > 8 else ''}"))  # fmt: skip
        if extra:
            add(Issue("$.results", "only objects of the split", f"objects not in split {split!r}: {', '.join(extra)}"))
        if task["objects_sha256"] != objects_sha256(expected):
            add(Issue("$.task.objects_sha256", "hash of the split's object list",
                      f"does not match split {split!r}"))  # fmt: skip
    elif task["objects_sha256"] != objects_sha256(names):
        add(Issue("$.task.objects_sha256", "hash of the listed objects", "does not match the results' objects"))
    if task["env_ids"] != [r["env_id"] for r in results]:
        add(Issue("$.task.env_ids", "env ids match results", "differs from the env_id of each result, in order"))
    seeds, episodes = evaluation["seeds"], evaluation["episodes_per_seed"]
    for i, entry in enumerate(results):
        base = f"$.results[{i}]"
        if entry["env_id"] != f"DexRotate-{entry['object']}-v{version}":
            add(Issue(f"{base}.env_id", "env id of the object and version",
                      f"expected DexRotate-{entry['object']}-v{version}, got {entry['env_id']}"))  # fmt: skip
        if [u["seed"] for u in entry["seeds"]] != seeds:
            add(Issue(f"{base}.seeds", "one unit per evaluation seed, in order",
                      f"seeds {[u['seed'] for u in entry['seeds']]} != evaluation.seeds {seeds}"))  # fmt: skip
        for j, unit in enumerate(entry["seeds"]):
            at = f"{base}.seeds[{j}]"
            if unit["episodes"] != episodes:
                add(Issue(f"{at}.episodes", "episodes == evaluation.episodes_per_seed",
                          f"{unit['episodes']} != {episodes}"))  # fmt: skip
            for key in ("successes", "successes_any_step", "drops"):
                if unit[key] > unit["episodes"]:
                    add(Issue(f"{at}.{key}", f"{key} <= episodes", f"{unit[key]} > {unit['episodes']}"))
            if unit["successes"] > unit["successes_any_step"]:
                add(Issue(f"{at}.successes", "successes <= successes_any_step",
                          "a last-step success is also a success at some step"))  # fmt: skip
            if len(unit["final_rotation_error"]) != unit["episodes"]:
                add(Issue(f"{at}.final_rotation_error", "one final error per episode",
                          f"{len(unit['final_rotation_error'])} values for {unit['episodes']} episodes"))  # fmt: skip
    if issues:
        return issues  # aggregates of inconsistent counts are meaningless
    for i, entry in enumerate(results):
        _compare(object_summary(entry), entry["summary"], f"$.results[{i}].summary", issues)
    _compare(compute_aggregates(results, doc["aggregates"]["bootstrap"]), doc["aggregates"], "$.aggregates", issues)
    return issues


def _compare(expected: Any, actual: Any, path: str, issues: list[Issue]) -> None:
    if isinstance(expected, dict):
        for key, value in expected.items():
            _compare(value, actual.get(key) if isinstance(actual, dict) else None, f"{path}.{key}", issues)
    elif isinstance(expected, list):
        for k, value in enumerate(expected):
            other = actual[k] if isinstance(actual, list) and k < len(actual) else None
            _compare(value, other, f"{path}[{k}]", issues)
    elif isinstance(expected, float):
        if not isinstance(actual, (int, float)) or not math.isclose(expected, actual, rel_tol=0, abs_tol=TOLERANCE):
            issues.append(Issue(path, CONSISTENT, f"recomputed {expected!r}, file has {actual!r}"))
    elif expected != actual:
        issues.append(Issue(path, CONSISTENT, f"recomputed {expected!r}, file has {actual!r}"))


def validate_result(doc: Any, source: str = "<result>") -> dict[str, Any]:
    """Raise :class:`ResultValidationError` unless ``doc`` passes the schema and the semantic rules."""
    issues = schema_issues(doc)
    if not issues:
        issues = semantic_issues(doc)
    if issues:
        raise ResultValidationError(source, issues)
    return doc


def load_result(path: str | os.PathLike) -> dict[str, Any]:
    """Read and fully validate a result file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ResultValidationError(str(path), [Issue("$", "readable file", str(err))]) from err
    return validate_result(parse_result(text, str(path)), str(path))


def comparable(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` without the keys that differ between identical runs (timestamp, timing)."""
    return {k: v for k, v in doc.items() if k not in VOLATILE_KEYS}
