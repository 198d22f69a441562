"""Training throughput: env steps/s of the full cycle (collection + updates) and the learner's samples/s alone.

Measures, in one run on one machine:

- ``loop``: the trainer's cycles (``baselines.cycle``) for the oracle (cube) and multi-task (``--objects``)
  variants at ``paper`` networks (3 x 768, replay ratio 22.966, batch 256 per object) and ``short`` networks
  (3 x 256), with a CPU-sized cycle (``--rollouts`` episodes per object per cycle): env steps/s over the timed
  cycles after one warm-up cycle, and its parts (collection steps/s, learner samples/s);
- ``learner``: updates alone on buffers filled with synthetic episodes, paper networks: one batch of 256
  (oracle) and 85 x 256 (the paper's multi-task update), samples/s;
- ``collection`` (with ``--collection``): collection alone at paper networks on ``--collect-envs`` cube envs;
- ``--projection``: only the paper-scale parts and the projected wall time of a 40M-step oracle and a 200M-step
  multi-task run (``bench_gpu_paper_scale.sh`` runs it on a GPU machine).

    python -m benchmarks.bench_train_throughput --collection --collect-envs 8 --out train_throughput.json

The comparison with the SB3 ``learn`` trainer that the cycle trainer replaced is
``python -m benchmarks.studies.sb3_learn_throughput``.

Env steps/s do not depend on the cycle size once the cycle is whole episodes: the learner's work per env
step is the replay ratio (``replay_ratio`` samples per collected transition) whatever the rollouts per cycle.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import numpy as np

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)
from benchmarks import envelope


def sized_config(size: str, variant: str, n_objects: int, rollouts: int, device: str, envs: int | None = None):
    """``paper`` or ``short`` networks and replay ratio; ``rollouts`` episodes per object per cycle."""
    from baselines.configs import BUDGETS

    config = BUDGETS[size].configs[variant].replace(collision="convex_hull", device=device)
    num_envs = envs or rollouts * n_objects
    return config.replace(rollouts_per_cycle=rollouts * n_objects, num_envs=num_envs)


def measure_loop(variant: str, objects: list[str], config: Any, cycles: int) -> dict[str, Any]:
    """Full cycles (collection + updates): env steps/s after one warm-up cycle, and the parts."""
    from baselines.cycle import CycleTrainer, resolve_device
    from baselines.train import make_model, make_vec_env, reward_function, training_env

    device = resolve_device(config.device)
    env = make_vec_env(variant, objects, config, seed=0)
    try:
        model = make_model(variant, env, config, seed=0, device=str(device))
        trainer = CycleTrainer(model, env, objects, config, reward_function(objects, training_env(config)), seed=0)
        trainer.cycle()  # warm-up: fills the buffers, first allocations
        cpu = time.process_time()
        stats = [trainer.cycle() for _ in range(cycles)]
        cpu_seconds = time.process_time() - cpu
    finally:
        env.close()
    steps = trainer.steps_per_cycle * cycles
    collect, update = sum(s.collect_s for s in stats), sum(s.update_s for s in stats)
    samples = trainer.updates * config.batch_per_object * len(objects) * cycles
    return {
        "variant": variant,
        "objects": len(objects),
        "device": str(device),
        "hidden": list(config.hidden),
        "rollouts_per_cycle": config.rollouts_per_cycle,
        "num_envs": config.num_envs,
        "updates_per_cycle": trainer.updates,
        "env_steps_per_s": steps / (collect + update),
        "collection_steps_per_s": steps / collect,
        "learner_samples_per_s": samples / update,
        "env_steps_per_cpu_s": steps / cpu_seconds,
        "timed_env_steps": steps,
    }


def measure_learner(n_objects: int, hidden: tuple[int, ...], batch: int, updates: int, device: str) -> dict[str, Any]:
    """Updates alone (sampling, normalising, losses, steps) on synthetic episodes of ``n_objects`` objects."""
    from baselines.cycle import CycleTrainer, resolve_device
    from baselines.train import budget_config, make_model, make_vec_env, reward_function
    from dexbench.env_settings import EnvSettings
    from dexbench.objects import objects_of

    names = list(objects_of("train"))[:n_objects] if n_objects > 1 else ["cube"]
    config = budget_config("paper", "oracle").replace(
        hidden=hidden,
        batch_per_object=batch,
        num_envs=1,
        rollouts_per_cycle=1,
        collision="convex_hull",
        device=device,
        buffer_per_object=2_000,
    )
    env = make_vec_env("oracle", ["cube"], config, seed=0)
    env.dexbench_objects = (names[0],)
    try:
        model = make_model("oracle", env, config, seed=0, device=str(resolve_device(device)))
        trainer = CycleTrainer(
            model, env, names, config, reward_function(["cube"], EnvSettings(collision="convex_hull")), seed=0
        )
        _fill_synthetic(trainer, episodes_per_object=20)
        trainer._set_train(True)
        trainer.update()
        _sync(trainer.device)
        start = time.perf_counter()
        for _ in range(updates):
            trainer.update()
        _sync(trainer.device)
        seconds = time.perf_counter() - start
    finally:
        env.close()
    return {
        "objects": n_objects,
        "batch_per_object": batch,
        "hidden": list(hidden),
        "device": str(trainer.device),
        "updates": updates,
        "seconds_per_update": seconds / updates,
        "samples_per_s": updates * batch * n_objects / seconds,
    }


def _fill_synthetic(trainer: Any, episodes_per_object: int) -> None:
    """Random episodes in every object's buffer and normaliser statistics (what the learner needs to run)."""
    rng = np.random.default_rng(0)
    n, horizon, arrays = trainer.replay.n_objects, trainer.horizon, trainer.replay.arrays
    count = n * episodes_per_object
    quat = rng.normal(size=(count, horizon + 1, 4)).astype(np.float32)
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    episodes = {
        "obs": rng.normal(size=(count, horizon + 1, arrays["obs"].shape[-1])).astype(np.float32),
        "ag": quat,
        "g": quat[:, :horizon].copy(),
        "actions": rng.uniform(-1, 1, (count, horizon, arrays["actions"].shape[-1])).astype(np.float32),
    }
    trainer.replay.store(np.repeat(np.arange(n), episodes_per_object), episodes)
    trainer.update_normalizer(episodes)


def _sync(device: Any) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize()


def project(collect_rate: float, oracle_learner: float, multitask_learner: float) -> dict[str, Any]:
    """Wall time of a 40M-step oracle and a 200M-step multi-task run at the paper's cycle, from measured parts.

    Collection and updates run one after the other (as the original): wall = steps / collection rate +
    steps * (samples per env step) / learner samples/s, with samples per env step from the paper's cycle
    (oracle: 3812 x 256 per 42,500 steps; multi-task: 44 x 85 x 256 per 42,500 steps).
    """
    from baselines.configs import BUDGETS

    out = {}
    for name, variant, n_objects, learner in (
        ("oracle_40M", "oracle", 1, oracle_learner),
        ("multitask_200M", "multitask", 85, multitask_learner),
    ):
        config = BUDGETS["paper"].configs[variant]
        per_cycle = config.rollouts_per_cycle * 100
        samples_per_step = config.updates_per_cycle(n_objects, 100) * config.batch_per_object * n_objects / per_cycle
        steps = config.total_env_steps
        collect_h, learn_h = steps / collect_rate / 3600, steps * samples_per_step / learner / 3600
        out[name] = {
            "env_steps": steps,
            "samples_per_env_step": samples_per_step,
            "collection_h": collect_h,
            "learner_h": learn_h,
            "total_h": collect_h + learn_h,
            "arithmetic": f"{steps:.3g} / {collect_rate:.0f} steps/s + {steps:.3g} x {samples_per_step:.2f} / "
            f"{learner:.0f} samples/s = {collect_h:.2f} h + {learn_h:.2f} h",
        }
    return out


def measure_collection(num_envs: int, passes: int, device: str) -> dict[str, Any]:
    """Collection alone at paper networks on ``num_envs`` cube envs (subprocesses when cores allow)."""
    config = sized_config("paper", "oracle", 1, num_envs, device, envs=num_envs)
    from baselines.cycle import CycleTrainer, resolve_device
    from baselines.train import make_model, make_vec_env, reward_function
    from dexbench.env_settings import EnvSettings

    env = make_vec_env("oracle", ["cube"], config, seed=0)
    try:
        model = make_model("oracle", env, config, seed=0, device=str(resolve_device(device)))
        trainer = CycleTrainer(
            model, env, ["cube"], config, reward_function(["cube"], EnvSettings(collision="convex_hull")), seed=0
        )
        trainer._one_pass()
        start, cpu = time.perf_counter(), time.process_time()
        for _ in range(passes):
            trainer._one_pass()
        seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu
    finally:
        env.close()
    steps = num_envs * 100 * passes
    return {
        "num_envs": num_envs,
        "device": str(trainer.device),
        "collection_steps_per_s": steps / seconds,
        "collection_steps_per_cpu_s": steps / cpu_seconds,
    }


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"))
    parser.add_argument("--sizes", nargs="+", default=["paper", "short"], choices=("paper", "short"))
    parser.add_argument("--objects", nargs="+", default=["cube", "mug", "dice"], help="multi-task objects")
    parser.add_argument("--rollouts", type=int, default=2, help="episodes per object per cycle")
    parser.add_argument("--cycles", type=int, default=4, help="timed cycles per configuration")
    parser.add_argument("--learner-updates", type=int, default=20)
    parser.add_argument("--projection", action="store_true", help="only the paper-scale parts and the projection")
    parser.add_argument("--collect-envs", type=int, default=16, help="envs of the collection measurement")
    parser.add_argument("--collect-passes", type=int, default=2)
    parser.add_argument("--tiny", action="store_true", help="tiny sizes (a CPU check of --projection)")
    parser.add_argument("--collection", action="store_true", help="also measure collection alone (--collect-envs)")
    parser.add_argument("--out", help="write the figures here (JSON)")
    return parser


def run_projection(args: argparse.Namespace) -> dict[str, Any]:
    """Collection and learner rates at paper size, and the projected wall times."""
    hidden, multitask_objects = ((64, 64), 4) if args.tiny else ((768, 768, 768), 85)
    collection = measure_collection(args.collect_envs, args.collect_passes, args.device)
    oracle = measure_learner(1, hidden, 256, args.learner_updates, args.device)
    multi = measure_learner(multitask_objects, hidden, 256, max(2, args.learner_updates // 4), args.device)
    doc = {"collection": collection, "learner_oracle": oracle, "learner_multitask": multi}
    doc["projection"] = project(collection["collection_steps_per_s"], oracle["samples_per_s"], multi["samples_per_s"])
    return doc


def run_matrix(args: argparse.Namespace) -> dict[str, Any]:
    """Loop rates (oracle, multi-task x sizes), the learner alone and, with ``--collection``, collection alone."""
    doc: dict[str, Any] = {"loop": [], "learner": []}
    for size in args.sizes:
        for variant, objects in (("oracle", ["cube"]), ("multitask", list(args.objects))):
            config = sized_config(size, variant, len(objects), args.rollouts, args.device)
            row = measure_loop(variant, objects, config, args.cycles) | {"size": size}
            doc["loop"].append(row)
            print(json.dumps(row), flush=True)
    for n_objects in (1, 85):
        row = measure_learner(
            n_objects, (768, 768, 768), 256, args.learner_updates if n_objects == 1 else 3, args.device
        )
        doc["learner"].append(row)
        print(json.dumps(row), flush=True)
    if args.collection:
        doc["collection"] = measure_collection(args.collect_envs, args.collect_passes, args.device)
        print(json.dumps(doc["collection"]), flush=True)
    return doc


def main() -> None:
    """Run the measurements and print / write them."""
    import torch

    args = _parser().parse_args()
    envelope.mark_start()
    torch.set_num_threads(1 if args.device == "cpu" else max(1, (os.cpu_count() or 2) // 4))
    meta = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "command": " ".join(sys.argv),
    }
    doc = meta | (run_projection(args) if args.projection else run_matrix(args))
    if "projection" in doc:
        for name, row in doc["projection"].items():
            print(f"{name}: {row['arithmetic']} = {row['total_h']:.2f} h")
    if args.out:
        envelope.write_result(args.out, doc)


if __name__ == "__main__":
    main()
