"""Output paths that would destroy things, and concurrent writers: nothing of the user's is lost."""

import json
import os
import threading
from pathlib import Path

import pytest
from hostile_helpers import BASE, _board, _run, needs_meshes, synthetic

import dexbench
from dexbench.eval.leaderboard import LeaderboardError, submit
from dexbench.eval.validation import validate_result


# ------------------------------------------------------------------ output paths that destroy things
@needs_meshes
@pytest.mark.parametrize("kind", ["fifo", "link_to_dev_null", "dev_null", "link_to_file"])
def test_eval_out_refuses_special_files_and_links(tmp_path, kind, capsys, no_work):
    out = tmp_path / "r.json"
    if kind == "fifo":
        os.mkfifo(out)
    elif kind == "link_to_dev_null":
        out.symlink_to("/dev/null")
    elif kind == "dev_null":
        out = Path("/dev/null")
    else:
        (tmp_path / "real.json").write_text("keep")
        out.symlink_to(tmp_path / "real.json")
    code, _, err = _run([*BASE, "--policy", "zero", "--out", str(out)], capsys)
    assert code == 2 and "--out" in err and "Traceback" not in err and err.count("\n") == 1
    assert kind != "dev_null" or Path("/dev/null").is_char_device()
    assert kind != "link_to_file" or (tmp_path / "real.json").read_text() == "keep"


@needs_meshes
def test_eval_out_refuses_its_own_inputs(tmp_path, monkeypatch, capsys, no_work):
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.zip").write_bytes(b"trained weights")
    code, _, err = _run(
        [*BASE, "--policy", f"sb3:PPO:{run / 'model.zip'}", "--trust-policy-code", "--out", str(run / "model.zip")],
        capsys,
    )
    assert code == 2 and "input of this command" in err and (run / "model.zip").read_bytes() == b"trained weights"
    (tmp_path / "mypolicy.py").write_text("from hostile_policies import zero as make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    code, _, err = _run([*BASE, "--policy", "mypolicy:make", "--out", str(tmp_path / "mypolicy.py")], capsys)
    assert code == 2 and "input of this command" in err and "make" in (tmp_path / "mypolicy.py").read_text()


@pytest.mark.parametrize(
    "target", ["entries/wave--custom.json", "entries/new.json", "schema.json", "reported/table.md"]
)
def test_leaderboard_build_never_writes_into_its_own_data(tmp_path, target, capsys):
    root = _board(tmp_path)
    before = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    code, _, err = _run(["leaderboard", "build", "--root", str(root), "--out", str(root / target)], capsys)
    assert code == 2 and "leaderboard" in err and "Traceback" not in err
    assert {p: p.read_bytes() for p in root.rglob("*") if p.is_file()} == before


def test_dash_writes_to_stdout(tmp_path, capsys):
    root = _board(tmp_path)
    code, out, _ = _run(["leaderboard", "build", "--root", str(root), "--out", "-"], capsys)
    assert code == 0 and "| wave |" in out and not (Path.cwd() / "-").exists()
    code, out, _ = _run(["leaderboard", "schema", "--out", "-"], capsys)
    assert code == 0 and json.loads(out)["properties"]["schema_version"] == {"const": 4}
    code, _, err = _run(["leaderboard", "schema", "--out", str(root / "schema.json")], capsys)
    assert code == 0, err  # the one leaderboard file a command is meant to write


def test_no_command_writes_inside_the_installed_package(capsys):

    own = Path(dexbench.__file__).parent / "eval" / "result_schema.json"
    before = own.read_bytes()
    code, _, err = _run(["leaderboard", "schema", "--out", str(own)], capsys)
    assert code == 2 and "inside the installed dexbench package" in err and own.read_bytes() == before


@needs_meshes
def test_eval_out_dash_prints_the_result(capsys):
    code, out, err = _run([*BASE, "--policy", "zero", "--out", "-"], capsys)
    assert code == 0, err
    assert validate_result(json.loads(out))["results"][0]["object"] == "cube" and not Path("-").exists()


def test_a_second_writer_of_one_result_fails_and_says_which(tmp_path, capsys):
    from dexbench.eval.outputs import path_lock

    out = tmp_path / "r.json"
    with path_lock(out):  # another eval holds this --out
        code, _, err = _run([*BASE, "--policy", "zero", "--out", str(out)], capsys)
    assert code == 2 and "another dexbench eval is writing it" in err and not out.exists()


def test_concurrent_submits_of_one_entry_keep_one_and_refuse_the_other(tmp_path):

    entries = tmp_path / "entries"
    entries.mkdir()
    path = tmp_path / "a.json"
    path.write_text(json.dumps(synthetic()))
    outcomes = []

    def submit_once():
        try:
            outcomes.append(submit(path, entries).name)
        except LeaderboardError as err:
            outcomes.append(str(err))

    threads = [threading.Thread(target=submit_once) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(list(entries.glob("*.json"))) == 1
    assert sum("exists" in o for o in outcomes) == 1, outcomes
