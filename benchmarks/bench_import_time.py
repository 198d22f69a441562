"""``import dexbench`` time in fresh processes, beside ``import gymnasium`` (the floor) and optionally an older tree.

    python -m benchmarks.bench_import_time [--repeats 9] [--baseline REF]

Each run is a new Python process with a fresh, non-existent ``DEXBENCH_HOME`` that times ``import dexbench``
with ``time.perf_counter`` inside the process. Runs alternate between the trees so machine load hits them alike.
Prints the median, min and max per tree, the floor (``import gymnasium`` alone: registering the ids needs it,
and it loads numpy) and, with ``--baseline REF``, the same for commit ``REF`` of this repository (exported with
``git archive`` into a temporary folder: no worktree, nothing of the repository changed) and the ratio of medians.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CODE = "import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"


def export_tree(ref: str, dest: Path) -> Path:
    """Extract commit ``ref`` of this repository into ``dest`` (``git archive``)."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", ref], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest


def time_import(tree: Path, scratch: Path, run: int, module: str = "dexbench") -> float:
    """Seconds ``import <module>`` takes in a fresh process with ``tree`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(tree), DEXBENCH_HOME=str(scratch / f"home-{run}"))
    code = CODE.format(module=module)
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tree, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _summary(label: str, times: list[float]) -> str:
    return (
        f"{label}: median {statistics.median(times):.3f} s, min {min(times):.3f} s, max {max(times):.3f} s "
        f"over {len(times)} fresh processes"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="also time this commit of the repository (a tree to compare with)")
    parser.add_argument("--repeats", type=int, default=9, help="fresh processes per tree (default: %(default)s)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    scratch = Path(tempfile.mkdtemp(prefix="dexbench-import-time-"))
    try:
        old_tree = export_tree(args.baseline, Path(tempfile.mkdtemp(dir=scratch))) if args.baseline else None
        times: dict[str, list[float]] = {"baseline": [], "current": [], "floor": []}
        for run in range(args.repeats):
            if old_tree is not None:
                times["baseline"].append(time_import(old_tree, scratch, 3 * run))
            times["current"].append(time_import(REPO, scratch, 3 * run + 1))
            times["floor"].append(time_import(REPO, scratch, 3 * run + 2, module="gymnasium"))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    if old_tree is not None:
        print(_summary(f"baseline {args.baseline}", times["baseline"]))
    print(_summary("current checkout", times["current"]))
    print(_summary("floor (import gymnasium)", times["floor"]))
    if old_tree is not None:
        ratio = statistics.median(times["baseline"]) / statistics.median(times["current"])
        print(f"current is {ratio:.2f}x faster (ratio of medians)")


if __name__ == "__main__":
    main()
