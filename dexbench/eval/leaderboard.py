"""The leaderboard's storage and verdicts: validated result files in ``<root>/entries/``, what ranks and why.

Entries are grouped by (task family, track). A result ranks when it is on a split its track ranks, with the
track's episodes, steps and env settings and training within its rules (:func:`is_ranked`), and CI can re-score
it from committed files (:func:`verified`, :mod:`dexbench.eval.verification`); one with the settings that
cannot be re-scored is self-reported; everything else (custom object lists, non-default settings, past
definitions) is unranked. ``submit`` adds a file, refusing invalid ones and duplicates. The Markdown tables are
:mod:`dexbench.eval.tables`'.
"""

from __future__ import annotations

import json
import os
import re
import stat
from collections import Counter
from pathlib import Path
from typing import Any

from dexbench.eval.protocol import DEFAULT_TRACK, TRACKS
from dexbench.eval.results import write_json_atomic
from dexbench.eval.validation import ResultValidationError, load_result, result_env, result_task, result_track
from dexbench.objects import SPLITS
from dexbench.tasks import DEFAULT_TASK

#: The leaderboard folder, relative to the working directory (a checkout's root); entries in ``entries/``.
DEFAULT_ROOT = Path("leaderboard")


class LeaderboardError(ValueError):
    """A missing leaderboard folder or a refused submission (one line)."""


def entries_folder(root: str | Path, create: bool = False) -> Path:
    """``<root>/entries`` of an existing leaderboard folder; a clear error if ``root`` is not one."""
    root = Path(root)
    if not root.is_dir():
        raise LeaderboardError(
            f"no leaderboard folder at {root.resolve()}: run from a dexbench checkout "
            "or pass --root PATH/TO/leaderboard"
        )
    entries = root / "entries"
    if create:
        entries.mkdir(exist_ok=True)
    elif not entries.is_dir():
        raise LeaderboardError(f"{root.resolve()} has no entries/ folder: is --root a dexbench leaderboard folder?")
    return entries


def table_key(doc: dict[str, Any]) -> tuple[str, str]:
    """The table a (validated) result belongs to: ``(task family, track)``."""
    return doc["task"]["family"], result_track(doc)


def ranked_splits(track: str) -> tuple[str, ...]:
    """The splits ``track`` ranks (the full track: train, test, all; Lite: test and its training objects)."""
    return tuple(TRACKS[track].ranked_splits)


def declared_training_issues(doc: dict[str, Any]) -> list[str]:
    """Why a result's declared training breaks its track's rules (:meth:`Track.training_issues`).

    Also: a held-out (``test``) result of a method that declares training on any of the objects it was evaluated
    on is never ranked as held-out.
    """
    steps = [run["training_env_steps"] for run in doc["runs"]]
    out = TRACKS[result_track(doc)].training_issues(doc["method"]["training_objects"], steps)
    declared = doc["method"]["training_objects"]
    if doc["task"]["split"] == "test" and declared != "none":
        trained = set(SPLITS[declared] if isinstance(declared, str) else declared)
        seen = sorted(trained & {r["object"] for r in doc["results"]})
        if seen:
            shown = ", ".join(seen[:3]) + (f" and {len(seen) - 3} more" if len(seen) > 3 else "")
            out.append(f"declares training on {shown}, which it was evaluated on as held-out")
    return out


def _setting(name: str, value: Any) -> str:
    return f"{name}={value}" if isinstance(value, str | int | float | bool) else f"{name}={json.dumps(value)}"


def _setting_differences(doc: dict[str, Any], sources: dict[str, str]) -> list[str]:
    """What differs from the track's episodes, steps and env settings, each with where it came from."""
    track = result_track(doc)
    spec, ev = TRACKS[track], doc["evaluation"]
    out = []
    for name, key in (("episodes", "episodes_per_object"), ("max_steps", "max_steps")):
        if ev[key] != getattr(spec, name):
            where = f" {sources[key]}" if key in sources else ""
            out.append(f"{_setting(name, ev[key])}{where} (the {track} track uses {getattr(spec, name)})")
    env = result_env(doc)
    kwargs, wanted = env.to_json(), (spec.env_for(env.task) if spec.offers(env.task) else spec.env).to_json()
    if spec.superseded_by(env) is not None:  # a past definition's settings: superseded() says so
        wanted = kwargs
    for key in sorted(set(kwargs) | set(wanted)):
        if kwargs.get(key) == wanted.get(key) and (key in kwargs) == (key in wanted):
            continue
        where = f" {sources[f'env_kwargs.{key}']}" if f"env_kwargs.{key}" in sources else ""
        have = _setting(key, kwargs[key]) if key in kwargs else f"no {key}"
        uses = f"uses {_setting(key, wanted[key]).split('=', 1)[1]}" if key in wanted else f"sets no {key}"
        out.append(f"{have}{where} (the {track} track {uses})")
    return out


def ranking_issues(doc: dict[str, Any], sources: dict[str, str] | None = None) -> list[str]:
    """Why a (validated) result is not ranked by its track; empty when it is: the one verdict and its reasons.

    A ranked result is on a split its track ranks, of a task the track offers, on the current definition (env
    version and track version), with the track's episodes, steps and env settings (:meth:`Track.admits`) and
    training within its rules. The reasons name what differs and, with ``sources``, where each setting came from.
    Whether CI can re-score it is :func:`verified`'s question.
    """
    track, split, family = result_track(doc), doc["task"]["split"], doc["task"]["family"]
    ev = doc["evaluation"]
    issues = []
    if split not in ranked_splits(track):
        kind = "an object list" if split == "custom" else "a split"
        issues.append(f"split={split}, {kind} the {track} track does not rank (it ranks the "
                      f"{', '.join(ranked_splits(track))} splits)")  # fmt: skip
    if not TRACKS[track].offers(family):
        issues.append(f"the {track} track has no table for task {family!r}")
    issues.extend(declared_training_issues(doc))
    old = superseded(doc)
    if old:
        issues.append(old)
    if not TRACKS[track].admits(ev["episodes_per_object"], ev["max_steps"], result_env(doc)):
        differences = _setting_differences(doc, sources or {})
        issues.extend(differences if differences or old else ["its settings differ from the track's"])
    return issues


def is_ranked(doc: dict[str, Any]) -> bool:
    """A result its track ranks: :func:`ranking_issues` finds nothing."""
    return not ranking_issues(doc)


def superseded(doc: dict[str, Any]) -> str | None:
    """Why a result is on a past definition, else ``None``.

    ``"env vN, superseded by vM"`` on a past version of its task; ``"Lite track vN, superseded by vM"`` with the
    env settings of a past version of its track (:meth:`~dexbench.eval.protocol.Track.superseded_by`).
    """
    current = result_task(doc).version
    version = doc["task"]["env_version"]
    if version != current:
        return f"env v{version}, superseded by v{current}"
    track = TRACKS[result_track(doc)]
    past = track.superseded_by(result_env(doc))
    return None if past is None else f"{track.title} track v{past}, superseded by v{track.version}"


def entry_name(doc: dict[str, Any]) -> str:
    """``<method-slug>--<split>.json`` (rotate task, full track); other tasks and tracks prefix the split.

    For example ``ppo--reorient-test.json``. A custom object list or non-default settings add a hash's first
    8 hex digits; a past track version's settings name it (``ppo--lite-v1-test.json``).
    """
    from dexbench.eval.progress import fingerprint

    slug = re.sub(r"[^a-z0-9]+", "-", doc["method"]["name"].lower()).strip("-")
    family, track = table_key(doc)
    past = TRACKS[track].superseded_by(result_env(doc))
    label = track if past is None else f"{track}-v{past}"  # a past track version's settings: e.g. lite-v1
    prefix = "".join(
        f"{part}-" for part, default in ((family, DEFAULT_TASK), (label, DEFAULT_TRACK)) if part != default
    )
    split = doc["task"]["split"]
    if split == "custom":
        split = f"custom-{doc['task']['objects_sha256'][:8]}"
    if not is_ranked(doc) and doc["task"]["split"] != "custom" and past is None:
        ev = doc["evaluation"]
        split += "-unranked-" + fingerprint([ev["episodes_per_object"], ev["max_steps"], ev["env_kwargs"]])[:8]
    return f"{slug}--{prefix}{split}.json"


def _entries(entries_dir: Path) -> list[tuple[Path, dict[str, Any]]]:
    """Every ``*.json`` entry, validated; anything not a regular file is refused (a FIFO would hang the read)."""
    entries = []
    for path in sorted(entries_dir.glob("*.json")):
        mode = os.lstat(path).st_mode
        if not stat.S_ISREG(mode):
            kind = "a symbolic link" if stat.S_ISLNK(mode) else "not a regular file (a FIFO, device or folder)"
            raise LeaderboardError(f"{path} is {kind}; an entry is a result file: remove it")
        entries.append((path, load_result(path)))
    return entries


def unit_outcome(unit: dict[str, Any]) -> tuple[Any, ...]:
    """A unit's raw outcome, its episodes' final errors as a multiset (a permutation is the same results)."""
    return (
        unit["episodes"],
        unit["successes"],
        unit["successes_any_step"],
        unit["drops"],
        tuple(sorted(unit["final_rotation_error"])),
    )


def results_identity(doc: dict[str, Any]) -> Any:
    """The raw results of a file in a form that ignores run, object and episode order (what duplicates share)."""
    return (
        doc["task"]["family"],
        tuple(sorted((e["object"], tuple(sorted(unit_outcome(u) for u in e["runs"]))) for e in doc["results"])),
    )


def _models(doc: dict[str, Any]) -> set[str]:
    return {run["model_sha256"] for run in doc["runs"] if run.get("model_sha256")}


#: The folder the generated reproduce commands write into (each command creates it first).
REPRODUCE_DIR = "reproduce"


def reproduce_command(name: str, doc: dict[str, Any]) -> str | None:
    """The shell commands that re-run entry ``name`` from its fields, or ``None`` when flags cannot express it.

    Generated, never taken from the entry's recorded ``evaluation.command`` (free text the submitter wrote): the
    runs' policies, the task, the track and the split (or the objects) and, where they differ from the track's,
    the episodes, steps and collision. Env settings other than the collision are not flags: such an entry (a past
    track version's, say) is re-run from its policy cards, or not at all for built-in policies.
    """
    import shlex

    ev, track, env = doc["evaluation"], TRACKS[result_track(doc)], result_env(doc)
    wanted = track.env_for(env.task) if track.offers(env.task) else track.env
    cards = all(run["policy"] not in ("random", "zero") for run in doc["runs"])
    if not cards and env.replace(collision=wanted.collision) != wanted:
        return None
    argv = ["dexbench", "eval", "--task", doc["task"]["family"], "--track", track.name]
    split = doc["task"]["split"]
    argv += ["--objects", *[r["object"] for r in doc["results"]]] if split == "custom" else ["--split", split]
    for run in doc["runs"]:
        argv += ["--policy", run["policy"]]
    if ev["episodes_per_object"] != track.episodes:
        argv += ["--episodes", str(ev["episodes_per_object"])]
    if ev["max_steps"] != track.max_steps:
        argv += ["--max-steps", str(ev["max_steps"])]
    if env.collision != wanted.collision:
        argv += ["--collision", env.collision]
    argv += ["--method-name", doc["method"]["name"], "--out", f"{REPRODUCE_DIR}/{name}"]
    return f"mkdir -p {REPRODUCE_DIR}\n" + " ".join(shlex.quote(a) for a in argv)


def _run_outcome(doc: dict[str, Any], run: int) -> tuple[Any, ...]:
    """Run ``run``'s raw outcome on every object, by object name (:func:`unit_outcome`)."""
    return tuple(sorted((entry["object"], unit_outcome(entry["runs"][run])) for entry in doc["results"]))


def repeated_run(doc: dict[str, Any]) -> str | None:
    """Why one run of an entry repeats another (a copied run would pass for independent evidence), else ``None``.

    A tiny evaluation may legitimately give two runs the same numbers; an entry for the leaderboard may not.
    """
    seen: dict[tuple[Any, ...], int] = {}
    for run in range(len(doc["runs"])):
        outcome = _run_outcome(doc, run)
        if outcome in seen:
            return (
                f"run {run} repeats run {seen[outcome]}'s results on every object (a copy, or a deterministic "
                "policy evaluated twice: submit it once)"
            )
        seen[outcome] = run
    return None


def duplicate_of(doc: dict[str, Any], others: list[tuple[Path, dict[str, Any]]]) -> tuple[Path, str] | None:
    """The first entry ``doc`` duplicates, and why.

    The same raw results (in any run or object order), or a model file already evaluated on the same task and
    split.
    """
    mine = results_identity(doc)
    for path, other in others:
        if results_identity(other) == mine:
            return path, "the same results (in another run or object order, or renamed)"
        shared = _models(doc) & _models(other)
        same_board = (table_key(doc), doc["task"]["split"]) == (table_key(other), other["task"]["split"])
        if shared and same_board:
            return path, f"{len(shared)} of the same model file(s), evaluated on the same task and split"
    return None


def submit(path: str | Path, entries_dir: Path | None = None) -> Path:
    """Validate ``path`` and copy it into the entries folder; refuse invalid files and duplicates.

    A duplicate is an entry with the same normalised name (method and split), the same raw results under any
    name and in any run order, or a model file already evaluated on the same task and split. Nothing is
    written unless every check passes.
    """
    import filelock

    from dexbench.eval.outputs import path_lock

    entries_dir = Path(entries_dir) if entries_dir is not None else entries_folder(DEFAULT_ROOT, create=True)
    try:
        with path_lock(entries_dir, timeout=30.0):  # submits to one folder one at a time: the second sees the first
            return _submit(path, entries_dir)
    except filelock.Timeout:
        raise LeaderboardError(
            f"{entries_dir}: another dexbench leaderboard submit held it for 30 s; try again"
        ) from None


def _submit(path: str | Path, entries_dir: Path) -> Path:
    doc = load_result(path)
    target = entries_dir / entry_name(doc)
    if target.exists() or target.is_symlink():
        family, track = table_key(doc)
        raise LeaderboardError(
            f"{target} exists: method {doc['method']['name']!r} already has an entry on split "
            f"{doc['task']['split']!r} of task {family!r}, {track} track (remove it first to "
            "replace it)"
        )
    repeated = repeated_run(doc)
    if repeated is not None:
        raise LeaderboardError(f"{path}: {repeated}")
    found = duplicate_of(doc, _entries(entries_dir) if entries_dir.is_dir() else [])
    if found is not None:
        other_path, why = found
        raise LeaderboardError(f"{path} duplicates the existing entry {other_path}: {why}; a copy is not a new entry")
    write_json_atomic(target, doc)  # load_result validated it
    return target


def _check_no_duplicates(docs: list[tuple[Path, dict[str, Any]]]) -> None:
    """Refuse a folder holding one result twice (a hand-placed copy would be listed twice)."""
    seen: dict[Any, Path] = {}
    for k, (path, doc) in enumerate(docs):
        slot = (table_key(doc), doc["method"]["name"], doc["task"]["split"], entry_name(doc))
        if slot in seen:
            raise LeaderboardError(f"{path} and {seen[slot]} are entries of the same method and split; keep one")
        seen[slot] = path
        found = duplicate_of(doc, docs[:k])
        if found is not None:
            raise LeaderboardError(f"{path} duplicates {found[0]}: {found[1]}; remove one of them")
        repeated = repeated_run(doc)
        if repeated is not None:
            raise LeaderboardError(f"{path}: {repeated}; remove it")


def engine_notes(docs: list[tuple[Path, dict[str, Any]]]) -> dict[Path, str]:
    """What differs from the protocol's engine and assets, per entry (``""``: nothing known to differ).

    The MuJoCo version against its track's (``TRACKS[track].mujoco``), the asset pipeline version
    against this one, and each object's asset digest against the one most entries of the table recorded.
    """
    from dexbench_assets import PIPELINE_VERSION

    majority: dict[tuple[str, str], str] = {}
    counts: Counter[tuple[str, str, str]] = Counter(
        (doc["evaluation"]["env_kwargs"]["collision"], e["object"], e["asset_sha256"])
        for _, doc in docs
        for e in doc["results"]
        if e.get("asset_sha256")
    )
    for (collision, name, digest), _ in counts.most_common()[::-1]:
        majority[(collision, name)] = digest  # the most common digest is written last
    notes = {}
    for path, doc in docs:
        parts = []
        mujoco = doc["libraries"]["mujoco"]
        engine = TRACKS[result_track(doc)].mujoco
        if mujoco != engine:
            parts.append(f"mujoco {mujoco} (track {engine})")
        assets = doc.get("assets")
        if assets is None:
            parts.append("assets not recorded")
        elif assets["pipeline_version"] != PIPELINE_VERSION:
            parts.append(f"asset pipeline {assets['pipeline_version']} (this dexbench: {PIPELINE_VERSION})")
        else:
            collision = doc["evaluation"]["env_kwargs"]["collision"]
            differ = sum(
                1 for e in doc["results"] if e.get("asset_sha256") not in (None, majority.get((collision, e["object"])))
            )
            if differ:
                parts.append(f"assets of {differ} object(s) differ from the other entries'")
        notes[path] = "; ".join(parts)
    return notes


#: The format of ``dexbench leaderboard scores`` output.
SCORES_FORMAT = "dexbench-scores/1"


def score_dict(docs: list[tuple[str, dict[str, Any]]], metric: str = "successes") -> dict[str, Any]:
    """The score dict rliable takes, of results on one task, track and object set: ``{method: (runs, objects)}``.

    ``docs``: ``(source, result)`` pairs (the source, e.g. a file name, names a result in errors); every result must
    cover the same objects of the same task and track, each method once (a one-line ``LeaderboardError``
    otherwise). The matrices are per-run rates of ``metric`` (final success by default), the columns in the first
    result's object order; ``{k: numpy.asarray(v) ...}`` of them is what ``rliable.library.get_interval_estimates``
    takes.
    """
    from dexbench.eval.aggregates import score_matrix

    if not docs:
        raise LeaderboardError("no result files given")
    first_source, first = docs[0]
    objects = [r["object"] for r in first["results"]]
    scores: dict[str, Any] = {}
    sources: dict[str, str] = {}
    for source, doc in docs:
        same_objects = sorted(r["object"] for r in doc["results"]) == sorted(objects)
        if doc["task"]["family"] != first["task"]["family"] or not same_objects:
            raise LeaderboardError(
                f"{source} covers other objects or another task than {first_source}; a score "
                "dict compares methods on the same ones"
            )
        if result_track(doc) != result_track(first):
            raise LeaderboardError(
                f"{source} is on the {result_track(doc)} track, {first_source} on the "
                f"{result_track(first)} track; a score dict compares one track's"
            )
        label = doc["method"]["name"]
        if label in scores:
            raise LeaderboardError(f"{source} and {sources[label]} are both method {label!r}; give each method once")
        by_object = {r["object"]: r for r in doc["results"]}
        scores[label], sources[label] = score_matrix([by_object[o] for o in objects], metric).tolist(), source
    return {
        "format": SCORES_FORMAT,
        "task": first["task"]["family"],
        "track": result_track(first),
        "metric": metric,
        "objects": objects,
        "scores": scores,
    }


def repository_of(entries_dir: Path) -> Path:
    """The repository an entries folder belongs to (``<repo>/leaderboard/entries``): where run policies resolve."""
    return Path(entries_dir).resolve().parent.parent


def verified(doc: dict[str, Any], repository: Path) -> bool:
    """A result its table ranks: ranked by its settings (:func:`is_ranked`) and re-scorable from committed files.

    :func:`dexbench.eval.verification.proof_issues` says what a re-score needs; CI re-scores every such entry.
    """
    from dexbench.eval.verification import proof_issues

    return is_ranked(doc) and not proof_issues(doc, repository)


__all__ = [
    "DEFAULT_ROOT",
    "LeaderboardError",
    "ResultValidationError",
    "entries_folder",
    "entry_name",
    "is_ranked",
    "ranking_issues",
    "repository_of",
    "score_dict",
    "submit",
    "table_key",
    "verified",
]
