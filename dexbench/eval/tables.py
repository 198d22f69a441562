"""The leaderboard's Markdown: one section per task and track, each read in two sentences, then its tables.

A section holds, in order: its reading (what is ranked, what leads, what the numbers do and do not show), the
ranked table (methods with the track's settings that CI re-scored, :func:`~dexbench.eval.leaderboard.verified`)
with its probability-of-improvement table and the list of each method's entry files, then the self-reported
results and the unranked ones, each with its files listed under the table. Numbers sit in narrow cells and file
names in lists, so a table fits a page column. Every cell taken from a file is escaped for Markdown and HTML (no
forged rows, no markup). What decides ranking lives in :mod:`dexbench.eval.leaderboard`.
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dexbench.eval.leaderboard import (
    DEFAULT_ROOT,
    _check_no_duplicates,
    _entries,
    engine_notes,
    entries_folder,
    is_ranked,
    repository_of,
    superseded,
    table_key,
    verified,
)
from dexbench.eval.protocol import BOOTSTRAP, DEFAULT_TRACK, TRACKS
from dexbench.eval.validation import result_env
from dexbench.hands import DEFAULT_HAND, get_hand
from dexbench.tasks import TASKS

_MARKDOWN_SPECIALS = re.compile(r"([\\`*_\[\]|~])")
#: Longest text of one table cell (longer text is cut, with an ellipsis).
MAX_CELL = 120
#: The engine cell of a result run on the protocol's engine and assets.
SAME_ENGINE = "protocol"


def escape_cell(value: Any, limit: int = MAX_CELL) -> str:
    """Text safe in a Markdown table cell and in the HTML it renders to: one line, specials escaped.

    Text longer than ``limit`` characters is cut, with an ellipsis.
    """
    text = " ".join(str(value).split())  # newlines and control whitespace cannot start a new row
    text = "".join(ch for ch in text if ch.isprintable())
    if len(text) > limit:
        text = text[: limit - 1] + "\u2026"
    return html.escape(_MARKDOWN_SPECIALS.sub(r"\\\1", text), quote=True)


def _fmt_ci(metric: dict[str, Any]) -> str:
    lo, hi = metric["ci"]
    return f"{metric['estimate']:.3f} [{lo:.3f}, {hi:.3f}]"


def _env_steps(doc: dict[str, Any]) -> str:
    steps = sorted({run["training_env_steps"] for run in doc["runs"]})
    return f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}-{steps[-1]:,}"


def _runs_episodes(doc: dict[str, Any]) -> str:
    return f"{len(doc['runs'])} x {doc['evaluation']['episodes_per_object']}"


def _files(paths: list[Path]) -> str:
    return ", ".join(f"`{escape_cell(p.name)}`" for p in sorted(paths))


def _group_methods(docs: list[tuple[Path, dict[str, Any]]]) -> list[dict[str, Any]]:
    methods: dict[str, dict[str, Any]] = {}
    for path, doc in docs:
        row = methods.setdefault(doc["method"]["name"], {"method": doc["method"], "splits": {}, "paths": []})
        row["splits"][doc["task"]["split"]] = doc
        row["paths"].append(path)

    def rank_key(row: dict[str, Any]) -> tuple[float, float, float, float]:
        test = row["splits"].get("test")
        if test is None:
            return (1.0, 0.0, 0.0, 0.0)
        fs = test["aggregates"]["final_success"]
        return (0.0, -fs["iqm"]["estimate"], -fs["iqm"]["ci"][0], -fs["mean"]["estimate"])

    return sorted(methods.values(), key=rank_key)


RANKED_HEADER = (
    "| # | method | held-out IQM [95% CI] | held-out mean | train IQM | gap | held-out drop rate "
    "| env steps per run | runs x episodes |\n"
    "|---:|---|---|---:|---:|---:|---:|---:|---|\n"
)


def _engine_cell(paths: list[Path], notes: dict[Path, str]) -> str:
    texts = sorted({notes.get(p, "") for p in paths} - {""})
    return escape_cell("; ".join(texts)) if texts else SAME_ENGINE


def _gap(test: dict[str, Any] | None, train: dict[str, Any] | None) -> str:
    if not (test and train):
        return "-"
    iqms = [doc["aggregates"]["final_success"]["iqm"]["estimate"] for doc in (train, test)]
    return f"{iqms[0] - iqms[1]:+.3f}"


def _ranked_row(
    rank: int, row: dict[str, Any], notes: dict[Path, str] | None = None, track: str = DEFAULT_TRACK
) -> str:
    test, train = row["splits"].get("test"), row["splits"].get(TRACKS[track].train_split)
    any_doc = test or train or next(iter(row["splits"].values()))
    cells = [
        str(rank),
        escape_cell(row["method"]["name"]),
        _fmt_ci(test["aggregates"]["final_success"]["iqm"]) if test else "-",
        f"{test['aggregates']['final_success']['mean']['estimate']:.3f}" if test else "-",
        f"{train['aggregates']['final_success']['iqm']['estimate']:.3f}" if train else "-",
        _gap(test, train),
        f"{test['aggregates']['drop_rate']['mean']['estimate']:.3f}" if test else "-",
        _env_steps(any_doc),
        _runs_episodes(any_doc),
    ]
    return "| " + " | ".join(cells) + " |\n"


def _ranked_files(rows: list[dict[str, Any]], notes: dict[Path, str]) -> str:
    items = []
    for rank, row in enumerate(rows, start=1):
        name, algorithm = row["method"]["name"], row["method"]["algorithm"]
        shown = name if algorithm in name else f"{name} ({algorithm})"
        engine = _engine_cell(row["paths"], notes)
        facts = f"{row['method']['observation']} input" + ("" if engine == SAME_ENGINE else f"; {engine}")
        items.append(f"{rank}. {escape_cell(shown)}, {escape_cell(facts)}: {_files(row['paths'])}\n")
    return "\nEntries of the ranked methods (the protocol's engine and assets unless said):\n\n" + "".join(items)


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
    text = (
        "\nProbability of improvement on the held-out objects, P(row > column) [95% CI] (rliable: per object, "
        "the share of run pairs where the row's run scores higher, ties one half, averaged over objects; "
        "stratified bootstrap of the runs): "
    )
    numbers = [f"({i})" for i in range(1, len(names) + 1)]
    text += "; ".join(f"{n} {name}" for n, name in zip(numbers, names, strict=True)) + ".\n\n"
    text += "| P(row > column) | " + " | ".join(numbers) + " |\n|---|" + "---|" * len(names) + "\n"
    for number, (name, _) in zip(numbers, tested, strict=True):
        cells = []
        for other, _ in tested:
            if other == name:
                cells.append("-")
                continue
            ci = probability_of_improvement(
                scores[name], scores[other], reps=BOOTSTRAP["reps"], level=BOOTSTRAP["level"], seed=BOOTSTRAP["seed"]
            )
            cells.append(f"{ci.estimate:.2f} [{ci.low:.2f}, {ci.high:.2f}]")
        text += f"| {number} | " + " | ".join(cells) + " |\n"
    return text


SELF_REPORTED_HEADER = (
    "\nSelf-reported results (the track's settings, but CI cannot re-score them from committed files, so they "
    "are not ranked):\n\n| method | split | final success mean [95% CI] | IQM [95% CI] | runs x episodes "
    "| not verified because |\n|---|---|---|---|---|---|\n"
)


def _self_reported_row(doc: dict[str, Any], repository: Path) -> str:
    from dexbench.eval.verification import proof_issues

    agg = doc["aggregates"]
    cells = [
        escape_cell(doc["method"]["name"]),
        escape_cell(doc["task"]["split"]),
        _fmt_ci(agg["final_success"]["mean"]),
        _fmt_ci(agg["final_success"]["iqm"]),
        _runs_episodes(doc),
        escape_cell("; ".join(proof_issues(doc, repository))),
    ]
    return "| " + " | ".join(cells) + " |\n"


UNRANKED_HEADER = (
    "\nUnranked results (a custom object list such as a single-object oracle, non-default evaluation settings, or "
    "a past definition; each one's settings and file are listed under the table):\n\n| # | method | split "
    "| final success mean [95% CI] | IQM | drop rate | env steps per run | runs x episodes |\n"
    "|---:|---|---|---|---:|---:|---:|---|\n"
)


def _unranked_row(number: int, path: Path, doc: dict[str, Any], notes: dict[Path, str] | None = None) -> str:
    agg = doc["aggregates"]
    cells = [
        str(number),
        escape_cell(doc["method"]["name"]),
        escape_cell(doc["task"]["split"]),
        _fmt_ci(agg["final_success"]["mean"]),
        f"{agg['final_success']['iqm']['estimate']:.3f}",
        f"{agg['drop_rate']['mean']['estimate']:.3f}",
        _env_steps(doc),
        _runs_episodes(doc),
    ]
    return "| " + " | ".join(cells) + " |\n"


def _unranked_settings(number: int, path: Path, doc: dict[str, Any], notes: dict[Path, str]) -> str:
    ev = doc["evaluation"]
    objects = [r["object"] for r in doc["results"]]
    listed = ", ".join(objects[:6]) + (f" (+{len(objects) - 6})" if len(objects) > 6 else "")
    kwargs = sorted(ev["env_kwargs"].items())
    settings = ", ".join(f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in kwargs)
    settings += f", {ev['episodes_per_object']} episodes x {ev['max_steps']} steps"
    old = superseded(doc)
    why = f"{old}; " if old else ""
    engine = _engine_cell([path], notes)
    settings += f"; {len(objects)} objects ({listed})" + ("" if engine == SAME_ENGINE else f"; {engine}")
    return f"{number}. `{escape_cell(path.name)}`: {why}{escape_cell(settings, limit=600)}\n"


TABLE_NOTE = (
    "Success = object within the env's success threshold of the goal at the last step of the episode; *gap* = "
    "train minus held-out IQM (the generalisation gap; *train* is the track's training objects). Each "
    "entry holds R independent training runs, each evaluated on every object with the protocol's fixed "
    "episode seeds; IQM and mean over runs x objects with a 95% stratified bootstrap CI over runs within each "
    "object (rliable). A ranked entry is one CI re-scored from its committed checkpoints on its track's engine "
    f"({', '.join(t + ' ' + spec.mujoco for t, spec in TRACKS.items())}); *engine, assets*: `protocol` when it also "
    "used this asset pipeline, else what differs. Generated by `dexbench leaderboard build`.\n\n"
)


def table_title(family: str, track: str) -> str:
    """The heading of one table: the task's env ids and the track, e.g. ``DexRotate, full protocol track``."""
    return f"{TASKS[family].id_prefix} (task `{family}`), {TRACKS[track].title} track"


def _trained(doc: dict[str, Any]) -> bool:
    return any(run["training_env_steps"] > 0 for run in doc["runs"])


def reading(track: str, rows: list[dict[str, Any]], others: int) -> str:
    """Two sentences above a section's tables: what is ranked and what leads; what the numbers do and do not show.

    ``rows``: the ranked methods, best first; ``others``: how many results are listed apart (self-reported,
    unranked).
    """
    spec = TRACKS[track]
    if not rows:
        return (
            f"Nothing is ranked on this track yet: the {others} result(s) below do not use its settings or "
            "cannot be re-scored from committed files. They are listed for the record, not to be compared "
            "with ranked numbers.\n\n"
        )
    shows = (
        f"The numbers are the share of episodes ending within the success threshold of the goal, "
        f"{spec.episodes} episodes per object and run"
    )
    names = ", ".join(escape_cell(row["method"]["name"]) for row in rows)
    if not any(_trained(d) for row in rows for d in row["splits"].values()):
        return (
            f"Only untrained policies ({names}) have entries on this track: they are the floor a trained "
            f"method must beat, not a ranking of methods. {shows}.\n\n"
        )
    tested = [row for row in rows if "test" in row["splits"]]
    lead = tested[0] if tested else rows[0]
    iqm = (lead["splits"].get("test") or next(iter(lead["splits"].values())))["aggregates"]["final_success"]["iqm"]
    overlap = sum(
        row["splits"]["test"]["aggregates"]["final_success"]["iqm"]["ci"][1] >= iqm["ci"][0] for row in tested[1:]
    )
    single = any(len(d["runs"]) == 1 for row in rows for d in row["splits"].values())
    first = (
        f"Ranked: {len(rows)} methods with this track's settings, re-scored by CI, by held-out IQM of final "
        f"success; {escape_cell(lead['method']['name'])} leads at {_fmt_ci(iqm)}"
        + (f", its interval overlapping {overlap} other(s), so that order is not established" if overlap else "")
        + "."
    )
    second = (
        f" {shows}, on the held-out objects; they show how these methods generalise at the training budgets "
        "shown, not how they would at the paper's budget"
        + (
            "; a method with one training run has an interval of no width, which measures no uncertainty"
            if single
            else ""
        )
        + "."
    )
    return first + second + "\n\n"


def _section_body(
    family: str, track: str, docs: list[tuple[Path, dict[str, Any]]], repository: Path, note: str = ""
) -> str:
    """A task x track section: its tables for the default hand, then one sub-section per other hand."""
    by_hand: dict[str, list[tuple[Path, dict[str, Any]]]] = {}
    for path, doc in docs:
        by_hand.setdefault(result_env(doc).hand, []).append((path, doc))
    text = _hand_tables(family, track, by_hand.pop(DEFAULT_HAND, []), repository, note)
    for hand, found in sorted(by_hand.items()):
        text += (
            f"\n### {get_hand(hand).title}\n\nThe track ranks the {get_hand(DEFAULT_HAND).title.split(' (')[0]}; "
            f"these {len(found)} result(s) on another hand are listed for the record, beside the ranked ones above "
            "(their settings differ only where the list under the table says).\n\n"
        )
        text += _hand_tables(family, track, found, repository, reading_text=False)
    return text


def _hand_tables(
    family: str,
    track: str,
    docs: list[tuple[Path, dict[str, Any]]],
    repository: Path,
    note: str = "",
    reading_text: bool = True,
) -> str:
    if not docs:
        return f"No entries yet for the {family} task on the {track} track.\n" + (f"\n{note}\n" if note else "")
    ranked = [(p, d) for p, d in docs if verified(d, repository)]
    self_reported = [(p, d) for p, d in docs if is_ranked(d) and not verified(d, repository)]
    unranked = [(p, d) for p, d in docs if not is_ranked(d)]
    notes = engine_notes(docs)
    rows = _group_methods(ranked)
    text = reading(track, rows, len(self_reported) + len(unranked)) if reading_text else ""
    text += f"{note}\n\n" if note else ""
    if ranked:
        text += RANKED_HEADER
        text += "".join(_ranked_row(rank, row, notes, track) for rank, row in enumerate(rows, start=1))
        text += improvement_table(rows)
        text += _ranked_files(rows, notes)
    if self_reported:
        text += SELF_REPORTED_HEADER + "".join(_self_reported_row(d, repository) for _, d in self_reported)
        text += "\nFiles: " + _files([p for p, _ in self_reported]) + "\n"
    if unranked:
        text += UNRANKED_HEADER + "".join(_unranked_row(i, p, d, notes) for i, (p, d) in enumerate(unranked, 1))
        text += "\nSettings and files of the unranked results:\n\n" + "".join(
            _unranked_settings(i, p, d, notes) for i, (p, d) in enumerate(unranked, 1)
        )
    return text


def build_sections(
    entries_dir: Path | None = None, notes: Mapping[tuple[str, str], str] | None = None
) -> list[tuple[tuple[str, str], str, str]]:
    """``((task family, track), heading, Markdown body)`` of every table, in the order of ``TASKS`` and ``TRACKS``.

    ``notes``: Markdown put under a section's reading (the docs add what a trained entry would cost).
    """
    entries_dir = Path(entries_dir) if entries_dir is not None else entries_folder(DEFAULT_ROOT)
    groups: dict[tuple[str, str], list[tuple[Path, dict[str, Any]]]] = {
        (family, track): [] for family in TASKS for track in TRACKS if TRACKS[track].offers(family)
    }
    docs = _entries(entries_dir)
    _check_no_duplicates(docs)
    for path, doc in docs:
        groups[table_key(doc)].append((path, doc))  # validated: a known family and track
    repository = repository_of(entries_dir)
    return [
        (key, table_title(*key), _section_body(*key, found, repository, (notes or {}).get(key, "")))
        for key, found in groups.items()
    ]


def build_table(entries_dir: Path | None = None) -> str:
    """Markdown: per task and track, ranked methods (held-out IQM, its CI's low end, the mean), then the rest."""
    sections = build_sections(entries_dir)
    return TABLE_NOTE + "".join(f"## {heading}\n\n{body}\n" for _, heading, body in sections)


__all__ = ["TABLE_NOTE", "build_sections", "build_table", "escape_cell", "improvement_table", "reading", "table_title"]
