"""``dexbench eval`` from parsed arguments: every argument checked before any work, then the result written.

Settings come from the policy cards of trained runs (task, observation, point-cloud settings, env kwargs
including collision, training facts, hyperparameters); command-line flags override them, except that a card
which states its task is never evaluated on another one.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dexbench.eval.card import (
    LABEL_PATTERN,
    METHOD_NAME_PATTERN,
    PolicyCard,
    PolicyCardError,
    card_beside,
    check_json_value,
    strict_json_loads,
)
from dexbench.eval.outputs import check_out_path, is_stdout, write_output
from dexbench.eval.policy import load_policy_factory, model_sha256, policy_files, resolve_policy_spec
from dexbench.eval.progress import progress_path
from dexbench.eval.protocol import DEFAULT_TRACK, TRACKS, episode_seeds, track_for
from dexbench.eval.results import MethodInfo, RunRecord, build_result
from dexbench.eval.settings import EvalSettings
from dexbench.eval.validation import ResultValidationError, validate_result
from dexbench.objects import SPLITS
from dexbench.tasks import DEFAULT_TASK

MAX_COMMAND = 4000
MAX_NOTES = 500
MAX_HYPERPARAMETERS_CHARS = 100_000
#: Card fields every run of one submission must share (they define the method and its evaluation).
SHARED_CARD_FIELDS = ("method_name", "algorithm", "task", "observation", "point_cloud", "env_kwargs")


@dataclass(frozen=True)
class EvalRequest:
    """A fully checked ``dexbench eval`` invocation."""

    policies: list[str]
    objects: tuple[str, ...]
    split: str
    settings: EvalSettings
    method: MethodInfo
    runs: list[RunRecord]
    command: str
    compute_notes: str | None
    out: Path
    progress_file: Path | None
    inputs: tuple[Path, ...] = ()
    track: str = DEFAULT_TRACK
    #: Where a setting came from, by result field (``episodes_per_object``, ``max_steps``, ``env_kwargs.<key>``).
    sources: dict[str, str] = field(default_factory=dict)


def _text(flag: str, value: str, pattern: str) -> str:
    if not re.fullmatch(pattern, value):
        raise ValueError(f"{flag} {value!r:.100}: must match {pattern} (one line, no control characters)")
    return value


def _one_line(flag: str, value: str | None, limit: int) -> str | None:
    if value is not None and (len(value) > limit or not value.isprintable()):
        raise ValueError(f"{flag}: one line of printable text, at most {limit} characters")
    return value


def _cards(policies: list[str]) -> list[PolicyCard | None]:
    cards = []
    for spec in policies:
        load_policy_factory(spec)  # a bad spec fails here, before any env is built
        cards.append(card_beside(spec) if spec.endswith(".zip") and not spec.startswith("sb3:") else None)
    if any(cards) and not all(cards):
        raise ValueError("--policy: every run of a submission needs a policy card, or none does")
    first = cards[0]
    for spec, card in zip(policies, cards, strict=True):
        differ = [f for f in SHARED_CARD_FIELDS if card and first and getattr(card, f) != getattr(first, f)]
        if differ:
            raise ValueError(
                f"--policy {spec}: its card differs from the first run's in {differ}; the runs of "
                "one submission are one method (same settings, different training seeds)"
            )
    return cards


def _task(args: argparse.Namespace, card: PolicyCard | None) -> str:
    """``--task``, else the card's stated task, else the default; a card's stated task is never overridden."""
    stated = card.task if card else None
    task = args.task or stated or DEFAULT_TASK
    if stated is not None and task != stated:
        raise ValueError(
            f"--task {task}: the policy card of {args.policy[0]} states it was trained on task "
            f"{stated!r}; evaluate it with --task {stated}"
        )
    return task


def _settings(args: argparse.Namespace, card: PolicyCard | None) -> tuple[str, EvalSettings]:
    """The evaluation's track and settings: the flags, else the policy card, else the track's.

    Without ``--track``, the track is the one whose env settings the evaluation ends up with
    (:func:`~dexbench.eval.protocol.track_for`), else the default (the settings are recomputed only when another
    track is chosen: its episodes and steps are then its own).
    """
    if getattr(args, "track", None) is not None:
        return args.track, _settings_on(args.track, args, card)
    settings = _settings_on(DEFAULT_TRACK, args, card)
    inferred = track_for(settings.env)
    if inferred == DEFAULT_TRACK:
        return DEFAULT_TRACK, settings
    return inferred, _settings_on(inferred, args, card)


def _settings_on(track: str, args: argparse.Namespace, card: PolicyCard | None) -> EvalSettings:
    """Flags over the card over ``track``'s ranked settings: one :class:`EvalSettings`, its env settings once."""
    spec, task = TRACKS[track], _task(args, card)
    if not spec.offers(task):
        offered = ", ".join(spec.tasks or ())
        raise ValueError(f"--track {track} ranks the {offered} task only; evaluate task {task!r} on another track")
    env = (card.env if card else spec.env_for(task)).replace(task=task)
    if args.collision is not None:
        env = env.replace(collision=args.collision)
    if getattr(args, "hand", None) is not None:
        env = env.replace(hand=args.hand)
    settings = EvalSettings.for_track(spec, task, env=env)
    if card:  # its observation and clouds; the track's episodes and steps, the env settings above
        settings = EvalSettings.from_card(card, episodes=settings.episodes, max_steps=settings.max_steps, env=env)
    flags = (("episodes", args.episodes), ("max_steps", args.max_steps))
    overrides: dict[str, Any] = {k: v for k, v in flags if v is not None}
    observation = args.observation or settings.observation
    cloud = settings.point_cloud if observation == "point_cloud" else None
    if observation == "point_cloud" and (cloud is None or args.num_points):
        cloud = {**(cloud or default_point_cloud()), **({"num_points": args.num_points} if args.num_points else {})}
    elif args.num_points:
        raise ValueError("--num-points needs --observation point_cloud (or a point-cloud policy card)")
    return settings.replace(observation=observation, point_cloud=cloud, **overrides)


def default_point_cloud() -> dict[str, Any]:
    """The point-cloud wrapper's default settings as a dict."""
    from dexbench.wrappers import point_cloud

    if hasattr(point_cloud, "PointCloudSettings"):
        return point_cloud.PointCloudSettings().to_dict()
    return {"num_points": 128}


def _training_objects(value: str | None, cards: list[PolicyCard | None]) -> str | list[str]:
    from dexbench.objects import objects_of

    if value is None:
        if cards[0] is None:
            return "none"
        names = tuple(cards[0].training["objects"])
    elif value in ("none", *SPLITS):
        return value
    else:
        names = tuple(n for n in re.split(r"[,\s]+", value.strip()) if n)
        if not names or len(set(names)) != len(names):
            raise ValueError(
                f"--training-objects {value!r:.100}: none | train | test | all | lite | distinct object names"
            )
        objects_of(list(names))  # unknown names: a clear error naming the closest
    for split, members in SPLITS.items():
        if names == tuple(members):
            return split
    return list(names)


def _hyperparameters(value: str | None, card: PolicyCard | None) -> dict[str, Any]:
    if value is None:
        return dict(card.hyperparameters) if card else {}
    if len(value) > MAX_HYPERPARAMETERS_CHARS:
        raise ValueError(f"--hyperparameters: longer than {MAX_HYPERPARAMETERS_CHARS} characters")
    try:
        parsed = strict_json_loads(value)
    except RecursionError:
        raise ValueError("--hyperparameters: JSON nested too deeply") from None
    except ValueError as err:
        raise ValueError(
            f"--hyperparameters is not valid JSON ({err}); give an object, e.g. '{{\"lr\": 0.001}}'"
        ) from None
    if not isinstance(parsed, dict):
        raise ValueError(f"--hyperparameters must be a JSON object, got {type(parsed).__name__}")
    try:
        check_json_value("hyperparameters", parsed)
    except PolicyCardError as err:
        raise ValueError(f"--hyperparameters: {str(err).split(': ', 1)[-1]}") from None
    return parsed


def _method(args: argparse.Namespace, cards: list[PolicyCard | None]) -> MethodInfo:
    card, spec = cards[0], args.policy[0]
    fallback = re.sub(r"[^A-Za-z0-9 ._+()-]", "-", Path(spec).parent.name if spec.endswith(".zip") else spec)
    fallback = fallback.strip("-. ")[:80] or "policy"
    name = args.method_name or (card.method_name if card else fallback)
    algorithm = args.algorithm or (card.algorithm if card else "sb3" if spec.endswith(".zip") else fallback[:64])
    return MethodInfo(
        name=_text("--method-name", name, METHOD_NAME_PATTERN),
        algorithm=_text("--algorithm", algorithm, LABEL_PATTERN),
        training_objects=_training_objects(args.training_objects, cards),
        hyperparameters=_hyperparameters(args.hyperparameters, card),
    )


def _runs(args: argparse.Namespace, cards: list[PolicyCard | None]) -> list[RunRecord]:
    runs: list[RunRecord] = []
    for spec, card in zip(args.policy, cards, strict=True):
        steps = (
            args.training_env_steps
            if args.training_env_steps is not None
            else (card.training["env_steps"] if card else 0)
        )
        digest = model_sha256(spec)
        same = [run.policy for run in runs if digest is not None and run.model_sha256 == digest]
        if same:
            raise ValueError(
                f"--policy {spec}: the same model as --policy {same[0]} (identical file); each "
                "training run is its own model, given once"
            )
        runs.append(
            RunRecord(
                policy=spec,
                training_seed=card.training["seed"] if card else None,
                training_env_steps=int(steps),
                model_sha256=digest,
            )
        )
    return runs


def check_track(track: str, method: MethodInfo, runs: list[RunRecord]) -> None:
    """Refuse an evaluation whose declared training breaks ``track``'s rules (its objects, its env-step budget).

    The error is one line naming the rule (a task the track has no table for is refused with the settings).
    """
    issues = TRACKS[track].training_issues(method.training_objects, [run.training_env_steps for run in runs])
    if issues:
        raise ValueError(
            f"--track {track}: the declared training does not fit the track: {'; '.join(issues)} "
            "(from the policy cards, or --training-objects / --training-env-steps)"
        )


def _inputs(policies: list[str]) -> tuple[Path, ...]:
    """Every file the evaluation reads (models, cards, normaliser statistics, factory code)."""
    return tuple(path for spec in policies for path in policy_files(spec))


def _preview(request: EvalRequest) -> None:
    """Validate the result's metadata now (a one-object mock of the result): no limit is found after the work."""
    name = request.objects[0]
    unit = {
        "episodes": request.settings.episodes,
        "successes": 0,
        "successes_any_step": 0,
        "drops": 0,
        "final_rotation_error": [3.0] * request.settings.episodes,
    }
    mock = [
        {
            "object": name,
            "env_id": request.settings.env_id(name),
            "asset_sha256": None,
            "episode_seeds": episode_seeds(name, request.settings.episodes),
            "runs": [{"run": r, **unit} for r in range(len(request.runs))],
        }
    ]
    doc = build_result(
        mock,
        request.settings,
        split="custom",
        method=request.method,
        runs=request.runs,
        compute_notes=request.compute_notes,
        command=request.command,
        track=request.track,
    )
    try:
        validate_result(doc, "the result")
    except ResultValidationError as err:
        first = err.issues[0]
        raise ValueError(
            f"the result would be refused: {first.path}: {first.message} (rule: {first.rule}); "
            "fix the argument or card that sets it"
        ) from None


def _sources(args: argparse.Namespace, card: PolicyCard | None) -> dict[str, str]:
    """Where each setting of the evaluation came from: its flag, else the policy card, else the track."""
    fallback = "from the policy card" if card else "the track's default"
    out = {
        "episodes_per_object": "from --episodes" if args.episodes is not None else fallback,
        "max_steps": "from --max-steps" if args.max_steps is not None else fallback,
        "env_kwargs.collision": "from --collision" if args.collision is not None else fallback,
    }
    if getattr(args, "hand", None) is not None:
        out["env_kwargs.hand"] = "from --hand"
    for key in card.env_kwargs if card else ():
        out.setdefault(f"env_kwargs.{key}", "from the policy card")
    return out


def ranking_line(doc: dict[str, Any], sources: dict[str, str] | None = None) -> str:
    """``track full (DexRotate v2, test split): ranked``, ``...: self-reported until ...`` or ``...: unranked: ...``."""
    from dexbench.eval.leaderboard import ranking_issues
    from dexbench.eval.validation import result_task, result_track

    task = doc["task"]
    where = f"track {result_track(doc)} ({result_task(doc).id_prefix} v{task['env_version']}, {task['split']} split)"
    reasons = ranking_issues(doc, sources)
    line = f"{where}: ranked" if not reasons else f"{where}: unranked: " + "; ".join(reasons)
    if not reasons:
        from dexbench.eval.verification import proof_issues

        unproven = proof_issues(doc, Path.cwd())
        if unproven:  # the track's settings, but nothing CI could re-score from this checkout
            line = f"{where}: self-reported until CI can re-score it ({unproven[0]}), then ranked"
    return line + engine_caveat(doc)


def engine_caveat(doc: dict[str, Any]) -> str:
    """``""``, or what differs from the track's engine or this asset pipeline and what that means."""
    from dexbench.eval.leaderboard import engine_notes

    note = engine_notes([(Path("result"), doc)])[Path("result")]
    return f"; {note}: does not reproduce the committed entries exactly" if note else ""


def prepare_request(args: argparse.Namespace, objects: tuple[str, ...]) -> EvalRequest:
    """Check every ``dexbench eval`` argument (policies, cards, names, JSON, output path) and build the request.

    ``objects``: the objects to evaluate on, as the command line selected them (``--objects`` or ``--split``).
    """
    out = Path(args.out)
    check_out_path(out)
    if not objects:
        raise ValueError("no objects to evaluate on")
    if len(args.policy) > 100:
        raise ValueError("--policy: at most 100 training runs")
    notes = _one_line("--compute-notes", args.compute_notes, MAX_NOTES)
    args.policy = [resolve_policy_spec(spec) for spec in args.policy]
    cards = _cards(list(args.policy))
    method = _method(args, cards)
    explicit = getattr(args, "track", None) is not None
    (track, settings), runs = _settings(args, cards[0]), _runs(args, cards)
    if not explicit and TRACKS[track].training_issues(method.training_objects, [r.training_env_steps for r in runs]):
        track = DEFAULT_TRACK  # inferred from the settings, but the training breaks its rules: unranked there
        settings = _settings_on(track, args, cards[0])
    check_track(track, method, runs)
    inputs = _inputs(list(args.policy))
    progress = None if is_stdout(out) else progress_path(out)
    check_out_path(out, inputs=inputs)
    if progress is not None:
        check_out_path(progress, "--out (its progress file)", inputs=inputs)
    command = args.command_line if args.command_line is not None else "dexbench " + shlex.join(args.argv)
    request = EvalRequest(
        policies=list(args.policy),
        objects=objects,
        split="custom" if args.objects else args.split,
        settings=settings,
        method=method,
        runs=runs,
        track=track,
        command=_one_line("the command line", command, MAX_COMMAND),
        compute_notes=notes,
        out=out,
        progress_file=progress,
        inputs=inputs,
        sources=_sources(args, cards[0]),
    )
    _preview(request)
    return request


def write_request_result(request: EvalRequest, per_object: list[dict[str, Any]], wall: float, jobs: int) -> None:
    """Build, validate and atomically write the result; drop the progress file; print a one-line summary."""
    episodes = len(request.objects) * len(request.runs) * request.settings.episodes
    doc = build_result(
        per_object,
        request.settings,
        split=request.split,
        method=request.method,
        runs=request.runs,
        compute_notes=request.compute_notes,
        command=request.command,
        track=request.track,
        timing={"wall_s": wall, "episodes_per_s": episodes / max(wall, 1e-9), "jobs": jobs},
    )
    validate_result(doc, str(request.out))  # never write a file the leaderboard would refuse
    write_output(request.out, json.dumps(doc, indent=1, allow_nan=False) + "\n", inputs=request.inputs)
    if request.progress_file is not None:
        Path(request.progress_file).unlink(missing_ok=True)
    fs = doc["aggregates"]["final_success"]
    print(
        f"{request.out}: {len(request.objects)} objects x {len(request.runs)} runs x {request.settings.episodes} "
        f"episodes in {wall:.1f} s ({episodes / max(wall, 1e-9):.2f} episodes/s); final success mean "
        f"{fs['mean']['estimate']:.3f}, IQM {fs['iqm']['estimate']:.3f} [{fs['iqm']['ci'][0]:.3f}, "
        f"{fs['iqm']['ci'][1]:.3f}]",
        file=sys.stderr,
    )
    print(f"{request.out}: {ranking_line(doc, request.sources)}", file=sys.stderr)
