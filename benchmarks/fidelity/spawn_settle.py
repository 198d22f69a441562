"""Spawn pose, what follows: the object's motion after the 10 zero-action settle steps, original vs dexbench.

Usage: ``python -m benchmarks.fidelity.spawn_settle [--resets 12] [--objects NAME ...] [--per-object]
[--original GEOMETRY_DEX] [--python PY]``.

Original (gym 0.17.3 ``manipulate.py`` lines 156-203): the object body (origin = mesh origin) at (1, 0.87, 0.2) plus
N(0, 5 mm) noise per axis, a uniform yaw about that origin, then 10 steps of ``n_substeps=20`` with zero action
(``ctrl`` = the centre of each actuator's range), no penetration check; the reset is redone while the origin ends below
z = 0.04. It runs on the original's engine lineage: each object's own ``manipulate_<name>.xml``, unchanged, on
mujoco 2.3.7 (``benchmarks.fidelity.original_engine``: its venv and its copy of geometry-dex, ``--original`` or
``$GEOMETRY_DEX_REPO``). dexbench: ``reset(seed=i)`` of ``DexRotateEnv`` in ``convex_hull`` mode. Both read the
object's speed at the first observation (after the settle steps) and whether it has dropped (centre of mass below
0.1 m, dexbench's rule) or would be redone by the original.
"""

from __future__ import annotations

import argparse

import numpy as np

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)
from benchmarks.fidelity._scene import manifest_objects
from dexbench.envs.hand_env import DexRotateEnv
from dexbench.layout import obs_slice

_LINVEL, _ANGVEL = obs_slice("object_linvel"), obs_slice("object_angvel")


def original_resets(
    names: list[str],
    resets: int,
    seed: int,
    original: str | None,
    python: str | None,
) -> dict[str, np.ndarray]:
    """Per object and reset: (linear speed m/s, angular speed rad/s, dropped, redone) on the original's engine."""
    from benchmarks.fidelity.original_engine import run_engine

    rows, _ = run_engine(names, yaws=0, settle_resets=resets, seed=seed, original=original, python=python)
    return {name: np.asarray(rows[name]["settle"]) for name in names}


def dexbench_resets(name: str, resets: int) -> np.ndarray:
    """Per reset: (linear speed, angular speed, dropped, 0) at dexbench's first observation."""
    env = DexRotateEnv(name, collision="convex_hull")
    out = np.empty((resets, 4))
    for i in range(resets):
        obs, info = env.reset(seed=i)
        o = obs["observation"]
        out[i] = (np.linalg.norm(o[_LINVEL]), np.linalg.norm(o[_ANGVEL]), info["dropped"], 0.0)
    env.close()
    return out


def summary(rows: dict[str, tuple[np.ndarray, np.ndarray]]) -> list[str]:
    """Summary lines: per-object median speeds, and the share of dropped / redone resets."""
    lines = [f"objects: {len(rows)}, resets per object: {len(next(iter(rows.values()))[0])}"]
    for label, index in (("original", 0), ("dexbench", 1)):
        data = np.stack([r[index] for r in rows.values()])  # objects x resets x 4
        speed = np.median(data[:, :, 0], axis=1)
        spin = np.median(data[:, :, 1], axis=1)
        fastest = list(rows)[int(np.argmax(speed))]
        spinner = list(rows)[int(np.argmax(spin))]
        lines.append(
            f"{label}: first-observation speed, per-object median: median {np.median(speed):.3f} m/s, max"
            f" {speed.max():.3f} m/s ({fastest}), > 0.1 m/s for {int((speed > 0.1).sum())} objects; angular: median"
            f" {np.median(spin):.2f} rad/s, max {spin.max():.2f} rad/s ({spinner});"
            f" dropped {data[:, :, 2].mean():.1%} of resets"
            + (
                f", redone by the original's z > 0.04 check {data[:, :, 3].mean():.1%}, so the episode starts with the"
                f" object off the hand {(data[:, :, 2] * (1 - data[:, :, 3])).mean():.1%}"
                if index == 0
                else ""
            )
        )
    return lines


def main() -> None:
    """Measure and print."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    entries = manifest_objects()
    parser.add_argument("--objects", nargs="+", default=sorted(entries), metavar="NAME")
    parser.add_argument("--resets", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--per-object", action="store_true")
    parser.add_argument("--original", help="geometry-dex clone or git dir (default $GEOMETRY_DEX_REPO)")
    parser.add_argument("--python", help="a mujoco 2.3.7 interpreter (default: make_original_venv.sh's venv)")
    args = parser.parse_args()
    unknown = sorted(set(args.objects) - set(entries))
    if unknown or args.resets < 1:
        parser.error(f"unknown objects {unknown}" if unknown else "--resets must be >= 1")
    original = original_resets(list(args.objects), args.resets, args.seed, args.original, args.python)
    rows = {n: (original[n], dexbench_resets(n, args.resets)) for n in args.objects}
    if args.per_object:
        for name, (orig, ours) in sorted(rows.items(), key=lambda kv: -np.median(kv[1][0][:, 0])):
            print(
                f"{name:24s} original {np.median(orig[:, 0]):.3f} m/s (dropped {orig[:, 2].mean():.0%}),"
                f" dexbench {np.median(ours[:, 0]):.3f} m/s (dropped {ours[:, 2].mean():.0%})"
            )
    print("\n".join(summary(rows)))


if __name__ == "__main__":
    main()
