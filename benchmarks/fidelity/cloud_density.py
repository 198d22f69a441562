"""How unevenly the original's clouds cover an object: the share of mesh vertices on its densest 10% of surface.

Usage: ``python -m benchmarks.fidelity.cloud_density [--objects NAME ...] [--surface-share 0.1]``.

The original drew its points uniformly over MuJoCo's compiled mesh vertices (``wrappers.py:41-48``); dexbench's
default draws area-weighted surface points. A vertex stands for a third of the area of each face around it; the
densest ``surface-share`` of the surface is made of the vertices with the smallest such areas, taken until their
areas sum to that share. A uniform surface sample puts ``surface-share`` of its points there; a uniform vertex draw
puts the share of vertices printed here. Vertices are the cache entry's compiled ones (``mesh_vertices``); each
triangle corner of the visual mesh adds its third to the nearest of them. Prepares ``convex_hull`` entries.
"""

from __future__ import annotations

import argparse

import numpy as np


def vertex_share(name: str, surface_share: float) -> tuple[float, int]:
    """The share of ``name``'s vertices on its densest ``surface_share`` of surface, and the vertex count."""
    import trimesh
    from scipy.spatial import cKDTree

    from dexbench.geometry import load_geometry, mesh_vertices

    geometry = load_geometry(name, "convex_hull")
    mesh = trimesh.load(geometry.visual_mesh, force="mesh", process=False)  # the file's triangles, corners unmerged
    vertices, _ = mesh_vertices(geometry)
    corners = cKDTree(vertices).query(mesh.vertices[mesh.faces.ravel()])[1]  # each corner's compiled vertex
    area = np.zeros(len(vertices))
    np.add.at(area, corners, np.repeat(mesh.area_faces / 3.0, 3))
    order = np.argsort(area, kind="stable")
    within = np.cumsum(area[order]) <= surface_share * area.sum()
    return float(within.sum() / len(area)), len(area)


def main() -> None:
    """Measure and print per-object shares and their median."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", metavar="NAME", help="default: all 114")
    parser.add_argument("--surface-share", type=float, default=0.1)
    args = parser.parse_args()

    import benchmarks.defaults  # noqa: F401  (asset source default)
    from dexbench.objects import ALL_OBJECTS

    names = args.objects or list(ALL_OBJECTS)
    shares = {}
    for name in names:
        shares[name], count = vertex_share(name, args.surface_share)
        print(f"{name}: {shares[name]:.1%} of {count} vertices on the densest {args.surface_share:.0%} of surface")
    values = np.array(list(shares.values()))
    top = sorted(shares, key=lambda n: -shares[n])[:5]
    print(
        f"median {np.median(values):.1%} (a surface sample: {args.surface_share:.0%}); over 50%: "
        f"{int((values > 0.5).sum())} of {len(values)}; most: " + ", ".join(f"{n} {shares[n]:.1%}" for n in top)
    )


if __name__ == "__main__":
    main()
