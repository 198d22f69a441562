"""The Lite track's pages: the version-2 pilot's table and the per-object gain of geometry.

The paper's Fig. 5 reports the largest gains of the geometry-aware policy on irregular shapes. Here the gain of
each held-out object (mean final success over the runs and episodes of the committed Lite entries of the track's
current version) over the architecture control (the same network without clouds; else vanilla multi-task) is set
against its convexity, the mesh's volume over its convex hull's (1 for a convex object, lower for irregular ones
such as a fork or a mug's handle), and its elongation (longest over shortest extent), from the prepared
``convex_hull`` assets. The page states each rank correlation with a 95% bootstrap interval over objects: the
paper's finding predicts a negative one with convexity.
"""

from __future__ import annotations

from typing import Any

from docgen_common import OUT, REPO, _write

ENTRIES = REPO / "leaderboard" / "entries"
PILOT = REPO / "baselines" / "results" / "lite_v2_pilot"
VANILLA, GEOMETRY, CONTROL = "vanilla multi-task", "geometry-aware multi-task", "architecture control"


def _lite_test_entries() -> dict[str, dict[str, Any]]:
    """The held-out entries of the Lite track's current version (a superseded version's are left out)."""
    from dexbench.eval.leaderboard import superseded
    from dexbench.eval.validation import load_result

    out = {}
    for path in sorted(ENTRIES.glob("*.json")) if ENTRIES.is_dir() else []:
        doc = load_result(path)
        if doc.get("track") == "lite" and doc["task"]["split"] == "test" and not superseded(doc):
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


def elongation(name: str) -> float:
    """Longest over shortest extent of the object's visual mesh (its prepared bounds)."""
    import numpy as np

    from dexbench.geometry import load_geometry

    extents = np.diff(np.asarray(load_geometry(name, "convex_hull").bounds), axis=0)[0]
    return float(extents.max() / extents.min())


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


def _spearman_ci(x: list[float], y: list[float], reps: int = 2000) -> tuple[float, float, float]:
    """Spearman's rho and its 95% percentile interval from a bootstrap over the pairs (seed 0)."""
    import numpy as np

    rng = np.random.default_rng(0)
    xs, ys = np.asarray(x), np.asarray(y)
    draws = []
    for _ in range(reps):
        idx = rng.integers(0, len(xs), len(xs))
        if np.ptp(xs[idx]) > 0 and np.ptp(ys[idx]) > 0:
            draws.append(_spearman(list(xs[idx]), list(ys[idx])))
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return _spearman(x, y), float(lo), float(hi)


def gen_lite_gain() -> None:
    """``_generated/lite_gain.md`` (a figure per geometry-aware entry), or a note when the entries are missing."""
    entries = _lite_test_entries()
    reference = next((d for n, d in entries.items() if n.startswith(CONTROL)), None)
    reference = reference or next((d for n, d in entries.items() if n.startswith(VANILLA)), None)
    geometry = [(n, d) for n, d in sorted(entries.items()) if n.startswith(GEOMETRY)]
    if reference is None or not geometry:
        _write(
            OUT / "lite_gain.md",
            "```{note}\nThe per-object gain is drawn once the Lite track's (version 2) "
            "architecture-control and geometry-aware entries are committed.\n```\n",
        )
        return
    parts = [_gain_figure(reference, name, doc, index) for index, (name, doc) in enumerate(geometry)]
    _write(OUT / "lite_gain.md", "\n".join(parts))


def _objects(n: int) -> str:
    return f"{n} object" if n == 1 else f"{n} objects"


def _gain_figure(reference: dict[str, Any], name: str, geometry: dict[str, Any], index: int) -> str:
    """One entry's figure (gain against convexity and elongation) and its finding (Markdown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref_name = reference["method"]["name"]
    ref, geo = _per_object(reference), _per_object(geometry)
    gain = {o: geo[o] - ref[o] for o in ref}
    shape = {o: convexity(o) for o in gain}
    long = {o: elongation(o) for o in gain}
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.2), dpi=110, sharey=True)
    for ax, values, label in (
        (axes[0], shape, "convexity (mesh volume / hull volume)"),
        (axes[1], long, "elongation (longest / shortest extent)"),
    ):
        names = [o for o in gain if values[o] is not None]
        ax.scatter([values[o] for o in names], [gain[o] for o in names], s=18)
        for o in names:
            ax.annotate(o, (values[o], gain[o]), fontsize=6, alpha=0.7)
        ax.axhline(0, color="black", lw=0.8)
        ax.set(xlabel=label)
        ax.grid(alpha=0.3)
    axes[1].set_xscale("log")
    axes[0].set_ylabel(f"gain over {ref_name}")
    fig.suptitle(name, fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / f"lite_gain_{index}.png")
    plt.close(fig)
    ahead, behind = sum(g > 0 for g in gain.values()), sum(g < 0 for g in gain.values())
    pairs = [(gain[o], shape[o]) for o in gain if shape[o] is not None]
    rho_c = _spearman_ci([p[0] for p in pairs], [p[1] for p in pairs])
    rho_e = _spearman_ci(list(gain.values()), [long[o] for o in gain])
    return (
        f"```{{figure}} /_generated/lite_gain_{index}.png\n:alt: per-object gain of {name}, Lite track\n\n"
        f"The {len(gain)} held-out objects: `{name}` minus `{ref_name}`, final success per object (mean over "
        f"{len(geometry['runs'])} and {len(reference['runs'])} runs x 5 episodes), against each object's "
        "convexity and elongation.\n```\n\n"
        f"`{name}` is ahead on {_objects(ahead)}, behind on {_objects(behind)} and level on "
        f"{_objects(len(gain) - ahead - behind)}. Spearman's rank correlation of the gain with convexity "
        f"({len(pairs)} watertight meshes) is {rho_c[0]:+.2f} [{rho_c[1]:+.2f}, {rho_c[2]:+.2f}], "
        f"with elongation "
        f"{rho_e[0]:+.2f} [{rho_e[1]:+.2f}, {rho_e[2]:+.2f}] (95% bootstrap intervals over objects); the "
        "paper's finding, larger gains on irregular shapes, predicts a negative correlation with convexity.\n"
    )


def _chosen_candidate(floor: dict[str, Any]) -> str | None:
    """The candidate whose settings are the Lite track's current ones."""
    from dexbench.env_settings import EnvSettings
    from dexbench.eval.protocol import TRACKS

    wanted = TRACKS["lite"].env
    return next((name for name, row in floor.items() if EnvSettings.from_kwargs(row["env_kwargs"]) == wanted), None)


def gen_lite_pilot() -> None:
    """``_generated/lite_pilot.md``: the version-2 pilot's candidates against the written criteria."""
    import json

    floor_path = PILOT / "floor.json"
    floor = json.loads(floor_path.read_text()) if floor_path.is_file() else {}
    headroom = {}
    for path in sorted(PILOT.glob("headroom-*.json")):
        doc = json.loads(path.read_text())
        headroom[doc["candidate"]] = doc
    curves_path = PILOT / "vanilla_curves.json"
    curves = json.loads(curves_path.read_text())["runs"] if curves_path.is_file() else {}
    learning = {}
    for key, run in curves.items():
        name, steps = key.split("@")
        last = run["training_success_per_25k_steps"][-1]
        if int(steps) > 100_000 or name not in learning:
            learning[name] = f"{last:.2f} at {run['env_steps_trained'] // 1000}k"
    chosen = _chosen_candidate(floor)
    rows = [
        "| candidate | settings | random any-step success (<= 0.12) | vanilla's training success (seed 0) | "
        "headroom: oracle minus vanilla [95% CI] (CI > 0) |",
        "|---|---|---|---|---|",
    ]
    for name, row in floor.items():
        config = row["env_kwargs"].get("config", {})
        shown = {k: [round(x, 3) for x in v] if isinstance(v, list) else v for k, v in config.items()}
        settings = ", ".join(f"{k}={v}" for k, v in shown.items()) or "full-range yaw (the paper's)"
        ok = "met" if row["any_step_success"] <= 0.12 else "not met"
        room = "not measured"
        if name in headroom and "headroom" in headroom[name]:
            h = headroom[name]["headroom"]
            met = "met" if h["ci"][0] > 0 else "not met"
            room = f"{h['margin']:+.3f} [{h['ci'][0]:+.3f}, {h['ci'][1]:+.3f}], {met}"
        elif name in headroom:
            room = "not finished"
        label = f"`{name}` (Lite v2)" if name == chosen else f"`{name}`"
        rows.append(
            f"| {label} | {settings} | {row['any_step_success']:.3f}, {ok} | {learning.get(name, '-')} | {room} |"
        )
    note = (
        "The floor: `python -m benchmarks.studies.lite_v2_floor` (4 protocol episodes on each of the 29 held-out "
        "objects). The headroom: `python -m benchmarks.studies.lite_v2_headroom` (see its doc for the six objects, "
        "runs and episodes)."
    )
    _write(OUT / "lite_pilot.md", "\n".join(rows) + "\n\n" + note + "\n")
    if chosen in headroom and "headroom" in headroom[chosen]:
        _write(OUT / "lite_ceiling.md", _ceiling(headroom[chosen]))


def _ceiling(doc: dict[str, Any]) -> str:
    """The unranked ceiling rows: per headroom object, its own oracle's success beside vanilla multi-task's."""
    import numpy as np

    oracle = {n: sum((doc["oracle"][s].get(n, []) for s in doc["oracle"]), []) for n in doc["objects"]}
    vanilla = {n: sum((doc["vanilla"][s][n] for s in doc["vanilla"]), []) for n in doc["objects"]}
    runs = (len(doc["oracle"]), len(doc["vanilla"]))
    rows = [
        f"| held-out object | oracle on the object itself ({runs[0]} run) | vanilla multi-task ({runs[1]} runs) | "
        "oracle minus vanilla |",
        "|---|---|---|---|",
    ]
    for name in doc["objects"]:
        o, v = float(np.mean(oracle[name])), float(np.mean(vanilla[name]))
        rows.append(f"| {name.replace('_', ' ')} | {o:.2f} | {v:.2f} | {o - v:+.2f} |")
    h = doc["headroom"]
    rows.append(
        f"| **mean of the {len(doc['objects'])}** | {np.mean([np.mean(oracle[n]) for n in doc['objects']]):.2f} | "
        f"{np.mean([np.mean(vanilla[n]) for n in doc['objects']]):.2f} | **{h['margin']:+.3f}** "
        f"[{h['ci'][0]:+.3f}, {h['ci'][1]:+.3f}] |"
    )
    note = (
        f"Last-step success over {doc['episodes']} protocol-seeded episodes per object and run, "
        f"{doc['env_steps']:,} env steps per run on the track's settings. **Unranked, outside the track's training "
        "rules:** each oracle trains on the held-out object it is scored on. The interval is a bootstrap over "
        "episodes within objects (2000 draws); "
        "`python -m benchmarks.studies.lite_v2_headroom --candidate start0_either_0.4-0.8 --env-steps 500000 "
        "--budget lite2 --vanilla-runs sweeps/lite2/runs --oracle-seeds 0`."
    )
    return "\n".join(rows) + "\n\n" + note + "\n"
