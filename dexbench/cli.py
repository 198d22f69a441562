"""The ``dexbench`` command line (argparse subcommands)."""

from __future__ import annotations

import argparse
import json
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


def _cmd_eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dexbench.eval import EvalSettings, build_result, evaluate, write_json_atomic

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
    command = "dexbench " + " ".join(sys.argv[1:]) if args.command_line is None else args.command_line
    doc = build_result(
        per_object, settings, split=split, policy=args.policy, method_name=args.method_name or args.policy,
        algorithm=args.algorithm or args.policy, training_objects=args.training_objects,
        hyperparameters=json.loads(args.hyperparameters), training_env_steps=args.training_env_steps,
        compute_notes=args.compute_notes, command=command,
        timing={"wall_s": wall, "episodes_per_s": episodes / wall, "jobs": args.jobs},
    )  # fmt: skip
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``dexbench`` subcommand."""
    parser = argparse.ArgumentParser(prog="dexbench", description=__doc__)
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
    ev.add_argument("--training-objects", default="none", help="none | train | test | all")
    ev.add_argument("--training-env-steps", type=int, default=0, help="declared training budget (env steps)")
    ev.add_argument("--hyperparameters", default="{}", help="JSON object of the method's hyperparameters")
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dexbench`` console script."""
    args = build_parser().parse_args(argv)
    from dexbench.objects import UnknownObjectError
    from dexbench_assets import AssetError

    try:
        return int(args.func(args) or 0)
    except (AssetError, UnknownObjectError, ValueError, FileNotFoundError) as err:
        print(f"dexbench: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
