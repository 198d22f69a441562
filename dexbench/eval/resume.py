"""What an interrupted evaluation may reuse: the identity a progress file is keyed by, and each unit's check."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dexbench.checks import is_int
from dexbench.eval.protocol import PROTOCOL_VERSION
from dexbench.eval.provenance import engine_record, policy_identity
from dexbench.eval.sandbox import PolicyLike
from dexbench.eval.settings import EvalSettings
from dexbench.tasks import get_task


def evaluation_identity(runs: list[PolicyLike], objects: list[str], settings: EvalSettings) -> dict[str, Any]:
    """Everything a unit's result depends on (the resume fingerprint hashes it).

    The policies (spec and the digest of every file each reads: model, card, normaliser, factory code), the
    objects, the settings, the protocol, the env id and version, the dexbench, MuJoCo and asset pipeline
    versions. Each unit also records its object's asset digest, which the result compares.
    """
    return {
        "runs": [policy_identity(p) for p in runs],
        "objects": list(objects),
        "settings": settings.to_dict(),
        "protocol": PROTOCOL_VERSION,
        "env": settings.env_id(objects[0]),
        "engine": engine_record(),
    }


#: The keys of a unit record, as :func:`evaluate_unit` writes it.
UNIT_KEYS = frozenset(
    ["run", "episodes", "successes", "successes_any_step", "drops", "final_rotation_error", "asset_sha256"]
)


def unit_problem(name: str, unit: Any, n_runs: int, objects: list[str], settings: EvalSettings) -> str | None:
    """Why a saved unit ``"<run>/<object>"`` is not one this harness wrote for this evaluation (``None``: it is)."""
    run_text, _, obj = name.partition("/")
    if not run_text.isdigit() or int(run_text) >= n_runs or obj not in objects:
        return "not a unit of this evaluation"
    if not isinstance(unit, dict) or set(unit) != UNIT_KEYS:
        return f"keys must be {sorted(UNIT_KEYS)}"
    counts = [unit[k] for k in ("run", "episodes", "successes", "successes_any_step", "drops")]
    if not all(is_int(v) and v >= 0 for v in counts) or unit["run"] != int(run_text):
        return "counts must be integers >= 0 and run its run"
    if unit["episodes"] != settings.episodes or max(counts[2:]) > settings.episodes:
        return f"counts of {unit['episodes']} episodes, expected at most {settings.episodes}"
    errors = unit["final_rotation_error"]
    if (
        not isinstance(errors, list)
        or len(errors) != settings.episodes
        or not all(isinstance(e, float) and 0.0 <= e <= math.pi + 1e-9 for e in errors)
    ):
        return f"final_rotation_error must be {settings.episodes} angles in [0, pi]"
    successes = int(np.sum(get_task(settings.task).success(np.array(errors), settings.env.task_config)))
    if unit["successes"] != successes or unit["successes"] > unit["successes_any_step"]:
        return "success counts do not match the final errors"
    digest = unit["asset_sha256"]
    if digest is not None and (not isinstance(digest, str) or len(digest) != 64):
        return "asset_sha256 must be a sha256 hex digest or null"
    return None


__all__ = ["UNIT_KEYS", "evaluation_identity", "unit_problem"]
