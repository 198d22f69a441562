"""Geometry learner update cost: the cached point feature at 128 points beside the same network fed a constant one.

One run, one process: three trainers on the Lite v2 budget's geometry network (3 x 256, one-output critic, the
track's 10 training objects, ``batch_per_object`` samples of each per update), each with buffers filled by one
collected cycle, timed update by update in turn:

- ``cached``: the frozen PointNet's feature stored with each step (``point_features="cached"``, 128 points,
  standardised): an update runs no PointNet;
- ``constant``: the architecture control (``point_features="constant"``): the same network, a constant feature;
- ``encoder``: the PointNet on the clouds of every batch (``point_features="encoder"``, 128 points, eval-mode
  batch norm), as before the cache.

    python -m benchmarks.bench_cached_features --updates 10 --out benchmarks/results/cached_features.json

Prints each way's seconds per update and the ratios to ``constant`` (the target: cached <= 1.5x).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch as th

from baselines.clouds import CloudPoser, run_settings
from baselines.configs import BUDGETS
from baselines.cycle import CycleTrainer
from baselines.train import make_model, make_vec_env, reward_function, training_env
from benchmarks import envelope
from dexbench.env_settings import EnvSettings
from dexbench.objects import LITE_TRAIN_OBJECTS

WAYS = {
    "cached": {"point_features": "cached", "feature_norm": True, "goal_pose": "fixed"},
    "constant": {"point_features": "constant"},
    "encoder": {"point_features": "encoder"},
}


def make_trainer(way: str, objects: list[str], batch: int, env: EnvSettings) -> CycleTrainer:
    """A Lite v2 geometry trainer of ``way`` whose buffers hold one collected cycle."""
    th.manual_seed(0)
    budget = BUDGETS["lite2"]
    base = budget.clean(budget.configs["geometry"]).replace(
        feature_norm=False, goal_pose="goal", point_features="encoder"
    )
    config = base.replace(num_envs=len(objects), rollouts_per_cycle=len(objects), batch_per_object=batch, **WAYS[way])
    cloud = run_settings(config)
    clouds = config.point_features != "constant"
    venv = make_vec_env("geometry", objects, config, seed=0, cloud=cloud, env=env)
    model = make_model("geometry", venv, config, seed=0, cloud=cloud)
    nets = model.policy.pointnets()
    for net in nets[1:]:
        net.load_state_dict(nets[0].state_dict())
    poser = CloudPoser(objects, cloud, config.collision, model.device) if clouds else None
    reward = reward_function(objects, training_env(config, env=env))
    trainer = CycleTrainer(model, venv, objects, config, reward, 0, poser)
    episodes, rows, _ = trainer.collect()
    trainer.replay.store(rows, episodes)
    trainer.update_normalizer(episodes)
    trainer.update_feature_stats(episodes)
    trainer._one_encoder = not trainer.cached and trainer._copies_of_one_encoder()
    trainer._set_train(True)
    return trainer


def main(argv: list[str] | None = None) -> int:
    """Time the three ways in turn on one process; print (and with ``--out`` write) seconds per update."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=10, help="timed updates per way")
    parser.add_argument("--batch", type=int, default=256, help="samples per object per update")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--objects", nargs="+", default=list(LITE_TRAIN_OBJECTS))
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if min(args.updates, args.batch, args.threads) < 1:
        parser.error("--updates, --batch and --threads must be >= 1")
    envelope.mark_start()
    th.set_num_threads(args.threads)
    trainers = {way: make_trainer(way, list(args.objects), args.batch, BUDGETS["lite2"].env) for way in WAYS}
    for trainer in trainers.values():
        trainer.update()  # warm-up
    seconds = dict.fromkeys(WAYS, 0.0)
    for _ in range(args.updates):
        for way, trainer in trainers.items():
            start = time.perf_counter()
            trainer.update()
            seconds[way] += time.perf_counter() - start
    for trainer in trainers.values():
        trainer.env.close()
    per_update = {way: s / args.updates for way, s in seconds.items()}
    ratios = {way: per_update[way] / per_update["constant"] for way in WAYS}
    for way in WAYS:
        print(f"{way:9s} {per_update[way]:.3f} s per update  ({ratios[way]:.2f}x constant)")
    result = {"args": vars(args), "num_points": 128, "seconds_per_update": per_update, "ratio_to_constant": ratios}
    if args.out:
        envelope.write_result(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
