"""Lite v2 pilot, criterion 2: headroom. Does an oracle trained on a held-out object beat vanilla multi-task on it?

For one candidate setting of :mod:`benchmarks.studies.lite_v2_pilot`, at the Lite budget's cycle and networks:
vanilla multi-task trains on the Lite track's 10 training objects, and an oracle trains on each of
:data:`HEADROOM_OBJECTS` (6 held-out objects at evenly spaced elongation ranks of the 29: from the pyramid, 1.0,
to the flute, 12.4), both for ``--env-steps`` per run. Each run is evaluated on the candidate's settings, the
oracle on its own object and vanilla on all six, ``--episodes`` protocol episodes per object. The margin is the
mean over objects of (oracle success - vanilla success) at the last step, with a 95% percentile interval from a
bootstrap that resamples each method's episodes within each object (2000 draws, seed 0).

Resumable: a run folder with its ``model.zip`` is not trained again, an evaluated run not evaluated again.

    python -m benchmarks.studies.lite_v2_headroom --candidate start0_either_0.4-0.8 --env-steps 500000 \\
        --budget lite2 --vanilla-runs sweeps/lite2/runs --oracle-seeds 0 1

With ``--vanilla-runs``, vanilla multi-task's runs are the Lite v2 sweep's reference runs
(``baselines/sweeps/lite2.toml``), which train on these very settings; only the oracles train here.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.studies.lite_v2_pilot import CANDIDATES
from dexbench.objects import LITE_TRAIN_OBJECTS

#: Held-out objects at elongation ranks 0, 6, 11, 17, 22 and 28 of the 29 (longest over shortest extent).
HEADROOM_OBJECTS: tuple[str, ...] = ("pyramid", "rubiks_cube", "tomato_soup_can", "timer", "large_clamp", "flute")


def _train(
    variant: str,
    run_dir: Path,
    objects: tuple[str, ...],
    seed: int,
    env_steps: int,
    env_kwargs: dict[str, Any],
    budget: str,
) -> Path:
    from baselines.train import budget_config, train
    from dexbench.env_settings import EnvSettings

    model = run_dir / "model.zip"
    if model.exists():
        return model
    config = budget_config(budget, variant, len(objects)).replace(total_env_steps=env_steps)
    env = EnvSettings.from_kwargs(env_kwargs)
    start = time.perf_counter()
    train(
        variant,
        run_dir,
        objects=list(objects),
        config=config.replace(collision=env.collision),
        seed=seed,
        budget=budget,
        env=env,
        progress=False,
        log=lambda _: None,
        resume=True,
    )
    (run_dir / "train_wall_s.txt").write_text(f"{time.perf_counter() - start:.1f}\n")
    return model


def _wait_for(model: Path, poll_s: float = 60.0) -> Path:
    """A run another process trains (the track's sweep): wait until its ``model.zip`` is written."""
    while not model.is_file():
        time.sleep(poll_s)
    return model


def _evaluate(model: Path, objects: tuple[str, ...], env_kwargs: dict[str, Any], episodes: int) -> dict[str, list]:
    """Per object: the last-step success (0/1) of each episode."""
    from dexbench.env_settings import EnvSettings
    from dexbench.eval import EvalSettings, evaluate

    out = model.parent / f"eval-{episodes}.json"
    if out.exists():
        return json.loads(out.read_text())
    settings = EvalSettings(episodes=episodes, env=EnvSettings.from_kwargs(env_kwargs))
    records = evaluate([str(model)], list(objects), settings, jobs=1, trust_policy_code=True)  # this study's runs
    per_object = {r["object"]: [float(e < 0.1) for e in r["runs"][0]["final_rotation_error"]] for r in records}
    out.write_text(json.dumps(per_object) + "\n")
    return per_object


def margin(oracle: dict[str, list[float]], vanilla: dict[str, list[float]], reps: int = 2000) -> dict[str, Any]:
    """Mean over objects of oracle minus vanilla success, with its bootstrap interval (episodes within objects)."""
    rng = np.random.default_rng(0)
    names = sorted(oracle)
    point = float(np.mean([np.mean(oracle[n]) - np.mean(vanilla[n]) for n in names]))
    draws = np.zeros(reps)
    for n in names:
        o, v = np.asarray(oracle[n]), np.asarray(vanilla[n])
        draws += o[rng.integers(0, len(o), (reps, len(o)))].mean(1) - v[rng.integers(0, len(v), (reps, len(v)))].mean(1)
    draws /= len(names)
    lo, hi = np.percentile(draws, [2.5, 97.5])
    per_object = {n: round(float(np.mean(oracle[n]) - np.mean(vanilla[n])), 3) for n in names}
    return {"margin": point, "ci": [float(lo), float(hi)], "per_object": per_object}


def _args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidate", required=True, choices=sorted(CANDIDATES))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--oracle-seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--env-steps", type=int, default=100_000)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--runs", type=Path, default=Path("runs/lite_v2_pilot"))
    parser.add_argument("--out", type=Path, default=Path("baselines/results/lite_v2_pilot"))
    parser.add_argument("--budget", default="lite", help="the training budget's cycle and networks (lite, lite2)")
    parser.add_argument(
        "--vanilla-runs",
        type=Path,
        help="take vanilla multi-task's runs from this folder (a "
        "sweep's runs/, multitask-lite-s<seed>) instead of training them; waits for each",
    )
    return parser.parse_args()


def main() -> None:  # noqa: D103
    args = _args()
    env_kwargs = CANDIDATES[args.candidate]
    root = args.runs / f"{args.candidate}-{args.env_steps}"
    summary_path = args.out / f"headroom-{args.candidate}-{args.env_steps}.json"
    summary: dict[str, Any] = {
        "candidate": args.candidate,
        "env_kwargs": env_kwargs,
        "env_steps": args.env_steps,
        "episodes": args.episodes,
        "objects": list(HEADROOM_OBJECTS),
        "vanilla": {},
        "oracle": {},
        "train_wall_s": {},
    }

    def save() -> None:
        vanilla = {n: sum((summary["vanilla"][s][n] for s in summary["vanilla"]), []) for n in HEADROOM_OBJECTS}
        oracle = {n: sum((summary["oracle"][s].get(n, []) for s in summary["oracle"]), []) for n in HEADROOM_OBJECTS}
        if all(vanilla.values()) and all(oracle.values()):
            summary["headroom"] = margin(oracle, vanilla)
        args.out.mkdir(parents=True, exist_ok=True)
        summary_path.write_text(json.dumps(summary, indent=1) + "\n")

    first = [("oracle", s, n) for s in args.oracle_seeds[:1] for n in HEADROOM_OBJECTS]
    vanilla = [("multitask", s, None) for s in args.seeds]
    jobs = [*first, *vanilla] if args.vanilla_runs else [*vanilla[:1], *first, *vanilla[1:]]  # others train those
    jobs += [("oracle", s, n) for s in args.oracle_seeds[1:] for n in HEADROOM_OBJECTS]
    for variant, seed, name in jobs:
        objects = LITE_TRAIN_OBJECTS if name is None else (name,)
        run_dir = root / (f"multitask-s{seed}" if name is None else f"oracle-{name}-s{seed}")
        if name is None and args.vanilla_runs is not None:
            run_dir = args.vanilla_runs / f"multitask-lite-s{seed}"
            model = _wait_for(run_dir / "model.zip")
        else:
            model = _train(variant, run_dir, objects, seed, args.env_steps, env_kwargs, args.budget)
        summary["train_wall_s"][run_dir.name] = (
            float((run_dir / "train_wall_s.txt").read_text()) if (run_dir / "train_wall_s.txt").exists() else None
        )
        evaluated = _evaluate(model, HEADROOM_OBJECTS if name is None else (name,), env_kwargs, args.episodes)
        if name is None:
            summary["vanilla"][str(seed)] = evaluated
        else:
            summary["oracle"].setdefault(str(seed), {}).update(evaluated)
        save()
        print(f"{run_dir.name}: { ({k: round(float(np.mean(v)), 2) for k, v in evaluated.items()}) }", flush=True)
    print(json.dumps(summary.get("headroom"), indent=1))


if __name__ == "__main__":
    main()
