"""Evaluations that never end and interrupted ones: every unit ends with a result or a one-line message."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from hostile_helpers import BASE, REPO, _cli, needs_meshes

from dexbench.env_settings import EnvSettings
from dexbench.eval import EvalSettings, PolicyError, evaluate
from dexbench.eval.validation import load_result


# ------------------------------------------------------------------ evaluations that never end
@needs_meshes
@pytest.mark.parametrize(
    "policy, jobs, words",
    [
        ("exits0", "1", "exited with status 0"),
        ("killed", "2", "SIGKILL"),
        ("segfault", "1", "SIGSEGV"),
    ],
)
def test_lost_workers_fail_the_unit_with_a_message(tmp_path, policy, jobs, words):
    out = tmp_path / "r.json"
    code, text = _cli(
        [
            *BASE,
            "--objects",
            "cube",
            "dice",
            "--policy",
            f"hostile_policies:{policy}",
            "--jobs",
            jobs,
            "--out",
            str(out),
        ]
    )
    assert code == 1 and words in text and "twice" in text and "Traceback" not in text, text
    assert not out.exists()


@needs_meshes
def test_a_lost_worker_is_retried_once(tmp_path):
    from hostile_policies import EXITS_ONCE_MARKER

    EXITS_ONCE_MARKER.unlink(missing_ok=True)
    try:
        code, text = _cli([*BASE, "--policy", "hostile_policies:exits_once", "--out", str(tmp_path / "r.json")])
    finally:
        EXITS_ONCE_MARKER.unlink(missing_ok=True)
    assert code == 0, text
    assert load_result(tmp_path / "r.json")["results"][0]["runs"][0]["episodes"] == 1


@needs_meshes
@pytest.mark.parametrize("policy, jobs", [("sleeps", "1"), ("spins", "2")])
def test_hung_policies_hit_the_step_time_limit(tmp_path, policy, jobs):
    start = time.monotonic()
    code, text = _cli(
        [
            *BASE,
            "--objects",
            "cube",
            "dice",
            "--policy",
            f"hostile_policies:{policy}",
            "--jobs",
            jobs,
            "--step-timeout",
            "1",
            "--out",
            str(tmp_path / "r.json"),
        ]
    )
    assert code == 1 and "longer than 1 s" in text and "--step-timeout" in text, text
    assert time.monotonic() - start < 120 and not (tmp_path / "r.json").exists()


@needs_meshes
def test_base_exception_in_a_policy_is_a_policy_error(tmp_path):
    code, text = _cli(
        [
            *BASE,
            "--policy",
            "hostile_policies:base_exception",
            "--jobs",
            "2",
            "--objects",
            "cube",
            "dice",
            "--out",
            str(tmp_path / "r.json"),
        ]
    )
    assert code == 1 and "Escape(out of here)" in text and "Traceback" not in text, text


@needs_meshes
def test_in_process_step_limit():
    class Hangs:
        def reset(self):
            pass

        def act(self, obs):
            time.sleep(3600)

    start = time.monotonic()
    with pytest.raises(PolicyError, match="longer than 0.5 s"):
        evaluate(
            Hangs(),
            "cube",
            EvalSettings(episodes=1, max_steps=2, env=EnvSettings(collision="convex_hull")),
            step_timeout=0.5,
        )
    assert time.monotonic() - start < 60
    with pytest.raises(ValueError, match="step_timeout"):
        evaluate("zero", "cube", step_timeout=-1)


@needs_meshes
def test_progress_holds_finished_units_only_after_a_lost_worker(tmp_path):
    out = tmp_path / "r.json"
    code, text = _cli(
        [
            *BASE,
            "--objects",
            "cube",
            "dice",
            "--policy",
            "hostile_policies:exits_on_dice",
            "--policy",
            "hostile_policies:exits_on_dice",
            "--out",
            str(out),
        ]
    )
    assert code == 1 and "twice" in text and "run 1" in text and "'dice'" in text, text
    progress = json.loads((tmp_path / ".r.json.progress.json").read_text())
    assert set(progress["units"]) == {"0/cube", "1/cube", "0/dice"}  # what finished, and nothing else


# ---------------------------------------------------------------------------------------- signals
FAKE_TRIMESH = """
import os, signal, time
try:  # what trimesh does around its optional imports
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.5)
except BaseException:
    pass
"""


@pytest.mark.parametrize(
    "command", [["assets", "list", "--objects", "cube"], [*BASE, "--policy", "zero", "--out", "r.json"]]
)
def test_ctrl_c_swallowed_by_a_library_import_still_exits_130(tmp_path, command):
    (tmp_path / "trimesh").mkdir()
    (tmp_path / "trimesh" / "__init__.py").write_text(FAKE_TRIMESH)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-m", "dexbench.cli", *command],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=tmp_path,
    )
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "r.json").exists()


#: A Ctrl-C while the interpreter still imports the package can be swallowed by importlib's module-lock callback
#: ("Exception ignored in ... _get_module_lock"), and the run then finishes with exit 0: a known gap, until the
#: console script installs its SIGINT handler before anything of dexbench is imported.
IMPORT_WINDOW = pytest.mark.xfail(reason="Ctrl-C swallowed by importlib during the package import", strict=False)


@needs_meshes
@pytest.mark.parametrize("delay", [pytest.param(0.3, marks=IMPORT_WINDOW), 1.0, 2.0, 3.5])
def test_ctrl_c_early_in_eval_exits_130(tmp_path, delay):
    """Ctrl-C at any moment stops the run with no result; once dexbench has loaded, with exit 130 and one line.

    A Ctrl-C that lands while the interpreter is still importing the package (its first second or so, longer on a
    loaded machine) interrupts that import: the process then ends with the interrupted import's traceback.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    argv = [
        sys.executable,
        "-m",
        "dexbench.cli",
        *BASE,
        "--episodes",
        "400",
        "--policy",
        "random",
        "--out",
        str(tmp_path / "r.json"),
    ]  # fmt: skip  (400 episodes: still running at the last delay)
    proc = subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode != 0, err  # never 0: the run stops
    assert not (tmp_path / "r.json").exists()
    during_import = "KeyboardInterrupt" in err or "ImportError" in err
    assert proc.returncode in (130, -signal.SIGINT) or during_import, err
    assert during_import or proc.returncode == -signal.SIGINT or "Traceback" not in err
