"""Two result files side by side: IQM and mean of final success with their CIs, and P(A > B) on their objects.

For results the leaderboard does not rank together (the same method on two hands, say): each result's own
aggregates (rliable's stratified bootstrap over runs within objects, the protocol's), and the probability of
improvement of A over B on the objects both evaluated (per object, the share of run pairs where A's run scores
higher, ties one half; stratified bootstrap of the runs).

    python -m benchmarks.studies.compare_results A.json B.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dexbench.eval.aggregates import score_matrix
from dexbench.eval.stats import probability_of_improvement
from dexbench.eval.validation import load_result, result_env


def summary(path: Path) -> str:
    """One line: the result's method, hand, runs and its final-success IQM and mean with CIs."""
    doc = load_result(path)
    fs = doc["aggregates"]["final_success"]
    iqm, mean, drops = fs["iqm"], fs["mean"], doc["aggregates"]["drop_rate"]["mean"]["estimate"]
    return (
        f"{path.name}: {doc['method']['name']} on the {result_env(doc).hand} hand, {len(doc['runs'])} runs x "
        f"{len(doc['results'])} objects ({doc['task']['split']}), mujoco {doc['libraries']['mujoco']}: IQM "
        f"{iqm['estimate']:.3f} [{iqm['ci'][0]:.3f}, {iqm['ci'][1]:.3f}], mean {mean['estimate']:.3f} "
        f"[{mean['ci'][0]:.3f}, {mean['ci'][1]:.3f}], drop rate {drops:.3f}"
    )


def improvement(a: Path, b: Path) -> str:
    """P(A > B) on the objects both results cover, with its CI."""
    docs = [load_result(a), load_result(b)]
    common = sorted(set.intersection(*({r["object"] for r in d["results"]} for d in docs)))
    mats = [score_matrix([next(r for r in d["results"] if r["object"] == n) for n in common]) for d in docs]
    p = probability_of_improvement(*mats)
    return f"P(A > B) on {len(common)} objects: {p.estimate:.2f} [{p.low:.2f}, {p.high:.2f}]"


def main() -> None:  # noqa: D103
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    args = parser.parse_args()
    print(f"A: {summary(args.a)}\nB: {summary(args.b)}\n{improvement(args.a, args.b)}")


if __name__ == "__main__":
    main()
