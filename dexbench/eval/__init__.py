"""Evaluation: policy protocol and loaders, the harness, statistics, result files and the leaderboard."""

from dexbench.eval.harness import EvalSettings, episode_seed, evaluate, evaluate_unit
from dexbench.eval.policy import Policy, RandomPolicy, ZeroPolicy, load_policy_factory
from dexbench.eval.results import (
    ResultValidationError,
    build_result,
    load_result,
    validate_result,
    write_json_atomic,
)

__all__ = [
    "EvalSettings",
    "Policy",
    "RandomPolicy",
    "ResultValidationError",
    "ZeroPolicy",
    "build_result",
    "episode_seed",
    "evaluate",
    "evaluate_unit",
    "load_policy_factory",
    "load_result",
    "validate_result",
    "write_json_atomic",
]
