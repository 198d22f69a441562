"""The table of the reduced-scale comparison from its result files (``benchmarks/studies/reduced_comparison.sh``).

    python -m benchmarks.studies.reduced_summary baselines/results/reduced

Reads those of ``{multitask,geometry}-{train,heldout}.json`` (dexbench result JSON) that are there and prints,
per method and object, the final-step and any-step success (successes / episodes) with a 95% Wilson interval,
then each set's mean.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

METHODS = ("multitask", "geometry")
SETS = ("train", "heldout")


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def rows_of(path: Path) -> list[tuple[str, int, int, int]]:
    """(object, episodes, final successes, any-step successes) per object of one result file."""
    doc = json.loads(path.read_text())
    out = []
    for result in doc["results"]:
        runs = result["runs"]
        out.append(
            (
                result["object"],
                sum(r["episodes"] for r in runs),
                sum(r["successes"] for r in runs),
                sum(r["successes_any_step"] for r in runs),
            )
        )
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the folder with the four result files")
    args = parser.parse_args(argv)
    present = [(m, s) for m in METHODS for s in SETS if (args.folder / f"{m}-{s}.json").is_file()]
    if not present:
        parser.error(
            f"{args.folder}: no <method>-<set>.json result files (run benchmarks/studies/reduced_comparison.sh)"
        )
    print("| method | objects | object | final success | 95% CI | any-step success |")
    print("|---|---|---|---|---|---|")
    for method, split in present:
        rows = rows_of(args.folder / f"{method}-{split}.json")
        for name, n, final, anyq in rows:
            lo, hi = wilson(final, n)
            print(
                f"| {method} | {split} | {name} | {final / n:.2f} ({final}/{n}) | {lo:.2f}-{hi:.2f} | {anyq / n:.2f} |"
            )
        n, final = sum(r[1] for r in rows), sum(r[2] for r in rows)
        lo, hi = wilson(final, n)
        print(
            f"| {method} | {split} | **all** | **{final / n:.2f}** ({final}/{n}) | {lo:.2f}-{hi:.2f} |"
            f" {sum(r[3] for r in rows) / n:.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
