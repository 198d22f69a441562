"""Learning-curve figures from the CSVs committed in baselines/results/."""

from __future__ import annotations

from docgen_common import OUT, REPO, _write

CURVES = REPO / "baselines" / "results"


def gen_curves() -> None:
    """Learning curves from the CSVs committed in ``baselines/results/`` (see its README)."""
    import csv

    files = sorted(CURVES.glob("*.csv")) if CURVES.is_dir() else []
    if not files:
        _write(OUT / "curves.md", "```{note}\nNo learning curves are committed in `baselines/results/` yet.\n```\n")
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = []
    for path in files:
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            continue
        fig, ax = plt.subplots(figsize=(6, 3.2), dpi=100)
        if "success_rate" in rows[0]:  # the cycle trainer's progress.csv: training episodes (with exploration)
            x = [float(r["env_steps"]) for r in rows]
            y = [float(r["success_rate"]) for r in rows]
            window = max(1, len(y) // 20)
            smooth = [sum(part) / len(part) for part in (y[max(0, i - window + 1) : i + 1] for i in range(len(y)))]
            ax.plot(x, y, color="lightgray", lw=0.8, label="per cycle")
            ax.plot(x, smooth, label=f"training success, mean of {window} cycles")
        elif "env_steps" in rows[0]:  # benchmarks/learning_check.py: evaluated success vs env steps
            x = [float(r["env_steps"]) for r in rows]
            ax.plot(x, [float(r["success"]) for r in rows], marker="o", label="DDPG+HER, deterministic eval")
            ax.plot(x, [float(r["zero_policy"]) for r in rows], ls="--", color="gray", label="zero action")
        else:  # an SB3 progress.csv: training-episode success (with exploration noise)
            rows = [r for r in rows if r.get("rollout/success_rate")]
            ax.plot([float(r["time/total_timesteps"]) for r in rows],
                    [float(r["rollout/success_rate"]) for r in rows], label="rollout success (training)")  # fmt: skip
        ax.set(xlabel="env steps", ylabel="last-step success", ylim=(-0.02, 1.02), title=path.stem)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(OUT / f"curve_{path.stem}.png")
        plt.close(fig)
        parts.append(f"```{{figure}} /_generated/curve_{path.stem}.png\n:alt: learning curve {path.stem}\n\n"
                     f"`baselines/results/{path.name}`\n```\n")  # fmt: skip
    _write(OUT / "curves.md", "\n".join(parts))

