"""What two cores of this machine give: the same single-env work in one process, then split over two processes.

The ceiling for any threaded speed-up here (``DexRotateVectorEnv`` with ``nthread=2`` included): sub-env work
that shares nothing still slows down when both cores run it (shared caches, memory bandwidth, the host's
scheduling of the virtual CPUs). Object ``k`` of the split runs one episode in a ``gymnasium.make`` env seeded
``k`` with the random actions of ``benchmarks.bench_vector_scaling`` (the same work as its baseline). Per repeat: all
objects in one process, then the objects split in two halves run by two processes started together (each
timing its own half; the pair's wall time is the slower half). The ratio is the 2-core speed-up of independent
work.

    python -m benchmarks.bench_core_ceiling --objects 32 --repeats 5
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np

from benchmarks import envelope
from benchmarks.bench_vector_scaling import BatchStepTimer, baseline
from dexbench.objects import objects_of
from dexbench.scene_cache import object_model


def _timed(names: list[str], offset: int, args: argparse.Namespace, start: mp.Barrier | None = None) -> float:
    """Wall seconds of the baseline episodes of ``names`` (object seeds from ``offset``)."""
    if start is not None:
        start.wait()
    t = time.perf_counter()
    baseline(names, args, BatchStepTimer(), first_seed=offset)
    return time.perf_counter() - t


def _half(names: list[str], offset: int, args: argparse.Namespace, start: mp.Barrier, out: mp.Queue) -> None:
    out.put(_timed(names, offset, args, start))


def main(argv: list[str] | None = None) -> int:
    """One process against two, alternating per repeat; print the median ratio (and write JSON with ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=32, help="first training objects to run (default 32)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--collision", default="convex_hull", choices=["convex_hull", "coacd"])
    parser.add_argument("--episode-steps", type=int, default=100)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if min(args.objects, args.repeats, args.episode_steps) < 2:
        parser.error("--objects, --repeats and --episode-steps must be >= 2")
    args.episodes = 1
    envelope.mark_start()
    names = list(objects_of("train")[: args.objects])
    for name in names:
        object_model(name, args.collision)  # compiled before the fork: compiling is not what is measured
    half = len(names) // 2
    ctx = mp.get_context("fork")
    ratios, rows = [], []
    for _ in range(args.repeats):
        one = _timed(names, 0, args)
        start, out = ctx.Barrier(2), ctx.Queue()
        procs = [
            ctx.Process(target=_half, args=(part, off, args, start, out))
            for part, off in ((names[:half], 0), (names[half:], half))
        ]
        for p in procs:
            p.start()
        two = max(out.get() for _ in procs)
        for p in procs:
            p.join()
        ratios.append(one / two)
        rows.append({"one_process_s": one, "two_processes_s": two})
        print(f"one process {one:6.2f} s   two processes {two:6.2f} s   speed-up {one / two:.2f}x")
    print(
        f"median 2-process speed-up over {args.repeats} repeats: {np.median(ratios):.2f}x"
        f" (range {min(ratios):.2f}-{max(ratios):.2f}), {len(names)} objects"
    )
    if args.out is not None:
        envelope.write_result(args.out, {"objects": names, "rows": rows, "median": float(np.median(ratios))})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
