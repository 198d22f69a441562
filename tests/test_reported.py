"""The paper's reported numbers: ``leaderboard/reported/paper_reported.json`` is well formed and the leaderboard page
shows exactly its numbers."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REPORTED = REPO / "leaderboard" / "reported" / "paper_reported.json"
PAGE = REPO / "docs" / "leaderboard.md"
SECTION = "## Reported in the paper (original code, not re-run here)"
#: The paper's LaTeX source, when present (not shipped; ``../shared/paper`` beside the checkout or its worktree
#: folder, or ``$DEXBENCH_PAPER_TEX``): every reported number must appear in it.
_TEX = Path("shared") / "paper" / "geometry-aware-multitask-dex.tex"
PAPER = next(
    (
        p
        for p in [
            Path(os.environ.get("DEXBENCH_PAPER_TEX", "/nonexistent")),
            REPO.parent / _TEX,
            REPO.parents[1] / _TEX,
        ]
        if p.is_file()
    ),
    REPO.parent / _TEX,
)

TABLE_KEYS = {"id", "paper_ref", "caption", "columns", "rows", "budget", "protocol", "not_comparable"}


@pytest.fixture(scope="module")
def reported() -> dict:
    """The parsed data file."""
    return json.loads(REPORTED.read_text())


def _percent(value: float) -> str:
    return f"{value:.2f}%"


def _page_tables() -> list[list[list[str]]]:
    """Markdown tables (rows of cells, header and rule dropped) of the page's reported-numbers section."""
    text = PAGE.read_text()
    assert text.count(SECTION) == 1, f"{PAGE} must have exactly one section {SECTION!r}"
    section = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    tables: list[list[list[str]]] = []
    current: list[list[str]] = []
    for line in [*section.splitlines(), ""]:
        if line.startswith("|"):
            current.append([cell.strip() for cell in line.strip().strip("|").split("|")])
        elif current:
            tables.append(current[2:])  # header and |---| rule
            current = []
    return tables


def test_shape(reported: dict) -> None:
    """Format, source, labelled as not re-run, and every table with rows, protocol, budget and caveats."""
    assert reported["format"] == "dexbench-paper-reported/1"
    assert reported["rerun_here"] is False and "not re-run" in reported["title"]
    assert re.fullmatch(r"[0-9a-f]{40}", reported["source"]["code"]["commit"])
    assert [t["paper_ref"] for t in reported["tables"]] == ["Table II", "Table I"]
    for table in reported["tables"]:
        assert TABLE_KEYS <= set(table), table["id"]
        assert table["budget"] and table["protocol"] and table["not_comparable"]
        for row in table["rows"]:
            assert set(table["columns"]) <= set(row), (table["id"], row)
            assert isinstance(row["episodes"], int) and row["episodes"] > 0
            for key in table["columns"]:
                if key.endswith("_percent"):
                    assert 0.0 <= row[key] <= 100.0
    for item in reported["not_included"]:
        assert item["what"] and item["where"] and item["why"]


def test_episodes_are_five_per_object(reported: dict) -> None:
    """425 and 145 episodes are 5 per object of the 85 / 29 split, as the original evaluation ran them."""
    table = reported["tables"][0]
    for row in table["rows"]:
        count = int(row["objects"].split()[0])
        assert count in (85, 29) and row["episodes"] == 5 * count


def test_page_shows_the_same_numbers(reported: dict) -> None:
    """The page's two tables hold the data file's rows, in order, cell for cell."""
    encoder, single = reported["tables"]
    page_encoder, page_single = _page_tables()
    assert len(page_encoder) == len(encoder["rows"]) and len(page_single) == len(single["rows"])
    for cells, row in zip(page_encoder, encoder["rows"], strict=True):
        assert cells == [row["method"], row["objects"], _percent(row["success_percent"]), str(row["episodes"])]
    for cells, row in zip(page_single, single["rows"], strict=True):
        assert cells[0].split()[0] == row["object"]
        assert cells[1:] == [
            _percent(row["with_representation_percent"]),
            _percent(row["without_representation_percent"]),
            str(row["episodes"]),
        ]
    assert page_single[2][0] == "large_clamp (sic)"  # the paper's duplicate label is flagged, not silently fixed


@pytest.mark.skipif(not PAPER.is_file(), reason=f"paper source not present at {PAPER} (set DEXBENCH_PAPER_TEX)")
def test_numbers_are_the_papers(reported: dict) -> None:
    """Each reported percentage and episode count is printed in the paper's LaTeX source."""
    tex = PAPER.read_text()
    for table in reported["tables"]:
        for row in table["rows"]:
            for key in table["columns"]:
                if key.endswith("_percent"):
                    assert f"{row[key]:.2f}\\%" in tex, (table["id"], key, row[key])
    assert "averaged across 425 and 145 episodes" in tex and "evaluating on 100 episodes" in tex
    assert tex.count("large\\_clamp &") == 2  # the duplicate label really is the paper's
