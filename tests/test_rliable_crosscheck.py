"""dexbench's statistics against rliable itself: IQM, its stratified-bootstrap CI, probability of improvement.

The ``rliable`` tier (``pytest -m rliable``). rliable is not a dependency: its ``arch`` dependency does not
import with pandas 3, so CI runs this tier in a venv of its own with ``rliable`` and ``pandas<3`` (see
``.ci/run``). Here rliable is imported, not skipped: the tier fails where it is missing.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from dexbench.eval.stats import iqm, probability_of_improvement, stratified_bootstrap_ci

pytestmark = pytest.mark.rliable
ENTRIES = Path(__file__).resolve().parents[1] / "leaderboard" / "entries"


@pytest.fixture(scope="module")
def rly():
    from rliable import library, metrics

    return library, metrics


def test_iqm_and_its_stratified_bootstrap_match_rliable(rly):
    library, metrics = rly
    x = np.random.default_rng(3).uniform(size=(5, 20))
    assert iqm(x) == pytest.approx(float(metrics.aggregate_iqm(x)), abs=1e-12)
    ours = stratified_bootstrap_ci(x, iqm, reps=5000)
    points, cis = library.get_interval_estimates({"m": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=5000)
    assert ours.estimate == pytest.approx(float(points["m"][0]), abs=1e-12)
    assert (ours.low, ours.high) == pytest.approx((cis["m"][0][0], cis["m"][1][0]), abs=0.02)  # two RNGs


def test_probability_of_improvement_matches_rliable(rly):
    library, metrics = rly
    rng = np.random.default_rng(4)
    x, y = rng.binomial(5, 0.6, size=(3, 29)) / 5, rng.binomial(5, 0.4, size=(4, 29)) / 5  # with ties
    assert probability_of_improvement(x, y, reps=10).estimate == pytest.approx(
        float(metrics.probability_of_improvement(x, y)), abs=1e-12
    )
    # The CI on fewer tasks and replicates: rliable runs a Mann-Whitney U test per task and replicate in Python.
    x, y = x[:, :8], y[:, :8]
    ours = probability_of_improvement(x, y, reps=300)
    points, cis = library.get_interval_estimates({"x,y": (x, y)}, metrics.probability_of_improvement, reps=300)
    assert ours.estimate == pytest.approx(float(points["x,y"]), abs=1e-12)
    assert (ours.low, ours.high) == pytest.approx(tuple(np.ravel(cis["x,y"]).tolist()), abs=0.05)


def test_exported_score_dict_gives_the_entries_iqm_in_rliable(rly, tmp_path):
    from dexbench.cli import main

    _, metrics = rly
    files = sorted(str(p) for p in ENTRIES.glob("*--lite-v1-test.json"))
    out = tmp_path / "scores.json"
    assert main(["leaderboard", "scores", *files, "--out", str(out)]) == 0
    scores = {k: np.asarray(v) for k, v in json.loads(out.read_text())["scores"].items()}
    for path in files:
        entry = json.loads(Path(path).read_text())
        rliable_iqm = float(metrics.aggregate_iqm(scores[entry["method"]["name"]]))
        assert rliable_iqm == pytest.approx(entry["aggregates"]["final_success"]["iqm"]["estimate"], abs=1e-12)
