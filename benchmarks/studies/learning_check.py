"""Learning check: does our DDPG+HER learn *some* DexRotate task within a CPU budget? (It can fail.)

Trains the single-object oracle with the trainer's cycle scheme and the ``short`` preset (2 whole episodes per
cycle, the paper's replay ratio 22.966, 3 x 256 networks) on the easy preset of ``<object>`` (start at yaw 0,
goal yaw in [0.3, 0.5] rad) and, every ``--eval-every`` env steps, measures the deterministic policy's
last-step success over ``--eval-episodes`` fixed-seed episodes, next to the all-zeros policy on the same
episodes. Writes ``curve.csv`` and ``curve.png`` into ``--out``, and the same rows in the result envelope
(``run.json``: commit, machine, load, versions).

    python -m benchmarks.studies.learning_check --object cube --steps 60000 --out runs/learning-check
"""

from __future__ import annotations

import argparse
import csv
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)
import dexbench  # noqa: F401
from baselines.recipe import easy_env
from benchmarks import envelope


def success_rate(name: str, act: Callable, episodes: int, collision: str) -> float:
    """Last-step success of ``act`` over ``episodes`` fixed-seed episodes of the easy task on ``name``."""
    env = easy_env().replace(collision=collision).make(name)
    wins = 0
    for ep in range(episodes):
        obs, info = env.reset(seed=10_000 + ep)
        for _ in range(100):
            obs, _, _, truncated, info = env.step(act(obs))
            if truncated:
                break
        wins += bool(info["is_success"])
    env.close()
    return wins / episodes


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="cube")
    parser.add_argument("--steps", type=int, default=60_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--collision", default="coacd")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/learning-check")
    return parser


def _plot(rows: list[dict[str, float]], zero: float, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot([r["env_steps"] for r in rows], [r["success"] for r in rows], marker="o", label="DDPG+HER (ours)")
    ax.axhline(zero, color="gray", ls="--", label="zero action")
    ax.set(xlabel="env steps", ylabel="last-step success", title=title, ylim=(-0.02, 1.02))
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    """Train, evaluate every ``--eval-every`` steps, write the curve."""
    import torch

    from baselines.configs import BUDGETS
    from baselines.cycle import CycleTrainer
    from baselines.train import make_model, make_vec_env, reward_function

    args = _parser().parse_args()
    envelope.mark_start()
    torch.set_num_threads(1)
    config = BUDGETS["short"].configs["oracle"].replace(collision=args.collision, device="cpu")
    env = make_vec_env("oracle", [args.object], config, args.seed, env=easy_env())
    model = make_model("oracle", env, config, seed=args.seed)
    reward = reward_function([args.object], easy_env().replace(collision=args.collision))
    trainer = CycleTrainer(model, env, [args.object], config, reward, seed=args.seed)

    def policy(obs: dict[str, np.ndarray]) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    zero = success_rate(args.object, lambda o: np.zeros(20), args.eval_episodes, args.collision)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [
        {
            "env_steps": 0,
            "success": success_rate(args.object, policy, args.eval_episodes, args.collision),
            "zero_policy": zero,
            "seconds": 0.0,
        }
    ]
    start = time.perf_counter()
    while trainer.env_steps < args.steps:
        trainer.run(min(args.steps, trainer.env_steps + args.eval_every))
        rate = success_rate(args.object, policy, args.eval_episodes, args.collision)
        rows.append(
            {
                "env_steps": trainer.env_steps,
                "success": rate,
                "zero_policy": zero,
                "seconds": time.perf_counter() - start,
            }
        )
        print(rows[-1], flush=True)
    env.close()
    with (out / "curve.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    envelope.write_result(out / "run.json", {"args": vars(args), "rows": rows})
    _plot(
        rows,
        zero,
        f"easy {args.object}: {config.rollouts_per_cycle} episodes/cycle, replay ratio {config.replay_ratio}",
        out / "curve.png",
    )


if __name__ == "__main__":
    main()
