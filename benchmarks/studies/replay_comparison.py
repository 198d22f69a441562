"""Replay storage study: vanilla multi-task on the Lite budget with the original's replay slots and without.

The original stores each episode in ``T + 1`` buffer slots (``ddpg_agent.py:136-138``, ``replay_buffer.py:45-52``);
at the Lite budget's 100,000-transition buffers an object's buffer then holds about 10 episodes' worth of slots
instead of all 100 of its episodes. Each seed trains ``dexbench train multitask --budget lite --replay original``
and the same with ``--replay once`` (the Lite reference's storage), then evaluates both with ``dexbench eval
--track lite`` on the held-out split and the 10 training objects. Resumable: a re-run skips finished trainings and
evaluations and resumes a killed training from its checkpoint. Run (about 8 min per training and 1 min per
evaluation on 2 cores, two trainings at a time):

    python -m benchmarks.studies.replay_comparison [--seeds 0 1 2] [--out runs/replay_comparison] [--parallel 2]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)

STORAGES = ("original", "once")
SPLITS = ("test", "lite")


def dexbench(*args: str, log: Path) -> None:
    """Run ``dexbench ARGS`` (this interpreter's), appending its output to ``log``."""
    with log.open("a") as out:
        subprocess.run(
            [sys.executable, "-c", "import sys; from dexbench.cli import main; sys.exit(main())", *args],
            check=True,
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def one(out: Path, storage: str, seed: int) -> str:
    """Train (or resume) and evaluate one storage rule at one seed."""
    run = out / f"multitask-{storage}-s{seed}"
    log = out / f"{run.name}.log"
    if not (run / "model.zip").is_file():
        resume = ["--resume"] if (run / "state.json").is_file() else []
        dexbench(
            "train",
            "multitask",
            "--budget",
            "lite",
            "--seed",
            str(seed),
            "--replay",
            storage,
            "--run-dir",
            str(run),
            "--no-progress",
            *resume,
            log=log,
        )
    for split in SPLITS:
        result = out / f"{run.name}-{split}.json"
        if not result.is_file():
            dexbench(
                "eval",
                "--policy",
                str(run / "model.zip"),
                "--trust-policy-code",
                "--track",
                "lite",
                "--split",
                split,
                "--jobs",
                "1",
                "--quiet",
                "--out",
                str(result),
                log=log,
            )  # fmt: skip (its own runs)
    return run.name


def _matrix(out: Path, storage: str, split: str, seeds: list[int]) -> np.ndarray | None:
    """The finished seeds' per-object final success as one (runs, objects) matrix (objects in name order)."""
    from dexbench.eval.aggregates import score_matrix

    rows = []
    for seed in seeds:
        path = out / f"multitask-{storage}-s{seed}-{split}.json"
        if path.is_file():
            per_object = sorted(json.loads(path.read_text())["results"], key=lambda r: r["object"])
            rows.append(score_matrix(per_object)[0])
    return np.array(rows) if rows else None


def table(out: Path, seeds: list[int]) -> str:
    """Markdown: final-success IQM per storage, split and seed, and over the seeds' runs (95% stratified CI)."""
    from dexbench.eval.stats import iqm, probability_of_improvement, stratified_bootstrap_ci

    lines = [
        "| replay storage | split | " + " | ".join(f"seed {s}" for s in seeds) + " | IQM over the runs [95% CI] |",
        "|---|---|" + "---|" * (len(seeds) + 1),
    ]
    for storage in STORAGES:
        for split in SPLITS:
            cells = []
            for seed in seeds:
                one_run = _matrix(out, storage, split, [seed])
                cells.append("-" if one_run is None else f"{iqm(one_run):.3f}")
            runs = _matrix(out, storage, split, seeds)
            ci = None if runs is None else stratified_bootstrap_ci(runs, iqm)
            pooled = "-" if ci is None else f"{ci.estimate:.3f} [{ci.low:.3f}, {ci.high:.3f}]"
            lines.append(
                f"| {storage} | {'held-out' if split == 'test' else 'training'} | {' | '.join(cells)} | {pooled} |"
            )
    for split in SPLITS:
        x, y = _matrix(out, "original", split, seeds), _matrix(out, "once", split, seeds)
        if x is not None and y is not None:
            p = probability_of_improvement(x, y)
            lines.append(
                f"\nP(original > once), {'held-out' if split == 'test' else 'training'} objects: "
                f"{p.estimate:.2f} [{p.low:.2f}, {p.high:.2f}]"
            )
    return "\n".join(lines)


def main() -> None:
    """Run every (storage, seed) pair, then print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=Path("runs/replay_comparison"))
    parser.add_argument("--parallel", type=int, default=2)
    parser.add_argument("--summary", action="store_true", help="only print the table of what has finished")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.summary:
        jobs = [(storage, seed) for seed in args.seeds for storage in STORAGES]
        with cf.ThreadPoolExecutor(args.parallel) as pool:
            for name in pool.map(lambda job: one(args.out, *job), jobs):
                print(f"done {name}", flush=True)
    print(table(args.out, args.seeds))


if __name__ == "__main__":
    main()
