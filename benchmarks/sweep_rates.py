"""The measured rates behind ``dexbench train sweep --dry-run``: ``baselines/sweeps/rates.json``.

Every rate is computed from a committed measurement, named beside it:

- ``core_s_per_env_step`` of the Lite references (``multitask/256``, ``geometry/256/16``): the training seconds
  (collection + updates) per env step of the Lite reference runs' curves (``baselines/results/lite/*.csv``), each
  run on one core while another run used the other;
- the ``paper`` and ``short`` networks of the oracle and multi-task variants (``*/768``, ``*/256``): env steps per
  CPU-second of full training cycles, ``baselines/results/train_throughput.json``;
- the geometry-aware variant with 128-point clouds (``geometry/256/128``, and ``geometry/768/128`` from it: the
  frozen PointNet's pass over every sampled transition dominates the cost, and the wider MLP adds the
  ``multitask/768 - multitask/256`` difference): the reduced-scale run's curve, ``reduced100k_geometry.csv``;
- the Lite v2 references (``geometry-cached/256/128``, ``geometry-constant/256``): their runs' curves
  (``baselines/results/lite-v2/*.csv``), each run on one core beside others;
- ``encoder_core_s_per_sample`` by points per cloud: pre-training seconds per sample of the Lite encoders
  (``baselines/results/lite/encoder-*.json``, 16 points) and of the reduced-scale encoder
  (``baselines/results/reduced/encoder_metrics.json``, 128 points, 30 epochs of 8,500 samples).

Run: ``python -m benchmarks.sweep_rates`` (from the checkout; rewrites the rates file).
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
from pathlib import Path
from statistics import median

from baselines.configs import LITE_ENCODER

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "baselines" / "results"


def curve_rate(path: Path) -> float:
    """Training core-seconds per env step of one run's ``progress.csv``."""
    rows = list(csv.DictReader(path.open()))
    seconds = sum(float(r["collect_s"]) + float(r["update_s"]) for r in rows)
    return seconds / int(rows[-1]["env_steps"])


def rates() -> dict[str, object]:
    """The rates file's content."""
    lite = RESULTS / "lite"
    per_step: dict[str, float] = {}
    for variant, key in (("multitask", "multitask/256"), ("geometry", "geometry/256/16")):
        runs = sorted(lite.glob(f"{variant}-lite-s*.csv"))
        if runs:
            per_step[key] = median(curve_rate(p) for p in runs)
    loop = json.loads((RESULTS / "train_throughput.json").read_text())["loop"]
    for row in loop:
        width = 768 if row["size"] == "paper" else 256
        per_step.setdefault(f"{row['variant']}/{width}", 1.0 / row["env_steps_per_cpu_s"])
    lite2 = RESULTS / "lite-v2"  # the Lite v2 references: the cached point feature and the constant control
    for pattern, key in (
        ("geometry-clean-lite-s*.csv", "geometry-cached/256/128"),
        ("geometry-clean-constant-lite-s*.csv", "geometry-constant/256"),
    ):
        runs = sorted(p for p in lite2.glob(pattern) if not p.name.endswith(".health.csv"))
        if runs:
            per_step[key] = median(curve_rate(p) for p in runs)
    geometry128 = curve_rate(RESULTS / "reduced100k_geometry.csv")
    per_step["geometry/256/128"] = geometry128
    per_step["geometry/768/128"] = geometry128 + per_step["multitask/768"] - per_step["multitask/256"]
    encoders = {}
    lite_encoders = sorted(lite.glob("encoder-s*.json"))
    if lite_encoders:
        samples = LITE_ENCODER["epochs"] * LITE_ENCODER["samples_per_epoch"]
        encoders[str(LITE_ENCODER["num_points"])] = median(
            json.loads(p.read_text())["train_seconds"] / samples for p in lite_encoders
        )
    reduced = json.loads((RESULTS / "reduced" / "encoder_metrics.json").read_text())
    encoders["128"] = reduced["train_seconds"] / (30 * 8500)
    return {
        "machine": f"{platform.machine()}, 2 CPU cores (shared)",
        "command": "python -m benchmarks.sweep_rates",
        "core_s_per_env_step": dict(sorted(per_step.items())),
        "encoder_core_s_per_sample": encoders,
    }


def main(argv: list[str] | None = None) -> int:
    """Write the rates file (``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "baselines" / "sweeps" / "rates.json"))
    args = parser.parse_args(argv)
    Path(args.out).write_text(json.dumps(rates(), indent=1) + "\n")
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
