"""Hostile input to ``dexbench eval`` and friends: checked before any work, one-line errors, no tracebacks."""

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dexbench.cli import main

pytestmark = pytest.mark.needs_meshes
BASE = ["eval", "--objects", "cube", "--collision", "convex_hull", "--episodes", "1", "--max-steps", "3", "--quiet"]
TESTS = Path(__file__).resolve().parent


def _run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if an evaluation unit starts: bad arguments must be refused before any work."""

    def refuse(*args, **kwargs):
        raise AssertionError("an evaluation unit ran before the arguments were checked")

    monkeypatch.setattr("dexbench.eval.harness.evaluate_unit", refuse)
    monkeypatch.setattr("dexbench.eval.harness._run_units", refuse)  # the workers' units start here


@pytest.mark.parametrize(
    "extra",
    [
        ["--policy", "zero", "--jobs", "0"],
        ["--policy", "zero", "--jobs", "-3"],
        ["--policy", "zero", "--jobs", "two"],
        ["--policy", "zero", "--seeds", "-1"],
        ["--policy", "zero", "--episodes", "0"],
        ["--policy", "zero", "--training-env-steps", "-5"],
        ["--policy", "zero", "--training-env-steps", "1e3"],
    ],
)
def test_usage_errors_exit_2_before_work(tmp_path, extra, capsys, no_work):
    with pytest.raises(SystemExit) as exit_info:
        main([*BASE, *extra, "--out", str(tmp_path / "r.json")])
    assert exit_info.value.code == 2
    assert "Traceback" not in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--policy", "zero", "--hyperparameters", "{not json"], "--hyperparameters"),
        (["--policy", "zero", "--hyperparameters", "[1, 2]"], "JSON object"),
        (["--policy", "zero", "--hyperparameters", "[" * 50_000 + "]" * 50_000], "--hyperparameters"),
        (["--policy", "zero", "--hyperparameters", '{"a": NaN}'], "--hyperparameters"),
        (["--policy", "zero", "--hyperparameters", '{"lr": 1, "lr": 2}'], "duplicate key"),
        (["--policy", "zero", "--training-objects", "cube,nope_object"], "nope_object"),
        (["--policy", "zero", "--training-objects", "cube,cube"], "--training-objects"),
        (["--policy", "zero", "--method-name", "zero\n"], "--method-name"),
        (["--policy", "zero", "--method-name", "a | forged | row"], "--method-name"),
        (["--policy", "zero", "--algorithm", "<script>alert(1)</script>"], "--algorithm"),
        (["--policy", "zero", "--compute-notes", "two\nlines"], "--compute-notes"),
        (["--policy", "zero", "--objects", "mug", "mug"], "more than once"),
        (["--policy", "sb3:NOPE:x.zip"], "ALGO"),
        (["--policy", "missing/model.zip"], "not found"),
        (["--policy", "no_such_module:make"], "cannot import"),
        (["--policy", "greedy"], "unknown policy"),
        (["--policy", "zero", "--num-points", "64"], "--num-points"),
    ],
)
def test_bad_arguments_are_one_line_errors_before_work(tmp_path, extra, words, capsys, no_work):
    code, out, err = _run([*BASE, *extra, "--out", str(tmp_path / "r.json")], capsys)
    assert code == 2, err
    assert words in err and "Traceback" not in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


def test_bad_out_paths(tmp_path, capsys, no_work):
    (tmp_path / "file").write_text("keep")
    for out in (tmp_path, tmp_path / "file" / "r.json", tmp_path / "missing" / "r.json"):
        code, _, err = _run([*BASE, "--policy", "zero", "--out", str(out)], capsys)
        assert code == 2 and "--out" in err and "Traceback" not in err
    assert (tmp_path / "file").read_text() == "keep"


@pytest.mark.parametrize(
    "spec, words",
    [
        ("os:getcwd", "factory"),
        ("scripted_policy:make_string", "not a policy"),
        ("scripted_policy:make_raises", "factory broke"),
        ("scripted_policy:make_exit", "SystemExit"),
        ("scripted_policy:make_nan", "non-finite"),
        ("scripted_policy:make_wrong_shape", "shape"),
        ("json:JSONDecodeError", "not a policy"),
    ],
)
def test_misbehaving_policies(tmp_path, spec, words, capsys):
    code, _, err = _run([*BASE, "--policy", spec, "--out", str(tmp_path / "r.json")], capsys)
    assert code != 0 and words in err and "Traceback" not in err and err.count("\n") == 1, err
    assert not (tmp_path / "r.json").exists()


def test_policy_exiting_in_a_worker_is_an_error(tmp_path):
    """SystemExit(0) raised by a policy in a worker: non-zero exit, a clear message, no file."""
    out = tmp_path / "r.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "dexbench.cli",
            *BASE[:-1],
            "--objects",
            "cube",
            "dice",
            "--policy",
            "zero",
            "--policy",
            "scripted_policy:make_exit",
            "--jobs",
            "2",
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": f"{TESTS.parent}{os.pathsep}{TESTS}"},
    )
    assert proc.returncode != 0 and "SystemExit" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


def test_train_without_extra_is_one_line(monkeypatch, capsys):
    from importlib.metadata import EntryPoint

    missing = EntryPoint("train", "dexbench_no_such_plugin.cli:register", "dexbench.commands")
    monkeypatch.setattr("importlib.metadata.entry_points", lambda **kw: [missing])
    for argv in (["train", "oracle", "--object", "cube"], ["train", "--help"], ["train"]):
        code, _, err = _run(argv, capsys)
        assert code == 2 and err == 'dexbench train needs the training extra: pip install "dexbench[train]"\n', argv


def test_version(capsys):
    from dexbench._version import __version__

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.strip() == f"dexbench {__version__}"


def test_interrupted_eval_resumes_to_the_same_result(tmp_path, monkeypatch, capsys):
    from dexbench.eval.progress import Progress
    from dexbench.eval.results import comparable

    argv = [*BASE[:2], "cube", "mug", "dice", *BASE[3:], "--policy", "random", "--policy", "random"]
    full = tmp_path / "full.json"
    assert main([*argv, "--out", str(full)]) == 0
    real, calls = Progress.add, []

    def dies_on_fourth(self, name, unit):  # Ctrl-C as the fourth unit comes back from its worker
        calls.append(name)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(self, name, unit)

    out = tmp_path / "resumed.json"
    monkeypatch.setattr(Progress, "add", dies_on_fourth)
    assert main([*argv, "--out", str(out)]) == 130
    progress = tmp_path / ".resumed.json.progress.json"
    assert not out.exists() and len(json.loads(progress.read_text())["units"]) == 3
    monkeypatch.setattr(Progress, "add", lambda self, n, u: calls.append(n) or real(self, n, u))
    assert main([*argv, "--out", str(out)]) == 0
    assert len(calls) == 4 + 3  # only the three missing units ran again
    assert "resuming" in capsys.readouterr().err and not progress.exists()
    a, b = json.loads(full.read_text()), json.loads(out.read_text())
    for doc in (a, b):
        doc["evaluation"]["command"] = doc["evaluation"]["command"].replace(str(out), str(full))
    assert comparable(a) == comparable(b)


def _descendants(pid):
    kids, todo = set(), [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            children = (task / "children").read_text().split() if (task / "children").exists() else []
            todo += [int(c) for c in children]
            kids |= {int(c) for c in children}
    return kids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_terminated_parallel_eval_leaves_no_orphans(tmp_path, sig):
    """After SIGTERM (or kill -9) of ``eval --jobs 2``, workers and the forkserver exit and release the pipe."""
    argv = [
        sys.executable,
        "-m",
        "dexbench.cli",
        "eval",
        "--policy",
        "random",
        "--objects",
        "cube",
        "mug",
        "dice",
        "--collision",
        "convex_hull",
        "--episodes",
        "20",
        "--jobs",
        "2",
        "--out",
        str(tmp_path / "r.json"),
    ]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=os.environ.copy())
    deadline = time.monotonic() + 120
    while len(_descendants(proc.pid)) < 3 and time.monotonic() < deadline:  # forkserver + 2 workers
        time.sleep(0.2)
    kids = _descendants(proc.pid)
    assert len(kids) >= 3, "the pool did not start"
    time.sleep(1.0)
    proc.send_signal(sig)
    proc.wait(timeout=30)
    # EOF on the pipe: every process holding its write end (workers, forkserver) has exited.
    end = time.monotonic() + 15
    while time.monotonic() < end:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready and not proc.stdout.read1(65536):
            break
    else:
        alive = [k for k in kids if Path(f"/proc/{k}").exists()]
        pytest.fail(f"the output pipe is still held after {sig!r}: {alive}")
    time.sleep(0.5)
    alive = [k for k in kids if Path(f"/proc/{k}").exists() and "zombie" not in Path(f"/proc/{k}/status").read_text()]
    assert not alive
