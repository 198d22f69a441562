"""Learning-curve figures from the CSVs committed in ``baselines/results/``: one figure per experiment.

A file ``<experiment>_<method>[_seed<k>].csv`` (and ``lite/``, ``lite-v2/<method>-lite-s<k>.csv``) is one run of
``method`` in ``experiment``; the methods of an experiment are overlaid in one figure. The line is the mean over
runs of the smoothed training success; the band is the spread over runs (min to max) when an experiment has several
runs of a method, and otherwise the smoothing window's standard error (one run: how noisy the per-cycle rate is, not
a spread over seeds).
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

from docgen_common import OUT, REPO, _write

CURVES = REPO / "baselines" / "results"
#: Experiment titles (stem prefix -> what was run); an unknown prefix is shown as it is.
EXPERIMENTS = {
    "reduced": "Reduced-scale comparison (`benchmarks/studies/reduced_comparison.sh`; settings in the table above)",
    "reduced100k": "Reduced-scale comparison at the original's replay ratio, 100k env steps per method",
    "learning": "Learning check on cube, easy preset: deterministic evaluation every 5,000 env steps",
    "oracle": "Oracle on cube, `short` budget of the previous SB3 trainer (training episodes)",
    "lite": "Lite track, version 1 references (`baselines/sweeps/lite.toml`): training success over 3 runs each",
    "lite-v2": "Lite track references (`baselines/sweeps/lite2.toml`): training success of each method's runs",
}
#: Method labels (stem suffix -> legend entry).
METHODS = {
    "multitask": "multi-task DDPG+HER",
    "geometry": "geometry-aware (PointNet encoder)",
    "geometry-clean": "geometry-aware, clean (without the original's quirks)",
    "geometry-clean-constant": "architecture control (the clean geometry network, no clouds)",
    "multitask_replay22966": "multi-task, replay ratio 22.966",
    "check_cube": "DDPG+HER (short preset)",
    "cube_short": "DDPG+HER (SB3)",
}


def _runs() -> dict[str, dict[str, list[Path]]]:
    """Experiment -> method -> the CSV of each run."""
    out: dict[str, dict[str, list[Path]]] = {}
    for path in sorted(CURVES.glob("*.csv")) if CURVES.is_dir() else []:
        stem = re.sub(r"_seed\d+$", "", path.stem)
        experiment, _, method = stem.partition("_")
        out.setdefault(experiment, {}).setdefault(method or experiment, []).append(path)
    for experiment in ("lite", "lite-v2"):  # <kind>-lite-s<k>.csv (a .health.csv beside it is the branch's health)
        folder = CURVES / experiment
        for path in sorted(folder.glob("*-lite-s*.csv")) if folder.is_dir() else []:
            if not path.name.endswith(".health.csv"):
                out.setdefault(experiment, {}).setdefault(path.stem.rsplit("-lite-", 1)[0], []).append(path)
    return out


def _series(path: Path) -> tuple[list[float], list[float], list[float] | None]:
    """(env steps, success, the zero policy's success or None) of one CSV, whatever trainer wrote it."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return [], [], None
    if "success_rate" in rows[0]:  # the cycle trainer's progress.csv: training episodes (with exploration)
        return [float(r["env_steps"]) for r in rows], [float(r["success_rate"]) for r in rows], None
    if "env_steps" in rows[0]:  # benchmarks/studies/learning_check: evaluated success vs env steps
        return (
            [float(r["env_steps"]) for r in rows],
            [float(r["success"]) for r in rows],
            [float(r["zero_policy"]) for r in rows],
        )
    rows = [r for r in rows if r.get("rollout/success_rate")]  # an SB3 progress.csv
    return [float(r["time/total_timesteps"]) for r in rows], [float(r["rollout/success_rate"]) for r in rows], None


def _smooth(y: list[float], window: int) -> tuple[list[float], list[float]]:
    """Trailing moving mean of ``y`` and its standard error over the window."""
    import numpy as np

    mean, err = [], []
    for i in range(len(y)):
        part = np.asarray(y[max(0, i - window + 1) : i + 1])
        mean.append(float(part.mean()))
        err.append(float(part.std(ddof=1) / np.sqrt(len(part))) if len(part) > 1 else 0.0)
    return mean, err


def _plot_experiment(ax, methods: dict[str, list[Path]]) -> list[str]:  # noqa: ANN001  (a matplotlib Axes)
    """Overlay every method of one experiment on ``ax``; return the CSV names used."""
    import numpy as np

    used = []
    for method, paths in sorted(methods.items()):
        series = [_series(p) for p in paths]
        series = [s for s in series if s[0]]
        if not series:
            continue
        used += [p.name for p in paths]
        n = min(len(s[0]) for s in series)
        x = series[0][0][:n]
        window = max(1, n // 20) if series[0][2] is None else 1
        smoothed = [_smooth(s[1][:n], window) for s in series]
        mean = np.mean([m for m, _ in smoothed], axis=0)
        if len(series) > 1:
            low, high = np.min([m for m, _ in smoothed], axis=0), np.max([m for m, _ in smoothed], axis=0)
        else:
            err = np.asarray(smoothed[0][1])
            low, high = mean - err, mean + err
        label = f"{METHODS.get(method, method)} ({len(series)} run{'s' if len(series) > 1 else ''})"
        (line,) = ax.plot(x, mean, marker="o" if n < 30 else None, label=label)
        ax.fill_between(x, np.clip(low, 0, 1), np.clip(high, 0, 1), color=line.get_color(), alpha=0.2, lw=0)
        if series[0][2] is not None:
            ax.plot(x, series[0][2][:n], ls="--", color="gray", label="zero action")
    return used


def gen_curves() -> None:
    """One figure per experiment in ``baselines/results/``, methods overlaid (see the module docstring)."""
    runs = _runs()
    if not runs:
        _write(OUT / "curves.md", "```{note}\nNo learning curves are committed in `baselines/results/` yet.\n```\n")
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = []
    for experiment, methods in sorted(runs.items()):
        fig, ax = plt.subplots(figsize=(7, 3.4), dpi=110)
        used = _plot_experiment(ax, methods)
        evaluated = experiment == "learning"
        ax.set(
            xlabel="env steps",
            ylabel="evaluated success" if evaluated else "training success (smoothed)",
            ylim=(-0.02, 1.02),
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
        fig.tight_layout()
        fig.savefig(OUT / f"curve_{experiment}.png")
        plt.close(fig)
        title = EXPERIMENTS.get(experiment, experiment)
        folder = f"{experiment}/" if experiment in ("lite", "lite-v2") else ""
        files = ", ".join(f"`baselines/results/{folder}{name}`" for name in used)
        parts.append(
            f"### {title}\n\n```{{figure}} /_generated/curve_{experiment}.png\n:alt: learning curves, "
            f"{title}\n\nFrom {files}.\n```\n"
        )
    _write(OUT / "curves.md", "\n".join(parts))
