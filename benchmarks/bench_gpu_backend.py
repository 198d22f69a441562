"""The warp backend's rates: physics steps/s and env steps/s at 1k, 4k and 8k worlds of the Train mix.

Run: ``benchmarks/bench_gpu_backend.sh`` (one GPU, at most 8 minutes) or ``--tiny`` on Warp's CPU device (a few
worlds, a few steps: a smoke run, labelled as such in the result, not a GPU figure).

Per world count N (one ``DexHandVectorEnv(objects="train", backend="warp")``, the model built once for the whole
split, uniform object draws at every reset, random actions uniform in [-1, 1], ``NextStep`` autoreset):

- ``first_reset_s``: the first reset (kernel loads or compiles, model upload, N placements, the settle);
- ``env_steps_per_s``: N x steps / wall time of ``steps`` env steps, the resets of ended episodes included
  (``steps`` exceeds the episode length, so every world resets once inside the timed window);
- ``physics_steps_per_s``: world-substeps the device ran in that window (control substeps and reset settles,
  frozen worlds included) / wall time; ``device_physics_steps_per_s``: ``n_substeps`` substeps of every world
  replayed back to back, no host work (the engine's ceiling on this device);
- ``data_bytes_per_world``: MuJoCo Warp ``Data`` arrays (contacts, constraints, state) over N;
  ``distinct_objects``: objects the worlds ran;
- ``collect_env_steps_per_s``: the cycle trainer's collection on the device end to end
  (``baselines.device_collection``: the reset of every world, then ``episode`` steps of the paper's 3 x 768
  actor with exploration noise on the device, the episode copied to the host once), N x episode / wall time, on
  the first 64 training objects (N must be a multiple of the object count; fewer objects for fewer worlds).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import benchmarks.defaults  # noqa: F401  (asset source, cache)
from benchmarks.envelope import mark_start, write_result

TINY = {"worlds": [4, 8], "steps": 3, "episode": 2, "settle": 3}
FULL = {"worlds": [1024, 4096, 8192], "steps": 60, "episode": 50, "settle": None}


def measure(n: int, steps: int, episode: int, settle: int | None, collision: str, device: str | None) -> dict[str, Any]:
    """One world count's figures (see the module doc)."""
    import warp as wp

    from dexbench.backends.warp import warp_options
    from dexbench.objects import objects_of
    from dexbench.vector.env import DexHandVectorEnv

    names = list(objects_of("train"))
    config = {} if settle is None else {"settle_steps": settle}
    with warp_options(device=device, objects=names):
        env = DexHandVectorEnv(
            num_envs=n, objects="train", collision=collision, backend="warp", max_episode_steps=episode, config=config
        )
    backend = env.backend
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    env.reset(seed=0)
    first_reset = time.perf_counter() - start
    counted = _count_substeps(backend)
    wp.synchronize()
    start = time.perf_counter()
    for _ in range(steps):
        env.step(rng.uniform(-1.0, 1.0, size=(n, 20)))
    wp.synchronize()
    wall = time.perf_counter() - start
    substeps = counted["world_substeps"]
    device_rate = _device_rate(backend, env.config.n_substeps)
    result = {
        "worlds": n,
        "steps": steps,
        "episode_steps": episode,
        "first_reset_s": round(first_reset, 3),
        "env_steps_per_s": round(n * steps / wall, 1),
        "physics_steps_per_s": round(substeps / wall, 1),
        "device_physics_steps_per_s": round(device_rate, 1),
        "data_bytes_per_world": round(backend.memory_per_world()),
        "nconmax_per_world": backend.nconmax,
        "njmax_per_world": backend.njmax,
        "distinct_objects": len(set(env.sub_env_objects)),
        "objects_in_model": len(backend.world.names),
        "pieces_per_world": backend.world.pieces,
        "model_builds": backend.builds,
        "device": backend.device,
    }
    env.close()
    result["collect_env_steps_per_s"] = round(_collect_rate(n, episode, settle, collision, device), 1)
    return result


def _collect_rate(n: int, episode: int, settle: int | None, collision: str, device: str | None) -> float:
    """Env steps/s of one device-collected pass of ``n`` worlds (see the module doc), after a warm-up pass."""
    import torch as th
    import warp as wp

    from baselines.configs import BUDGETS
    from baselines.cycle import CycleTrainer
    from baselines.train import make_model, make_vec_env, reward_function
    from dexbench.backends.warp import warp_options
    from dexbench.env_settings import EnvSettings
    from dexbench.objects import objects_of

    objects = list(objects_of("train"))[: min(64, n)]
    config = BUDGETS["paper"].configs["multitask"].replace(num_envs=n, rollouts_per_cycle=n, collision=collision)
    env_settings = EnvSettings(collision=collision, config={} if settle is None else {"settle_steps": settle})
    torch_device = "cuda" if th.cuda.is_available() and (device or "cuda").startswith("cuda") else "cpu"
    with warp_options(device=device, objects=objects):
        env = make_vec_env("multitask", objects, config, 0, env=env_settings, backend="warp", max_episode_steps=episode)
    try:
        model = make_model("multitask", env, config, seed=0, device=torch_device)
        trainer = CycleTrainer(
            model, env, objects, config, reward_function(objects, env_settings), seed=0, horizon=episode
        )
        trainer.collect_on_device()
        trainer._one_pass()  # warm-up: kernels, the CUDA graph, the model's first rows
        wp.synchronize()
        start = time.perf_counter()
        trainer._one_pass()
        return n * episode / (time.perf_counter() - start)
    finally:
        env.close()


def _count_substeps(backend: Any) -> dict[str, int]:
    """Count world-substeps the backend runs from now on (wraps its substep call)."""
    counter = {"world_substeps": 0}
    inner = backend._substeps

    def counted(nstep: int) -> None:
        counter["world_substeps"] += nstep * backend.num_envs
        inner(nstep)

    backend._substeps = counted
    return counter


def _device_rate(backend: Any, nstep: int, repeats: int = 3) -> float:
    """World-substeps/s of ``nstep`` substeps of every world, back to back (no host work in between)."""
    import warp as wp

    with wp.ScopedDevice(backend.device):
        backend._substeps(nstep)
        wp.synchronize()
        start = time.perf_counter()
        for _ in range(repeats):
            backend._substeps(nstep)
        wp.synchronize()
    return repeats * nstep * backend.num_envs / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, measure every world count, print a table, write ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiny", action="store_true", help="a few worlds on Warp's CPU device (smoke run)")
    parser.add_argument("--worlds", type=str, default=None, help="comma-separated world counts")
    parser.add_argument("--steps", type=int, default=None, help="timed env steps per world count")
    parser.add_argument("--collision", default="convex_hull", choices=("convex_hull", "coacd"))
    parser.add_argument("--device", default=None, help="Warp device (default: cuda:0 where present, else cpu)")
    parser.add_argument("--out", default=None, help="result JSON (benchmarks.envelope)")
    args = parser.parse_args(argv)
    preset = TINY if args.tiny else FULL
    worlds = [int(x) for x in args.worlds.split(",")] if args.worlds else preset["worlds"]
    steps = args.steps or preset["steps"]
    device = args.device or ("cpu" if args.tiny else None)
    mark_start()
    rows = []
    for n in worlds:
        rows.append(measure(n, steps, preset["episode"], preset["settle"], args.collision, device))
        r = rows[-1]
        print(
            f"N={n:6d}  env steps/s {r['env_steps_per_s']:10.1f}  physics steps/s {r['physics_steps_per_s']:12.1f}  "
            f"device-only {r['device_physics_steps_per_s']:12.1f}  first reset {r['first_reset_s']:7.2f} s  "
            f"data/world {r['data_bytes_per_world'] / 1024:.1f} KiB  objects {r['distinct_objects']}  "
            f"collection env steps/s {r['collect_env_steps_per_s']:10.1f}",
            flush=True,
        )
    label = (
        "tiny run on Warp's CPU device: a smoke run of the script, not a GPU figure"
        if args.tiny
        else f"full run on {rows[0]['device'] if rows else device}"
    )
    payload = {"label": label, "tiny": bool(args.tiny), "collision": args.collision, "split": "train", "rows": rows}
    if args.out:
        print(f"wrote {write_result(args.out, payload)}")


if __name__ == "__main__":
    main()
