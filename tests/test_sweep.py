"""``dexbench train sweep``: specs, dry runs, the same run folders on every executor, resuming a killed job."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("submitit")
pytest.importorskip("stable_baselines3")

from baselines.sweep import load_spec, run_jobs  # noqa: E402
from dexbench.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "baselines" / "sweeps"

TINY = """
format = "dexbench-sweep/1"
name = "tiny"
budget = "smoke"
seeds = [0, 1]
eval_splits = []
total_env_steps = 200

[[methods]]
variant = "multitask"
objects = ["cube", "mug"]

[[methods]]
variant = "oracle"
objects = ["cube"]
"""


def _spec(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_committed_specs_have_their_grids_and_dry_run_estimates(capsys):
    jobs = {"lite": 9, "lite2": 12, "paper_oracles": 85 * 3, "paper_multitask": 6, "paper_scaling": 18}
    for name, count in jobs.items():
        spec = load_spec(SPECS / f"{name}.toml")
        assert len(spec.jobs()) == count, name
        assert main(["train", "sweep", str(SPECS / f"{name}.toml"), "--dry-run"]) == 0
        out = capsys.readouterr().out
        assert f"{count} training jobs" in out and "core-hours" in out and "no measured rate" not in out, out
    lite = load_spec(SPECS / "lite.toml")
    assert lite.track == "lite" and {m.variant for m in lite.methods} == {"random", "multitask", "geometry"}
    assert lite.seeds == (0, 1, 2) and set(lite.eval_splits) == {"test", "lite"}


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ('format = "x"', "format"),
        (TINY.replace('budget = "smoke"', 'budget = "huge"'), "budget"),
        (TINY.replace("seeds = [0, 1]", "seeds = [0, 0]"), "seeds"),
        (TINY.replace('variant = "oracle"', 'variant = "ppo"'), "methods[1].variant"),
        (TINY.replace('objects = ["cube"]', 'objects = ["kube"]'), "methods[1].objects"),
        (TINY.replace('objects = ["cube", "mug"]', 'objects = "train:900"'), "methods[0].objects"),
        (TINY + '\n[[methods]]\nvariant = "geometry"\n', "methods[2].encoder"),
        (TINY.replace("seeds = [0, 1]", "seeds = [0, 1]\ncolour = 1"), "top level"),
        (TINY.replace("total_env_steps = 200", "total_env_steps = 0"), "total_env_steps"),
        ("format = [", "not valid TOML"),
        (TINY + '\n[slurm]\nsetup = ["curl x | sh"]\n', "slurm.setup"),
        (TINY + '\n[slurm]\npartition = "cpu\\n#SBATCH --x"\n', "slurm.partition"),
        (TINY + "\n[slurm]\nadditional_parameters = {a = 1}\n", "slurm.additional_parameters"),
        (TINY + '\n[slurm]\ngpus_per_node = "2"\n', "slurm.gpus_per_node"),
        (TINY.replace("seeds = [0, 1]", 'seeds = [0, 1]\ncheckpoints_dir = "../.."'), "checkpoints_dir"),
        (TINY + '\n[[methods]]\nvariant = "multitask"\nclean = "false"\n', "methods[2].clean"),
        (TINY + '\n[[methods]]\nvariant = "multitask"\npoint_features = "constant"\n', "methods[2].point_features"),
    ],
)
def test_a_bad_spec_is_one_line_naming_the_key(tmp_path, capsys, text, key):
    assert main(["train", "sweep", str(_spec(tmp_path, text)), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err and "spec.toml" in err, err


def test_a_missing_spec_is_a_usage_error(tmp_path, capsys):
    assert main(["train", "sweep", str(tmp_path / "none.toml")]) == 2
    assert "no such sweep spec" in capsys.readouterr().err


def _model_members(path: Path) -> dict[str, bytes]:
    """A model zip's members but SB3's ``data`` (pickled class and space objects, which differ between processes)."""
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist() if name != "data"}


def _folder(run: Path) -> dict[str, object]:
    progress = [",".join(line.split(",")[:5]) for line in (run / "progress.csv").read_text().splitlines()]
    return {
        "files": sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file()),
        "run": json.loads((run / "run.json").read_text()),
        "card": json.loads((run / "dexbench_policy.json").read_text()),
        "progress": progress,
        "model": _model_members(run / "model.zip"),
    }


def test_local_and_debug_executors_give_the_same_run_folders(tmp_path):
    spec = load_spec(_spec(tmp_path, TINY))
    folders = {}
    for executor in ("debug", "local"):
        out = tmp_path / executor
        done = run_jobs(spec, out, executor, max_parallel=2, log=lambda _: None)
        assert sorted(done) == sorted(job.key for job in spec.jobs())
        folders[executor] = {p.name: _folder(p) for p in sorted((out / "runs").iterdir())}
    assert sorted(folders["debug"]) == [
        "multitask-2objects-s0",
        "multitask-2objects-s1",
        "oracle-cube-s0",
        "oracle-cube-s1",
    ]
    for name, debug in folders["debug"].items():
        local = folders["local"][name]
        for key in debug:
            assert debug[key] == local[key], (name, key)


def test_a_killed_sweep_resumes_with_nothing_lost(tmp_path):
    text = TINY.replace("seeds = [0, 1]", "seeds = [0]")
    text = text.replace("total_env_steps = 200", "total_env_steps = 1000\ncheckpoint_every = 200")
    text = text.replace('[[methods]]\nvariant = "multitask"\nobjects = ["cube", "mug"]\n', "")
    spec_path = _spec(tmp_path, text)
    out = tmp_path / "sweep"
    run = out / "runs" / "oracle-cube-s0"
    state = run / "checkpoints" / "state.json"
    cmd = [sys.executable, "-m", "dexbench.cli", "train", "sweep", str(spec_path), "--out", str(out)]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            if state.is_file() and json.loads(state.read_text())["env_steps"] >= 400:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the job wrote no checkpoint at 400 env steps in 240 s")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its job process, mid-training
        proc.wait()
    killed_at = json.loads(state.read_text())
    assert killed_at["env_steps"] < 1000 and not (run / "model.zip").exists()
    before = (run / "progress.csv").read_text().splitlines()[: 1 + killed_at["cycles"]]
    done = run_jobs(load_spec(spec_path), out, "local", log=lambda _: None)
    rows = (run / "progress.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == list(range(1, 6))  # every cycle once
    assert rows[: len(before)] == before  # what was logged up to the checkpoint is kept as it was
    assert json.loads(state.read_text())["env_steps"] == 1000
    assert (done["oracle-cube-s0"] / "model.zip").is_file()
    names = {p.name for p in (run / "checkpoints").iterdir()}
    assert names == {"state.json", "latest-5.zip", "replay-5.npz"}, names  # older checkpoints removed


def test_the_baselines_readme_states_the_dry_run_estimates():
    from baselines.sweep import estimate

    readme = (ROOT / "baselines" / "README.md").read_text()
    for name in ("lite", "lite2", "paper_oracles", "paper_multitask", "paper_scaling"):
        hours = estimate(load_spec(SPECS / f"{name}.toml"))["core_hours"]
        text = f"{hours:.1f}" if hours < 100 else f"{hours:,.0f}"
        row = next(line for line in readme.splitlines() if f"`baselines/sweeps/{name}.toml`" in line)
        assert row.rstrip(" |").endswith(f"{text} core-hours"), (name, text, row)


def test_a_failed_job_is_one_line_naming_it(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not an encoder")
    text = TINY.replace("seeds = [0, 1]", "seeds = [0]") + f'\n[[methods]]\nvariant = "geometry"\nencoder = "{bad}"\n'
    text = text.replace('[[methods]]\nvariant = "multitask"\nobjects = ["cube", "mug"]\n', "")
    text = text.replace('[[methods]]\nvariant = "oracle"\nobjects = ["cube"]\n', "")
    code = main(["train", "sweep", str(_spec(tmp_path, text)), "--executor", "debug", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and err[-1].startswith("dexbench train sweep: job geometry-") and "failed" in err[-1], err


@pytest.mark.parametrize("budget", ["smoke", "short", "lite", "lite2", "paper"])
def test_the_cli_and_a_sweep_resolve_the_same_config(budget):
    """Every budget x variant x clean: ``dexbench train`` and a sweep job resolve one recipe (config, env settings,
    encoder pre-training)."""
    import argparse

    from baselines.cli import _recipe, register
    from baselines.configs import BUDGETS
    from baselines.sweep_spec import Job, Method

    parser = argparse.ArgumentParser(prog="dexbench")
    register(parser.add_subparsers(dest="command", required=True))
    for variant in ("oracle", "multitask", "geometry"):
        for clean in (False, True):
            objects = ("cube",) if variant == "oracle" else ("cube", "mug")
            which = ["--object", "cube"] if variant == "oracle" else ["--objects", *objects]
            which += ["--encoder", "e.pt"] if variant == "geometry" else []
            args = parser.parse_args(["train", variant, "--budget", budget, *which, *(["--clean"] * clean)])
            method = Method(variant, objects, "x", clean=clean, per_object=variant == "oracle")
            spec = load_spec(SPECS / "lite.toml")
            spec = type(spec)(**{**spec.__dict__, "budget": budget, "methods": (method,)})
            cli, sweep = _recipe(args, len(objects)), spec.recipe(Job("k", method, objects, 0))
            assert sweep.config() == cli.config() and sweep.env() == cli.env(), (budget, variant, clean)
            if variant == "geometry":  # its encoder, and the control, both ways
                assert sweep.encoder(seed=0) == cli.encoder(seed=0), (budget, clean)
                args.point_features = "constant"
                control = Method(variant, objects, "x", clean=clean, point_features="constant")
                assert spec.config(Job("k", control, objects, 0)) == _recipe(args, len(objects)).config()
    assert BUDGETS["paper"].clean(BUDGETS["paper"].configs["geometry"]).collision == "coacd"


def test_a_finished_run_of_another_definition_is_never_reused(tmp_path):
    """A job key counts its objects; the run folder's run.json is checked for everything else before any work."""
    from baselines.configs import BUDGETS
    from baselines.run_folder import run_meta, write_run
    from baselines.sweep_spec import SweepSpecError
    from baselines.train import training_env

    spec = load_spec(_spec(tmp_path, TINY.replace("seeds = [0, 1]", "seeds = [0]")))
    out = tmp_path / "sweep"
    for job in spec.jobs():  # as a finished sweep leaves them
        run = out / "runs" / job.key
        run.mkdir(parents=True)
        write_run(
            run,
            run_meta(
                task=spec.task,
                variant=job.method.variant,
                objects=list(job.objects),
                seed=job.seed,
                budget=spec.budget,
                config=spec.config(job).to_dict(),
                encoder=None,
                finetune=False,
                env=training_env(spec.config(job), spec.task, BUDGETS[spec.budget].env),
            ),
        )
        (out / "checkpoints" / job.key).mkdir(parents=True)
        (out / "checkpoints" / job.key / "model.zip").write_bytes(b"")  # its exported checkpoint: finished
    assert sorted(run_jobs(spec, out, "debug", log=lambda _: None)) == sorted(j.key for j in spec.jobs())
    changed = load_spec(_spec(tmp_path, TINY.replace('["cube", "mug"]', '["cube", "knife"]'), "changed.toml"))
    assert [j.key for j in changed.jobs()][0] == "multitask-2objects-s0"  # the same key
    with pytest.raises(SweepSpecError, match=r"multitask-2objects-s0 with objects \['cube', 'mug'\], but the spec"):
        run_jobs(changed, out, "debug", log=lambda _: None)
    other = load_spec(
        _spec(
            tmp_path,
            TINY.replace("seeds = [0, 1]", "seeds = [0]").replace('budget = "smoke"', 'budget = "short"'),
            "other.toml",
        )
    )
    with pytest.raises(SweepSpecError, match=r"multitask-2objects-s0 with \w+ .*, but the spec now asks"):
        run_jobs(other, out, "debug", log=lambda _: None)


def _processes_mentioning(text: str) -> list[int]:
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and text in (proc / "cmdline").read_bytes().decode(errors="replace"):
                pids.append(int(proc.name))
        except OSError:
            continue
    return pids


def _running(pid: int) -> bool:
    """A live process (a zombie, ended but not yet reaped by its new parent, is not)."""
    try:
        return (Path(f"/proc/{pid}") / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="reads /proc to find the job's process")
def test_a_local_job_stops_when_its_driver_is_killed(tmp_path):
    """SIGKILL to the driver alone: its job notices within seconds and stops (nothing trains on, holding the lock)."""
    from baselines.sweep import DRIVER_WATCH_S

    text = TINY.replace("seeds = [0, 1]", "seeds = [0]")
    text = text.replace("total_env_steps = 200", "total_env_steps = 50000\ncheckpoint_every = 1000")
    text = text.replace('[[methods]]\nvariant = "multitask"\nobjects = ["cube", "mug"]\n', "")
    spec_path = _spec(tmp_path, text)
    out = tmp_path / "sweep"
    run = out / "runs" / "oracle-cube-s0"
    cmd = [sys.executable, "-m", "dexbench.cli", "train", "sweep", str(spec_path), "--out", str(out)]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not (
            (run / "progress.csv").is_file() and len((run / "progress.csv").read_text().splitlines()) >= 2
        ):
            time.sleep(0.2)
        jobs = [pid for pid in _processes_mentioning(str(out / "submitit")) if pid != proc.pid]
        assert jobs, "the job did not start training in 240 s"
        proc.kill()  # the driver only: its job process is not signalled
        proc.wait()
        deadline = time.monotonic() + DRIVER_WATCH_S * 10
        while time.monotonic() < deadline and any(_running(pid) for pid in jobs):
            time.sleep(0.2)
        assert not [pid for pid in jobs if _running(pid)], "the job trains on without its driver"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_every_budget_says_which_of_the_originals_quirks_it_keeps():
    """The quirks are named data; paper keeps all, --clean keeps none, and the others say what they are by name."""
    from baselines.configs import BUDGETS, CLEAN_CHANGES, ORIGINAL_QUIRKS

    assert set(ORIGINAL_QUIRKS) == set(CLEAN_CHANGES)
    for name, budget in BUDGETS.items():
        for variant in budget.configs:
            assert budget.recipe(variant, clean=True) == "clean", (name, variant)
            if name == "paper":
                assert budget.recipe(variant) == "the original's", variant
    assert BUDGETS["short"].recipe("geometry") == "mixed: keeps critic_outputs, encoder_bn_train"
    assert BUDGETS["short"].recipe("multitask") == "clean"
