"""The evaluation harness: R training runs (one policy each), each on every object for E fixed-seed episodes.

Work is split into units (run, object), run here or on worker processes (:mod:`dexbench.eval.workers`), resumed
from a progress file (:mod:`dexbench.eval.resume`). Each unit runs in a fresh env
(:mod:`dexbench.eval.rollout`) under the policy sandbox (:mod:`dexbench.eval.sandbox`) with the evaluation's
settings (:mod:`dexbench.eval.settings`); a policy factory gets a seed of the run and object. Results therefore do
not depend on how many processes run the units (``jobs``) or in which order they finish.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from dexbench.checks import is_int
from dexbench.eval.policy import load_policy_factory, resolve_policy_spec
from dexbench.eval.progress import Progress, fingerprint
from dexbench.eval.protocol import episode_seeds
from dexbench.eval.resume import evaluation_identity, unit_problem
from dexbench.eval.rollout import evaluate_unit, preflight
from dexbench.eval.sandbox import PolicyLike, policy_label
from dexbench.eval.settings import DEFAULT_SETTINGS, EvalSettings
from dexbench.eval.workers import DEFAULT_STEP_TIMEOUT, MAX_STEP_TIMEOUT, STEP_WATCH, run_in_workers


def evaluate(
    policies: PolicyLike | Sequence[PolicyLike],
    objects: str | Sequence[str],
    settings: EvalSettings = DEFAULT_SETTINGS,
    jobs: int = 1,
    progress: Callable[[int, int], None] | bool = False,
    progress_file: str | Path | None = None,
    *,
    isolate: bool | None = None,
    step_timeout: float | None = DEFAULT_STEP_TIMEOUT,
    trust_policy_code: bool = False,
) -> list[dict[str, Any]]:
    """Evaluate each run's policy on ``objects``; one record per object with its per-run units, in order.

    ``policies``: one policy or one per training run; spec strings (see :mod:`dexbench.eval.policy`) or, with
    ``jobs=1``, policy objects. ``objects``: object names (one name is one object). ``progress=True`` shows a
    tqdm bar; a callable gets ``(done, total)``. ``progress_file``: finished units are saved there and skipped
    by a re-run with the same fingerprint (spec strings only).

    ``isolate``: run the policies in worker processes (default: when ``jobs > 1``; ``dexbench eval`` always
    does), where a lost worker is detected (its unit is retried once) and a hung policy is killed.
    ``step_timeout``: seconds one policy call may take (``None``: no limit; in this process the limit needs
    the main thread and only interrupts Python code). ``trust_policy_code``: allow policy files whose loading runs
    code from them (:mod:`dexbench.eval.policy`, "Trust"); off, only weights-only checkpoints and built-ins load.
    """
    from dexbench.eval.policy import trust_policy_code as trusting

    with trusting(trust_policy_code):
        return _evaluate(policies, objects, settings, jobs, progress, progress_file, isolate, step_timeout)


def _evaluate(
    policies: PolicyLike | Sequence[PolicyLike],
    objects: str | Sequence[str],
    settings: EvalSettings,
    jobs: int,
    progress: Callable[[int, int], None] | bool,
    progress_file: str | Path | None,
    isolate: bool | None,
    step_timeout: float | None,
) -> list[dict[str, Any]]:
    runs = [policies] if isinstance(policies, str) or not isinstance(policies, Sequence) else list(policies)
    runs = [resolve_policy_spec(p) if isinstance(p, str) else p for p in runs]  # a checkpoint folder: its model
    objects = [objects] if isinstance(objects, str) else list(objects)
    _check_request(runs, objects, jobs, step_timeout)
    isolate = jobs > 1 if isolate is None else bool(isolate)
    in_memory = any(not isinstance(p, str) for p in runs)
    if isolate and in_memory:
        raise ValueError("in-memory policy objects run in this process; pass 'module:factory' specs to isolate them")
    for policy in runs:
        if isinstance(policy, str):
            load_policy_factory(policy)  # fail fast on a bad spec
    key = fingerprint(evaluation_identity(runs, objects, settings))
    store = Progress(
        None if in_memory or progress_file is None else Path(progress_file),
        key,
        checker=lambda name, unit: unit_problem(name, unit, len(runs), objects, settings),
    )
    units = [(run, name) for name in objects for run in range(len(runs))]
    todo = [(r, n) for r, n in units if f"{r}/{n}" not in store.units]
    report = _reporter(progress, len(units), len(units) - len(todo))
    try:
        for (run, name), unit in _run_units(runs, objects[0], todo, settings, jobs, isolate, step_timeout):
            store.add(f"{run}/{name}", unit)
            report(f"run {run} on {name}: {unit['successes']}/{unit['episodes']} successes")
    finally:
        report(close=True)
    return [_object_record(name, settings, [store.units[f"{r}/{name}"] for r in range(len(runs))]) for name in objects]


def _object_record(name: str, settings: EvalSettings, units: list[dict[str, Any]]) -> dict[str, Any]:
    digests = sorted({str(u.get("asset_sha256")) for u in units})
    if len(digests) > 1:
        raise RuntimeError(
            f"the units of {name!r} were evaluated on different prepared assets ({digests}); the "
            "asset cache changed during the evaluation: delete the progress file and re-run"
        )
    return {
        "object": name,
        "env_id": settings.env_id(name),
        "episode_seeds": episode_seeds(name, settings.episodes),
        "asset_sha256": units[0].get("asset_sha256"),
        "runs": [{k: v for k, v in u.items() if k != "asset_sha256"} for u in units],
    }


def _check_request(runs: list[PolicyLike], objects: list[str], jobs: int, step_timeout: float | None) -> None:
    if not runs:
        raise ValueError("give at least one policy (one per training run)")
    if not objects:
        raise ValueError("give at least one object")
    if not all(isinstance(o, str) for o in objects):
        raise ValueError(f"objects must be object names (strings), got {objects!r:.100}")
    if len(set(objects)) != len(objects):
        raise ValueError(f"objects must be distinct, got {list(objects)}")
    if not is_int(jobs) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if jobs > 1 and any(not isinstance(p, str) for p in runs):
        raise ValueError("in-memory policy objects run with jobs=1; pass a 'module:factory' spec for jobs > 1")
    if step_timeout is not None and (
        isinstance(step_timeout, bool)
        or not isinstance(step_timeout, (int, float))
        or not 0 < step_timeout <= MAX_STEP_TIMEOUT
    ):
        raise ValueError(f"step_timeout must be None or seconds in (0, {MAX_STEP_TIMEOUT:g}], got {step_timeout!r}")


def _reporter(progress: Callable[[int, int], None] | bool, total: int, done: int) -> Callable[..., None]:
    """``progress=True``: a tqdm bar on a terminal; off one (a log file, a CI job), one line per finished unit."""
    import sys

    bar, lines = None, False
    if progress is True:
        if sys.stderr.isatty():
            from tqdm.auto import tqdm

            bar = tqdm(total=total, initial=done, desc="dexbench eval", unit="unit")
        else:  # every redraw of a bar would be a line: say what finished instead
            lines = True
    count = [done]

    def report(what: str = "", close: bool = False) -> None:
        if close:
            if bar is not None:
                bar.close()
            return
        count[0] += 1
        if bar is not None:
            bar.update(1)
        elif lines:
            print(f"dexbench eval: {count[0]}/{total} units done ({what})", file=sys.stderr, flush=True)
        elif callable(progress):
            progress(count[0], total)

    return report


def _run_units(
    runs: list[PolicyLike],
    first: str,
    todo: list[tuple[int, str]],
    settings: EvalSettings,
    jobs: int,
    isolate: bool,
    step_timeout: float | None,
) -> Iterator[tuple[tuple[int, str], dict[str, Any]]]:
    """Yield ``((run, object), unit)`` as units finish, after a preflight on ``first`` (one action per run).

    In this process, or on ``jobs`` worker processes (:func:`~dexbench.eval.workers.run_in_workers`).
    """
    if not isolate:
        with STEP_WATCH.alarms(step_timeout):
            preflight(runs, first, settings)
            for run, name in todo:
                yield (run, name), evaluate_unit(runs[run], run, name, settings)
        return
    from dexbench.eval.policy import code_is_trusted

    trusted = code_is_trusted()  # the opt-in travels with each task: workers come from a long-lived forkserver
    tasks: list[tuple[Any, Any]] = [("preflight", (trusted, "preflight", runs, first, settings))]
    tasks += [((run, name), (trusted, "unit", runs[run], run, name, settings)) for run, name in todo]

    def label(key: Any) -> str:
        if key == "preflight":
            return f"preflight on {first!r}"
        return f"run {key[0]} ({policy_label(runs[key[0]])}) on {key[1]!r}"

    for key, unit in run_in_workers(_task, tasks, jobs, step_timeout, label):
        if key != "preflight":
            yield key, unit


def _task(task: tuple[Any, ...]) -> Any:
    """What a worker runs: the preflight, or one unit (under the caller's ``--trust-policy-code``)."""
    from dexbench.eval.policy import trust_policy_code

    trusted, kind, *args = task
    with trust_policy_code(trusted):
        return preflight(*args) if kind == "preflight" else evaluate_unit(*args)


__all__ = ["DEFAULT_STEP_TIMEOUT", "MAX_STEP_TIMEOUT", "EvalSettings", "PolicyLike", "evaluate", "evaluate_unit"]
