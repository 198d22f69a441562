"""``dexbench train``: the baselines' CLI plugin (entry point ``dexbench.commands: train = baselines.cli:register``).

``register(subparsers)`` adds ``train oracle|multitask|geometry|encoder``; ``--task`` picks the task family
(``dexbench.tasks``: rotate, the default, or reorient). Every argument is checked before any
work: a bad one gets a one-line error and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

from baselines.configs import BUDGETS, CLOUD_KINDS, LITE_ENCODER, POINT_FEATURES, variant_spec
from baselines.recipe import Recipe
from dexbench.backends import BACKENDS, DEFAULT_BACKEND
from dexbench.hands import HANDS
from dexbench_assets import COLLISION_MODES as COLLISIONS

VARIANT_HELP = {
    "oracle": "single-object DDPG+HER oracle",
    "multitask": "vanilla multi-task DDPG+HER",
    "geometry": "geometry-aware multi-task DDPG+HER (frozen pre-trained PointNet)",
}


def _int_at_least(low: int, name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{name} must be >= {low}, got {value}")
        if name == "--seed" and value >= 2**32:
            raise argparse.ArgumentTypeError(f"--seed must be < 2**32, got {value}")
        return value

    return parse


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--replay-ratio must be a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"--replay-ratio must be a positive finite number, got {text}")
    return value


def _add_run_options(p: argparse.ArgumentParser) -> None:
    from dexbench.tasks import TASKS

    p.add_argument("--task", choices=tuple(TASKS), default="rotate", help="task family (default: rotate)")
    p.add_argument("--budget", choices=sorted(BUDGETS), default="smoke")
    p.add_argument("--seed", type=_int_at_least(0, "--seed"), default=0)
    p.add_argument("--run-dir", help="run folder (default runs/<task>-<variant>-...)")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's latest checkpoint")
    p.add_argument(
        "--total-env-steps", type=_int_at_least(1, "--total-env-steps"), help="override the budget's env steps"
    )
    p.add_argument("--collision", choices=COLLISIONS, help="override the budget's collision geometry")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), help="override the budget's device")
    p.add_argument("--rollouts-per-cycle", type=_int_at_least(1, "--rollouts-per-cycle"))
    p.add_argument("--num-envs", type=_int_at_least(1, "--num-envs"), help="parallel envs")
    p.add_argument("--replay-ratio", type=_positive_float, help="sampled per collected transition")
    p.add_argument("--batch-per-object", type=_int_at_least(1, "--batch-per-object"))
    p.add_argument(
        "--replay",
        choices=("original", "once"),
        help="override the budget's replay storage: each episode in T + 1 slots (the original) or once",
    )
    p.add_argument("--easy", action="store_true", help="train on the task's easy preset (learning checks)")
    p.add_argument("--hand", choices=tuple(HANDS), default="shadow", help="the robot hand (default: shadow)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=_int_at_least(1, "--threads"), default=1, help="torch threads on a CPU")
    p.add_argument(
        "--backend",
        choices=tuple(BACKENDS),
        default="cpu",
        help="simulation backend of the training envs (warp: the warp extra; collection runs on its "
        "device, the networks on --device)",
    )


def register(subparsers: Any) -> None:
    """Add the ``train`` subcommand and its variants to the ``dexbench`` parser's subparsers.

    Raises ``ModuleNotFoundError`` before adding anything when torch or Stable-Baselines3 is missing (checked
    with ``find_spec``, so building the parser never imports torch); the core CLI then offers the extra's hint.
    """
    missing = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]
    if missing:
        raise ModuleNotFoundError(f"dexbench train needs {', '.join(missing)}", name=missing[0])
    tr = subparsers.add_parser("train", help="train a reference baseline (needs the [train] extra)")
    sub = tr.add_subparsers(dest="train_command", required=True)
    for variant, text in VARIANT_HELP.items():
        p = sub.add_parser(variant, help=text)
        p.set_defaults(func=run_train, variant=variant)
        _add_run_options(p)
        if variant_spec(variant).one_object:
            p.add_argument("--object", required=True)
        else:
            p.add_argument("--objects", nargs="+", help="training objects (default: the budget's)")
        if variant_spec(variant).geometry:
            p.add_argument(
                "--encoder",
                help="checkpoint from `dexbench train encoder` (every point feature but constant needs one)",
            )
            p.add_argument("--finetune", action="store_true", help="train the encoder too (the paper's ablation)")
            p.add_argument(
                "--point-features",
                choices=POINT_FEATURES,
                help="the networks' point feature (default: "
                "the budget's): the encoder's per batch, cached at collection, or constant (the "
                "architecture control, observing no clouds)",
            )
        else:
            p.set_defaults(encoder=None, finetune=False, point_features=None)
        p.add_argument(
            "--clean",
            action="store_true",
            help="not the original's quirks: each episode stored once, a one-output critic and eval-mode "
            "PointNet batch norm (geometry); CoACD collision on the paper budget",
        )
    sw = sub.add_parser("sweep", help="run a grid of trainings (method x seed x objects) on submitit, then evaluate")
    sw.add_argument("spec", help="sweep spec (TOML, format dexbench-sweep/1; see baselines/sweeps/)")
    sw.add_argument("--out", help="sweep folder (default sweeps/<spec name>); a re-run continues it")
    sw.add_argument(
        "--executor",
        choices=("local", "slurm", "debug"),
        default="local",
        help="submitit executor: local processes (default), Slurm, or this process (debug)",
    )
    sw.add_argument(
        "--max-parallel",
        type=_int_at_least(1, "--max-parallel"),
        help="jobs at once on the local executor (default: cores / resources.cpus_per_job)",
    )
    sw.add_argument(
        "--eval-jobs", type=_int_at_least(1, "--eval-jobs"), help="evaluation workers (default: the spec's eval_jobs)"
    )
    sw.add_argument("--dry-run", action="store_true", help="print the jobs and the compute they need; run nothing")
    sw.set_defaults(func=run_sweep_command)
    _add_encoder_parser(sub)


def _add_encoder_parser(sub: Any) -> None:
    """The ``train encoder`` subcommand."""
    enc = sub.add_parser("encoder", help="pre-train the PointNet encoder on the training objects")
    enc.add_argument("--out", default="runs/encoder")
    enc.add_argument(
        "--budget",
        choices=sorted(BUDGETS),
        default="paper",
        help="the training budget the encoder is for: its clouds (the original's on paper, surface "
        "points on the others); lite also takes the Lite track's pre-training (its 10 objects, "
        f"{LITE_ENCODER['samples_per_epoch']:,} samples per epoch, {LITE_ENCODER['num_points']}-point "
        "clouds)",
    )
    enc.add_argument("--clean", action="store_true", help="for a `--clean` run: surface clouds")
    enc.add_argument(
        "--objects",
        nargs="+",
        help="objects to train on (default: the budget's: the 85 training objects, or the Lite track's 10)",
    )
    enc.add_argument("--epochs", type=_int_at_least(1, "--epochs"))
    enc.add_argument("--samples-per-epoch", type=_int_at_least(1, "--samples-per-epoch"))
    enc.add_argument("--seed", type=_int_at_least(0, "--seed"), help="pre-training seed (default: 0)")
    enc.add_argument(
        "--num-points",
        type=_int_at_least(1, "--num-points"),
        help="points per cloud (default: the budget's: 128, or 16 on lite)",
    )
    enc.add_argument(
        "--collision",
        choices=COLLISIONS,
        help="cache entry the point sets are read from (default "
        "convex_hull, which needs no CoACD; the clouds are of the visual mesh in every mode)",
    )
    enc.add_argument(
        "--worker-streams",
        type=_int_at_least(0, "--worker-streams"),
        help="replay the original's "
        "DataLoader workers: each epoch restarts this many identical draw streams (the original: 4; "
        "default 0, one stream)",
    )
    enc.add_argument(
        "--clouds", choices=CLOUD_KINDS, help="clouds to pre-train on (default: the budget's; with --clean, surface)"
    )
    enc.add_argument("--threads", type=_int_at_least(1, "--threads"), default=2)
    enc.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    enc.set_defaults(func=run_encoder)


def _recipe(args: argparse.Namespace, n_objects: int) -> Recipe:
    """The flags of ``dexbench train`` as one :class:`~baselines.recipe.Recipe` (resolved once)."""
    overrides = {
        "total_env_steps": args.total_env_steps,
        "collision": args.collision,
        "device": args.device,
        "rollouts_per_cycle": args.rollouts_per_cycle,
        "num_envs": args.num_envs,
        "replay_ratio": args.replay_ratio,
        "batch_per_object": args.batch_per_object,
        "point_features": args.point_features,
        "original_replay": None if args.replay is None else args.replay == "original",
    }
    return Recipe(args.budget, args.variant, n_objects, args.clean, args.easy, args.task, overrides, args.hand)


def _objects(args: argparse.Namespace) -> tuple[str, ...]:
    from baselines.configs import BUDGETS
    from dexbench.objects import objects_of

    if variant_spec(args.variant).one_object:
        return objects_of([args.object])
    if args.objects:
        names = objects_of(list(args.objects))
        if len(set(names)) != len(names):
            raise ValueError(f"--objects lists an object twice: {' '.join(args.objects)}")
        return names
    return objects_of(BUDGETS[args.budget].multitask_objects)


def _fail(err: Exception) -> int:
    print(f"dexbench train: error: {err}", file=sys.stderr)
    return 2


def run_train(args: argparse.Namespace) -> int:
    """``dexbench train oracle|multitask|geometry``."""
    from baselines.train import check_inputs, eval_command, train

    try:
        objects = _objects(args)
        recipe = _recipe(args, len(objects))
        config, env = recipe.config(), recipe.env()
        check_inputs(args.variant, objects, config, args.seed, args.encoder, args.task, args.finetune)
        if args.backend != DEFAULT_BACKEND:
            from dexbench.backends import backend_class

            backend_class(args.backend)  # a missing extra is a one-line error before any work
    except (ValueError, FileNotFoundError, LookupError, ImportError) as err:
        return _fail(err)
    label = args.object if variant_spec(args.variant).one_object else len(objects)
    run_dir = Path(args.run_dir or f"runs/{args.task}-{args.variant}-{label}-{args.budget}-s{args.seed}")
    try:
        model = train(
            args.variant,
            run_dir,
            objects=objects,
            config=config,
            seed=args.seed,
            encoder=args.encoder,
            finetune=args.finetune,
            resume=args.resume,
            budget=args.budget,
            env=env,
            task=args.task,
            progress=not args.no_progress,
            threads=args.threads,
            backend=args.backend,
        )
    except (ValueError, FileNotFoundError) as err:
        return _fail(err)
    # An oracle is evaluated on its own object; multi-task policies on the held-out split.
    command = eval_command(
        run_dir,
        "test",
        objects if variant_spec(args.variant).one_object else None,
        args.task,
        BUDGETS[args.budget].track,
    )
    print(f"saved {model}\nevaluate with:\n  {command}")
    return 0


def run_sweep_command(args: argparse.Namespace) -> int:
    """``dexbench train sweep``: check the spec, then the dry run or the sweep."""
    from baselines.sweep import (
        SweepJobError,
        SweepSpecError,
        estimate,
        format_estimate,
        load_spec,
        parallel_default,
        run_sweep,
    )

    try:
        spec = load_spec(args.spec)
        out = Path(args.out or f"sweeps/{spec.name}")
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} is a file; choose a folder")
    except (SweepSpecError, ValueError) as err:
        return _fail(err)
    if args.dry_run:
        print(format_estimate(spec, estimate(spec)))
        return 0
    if importlib.util.find_spec("submitit") is None:
        return _fail(ValueError("train sweep needs submitit: pip install 'dexbench[train]'"))
    try:
        results = run_sweep(spec, out, args.executor, args.max_parallel or parallel_default(spec), args.eval_jobs)
    except SweepJobError as err:
        print(f"dexbench train sweep: {err}", file=sys.stderr)
        return 1
    for path in results:
        print(path)
    return 0


def run_encoder(args: argparse.Namespace) -> int:
    """``dexbench train encoder``: pre-train the PointNet (``baselines.pointnet.pretrain``)."""
    import torch

    from baselines.cycle import resolve_device
    from baselines.pointnet import pretrain
    from dexbench.objects import objects_of

    try:
        budget = BUDGETS[args.budget]
        default = budget.encoder_objects or budget.multitask_objects
        train_objects = objects_of(list(args.objects)) if args.objects else objects_of(default)
        device = resolve_device(args.device)
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} is a file; choose a folder")
    except (ValueError, LookupError) as err:
        return _fail(err)
    torch.set_num_threads(args.threads)
    flags = (
        ("epochs", args.epochs),
        ("samples_per_epoch", args.samples_per_epoch),
        ("seed", args.seed),
        ("num_points", args.num_points),
        ("worker_streams", args.worker_streams),
        ("clouds", args.clouds),
    )
    config = Recipe(args.budget, "geometry", clean=args.clean).encoder(**dict(flags))
    heldout = () if args.objects else objects_of("test")
    collision = args.collision or "convex_hull"  # selects the cache entry only: point sets use the visual mesh
    path, metrics = pretrain(train_objects, heldout, out, config, collision=collision, device=device)
    summary = {k: v for k, v in metrics.items() if k != "history"}
    print(f"saved {path}\n{json.dumps(summary, indent=1)}")
    return 0
