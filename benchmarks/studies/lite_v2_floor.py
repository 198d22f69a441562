"""Lite v2 pilot, criterion 1: the shape-blind floor of candidate Lite settings.

A uniformly random policy's any-step success (the object within the success threshold of the goal at some step
of the episode) on the 29 held-out objects, for each candidate setting of ``benchmarks.studies.lite_v2_pilot``:
the episodes are the protocol's (``episode_seed(object, e)``) and the random actions are seeded per episode.

    python -m benchmarks.studies.lite_v2_floor [--episodes 4] [--out baselines/results/lite_v2_pilot/floor.json]
"""

from __future__ import annotations

import argparse
import json
import time
import zlib
from pathlib import Path

import gymnasium as gym
import numpy as np

import dexbench
from benchmarks.studies.lite_v2_pilot import CANDIDATES
from dexbench.eval.protocol import episode_seed
from dexbench.objects import TEST_OBJECTS


def any_step_success(name: str, env_kwargs: dict, episodes: int, steps: int = 100) -> tuple[int, int]:
    """(any-step successes, last-step successes) of a uniform random policy over ``episodes`` of ``name``."""
    env = gym.make(dexbench.env_id(name), **env_kwargs)
    any_hits = last_hits = 0
    for e in range(episodes):
        env.reset(seed=episode_seed(name, e))
        rng = np.random.default_rng(zlib.crc32(f"random:{name}:{e}".encode()))
        hit = False
        for _ in range(steps):
            _, _, _, _, info = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
            hit = hit or bool(info["is_success"])
        any_hits += hit
        last_hits += bool(info["is_success"])
    env.close()
    return any_hits, last_hits


def main() -> None:  # noqa: D103
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--candidates", nargs="*", default=list(CANDIDATES))
    parser.add_argument("--out", type=Path, default=Path("baselines/results/lite_v2_pilot/floor.json"))
    args = parser.parse_args()
    gym.register_envs(dexbench)
    out = json.loads(args.out.read_text()) if args.out.exists() else {}
    for cand in args.candidates:
        if cand in out and out[cand]["episodes_per_object"] == args.episodes:
            continue
        start = time.perf_counter()
        per_object = {n: any_step_success(n, CANDIDATES[cand], args.episodes) for n in TEST_OBJECTS}
        total = args.episodes * len(TEST_OBJECTS)
        out[cand] = {
            "env_kwargs": CANDIDATES[cand],
            "episodes_per_object": args.episodes,
            "any_step_success": sum(a for a, _ in per_object.values()) / total,
            "last_step_success": sum(b for _, b in per_object.values()) / total,
            "per_object_any_step": {n: a for n, (a, _) in per_object.items()},
            "wall_s": round(time.perf_counter() - start, 1),
        }
        print(f"{cand}: any-step {out[cand]['any_step_success']:.3f}, last-step {out[cand]['last_step_success']:.3f}")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
