"""The derived numbers of a result: per-object summaries and split aggregates, recomputed from raw counts.

A result's ``summary`` (per object) and ``aggregates`` (per split) are functions of its raw counts; the writer
(:mod:`dexbench.eval.results`) and the validator (:mod:`dexbench.eval.validation`) both compute them here.
Aggregates follow rliable: IQM and mean over the ``(runs, objects)`` score matrix, with the protocol's
stratified bootstrap over runs within each object (:data:`~dexbench.eval.protocol.BOOTSTRAP`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dexbench.eval import stats
from dexbench.eval.protocol import BOOTSTRAP


def score_matrix(per_object: list[dict[str, Any]], key: str = "successes") -> np.ndarray:
    """``(n_runs, n_objects)`` matrix of per-run rates of ``key`` (``successes``, ``drops``, ...)."""
    return np.array(
        [[unit[key] / unit["episodes"] for unit in entry["runs"]] for entry in per_object], dtype=np.float64
    ).T


def _rate_metric(scores: np.ndarray) -> dict[str, Any]:
    out = {}
    for name, metric in stats.METRICS.items():
        ci = stats.stratified_bootstrap_ci(
            scores, metric, reps=BOOTSTRAP["reps"], level=BOOTSTRAP["level"], seed=BOOTSTRAP["seed"]
        )
        out[name] = {"estimate": ci.estimate, "ci": [ci.low, ci.high]}
    return out


def object_summary(entry: dict[str, Any]) -> dict[str, float]:
    """Per-object rates over all runs and episodes, from raw counts."""
    episodes = sum(u["episodes"] for u in entry["runs"])
    errors = [e for u in entry["runs"] for e in u["final_rotation_error"]]
    return {
        "final_success": sum(u["successes"] for u in entry["runs"]) / episodes,
        "any_step_success": sum(u["successes_any_step"] for u in entry["runs"]) / episodes,
        "drop_rate": sum(u["drops"] for u in entry["runs"]) / episodes,
        "final_rotation_error_mean": float(np.mean(errors)),
    }


def compute_aggregates(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Split-level aggregates (mean and IQM over runs x objects, stratified-bootstrap CIs) from raw counts."""
    return {
        "final_success": _rate_metric(score_matrix(results, "successes")),
        "any_step_success": _rate_metric(score_matrix(results, "successes_any_step")),
        "drop_rate": _rate_metric(score_matrix(results, "drops")),
        "final_rotation_error_mean": float(
            np.mean([e for r in results for u in r["runs"] for e in u["final_rotation_error"]])
        ),
    }


__all__ = ["compute_aggregates", "object_summary", "score_matrix"]
