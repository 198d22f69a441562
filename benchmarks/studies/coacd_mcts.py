"""CoACD search-budget study: time and fidelity of lighter MCTS settings on the slowest objects.

The threshold study (``coacd_threshold.py``) fixed ``threshold=0.1`` and a 64-vertex cap; at CoACD's
default search budget (``mcts_iterations=150, mcts_max_depth=3``) the open, thin-walled meshes (cups, bowls,
marbles) take minutes each, which puts ``dexbench assets prepare --split all --jobs 2`` far over 15 minutes.
This compares lighter budgets on those objects. Run (a few minutes; one process per object pair):

    python -m benchmarks.studies.coacd_mcts [--objects b_cups apple bowl mug] [--jobs 2]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import multiprocessing as mp
import time

import numpy as np

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)
from benchmarks.studies.coacd_threshold import _quality, _source_dir

BUDGETS = {
    "default (150 it, depth 3)": dict(coacd_mcts_iterations=150, coacd_mcts_max_depth=3),
    "60 it, depth 2": dict(coacd_mcts_iterations=60, coacd_mcts_max_depth=2),
    "40 it, depth 2, 10 nodes": dict(coacd_mcts_iterations=40, coacd_mcts_max_depth=2, coacd_mcts_nodes=10),
}


def _run(name: str, label: str) -> dict:
    from dexbench_assets import PipelineParams, request_for_object
    from dexbench_assets.processing import capped_hull, coacd_pieces, load_mesh, repair_mesh

    req = request_for_object(name)
    path = _source_dir() / req.relpath
    mesh = load_mesh(path.read_bytes(), str(path))
    mesh.apply_transform(np.diag([*req.mesh_scale, 1.0]))
    mesh, _ = repair_mesh(mesh, str(path))
    params = PipelineParams(**BUDGETS[label])
    start = time.process_time()
    pieces = coacd_pieces(mesh, params)
    cpu = time.process_time() - start
    hulls = [h for h in (capped_hull(p, 64) for p in pieces) if h is not None]  # the 64 cap of that study
    return dict(name=name, budget=label, cpu_s=cpu, hulls=len(hulls), **_quality(mesh, hulls))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["b_cups", "apple", "bowl", "mug", "headphones"])
    parser.add_argument("--budgets", nargs="+", default=list(BUDGETS))
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    jobs = [(n, b) for n in args.objects for b in args.budgets]
    with cf.ProcessPoolExecutor(args.jobs, mp_context=mp.get_context("spawn")) as pool:
        rows = list(pool.map(_run, *zip(*jobs, strict=True)))
    print("| object | search budget | CoACD CPU s | hulls | out95 mm | exc95 mm | excmax mm |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['name']} | {r['budget']} | {r['cpu_s']:.1f} | {r['hulls']} | {r['out95']:.2f} | "
            f"{r['exc95']:.2f} | {r['excmax']:.2f} |"
        )


if __name__ == "__main__":
    main()
