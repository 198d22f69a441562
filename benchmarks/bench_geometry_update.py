"""Geometry-aware learner: updates/s with the frozen PointNet run once per batch vs the original's five passes.

One run, one process, the same trainer state for both: a geometry ``paper``-network trainer (3 x 768, 20-output
critic, train-mode batch norm, 128 points) on ``--objects`` with buffers filled by one collected cycle, then
``--updates`` timed updates of ``batch_per_object`` x objects samples each, alternating the two ways
(``shared``: ``CycleTrainer._encode_once``; ``five``: the critics, the actor loss and the targets each run
their own copy, as the original). The PointNet weights are one random encoder copied into the four networks,
as ``load_encoder_into`` does with a checkpoint.

    python -m benchmarks.bench_geometry_update --objects cube mug banana apple --updates 6

Prints updates/s and learner samples/s of each, and the ratio.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch as th

from baselines.clouds import CloudPoser, make_settings
from baselines.configs import BUDGETS
from baselines.cycle import CycleTrainer
from baselines.train import make_model, make_vec_env, reward_function, training_env
from benchmarks import envelope


def make_trainer(objects: list[str], batch: int, threads: int) -> CycleTrainer:
    """A paper-network geometry trainer whose buffers hold one collected cycle."""
    th.set_num_threads(threads)
    th.manual_seed(0)
    config = (
        BUDGETS["paper"]
        .configs["geometry"]
        .replace(
            num_envs=len(objects), rollouts_per_cycle=len(objects), batch_per_object=batch, collision="convex_hull"
        )
    )
    cloud = make_settings(config.num_points)
    env = make_vec_env("geometry", objects, config, seed=0, cloud=cloud)
    model = make_model("geometry", env, config, seed=0, cloud=cloud)
    nets = model.policy.pointnets()
    for net in nets[1:]:
        net.load_state_dict(nets[0].state_dict())
    poser = CloudPoser(objects, cloud, config.collision, model.device)
    trainer = CycleTrainer(model, env, objects, config, reward_function(objects, training_env(config)), 0, poser)
    episodes, rows, _ = trainer.collect()
    trainer.replay.store(rows, episodes)
    trainer.update_normalizer(episodes)
    return trainer


def main(argv: list[str] | None = None) -> int:
    """Time both ways on one trainer, alternating; print (and with ``--out`` write) the rates."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["cube", "mug", "banana", "apple"])
    parser.add_argument("--updates", type=int, default=6, help="timed updates per way")
    parser.add_argument("--batch", type=int, default=256, help="samples per object per update")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if min(args.updates, args.batch, args.threads) < 1:
        parser.error("--updates, --batch and --threads must be >= 1")
    envelope.mark_start()
    trainer = make_trainer(list(args.objects), args.batch, args.threads)
    shared_encode = trainer._encode_once
    seconds = {"shared": 0.0, "five": 0.0}
    trainer._one_encoder = trainer._copies_of_one_encoder()
    trainer._set_train(True)
    trainer.update()  # warm-up
    for _ in range(args.updates):
        for way in seconds:
            trainer._encode_once = shared_encode if way == "shared" else (lambda obs, nxt: None)
            start = time.perf_counter()
            trainer.update()
            seconds[way] += time.perf_counter() - start
    trainer.env.close()
    samples = args.batch * len(args.objects)
    rows = {
        way: {"updates_per_s": args.updates / s, "samples_per_s": args.updates * samples / s}
        for way, s in seconds.items()
    }
    ratio = rows["shared"]["updates_per_s"] / rows["five"]["updates_per_s"]
    for way, r in rows.items():
        print(f"{way:7} {r['updates_per_s']:8.3f} updates/s  {r['samples_per_s']:9.0f} samples/s")
    print(f"shared / five: {ratio:.2f}x ({len(args.objects)} objects x {args.batch}, {args.threads} torch threads)")
    if args.out is not None:
        envelope.write_result(args.out, {"args": vars(args) | {"out": str(args.out)}, "rows": rows, "ratio": ratio})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
