"""Spawn pose: hand-object penetration at the original spawn vs dexbench's, over the 114 objects.

Usage: ``python -m benchmarks.fidelity.spawn_penetration [--yaws 36] [--objects NAME ...] [--per-object]
[--after-reset SEEDS [--hand leap]]``.

The original engine's figure is the committed table ``results/original_engine.json``: mujoco 2.3.7 compiling
geometry-dex's own XMLs, the object at its XML pose turned by 36 yaws (``python -m
benchmarks.fidelity.original_engine``). The rebuild below is kept beside it: it reads shallower than the original
engine for some objects (sugar_box 27.3 mm against 37.3 mm), so the engine's table is the reference.

Original (geometry-dex XMLs + gym 0.17.3 ``ManipulateEnv._reset_sim``): the object body, whose origin is the mesh
file's origin, sits at (1, 0.87, 0.2); the initial yaw is applied to that body, so the object turns about the mesh
origin, not its centre of mass; it collides as MuJoCo's convex hull of the whole scaled mesh. Here that scene is
rebuilt from the source STLs (``$DEXBENCH_ASSET_SOURCE``) and the manifest (mesh_scale, geom_euler) with the same
hand model, and the deepest hand-object contact is read after ``mj_forward`` at ``--yaws`` evenly spaced yaws
(the nominal position, before the N(0, 5 mm) noise). dexbench: the same measurement at its nominal spawn (centre of
mass above the palm, before ``_place_object`` lifts anything deeper than ``max_penetration``).

``--after-reset SEEDS``: instead, dexbench's reset contract on ``--hand`` (default ``shadow``): the penetration
in the state ``reset`` returns (after placement, the settle steps and the acceptance check), for both task
families and seeds ``0..SEEDS-1``, the attempts the acceptance rejects (a drop during the settle, a deep rest),
the most attempts one reset took, and the resets that ran out of attempts (``ResetError``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import mujoco
import numpy as np

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)
from benchmarks.fidelity._scene import deepest_penetration, manifest_objects, mesh_root, original_scene
from dexbench.rotations import yaw_quat
from dexbench.scene_cache import object_model
from dexbench.tasks.rotate import RotateConfig

ENGINE_TABLE = Path(__file__).resolve().parent / "results" / "original_engine.json"


def engine_penetration() -> dict[str, float]:
    """The original engine's spawn penetration per object (m, max over its yaws), from the committed table."""
    objects = json.loads(ENGINE_TABLE.read_text())["result"]["objects"]
    return {name: float(row["spawn_penetration_max"]) for name, row in objects.items()}


def penetrations(model: mujoco.MjModel, qpos_adr: int, pos: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """Deepest penetration (m) of the object body at ``pos`` for each yaw (hand at its initial pose)."""
    data = mujoco.MjData(model)
    body = model.body("object").id
    out = np.empty(len(yaws))
    for i, yaw in enumerate(yaws):
        mujoco.mj_resetData(model, data)
        data.qpos[qpos_adr : qpos_adr + 7] = np.concatenate([pos, yaw_quat(yaw)])
        mujoco.mj_forward(model, data)
        out[i] = deepest_penetration(model, data, body)
    return out


def measure_object(name: str, entry: dict, yaws: np.ndarray, collision: str) -> dict[str, float]:
    """Original and dexbench spawn penetration (max over yaws, m) and the original's COM offset (m)."""
    model = original_scene(entry, mesh_root())
    adr = int(model.joint("object:joint").qposadr[0])
    orig = penetrations(model, adr, np.asarray(model.body("object").pos), yaws)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = model.body("object").id
    com_offset = data.xipos[body] - data.xpos[body]
    ours_model = object_model(name, collision)
    ours_adr = int(ours_model.model.joint("object:joint").qposadr[0])
    spawn = ours_model.geometry.spawn_position(RotateConfig().spawn_clearance, ours_model.hand.palm_point)
    ours = penetrations(ours_model.model, ours_adr, np.asarray(spawn), yaws)
    return {
        "engine_max": engine_penetration()[name],
        "original_max": float(orig.max()),
        "original_share": float((orig > 0.001).mean()),
        "com_offset_xy": float(np.hypot(com_offset[0], com_offset[1])),
        "dexbench_max": float(ours.max()),
    }


def summary(rows: dict[str, dict[str, float]]) -> list[str]:
    """Lines of the summary over all measured objects."""
    orig = np.array([r["original_max"] for r in rows.values()])
    engine = np.array([r["engine_max"] for r in rows.values()])
    engine_worst = max(rows, key=lambda n: rows[n]["engine_max"])
    ours = np.array([r["dexbench_max"] for r in rows.values()])
    offset = np.array([r["com_offset_xy"] for r in rows.values()])
    worst = max(rows, key=lambda n: rows[n]["original_max"])
    far = max(rows, key=lambda n: rows[n]["com_offset_xy"])
    return [
        f"objects: {len(rows)}",
        f"original engine (mujoco 2.3.7, the original XMLs): penetrating (> 1 mm at some yaw)"
        f" {int((engine > 0.001).sum())}, > 15 mm {int((engine > 0.015).sum())};"
        f" max {engine.max() * 1e3:.1f} mm ({engine_worst})",
        f"original scene rebuilt on mujoco 4: penetrating (> 1 mm at some yaw) {int((orig > 0.001).sum())}, any contact"
        f" {int((orig > 0).sum())}; max {orig.max() * 1e3:.1f} mm ({worst}), median of per-object max"
        f" {np.median(orig) * 1e3:.2f} mm",
        f"dexbench nominal spawn: penetrating (> 1 mm) {int((ours > 0.001).sum())}, max {ours.max() * 1e3:.2f} mm"
        " (the env then lifts anything deeper than max_penetration = 1 mm)",
        f"original COM offset from the mesh origin (xy, the radius the COM swings through as the yaw is applied):"
        f" median {np.median(offset) * 1e3:.1f} mm, max {offset.max() * 1e3:.1f} mm ({far}),"
        f" > 5 mm for {int((offset > 0.005).sum())}",
    ]


def after_reset(names: list[str], seeds: int, collision: str, hand: str = "shadow") -> list[str]:
    """dexbench's reset contract on ``hand`` (both task families, ``seeds`` seeds per object): summary lines."""
    from dexbench.envs import reset_stages as stages
    from dexbench.envs.hand_env import DexHandEnv, ResetError

    accept, calls = stages.settled, [0, 0]

    def counting(*args: object) -> bool:
        ok = accept(*args)  # type: ignore[arg-type]
        calls[0], calls[1] = calls[0] + 1, calls[1] + (not ok)
        return ok

    stages.settled = counting
    lines = []
    try:
        for task in ("rotate", "reorient"):
            depth: dict[str, float] = {}
            calls[:] = [0, 0]
            failed, most = [], (0, "")
            for name in names:
                env = DexHandEnv(name, collision=collision, task=task, hand=hand)
                for seed in range(seeds):
                    before = calls[0]
                    try:
                        env.reset(seed=seed)
                    except ResetError:
                        failed.append(f"{name}/{seed}")
                        continue
                    most = max(most, (calls[0] - before, f"{name}/{seed}"))
                    depth[f"{name}/{seed}"] = stages.penetration_depth(env.data, env.object_indices.geoms)
                env.close()
            values = np.array(list(depth.values()))
            worst = max(depth, key=depth.get)
            shown = f" ({', '.join(failed[:5])})" if failed else ""
            lines.append(
                f"{hand} {task}: {values.size + len(failed)} resets, after reset > 1 mm {int((values > 0.001).sum())},"
                f" > 0.8 mm {int((values > 0.0008).sum())}, max {values.max() * 1e3:.3f} mm ({worst});"
                f" attempts rejected (dropped, or resting too deep) {calls[1]} of {calls[0]}, at most {most[0]} for"
                f" one reset ({most[1]}); out of attempts {len(failed)}{shown}"
            )
    finally:
        stages.settled = accept
    return lines


def main() -> None:
    """Measure and print the summary (and optionally one line per object)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    entries = manifest_objects()
    parser.add_argument("--objects", nargs="+", default=sorted(entries), metavar="NAME")
    parser.add_argument("--yaws", type=int, default=36)
    parser.add_argument(
        "--collision",
        default="convex_hull",
        choices=["convex_hull", "coacd"],
        help="dexbench collision mode to compare against",
    )
    parser.add_argument("--per-object", action="store_true")
    parser.add_argument("--after-reset", type=int, metavar="SEEDS", help="measure the state reset returns instead")
    parser.add_argument("--hand", default="shadow", help="the hand of --after-reset (dexbench.HANDS)")
    args = parser.parse_args()
    unknown = sorted(set(args.objects) - set(entries))
    if unknown or args.yaws < 1:
        parser.error(f"unknown objects {unknown}" if unknown else "--yaws must be >= 1")
    if args.after_reset:
        print("\n".join(after_reset(args.objects, args.after_reset, args.collision, args.hand)))
        return
    yaws = np.linspace(-math.pi, math.pi, args.yaws, endpoint=False)
    rows = {name: measure_object(name, entries[name], yaws, args.collision) for name in args.objects}
    if args.per_object:
        for name, r in sorted(rows.items(), key=lambda kv: -kv[1]["original_max"]):
            print(
                f"{name:24s} engine {r['engine_max'] * 1e3:6.2f} mm, rebuilt {r['original_max'] * 1e3:6.2f} mm"
                f" ({r['original_share']:.0%} of yaws > 1 mm)"
                f"  dexbench {r['dexbench_max'] * 1e3:5.2f} mm  COM offset {r['com_offset_xy'] * 1e3:5.1f} mm"
            )
    print("\n".join(summary(rows)))


if __name__ == "__main__":
    main()
