"""Vertex normals of ``sampling="vertices"`` against the ones the original's engine compiled.

Usage::

    python -m benchmarks.fidelity.vertex_normals [--objects NAME ...] [--python PY] \\
        [--out benchmarks/fidelity/results/vertex_normals.json]

Original: each object's source STL compiled by mujoco 2.3.7 (the venv of ``make_original_venv.sh``, or
``--python``) as the original XML declares the mesh (``scale``, no ``smoothnormal``); its ``mesh_normal`` mapped
back to the mesh frame. dexbench: the cache entry's compiled vertices with MuJoCo 4's normals
(``vertex_normals="compiled"``) and with :mod:`dexbench_assets.original_normals`' rule
(``vertex_normals="original"``). Per object: the share of vertices whose normal is off by more than 10 degrees,
and the median angle. Needs the source meshes (``DEXBENCH_ASSET_SOURCE``); prepares ``convex_hull`` entries.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "vertex_normals.json"
OFF_DEGREES = 10.0
OFF_SHARE = 0.05
#: Vertices per object whose 2.3.7 normal the result keeps (``sample``: tests compare the rule with them offline).
SAMPLE = 32


def worker(jobs_file: Path, out_dir: Path) -> None:
    """In the mujoco 2.3.7 venv: compile each (name, stl path, scale); save mesh-frame vertices and normals."""
    import mujoco

    for name, path, scale in json.loads(jobs_file.read_text()):
        body = '<body><freejoint/><geom type="mesh" mesh="m" density="567"/></body>'
        xml = (
            f'<mujoco><asset><mesh name="m" file="{path}" scale="{" ".join(map(repr, scale))}"/></asset>'
            f"<worldbody>{body}</worldbody></mujoco>"
        )
        model = mujoco.MjModel.from_xml_string(xml)
        start, count = int(model.mesh_vertadr[0]), int(model.mesh_vertnum[0])
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[0])
        rot = rot.reshape(3, 3)
        vertices = model.mesh_vert[start : start + count].astype(np.float64) @ rot.T + model.geom_pos[0]
        normals = model.mesh_normal[start : start + count].astype(np.float64) @ rot.T
        np.savez(out_dir / f"{name}.npz", vertices=vertices, normals=normals, version=mujoco.__version__)


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


def _stats(angles: np.ndarray) -> dict[str, float]:
    return {"share_off": float(np.mean(angles > OFF_DEGREES)), "median_deg": float(np.median(angles))}


def measure(names: list[str], python: str) -> dict[str, dict]:
    """Per object: compiled (MuJoCo 4) and original-rule normals against mujoco 2.3.7's."""
    from benchmarks.fidelity.original_engine import engine_python
    from dexbench.geometry import load_geometry, mesh_vertices, original_vertex_normals
    from dexbench.objects import get_object
    from dexbench_assets.original_normals import normals_on
    from dexbench_assets.source import locate

    python = engine_python(python)
    jobs = [(n, locate(get_object(n).mesh_request()), list(map(float, get_object(n).mesh_scale))) for n in names]
    with tempfile.TemporaryDirectory(prefix="dexbench-normals-") as tmp:
        jobs_file = Path(tmp) / "jobs.json"
        jobs_file.write_text(json.dumps(jobs))
        subprocess.run([python, str(Path(__file__).resolve()), "--worker", str(jobs_file), tmp], check=True)
        rows = {}
        for name in names:
            ref = np.load(Path(tmp) / f"{name}.npz")
            geometry = load_geometry(name, "convex_hull")
            vertices, compiled = mesh_vertices(geometry)
            engine = normals_on(vertices, ref["vertices"], ref["normals"])
            pick = np.sort(np.random.default_rng(0).choice(len(vertices), min(SAMPLE, len(vertices)), replace=False))
            rows[name] = {
                "vertices": len(vertices),
                "engine": str(ref["version"]),
                "compiled": _stats(_angles(compiled, engine)),
                "original_rule": _stats(_angles(original_vertex_normals(geometry), engine)),
                "sample": {"vertices": vertices[pick].tolist(), "engine_normals": engine[pick].tolist()},
            }
    return rows


def summary(rows: dict[str, dict]) -> list[str]:
    """Printed lines: objects over the 5% / 10 degree mark per normal set; the worst objects."""
    lines = [f"objects: {len(rows)}; reference: mujoco {next(iter(rows.values()))['engine']} compiled normals"]
    for key in ("compiled", "original_rule"):
        off = {n: r[key] for n, r in rows.items() if r[key]["share_off"] > OFF_SHARE}
        worst = sorted(off, key=lambda n: -off[n]["share_off"])[:5]
        share = max(r[key]["share_off"] for r in rows.values())
        lines.append(
            f"{key}: {len(off)} objects with > {OFF_SHARE:.0%} of normals off by > {OFF_DEGREES:.0f} deg"
            f" (largest share {share:.2%})"
            + "".join(f"; {n} {off[n]['share_off']:.0%} at median {off[n]['median_deg']:.0f} deg" for n in worst)
        )
    return lines


def main() -> None:
    """Parse, measure, print, write."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", nargs="+", metavar="NAME", help="default: all 114")
    parser.add_argument("--python", help="a mujoco 2.3.7 interpreter (default: make_original_venv.sh's venv)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--worker", nargs=2, metavar=("JOBS", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(Path(args.worker[0]), Path(args.worker[1]))
        return

    import benchmarks.defaults  # noqa: F401  (asset source default)
    from benchmarks.envelope import mark_start, write_result
    from dexbench.objects import ALL_OBJECTS

    names = args.objects or list(ALL_OBJECTS)
    unknown = sorted(set(names) - set(ALL_OBJECTS))
    if unknown:
        parser.error(f"unknown objects {unknown}")
    mark_start()
    rows = measure(names, args.python)
    print("\n".join(summary(rows)))
    path = write_result(args.out, {"off_degrees": OFF_DEGREES, "off_share": OFF_SHARE, "objects": rows})
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
