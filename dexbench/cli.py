"""The ``dexbench`` command line (argparse subcommands: assets, eval, leaderboard, and plugins such as train).

Plugins: every entry point of the ``dexbench.commands`` group is ``register(subparsers)`` and adds its own
subcommand (the baselines' ``train``). The core never imports a plugin's package by name; a plugin that
cannot be imported (its extra is not installed) still gets a subcommand that says what to install.
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from dexbench._version import __version__
from dexbench.eval.card import OBSERVATIONS
from dexbench.eval.protocol import DEFAULT_EPISODES, DEFAULT_MAX_STEPS, DEFAULT_TRACK, TRACKS
from dexbench.eval.workers import DEFAULT_STEP_TIMEOUT, LOAD_TIMEOUT_FACTOR
from dexbench.hands import HANDS
from dexbench.objects import SPLITS
from dexbench.tasks import DEFAULT_TASK, TASKS
from dexbench_assets.params import COLLISION_MODES as COLLISIONS

if TYPE_CHECKING:
    from dexbench.eval.cli_eval import EvalRequest

PLUGIN_GROUP = "dexbench.commands"


def positive_int(text: str) -> int:
    """Argparse type: an integer >= 1."""
    return _bounded_int(text, 1)


def nonnegative_int(text: str) -> int:
    """Argparse type: an integer >= 0."""
    return _bounded_int(text, 0)


def points_int(text: str) -> int:
    """Argparse type: points per cloud, an integer in [1, MAX_POINTS]."""
    from dexbench.eval.card import MAX_POINTS

    return _bounded_int(text, 1, MAX_POINTS)


def seconds(text: str) -> float:
    """Argparse type: a time limit in seconds, > 0 and at most a day."""
    from dexbench.eval.workers import MAX_STEP_TIMEOUT

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a number of seconds") from None
    if not 0 < value <= MAX_STEP_TIMEOUT:
        raise argparse.ArgumentTypeError(f"must be > 0 and <= {MAX_STEP_TIMEOUT:g} seconds, got {text[:40]}")
    return value


def _bounded_int(text: str, low: int, high: int | None = None) -> int:
    if len(text) > 30:
        raise argparse.ArgumentTypeError(f"{text[:30]!r}... is not an integer of at most 30 digits")
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
    if high is not None and value > high:
        raise argparse.ArgumentTypeError(f"must be <= {high}, got {value}")
    return value


def object_names(args: argparse.Namespace) -> tuple[str, ...]:
    """The objects a command works on: ``--objects`` (distinct names) or the ``--split``."""
    from dexbench.objects import objects_of

    if args.objects:
        repeated = sorted({n for n in args.objects if args.objects.count(n) > 1})
        if repeated:
            raise ValueError(f"--objects lists {', '.join(repeated)} more than once; give each object once")
        return objects_of(list(args.objects))
    return objects_of(args.split)


def _add_selection(
    parser: argparse.ArgumentParser, default_split: str = "all", collision: str | None = "coacd"
) -> None:
    parser.add_argument("--split", choices=sorted(SPLITS), default=default_split, help="object split")
    parser.add_argument("--objects", nargs="+", metavar="NAME", help="explicit object names (overrides --split)")
    parser.add_argument(
        "--collision",
        choices=COLLISIONS,
        default=collision,
        help=f"collision geometry (default: {collision or 'the policy card, else coacd'})",
    )


# ------------------------------------------------------------------------------------------ assets
def _cmd_assets_prepare(args: argparse.Namespace) -> int:
    from dexbench.objects import get_object
    from dexbench_assets import PipelineParams, prepare_many

    names = object_names(args)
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
        print(
            f"unverified source files (allowed by DEXBENCH_ALLOW_UNVERIFIED): {', '.join(unverified)}", file=sys.stderr
        )
    return 0


def _cmd_assets_download(args: argparse.Namespace) -> int:
    from dexbench.objects import OBJECTS
    from dexbench_assets.download import download_meshes

    names = object_names(args)
    custom = [n for n in names if n not in OBJECTS]
    if custom:
        raise ValueError(f"--objects {', '.join(custom)}: only benchmark objects have source meshes to download")

    def progress(name: str, done: int, total: int) -> None:
        if not args.quiet:
            print(f"[{done}/{total}] {name}", file=sys.stderr)

    report = download_meshes(args.to, names, progress=progress)
    print(
        f"{len(report.fetched)} fetched, {len(report.kept)} already there and verified, into {report.folder}",
        file=sys.stderr,
    )
    if report.unverified:
        print(f"unverified (allowed by DEXBENCH_ALLOW_UNVERIFIED): {', '.join(report.unverified)}", file=sys.stderr)
    print(f"export DEXBENCH_ASSET_SOURCE={shlex.quote(str(report.folder))}")
    return 0


def _cmd_assets_list(args: argparse.Namespace) -> int:
    from dexbench.objects import get_object
    from dexbench_assets import PipelineParams, cache_root, cache_status

    names = object_names(args)
    status = cache_status([get_object(n).mesh_request() for n in names], PipelineParams(collision=args.collision))
    if args.json:
        print(
            json.dumps(
                {"cache_root": str(cache_root()), "collision": args.collision, "objects": dict(status)}, indent=1
            )
        )
        return 0
    print(f"cache: {cache_root()}  collision: {args.collision}")
    counts: dict[str, int] = {}
    for name, state in status:
        print(f"  {name:28s} {get_object(name).split:7s} {state}")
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

    env = register_object(args.name, args.mesh, collision=args.collision, persist=True, replace=args.replace)
    print(f"registered {env} (mesh {args.mesh}); use gymnasium.make({env!r}) after `import dexbench`")
    return 0


def _add_assets_parser(sub: argparse._SubParsersAction) -> None:
    assets = sub.add_parser("assets", help="fetch, verify and prepare object meshes").add_subparsers(
        dest="assets_command", required=True
    )
    prep = assets.add_parser("prepare", help="prepare (fetch, verify, decompose, cache) objects")
    _add_selection(prep)
    prep.add_argument("--jobs", type=positive_int, default=1, help="parallel worker processes")
    prep.add_argument("--quiet", action="store_true", help="no progress bar")
    prep.set_defaults(func=_cmd_assets_prepare)
    dl = assets.add_parser("download", help="fetch and verify the source meshes into a folder (an asset source)")
    dl.add_argument("--to", required=True, metavar="DIR", help="folder to write (ycb_objects/, contactdb_objects/)")
    dl.add_argument("--split", choices=sorted(SPLITS), default="all", help="object split")
    dl.add_argument("--objects", nargs="+", metavar="NAME", help="explicit object names (overrides --split)")
    dl.add_argument("--quiet", action="store_true", help="no per-object lines")
    dl.set_defaults(func=_cmd_assets_download)
    lst = assets.add_parser("list", help="show which objects are prepared in the cache")
    _add_selection(lst)
    lst.add_argument("--json", action="store_true", help="machine-readable output")
    lst.set_defaults(func=_cmd_assets_list)
    ver = assets.add_parser("verify", help="re-check every cache entry against its recorded checksums")
    ver.set_defaults(func=_cmd_assets_verify)
    add = assets.add_parser("add", help="add a custom object from a mesh file (registers DexRotate-NAME-v<N>)")
    add.add_argument("name", help="object name: lowercase letters, digits, '_'")
    add.add_argument("mesh", help="mesh file (STL, OBJ, PLY, ...)")
    add.add_argument("--collision", choices=COLLISIONS, default="coacd")
    add.add_argument("--replace", action="store_true", help="replace a custom object of the same name")
    add.set_defaults(func=_cmd_assets_add)


# -------------------------------------------------------------------------------------------- eval
def _cmd_eval(args: argparse.Namespace) -> int:
    """``dexbench eval``; ``--trust-policy-code`` holds for the command and its workers only."""
    import filelock

    from dexbench.eval.outputs import is_stdout, path_lock
    from dexbench.eval.policy import trust_policy_code

    with trust_policy_code(args.trust_policy_code):
        if is_stdout(args.out):
            return _eval_command(args)
        try:
            with path_lock(args.out):  # one writer per result file: a second eval with this --out fails at once
                return _eval_command(args)
        except filelock.Timeout:
            print(
                f"dexbench: error: --out {args.out}: another dexbench eval is writing it now; wait for it to "
                "finish (a re-run then resumes) or choose another --out",
                file=sys.stderr,
            )
            return 2


def _eval_command(args: argparse.Namespace) -> int:
    from dexbench.eval import evaluate
    from dexbench.eval.cli_eval import prepare_request, write_request_result

    request = prepare_request(args, object_names(args))  # every argument checked, before any work
    start = time.perf_counter()
    _prepare_eval_assets(request, args)
    per_object = evaluate(
        request.policies,
        request.objects,
        request.settings,
        jobs=args.jobs,
        trust_policy_code=args.trust_policy_code,
        progress=not args.quiet,
        progress_file=request.progress_file,
        isolate=True,
        step_timeout=args.step_timeout,
    )
    write_request_result(request, per_object, time.perf_counter() - start, args.jobs)
    return 0


def _prepare_eval_assets(request: EvalRequest, args: argparse.Namespace) -> None:
    """Build the evaluation's missing cache entries first, under their own bar (``--jobs`` workers).

    The eval bar then runs on cached assets: no "preparing X..." line from a worker breaks it up. Nothing is
    printed when every entry is cached.
    """
    from dexbench.objects import get_object
    from dexbench_assets import PipelineParams, prepare_many

    requests = [get_object(name).mesh_request() for name in request.objects]
    prepare_many(
        requests, PipelineParams(collision=request.settings.collision), jobs=args.jobs, progress=not args.quiet
    )


def _add_eval_parser(sub: argparse._SubParsersAction) -> None:
    ev = sub.add_parser("eval", help="evaluate a method's training runs and write a leaderboard result JSON")
    ev.add_argument(
        "--policy",
        action="append",
        required=True,
        metavar="SPEC",
        help="one per training run (repeat): random | zero | module:factory | runs/x/model.zip (with "
        "its policy card) | sb3:ALGO:path",
    )
    ev.add_argument(
        "--task",
        choices=list(TASKS),
        help=f"task family (default: the policy card's, else "
        f"{DEFAULT_TASK}); a card that states its task is evaluated on that task only",
    )
    _add_selection(ev, default_split="test", collision=None)
    ev.add_argument(
        "--hand", choices=list(HANDS), default=None, help="the robot hand (default: the policy card's, else shadow)"
    )
    ev.add_argument(
        "--track",
        choices=list(TRACKS),
        default=None,
        help="leaderboard track: its episodes, steps and env settings are the defaults, and the runs' "
        "declared training must fit its rules (default: the track whose env settings the evaluation "
        f"uses, e.g. hull for a convex-hull policy card, else {DEFAULT_TRACK})",
    )
    ev.add_argument("--episodes", type=positive_int, help=f"episodes per object and run (protocol: {DEFAULT_EPISODES})")
    ev.add_argument("--max-steps", type=positive_int, help=f"steps per episode (protocol: {DEFAULT_MAX_STEPS})")
    ev.add_argument(
        "--observation", choices=OBSERVATIONS, help="the policy's observation (default: its policy card, else state)"
    )
    ev.add_argument("--num-points", type=points_int, help="points per cloud (default: the card's, else 128)")
    ev.add_argument(
        "--jobs",
        type=positive_int,
        default=1,
        help="parallel worker processes (results do not depend on it); policies always run in worker processes",
    )
    ev.add_argument(
        "--trust-policy-code",
        action="store_true",
        help="allow policy files whose loading runs code "
        "from them (a Stable-Baselines3 zip, vecnormalize.pkl, a card loader that is not weights-only); "
        "off, only weights-only checkpoints and the built-ins load",
    )
    ev.add_argument(
        "--step-timeout",
        type=seconds,
        default=DEFAULT_STEP_TIMEOUT,
        metavar="SECONDS",
        help=f"longest one policy call may take (default {DEFAULT_STEP_TIMEOUT:g} s; model loading "
        f"gets {LOAD_TIMEOUT_FACTOR:g} times it)",
    )
    ev.add_argument(
        "--out",
        required=True,
        help="result JSON path (progress is kept beside it; a re-run resumes); - writes it to stdout (no resume)",
    )
    ev.add_argument("--method-name", help="name on the leaderboard (default: the policy card's, else the spec)")
    ev.add_argument("--algorithm", help="algorithm label (default: the policy card's, else the spec)")
    ev.add_argument(
        "--training-objects",
        help="none | train | test | all | lite | comma-separated object names (default: the policy cards')",
    )
    ev.add_argument(
        "--training-env-steps",
        type=nonnegative_int,
        help="declared training env steps per run (default: the policy cards', else 0)",
    )
    ev.add_argument("--hyperparameters", help="JSON object of the method's hyperparameters (default: the card's)")
    ev.add_argument("--compute-notes", help="free text on the compute used (one line, <= 500 characters)")
    ev.add_argument("--command-line", help=argparse.SUPPRESS)
    ev.add_argument(
        "--quiet", action="store_true", help="no progress (a bar on a terminal, else a line per finished run x object)"
    )
    ev.set_defaults(func=_cmd_eval)
    ev.epilog = (
        "Ranked leaderboard entries use their track's settings: "
        + "; ".join(f"{name} {spec.env.to_json()}" for name, spec in TRACKS.items())
        + "."
    )


# ------------------------------------------------------------------------------------- leaderboard
def _cmd_leaderboard_validate(args: argparse.Namespace) -> int:
    from dexbench.eval.cli_eval import ranking_line
    from dexbench.eval.validation import ResultValidationError, load_result

    failed = 0
    for path in args.files:
        try:
            doc = load_result(path)
            print(f"{path}: valid; {ranking_line(doc)}")
        except ResultValidationError as err:
            failed += 1
            print(err, file=sys.stderr)
    return 1 if failed else 0


def _cmd_leaderboard_submit(args: argparse.Namespace) -> int:
    from dexbench.eval.leaderboard import entries_folder, submit

    entries = entries_folder(args.root, create=True)
    target = submit(args.file, entries)
    print(f"added {target.resolve()}")
    return 0


def _cmd_leaderboard_verify(args: argparse.Namespace) -> int:
    from dexbench.eval.leaderboard import entries_folder, repository_of
    from dexbench.eval.validation import ResultValidationError, load_result
    from dexbench.eval.verification import proof_issues, rescore, sample_objects

    repository = repository_of(entries_folder(args.root))
    docs = []
    for path in args.files:  # every file is read and checked before any re-score runs
        try:
            docs.append((path, load_result(path)))
        except ResultValidationError as err:
            print("; ".join(line.strip() for line in str(err).splitlines()[:2]), file=sys.stderr)
            return 2
    failed = 0
    for path, doc in docs:
        issues = proof_issues(doc, repository)
        if issues:
            failed += 1
            print(f"{path}: self-reported: {'; '.join(issues)}")
            continue
        objects = sample_objects(doc)
        mismatches = rescore(doc, repository, objects)
        failed += bool(mismatches)
        what = f"{len(doc['runs'])} run(s) x {', '.join(objects)}"
        print(
            f"{path}: "
            + (f"MISMATCH on {what}: {'; '.join(mismatches)}" if mismatches else f"verified: re-scored {what} exactly")
        )
    return 1 if failed else 0


def _cmd_leaderboard_build(args: argparse.Namespace) -> int:
    from dexbench.eval.leaderboard import entries_folder
    from dexbench.eval.outputs import check_out_path, is_stdout, write_output
    from dexbench.eval.tables import build_table

    entries = entries_folder(args.root)
    inputs = sorted(entries.glob("*.json"))
    if args.out is not None:
        check_out_path(args.out, inputs=inputs)
    table = build_table(entries)
    if args.out is None or is_stdout(args.out):
        print(table, end="")
        return 0
    write_output(args.out, table, inputs=inputs)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _cmd_leaderboard_scores(args: argparse.Namespace) -> int:
    from dexbench.eval.leaderboard import LeaderboardError, score_dict
    from dexbench.eval.outputs import check_out_path, write_output
    from dexbench.eval.validation import ResultValidationError, load_result

    try:
        inputs = [Path(f) for f in args.files]
        check_out_path(args.out, inputs=inputs)
        docs = [(str(path), load_result(path)) for path in inputs]
        text = json.dumps(score_dict(docs), indent=1) + "\n"
    except ResultValidationError as err:
        print(str(err).splitlines()[0], file=sys.stderr)
        return 2
    except (LeaderboardError, ValueError) as err:
        print(f"dexbench leaderboard scores: {err}", file=sys.stderr)
        return 2
    write_output(args.out, text, inputs=inputs)
    return 0


def _cmd_leaderboard_schema(args: argparse.Namespace) -> int:
    from dexbench.eval.outputs import check_out_path, is_stdout, write_output
    from dexbench.eval.schema import schema_text

    if args.out is None or is_stdout(args.out):
        print(schema_text(), end="")
        return 0
    allow = [Path(args.out).parent / "schema.json"]  # the leaderboard folder's copy of the schema
    check_out_path(args.out, allow=allow)
    write_output(args.out, schema_text(), allow=allow)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _add_leaderboard_parser(sub: argparse._SubParsersAction) -> None:
    lb = sub.add_parser("leaderboard", help="validate, submit and render leaderboard entries").add_subparsers(
        dest="leaderboard_command", required=True
    )
    root_help = "leaderboard folder (default: ./leaderboard of a dexbench checkout)"
    val = lb.add_parser("validate", help="check result files against the schema and the semantic rules")
    val.add_argument("files", nargs="+")
    val.set_defaults(func=_cmd_leaderboard_validate)
    sbm = lb.add_parser("submit", help="validate a result file and add it to <root>/entries/")
    sbm.add_argument("file")
    sbm.add_argument("--root", default="leaderboard", help=root_help)
    sbm.set_defaults(func=_cmd_leaderboard_submit)
    ver = lb.add_parser(
        "verify",
        help="re-score entries from their committed checkpoints, as CI does (exit 1 on "
        "any mismatch or unverifiable entry)",
    )
    ver.add_argument(
        "files", nargs="+", help="result files (entries) whose runs' policies resolve under the root's repository"
    )
    ver.add_argument("--root", default="leaderboard", help=root_help)
    ver.set_defaults(func=_cmd_leaderboard_verify)
    bld = lb.add_parser("build", help="render the leaderboard tables, one per task and track (Markdown)")
    bld.add_argument("--root", default="leaderboard", help=root_help)
    bld.add_argument("--out", help="write the table here (- or none: stdout); never into the leaderboard's data")
    bld.set_defaults(func=_cmd_leaderboard_build)
    scs = lb.add_parser("scores", help="rliable's score dict (runs x objects per method) of result files, as JSON")
    scs.add_argument("files", nargs="+", help="validated result files on the same objects (e.g. the test split)")
    scs.add_argument("--out", default="-", help="write it here (default -: stdout)")
    scs.set_defaults(func=_cmd_leaderboard_scores)
    sch = lb.add_parser("schema", help="print the JSON Schema of result files (the one the package validates with)")
    sch.add_argument("--out", help="write it here instead of stdout (a checkout keeps it in leaderboard/schema.json)")
    sch.set_defaults(func=_cmd_leaderboard_schema)


# ----------------------------------------------------------------------------------------- plugins
def _add_plugins(sub: argparse._SubParsersAction) -> set[str]:
    """Let each ``dexbench.commands`` entry point add its subcommand; a missing extra gets a clear stub.

    Returns the names of the stubs (whatever follows one, ``--help`` included, gets the install hint).
    """
    from importlib.metadata import entry_points

    stubs = set()
    for ep in entry_points(group=PLUGIN_GROUP):
        if ep.name in sub.choices:
            continue
        try:
            ep.load()(sub)
        except ImportError:
            stub = sub.add_parser(
                ep.name, help=f'(needs the training extra: pip install "dexbench[{ep.name}]")', add_help=False
            )
            stub.add_argument("rest", nargs=argparse.REMAINDER)
            stub.set_defaults(func=_missing_extra, plugin=ep.name)
            stubs.add(ep.name)
    return stubs


def _missing_extra(args: argparse.Namespace) -> int:
    print(f'dexbench {args.plugin} needs the training extra: pip install "dexbench[train]"', file=sys.stderr)
    return 2


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``dexbench`` subcommand (plugins included)."""
    tasks = " and ".join(spec.id_prefix for spec in TASKS.values())
    parser = argparse.ArgumentParser(
        prog="dexbench", description=f"dexbench: assets, evaluation, leaderboard and baselines of the {tasks} tasks."
    )
    parser.add_argument("--version", action="version", version=f"dexbench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_assets_parser(sub)
    _add_eval_parser(sub)
    _add_leaderboard_parser(sub)
    parser.dexbench_missing_plugins = _add_plugins(sub)
    return parser


def _terminate(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)  # unwinds: the eval workers are stopped, finished units stay saved


class _Interrupts:
    """Ctrl-C for the whole command: remembered, so one that library code swallows still ends it with 130.

    trimesh wraps its own imports (scipy among them) in ``except BaseException``: a Ctrl-C arriving during
    them would be lost and the run would finish as if nothing happened. So the modules that do this are
    imported up front with Ctrl-C held back (:meth:`held`), and any Ctrl-C seen at all makes the exit
    status 130.
    """

    def __init__(self) -> None:
        self.seen = False
        self.holding = False

    def handler(self, signum: int, frame: object) -> None:
        self.seen = True
        if not self.holding:
            raise KeyboardInterrupt

    def held(self) -> None:
        """Import trimesh (and scipy under it) with Ctrl-C deferred; raise it afterwards if one came."""
        self.holding = True
        try:
            import trimesh  # noqa: F401
        except ImportError:
            pass
        finally:
            self.holding = False
        if self.seen:
            raise KeyboardInterrupt


#: Commands that never load meshes (no trimesh import up front).
_NO_ASSETS = ("leaderboard",)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dexbench`` console script."""
    interrupts = _Interrupts()
    main_thread = threading.current_thread() is threading.main_thread()
    previous_int = signal.signal(signal.SIGINT, interrupts.handler) if main_thread else None
    try:
        code = _main(argv, interrupts)
    except KeyboardInterrupt:
        code = 130
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, previous_int)
    if interrupts.seen and code != 130:
        print("dexbench: interrupted", file=sys.stderr)
        return 130
    return code


def _main(argv: Sequence[str] | None, interrupts: _Interrupts) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    stubs = getattr(parser, "dexbench_missing_plugins", set())
    if argv and argv[0] in stubs:  # `dexbench train --help` without the extra: the hint, not argparse's error
        return _missing_extra(argparse.Namespace(plugin=argv[0]))
    args = parser.parse_args(argv)
    args.argv = argv
    from dexbench.eval.policy import PolicyError
    from dexbench.objects import UnknownObjectError
    from dexbench_assets import AssetError

    previous = signal.signal(signal.SIGTERM, _terminate) if args.command == "eval" else None
    try:
        if args.command not in _NO_ASSETS:
            interrupts.held()
        return int(args.func(args) or 0)
    except BrokenPipeError:  # e.g. `dexbench assets list | head`: the reader left; not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except PolicyError as err:
        print(f"dexbench: error: {err}", file=sys.stderr)
        return 1
    except (AssetError, UnknownObjectError, ValueError, OSError) as err:
        print(f"dexbench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dexbench: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
