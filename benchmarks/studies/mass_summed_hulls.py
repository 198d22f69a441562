"""Mass of asset pipeline 1 (summed capped collision hulls) vs MuJoCo's legacy rule and today's pipeline.

For each of the 114 objects: the reference mass (a one-geom MJCF of the source STL with the manifest's
mesh scale, density 567, ``inertia="legacy"``: what the original gave MuJoCo 1.50), the mass the old
pipeline (v1) gave in ``convex_hull`` mode (567 x volume of the full mesh's hull capped at 64 vertices),
the v1 CoACD mass where a v1 CoACD entry is in ``--old-cache``, and the mass of today's entry. Also the
full hull's vertex count and the volume the 64-vertex cap loses. Run::

    DEXBENCH_HOME=<scratch cache> DEXBENCH_ASSET_SOURCE=<meshes> \
    DEXBENCH_ALLOW_UNVERIFIED=banana,stanford_bunny python -m benchmarks.studies.mass_summed_hulls \
    --old-cache <a cache with pipeline-1 entries>
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import mujoco
import numpy as np

import dexbench_assets as da
from dexbench_assets.processing import capped_hull, load_mesh, repair_mesh

OLD_CAP = 64
SHOWN = ("airplane", "wristwatch", "mug")


def reference(path: Path, scale: list[float]) -> tuple[float, np.ndarray]:
    """MuJoCo's legacy mass and sorted principal inertia of the scaled source STL at density 567."""
    xml = f"""<mujoco><asset><mesh name="m" file="{path}" scale="{" ".join(map(str, scale))}" inertia="legacy"/>
      </asset><worldbody><body><freejoint/><geom type="mesh" mesh="m" density="567"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return float(model.body_mass[1]), np.sort(model.body_inertia[1])


def old_hull_figures(path: Path, scale: list[float]) -> tuple[float, np.ndarray, int, float]:
    """(v1 convex_hull mass, its sorted principal inertia, full hull vertex count, volume the 64 cap loses)."""
    mesh = load_mesh(path.read_bytes(), str(path))
    mesh.apply_transform(np.diag([*scale, 1.0]))
    mesh, _ = repair_mesh(mesh, str(path))
    full, capped = capped_hull(mesh.vertices, None), capped_hull(mesh.vertices, OLD_CAP)
    assert full is not None and capped is not None
    inertia = np.sort(np.linalg.eigvalsh(567.0 * np.asarray(capped.moment_inertia)))
    return 567.0 * float(capped.volume), inertia, len(full.vertices), 1.0 - float(capped.volume) / float(full.volume)


def inertia_off(inertia: np.ndarray, ref: np.ndarray) -> float:
    """Largest relative deviation of the principal moments."""
    return float(np.max(np.abs(inertia / ref - 1.0)))


def old_coacd_masses(old_cache: Path | None) -> dict[str, float]:
    """Masses of v1 CoACD entries (default params) found in an old cache folder."""
    out: dict[str, float] = {}
    for meta in sorted(old_cache.glob("*/metadata.json")) if old_cache else []:
        md = json.loads(meta.read_text())
        if md.get("pipeline_version") == 1 and md.get("params", {}).get("collision") == "coacd":
            out[md["name"]] = float(md["mass"])
    return out


def main() -> None:
    """Print the per-object table of the off objects and the summary figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old-cache", type=Path, help="a cache holding v1 (old pipeline) entries")
    args = parser.parse_args()
    source = Path(os.environ["DEXBENCH_ASSET_SOURCE"])
    hull = da.PipelineParams(collision="convex_hull")
    old_coacd = old_coacd_masses(args.old_cache)
    rows = []
    for obj in da.load_manifest()["objects"]:
        path, scale = source / obj["mesh"], obj["mesh_scale"]
        ref, ref_inertia = reference(path, scale)
        old, old_inertia, hull_verts, cap_loss = old_hull_figures(path, scale)
        md = da.prepare(da.request_for_object(obj["name"]), hull, progress=False).metadata
        new_inertia = np.sort(np.linalg.eigvalsh(np.asarray(md["inertia"])))
        inertia = (inertia_off(old_inertia, ref_inertia), inertia_off(new_inertia, ref_inertia))
        new = float(md["mass"])
        rows.append((obj["name"], ref, old, old_coacd.get(obj["name"]), new, hull_verts, cap_loss, inertia))
    off = [r for r in rows if abs(r[2] / r[1] - 1) > 0.10]
    print("| object | legacy kg | v1 convex_hull kg (ratio) | v1 coacd kg | now kg |")
    print("|---|---|---|---|---|")
    for r in rows:
        if r in off or r[0] in SHOWN or r[3] is not None:
            coacd = f"{r[3]:.4f} ({r[3] / r[1]:.2f}x)" if r[3] is not None else "-"
            print(f"| {r[0]} | {r[1]:.4f} | {r[2]:.4f} ({r[2] / r[1]:.2f}x) | {coacd} | {r[4]:.4f} |")
    coacd_off = sum(1 for r in rows if r[3] is not None and abs(r[3] / r[1] - 1) > 0.10)
    print(
        f"\nobjects off > 10% vs legacy: v1 convex_hull {len(off)} of {len(rows)}; "
        f"v1 coacd {coacd_off} of {sum(r[3] is not None for r in rows)} cached; "
        f"now {sum(abs(r[4] / r[1] - 1) > 0.10 for r in rows)} of {len(rows)} (both modes: one mass)"
    )
    print(f"now max |mass/legacy - 1|: {max(abs(r[4] / r[1] - 1) for r in rows):.2e}")
    print(
        f"principal inertia off > 10% vs legacy: v1 convex_hull {sum(r[7][0] > 0.10 for r in rows)} of {len(rows)}; "
        f"now {sum(r[7][1] > 0.10 for r in rows)} (max now {max(r[7][1] for r in rows):.1e})"
    )
    print(f"full hull vertices: median {np.median([r[5] for r in rows]):.0f}, max {max(r[5] for r in rows)}")
    losses = np.array([r[6] for r in rows])
    print(
        f"volume lost by the v1 {OLD_CAP}-vertex cap on the full hull: median {100 * np.median(losses):.1f}%, "
        f"max {100 * losses.max():.1f}%"
    )


if __name__ == "__main__":
    main()
