"""Text that would inject into tables, docs or terminals is refused or escaped; hostile entry files never hang."""

import json
import os
import sys
import threading

import pytest
from hostile_helpers import REPO, _board, _results_in_another_order, _run, issues, synthetic

from dexbench.eval.leaderboard import LeaderboardError
from dexbench.eval.tables import build_table, escape_cell
from dexbench.eval.validation import ResultValidationError, load_result


# --------------------------------------------------------------------------------- injection, text
@pytest.mark.parametrize(
    "where, value",
    [
        (("compute", "notes"), "a\u0085b"),
        (("compute", "notes"), "rtl \u202eevil"),
        (("evaluation", "command"), "dexbench eval\u2028--out x"),
        (("evaluation", "command"), "zero\u200bwidth"),
        (("method", "hyperparameters"), {"lr\u202e": 1}),
        (("method", "hyperparameters"), {"note": "x\u009b31m"}),
    ],
)
def test_c1_bidi_and_separators_are_refused(where, value):
    doc = synthetic()
    doc[where[0]][where[1]] = value
    assert issues(doc), value


@pytest.mark.parametrize(
    "field, value",
    [
        ("name", "www.evil.example"),
        ("algorithm", "https://evil.example/x"),
        ("algorithm", "visit evil.com"),
        ("name", "mail me@evil.io"),
    ],
)
def test_bare_urls_are_not_labels(field, value):
    doc = synthetic()
    doc["method"][field] = value
    assert issues(doc)


def test_commands_are_escaped_in_generated_docs():
    command = "dexbench eval --out `x` <img src=x onerror=alert(1)>.json | forged |"
    text = escape_cell(command, 4000)
    assert "<" not in text and "`" not in text.replace("\\`", "") and "|" not in text.replace("\\|", "")

    sys.path.insert(0, str(REPO / "docs" / "_scripts"))
    from docgen_leaderboard import literal_block

    block = literal_block("dexbench eval ````\n# heading\n```` <img src=x>")
    fence = block.split("text", 1)[0]
    assert len(fence) == 5 and block.count("\n") == 3  # a longer fence than the text's, one line inside
    assert block.endswith(f"\n{fence}\n") and "\n# heading" not in block


def test_fifo_entries_and_results_do_not_hang(tmp_path, capsys):
    root = _board(tmp_path)
    os.mkfifo(root / "entries" / "evil.json")
    done = []
    worker = threading.Thread(
        target=lambda: done.append(_run(["leaderboard", "build", "--root", str(root)], capsys)), daemon=True
    )
    worker.start()
    worker.join(30)
    assert done and done[0][0] == 2 and "not a regular file" in done[0][2]
    with pytest.raises(ResultValidationError, match="regular file"):
        load_result(root / "entries" / "evil.json")


def test_a_hand_placed_duplicate_is_refused(tmp_path):
    root = _board(tmp_path)
    (entry,) = (root / "entries").glob("*.json")
    (root / "entries" / "copy-of-it.json").write_bytes(entry.read_bytes())
    with pytest.raises(LeaderboardError, match="duplicates|same method"):
        build_table(root / "entries")
    reordered = root / "entries" / "copy-of-it.json"
    reordered.write_text(json.dumps(_results_in_another_order(load_result(entry))))
    with pytest.raises(LeaderboardError, match="duplicates"):
        build_table(root / "entries")
