"""Leaderboard: submit (validation, duplicates, where it writes), build (tables per task and track, ranking,
unranked table, escaping)."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

import dexbench
from dexbench.cli import main
from dexbench.env_settings import EnvSettings
from dexbench.eval import EvalSettings, MethodInfo, RunRecord, build_result, evaluate
from dexbench.eval.leaderboard import LeaderboardError, submit
from dexbench.eval.tables import build_table, escape_cell
from dexbench.eval.validation import ResultValidationError, load_result, validate_result
from dexbench.tasks import get_task

pytestmark = pytest.mark.needs_meshes
SETTINGS = EvalSettings(episodes=1, max_steps=5, env=EnvSettings(collision="convex_hull"))
OBJECTS = ["cube", "mug"]


@pytest.fixture(scope="module")
def per_object():
    return {
        "zero": evaluate("zero", OBJECTS, SETTINGS),
        "random": evaluate(["random", "random"], OBJECTS, SETTINGS),
        "scripted_policy:make": evaluate("scripted_policy:make", OBJECTS, SETTINGS),
    }


def _write(tmp_path, per_object, name, policy="zero", split="custom", settings=SETTINGS):
    runs = [RunRecord(policy=policy) for _ in per_object[policy][0]["runs"]]
    doc = build_result(
        per_object[policy],
        settings,
        split=split,
        method=MethodInfo(name=name, algorithm=policy),
        runs=runs,
        command="pytest",
    )
    path = tmp_path / f"{name.replace(' ', '_')}-{split}.json"
    path.write_text(json.dumps(doc))
    return path


def _no_split_rule(monkeypatch):
    from dexbench.eval import validation

    monkeypatch.setattr(validation, "RULES", tuple(r for r in validation.RULES if r.__name__ != "rule_split"))


@pytest.fixture
def root(tmp_path):
    (tmp_path / "lb" / "entries").mkdir(parents=True)
    return tmp_path / "lb"


def test_submit_refuses_invalid_and_duplicates(tmp_path, root, per_object, capsys):
    first = _write(tmp_path, per_object, "zero")
    assert main(["leaderboard", "submit", str(first), "--root", str(root)]) == 0
    assert str((root / "entries").resolve()) in capsys.readouterr().out  # says where it wrote
    # The same file again: a one-line error, exit 2, no traceback.
    assert main(["leaderboard", "submit", str(first), "--root", str(root)]) == 2
    err = capsys.readouterr().err
    assert "already has an entry" in err and "Traceback" not in err and err.count("\n") == 1
    # Identical results under a new name: refused.
    renamed = _write(tmp_path, per_object, "zero renamed")
    with pytest.raises(LeaderboardError, match="same results"):
        submit(renamed, root / "entries")
    broken = json.loads(first.read_text())
    broken["method"]["name"] = "broken"
    broken["results"][0]["runs"] = "none"
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    with pytest.raises(ResultValidationError, match=r"\$\.results\[0\]\.runs"):
        submit(tmp_path / "broken.json", root / "entries")
    assert [p.name for p in (root / "entries").iterdir()] == [
        "zero--custom-" + p.name.split("custom-")[1] for p in (root / "entries").iterdir()
    ]
    assert len(list((root / "entries").iterdir())) == 1


def test_build_ranks_only_default_protocol_splits(tmp_path, root, per_object, monkeypatch):
    _no_split_rule(monkeypatch)  # a 2-object "split"
    monkeypatch.setattr("dexbench.eval.protocol.Track.admits", lambda *a: True)
    submit(_write(tmp_path, per_object, "zero", split="test"), root / "entries")
    submit(_write(tmp_path, per_object, "rnd", policy="random", split="train"), root / "entries")
    monkeypatch.undo()
    _no_split_rule(monkeypatch)
    # convex_hull collision is not the benchmark's default: unranked (and named apart).
    target = submit(_write(tmp_path, per_object, "hull", policy="scripted_policy:make", split="test"), root / "entries")
    assert "unranked" in target.name
    monkeypatch.setattr("dexbench.eval.protocol.Track.admits", lambda *a: True)
    table = build_table(root / "entries")
    ranked, self_reported = table.split("Self-reported results")
    assert "Unranked" not in table and "| 2 | rnd |" in ranked  # without a held-out entry: ranked last
    # A policy factory is code: CI never runs it, so its result is listed as self-reported, never ranked.
    assert "| hull |" not in ranked and "| hull | test |" in self_reported
    assert "scripted\\_policy:make" in self_reported and "not a model.zip committed under" in self_reported
    monkeypatch.setattr("dexbench.eval.protocol.Track.admits", lambda *a: False)
    table = build_table(root / "entries")
    assert "held-out IQM [95% CI]" not in table and "collision=convex\\_hull" in table.split("Unranked")[1]


def test_cells_are_escaped():
    forged = "ok | 1.000 [1.000, 1.000] |\n| 1 | forged"
    cell = escape_cell(forged)
    assert "\n" not in cell and "|" not in cell.replace("\\|", "")
    assert escape_cell("<script>alert(1)</script>") == "&lt;script&gt;alert(1)&lt;/script&gt;"
    assert escape_cell("a\x00b\x1bc") == "abc"


def test_forged_fields_never_reach_the_table(tmp_path, root, per_object, monkeypatch):
    path = _write(tmp_path, per_object, "zero")
    doc = json.loads(path.read_text())
    doc["method"]["algorithm"] = "x <script>alert(1)</script>"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(ResultValidationError, match="algorithm"):
        submit(tmp_path / "bad.json", root / "entries")
    # Even a file that skipped validation renders escaped.
    monkeypatch.setattr("dexbench.eval.leaderboard.load_result", lambda p: json.loads(p.read_text()))
    doc["method"]["name"] = "m\n| 1 | forged |"
    (root / "entries" / "forged.json").write_text(json.dumps(doc))
    table = build_table(root / "entries")
    assert "<script>" not in table and "\n| 1 | forged" not in table


@pytest.mark.parametrize(
    "argv",
    [
        ["leaderboard", "build", "--root", "/nonexistent/leaderboard"],
        ["leaderboard", "submit", "x.json", "--root", "/nonexistent/leaderboard"],
        ["leaderboard", "build"],  # run outside a checkout: no ./leaderboard
    ],
)
def test_missing_root_is_an_error(tmp_path, argv):
    out = subprocess.run([sys.executable, "-m", "dexbench.cli", *argv], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 2 and "Traceback" not in out.stderr and "--root" in out.stderr
    assert out.stdout == ""


def test_build_out_into_a_file_path_is_an_error(tmp_path, root, capsys):
    (tmp_path / "file").write_text("x")
    for out in (tmp_path / "file" / "table.md", tmp_path / "missing" / "table.md", tmp_path):
        assert main(["leaderboard", "build", "--root", str(root), "--out", str(out)]) == 2
        assert "--out" in capsys.readouterr().err
    assert (tmp_path / "file").read_text() == "x"


def test_one_table_per_task_and_track(tmp_path, root, per_object, monkeypatch):
    from dexbench.eval.leaderboard import entry_name
    from dexbench.eval.protocol import TRACKS
    from dexbench.eval.tables import table_title
    from dexbench.tasks import TASKS

    empty = build_table(root / "entries")
    for family in TASKS:
        for track in TRACKS:
            assert (f"## {table_title(family, track)}" in empty) == TRACKS[track].offers(family)
            assert (f"No entries yet for the {family} task on the {track} track." in empty) == TRACKS[track].offers(
                family
            )
    assert f"## {table_title('rotate', 'lite')}" in empty and not TRACKS["lite"].offers("reorient")
    assert empty.index("DexRotate") < empty.index("DexReorient")  # in the order of TASKS
    _no_split_rule(monkeypatch)
    monkeypatch.setattr("dexbench.eval.protocol.Track.admits", lambda *a: True)
    submit(_write(tmp_path, per_object, "zero", split="test"), root / "entries")
    reorient = json.loads(_write(tmp_path, per_object, "zero", split="test").read_text())
    reorient["task"]["family"] = "reorient"
    reorient["evaluation"]["env_config"] = get_task("reorient").config_class().to_dict()
    for i, entry in enumerate(reorient["results"]):
        entry["env_id"] = reorient["task"]["env_ids"][i] = f"DexReorient-{entry['object']}-v2"
    (tmp_path / "reorient.json").write_text(json.dumps(reorient))
    assert entry_name(reorient) == "zero--reorient-test.json"
    assert submit(tmp_path / "reorient.json", root / "entries").name == "zero--reorient-test.json"  # no clash
    table = build_table(root / "entries")
    rotate_part, reorient_part = table.split(f"## {table_title('reorient', 'full')}")
    assert "| 1 | zero |" in rotate_part and "`zero--test.json`" in rotate_part
    assert "| 1 | zero |" in reorient_part and "`zero--reorient-test.json`" in reorient_part
    assert "No entries yet for the rotate task on the full" not in table
    assert "No entries yet for the reorient task on the full" not in table
    assert "No entries yet for the reorient task on the hull track." in table  # a track without entries says so


def test_committed_entries_build(capsys):
    """The committed entries build into the rotate task's table: ranked on the current
    env version, listed as superseded (never ranked) on a past one."""
    from pathlib import Path

    from dexbench.eval.validation import load_result

    root = Path(__file__).resolve().parents[1] / "leaderboard"
    assert main(["leaderboard", "build", "--root", str(root)]) == 0
    table = capsys.readouterr().out
    rotate_part, reorient_part = table.split("## DexReorient", 1)
    assert "No entries yet for the reorient task" in reorient_part
    current = dexbench.get_task("rotate").version
    for path in sorted((root / "entries").glob("*.json")):
        version = load_result(path)["task"]["env_version"]
        row = next(line for line in rotate_part.splitlines() if f"`{path.name}`" in line)
        assert (f"env v{version}, superseded by v{current}" in row) == (version != current), row


def test_a_past_env_version_validates_but_is_never_ranked(tmp_path, per_object, monkeypatch):
    from dexbench.eval.leaderboard import is_ranked, superseded

    monkeypatch.setattr("dexbench.eval.protocol.Track.admits", lambda *a: True)
    # only the version decides
    monkeypatch.setattr("dexbench.eval.leaderboard.ranked_splits", lambda track: ("custom",))
    doc = json.loads(_write(tmp_path, per_object, "zero").read_text())
    assert superseded(doc) is None and is_ranked(doc)
    old = copy.deepcopy(doc)
    old["task"]["env_version"] = 1
    for i, entry in enumerate(old["results"]):
        entry["env_id"] = old["task"]["env_ids"][i] = entry["env_id"].rsplit("-v", 1)[0] + "-v1"
    assert validate_result(old) and superseded(old) == "env v1, superseded by v2" and not is_ranked(old)
    for entry in old["results"]:  # v0 is makeable too: its results validate, superseded
        entry["env_id"] = old["task"]["env_ids"][old["results"].index(entry)] = entry["env_id"][:-1] + "0"
    old["task"]["env_version"] = 0
    assert validate_result(old) and superseded(old) == "env v0, superseded by v2" and not is_ranked(old)
    old["task"]["env_version"] = 7
    with pytest.raises(ResultValidationError, match="v7 does not exist"):
        validate_result(old)


def test_the_probability_of_improvement_pairs_objects_by_name():
    """A valid result may list its objects in any order: the table pairs the same objects either way."""
    from dexbench.eval.tables import improvement_table

    entries = Path(__file__).resolve().parents[1] / "leaderboard" / "entries"
    docs = [
        load_result(entries / f"{name}--lite-v1-test.json")
        for name in ("vanilla-multi-task-ddpg-her", "geometry-aware-multi-task-clean-ddpg-her")
    ]
    rows = [{"method": d["method"], "splits": {"test": d}} for d in docs]
    shuffled = copy.deepcopy(docs[1])
    shuffled["results"] = shuffled["results"][::-1]
    turned = [rows[0], {"method": shuffled["method"], "splits": {"test": shuffled}}]
    assert improvement_table(rows) == improvement_table(turned) != ""


def test_declared_training_on_the_held_out_objects_is_never_ranked_on_them():
    from dexbench.eval.leaderboard import declared_training_issues, is_ranked

    entries = Path(__file__).resolve().parents[1] / "leaderboard" / "entries"
    doc = load_result(entries / "random--test.json")
    assert is_ranked(doc)
    for declared in ("test", "all", ["cube", "dice"]):
        doc["method"]["training_objects"] = declared
        assert not is_ranked(doc), declared
        assert any("evaluated on as held-out" in reason for reason in declared_training_issues(doc)), declared
    doc["method"]["training_objects"] = "train"
    assert is_ranked(doc)
