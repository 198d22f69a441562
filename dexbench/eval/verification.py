"""Which leaderboard numbers are verified: a ranked entry is one the project re-scores itself.

An entry whose settings its track ranks (:func:`~dexbench.eval.leaderboard.is_ranked`) is *verifiable* when
:func:`proof_issues` finds nothing:

- it was run on its track's engine (``TRACKS[track].mujoco``);
- every run's policy is a built-in (``random``, ``zero``) or a policy folder committed under
  :data:`CHECKPOINTS` (exactly ``model.zip`` and its card, regular files) whose ``model.zip`` has the run's
  ``model_sha256`` and whose card's loader is weights-only (nothing in the folder is executed).

The leaderboard ranks verifiable entries only; the others are listed as *self-reported*. CI re-scores every
ranked entry (:func:`rescore`): each run on :data:`SAMPLE_OBJECTS` objects drawn from the entry's own digest
(:func:`sample_objects`: a submitter cannot choose them without changing the entry, which draws anew), every
episode of each, and the re-scored per-episode final errors, counts and asset digests must equal the entry's
exactly. Nothing an entry declares skips that: an entry on another engine is not verifiable, so it never ranks.
"""

from __future__ import annotations

import hashlib
import json
import random
from pathlib import Path, PurePosixPath
from typing import Any

from dexbench.eval.protocol import TRACKS

#: Objects of an entry every run is re-scored on (all their episodes).
SAMPLE_OBJECTS = 2
#: Where committed policy folders live, relative to the repository root.
CHECKPOINTS = "leaderboard/checkpoints"
#: Policies that are part of dexbench itself (no file to verify).
BUILTIN_POLICIES = ("random", "zero")


def entry_digest(doc: dict[str, Any]) -> str:
    """sha256 of the entry's canonical JSON: any change to any field draws another sample."""
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


def sample_objects(doc: dict[str, Any], k: int = SAMPLE_OBJECTS) -> list[str]:
    """The objects CI re-scores every run of ``doc`` on: ``k`` drawn from its digest (sorted names)."""
    names = sorted({r["object"] for r in doc["results"]})
    return sorted(random.Random(int(entry_digest(doc), 16)).sample(names, min(k, len(names))))


def _folder(root: Path, policy: str) -> tuple[Path | None, str | None]:
    """The committed policy folder a run names (``<CHECKPOINTS>/.../model.zip``), or why it is not one."""
    path = PurePosixPath(policy)
    inside = path.parts[: len(PurePosixPath(CHECKPOINTS).parts)] == PurePosixPath(CHECKPOINTS).parts
    if path.is_absolute() or ".." in path.parts or not inside or path.name != "model.zip":
        return None, f"policy {policy!r} is not a model.zip committed under {CHECKPOINTS}/"
    folder = root / Path(*path.parts[:-1])
    if not folder.is_dir() or folder.is_symlink():
        return None, f"policy {policy!r}: no committed policy folder {path.parent}/"
    return folder, None


def _run_issue(root: Path, run: dict[str, Any]) -> str | None:
    from dexbench.eval.card import card_beside
    from dexbench.eval.policy import model_sha256, policy_loader, resolve_policy_spec

    policy = run["policy"]
    if policy in BUILTIN_POLICIES:
        return None
    folder, why = _folder(root, policy)
    if folder is None:
        return why
    try:
        model = resolve_policy_spec(str(folder))  # exactly model.zip and its card, regular files
        card = card_beside(model)
        if card is None:
            return f"policy {policy!r} has no policy card"
        if not getattr(policy_loader(card.loader), "weights_only", False):
            return f"policy {policy!r}: its card's loader {card.loader!r} is not weights-only"
    except Exception as err:  # noqa: BLE001 - any failure to read a submitted folder means: not verifiable
        return f"policy {policy!r}: {str(err).splitlines()[0][:200]}"
    if model_sha256(model) != run.get("model_sha256"):
        return f"policy {policy!r}: its model.zip is not the one the entry recorded (model_sha256 differs)"
    return None


def proof_issues(doc: dict[str, Any], root: str | Path) -> list[str]:
    """Why CI cannot re-score ``doc`` from files committed under ``root`` (the repository); empty: verifiable."""
    from dexbench.eval.validation import result_track

    root = Path(root)
    issues = []
    engine, track = doc["libraries"]["mujoco"], TRACKS[result_track(doc)]
    if engine != track.mujoco:
        issues.append(f"run on mujoco {engine}; the {track.name} track's engine is {track.mujoco}")
    for i, run in enumerate(doc["runs"]):
        why = _run_issue(root, run)
        if why:
            issues.append(f"run {i}: {why}")
    return issues


def _settings(doc: dict[str, Any]) -> Any:
    from dexbench.eval.settings import EvalSettings
    from dexbench.eval.validation import result_env

    ev = doc["evaluation"]
    return EvalSettings(
        episodes=ev["episodes_per_object"],
        max_steps=ev["max_steps"],
        env=result_env(doc),
        observation=doc["method"]["observation"],
        point_cloud=ev.get("point_cloud"),
    )


def _outcome(unit: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in unit.items() if k not in ("run", "asset_sha256")}


def _difference(again: dict[str, Any], committed: dict[str, Any]) -> str:
    for key in ("episodes", "successes", "successes_any_step", "drops"):
        if again.get(key) != committed.get(key):
            return f"{key} {again.get(key)} (the entry: {committed.get(key)})"
    for e, (a, c) in enumerate(zip(again["final_rotation_error"], committed["final_rotation_error"], strict=False)):
        if a != c:
            return f"episode {e}'s final error {a!r} (the entry: {c!r})"
    return "the final errors differ in number"


def rescore(doc: dict[str, Any], root: str | Path, objects: list[str] | None = None) -> list[str]:
    """Re-score every run of a verifiable ``doc`` on ``objects`` (default: :func:`sample_objects`); the mismatches.

    The units (run, object) run as ``dexbench eval`` runs them (worker processes, policy code never trusted) with
    the entry's settings; each unit's episode counts, final errors and asset digest must equal the entry's.
    Raises ``ValueError`` when the entry is not verifiable (:func:`proof_issues`).
    """
    from dexbench.eval.harness import evaluate
    from dexbench.eval.policy import resolve_policy_spec

    root = Path(root)
    issues = proof_issues(doc, root)
    if issues:
        raise ValueError("not verifiable: " + "; ".join(issues))
    objects = sample_objects(doc) if objects is None else list(objects)
    specs = [
        run["policy"]
        if run["policy"] in BUILTIN_POLICIES
        else resolve_policy_spec(str(_folder(root, run["policy"])[0]))
        for run in doc["runs"]
    ]
    again = evaluate(specs, objects, _settings(doc), isolate=True, trust_policy_code=False)
    by_object = {r["object"]: r for r in doc["results"]}
    mismatches = []
    for record in again:
        entry = by_object[record["object"]]
        for unit in record["runs"]:
            committed = next(u for u in entry["runs"] if u["run"] == unit["run"])
            where = f"run {unit['run']} on {record['object']}"
            if _outcome(unit) != _outcome(committed):
                mismatches.append(f"{where}: re-scored {_difference(_outcome(unit), _outcome(committed))}")
        if entry.get("asset_sha256") not in (None, record.get("asset_sha256")):
            mismatches.append(f"{record['object']}: its asset digest differs from the entry's")
    return mismatches


__all__ = [
    "BUILTIN_POLICIES",
    "CHECKPOINTS",
    "SAMPLE_OBJECTS",
    "entry_digest",
    "proof_issues",
    "rescore",
    "sample_objects",
]
