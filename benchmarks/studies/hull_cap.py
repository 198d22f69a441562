"""Is the 64-vertex cap on convex pieces worth it? Geometric cost vs step-time gain, per object.

For each object: CoACD's pieces (default pipeline params) and the full mesh's convex hull, each uncapped and
capped at ``--cap`` vertices (farthest-point sampling + re-hull, as the pipeline does). Geometric cost: the
volume the cap loses (% of the uncapped volume) and the max surface deviation (largest distance from an
uncapped hull's vertices to the capped hull, mm). Speed: wall time of ``--steps`` MuJoCo steps of the full
hand scene (object dropped on the palm, a fixed pseudo-random control) with capped vs uncapped pieces,
measured alternately ``--repeats`` times in one process, best of each (ratio = uncapped / capped). Run
(a few minutes for the default 20 objects)::

    DEXBENCH_ASSET_SOURCE=<meshes> DEXBENCH_ALLOW_UNVERIFIED=banana,stanford_bunny \
    python -m benchmarks.studies.hull_cap [--objects mug knife ...] [--cap 64] [--steps 2000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import trimesh

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)
from benchmarks.studies.coacd_threshold import _source_dir

SAMPLE = (
    "cube",
    "dice",
    "rubiks_cube",
    "mug",
    "banana",
    "knife",
    "small_marker",
    "large_marker",
    "pyramid",
    "can",
    "tuna_fish_can",
    "golf_ball",
    "orange",
    "lemon",
    "pear",
    "sugar_box",
    "wood_block",
    "foam_brick",
    "flashlight",
    "hammer",
)


def _mesh_and_pieces(name: str) -> tuple[object, trimesh.Trimesh, list[np.ndarray]]:
    import dexbench_assets as da
    from dexbench_assets.processing import coacd_pieces, load_mesh, repair_mesh

    req = da.request_for_object(name)
    path = _source_dir() / str(req.relpath)
    mesh = load_mesh(path.read_bytes(), str(path))
    mesh.apply_transform(np.diag([*req.mesh_scale, 1.0]))
    mesh, _ = repair_mesh(mesh, str(path))
    return req, mesh, coacd_pieces(mesh, da.PipelineParams())


def _cost(pieces: list[np.ndarray], cap: int) -> tuple[list[trimesh.Trimesh], list[trimesh.Trimesh], float, float]:
    """(uncapped hulls, capped hulls, volume lost %, max deviation mm)."""
    from dexbench_assets.processing import capped_hull

    full, capped = [], []
    for p in pieces:
        u, c = capped_hull(p, None), capped_hull(p, cap)
        if u is not None and c is not None:
            full.append(u)
            capped.append(c)
    lost = 100.0 * (1.0 - sum(c.volume for c in capped) / sum(u.volume for u in full))
    dev = 0.0
    for u, c in zip(full, capped, strict=True):
        if len(u.vertices) > len(c.vertices):
            _, dist, _ = trimesh.proximity.closest_point(c, u.vertices)
            dev = max(dev, float(np.max(dist)))
    return full, capped, lost, 1000.0 * dev


def _scene(req: object, hulls: list[trimesh.Trimesh]) -> mujoco.MjModel:
    """The hand scene with ``hulls`` as the object's collision pieces."""
    from dexbench.objects import get_object
    from dexbench.scene import ObjectGeometry, build_model
    from dexbench_assets.processing import write_binary_stl

    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for i, h in enumerate(hulls):
            paths.append(Path(tmp) / f"h{i}.stl")
            write_binary_stl(h, paths[-1])
        both = trimesh.util.concatenate(hulls)
        geom = ObjectGeometry(
            name=req.name,
            visual_mesh=paths[0],
            collision_meshes=tuple(paths),  # type: ignore[attr-defined]
            geom_euler=get_object(req.name).geom_euler,
            mass=0.1,  # type: ignore[attr-defined]
            center_of_mass=tuple(both.centroid),
            inertia=tuple(map(tuple, np.eye(3) * 1e-5)),
            bounds=tuple(map(tuple, both.bounds)),
        )
        return build_model(geom)


def _step_seconds(model: mujoco.MjModel, steps: int) -> float:
    """Wall seconds of ``steps`` steps from the initial state under a fixed pseudo-random control."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    controls = lo + (hi - lo) * (0.5 + 0.2 * rng.standard_normal((steps // 20 + 1, model.nu))).clip(0, 1)
    start = time.perf_counter()
    for k in range(steps):
        data.ctrl[:] = controls[k // 20]
        mujoco.mj_step(model, data)
    return time.perf_counter() - start


def _timed_pair(
    req: object, full: list[trimesh.Trimesh], capped: list[trimesh.Trimesh], steps: int, repeats: int
) -> tuple[float, float]:
    """Best-of-``repeats`` seconds of the uncapped and the capped scene, measured alternately."""
    models = (_scene(req, full), _scene(req, capped))
    best = [float("inf"), float("inf")]
    for _ in range(repeats):
        for k, model in enumerate(models):
            best[k] = min(best[k], _step_seconds(model, steps))
    return best[0], best[1]


def study(name: str, cap: int, steps: int, repeats: int) -> dict[str, object]:
    """All figures of one object."""
    req, mesh, pieces = _mesh_and_pieces(name)
    row: dict[str, object] = {"name": name, "pieces": len(pieces)}
    for label, parts in (("coacd", pieces), ("hull", [np.asarray(mesh.vertices)])):
        full, capped, lost, dev = _cost(parts, cap)
        t_full, t_cap = _timed_pair(req, full, capped, steps, repeats)
        row[label] = dict(
            verts=sum(len(h.vertices) for h in full),
            lost=lost,
            dev=dev,
            ratio=t_full / t_cap,
            us_full=1e6 * t_full / steps,
            us_cap=1e6 * t_cap / steps,
        )
    return row


def main() -> None:
    """Print the per-object table and the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=list(SAMPLE))
    parser.add_argument("--cap", type=int, default=64)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rows = [study(n, args.cap, args.steps, args.repeats) for n in args.objects]
    print(f"cap {args.cap}; us per step of the full scene (best of {args.repeats} x {args.steps} steps)")
    print("| object | pieces | what | verts uncapped | volume lost % | max dev mm | us uncapped | us capped | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        for label in ("coacd", "hull"):
            f = r[label]  # type: ignore[index]
            print(
                f"| {r['name']} | {r['pieces']} | {label} | {f['verts']} | {f['lost']:.2f} | {f['dev']:.2f} | "
                f"{f['us_full']:.0f} | {f['us_cap']:.0f} | {f['ratio']:.2f} |"
            )
    for label in ("coacd", "hull"):
        stats = {k: float(np.median([r[label][k] for r in rows])) for k in ("lost", "dev", "ratio")}  # type: ignore[index]
        worst = max(r[label]["dev"] for r in rows)  # type: ignore[index]
        print(
            f"median {label}: volume lost {stats['lost']:.2f}%, max dev {stats['dev']:.2f} mm (worst {worst:.2f}), "
            f"step time uncapped/capped {stats['ratio']:.2f}"
        )


if __name__ == "__main__":
    main()
