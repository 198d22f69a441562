"""Learning check: does our DDPG+HER learn *some* DexRotate task within a CPU budget? (It can fail.)

Trains the single-object oracle (``baselines``' DexDDPG + HER, the ``short`` preset's networks) on
``DexRotateEasy-<object>-v0`` (start at yaw 0, goal yaw in [0.3, 0.5] rad) and, every ``--eval-every`` env
steps, measures the deterministic policy's last-step success over ``--eval-episodes`` fixed-seed episodes,
next to the all-zeros policy on the same episodes. Writes ``curve.csv`` and ``curve.png`` into ``--out``.

    python -m benchmarks.learning_check --object cube --steps 60000 --out runs/learning-check
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import benchmarks.conftest  # noqa: F401  (asset source / cache defaults)
import dexbench  # noqa: F401
from baselines.configs import BUDGETS
from baselines.train import make_model


def success_rate(env_id: str, act, episodes: int, collision: str) -> float:
    env = gym.make(env_id, collision=collision)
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


def main() -> None:
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="cube")
    parser.add_argument("--steps", type=int, default=60_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--collision", default="coacd")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/learning-check")
    args = parser.parse_args()
    torch.set_num_threads(1)
    env_id = f"DexRotateEasy-{args.object}-v0"
    config = BUDGETS["short"].configs["oracle"].replace(collision=args.collision, learning_starts=1000)
    vec = DummyVecEnv([lambda: gym.make(env_id, collision=args.collision)])
    vec.seed(args.seed)
    model = make_model("oracle", vec, config, seed=args.seed)
    zero = success_rate(env_id, lambda o: np.zeros(20), args.eval_episodes, args.collision)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [{"env_steps": 0, "success": success_rate(env_id, lambda o: model.predict(o, deterministic=True)[0],
                                                     args.eval_episodes, args.collision), "zero_policy": zero,
             "seconds": 0.0}]  # fmt: skip
    start = time.perf_counter()
    while model.num_timesteps < args.steps:
        model.learn(args.eval_every, reset_num_timesteps=False)
        rate = success_rate(env_id, lambda o: model.predict(o, deterministic=True)[0], args.eval_episodes,
                            args.collision)  # fmt: skip
        rows.append({"env_steps": model.num_timesteps, "success": rate, "zero_policy": zero,
                     "seconds": time.perf_counter() - start})  # fmt: skip
        print(rows[-1], flush=True)
    with (out / "curve.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot([r["env_steps"] for r in rows], [r["success"] for r in rows], marker="o", label="DDPG+HER (ours)")
    ax.axhline(zero, color="gray", ls="--", label="zero action")
    ax.set(xlabel="env steps", ylabel="last-step success", title=env_id, ylim=(-0.02, 1.02))
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "curve.png", dpi=120)


if __name__ == "__main__":
    main()
