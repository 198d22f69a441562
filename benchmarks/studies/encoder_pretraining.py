"""Encoder pre-training study: the effect of each of the original's pre-training choices, at the Lite size.

Starting from the Lite references' pre-training (surface clouds, classes drawn uniformly, the scheduler stepped
after each epoch), each variant adds one of the original's choices: its order (classes balanced per epoch, the
scheduler stepped before each epoch), its clouds (mesh vertices, its engine's normals, each cloud normalised on
its own), and its 4 DataLoader workers replaying one draw stream every epoch. Every variant pre-trains on the
Lite track's 10 objects (30 epochs of 4,000 samples, 16 points) and is scored on fresh rotations of its own
clouds: class accuracy on the 10 and the mean geodesic error of the relative rotation on the 10 and on the 29
held-out objects. Run (about 1.5 min per variant and seed on one core):

    python -m benchmarks.studies.encoder_pretraining [--seeds 0 1] [--out baselines/results/encoder_pretraining.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import benchmarks.defaults  # noqa: F401  (asset source / cache defaults)

VARIANTS: dict[str, dict] = {
    "Lite references' (surface, uniform classes, scheduler after)": {},
    "+ the original's order (balanced classes, scheduler before)": {
        "balanced_classes": True,
        "scheduler_before_epoch": True,
    },
    "+ the original's clouds": {"balanced_classes": True, "scheduler_before_epoch": True, "clouds": "original"},
    "+ 4 replayed worker streams": {
        "balanced_classes": True,
        "scheduler_before_epoch": True,
        "clouds": "original",
        "worker_streams": 4,
    },
}


def run(seeds: list[int]) -> list[dict]:
    """One row per variant and seed."""
    import torch

    from baselines.configs import LITE_ENCODER
    from baselines.pointnet import EncoderConfig, pretrain
    from dexbench.objects import objects_of

    torch.set_num_threads(1)
    rows = []
    for label, changes in VARIANTS.items():
        for seed in seeds:
            config = dataclasses.replace(EncoderConfig(), **{**LITE_ENCODER, **changes, "seed": seed})
            with tempfile.TemporaryDirectory() as tmp:
                _, metrics = pretrain(
                    objects_of("lite"),
                    objects_of("test"),
                    Path(tmp),
                    config,
                    collision="convex_hull",
                    log=lambda _: None,
                )
            rows.append(
                {
                    "variant": label,
                    "seed": seed,
                    "accuracy": metrics["train_objects"]["accuracy"],
                    "train_rotation_error_rad": metrics["train_objects"]["rotation_error_mean_rad"],
                    "heldout_rotation_error_rad": metrics["heldout_objects"]["rotation_error_mean_rad"],
                    "train_seconds": metrics["train_seconds"],
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    return rows


def table(rows: list[dict]) -> str:
    """Markdown: per variant, the mean over seeds."""
    out = [
        "| pre-training | seeds | accuracy (10 objects) | rotation error, 10 objects (rad) | "
        "rotation error, 29 held-out (rad) |",
        "|---|---|---|---|---|",
    ]
    for label in VARIANTS:
        mine = [r for r in rows if r["variant"] == label]
        if not mine:
            continue

        def mean(key: str, rows: list[dict] = mine) -> float:
            return sum(r[key] for r in rows) / len(rows)

        out.append(
            f"| {label} | {len(mine)} | {mean('accuracy'):.3f} | {mean('train_rotation_error_rad'):.3f} | "
            f"{mean('heldout_rotation_error_rad'):.3f} |"
        )
    return "\n".join(out)


def main() -> None:
    """Run the variants and write their rows as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--out", default="baselines/results/encoder_pretraining.json")
    args = parser.parse_args()
    rows = run(args.seeds)
    Path(args.out).write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    print(table(rows))


if __name__ == "__main__":
    main()
