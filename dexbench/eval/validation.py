"""Validation of result files: strict parsing, the JSON Schema, then semantic rules (one function each).

Every problem is an :class:`Issue` naming the JSON path and the rule. Files of another schema version are
refused with one issue (version 1 files, evaluation seeds of one policy, cannot be migrated honestly: their seeds
are not training runs).
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from dexbench.env_settings import EnvSettings
from dexbench.eval.aggregates import compute_aggregates, object_summary
from dexbench.eval.card import PolicyCardError, check_json_value, strict_json_loads
from dexbench.eval.protocol import DEFAULT_TRACK, PROTOCOLS, TRACKS, episode_seeds, protocol_record
from dexbench.eval.schema import SCHEMA_VERSION, objects_sha256, result_schema
from dexbench.objects import SPLITS, UnknownObjectError, get_object
from dexbench.tasks import TASKS, TaskSpec

#: Env versions a result may name, per task: the current one, the makeable past ones and the family's other past
#: versions (past ones are superseded).
KNOWN_ENV_VERSIONS: dict[str, tuple[int, ...]] = {
    name: tuple(sorted({*spec.past_versions, *spec.dynamics, spec.version})) for name, spec in TASKS.items()
}
TOLERANCE = 1e-9
CONSISTENT = "aggregates consistent with raw counts"
#: Largest result file read (a full split with a few runs is well under 1 MB).
MAX_RESULT_BYTES = 20_000_000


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


def parse_result(text: str, source: str = "<result>") -> dict[str, Any]:
    """Parse strictly: no NaN/Infinity, no duplicate keys, bounded nesting; errors raise ResultValidationError."""
    try:
        return strict_json_loads(text)
    except RecursionError:
        raise ResultValidationError(source, [Issue("$", "strict JSON", "nested too deeply to parse")]) from None
    except ValueError as err:
        raise ResultValidationError(source, [Issue("$", "strict JSON", str(err))]) from err


@cache
def _validator() -> Any:
    import jsonschema

    def is_integer(checker: Any, instance: Any) -> bool:  # JSON Schema's integer takes 2.0; a count is an int
        return isinstance(instance, int) and not isinstance(instance, bool)

    checker = jsonschema.Draft202012Validator.TYPE_CHECKER.redefine("integer", is_integer)
    strict = jsonschema.validators.extend(jsonschema.Draft202012Validator, type_checker=checker)
    return strict(result_schema(), format_checker=jsonschema.FormatChecker())


def schema_issues(doc: Any) -> list[Issue]:
    """Problems against the JSON Schema (of the current version)."""
    validator = _validator()
    return [
        Issue(_json_path(err.absolute_path), f"schema: {err.validator}", err.message[:300])
        for err in sorted(validator.iter_errors(doc), key=lambda e: list(map(str, e.absolute_path)))
    ]


def version_issues(doc: Any) -> list[Issue]:
    """A clear refusal of other schema versions (before the schema's many messages)."""
    version = doc.get("schema_version") if isinstance(doc, dict) else None
    rule = f"schema version {SCHEMA_VERSION}"
    if version == SCHEMA_VERSION:
        return []
    if version == 1:
        return [
            Issue(
                "$.schema_version",
                rule,
                "schema version 1 results (evaluation seeds of one policy) are no "
                "longer accepted: later versions count independent training runs; re-run "
                f"`dexbench eval --policy RUN1 --policy RUN2 ...` to write a version {SCHEMA_VERSION} file",
            )
        ]
    return [
        Issue(
            "$.schema_version",
            rule,
            f"unsupported schema version {version!r:.40}; re-run `dexbench eval` to write a version "
            f"{SCHEMA_VERSION} file",
        )
    ]


def result_task(doc: dict[str, Any]) -> TaskSpec | None:
    """The task family a (schema-valid) result names, or ``None`` for an unknown one."""
    return TASKS.get(doc["task"]["family"])


def result_env(doc: dict[str, Any]) -> EnvSettings:
    """The env settings of a (schema-valid) result's evaluation envs; ``ValueError`` when they are not valid."""
    return EnvSettings.from_kwargs(doc["evaluation"]["env_kwargs"], task=doc["task"]["family"])


def result_track(doc: dict[str, Any]) -> str:
    """The leaderboard track a result names (:data:`~dexbench.eval.protocol.DEFAULT_TRACK` when it names none)."""
    return doc.get("track", DEFAULT_TRACK)


# ------------------------------------------------------------------------------------- semantic rules
def rule_versions(doc: dict[str, Any]) -> list[Issue]:
    """Known task family, track, env version of the family and protocol version; the protocol block is exact."""
    issues = []
    family, version, track = doc["task"]["family"], doc["task"]["env_version"], result_track(doc)
    task = result_task(doc)
    if task is None:
        issues.append(
            Issue("$.task.family", "known task family", f"unknown task family {family!r} (known: {list(TASKS)})")
        )
    elif version not in KNOWN_ENV_VERSIONS[family]:
        issues.append(
            Issue(
                "$.task.env_version",
                "known env version of the task",
                f"{task.id_prefix} v{version} does not exist (known: {list(KNOWN_ENV_VERSIONS[family])})",
            )
        )
    if track not in TRACKS:
        issues.append(Issue("$.track", "known track", f"unknown track {track!r} (known: {list(TRACKS)})"))
    elif task is not None and not TRACKS[track].offers(family):
        issues.append(
            Issue(
                "$.track",
                "a track of the task",
                f"the {track} track has no table for task {family!r} (it ranks {list(TRACKS[track].tasks)})",
            )
        )
    protocol = doc["protocol"]
    if protocol["version"] not in PROTOCOLS or protocol != protocol_record(protocol["version"]):
        issues.append(
            Issue(
                "$.protocol",
                "the protocol's fixed statistics",
                f"must be exactly {protocol_record()} (protocol {protocol['version']})",
            )
        )
    return issues


def rule_objects(doc: dict[str, Any]) -> list[Issue]:
    """Each object known and listed once; env ids are ``<id prefix of the task>-<object>-v<env version>``."""
    issues, seen = [], set()
    version, task = doc["task"]["env_version"], result_task(doc)
    for i, entry in enumerate(doc["results"]):
        name = entry["object"]
        if name in seen:
            issues.append(Issue(f"$.results[{i}].object", "each object exactly once", f"object {name!r} appears again"))
        seen.add(name)
        try:
            get_object(name)
        except UnknownObjectError:
            issues.append(Issue(f"$.results[{i}].object", "known object", f"unknown object {name!r}"))
        expected = f"{task.id_prefix}-{name}-v{version}" if task is not None else None
        if expected is not None and entry["env_id"] != expected:
            issues.append(
                Issue(
                    f"$.results[{i}].env_id",
                    "env id of the task, object and version",
                    f"expected {expected}, got {entry['env_id']}",
                )
            )
    if doc["task"]["env_ids"] != [r["env_id"] for r in doc["results"]]:
        issues.append(Issue("$.task.env_ids", "env ids match results", "differs from each result's env_id, in order"))
    return issues


def rule_split(doc: dict[str, Any]) -> list[Issue]:
    """A split's results cover exactly its objects; the object hash matches."""
    task, names = doc["task"], [r["object"] for r in doc["results"]]
    split = task["split"]
    if split == "custom":
        if task["objects_sha256"] != objects_sha256(names):
            return [Issue("$.task.objects_sha256", "hash of the listed objects", "does not match the results' objects")]
        return []
    issues, expected = [], SPLITS[split]
    missing = [n for n in expected if n not in names]
    extra = sorted(set(names) - set(expected))
    if missing:
        issues.append(
            Issue(
                "$.results",
                "every object of the split",
                f"missing {len(missing)} {split} object(s): "
                f"{', '.join(missing[:8])}{' ...' if len(missing) > 8 else ''}",
            )
        )
    if extra:
        issues.append(Issue("$.results", "only objects of the split", f"not in split {split!r}: {', '.join(extra)}"))
    if task["objects_sha256"] != objects_sha256(expected):
        issues.append(Issue("$.task.objects_sha256", "hash of the split's object list", f"does not match {split!r}"))
    return issues


def rule_units(doc: dict[str, Any]) -> list[Issue]:
    """One unit per run, in order; the protocol's episode seeds; counts within the episodes."""
    issues = []
    n_runs, episodes = len(doc["runs"]), doc["evaluation"]["episodes_per_object"]
    for i, entry in enumerate(doc["results"]):
        base = f"$.results[{i}]"
        if [u["run"] for u in entry["runs"]] != list(range(n_runs)):
            issues.append(
                Issue(
                    f"{base}.runs",
                    "one unit per training run, in order",
                    f"runs {[u['run'] for u in entry['runs']]} != 0..{n_runs - 1}",
                )
            )
        if entry["episode_seeds"] != episode_seeds(entry["object"], episodes):
            issues.append(
                Issue(
                    f"{base}.episode_seeds",
                    "the protocol's episode seeds",
                    f"are not the fixed seeds of {episodes} episodes on {entry['object']!r}",
                )
            )
        for j, unit in enumerate(entry["runs"]):
            issues += _unit_issues(unit, f"{base}.runs[{j}]", episodes)
    return issues


def _unit_issues(unit: dict[str, Any], at: str, episodes: int) -> list[Issue]:
    issues = []
    if unit["episodes"] != episodes:
        issues.append(
            Issue(f"{at}.episodes", "episodes == evaluation.episodes_per_object", f"{unit['episodes']} != {episodes}")
        )
    for key in ("successes", "successes_any_step", "drops"):
        if unit[key] > unit["episodes"]:
            issues.append(Issue(f"{at}.{key}", f"{key} <= episodes", f"{unit[key]} > {unit['episodes']}"))
    if unit["successes"] > unit["successes_any_step"]:
        issues.append(
            Issue(
                f"{at}.successes",
                "successes <= successes_any_step",
                "a last-step success is also a success at some step",
            )
        )
    if len(unit["final_rotation_error"]) != unit["episodes"]:
        issues.append(
            Issue(
                f"{at}.final_rotation_error",
                "one final error per episode",
                f"{len(unit['final_rotation_error'])} values for {unit['episodes']} episodes",
            )
        )
    return issues


def rule_plain_json(doc: dict[str, Any]) -> list[Issue]:
    """Free-form objects (hyperparameters, env kwargs/config, cloud settings): plain JSON, bounded nesting."""
    issues = []
    for path, value in (
        ("$.method.hyperparameters", doc["method"]["hyperparameters"]),
        ("$.evaluation.env_kwargs", doc["evaluation"]["env_kwargs"]),
        ("$.evaluation.env_config", doc["evaluation"]["env_config"]),
        ("$.evaluation.point_cloud", doc["evaluation"]["point_cloud"]),
    ):
        try:
            check_json_value(path, value)
        except PolicyCardError as err:
            issues.append(Issue(path, "plain JSON, at most 8 levels deep", str(err).split(": ", 1)[-1]))
    if (doc["evaluation"]["point_cloud"] is None) == (doc["method"]["observation"] == "point_cloud"):
        issues.append(
            Issue(
                "$.evaluation.point_cloud",
                "cloud settings iff point-cloud observation",
                "point_cloud must be set exactly when method.observation is 'point_cloud'",
            )
        )
    return issues


#: Characters no text of a result may hold, besides Python's non-printables: none (``str.isprintable`` refuses
#: C0/C1 controls, bidirectional overrides, line and paragraph separators and other format characters).
URL_LIKE = re.compile(r"(?i)(://|\bwww\.|@[a-z0-9-]+\.|\b[a-z0-9-]+\.(?:com|org|net|io|dev|app|xyz|info|ru|cn)\b)")
#: Display labels shown in the leaderboard table (no bare URLs: renderers turn them into links).
LABELS = (("$.method.name", ("method", "name")), ("$.method.algorithm", ("method", "algorithm")))
#: Largest JSON text of ``evaluation.env_kwargs`` (its values are shown in the table).
MAX_ENV_KWARGS_CHARS = 2000
#: Earliest timestamp a result may carry (before the benchmark existed) and the clock skew allowed ahead.
EARLIEST = datetime(2020, 1, 1, tzinfo=UTC)
CLOCK_SKEW = timedelta(days=1)


def _strings(value: Any, path: str) -> Any:
    if isinstance(value, str):
        yield path, value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield f"{path}.<key>", key
            yield from _strings(item, f"{path}.{key}")
    elif isinstance(value, list):
        for k, item in enumerate(value):
            yield from _strings(item, f"{path}[{k}]")


def rule_text(doc: dict[str, Any]) -> list[Issue]:
    """Every string printable (no control, C1, bidi or separator characters); labels are not bare URLs."""
    issues = []
    for path, text in _strings(doc, "$"):
        if not text.isprintable():
            bad = next(ch for ch in text if not ch.isprintable())
            issues.append(Issue(path, "printable text", f"holds the non-printable character U+{ord(bad):04X}"))
            if len(issues) >= 5:
                break
    for path, (block, key) in LABELS:
        if URL_LIKE.search(doc[block][key]):
            issues.append(Issue(path, "a label, not a link", f"{doc[block][key]!r} looks like a URL or address"))
    return issues


def rule_env(doc: dict[str, Any]) -> list[Issue]:
    """Env kwargs an evaluation env takes (bounded), and ``env_config`` the one they give."""
    ev, task = doc["evaluation"], result_task(doc)
    if task is None:
        return []
    if len(json.dumps(ev["env_kwargs"])) > MAX_ENV_KWARGS_CHARS:
        return [
            Issue(
                "$.evaluation.env_kwargs",
                "bounded env kwargs",
                f"longer than {MAX_ENV_KWARGS_CHARS} characters as JSON",
            )
        ]
    try:
        env = result_env(doc)
    except ValueError as err:
        return [Issue("$.evaluation.env_kwargs", "env kwargs the harness can use", str(err)[:300])]
    expected = json.loads(json.dumps(env.task_config.to_dict()))
    if ev["env_config"] != expected:
        return [
            Issue(
                "$.evaluation.env_config",
                "the env config of env_kwargs",
                f"differs from the config env_kwargs give: {expected}",
            )
        ]
    return []


def rule_success_counts(doc: dict[str, Any]) -> list[Issue]:
    """Each unit's last-step successes are its episodes whose final error is under the success threshold."""
    task = result_task(doc)
    if task is None:
        return []
    try:
        config = task.config_class.from_value(doc["evaluation"]["env_config"])
    except (TypeError, ValueError) as err:
        return [Issue("$.evaluation.env_config", "a valid env config", str(err)[:300])]
    issues = []
    for i, entry in enumerate(doc["results"]):
        for j, unit in enumerate(entry["runs"]):
            errors = np.array(unit["final_rotation_error"], dtype=np.float64)
            under = int(np.sum(task.success(errors, config)))
            if unit["successes"] != under:
                issues.append(
                    Issue(
                        f"$.results[{i}].runs[{j}].successes",
                        "successes = final errors under the threshold",
                        f"{unit['successes']} successes, but {under} of the final errors "
                        f"are under success_threshold {config.success_threshold}",
                    )
                )
    return issues[:20]


def rule_method(doc: dict[str, Any]) -> list[Issue]:
    """Training objects known and distinct; a model file given once (one model is one training run)."""
    issues = []
    objects = doc["method"]["training_objects"]
    if isinstance(objects, list):
        unknown = [n for n in objects if not _known(n)]
        if unknown:
            issues.append(Issue("$.method.training_objects", "known objects", f"unknown object(s) {unknown[:8]}"))
        repeated = sorted({n for n in objects if objects.count(n) > 1})
        if repeated:
            issues.append(Issue("$.method.training_objects", "each object once", f"listed again: {repeated[:8]}"))
    seen: dict[str, int] = {}
    for k, run in enumerate(doc["runs"]):
        digest = run["model_sha256"]
        if digest is not None and digest in seen:
            issues.append(
                Issue(
                    f"$.runs[{k}].model_sha256",
                    "each model once",
                    f"the same model file as run {seen[digest]}: one model is one training run",
                )
            )
        seen.setdefault(digest, k) if digest is not None else None
    return issues


def _known(name: str) -> bool:
    try:
        get_object(name)
    except UnknownObjectError:
        return False
    return True


def rule_timestamp(doc: dict[str, Any]) -> list[Issue]:
    """A timestamp that is a real moment, after 2020 and not in the future."""
    try:
        moment = datetime.fromisoformat(doc["timestamp"].replace("Z", "+00:00"))
    except ValueError as err:
        return [Issue("$.timestamp", "a real date and time", str(err)[:200])]
    if moment.tzinfo is None:
        return [Issue("$.timestamp", "a real date and time", "has no time zone offset")]
    if not EARLIEST <= moment <= datetime.now(UTC) + CLOCK_SKEW:
        return [Issue("$.timestamp", "a possible date", f"{doc['timestamp']} is before 2020 or in the future")]
    return []


RULES: tuple[Callable[[dict[str, Any]], list[Issue]], ...] = (
    rule_versions,
    rule_objects,
    rule_split,
    rule_units,
    rule_plain_json,
    rule_text,
    rule_env,
    rule_method,
    rule_timestamp,
)
#: Rules run once the ones above pass (they read what those check).
LATE_RULES: tuple[Callable[[dict[str, Any]], list[Issue]], ...] = (rule_success_counts,)


def semantic_issues(doc: dict[str, Any]) -> list[Issue]:
    """Rules JSON Schema cannot express (call on a schema-valid document); aggregates last."""
    issues = [issue for rule in RULES for issue in rule(doc)]
    issues = issues or [issue for rule in LATE_RULES for issue in rule(doc)]
    if issues:
        return issues  # aggregates of inconsistent counts are meaningless
    for i, entry in enumerate(doc["results"]):
        _compare(object_summary(entry), entry["summary"], f"$.results[{i}].summary", issues)
    _compare(compute_aggregates(doc["results"]), doc["aggregates"], "$.aggregates", issues)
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
    """The document if it passes the schema and the semantic rules.

    Raises :class:`ResultValidationError` listing every problem otherwise.
    """
    issues = version_issues(doc) or schema_issues(doc)
    if not issues:
        issues = semantic_issues(doc)
    if issues:
        raise ResultValidationError(source, issues)
    return doc


def load_result(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and fully validate a result file."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ResultValidationError(
                    str(path), [Issue("$", "a regular file", "is not a regular file (a FIFO, device or socket)")]
                )
            raw = fh.read(MAX_RESULT_BYTES + 1)
        if len(raw) > MAX_RESULT_BYTES:
            raise ResultValidationError(str(path), [Issue("$", "size", f"larger than {MAX_RESULT_BYTES} bytes")])
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ResultValidationError(str(path), [Issue("$", "readable UTF-8 file", str(err))]) from err
    return validate_result(parse_result(text, str(path)), str(path))
