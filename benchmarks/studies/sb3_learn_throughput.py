"""Training throughput of the cycle trainer vs the SB3 ``learn`` trainer it replaced, on the same machine, in one run.

The older trainer is taken from an older commit of this repository (``--old-commit REF``, one that still has
``baselines.train._vec_env`` and SB3 ``learn``: exported with ``git archive`` into a temporary folder and run in a
subprocess, one torch thread) on the oracle task on cube with its ``paper`` preset: env steps/s over
``--old-steps`` steps after its ``learning_starts``. This checkout: the cycle trainer's ``paper`` oracle on cube
(``bench_train_throughput``'s ``loop`` row, ``--rollouts`` episodes per cycle). Prints both rates and the
speed-up in wall and in CPU time.

    python -m benchmarks.studies.sb3_learn_throughput --old-commit REF [--old-steps 1000] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)
from benchmarks import envelope
from benchmarks.bench_train_throughput import measure_loop, sized_config

OLD_SNIPPET = """
import json, sys, time, torch
torch.set_num_threads(1)
from baselines.configs import BUDGETS
from baselines.train import _vec_env, make_model
cfg = BUDGETS["paper"].configs["oracle"].replace(collision="convex_hull")
env = _vec_env("oracle", ["cube"], cfg, 0)
model = make_model("oracle", env, cfg, 0)
model.learn(model.learning_starts + 100, reset_num_timesteps=False)
steps = int(sys.argv[1])
start, cpu = time.perf_counter(), time.process_time()
model.learn(steps, reset_num_timesteps=False)
print(json.dumps({"env_steps_per_s": steps / (time.perf_counter() - start), "env_steps": steps,
                  "env_steps_per_cpu_s": steps / (time.process_time() - cpu),
                  "hidden": list(cfg.hidden), "updates_per_100_steps": cfg.updates_per_cycle}))
"""


def measure_old(commit: str, steps: int) -> dict[str, Any]:
    """The SB3 ``learn`` trainer at ``commit`` (``git archive`` into a temp folder), run in a subprocess on cube."""
    root = Path(__file__).resolve().parents[2]
    with tempfile.TemporaryDirectory(prefix="dexbench-old-") as tmp:
        paths = ["baselines", "dexbench", "dexbench_assets"]
        archive = subprocess.run(
            ["git", "-C", str(root), "archive", commit, *paths], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        env = dict(os.environ, PYTHONPATH=tmp)
        out = subprocess.run(
            [sys.executable, "-c", OLD_SNIPPET, str(steps)],
            env=env,
            check=True,
            capture_output=True,
            text=True,
            cwd=tmp,
        ).stdout
    return {"commit": commit, **json.loads(out.strip().splitlines()[-1])}


def main(argv: list[str] | None = None) -> int:
    """Measure both trainers; print (and with ``--out`` write) the rates and the speed-up."""
    import torch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old-commit", required=True, help="an older commit whose trainer is SB3 learn")
    parser.add_argument("--old-steps", type=int, default=1000)
    parser.add_argument("--rollouts", type=int, default=2, help="episodes per cycle of the cycle trainer")
    parser.add_argument("--cycles", type=int, default=4, help="timed cycles of the cycle trainer")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    envelope.mark_start()
    torch.set_num_threads(1)
    new = measure_loop("oracle", ["cube"], sized_config("paper", "oracle", 1, args.rollouts, "cpu"), args.cycles)
    old = measure_old(args.old_commit, args.old_steps)
    doc = {
        "new": new,
        "old": old,
        "speedup_paper_oracle_cube": new["env_steps_per_s"] / old["env_steps_per_s"],
        "speedup_paper_oracle_cube_cpu_time": new["env_steps_per_cpu_s"] / old["env_steps_per_cpu_s"],
    }
    print(json.dumps(new), json.dumps(old), sep="\n")
    print(
        f"speed-up {doc['speedup_paper_oracle_cube']:.2f}x (wall), "
        f"{doc['speedup_paper_oracle_cube_cpu_time']:.2f}x (CPU time)"
    )
    if args.out is not None:
        envelope.write_result(args.out, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
