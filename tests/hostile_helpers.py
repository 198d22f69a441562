"""Helpers of the hostile-input tests: CLI runners, a valid result built without simulating, a small board."""

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dexbench.cli import main
from dexbench.env_settings import EnvSettings
from dexbench.eval import EvalSettings, MethodInfo, RunRecord, build_result
from dexbench.eval.leaderboard import submit
from dexbench.eval.protocol import episode_seeds
from dexbench.eval.validation import ResultValidationError, validate_result

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
BASE = ["eval", "--objects", "cube", "--collision", "convex_hull", "--episodes", "1", "--max-steps", "3", "--quiet"]
needs_meshes = pytest.mark.needs_meshes


def _run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _cli(args, timeout=240, **kwargs):
    """``python -m dexbench.cli ARGS`` in a subprocess (a policy may end its process): (status, output)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-m", "dexbench.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        **kwargs,
    )
    return proc.returncode, proc.stdout + proc.stderr


def _unit(run, errors, successes=None, any_step=None):
    under = sum(e < 0.1 for e in errors)
    return {
        "run": run,
        "episodes": len(errors),
        "successes": under if successes is None else successes,
        "successes_any_step": max(under, 1) if any_step is None else any_step,
        "drops": 0,
        "final_rotation_error": list(errors),
    }


def synthetic(
    objects=("cube", "mug"),
    n_runs=2,
    errors=(0.05, 0.5, 1.0),
    env_kwargs=None,
    training="none",
    policies=None,
    seed_shift=0.0,
):
    """A valid result built without simulating (the raw counts are made up, and consistent)."""
    env = EnvSettings.from_kwargs({"collision": "convex_hull", **(env_kwargs or {})})
    settings = EvalSettings(episodes=len(errors), env=env)
    per_object = [
        {
            "object": name,
            "env_id": settings.env_id(name),
            "asset_sha256": "a" * 64,
            "episode_seeds": episode_seeds(name, len(errors)),
            "runs": [_unit(r, [e + 0.01 * r + 0.001 * k + seed_shift for e in errors]) for r in range(n_runs)],
        }
        for k, name in enumerate(objects)
    ]
    runs = [RunRecord(policy=p, model_sha256=d) for p, d in (policies or [(f"p{r}", None) for r in range(n_runs)])]
    return build_result(
        per_object,
        settings,
        split="custom",
        method=MethodInfo("wave", "scripted", training_objects=training),
        runs=runs,
    )


def issues(doc):
    try:
        validate_result(doc)
    except ResultValidationError as err:
        return err.issues
    return []


def paths(doc):
    return {issue.path for issue in issues(doc)}


def _board(tmp_path):
    root = tmp_path / "lb"
    (root / "entries").mkdir(parents=True)
    (root / "reported").mkdir()
    (root / "schema.json").write_text("{}")
    path = tmp_path / "r.json"
    path.write_text(json.dumps(synthetic()))
    submit(path, root / "entries")
    return root


def _results_in_another_order(doc):
    other = copy.deepcopy(doc)
    other["results"].reverse()
    for entry in other["results"]:
        entry["runs"].reverse()
        for run, unit in enumerate(entry["runs"]):
            unit["run"] = run
    other["task"]["env_ids"] = [e["env_id"] for e in other["results"]]
    other["method"]["name"] = "renamed copy"
    return build_result(
        [{k: v for k, v in e.items() if k != "summary"} for e in other["results"]],
        EvalSettings(episodes=3, env=EnvSettings(collision="convex_hull")),
        split="custom",
        method=MethodInfo("renamed copy", "scripted"),
        runs=[RunRecord("q0"), RunRecord("q1")],
    )


class _ArrayRaises:
    def __array__(self, dtype=None, copy=None):
        raise RuntimeError("no array for you")
