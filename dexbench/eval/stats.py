"""Aggregate statistics: mean, interquartile mean (IQM) and a stratified bootstrap confidence interval.

Scores form a matrix ``(n_runs, n_tasks)``: one row per seed, one column per object (each entry the
success rate of that seed's episodes on that object). As in rliable (Agarwal et al., 2021), the stratified
bootstrap resamples runs with replacement independently within each task, and the IQM is the mean of the
middle 50% of all scores (``scipy.stats.trim_mean(..., 0.25)`` over the flattened matrix). This is a
small numpy re-implementation: rliable 1.2.0 breaks with pandas 3 and ignores ``random_state``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Metric = Callable[[np.ndarray], float]

DEFAULT_REPS = 2000
DEFAULT_SEED = 0
DEFAULT_LEVEL = 0.95
#: Resampled scores held in memory at once by the bootstrap (about 8 MB of float64).
_CHUNK_ELEMENTS = 1_000_000


def mean(scores: np.ndarray) -> float:
    """Mean over every run and task."""
    return float(np.mean(scores))


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: drop the lowest and highest 25% of all scores, average the rest.

    Matches ``scipy.stats.trim_mean(scores, 0.25, axis=None)``: ``int(0.25 * n)`` values are cut from
    each end of the sorted scores.
    """
    flat = np.sort(np.asarray(scores, dtype=np.float64).ravel())
    cut = int(0.25 * flat.size)
    return float(flat[cut : flat.size - cut].mean())


METRICS: dict[str, Metric] = {"mean": mean, "iqm": iqm}


def _mean_batched(samples: np.ndarray) -> np.ndarray:
    return samples.reshape(samples.shape[0], -1).mean(axis=1)


def _iqm_batched(samples: np.ndarray) -> np.ndarray:
    flat = np.sort(samples.reshape(samples.shape[0], -1), axis=1)
    cut = int(0.25 * flat.shape[1])
    return flat[:, cut : flat.shape[1] - cut].mean(axis=1)


#: Vectorised forms of the built-in metrics over a stack of resampled matrices (same values, one numpy call).
_BATCHED: dict[Metric, Callable[[np.ndarray], np.ndarray]] = {mean: _mean_batched, iqm: _iqm_batched}


@dataclass(frozen=True)
class Interval:
    """A point estimate with a bootstrap confidence interval."""

    estimate: float
    low: float
    high: float


def stratified_bootstrap_ci(
    scores: np.ndarray,
    metric: Metric,
    reps: int = DEFAULT_REPS,
    level: float = DEFAULT_LEVEL,
    seed: int = DEFAULT_SEED,
) -> Interval:
    """Percentile CI of ``metric`` under the stratified (per-task) bootstrap of runs.

    Args:
        scores: ``(n_runs, n_tasks)`` matrix.
        metric: maps a score matrix to a number (e.g. :func:`iqm`).
        reps: bootstrap replicates.
        level: confidence level (0.95: the 2.5th and 97.5th percentiles).
        seed: seed of the resampling; the same seed gives the same interval.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 2 or 0 in scores.shape:
        raise ValueError(f"scores must be a non-empty (n_runs, n_tasks) matrix, got shape {scores.shape}")
    n_runs, n_tasks = scores.shape
    rng = np.random.default_rng(seed)
    cols = np.arange(n_tasks)
    # Replicates in chunks of bounded memory; drawing a chunk's row indices in one call gives the same stream
    # as drawing them replicate by replicate.
    batched = _BATCHED.get(metric)
    chunk = max(1, _CHUNK_ELEMENTS // (n_runs * n_tasks))
    parts = []
    for start in range(0, reps, chunk):
        rows = rng.integers(0, n_runs, size=(min(chunk, reps - start), n_runs, n_tasks))
        if batched is not None:
            parts.append(batched(scores[rows, cols]))
        else:
            parts.append(np.array([metric(scores[r, cols]) for r in rows]))
    return _percentile_interval(metric(scores), np.concatenate(parts), level)


def _percentile_interval(estimate: float, replicates: np.ndarray, level: float) -> Interval:
    """``estimate`` with the percentile interval of its bootstrap ``replicates`` at ``level``."""
    alpha = (1.0 - level) / 2.0
    low, high = np.percentile(replicates, [100 * alpha, 100 * (1 - alpha)])
    return Interval(float(estimate), float(low), float(high))


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of stacks ``(..., n_x, n_tasks)`` and ``(..., n_y, n_tasks)``, averaged over tasks.

    Per task: the share of run pairs where X beats Y, ties counting one half.
    """
    wins = (x[..., :, None, :] > y[..., None, :, :]) + 0.5 * (x[..., :, None, :] == y[..., None, :, :])
    return wins.mean(axis=(-3, -2)).mean(axis=-1)


def probability_of_improvement(
    x: np.ndarray,
    y: np.ndarray,
    reps: int = DEFAULT_REPS,
    level: float = DEFAULT_LEVEL,
    seed: int = DEFAULT_SEED,
) -> Interval:
    """Rliable's probability of improvement P(X > Y) with its stratified-bootstrap percentile CI.

    ``x``: ``(n_x, n_tasks)`` and ``y``: ``(n_y, n_tasks)`` score matrices of two methods on the same tasks. Per
    task, P(X_m > Y_m) is the Mann-Whitney statistic over run pairs (ties one half); the estimate averages it over
    tasks. The bootstrap resamples each method's runs with replacement, independently within each task.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or 0 in x.shape or 0 in y.shape or x.shape[1] != y.shape[1]:
        raise ValueError(
            f"x and y must be non-empty (n_runs, n_tasks) matrices on the same tasks, got shapes "
            f"{x.shape} and {y.shape}"
        )
    rng = np.random.default_rng(seed)
    cols = np.arange(x.shape[1])
    rows_x = rng.integers(0, x.shape[0], size=(reps, x.shape[0], x.shape[1]))
    rows_y = rng.integers(0, y.shape[0], size=(reps, y.shape[0], y.shape[1]))
    return _percentile_interval(_improvement(x, y), _improvement(x[rows_x, cols], y[rows_y, cols]), level)
