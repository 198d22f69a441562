"""What each committed training run cost: the sum of its cycles' collection and update seconds, per run.

Usage: ``python -m benchmarks.run_costs [--folder baselines/results/lite-v2]``. Reads each run's curve
(``<key>.csv``: the columns ``collect_s`` and ``update_s`` of ``progress.csv``) and each encoder's
``encoder-s<k>.json`` (``train_seconds``); prints minutes per run and the run's training success over its last
100 cycles (``success_rate``, with exploration). The minutes are wall seconds of one process on one core, as
measured where the run trained (beside whatever else ran there).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--folder", default=str(ROOT / "baselines" / "results" / "lite-v2"))
    folder = Path(parser.parse_args(argv).folder)
    for path in sorted(folder.glob("*-s[0-9].csv")):
        with path.open() as fh:
            rows = list(csv.DictReader(fh))
        collect = sum(float(r["collect_s"]) for r in rows) / 60
        update = sum(float(r["update_s"]) for r in rows) / 60
        last = [float(r["success_rate"]) for r in rows[-100:]]
        print(
            f"{path.stem}: {collect + update:.1f} min ({collect:.1f} collecting, {update:.1f} updating); training "
            f"success over the last {len(last)} cycles {sum(last) / max(1, len(last)):.2f}"
        )
    for path in sorted(folder.glob("encoder-s[0-9].json")):
        print(f"{path.stem}: {json.loads(path.read_text())['train_seconds'] / 60:.1f} min of pre-training")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
