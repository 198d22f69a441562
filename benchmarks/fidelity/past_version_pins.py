"""The numbers that pin a past env version: its object's body mass and a seeded 10-step trajectory digest.

Usage: ``python -m benchmarks.fidelity.past_version_pins [--ids DexRotate-mug-v0 ...] [--collision convex_hull]``.

Each id is reset with seed 0 and stepped with the fixed actions ``0.8 sin(0.7 i + 0.3 t)`` (joint ``i``, step
``t``); the digest is the sha256 prefix of the ten observations (float64). ``tests/test_past_versions.py`` pins
these figures. To check a version against the release that introduced it, run the same file with that release's
package first on the path and a cache of its own (it only needs ``gymnasium.make``)::

    DEXBENCH_HOME=$(mktemp -d) PYTHONPATH=<checkout of that release> python benchmarks/fidelity/past_version_pins.py \\
        --ids DexRotate-mug-v0

On mujoco 4.1.0, the current code and the releases of v0 and v1 give the same mass and digest for ``mug``, bit for
bit, on ``convex_hull`` and on ``coacd``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import warnings

import gymnasium as gym
import numpy as np

import dexbench  # noqa: F401  (registers the ids)

DEFAULT_IDS = ("DexRotate-mug-v0", "DexRotate-mug-v1", "DexRotate-mug-v2")


def pins(env_id: str, collision: str) -> dict[str, object]:
    """``{"id", "collision", "mass", "digest"}`` of one id (see the module doc)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gym.make(env_id, collision=collision)
    env.reset(seed=0)
    model = env.unwrapped.model
    mass = float(model.body_mass[model.body("object").id])
    digest = hashlib.sha256()
    for t in range(10):
        obs, *_ = env.step(np.sin(np.arange(20) * 0.7 + t * 0.3) * 0.8)
        digest.update(obs["observation"].astype(np.float64).tobytes())
    env.close()
    return {"id": env_id, "collision": collision, "mass": mass, "digest": digest.hexdigest()[:16]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ids", nargs="+", default=list(DEFAULT_IDS))
    parser.add_argument("--collision", default="convex_hull", choices=("convex_hull", "coacd"))
    args = parser.parse_args(argv)
    for env_id in args.ids:
        print(json.dumps(pins(env_id, args.collision)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
