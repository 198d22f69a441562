"""Running a sweep (:mod:`baselines.sweep_spec`): its jobs on a submitit executor, then its result files.

Every (method, subset, seed) is one job whose run folder is ``<out>/runs/<job>``; a job that finds its folder
continues it, and a finished one is skipped. See :mod:`baselines.sweep_spec` for the spec and the executors.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from baselines.sweep_spec import EVAL_ONLY, SPEC_FORMAT, Job, Method, SweepSpec, SweepSpecError, load_spec
from dexbench_assets.parallel import process_alive

EXECUTORS = ("local", "slurm", "debug")
#: Measured rates the dry run estimates compute from (package data of ``baselines``; ``benchmarks/sweep_rates.py``).
RATES_RESOURCE = "sweeps/rates.json"


class SweepJobError(RuntimeError):
    """A job of the sweep failed: one line naming the job and its log (the sweep can be run again to resume)."""


def _result(key: str, handle: Any) -> Path:
    try:
        return Path(handle.result())
    except Exception as err:  # submitit's FailedJobError, or the job's own error on the debug executor
        where = getattr(getattr(handle, "paths", None), "stderr", None)
        first = next((line for line in str(err).splitlines() if line.strip()), type(err).__name__)
        raise SweepJobError(
            f"job {key} failed ({first[:200]}); its log: {where}; run the sweep again to resume the others"
        ) from None


# ------------------------------------------------------------------------------------------------ jobs
def run_job(spec: SweepSpec, job: Job, out: Path, log: Callable[[str], None] = print) -> Path:
    """Train one job (its encoder first, for ``encoder = "pretrain"``) and export its policy-only checkpoint.

    A folder that holds a run is continued; a finished run is only exported; returns the checkpoint folder.
    """
    from baselines.checkpoint import export_policy

    out = Path(out)
    run_dir = out / "runs" / job.key
    checkpoint = spec.checkpoints(out) / job.key
    if (checkpoint / "model.zip").is_file():
        return checkpoint
    if not (run_dir / "model.zip").is_file():
        _train(spec, job, out, run_dir, log)
    export_policy(run_dir / "model.zip", checkpoint.with_name(checkpoint.name + ".partial"))
    os.replace(checkpoint.with_name(checkpoint.name + ".partial"), checkpoint)
    return checkpoint


def _train(spec: SweepSpec, job: Job, out: Path, run_dir: Path, log: Callable[[str], None]) -> Path:
    import torch

    from baselines.train import train

    threads = int(spec.resources.get("cpus_per_job", 1))
    torch.set_num_threads(threads)
    encoder = job.method.encoder
    if encoder == "pretrain":
        encoder = str(pretrain_encoder(spec, job, out, log))
    return train(
        job.method.variant,
        run_dir,
        objects=job.objects,
        config=spec.config(job),
        seed=job.seed,
        encoder=encoder,
        resume=True,
        budget=spec.budget,
        env=spec.recipe(job).env(),
        task=spec.task,
        progress=False,
        threads=threads,
        log=log,
    )


def encoder_dir(out: Path, job: Job) -> Path:
    """Where the job's pre-trained encoder lives (one per object subset and seed)."""
    return Path(out) / "encoders" / f"{job.method.label}-s{job.seed}"


def encoder_config(spec: SweepSpec, job: Job) -> Any:
    """The job's ``EncoderConfig``: the budget's pre-training, the job's seed and its clouds (kind and points)."""
    return spec.recipe(job).encoder(seed=job.seed)


def pretrain_encoder(spec: SweepSpec, job: Job, out: Path, log: Callable[[str], None] = print) -> Path:
    """The job's encoder, pre-trained on its objects by the budget's rules (reused when already there)."""
    from baselines.configs import BUDGETS
    from baselines.cycle import resolve_device
    from baselines.pointnet import pretrain
    from dexbench.objects import objects_of

    folder = encoder_dir(out, job)
    if (folder / "encoder.pt").is_file():
        return folder / "encoder.pt"
    train_config = spec.config(job)
    tmp = folder.with_name(folder.name + ".partial")
    split = BUDGETS[spec.budget].encoder_objects
    objects = job.objects if split is None else objects_of(split)
    heldout = objects_of("test") if split == "train" else ()  # reported, never trained on
    path, _ = pretrain(
        objects,
        heldout,
        tmp,
        encoder_config(spec, job),
        collision=train_config.collision,
        log=log,
        device=resolve_device(train_config.device),
    )
    os.replace(tmp, folder)  # a killed pre-training leaves only the .partial folder, redone from scratch
    return folder / path.name


class SweepJob:
    """The submitit callable of a job: :func:`run_job`, requeued on pre-emption (it resumes from its folder)."""

    def __init__(self, spec: SweepSpec, job: Job, out: Path, driver_pid: int | None = None) -> None:
        self.spec, self.job, self.out = spec, job, Path(out)
        self.driver_pid = driver_pid

    def __call__(self) -> str:  # noqa: D102
        if self.driver_pid is not None:
            _exit_with(self.driver_pid, self.job.key)
        return str(run_job(self.spec, self.job, self.out))

    def checkpoint(self) -> Any:
        """The pre-emption hook of submitit: resubmit the same job (the run folder holds its progress)."""
        import submitit

        return submitit.helpers.DelayedSubmission(SweepJob(self.spec, self.job, self.out, self.driver_pid))


#: Seconds between a local job's checks that its sweep driver is alive.
DRIVER_WATCH_S = 2.0


def _exit_with(driver_pid: int, key: str) -> None:
    """End this local job's process when its sweep driver is gone (killed, even by SIGKILL).

    The run keeps its last checkpoint (written atomically), so running the sweep again resumes it; nothing is left
    training alone, holding the run folder's lock. Slurm jobs outlive their driver by design (they are not watched).
    """
    import sys
    import threading

    def watch() -> None:
        while process_alive(driver_pid):
            time.sleep(DRIVER_WATCH_S)
        print(
            f"dexbench sweep: the driver (pid {driver_pid}) is gone; job {key} stops (run the sweep again to "
            "resume it)",
            file=sys.stderr,
            flush=True,
        )
        os._exit(3)

    threading.Thread(target=watch, name="dexbench-driver-watch", daemon=True).start()


def make_executor(kind: str, spec: SweepSpec, out: Path) -> Any:
    """A submitit executor of ``kind`` writing its logs under ``<out>/submitit``."""
    import submitit

    folder = Path(out) / "submitit" / "%j"
    timeout = int(spec.resources.get("timeout_min", 120))
    if kind == "debug":
        return submitit.DebugExecutor(folder=folder)
    if kind == "local":
        executor = submitit.LocalExecutor(folder=folder)
        executor.update_parameters(timeout_min=timeout)
        return executor
    executor = submitit.AutoExecutor(folder=folder, cluster="slurm")
    executor.update_parameters(
        timeout_min=timeout,
        cpus_per_task=int(spec.resources.get("cpus_per_job", 1)),
        mem_gb=int(spec.resources.get("mem_gb", 8)),
        name=f"dexbench-{spec.name}",
        **{f"slurm_{k}": v for k, v in spec.slurm.items()},
    )
    return executor


def check_finished_run(spec: SweepSpec, job: Job, run_dir: Path, checkpoint: Path) -> None:
    """Refuse a finished run that is not ``job``'s run (``SweepSpecError`` naming the field and the folder).

    A job's key names its method, objects subset and seed; this checks everything else that defines the run: task,
    variant, the objects themselves, seed, env settings and every config field a resume may not change, from the
    run folder's ``run.json`` (else, when only the exported checkpoint is left, from its policy card).
    """
    from baselines.run_folder import RunFolderError, first_difference, read_run, run_env_kwargs
    from dexbench.eval.card import PolicyCardError, card_beside

    asked = json.loads(
        json.dumps(
            {
                "task": spec.task,
                "variant": job.method.variant,
                "objects": list(job.objects),
                "seed": job.seed,
                "env_kwargs": run_env_kwargs(spec.recipe(job).env()),
                "config": spec.config(job).to_dict(),
            }
        )
    )
    try:
        if (run_dir / "run.json").is_file():
            where, stored = run_dir, read_run(run_dir)
        else:
            where, card = checkpoint, card_beside(checkpoint / "model.zip")
            if card is None:
                return  # a bare model: nothing recorded to compare
            stored = {
                "task": card.task,
                "variant": card.training.get("variant"),
                "objects": card.training.get("objects"),
                "seed": card.training.get("seed"),
                "config": card.hyperparameters.get("config", {}),
            }
    except (RunFolderError, PolicyCardError) as err:
        raise SweepSpecError(str(err)) from None
    found = first_difference(stored, asked, ("task", "variant", "objects", "seed", "env_kwargs"))
    if found is not None:
        name, have, want, _ = found
        raise SweepSpecError(
            f"{where}: a finished run of {job.key} with {name} {have!r:.120}, but the spec now asks {want!r:.120}; "
            "give the sweep another --out, or move the run away to train it anew"
        )


def run_jobs(
    spec: SweepSpec,
    out: Path,
    executor: str = "local",
    max_parallel: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Path]:
    """Run every unfinished job (at most ``max_parallel`` at once on the local executor); checkpoints by job key."""
    jobs = spec.jobs()
    folders = {j.key: spec.checkpoints(out) / j.key for j in jobs}
    done = {key: folder for key, folder in folders.items() if (folder / "model.zip").is_file()}
    for job in jobs:  # a finished run is reused only when it is this job's run (the spec may have changed)
        if job.key in done:
            check_finished_run(spec, job, Path(out) / "runs" / job.key, done[job.key])
    todo = [j for j in jobs if j.key not in done]
    if done:
        log(f"{len(done)} of {len(jobs)} runs already finished: skipped")
    ex = make_executor(executor, spec, out)
    if executor == "debug":
        for job in todo:
            done[job.key] = _result(job.key, ex.submit(SweepJob(spec, job, out)))
        return done
    limit = len(todo) if executor == "slurm" else max(1, max_parallel or 1)
    driver = os.getpid()  # local jobs watch it and stop when it is gone
    running: dict[str, Any] = {}
    queue = list(todo)
    while queue or running:
        while queue and len(running) < limit:
            job = queue.pop(0)
            running[job.key] = ex.submit(SweepJob(spec, job, out, driver if executor == "local" else None))
            log(f"submitted {job.key} ({running[job.key].job_id})")
        for key, handle in list(running.items()):
            if handle.done():
                done[key] = _result(key, handle)
                del running[key]
                log(f"finished {key} ({len(done)} of {len(jobs)})")
        time.sleep(0.5)
    return done


# -------------------------------------------------------------------------------------------- assemble
def method_key(method: Method) -> str:
    """File stem of a method's results: ``<kind>-<subset label>`` (an evaluation-only method: its variant)."""
    return method.variant if method.variant in EVAL_ONLY else f"{method.kind}-{method.label}"


def assemble(spec: SweepSpec, out: Path, models: dict[str, Path], jobs: int | None = None) -> list[Path]:
    """Evaluate each method's runs together on every eval split: ``<out>/results/<method>--<split>.json``.

    An existing result is kept (the evaluation resumes from its progress file when it was interrupted).
    """
    from dexbench.cli import main as dexbench_main

    results = []
    (out / "results").mkdir(parents=True, exist_ok=True)
    for method in spec.methods:
        if method.variant in EVAL_ONLY:
            policies = [method.variant] * len(spec.seeds)
        elif method.per_object:
            continue  # oracles: each evaluated on its own object (not a split result)
        else:
            policies = [str(models[f"{method.kind}-{method.label}-s{seed}"]) for seed in spec.seeds]
        for split in spec.eval_splits:
            target = out / "results" / f"{method_key(method)}--{split}.json"
            if not target.is_file():
                argv = [
                    "eval",
                    *[a for p in policies for a in ("--policy", p)],
                    "--track",
                    spec.track,
                    "--task",
                    spec.task,
                    "--split",
                    split,
                    "--out",
                    str(target),
                    "--quiet",
                    "--jobs",
                    str(jobs or spec.eval_jobs),
                ]
                if method.name:
                    argv += ["--method-name", method.name]
                if spec.eval_episodes is not None:  # not the track's: an unranked result
                    argv += ["--episodes", str(spec.eval_episodes)]
                if method.variant in EVAL_ONLY:
                    argv += ["--training-objects", "none"]
                code = dexbench_main(argv)
                if code != 0:
                    raise RuntimeError(f"dexbench {' '.join(argv)} exited with {code}")
            results.append(target)
    return results


def run_sweep(
    spec: SweepSpec,
    out: Path,
    executor: str = "local",
    max_parallel: int | None = None,
    eval_jobs: int | None = None,
    log: Callable[[str], None] = print,
) -> list[Path]:
    """Train the grid, then assemble the result files; returns their paths."""
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(spec_record(spec), indent=1) + "\n")
    start = time.perf_counter()
    models = run_jobs(spec, out, executor, max_parallel, log)
    log(f"training done in {time.perf_counter() - start:.0f} s")
    results = assemble(spec, out, models, eval_jobs) if spec.eval_splits else []
    log(f"sweep {spec.name}: {len(models)} runs, {len(results)} result files in {time.perf_counter() - start:.0f} s")
    return results


def spec_record(spec: SweepSpec) -> dict[str, Any]:
    """The spec as JSON (written into the sweep folder beside its runs)."""
    return {
        "format": SPEC_FORMAT,
        "name": spec.name,
        "budget": spec.budget,
        "task": spec.task,
        "seeds": list(spec.seeds),
        "eval_splits": list(spec.eval_splits),
        "track": spec.track,
        "jobs": [
            {"key": j.key, "variant": j.method.variant, "objects": list(j.objects), "seed": j.seed} for j in spec.jobs()
        ],
    }


# ----------------------------------------------------------------------------------------------- dry run
def load_rates(path: Path | None = None) -> dict[str, Any]:
    """The measured rates (core-seconds per env step by variant and network, encoder samples per core-second)."""
    from importlib import resources

    if path is None:
        return json.loads(resources.files("baselines").joinpath(RATES_RESOURCE).read_text(encoding="utf-8"))
    return json.loads(Path(path).read_text(encoding="utf-8"))


def rate_key(variant: str, config: Any) -> str:
    """``<variant>/<hidden width>`` (geometry: ``/<points>``), the key of a measured rate.

    A geometry run whose point feature is not the encoder's per batch names it: ``geometry-cached/256/128``,
    ``geometry-constant/256`` (no clouds).
    """
    from baselines.configs import variant_spec

    points = getattr(config, "point_features", "encoder")
    geometry = variant_spec(variant).geometry
    label = f"{variant}-{points}" if geometry and points != "encoder" else variant
    key = f"{label}/{config.hidden[0]}"
    return f"{key}/{config.num_points}" if geometry and points != "constant" else key


def estimate(spec: SweepSpec, rates: dict[str, Any] | None = None) -> dict[str, Any]:
    """The compute the grid needs: per job, env steps and core-hours at the measured rates."""
    rates = rates or load_rates()
    rows, total, unknown = [], 0.0, []
    for job in spec.jobs():
        config = spec.config(job)
        key = rate_key(job.method.variant, config)
        per_step = rates["core_s_per_env_step"].get(key)
        seconds = None if per_step is None else per_step * config.total_env_steps
        if job.method.encoder == "pretrain" and seconds is not None:
            encoder = encoder_config(spec, job)
            samples = encoder.epochs * encoder.samples_per_epoch
            per_sample = rates["encoder_core_s_per_sample"].get(str(config.num_points))
            seconds = None if per_sample is None else seconds + per_sample * samples
        if seconds is None:
            unknown.append(key)
        else:
            total += seconds
        rows.append(
            {
                "job": job.key,
                "group": method_key(job.method),
                "env_steps": config.total_env_steps,
                "rate": key,
                "core_hours": None if seconds is None else seconds / 3600,
            }
        )
    cpus = int(spec.resources.get("cpus_per_job", 1))
    return {
        "jobs": rows,
        "core_hours": total / 3600,
        "unknown_rates": sorted(set(unknown)),
        "wall_hours_per_job_max": max((r["core_hours"] or 0) / cpus for r in rows) if rows else 0.0,
        "machine": rates.get("machine", ""),
    }


def format_estimate(spec: SweepSpec, est: dict[str, Any]) -> str:
    """The dry run's text: one line per group of jobs, then the totals."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in est["jobs"]:
        groups.setdefault(row["group"], []).append(row)
    lines = [f"sweep {spec.name}: {len(est['jobs'])} training jobs on budget {spec.budget} (track {spec.track})"]
    for label, rows in groups.items():
        hours = [r["core_hours"] for r in rows]
        text = "rate unknown" if None in hours else f"{sum(hours):.2f} core-hours"
        lines.append(f"  {label}: {len(rows)} runs x {rows[0]['env_steps']:,} env steps, {text}")
    lines.append(
        f"total: {est['core_hours']:.1f} core-hours at the measured CPU rates of {est['machine']}"
        + (f"; no measured rate for {est['unknown_rates']}" if est["unknown_rates"] else "")
    )
    cpus = int(spec.resources.get("cpus_per_job", 1))
    lines.append(
        f"longest job: {est['wall_hours_per_job_max']:.2f} h on {cpus} cores at that rate (CPU only; a GPU "
        "runs the paper's networks much faster: benchmarks/bench_gpu_paper_scale.sh); evaluation not included"
    )
    return "\n".join(lines)


def parallel_default(spec: SweepSpec) -> int:
    """Jobs at once on the local executor: the machine's cores over the cores of one job."""
    return max(1, (os.cpu_count() or 1) // int(spec.resources.get("cpus_per_job", 1)))


__all__ = [
    "EXECUTORS",
    "Job",
    "Method",
    "SweepJob",
    "SweepJobError",
    "SweepSpec",
    "SweepSpecError",
    "assemble",
    "estimate",
    "format_estimate",
    "load_spec",
    "run_job",
    "run_jobs",
    "run_sweep",
]
