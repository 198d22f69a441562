"""The Lite track's per-object figure: held-out objects ranked by the geometry-aware minus vanilla gain.

The paper's Fig. 5 reports the largest gains of the geometry-aware policy on irregular shapes. Here the gain of
each held-out object (mean final success over the runs and episodes of the committed Lite entries) is set against
its convexity: the mesh's volume over its convex hull's (1 for a convex object, lower for irregular ones such as
a fork or a mug's handle), from the prepared ``convex_hull`` assets. The page states the rank correlation: the
paper's finding predicts a negative one.
"""

from __future__ import annotations

from typing import Any

from docgen_common import OUT, REPO, _write

ENTRIES = REPO / "leaderboard" / "entries"
VANILLA, GEOMETRY = "vanilla multi-task", "geometry-aware multi-task"


def _lite_test_entries() -> dict[str, dict[str, Any]]:
    from dexbench.eval.validation import load_result

    out = {}
    for path in sorted(ENTRIES.glob("*.json")) if ENTRIES.is_dir() else []:
        doc = load_result(path)
        if doc.get("track") == "lite" and doc["task"]["split"] == "test":
            out[doc["method"]["name"]] = doc
    return out


def _per_object(doc: dict[str, Any]) -> dict[str, float]:
    return {r["object"]: r["summary"]["final_success"] for r in doc["results"]}


def convexity(name: str) -> float | None:
    """Mesh volume over convex-hull volume of a prepared object (``None`` for a mesh that is not watertight)."""
    from dexbench.objects import get_object
    from dexbench_assets import PipelineParams, cached_asset, prepare

    request, params = get_object(name).mesh_request(), PipelineParams(collision="convex_hull")
    asset = cached_asset(request, params) or prepare(request, params)
    md = asset.metadata
    if not md.get("visual_watertight") or not md.get("collision_volume"):
        return None
    return float(md["visual_volume"]) / float(md["collision_volume"])


def _ranks(values: list[float]) -> list[float]:
    """Ranks from 1, ties sharing their mean rank."""
    order = sorted(range(len(values)), key=lambda i: values[i])
    ranks = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def _spearman(x: list[float], y: list[float]) -> float:
    """Spearman's rank correlation: Pearson's of the (tie-averaged) ranks."""
    import numpy as np

    return float(np.corrcoef(_ranks(x), _ranks(y))[0, 1])


def gen_lite_gain() -> None:
    """``_generated/lite_gain.md`` (a figure per geometry-aware entry), or a note when the entries are missing."""
    entries = _lite_test_entries()
    vanilla = next((d for n, d in entries.items() if n.startswith(VANILLA)), None)
    geometry = [(n, d) for n, d in sorted(entries.items()) if n.startswith(GEOMETRY)]
    if vanilla is None or not geometry:
        _write(OUT / "lite_gain.md", "```{note}\nThe per-object gain is drawn once the Lite track's vanilla and "
               "geometry-aware entries are committed.\n```\n")  # fmt: skip
        return
    parts = [_gain_figure(vanilla, name, doc, index) for index, (name, doc) in enumerate(geometry)]
    _write(OUT / "lite_gain.md", "\n".join(parts))


def _objects(n: int) -> str:
    return f"{n} object" if n == 1 else f"{n} objects"


def _gain_figure(vanilla: dict[str, Any], name: str, geometry: dict[str, Any], index: int) -> str:
    """One entry's figure and its finding (Markdown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    van, geo = _per_object(vanilla), _per_object(geometry)
    gain = sorted(((geo[o] - van[o], o) for o in van), reverse=True)
    shape = {o: convexity(o) for _, o in gain}
    fig, ax = plt.subplots(figsize=(7, 6.4), dpi=110)
    labels = [f"{o} ({shape[o]:.2f})" if shape[o] is not None else f"{o} (-)" for _, o in gain]
    ax.barh(range(len(gain)), [g for g, _ in gain], color=["tab:green" if g > 0 else "tab:red" for g, _ in gain])
    ax.set_yticks(range(len(gain)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.axvline(0, color="black", lw=0.8)
    ax.set(xlabel="minus vanilla: final success per held-out object (convexity in brackets)", title=name)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(OUT / f"lite_gain_{index}.png")
    plt.close(fig)
    ahead, behind = sum(g > 0 for g, _ in gain), sum(g < 0 for g, _ in gain)
    pairs = [(g, shape[o]) for g, o in gain if shape[o] is not None]
    rho = _spearman([p[0] for p in pairs], [p[1] for p in pairs])
    return (f"```{{figure}} /_generated/lite_gain_{index}.png\n:alt: per-object gain of {name}, Lite track\n\n"
            f"The {len(gain)} held-out objects ranked by `{name}` minus the vanilla multi-task entry's final "
            f"success (mean over {len(geometry['runs'])} and {len(vanilla['runs'])} runs x 5 episodes).\n```\n\n"
            f"`{name}` is ahead on {_objects(ahead)}, behind on {_objects(behind)} and level on "
            f"{_objects(len(gain) - ahead - behind)}. "
            f"Spearman's rank correlation of the gain with convexity (mesh volume over convex-hull volume, "
            f"{len(pairs)} watertight meshes) is {rho:+.2f}; the paper's finding, larger gains on irregular shapes, "
            "predicts a negative correlation.\n")  # fmt: skip
