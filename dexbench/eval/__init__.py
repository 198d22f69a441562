"""Evaluation: policy cards, the policy protocol and loaders, the harness, statistics, results and leaderboard."""

from dexbench.eval.card import CARD_FILE, PolicyCard, PolicyCardError
from dexbench.eval.harness import evaluate
from dexbench.eval.policy import Policy, PolicyError, RandomPolicy, ZeroPolicy, load_policy_factory
from dexbench.eval.protocol import episode_seed
from dexbench.eval.results import (
    MethodInfo,
    ResultValidationError,
    RunRecord,
    build_result,
    load_result,
    validate_result,
    write_json_atomic,
)
from dexbench.eval.rollout import evaluate_unit
from dexbench.eval.settings import EvalSettings

__all__ = [
    "CARD_FILE",
    "EvalSettings",
    "MethodInfo",
    "Policy",
    "PolicyCard",
    "PolicyCardError",
    "PolicyError",
    "RandomPolicy",
    "ResultValidationError",
    "RunRecord",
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
