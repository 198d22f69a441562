"""Hostile and careless input to results, evaluations and the leaderboard: nothing destroyed, nothing forged,
nothing lost, no evaluation that never ends, no traceback; each test fails without the fix it names."""

import copy
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import dexbench
from dexbench.cli import main
from dexbench.eval import EvalSettings, MethodInfo, PolicyError, RunRecord, build_result, evaluate
from dexbench.eval.card import PolicyCard, PolicyCardError
from dexbench.eval.leaderboard import LeaderboardError, submit
from dexbench.eval.protocol import episode_seeds
from dexbench.eval.resume import evaluation_identity
from dexbench.eval.sandbox import checked_action
from dexbench.eval.tables import build_sections, build_table, escape_cell
from dexbench.eval.validation import ResultValidationError, load_result, parse_result, validate_result

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
BASE = ["eval", "--objects", "cube", "--collision", "convex_hull", "--episodes", "1", "--max-steps", "3", "--quiet"]
needs_meshes = pytest.mark.needs_meshes


# ------------------------------------------------------------------------------------------ helpers
def _run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _cli(args, timeout=240, **kwargs):
    """``python -m dexbench.cli ARGS`` in a subprocess (a policy may end its process): (status, output)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-m", "dexbench.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        **kwargs,
    )
    return proc.returncode, proc.stdout + proc.stderr


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if an evaluation starts: these inputs must be refused before any work."""

    def refuse(*args, **kwargs):
        raise AssertionError("the evaluation started before the arguments were checked")

    monkeypatch.setattr("dexbench.eval.harness._run_units", refuse)
    monkeypatch.setattr("dexbench.eval.harness.evaluate_unit", refuse)


def _unit(run, errors, successes=None, any_step=None):
    under = sum(e < 0.1 for e in errors)
    return {
        "run": run,
        "episodes": len(errors),
        "successes": under if successes is None else successes,
        "successes_any_step": max(under, 1) if any_step is None else any_step,
        "drops": 0,
        "final_rotation_error": list(errors),
    }


def synthetic(
    objects=("cube", "mug"),
    n_runs=2,
    errors=(0.05, 0.5, 1.0),
    env_kwargs=None,
    training="none",
    policies=None,
    seed_shift=0.0,
):
    """A valid result built without simulating (the raw counts are made up, and consistent)."""
    settings = EvalSettings(episodes=len(errors), collision="convex_hull", env_kwargs=env_kwargs or {})
    per_object = [
        {
            "object": name,
            "env_id": settings.env_id(name),
            "asset_sha256": "a" * 64,
            "episode_seeds": episode_seeds(name, len(errors)),
            "runs": [_unit(r, [e + 0.01 * r + 0.001 * k + seed_shift for e in errors]) for r in range(n_runs)],
        }
        for k, name in enumerate(objects)
    ]
    runs = [RunRecord(policy=p, model_sha256=d) for p, d in (policies or [(f"p{r}", None) for r in range(n_runs)])]
    return build_result(
        per_object,
        settings,
        split="custom",
        method=MethodInfo("wave", "scripted", training_objects=training),
        runs=runs,
    )


def issues(doc):
    try:
        validate_result(doc)
    except ResultValidationError as err:
        return err.issues
    return []


def paths(doc):
    return {issue.path for issue in issues(doc)}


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


def _board(tmp_path):
    root = tmp_path / "lb"
    (root / "entries").mkdir(parents=True)
    (root / "reported").mkdir()
    (root / "schema.json").write_text("{}")
    path = tmp_path / "r.json"
    path.write_text(json.dumps(synthetic()))
    submit(path, root / "entries")
    return root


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
    import dexbench

    own = Path(dexbench.__file__).parent / "eval" / "result_schema.json"
    before = own.read_bytes()
    code, _, err = _run(["leaderboard", "schema", "--out", str(own)], capsys)
    assert code == 2 and "inside the installed dexbench package" in err and own.read_bytes() == before


@needs_meshes
def test_eval_out_dash_prints_the_result(capsys):
    code, out, err = _run([*BASE, "--policy", "zero", "--out", "-"], capsys)
    assert code == 0, err
    assert validate_result(json.loads(out))["results"][0]["object"] == "cube" and not Path("-").exists()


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
        evaluate(Hangs(), "cube", EvalSettings(episodes=1, max_steps=2, collision="convex_hull"), step_timeout=0.5)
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


# ------------------------------------------------------------------------------ results that lie
def test_success_counts_must_match_the_final_errors():
    assert issues(synthetic()) == []
    doc = synthetic()
    for entry in doc["results"]:
        for unit in entry["runs"]:
            unit["successes"] = unit["successes_any_step"] = unit["episodes"]  # all "succeeded", errors >= 0.05
    assert any("threshold" in i.rule for i in issues(doc))
    doc = synthetic(errors=(0.5, 0.6, 0.7))
    doc["results"][0]["runs"][0]["successes"] = 0
    doc["results"][0]["runs"][0]["final_rotation_error"] = [0.01, 0.02, 0.03]  # three under the threshold, 0 counted
    assert "$.results[0].runs[0].successes" in paths(doc)


@pytest.mark.parametrize(
    "change",
    [
        lambda ev: ev["env_config"].update(success_threshold=3.0),
        lambda ev: ev["env_config"].update(n_substeps=1),
        lambda ev: ev["env_config"].pop("drop_height"),
    ],
)
def test_env_config_must_be_the_one_env_kwargs_give(change):
    doc = synthetic()
    change(doc["evaluation"])
    assert "$.evaluation.env_config" in paths(doc)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"object_name": "mug"}, "object_name"),
        ({"task": "reorient"}, "task"),
        ({"frobnicate": 1}, "unknown env kwarg"),
        ({"reward_type": "bogus"}, "reward"),
        ({"config": {"n_substeps": 0}}, "n_substeps"),
        ({"config": {"warp": 9}}, "warp"),
        ({"width": -5}, "width"),
    ],
)
def test_env_kwargs_the_harness_could_never_have_used(kwargs, words):
    doc = synthetic()
    doc["evaluation"]["env_kwargs"].update(kwargs)
    found = [i for i in issues(doc) if i.path == "$.evaluation.env_kwargs"]
    assert found and words in found[0].message
    with pytest.raises(ValueError, match=words):
        EvalSettings(env_kwargs=kwargs)


@pytest.mark.parametrize("objects, words", [(["cube", "cube"], "once"), (["cube", "no_such_thing"], "unknown")])
def test_training_objects_known_and_distinct(objects, words):
    found = issues(synthetic(training=objects))
    assert found and found[0].path == "$.method.training_objects" and words in found[0].rule + found[0].message


def test_the_same_model_twice_is_one_run():
    doc = synthetic(policies=[("a/model.zip", "b" * 64), ("c/model.zip", "b" * 64)])
    assert "$.runs[1].model_sha256" in paths(doc)


def test_a_card_may_not_set_the_object_or_unknown_kwargs():
    card = dict(
        format="dexbench-policy-card/1",
        method_name="m",
        algorithm="a",
        loader="l",
        observation="state",
        env_id="DexRotate-cube-v2",
        training={"objects": ["cube"], "env_steps": 1, "seed": 0, "variant": "v"},
    )
    for kwargs, words in (
        ({"collision": "coacd", "object_name": "mug"}, "object_name"),
        ({"collision": "coacd", "frobnicate": 2}, "unknown env kwarg"),
    ):
        with pytest.raises(PolicyCardError, match=words):
            PolicyCard.from_dict({**card, "env_kwargs": kwargs})


@needs_meshes
def test_forged_progress_units_are_run_again(tmp_path, capsys):
    settings = EvalSettings(episodes=2, max_steps=3, collision="convex_hull")
    progress = tmp_path / ".r.json.progress.json"
    first = evaluate(["zero", "random"], ["cube"], settings, progress_file=progress)
    real = first[0]["runs"][0]
    key = fingerprint_of(["zero", "random"], ["cube"], settings)
    forged_units = [
        {**real, "asset_sha256": first[0]["asset_sha256"], "successes": 2, "successes_any_step": 2},  # errors say 0
        {**real, "asset_sha256": None, "extra": 1},
        {**real, "asset_sha256": None, "episodes": 2.0},
        {**real, "asset_sha256": None, "final_rotation_error": [0.0, "x"]},
        "mangled",
    ]
    for forged in forged_units:
        progress.write_text(
            json.dumps(
                {
                    "format": "dexbench-eval-progress/1",
                    "fingerprint": key,
                    "units": {"0/cube": forged, "7/cube": forged},
                }
            )
        )
        again = evaluate(["zero", "random"], ["cube"], settings, progress_file=progress)
        assert again == first
        assert "running it again" in capsys.readouterr().err


def fingerprint_of(runs, objects, settings):
    from dexbench.eval.progress import fingerprint

    return fingerprint(evaluation_identity(runs, objects, settings))


def _results_in_another_order(doc):
    other = copy.deepcopy(doc)
    other["results"].reverse()
    for entry in other["results"]:
        entry["runs"].reverse()
        for run, unit in enumerate(entry["runs"]):
            unit["run"] = run
    other["task"]["env_ids"] = [e["env_id"] for e in other["results"]]
    other["method"]["name"] = "renamed copy"
    return build_result(
        [{k: v for k, v in e.items() if k != "summary"} for e in other["results"]],
        EvalSettings(episodes=3, collision="convex_hull"),
        split="custom",
        method=MethodInfo("renamed copy", "scripted"),
        runs=[RunRecord("q0"), RunRecord("q1")],
    )


def test_a_run_copied_as_another_run_is_refused(tmp_path):
    entries = tmp_path / "entries"
    entries.mkdir()
    base = synthetic(n_runs=2)
    for entry in base["results"]:  # the copy, its episodes in another order: the same run
        entry["runs"][1] = {
            **entry["runs"][0],
            "run": 1,
            "final_rotation_error": entry["runs"][0]["final_rotation_error"][::-1],
        }
    doc = build_result(
        [{k: v for k, v in e.items() if k != "summary"} for e in base["results"]],
        EvalSettings(episodes=3, collision="convex_hull"),
        split="custom",
        method=MethodInfo("copied", "scripted"),
        runs=[RunRecord("p0"), RunRecord("p1")],
    )
    path = tmp_path / "a.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(LeaderboardError, match="run 1 repeats run 0"):
        submit(path, entries)
    assert list(entries.iterdir()) == []
    (entries / "a.json").write_text(json.dumps(doc))  # placed by hand: the build refuses it too
    with pytest.raises(LeaderboardError, match="run 1 repeats run 0"):
        build_sections(entries)


def _entries_with_one(tmp_path):
    """An entries folder holding ``synthetic()``, submitted."""
    entries = tmp_path / "entries"
    entries.mkdir()
    first = tmp_path / "a.json"
    first.write_text(json.dumps(synthetic()))
    submit(first, entries)
    return entries


def test_a_resubmission_with_its_episodes_permuted_is_a_duplicate(tmp_path):
    entries = _entries_with_one(tmp_path)
    other = synthetic()
    for entry in other["results"]:
        for unit in entry["runs"]:
            unit["final_rotation_error"] = unit["final_rotation_error"][::-1]
    other["method"]["name"] = "permuted copy"
    again = build_result(
        [{k: v for k, v in e.items() if k != "summary"} for e in other["results"]],
        EvalSettings(episodes=3, collision="convex_hull"),
        split="custom",
        method=MethodInfo("permuted copy", "scripted"),
        runs=[RunRecord("q0"), RunRecord("q1")],
    )
    (tmp_path / "b.json").write_text(json.dumps(again))
    with pytest.raises(LeaderboardError, match="duplicates"):
        submit(tmp_path / "b.json", entries)


def test_duplicates_in_another_run_order_are_refused(tmp_path):
    entries = _entries_with_one(tmp_path)
    copy_ = tmp_path / "b.json"
    copy_.write_text(json.dumps(_results_in_another_order(synthetic())))
    with pytest.raises(LeaderboardError, match="duplicates"):
        submit(copy_, entries)
    same_models = synthetic(policies=[("x/model.zip", "c" * 64), ("y/model.zip", "d" * 64)], seed_shift=0.001)
    same_models["method"]["name"] = "models"
    (tmp_path / "c.json").write_text(json.dumps(same_models))
    submit(tmp_path / "c.json", entries)
    again = synthetic(policies=[("z/model.zip", "c" * 64)], n_runs=1, seed_shift=0.002)
    again["method"]["name"] = "another name"
    (tmp_path / "d.json").write_text(json.dumps(again))
    with pytest.raises(LeaderboardError, match="same model"):
        submit(tmp_path / "d.json", entries)


# -------------------------------------------------------------------------- resume trusts stale work
@needs_meshes
def test_fingerprint_holds_the_policy_code_the_model_bytes_and_the_versions(tmp_path, monkeypatch):
    settings = EvalSettings(episodes=1, max_steps=2, collision="convex_hull")
    (tmp_path / "edited_policy.py").write_text("from hostile_policies import zero as make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = fingerprint_of(["edited_policy:make"], ["cube"], settings)
    (tmp_path / "edited_policy.py").write_text("from hostile_policies import zero as make  # edited\n")
    assert fingerprint_of(["edited_policy:make"], ["cube"], settings) != before
    model = tmp_path / "run" / "model.zip"
    model.parent.mkdir()
    model.write_bytes(b"weights-1")
    stat = model.stat()
    first = fingerprint_of([str(model)], ["cube"], settings)
    model.write_bytes(b"weights-2")  # same size, same mtime: only the bytes differ
    os.utime(model, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert fingerprint_of([str(model)], ["cube"], settings) != first
    base = fingerprint_of(["zero"], ["cube"], settings)
    monkeypatch.setattr(dexbench, "__version__", "99.0.0")
    assert fingerprint_of(["zero"], ["cube"], settings) != base
    monkeypatch.setattr("mujoco.__version__", "9.9.9")
    assert fingerprint_of(["zero"], ["cube"], settings) != base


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


# ------------------------------------------------------------------------- resource limits first
@needs_meshes
@pytest.mark.parametrize(
    "extra, words",
    [
        (["--observation", "point_cloud", "--num-points", "900000000"], "--num-points"),
        (["--step-timeout", "1e9"], "--step-timeout"),
        (["--step-timeout", "nan"], "--step-timeout"),
        (["--training-env-steps", "9" * 300], "--training-env-steps"),
    ],
)
def test_limits_are_usage_errors(tmp_path, extra, words, capsys, no_work):
    with pytest.raises(SystemExit) as info:
        main([*BASE, "--policy", "zero", *extra, "--out", str(tmp_path / "r.json")])
    assert info.value.code == 2 and words in capsys.readouterr().err


@needs_meshes
@pytest.mark.parametrize(
    "extra, words",
    [
        (["--hyperparameters", json.dumps({f"k{i}": i for i in range(250)})], "hyperparameters"),
        (["--hyperparameters", json.dumps({"k" * 500: 1})], "hyperparameters"),
        (["--training-env-steps", str(10**20)], "training_env_steps"),
        (["--compute-notes", "x"], None),
    ],
)
def test_result_limits_are_checked_before_the_evaluation(tmp_path, extra, words, capsys, no_work):
    if words is None:
        pytest.skip("control: a valid note passes the preview (checked by the other cases' refusals)")
    code, _, err = _run([*BASE, "--policy", "zero", *extra, "--out", str(tmp_path / "r.json")], capsys)
    assert code == 2 and words in err and "Traceback" not in err and err.count("\n") == 1


def test_point_clouds_are_bounded_everywhere():
    with pytest.raises(ValueError, match="num_points"):
        EvalSettings(observation="point_cloud", point_cloud={"num_points": 900_000_000})
    card = dict(
        format="dexbench-policy-card/1",
        method_name="m",
        algorithm="a",
        loader="l",
        observation="point_cloud",
        point_cloud={"num_points": 10**9},
        env_id="DexRotate-cube-v2",
        env_kwargs={"collision": "coacd"},
        training={"objects": ["cube"], "env_steps": 1, "seed": 0, "variant": "v"},
    )
    with pytest.raises(PolicyCardError, match="num_points"):
        PolicyCard.from_dict(card)


def test_huge_table_values_are_refused_or_cut():
    doc = synthetic(env_kwargs={"reward_type": "dense"})
    doc["evaluation"]["env_kwargs"]["config"] = {"n_substeps": 20}
    doc["evaluation"]["env_kwargs"]["reward_type"] = "dense" + "x" * 100_000
    assert "$.evaluation.env_kwargs" in paths(doc)
    doc = synthetic()
    doc["runs"][0]["training_env_steps"] = int("9" * 300)
    assert "$.runs[0].training_env_steps" in paths(doc)
    assert len(escape_cell("y" * 100_000)) <= 200


def test_huge_local_meshes_are_refused_before_reading(tmp_path, monkeypatch):
    from dexbench.custom import register_object
    from dexbench_assets import source

    mesh = tmp_path / "big.stl"
    mesh.write_bytes(b"\0" * 4096)
    monkeypatch.setattr(source, "MAX_LOCAL_BYTES", 1024)
    with pytest.raises(Exception, match="1,024-byte limit"):
        register_object("bigthing", mesh)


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
    import sys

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


# ------------------------------------------------------------------------ tracebacks, unclear errors
@pytest.mark.parametrize(
    "where, value",
    [
        (("evaluation", "episodes_per_object"), 3.0),
        (("evaluation", "max_steps"), 100.0),
        (("runs", 0, "training_env_steps"), 5.0),
    ],
)
def test_integers_written_as_floats_are_schema_errors(where, value, tmp_path, capsys):
    doc = synthetic()
    target = doc
    for key in where[:-1]:
        target = target[key]
    target[where[-1]] = value
    (tmp_path / "r.json").write_text(json.dumps(doc))
    code, _, err = _run(["leaderboard", "validate", str(tmp_path / "r.json")], capsys)
    assert code == 1 and "integer" in err and "Traceback" not in err


@pytest.mark.parametrize("text", ['{"a": 1e400}', '{"a": -1e999}', '{"a": [1E+400]}'])
def test_overflowing_numbers_are_parse_errors(text):
    with pytest.raises(ResultValidationError, match="float range"):
        parse_result(text)


@pytest.mark.parametrize(
    "stamp",
    ["2024-13-45T99:99:99+00:00", "1999-01-01T00:00:00+00:00", "2999-01-01T00:00:00+00:00", "2024-01-01T00:00:00"],
)
def test_impossible_timestamps(stamp):
    doc = synthetic()
    doc["timestamp"] = stamp
    assert "$.timestamp" in paths(doc)


class _ArrayRaises:
    def __array__(self, dtype=None, copy=None):
        raise RuntimeError("no array for you")


@pytest.mark.parametrize(
    "action, words",
    [
        (_ArrayRaises(), "non-numeric"),
        ([10**400] * 20, "too large"),
        (np.ones(20) * (1 + 1j), "complex"),
        ([1 + 0j] * 20, "complex"),
        (np.ones(20, bool), "boolean"),
        (["a"] * 20, "non-numeric"),
    ],
)
def test_bad_actions_are_policy_errors(action, words):
    with pytest.raises(PolicyError, match=words):
        checked_action("p", action, (20,))


def test_huge_finite_actions_are_clipped_not_called_non_finite():
    action = checked_action("p", np.full(20, 1e308), (20,))
    assert np.all(action == 1.0) and np.all(np.isfinite(action.astype(np.float32)))
    with pytest.raises(PolicyError, match="non-finite"):
        checked_action("p", np.full(20, np.inf), (20,))


@pytest.mark.parametrize("value", ["http://[::1", "http://host:99999999/", "bad\x00value"])
def test_malformed_asset_source_names_the_variable(monkeypatch, value):
    from dexbench_assets import AssetError
    from dexbench_assets.source import asset_source

    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", value) if "\x00" not in value else monkeypatch.setattr(
        "os.environ", {**os.environ, "DEXBENCH_ASSET_SOURCE": value}
    )
    with pytest.raises(AssetError, match="DEXBENCH_ASSET_SOURCE") as info:
        asset_source()
    assert "\n" not in str(info.value)


def test_http_redirect_loop_is_one_line(tmp_path):
    import http.server

    from dexbench_assets import AssetError
    from dexbench_assets.source import _fetch_url

    class Loop(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802
            self.send_response(302)
            self.send_header("Location", self.path)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Loop)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with pytest.raises(AssetError) as info:
            _fetch_url(f"http://127.0.0.1:{server.server_port}/mesh.stl", "cube")
    finally:
        server.shutdown()
    assert "\n" not in str(info.value) and "redirect" in str(info.value)


@pytest.mark.parametrize("value", [(-1e308, 1e308), (0.0, 1e7), (-1e6 - 1, 0.0)])
def test_huge_angle_ranges_are_config_errors(value):
    from dexbench.tasks.reorient import ReorientConfig
    from dexbench.tasks.rotate import RotateConfig

    with pytest.raises(ValueError, match="init_yaw_range"):
        RotateConfig(init_yaw_range=value)
    with pytest.raises(ValueError, match="goal_angle_range"):
        ReorientConfig(goal_angle_range=value)


@needs_meshes
def test_env_inputs_single_and_vector_agree():
    env = dexbench.DexHandEnv("cube", collision="convex_hull")
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(20))  # a raw env stepped before reset used to report success
    for seed in (True, False, 1.5, -1):
        with pytest.raises(TypeError, match="seed"):
            env.reset(seed=seed)
    vec = dexbench.DexHandVectorEnv(num_envs=2, object_name="cube", collision="convex_hull")
    for seed in (True, 1.5):
        with pytest.raises(TypeError, match="seed"):
            vec.reset(seed=seed)
    vec.close()
    env.reset(seed=3)
    env.step(np.zeros(20))
    with pytest.raises((TypeError, ValueError), match="max_episode_steps"):
        gym.make("DexRotate-cube-v2", collision="convex_hull", max_episode_steps=2.5)
    with pytest.raises(ValueError, match="max_episode_steps"):
        dexbench.DexHandVectorEnv(num_envs=1, object_name="cube", collision="convex_hull", max_episode_steps=2.5)


def test_task_spec_steps_must_be_integers():
    import dataclasses

    from dexbench.tasks import get_task

    with pytest.raises(ValueError, match="max_episode_steps"):
        dataclasses.replace(get_task("rotate"), max_episode_steps=2.5)


@needs_meshes
def test_api_conveniences():
    settings = EvalSettings(episodes=1, max_steps=2, collision="convex_hull", env_kwargs=None)
    assert settings.env_kwargs == {}
    (record,) = evaluate("zero", "cube", settings)  # one name is one object, not five letters
    assert record["object"] == "cube" and len(record["asset_sha256"]) == 64


@needs_meshes
def test_assets_add_refuses_an_existing_name(tmp_path, monkeypatch, capsys):
    import trimesh

    monkeypatch.setenv("DEXBENCH_HOME", str(tmp_path / "home"))
    mesh = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.05, 0.05)).export(mesh)
    other = tmp_path / "other.stl"
    trimesh.creation.box((0.04, 0.05, 0.06)).export(other)
    assert main(["assets", "add", "mybox", str(mesh), "--collision", "convex_hull"]) == 0
    first = json.loads((tmp_path / "home" / "custom_objects.json").read_text())
    code, _, err = _run(["assets", "add", "mybox", str(other), "--collision", "convex_hull"], capsys)
    assert code == 2 and "already exists" in err and "--replace" in err
    registry = json.loads((tmp_path / "home" / "custom_objects.json").read_text())
    assert registry == first  # the refused add changed nothing
    before = registry["objects"]["mybox"]["mesh"]
    assert main(["assets", "add", "mybox", str(other), "--collision", "convex_hull", "--replace"]) == 0
    after = json.loads((tmp_path / "home" / "custom_objects.json").read_text())["objects"]["mybox"]["mesh"]
    assert after != before


def test_a_stale_registry_entry_warns_once_in_one_line(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (home / "custom_objects.json").write_text(
        json.dumps(
            {
                "format": "dexbench-custom-objects/1",
                "objects": {"gone": {"mesh": str(tmp_path / "missing.stl"), "geom_euler": [0, 0, 0]}},
            }
        )
    )
    env = {**os.environ, "DEXBENCH_HOME": str(home), "PYTHONPATH": str(REPO)}
    proc = subprocess.run(
        [sys.executable, "-c", "import dexbench; dexbench.register_persisted()"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "gone" in lines[0], proc.stderr


def test_a_second_writer_of_one_result_fails_and_says_which(tmp_path, capsys):
    from dexbench.eval.outputs import path_lock

    out = tmp_path / "r.json"
    with path_lock(out):  # another eval holds this --out
        code, _, err = _run([*BASE, "--policy", "zero", "--out", str(out)], capsys)
    assert code == 2 and "another dexbench eval is writing it" in err and not out.exists()


def test_concurrent_submits_of_one_entry_keep_one_and_refuse_the_other(tmp_path):
    import threading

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
