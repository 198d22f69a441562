"""The ``dexbench`` command line (argparse subcommands)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence

from dexbench.models import COLLISION_MODES
from dexbench.objects import SPLITS, objects_of


def _object_names(args: argparse.Namespace) -> tuple[str, ...]:
    if args.objects:
        return objects_of(list(args.objects))
    return objects_of(args.split)


def _add_selection(parser: argparse.ArgumentParser, default_split: str = "all") -> None:
    parser.add_argument("--split", choices=sorted(SPLITS), default=default_split, help="object split")
    parser.add_argument("--objects", nargs="+", metavar="NAME", help="explicit object names (overrides --split)")
    parser.add_argument("--collision", choices=COLLISION_MODES, default="coacd", help="collision geometry")


def _cmd_assets_prepare(args: argparse.Namespace) -> int:
    from dexbench.objects import get_object
    from dexbench_assets import PipelineParams, prepare_many

    names = _object_names(args)
    start = time.perf_counter()
    assets = prepare_many(
        [get_object(n).mesh_request() for n in names],
        PipelineParams(collision=args.collision),
        jobs=args.jobs,
        progress=not args.quiet,
    )
    elapsed = time.perf_counter() - start
    unverified = [a.name for a in assets if a.metadata.get("verified") is False]
    print(f"prepared {len(assets)} object(s) ({args.collision}) in {elapsed:.1f} s", file=sys.stderr)
    if unverified:
        print(f"unverified source files (allowed by DEXBENCH_ALLOW_UNVERIFIED): {', '.join(unverified)}",
              file=sys.stderr)  # fmt: skip
    return 0


def _cmd_assets_list(args: argparse.Namespace) -> int:
    from dexbench.objects import get_object
    from dexbench_assets import PipelineParams, cache_root, cache_status

    names = _object_names(args)
    status = cache_status([get_object(n).mesh_request() for n in names], PipelineParams(collision=args.collision))
    if args.json:
        print(json.dumps({"cache_root": str(cache_root()), "collision": args.collision, "objects": dict(status)},
                         indent=1))  # fmt: skip
        return 0
    print(f"cache: {cache_root()}  collision: {args.collision}")
    for name, state in status:
        print(f"  {name:28s} {get_object(name).split:7s} {state}")
    counts: dict[str, int] = {}
    for _, state in status:
        counts[state] = counts.get(state, 0) + 1
    print(", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
    return 0


def _cmd_assets_verify(args: argparse.Namespace) -> int:
    from dexbench_assets import cache_root, verify_cache

    problems = verify_cache()
    for problem in problems:
        print(problem)
    print(f"{cache_root()}: {'OK' if not problems else f'{len(problems)} problem(s)'}", file=sys.stderr)
    return 1 if problems else 0


def _cmd_assets_add(args: argparse.Namespace) -> int:
    from dexbench.custom import register_object

    env = register_object(args.name, args.mesh, collision=args.collision, persist=True)
    print(f"registered {env} (mesh {args.mesh}); use gymnasium.make({env!r}) after `import dexbench`")
    return 0


def _policy_defaults(policy: str) -> dict:
    """Method name, algorithm and declared training facts of a policy spec (from a baseline's sidecar)."""
    import re
    from pathlib import Path

    from dexbench.eval.policy import SIDECAR

    path = Path(policy.split(":", 2)[-1])
    if path.suffix != ".zip":
        return {"name": re.sub(r"[^A-Za-z0-9 ._+()-]", "-", policy)[:80], "algorithm": policy}
    side_path = path.with_name(SIDECAR)
    side = json.loads(side_path.read_text()) if side_path.is_file() else {}
    run = path.with_name("run.json")  # a baseline's run record: its hyperparameters
    hyper = json.loads(run.read_text()) if run.is_file() else {}
    name = re.sub(r"[^A-Za-z0-9._+()-]", "-", path.parent.name or path.stem).strip("-.") or "sb3-model"
    return {"name": name[:80], "algorithm": "ddpg+her" if side else "sb3",
            "training_env_steps": side.get("training_env_steps"), "training_objects": side.get("training_objects"),
            "hyperparameters": {k: hyper[k] for k in ("variant", "budget", "seed", "config", "finetune") if k in hyper}}


def _cmd_eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dexbench.eval import EvalSettings, build_result, evaluate, validate_result, write_json_atomic

    names = _object_names(args)
    split = "custom" if args.objects else args.split
    settings = EvalSettings(
        seeds=tuple(args.seeds), episodes=args.episodes, max_steps=args.max_steps, collision=args.collision,
        observation=args.observation, num_points=args.num_points,
    )  # fmt: skip
    start = time.perf_counter()
    per_object = evaluate(args.policy, names, settings, jobs=args.jobs, progress=not args.quiet)
    wall = time.perf_counter() - start
    episodes = len(names) * len(settings.seeds) * settings.episodes
    command = "dexbench " + shlex.join(args.argv) if args.command_line is None else args.command_line
    defaults = _policy_defaults(args.policy)
    training_objects = args.training_objects or defaults.get("training_objects") or "none"
    if isinstance(training_objects, list) and tuple(training_objects) in (SPLITS["train"], SPLITS["all"]):
        training_objects = "train" if tuple(training_objects) == SPLITS["train"] else "all"
    doc = build_result(
        per_object, settings, split=split, policy=args.policy, method_name=args.method_name or defaults["name"],
        algorithm=args.algorithm or defaults["algorithm"], training_objects=training_objects,
        hyperparameters=json.loads(args.hyperparameters) if args.hyperparameters else defaults.get("hyperparameters"),
        training_env_steps=args.training_env_steps if args.training_env_steps is not None
        else defaults.get("training_env_steps") or 0,
        compute_notes=args.compute_notes, command=command,
        timing={"wall_s": wall, "episodes_per_s": episodes / wall, "jobs": args.jobs},
    )  # fmt: skip
    validate_result(doc, args.out)  # never write a file the leaderboard would refuse
    write_json_atomic(Path(args.out), doc)
    fs = doc["aggregates"]["final_success"]
    print(f"{args.out}: {len(names)} objects x {len(settings.seeds)} seeds x {settings.episodes} episodes in "
          f"{wall:.1f} s ({episodes / wall:.2f} episodes/s); final success mean {fs['mean']['estimate']:.3f}, "
          f"IQM {fs['iqm']['estimate']:.3f} [{fs['iqm']['ci'][0]:.3f}, {fs['iqm']['ci'][1]:.3f}]")  # fmt: skip
    return 0


def _cmd_leaderboard_validate(args: argparse.Namespace) -> int:
    from dexbench.eval.results import ResultValidationError, load_result

    failed = 0
    for path in args.files:
        try:
            load_result(path)
            print(f"{path}: valid")
        except ResultValidationError as err:
            failed += 1
            print(err, file=sys.stderr)
    return 1 if failed else 0


def _cmd_leaderboard_submit(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dexbench.eval.leaderboard import submit

    target = submit(args.file, Path(args.root) / "entries")
    print(f"added {target}")
    return 0


def _cmd_leaderboard_build(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dexbench.eval.leaderboard import build_table

    table = build_table(Path(args.root) / "entries")
    if args.out:
        from dexbench.eval.results import write_text_atomic

        write_text_atomic(Path(args.out), table)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(table, end="")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from baselines.configs import BUDGETS
    from baselines.train import budget_config, eval_command, train

    variant = args.variant
    config = budget_config(args.budget, variant)
    if args.total_env_steps:
        config = config.replace(total_env_steps=args.total_env_steps)
    if args.collision:
        config = config.replace(collision=args.collision)
    if variant == "oracle":
        objects = objects_of([args.object])
    elif args.objects:
        objects = objects_of(list(args.objects))
    else:
        objects = objects_of(BUDGETS[args.budget].multitask_objects)
    run_dir = Path(args.run_dir or f"runs/{variant}-{args.object if variant == 'oracle' else len(objects)}-"
                   f"{args.budget}-s{args.seed}")  # fmt: skip
    model = train(variant, run_dir, objects=objects, config=config, seed=args.seed, encoder=args.encoder,
                  finetune=args.finetune, resume=args.resume, budget=args.budget)  # fmt: skip
    # An oracle is evaluated on its own object; multi-task policies on the held-out split.
    command = eval_command(run_dir, "test", objects if variant == "oracle" else None)
    print(f"saved {model}\nevaluate with:\n  {command}")
    return 0


def _cmd_train_encoder(args: argparse.Namespace) -> int:
    import dataclasses
    from pathlib import Path

    import torch

    from baselines.pointnet import EncoderConfig, pretrain

    torch.set_num_threads(max(1, args.threads))
    config = EncoderConfig()
    overrides = {k: v for k, v in (("epochs", args.epochs), ("samples_per_object", args.samples_per_object)) if v}
    config = dataclasses.replace(config, **overrides)
    train_objects = objects_of(list(args.objects)) if args.objects else objects_of("train")
    heldout = () if args.objects else objects_of("test")
    path, metrics = pretrain(train_objects, heldout, Path(args.out), config, collision=args.collision)
    summary = {k: v for k, v in metrics.items() if k != "history"}
    print(f"saved {path}\n{json.dumps(summary, indent=1)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``dexbench`` subcommand."""
    parser = argparse.ArgumentParser(
        prog="dexbench", description="dexbench: assets, evaluation, leaderboard and baselines of DexRotate."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    assets = sub.add_parser("assets", help="fetch, verify and prepare object meshes").add_subparsers(
        dest="assets_command", required=True
    )
    prep = assets.add_parser("prepare", help="prepare (fetch, verify, decompose, cache) objects")
    _add_selection(prep)
    prep.add_argument("--jobs", type=int, default=1, help="parallel worker processes")
    prep.add_argument("--quiet", action="store_true", help="no progress bar")
    prep.set_defaults(func=_cmd_assets_prepare)

    lst = assets.add_parser("list", help="show which objects are prepared in the cache")
    _add_selection(lst)
    lst.add_argument("--json", action="store_true", help="machine-readable output")
    lst.set_defaults(func=_cmd_assets_list)

    ver = assets.add_parser("verify", help="re-check every cache entry against its recorded checksums")
    ver.set_defaults(func=_cmd_assets_verify)

    add = assets.add_parser("add", help="add a custom object from a mesh file (registers DexRotate-NAME-v0)")
    add.add_argument("name", help="object name: lowercase letters, digits, '_'")
    add.add_argument("mesh", help="mesh file (STL, OBJ, PLY, ...)")
    add.add_argument("--collision", choices=COLLISION_MODES, default="coacd")
    add.set_defaults(func=_cmd_assets_add)

    ev = sub.add_parser("eval", help="evaluate a policy and write a leaderboard result JSON")
    ev.add_argument("--policy", required=True,
                    help="random | zero | module:factory | path/to/sb3_model.zip | sb3:ALGO:path")  # fmt: skip
    _add_selection(ev, default_split="test")
    ev.add_argument("--episodes", type=int, default=5, help="episodes per seed and object")
    ev.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="evaluation seeds")
    ev.add_argument("--max-steps", type=int, default=100)
    ev.add_argument("--observation", choices=("state", "point_cloud"), default="state",
                    help="the policy's training observation (point_cloud adds PointCloudObservation)")  # fmt: skip
    ev.add_argument("--num-points", type=int, default=128)
    ev.add_argument("--jobs", type=int, default=1, help="parallel worker processes (results do not depend on it)")
    ev.add_argument("--out", required=True, help="result JSON path")
    ev.add_argument("--method-name", help="name on the leaderboard (default: the policy spec)")
    ev.add_argument("--algorithm", help="algorithm label (default: the policy spec)")
    ev.add_argument("--training-objects", help="none | train | test | all (default: a baseline's own record)")
    ev.add_argument("--training-env-steps", type=int, help="declared training budget in env steps (default: a "
                    "baseline's own record, else 0)")  # fmt: skip
    ev.add_argument("--hyperparameters", help="JSON object of the method's hyperparameters (default: a baseline's "
                    "run.json)")  # fmt: skip
    ev.add_argument("--compute-notes", help="free text on the compute used")
    ev.add_argument("--command-line", help=argparse.SUPPRESS)
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(func=_cmd_eval)

    lb = sub.add_parser("leaderboard", help="validate, submit and render leaderboard entries").add_subparsers(
        dest="leaderboard_command", required=True
    )
    val = lb.add_parser("validate", help="check result files against the schema and the semantic rules")
    val.add_argument("files", nargs="+")
    val.set_defaults(func=_cmd_leaderboard_validate)
    sbm = lb.add_parser("submit", help="validate a result file and add it to leaderboard/entries/")
    sbm.add_argument("file")
    sbm.add_argument("--root", default="leaderboard", help="leaderboard folder")
    sbm.set_defaults(func=_cmd_leaderboard_submit)
    bld = lb.add_parser("build", help="render the ranked leaderboard table (Markdown)")
    bld.add_argument("--root", default="leaderboard", help="leaderboard folder")
    bld.add_argument("--out", help="write the table here instead of stdout")
    bld.set_defaults(func=_cmd_leaderboard_build)

    tr = sub.add_parser("train", help="train a reference baseline (needs the [train] extra)").add_subparsers(
        dest="train_command", required=True
    )
    for variant, text in (("oracle", "single-object DDPG+HER oracle"), ("multitask", "vanilla multi-task DDPG+HER"),
                          ("geometry", "geometry-aware multi-task DDPG+HER (PointNet features)")):  # fmt: skip
        p = tr.add_parser(variant, help=text)
        p.set_defaults(func=_cmd_train, variant=variant)
        p.add_argument("--budget", choices=("smoke", "short", "paper"), default="smoke")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--run-dir", help="run folder (default runs/<variant>-...)")
        p.add_argument("--resume", action="store_true", help="continue from the run folder's latest checkpoint")
        p.add_argument("--total-env-steps", type=int, help="override the budget's env steps")
        p.add_argument("--collision", choices=COLLISION_MODES, help="override the budget's collision geometry")
        if variant == "oracle":
            p.add_argument("--object", required=True)
        else:
            p.add_argument("--objects", nargs="+", help="training objects (default: the budget's)")
        if variant == "geometry":
            p.add_argument("--encoder", required=True, help="checkpoint from `dexbench train encoder`")
            p.add_argument("--finetune", action="store_true", help="train the encoder too (the paper's ablation)")
        else:
            p.set_defaults(encoder=None, finetune=False)
    enc = tr.add_parser("encoder", help="pre-train the PointNet encoder on the training objects")
    enc.add_argument("--out", default="runs/encoder")
    enc.add_argument("--objects", nargs="+", help="objects to train on (default: the 85 training objects)")
    enc.add_argument("--epochs", type=int)
    enc.add_argument("--samples-per-object", type=int)
    enc.add_argument("--collision", choices=COLLISION_MODES, default="coacd")
    enc.add_argument("--threads", type=int, default=2)
    enc.set_defaults(func=_cmd_train_encoder)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dexbench`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    from dexbench.objects import UnknownObjectError
    from dexbench_assets import AssetError

    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # e.g. `dexbench assets list | head`: the reader left; not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (AssetError, UnknownObjectError, ValueError, FileNotFoundError) as err:
        print(f"dexbench: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
