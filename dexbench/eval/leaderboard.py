"""The leaderboard: validated result files in ``<root>/entries/`` and Markdown tables, one per task and track.

Entries are grouped by (task family, track): every family of :data:`dexbench.tasks.TASKS` on every track of
:data:`~dexbench.eval.protocol.TRACKS` gets its section, which says so when it has no entries. Within one,
ranked: results on a split (train/test/all) with the track's episodes, steps and env settings that CI can
re-score from committed files (:mod:`dexbench.eval.verification`); such results that it cannot are listed as
self-reported. Everything else
(custom object lists, non-default env settings such as ``convex_hull`` collision) goes to a second, unranked
table. Every cell taken from a file is escaped for Markdown and HTML (no forged rows, no markup).
"""

from __future__ import annotations

import html
import os
import re
import stat
from collections import Counter
from pathlib import Path
from typing import Any

from dexbench.eval.protocol import (
    BOOTSTRAP,
    DEFAULT_TRACK,
    TRACKS,
    is_default_protocol,
    track_offers,
    training_issues,
)
from dexbench.eval.results import write_json_atomic
from dexbench.eval.validation import ResultValidationError, load_result, result_task, result_track
from dexbench.objects import SPLITS
from dexbench.tasks import DEFAULT_TASK, TASKS

#: The leaderboard folder, relative to the working directory (a checkout's root); entries in ``entries/``.
DEFAULT_ROOT = Path("leaderboard")
_MARKDOWN_SPECIALS = re.compile(r"([\\`*_\[\]|~])")
#: Longest text of one table cell (longer text is cut, with an ellipsis).
MAX_CELL = 120


class LeaderboardError(ValueError):
    """A missing leaderboard folder or a refused submission (one line)."""


def escape_cell(value: Any, limit: int = MAX_CELL) -> str:
    """Text safe in a Markdown table cell and in the HTML it renders to: one line, specials escaped.

    Text longer than ``limit`` characters is cut, with an ellipsis.
    """
    text = " ".join(str(value).split())  # newlines and control whitespace cannot start a new row
    text = "".join(ch for ch in text if ch.isprintable())
    if len(text) > limit:
        text = text[: limit - 1] + "\u2026"
    return html.escape(_MARKDOWN_SPECIALS.sub(r"\\\1", text), quote=True)


def entries_folder(root: str | Path, create: bool = False) -> Path:
    """``<root>/entries`` of an existing leaderboard folder; a clear error if ``root`` is not one."""
    root = Path(root)
    if not root.is_dir():
        raise LeaderboardError(f"no leaderboard folder at {root.resolve()}: run from a dexbench checkout "
                               "or pass --root PATH/TO/leaderboard")  # fmt: skip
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
    """Why a result's declared training breaks its track's rules (:func:`~dexbench.eval.protocol.training_issues`).

    Also: a held-out (``test``) result of a method that declares training on any of the objects it was evaluated
    on is never ranked as held-out.
    """
    steps = [run["training_env_steps"] for run in doc["runs"]]
    out = training_issues(result_track(doc), doc["method"]["training_objects"], steps)
    declared = doc["method"]["training_objects"]
    if doc["task"]["split"] == "test" and declared != "none":
        trained = set(SPLITS[declared] if isinstance(declared, str) else declared)
        seen = sorted(trained & {r["object"] for r in doc["results"]})
        if seen:
            shown = ", ".join(seen[:3]) + (f" and {len(seen) - 3} more" if len(seen) > 3 else "")
            out.append(f"declares training on {shown}, which it was evaluated on as held-out")
    return out


def is_ranked(doc: dict[str, Any]) -> bool:
    """A result its track ranks: a ranked split, current env version, the track's settings, training in its rules.

    The settings are the track's episodes, steps and env kwargs; the rules its training objects and budget.
    """
    ev, track = doc["evaluation"], result_track(doc)
    return (
        doc["task"]["split"] in ranked_splits(track)
        and track_offers(track, doc["task"]["family"])
        and not superseded(doc)
        and is_default_protocol(ev["episodes_per_object"], ev["max_steps"], ev["env_kwargs"], track)
        and not declared_training_issues(doc)
    )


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
    past = track.superseded_by(doc["evaluation"]["env_kwargs"])
    return None if past is None else f"{track.title} track v{past}, superseded by v{track.version}"


def entry_name(doc: dict[str, Any]) -> str:
    """``<method-slug>--<split>.json`` (rotate task, full track); other tasks and tracks prefix the split.

    For example ``ppo--reorient-test.json``. A custom object list or non-default settings add a hash's first
    8 hex digits; a past track version's settings name it (``ppo--lite-v1-test.json``).
    """
    from dexbench.eval.progress import fingerprint

    slug = re.sub(r"[^a-z0-9]+", "-", doc["method"]["name"].lower()).strip("-")
    family, track = table_key(doc)
    past = TRACKS[track].superseded_by(doc["evaluation"]["env_kwargs"])
    label = track if past is None else f"{track}-v{past}"  # a past track version's settings: e.g. lite-v1
    prefix = "".join(f"{part}-" for part, default in ((family, DEFAULT_TASK), (label, DEFAULT_TRACK))
                     if part != default)  # fmt: skip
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
    return (unit["episodes"], unit["successes"], unit["successes_any_step"], unit["drops"],
            tuple(sorted(unit["final_rotation_error"])))  # fmt: skip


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

    ev, track = doc["evaluation"], TRACKS[result_track(doc)]
    kwargs = dict(ev["env_kwargs"])
    collision = kwargs.pop("collision", None)
    cards = all(run["policy"] not in ("random", "zero") for run in doc["runs"])
    if kwargs and not cards and kwargs != {k: v for k, v in track.env_kwargs.items() if k != "collision"}:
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
    if collision is not None and collision != track.env_kwargs.get("collision"):
        argv += ["--collision", collision]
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
            return (f"run {run} repeats run {seen[outcome]}'s results on every object (a copy, or a deterministic "
                    "policy evaluated twice: submit it once)")  # fmt: skip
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
        raise LeaderboardError(f"{entries_dir}: another dexbench leaderboard submit held it for 30 s; try again"
                               ) from None  # fmt: skip


def _submit(path: str | Path, entries_dir: Path) -> Path:
    doc = load_result(path)
    target = entries_dir / entry_name(doc)
    if target.exists() or target.is_symlink():
        family, track = table_key(doc)
        raise LeaderboardError(f"{target} exists: method {doc['method']['name']!r} already has an entry on split "
                               f"{doc['task']['split']!r} of task {family!r}, {track} track (remove it first to "
                               "replace it)")  # fmt: skip
    repeated = repeated_run(doc)
    if repeated is not None:
        raise LeaderboardError(f"{path}: {repeated}")
    found = duplicate_of(doc, _entries(entries_dir) if entries_dir.is_dir() else [])
    if found is not None:
        other_path, why = found
        raise LeaderboardError(f"{path} duplicates the existing entry {other_path}: {why}; a copy is not a new "
                               "entry")  # fmt: skip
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
        for _, doc in docs for e in doc["results"] if e.get("asset_sha256"))  # fmt: skip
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
            differ = sum(1 for e in doc["results"] if e.get("asset_sha256") not in (None, majority.get(
                (collision, e["object"]))))  # fmt: skip
            if differ:
                parts.append(f"assets of {differ} object(s) differ from the other entries'")
        notes[path] = "; ".join(parts)
    return notes


def _fmt_ci(metric: dict[str, Any]) -> str:
    lo, hi = metric["ci"]
    return f"{metric['estimate']:.3f} [{lo:.3f}, {hi:.3f}]"


def _env_steps(doc: dict[str, Any]) -> str:
    steps = sorted({run["training_env_steps"] for run in doc["runs"]})
    return f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}-{steps[-1]:,}"


def _runs_episodes(doc: dict[str, Any]) -> str:
    return f"{len(doc['runs'])} x {doc['evaluation']['episodes_per_object']}"


def _group_methods(docs: list[tuple[Path, dict[str, Any]]]) -> list[dict[str, Any]]:
    methods: dict[str, dict[str, Any]] = {}
    for path, doc in docs:
        row = methods.setdefault(doc["method"]["name"], {"method": doc["method"], "splits": {}, "files": [],
                                                         "paths": []})  # fmt: skip
        row["splits"][doc["task"]["split"]] = doc
        row["files"].append(path.name)
        row["paths"].append(path)

    def rank_key(row: dict[str, Any]) -> tuple[float, float, float, float]:
        test = row["splits"].get("test")
        if test is None:
            return (1.0, 0.0, 0.0, 0.0)
        fs = test["aggregates"]["final_success"]
        return (0.0, -fs["iqm"]["estimate"], -fs["iqm"]["ci"][0], -fs["mean"]["estimate"])

    return sorted(methods.values(), key=rank_key)


RANKED_HEADER = (
    "| rank | method | algorithm | observation | held-out IQM [95% CI] | held-out mean [95% CI] "
    "| train IQM [95% CI] | gap | held-out drop rate | env steps per run | runs x episodes | engine, assets "
    "| entries |\n"
    "|---:|---|---|---|---|---|---|---:|---|---:|---|---|---|\n"
)
#: The engine cell of a result run on the protocol's engine and assets.
SAME_ENGINE = "protocol"


def _engine_cell(paths: list[Path], notes: dict[Path, str]) -> str:
    texts = sorted({notes.get(p, "") for p in paths} - {""})
    return escape_cell("; ".join(texts)) if texts else SAME_ENGINE


def _gap(test: dict[str, Any] | None, train: dict[str, Any] | None) -> str:
    if not (test and train):
        return "-"
    iqms = [doc["aggregates"]["final_success"]["iqm"]["estimate"] for doc in (train, test)]
    gap = iqms[0] - iqms[1]
    return f"{gap:+.3f}"


def _ranked_row(
    rank: int, row: dict[str, Any], notes: dict[Path, str] | None = None, track: str = DEFAULT_TRACK
) -> str:
    test, train = row["splits"].get("test"), row["splits"].get(TRACKS[track].train_split)
    any_doc = test or train or next(iter(row["splits"].values()))
    cells = [str(rank), escape_cell(row["method"]["name"]), escape_cell(row["method"]["algorithm"]),
             escape_cell(row["method"]["observation"]),
             _fmt_ci(test["aggregates"]["final_success"]["iqm"]) if test else "-",
             _fmt_ci(test["aggregates"]["final_success"]["mean"]) if test else "-",
             _fmt_ci(train["aggregates"]["final_success"]["iqm"]) if train else "-", _gap(test, train),
             f"{test['aggregates']['drop_rate']['mean']['estimate']:.3f}" if test else "-",
             _env_steps(any_doc), _runs_episodes(any_doc), _engine_cell(row["paths"], notes or {}),
             ", ".join(f"`{escape_cell(f)}`" for f in sorted(row["files"]))]  # fmt: skip
    return "| " + " | ".join(cells) + " |\n"


def _by_name(results: list[dict[str, Any]], objects: list[str]) -> list[dict[str, Any]]:
    """A result's per-object records in the order of ``objects`` (so two results pair the same objects)."""
    index = {r["object"]: r for r in results}
    return [index[name] for name in objects]


def improvement_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: rliable's probability of improvement P(row > column) on the held-out objects.

    One row and column per ranked method with held-out results; empty text for fewer than two.
    """
    from dexbench.eval.aggregates import score_matrix
    from dexbench.eval.stats import probability_of_improvement

    tested = [(row["method"]["name"], row["splits"]["test"]) for row in rows if "test" in row["splits"]]
    if len(tested) < 2:
        return ""
    common = sorted(set.intersection(*({r["object"] for r in doc["results"]} for _, doc in tested)))
    scores = {name: score_matrix(_by_name(doc["results"], common)) for name, doc in tested}  # aligned by name
    names = [escape_cell(name) for name, _ in tested]
    text = ("\nProbability of improvement on the held-out objects, P(row > column) [95% CI] (rliable: per object, "
            "the share of run pairs where the row's run scores higher, ties one half, averaged over objects; "
            "stratified bootstrap of the runs):\n\n")  # fmt: skip
    text += "| P(row > column) | " + " | ".join(names) + " |\n|---|" + "---|" * len(names) + "\n"
    for name, _ in tested:
        cells = []
        for other, _ in tested:
            if other == name:
                cells.append("-")
                continue
            ci = probability_of_improvement(scores[name], scores[other], reps=BOOTSTRAP["reps"],
                                            level=BOOTSTRAP["level"], seed=BOOTSTRAP["seed"])  # fmt: skip
            cells.append(f"{ci.estimate:.2f} [{ci.low:.2f}, {ci.high:.2f}]")
        text += f"| {escape_cell(name)} | " + " | ".join(cells) + " |\n"
    return text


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
            raise LeaderboardError(f"{source} covers other objects or another task than {first_source}; a score "
                                   "dict compares methods on the same ones")  # fmt: skip
        if result_track(doc) != result_track(first):
            raise LeaderboardError(f"{source} is on the {result_track(doc)} track, {first_source} on the "
                                   f"{result_track(first)} track; a score dict compares one track's")  # fmt: skip
        label = doc["method"]["name"]
        if label in scores:
            raise LeaderboardError(f"{source} and {sources[label]} are both method {label!r}; give each method once")
        by_object = {r["object"]: r for r in doc["results"]}
        scores[label], sources[label] = score_matrix([by_object[o] for o in objects], metric).tolist(), source
    return {"format": SCORES_FORMAT, "task": first["task"]["family"], "track": result_track(first),
            "metric": metric, "objects": objects, "scores": scores}  # fmt: skip


UNRANKED_HEADER = (
    "\nUnranked results (a custom object list such as a single-object oracle, or non-default evaluation "
    "settings):\n\n| method | algorithm | split | objects | settings | final success mean [95% CI] | IQM [95% CI] "
    "| drop rate | training env steps per run | runs x episodes | engine, assets | entry |\n"
    "|---|---|---|---|---|---|---|---|---:|---|---|---|\n"
)


def _unranked_row(path: Path, doc: dict[str, Any], notes: dict[Path, str] | None = None) -> str:
    agg, ev = doc["aggregates"], doc["evaluation"]
    objects = [r["object"] for r in doc["results"]]
    listed = ", ".join(objects[:4]) + (f" (+{len(objects) - 4})" if len(objects) > 4 else "")
    settings = ", ".join(f"{k}={v}" for k, v in sorted(ev["env_kwargs"].items()))
    settings += f", {ev['episodes_per_object']} episodes x {ev['max_steps']} steps"
    if superseded(doc):
        settings = f"{superseded(doc)}; {settings}"
    cells = [escape_cell(doc["method"]["name"]), escape_cell(doc["method"]["algorithm"]),
             escape_cell(doc["task"]["split"]), escape_cell(listed), escape_cell(settings),
             _fmt_ci(agg["final_success"]["mean"]), _fmt_ci(agg["final_success"]["iqm"]),
             f"{agg['drop_rate']['mean']['estimate']:.3f}", _env_steps(doc), _runs_episodes(doc),
             _engine_cell([path], notes or {}), f"`{escape_cell(path.name)}`"]  # fmt: skip
    return "| " + " | ".join(cells) + " |\n"


TABLE_NOTE = (
    "Success = object within the env's success threshold of the goal at the last step of the episode; *gap* = "
    "train minus held-out IQM (the generalisation gap; *train* is the track's training objects). Each "
    "entry holds R independent training runs, each evaluated on every object with the protocol's fixed "
    "episode seeds; IQM and mean over runs x objects with a 95% stratified bootstrap CI over runs within each "
    "object (rliable). *engine, assets*: `protocol` when the result was run on its track's MuJoCo "
    f"({', '.join(t + ' ' + spec.mujoco for t, spec in TRACKS.items())}) and this asset pipeline, else what "
    "differs (such a result does not reproduce the others exactly). Generated by `dexbench leaderboard build`.\n\n"
)


def table_title(family: str, track: str) -> str:
    """The heading of one table: the task's env ids and the track, e.g. ``DexRotate, full protocol track``."""
    return f"{TASKS[family].id_prefix} (task `{family}`), {TRACKS[track].title} track"


def repository_of(entries_dir: Path) -> Path:
    """The repository an entries folder belongs to (``<repo>/leaderboard/entries``): where run policies resolve."""
    return Path(entries_dir).resolve().parent.parent


def verified(doc: dict[str, Any], repository: Path) -> bool:
    """A result its table ranks: ranked by its settings (:func:`is_ranked`) and re-scorable from committed files.

    :func:`dexbench.eval.verification.proof_issues` says what a re-score needs; CI re-scores every such entry.
    """
    from dexbench.eval.verification import proof_issues

    return is_ranked(doc) and not proof_issues(doc, repository)


SELF_REPORTED_HEADER = (
    "\nSelf-reported results (the track's settings, but CI cannot re-score them from committed files, so they "
    "are not ranked):\n\n| method | split | final success mean [95% CI] | IQM [95% CI] | runs x episodes "
    "| not verified because | entry |\n|---|---|---|---|---|---|---|\n"
)


def _self_reported_row(path: Path, doc: dict[str, Any], repository: Path) -> str:
    from dexbench.eval.verification import proof_issues

    agg = doc["aggregates"]
    cells = [escape_cell(doc["method"]["name"]), escape_cell(doc["task"]["split"]),
             _fmt_ci(agg["final_success"]["mean"]), _fmt_ci(agg["final_success"]["iqm"]), _runs_episodes(doc),
             escape_cell("; ".join(proof_issues(doc, repository))), f"`{escape_cell(path.name)}`"]  # fmt: skip
    return "| " + " | ".join(cells) + " |\n"


def _section_body(family: str, track: str, docs: list[tuple[Path, dict[str, Any]]], repository: Path) -> str:
    if not docs:
        return f"No entries yet for the {family} task on the {track} track.\n"
    ranked = [(p, d) for p, d in docs if verified(d, repository)]
    self_reported = [(p, d) for p, d in docs if is_ranked(d) and not verified(d, repository)]
    unranked = [(p, d) for p, d in docs if not is_ranked(d)]
    notes = engine_notes(docs)
    text = ""
    if ranked:
        text += RANKED_HEADER
        rows = _group_methods(ranked)
        text += "".join(_ranked_row(rank, row, notes, track) for rank, row in enumerate(rows, start=1))
        text += improvement_table(rows)
    else:
        text += "No ranked entries yet (no entry below uses the track's settings and can be re-scored).\n"
    if self_reported:
        text += SELF_REPORTED_HEADER + "".join(_self_reported_row(p, d, repository) for p, d in self_reported)
    if unranked:
        text += UNRANKED_HEADER + "".join(_unranked_row(p, d, notes) for p, d in unranked)
    return text


def build_sections(entries_dir: Path | None = None) -> list[tuple[tuple[str, str], str, str]]:
    """``((task family, track), heading, Markdown body)`` of every table, in the order of ``TASKS`` and ``TRACKS``."""
    entries_dir = Path(entries_dir) if entries_dir is not None else entries_folder(DEFAULT_ROOT)
    groups: dict[tuple[str, str], list[tuple[Path, dict[str, Any]]]] = {
        (family, track): [] for family in TASKS for track in TRACKS if track_offers(track, family)
    }
    docs = _entries(entries_dir)
    _check_no_duplicates(docs)
    for path, doc in docs:
        groups[table_key(doc)].append((path, doc))  # validated: a known family and track
    repository = repository_of(entries_dir)
    return [(key, table_title(*key), _section_body(*key, docs, repository)) for key, docs in groups.items()]


def build_table(entries_dir: Path | None = None) -> str:
    """Markdown: per task and track, ranked methods (held-out IQM, its CI's low end, the mean), then the rest."""
    sections = build_sections(entries_dir)
    return TABLE_NOTE + "".join(f"## {heading}\n\n{body}\n" for _, heading, body in sections)


__all__ = [
    "DEFAULT_ROOT", "LeaderboardError", "ResultValidationError", "build_sections", "build_table", "entries_folder",
    "entry_name", "escape_cell", "is_ranked", "repository_of", "score_dict", "submit", "table_key", "table_title",
    "verified",
]  # fmt: skip
