"""Leaderboard fragments: the tables (one per task and track), recorded commands and success-per-object charts."""

from __future__ import annotations

from docgen_common import OUT, REPO, _write

from dexbench.eval.leaderboard import reproduce_command, table_key
from dexbench.eval.protocol import TRACKS
from dexbench.eval.tables import TABLE_NOTE, build_sections, escape_cell, table_title
from dexbench.eval.validation import load_result
from dexbench.tasks import TASKS


def leaderboard_entries() -> list[dict]:
    """The committed leaderboard entries (validated, older schema versions read as the current one), by file name."""
    return [load_result(p) for p in sorted((REPO / "leaderboard" / "entries").glob("*.json"))]


def gen_leaderboard() -> None:
    """The tables (``dexbench leaderboard build``) and success-per-object bar charts per task, track and split."""
    # The tables of `dexbench leaderboard build`, each in a styled container (headings stay outside it).
    sections = build_sections(REPO / "leaderboard" / "entries", notes=untrained_notes())
    _write(
        OUT / "leaderboard_table.md",
        TABLE_NOTE
        + "".join(
            f"## {heading}\n\n:::{{container}} leaderboard-table\n{body}:::\n\n" for _, heading, body in sections
        ),
    )
    entries = leaderboard_entries()
    _write(OUT / "leaderboard_commands.md", _reproduce_commands())
    methods = sorted({e["method"]["name"] for e in entries})
    if not entries:
        note = (
            "```{note}\nThere are no entries in `leaderboard/entries/` yet: every table below is empty. "
            "See *Submitting* below.\n```\n"
        )
    else:
        groups = sorted({table_key(e) for e in entries})
        per = ", ".join(f"{sum(table_key(e) == g for e in entries)} on the {g[0]} task ({g[1]} track)" for g in groups)
        note = f"{len(entries)} entr{'y' if len(entries) == 1 else 'ies'} from {len(methods)} method(s): {per}.\n"
    _write(OUT / "leaderboard_note.md", note)
    _write(OUT / "success_figure.md", _success_figure(entries))


def untrained_notes() -> dict[tuple[str, str], str]:
    """Under the rotate task's full and hull tables: no trained entry yet, and what one costs (the sweeps' dry runs)."""
    try:
        from baselines.sweep import estimate
        from baselines.sweep_spec import load_spec
    except ImportError:  # the train extra is not installed: no figures to state
        return {}
    hours = {
        name: estimate(load_spec(REPO / "baselines" / "sweeps" / f"{name}.toml"))["core_hours"]
        for name in ("paper_multitask", "paper_oracles")
    }
    note = (
        "No trained method has an entry on this track yet. A reference here is trained at the paper's budget: "
        "`dexbench train sweep baselines/sweeps/paper_multitask.toml --dry-run` estimates "
        f"{hours['paper_multitask']:,.0f} CPU core-hours for vanilla and geometry-aware multi-task x 3 seeds "
        f"(200M env steps each), and `paper_oracles.toml` {hours['paper_oracles']:,.0f} for the 85 oracles, at "
        "this machine's measured rates; a GPU runs the paper's networks much faster "
        "(`benchmarks/bench_gpu_paper_scale.sh`). The cheap trained references are on the Lite track."
    )
    return {("rotate", "full"): note, ("rotate", "hull"): note}


def literal_block(text: str) -> str:
    """``text`` (free text from a file) as a literal block: one line, its fence longer than any backtick run in it."""
    import re

    line = " ".join(text.split())[:4000]
    fence = "`" * max(3, 1 + max((len(run) for run in re.findall(r"`+", line)), default=0))
    return f"{fence}text\n{line}\n{fence}\n"


def _reproduce_commands() -> str:
    """Per entry: the commands that re-run it, generated from its fields, in a code block that pastes as it is.

    The entry's recorded command (free text) is shown after it as a literal block, for the record only.
    """
    parts = []
    for path in sorted((REPO / "leaderboard" / "entries").glob("*.json")):
        doc = load_result(path)
        command = reproduce_command(path.name, doc)
        parts.append(f"**`{escape_cell(path.name)}`**\n")
        if command is None:
            parts.append(
                "Its env settings are not flags and its policies have no cards: it is not re-run by a "
                "command (see its `evaluation.env_kwargs`).\n"
            )
        else:
            parts.append(f"```bash\n{command}\n```\n")
        parts.append(f"Recorded with the entry (not run here):\n\n{literal_block(doc['evaluation']['command'])}")
    return "\n".join(parts) if parts else "No entries yet.\n"


#: At most this many objects per panel of a success chart (each label stays legible in the page column).
PANEL_OBJECTS = 30
#: Marker per method (cycled), so that overlapping dots stay distinguishable without colour.
MARKERS = "oDs^vP*X"


def sorted_objects(docs: list[dict]) -> list[str]:
    """The objects of ``docs`` by mean final success over the entries, best first (ties by name)."""
    scores: dict[str, list[float]] = {}
    for doc in docs:
        for r in doc["results"]:
            scores.setdefault(r["object"], []).append(r["summary"]["final_success"])
    return sorted(scores, key=lambda o: (-sum(scores[o]) / len(docs), o))


def panels(objects: list[str], size: int = PANEL_OBJECTS) -> list[list[str]]:
    """``objects`` in consecutive panels of at most ``size``, as even as possible (85 -> 29, 28, 28)."""
    count = max(1, -(-len(objects) // size))
    base, extra = divmod(len(objects), count)
    out, start = [], 0
    for k in range(count):
        end = start + base + (k < extra)
        out.append(objects[start:end])
        start = end
    return out


def _success_chart(docs: list[dict], title: str, path) -> None:
    """A dot plot of final success per object: objects sorted best first, split into stacked panels."""
    import matplotlib.pyplot as plt
    import numpy as np

    groups = panels(sorted_objects(docs))
    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 0.4 + 2.5 * len(groups)), dpi=100, squeeze=False)
    offsets = np.linspace(-0.2, 0.2, len(docs)) if len(docs) > 1 else np.zeros(1)
    for ax, objects in zip(axes[:, 0], groups, strict=True):
        x = np.arange(len(objects))
        for k, doc in enumerate(docs):
            by = {r["object"]: r["summary"]["final_success"] for r in doc["results"]}
            ax.plot(
                x + offsets[k],
                [by.get(o, np.nan) for o in objects],
                MARKERS[k % len(MARKERS)],
                ms=4,
                alpha=0.85,
                label=doc["method"]["name"],
            )
        ax.set_xticks(x, objects, rotation=90, fontsize=7)
        ax.set_xlim(-0.6, PANEL_OBJECTS - 0.4)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("final success", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(axis="x", color="0.9", lw=0.5)
        ax.grid(axis="y", color="0.85", lw=0.5)
        ax.set_axisbelow(True)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="upper right", ncol=min(len(docs), 4), frameon=False)
    fig.suptitle(title, fontsize=9, x=0.01, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.97 if len(groups) > 1 else 0.93))
    fig.savefig(path)
    plt.close(fig)


def _success_figure(entries: list[dict]) -> str:
    if not entries:
        return (
            "```{note}\nNo committed leaderboard entries: the success-per-object chart is drawn once "
            "`leaderboard/entries/` holds a result file.\n```\n"
        )
    import matplotlib

    matplotlib.use("Agg")

    parts = []
    for family, track, split in ((f, t, s) for f in TASKS for t in TRACKS for s in ("test", "train", "all")):
        docs = [e for e in entries if table_key(e) == (family, track) and e["task"]["split"] == split]
        if not docs:
            continue
        name = f"success_per_object_{family}_{track}_{split}.png"
        title = f"{TASKS[family].id_prefix}, {split} split: success at the last step, per object (best first)"
        _success_chart(docs, title, OUT / name)
        count = len(docs[0]["results"])
        parts.append(
            f"```{{figure}} /_generated/{name}\n:alt: success per object, {family} task, {split} split\n\n"
            f"{table_title(family, track)}: final success per object on the {split} split "
            f"({len(docs)} entries, {count} objects sorted by mean success over the entries, at most "
            f"{PANEL_OBJECTS} per panel; `summary.final_success` of each result file).\n```\n"
        )
    return "\n".join(parts)
