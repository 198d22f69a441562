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
