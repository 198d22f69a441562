"""``dexbench train sweep`` specs: a grid of training runs (method x seed x object subset) on submitit.

A sweep spec is a TOML file (format :data:`SPEC_FORMAT`, read by :func:`load_spec`)::

    format = "dexbench-sweep/1"
    name = "lite-references"
    budget = "lite"               # baselines.configs.BUDGETS: the configs, env settings and track
    seeds = [0, 1, 2]
    eval_splits = ["test", "lite"]  # one result file per method and split; [] evaluates nothing
    # optional: task = "rotate", eval_jobs = 2 (evaluation workers), eval_episodes = N (not the track's: unranked),
    # total_env_steps = N and checkpoint_every = N (override the budget's), checkpoints_dir = "folder" (relative)

    [[methods]]
    variant = "multitask"         # oracle | multitask | geometry | random | zero
    objects = "lite"              # a split, "train:N" (the first N training objects) or a list; a list of those
                                  # in object_subsets = [...] makes one method per subset (scaling ablations)
    [[methods]]
    variant = "geometry"
    encoder = "pretrain"          # one encoder per seed, pre-trained by the budget's rules, inside the job
    clean = true                  # optional: without the original's quirks (the budget's clean_changes)
    point_features = "constant"   # optional: the geometry network's point feature (baselines.configs.POINT_FEATURES;
                                  # "constant", the architecture control, takes no encoder)
    name = "my method"            # optional: the leaderboard name (default: the policy card's)

    [resources]
    cpus_per_job = 2              # torch threads and Slurm cpus_per_task
    timeout_min = 120
    mem_gb = 8

    [slurm]                       # optional: submitit's slurm_* parameters, e.g. partition = "cpu"

Every (method, subset, seed) is one job whose run folder is ``<out>/runs/<job>``; a job that finds its folder
continues it (``train(..., resume=True)``), and a finished one is skipped, so a killed or pre-empted sweep re-run
with the same command loses nothing but the cycles since the last checkpoint. Jobs have submitit's ``checkpoint``
hook (as :class:`submitit.helpers.Checkpointable`): on Slurm, a pre-empted or timed-out job is requeued and resumes
the same way. When a method's runs are done, the sweep evaluates them together under the budget's track (``dexbench
eval --policy RUN1 --policy RUN2 ...``): one leaderboard result file per method and split in ``<out>/results``.
``random`` and ``zero`` methods are evaluation only (one run per seed).

Executors: ``local`` (submitit's local executor, one process per job, at most ``--max-parallel`` at once),
``slurm`` (submitit's Slurm executor, with the spec's ``[slurm]`` table as its parameters) and ``debug`` (in
this process, for tests). The same spec gives the same run folders on every executor.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SPEC_FORMAT = "dexbench-sweep/1"
EXECUTORS = ("local", "slurm", "debug")
EVAL_ONLY = ("random", "zero")
SPEC_KEYS = {
    "format",
    "name",
    "budget",
    "task",
    "seeds",
    "eval_splits",
    "methods",
    "resources",
    "slurm",
    "total_env_steps",
    "eval_jobs",
    "eval_episodes",
    "checkpoints_dir",
    "checkpoint_every",
}
METHOD_KEYS = {"variant", "objects", "object_subsets", "encoder", "name", "per_object", "clean", "point_features"}
RESOURCE_KEYS = {"cpus_per_job", "timeout_min", "mem_gb"}


class SweepSpecError(ValueError):
    """A sweep spec that cannot be run (one line naming the file and the key)."""


@dataclass(frozen=True)
class Method:
    """One method of a sweep: a variant on one object subset."""

    variant: str
    objects: str | tuple[str, ...]
    label: str
    name: str | None = None
    encoder: str | None = None
    per_object: bool = False
    clean: bool = False
    point_features: str | None = None

    @property
    def kind(self) -> str:
        """``<variant>[-clean][-<point_features>]``: the first part of its job keys and result file names."""
        points = f"-{self.point_features}" if self.point_features else ""
        return self.variant + ("-clean" if self.clean else "") + points


@dataclass(frozen=True)
class Job:
    """One training run: a method's run on ``objects`` with ``seed`` (folder ``runs/<key>``)."""

    key: str
    method: Method
    objects: tuple[str, ...]
    seed: int


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (:func:`load_spec`)."""

    name: str
    budget: str
    task: str
    seeds: tuple[int, ...]
    methods: tuple[Method, ...]
    eval_splits: tuple[str, ...]
    resources: dict[str, Any] = field(default_factory=dict)
    slurm: dict[str, Any] = field(default_factory=dict)
    total_env_steps: int | None = None
    eval_jobs: int = 1
    checkpoints_dir: str | None = None
    checkpoint_every: int | None = None
    eval_episodes: int | None = None

    @property
    def track(self) -> str:
        """The leaderboard track of the budget (``full`` for budgets without one)."""
        from baselines.configs import BUDGETS

        return BUDGETS[self.budget].track or "full"

    def jobs(self) -> list[Job]:
        """Every training job of the grid, in spec order (methods, then objects, then seeds)."""
        out = []
        for method in self.methods:
            if method.variant in EVAL_ONLY:
                continue
            groups = [(n,) for n in method.objects] if method.per_object else [tuple(method.objects)]
            for objects in groups:
                label = objects[0] if method.per_object else method.label
                out.extend(Job(f"{method.kind}-{label}-s{seed}", method, objects, seed) for seed in self.seeds)
        return out

    def config(self, job: Job) -> Any:
        """The job's :class:`~baselines.configs.TrainConfig` (the budget's, sized to its objects)."""
        return self.recipe(job).config()

    def recipe(self, job: Job) -> Any:
        """The job's :class:`~baselines.recipe.Recipe`: the budget, the method's deviations, the spec's steps."""
        from baselines.recipe import Recipe

        overrides = {
            "point_features": job.method.point_features,
            "total_env_steps": self.total_env_steps,
            "checkpoint_every": self.checkpoint_every,
        }
        return Recipe(
            self.budget, job.method.variant, len(job.objects), job.method.clean, task=self.task, overrides=overrides
        )

    def checkpoints(self, out: Path) -> Path:
        """Where the runs' policy-only checkpoints go: ``checkpoints_dir``, else ``<out>/checkpoints``."""
        return Path(self.checkpoints_dir) if self.checkpoints_dir else Path(out) / "checkpoints"


def _fail(path: Path, key: str, message: str) -> SweepSpecError:
    return SweepSpecError(f"{path}: {key}: {message}")


def _objects(path: Path, key: str, value: Any) -> tuple[str, tuple[str, ...]]:
    """``(label, names)`` of an object selection: a split name, ``train:N`` or a list of names."""
    from dexbench.objects import SPLITS, TRAIN_OBJECTS, objects_of

    try:
        if isinstance(value, str) and value in SPLITS:
            return value, SPLITS[value]
        if isinstance(value, str) and re.fullmatch(r"train:\d+", value):
            n = int(value.split(":")[1])
            if not 1 <= n <= len(TRAIN_OBJECTS):
                raise ValueError(f"train:N needs 1 <= N <= {len(TRAIN_OBJECTS)}")
            return f"train{n}", TRAIN_OBJECTS[:n]
        if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
            names = objects_of(list(value))
            if len(set(names)) != len(names):
                raise ValueError("an object is listed twice")
            return f"{len(names)}objects", names
    except (ValueError, LookupError) as err:
        raise _fail(path, key, str(err).strip("'\"")) from None
    raise _fail(path, key, f"{value!r:.80}: a split name, 'train:N' or a list of object names")


def _method(path: Path, index: int, raw: Any, budget: str) -> list[Method]:
    from baselines.configs import BUDGETS, POINT_FEATURES, VARIANTS, variant_spec

    key = f"methods[{index}]"
    if not isinstance(raw, dict):
        raise _fail(path, key, "must be a table")
    unknown = sorted(set(raw) - METHOD_KEYS)
    if unknown:
        raise _fail(path, key, f"unknown key(s) {unknown} (known: {sorted(METHOD_KEYS)})")
    variant = raw.get("variant")
    if variant not in (*VARIANTS, *EVAL_ONLY):
        raise _fail(path, f"{key}.variant", f"{variant!r}: one of {[*VARIANTS, *EVAL_ONLY]}")
    encoder = raw.get("encoder")
    points = raw.get("point_features")
    geometry = variant in VARIANTS and variant_spec(variant).geometry
    if points is not None and (not geometry or points not in POINT_FEATURES):
        raise _fail(path, f"{key}.point_features", f"{points!r}: the geometry variant's, one of {list(POINT_FEATURES)}")
    for flag in ("clean", "per_object"):
        if flag in raw and not isinstance(raw[flag], bool):
            raise _fail(path, f"{key}.{flag}", f"{raw[flag]!r}: a TOML boolean (true or false)")
    if points == "constant":
        if encoder is not None:
            raise _fail(path, f"{key}.encoder", "the constant-feature control has no PointNet: drop encoder")
    elif geometry and encoder != "pretrain" and not (isinstance(encoder, str) and Path(encoder).is_file()):
        raise _fail(path, f"{key}.encoder", 'the geometry variant needs encoder = "pretrain" or an encoder.pt path')
    if not geometry and encoder is not None:
        raise _fail(path, f"{key}.encoder", f"only the geometry variant takes an encoder, not {variant}")
    name = raw.get("name")
    if name is not None and not (isinstance(name, str) and re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9 ._+()-]{0,79}", name)):
        raise _fail(path, f"{key}.name", "a leaderboard method name (letters, digits, ' ._+()-'; <= 80 characters)")
    if variant in EVAL_ONLY:
        if set(raw) - {"variant", "name"}:
            raise _fail(path, key, f"an evaluation-only method ({variant}) takes only variant and name")
        return [Method(variant, (), variant, name)]
    subsets = raw.get("object_subsets", [raw.get("objects", BUDGETS[budget].multitask_objects)])
    if not isinstance(subsets, list) or not subsets:
        raise _fail(path, f"{key}.object_subsets", "a non-empty list of object selections")
    out = []
    for value in subsets:
        value = list(value) if isinstance(value, tuple) else value
        label, names = _objects(path, f"{key}.objects", value)
        out.append(
            Method(
                variant,
                names,
                label,
                name,
                encoder,
                bool(raw.get("per_object", variant_spec(variant).one_object)),
                bool(raw.get("clean", False)),
                points,
            )
        )
    return out


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec; :class:`SweepSpecError` names the file and the first bad key."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepSpecError(f"{path}: no such sweep spec") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SweepSpecError(f"{path}: cannot be read ({err})") from None
    except tomllib.TOMLDecodeError as err:
        raise SweepSpecError(f"{path}: not valid TOML ({err})") from None
    return _spec(path, raw)


def _top(path: Path, raw: dict[str, Any]) -> tuple[str, str, str, tuple[int, ...]]:
    """Format, name, budget, task and seeds of a spec's top level."""
    from baselines.configs import BUDGETS
    from dexbench.tasks import TASKS

    unknown = sorted(set(raw) - SPEC_KEYS)
    if unknown:
        raise _fail(path, "top level", f"unknown key(s) {unknown} (known: {sorted(SPEC_KEYS)})")
    if raw.get("format") != SPEC_FORMAT:
        raise _fail(path, "format", f"must be {SPEC_FORMAT!r}, got {raw.get('format')!r}")
    name = raw.get("name")
    if not (isinstance(name, str) and re.fullmatch(r"[a-z0-9][a-z0-9_-]{0,63}", name)):
        raise _fail(path, "name", "1-64 of [a-z0-9_-]")
    budget = raw.get("budget")
    if budget not in BUDGETS:
        raise _fail(path, "budget", f"{budget!r}: one of {sorted(BUDGETS)}")
    task = raw.get("task", "rotate")
    if task not in TASKS or (BUDGETS[budget].track is not None and task != "rotate"):
        raise _fail(path, "task", f"{task!r}: one of {list(TASKS)} (rotate on a track's budget)")
    seeds = raw.get("seeds")
    if not (
        isinstance(seeds, list)
        and seeds
        and all(type(s) is int and 0 <= s < 2**32 for s in seeds)
        and len(set(seeds)) == len(seeds)
    ):
        raise _fail(path, "seeds", "a non-empty list of distinct integers in [0, 2**32)")
    return name, budget, task, tuple(seeds)


def _positive(path: Path, key: str, value: Any) -> None:
    if type(value) is not int or value < 1:
        raise _fail(path, key, f"a positive integer, got {value!r}")


#: The ``[slurm]`` keys a spec may set: submitit's Slurm parameters (``slurm_<key>``) and their TOML types. Shell
#: lines (``setup``) and raw ``#SBATCH`` lines (``additional_parameters``) are not among them: a spec is data.
SLURM_KEYS: dict[str, type | tuple[type, ...]] = {
    "partition": str,
    "qos": str,
    "account": str,
    "constraint": str,
    "exclude": str,
    "nodelist": str,
    "comment": str,
    "job_name": str,
    "gpus_per_node": int,
    "gpus_per_task": int,
    "mem_per_cpu": str,
    "array_parallelism": int,
    "signal_delay_s": int,
    "use_srun": bool,
    "max_num_timeout": int,
}


def _slurm(path: Path, raw: Any) -> dict[str, Any]:
    """The ``[slurm]`` table: known keys only, each of its type; strings of one printable line."""
    if not isinstance(raw, dict):
        raise _fail(path, "slurm", 'a table of submitit Slurm parameters (e.g. partition = "cpu")')
    for key, value in raw.items():
        kind = SLURM_KEYS.get(key)
        if kind is None:
            raise _fail(path, f"slurm.{key}", f"not an allowed Slurm parameter (allowed: {sorted(SLURM_KEYS)})")
        if type(value) is not kind or (kind is str and not (value.isprintable() and 0 < len(value) <= 200)):
            what = "one printable line of at most 200 characters" if kind is str else f"a TOML {kind.__name__}"
            raise _fail(path, f"slurm.{key}", f"{value!r:.60}: {what}")
        if kind is int and value < 0:
            raise _fail(path, f"slurm.{key}", f"{value}: a non-negative integer")
    return dict(raw)


def _spec(path: Path, raw: dict[str, Any]) -> SweepSpec:
    from dexbench.objects import SPLITS

    name, budget, task, seeds = _top(path, raw)
    methods_raw = raw.get("methods")
    if not isinstance(methods_raw, list) or not methods_raw:
        raise _fail(path, "methods", "at least one [[methods]] table")
    methods = [m for i, r in enumerate(methods_raw) for m in _method(path, i, r, budget)]
    splits = raw.get("eval_splits", ["test"])
    if not (isinstance(splits, list) and all(s in SPLITS for s in splits)):
        raise _fail(path, "eval_splits", f"a list of splits {sorted(SPLITS)} (empty: no evaluation)")
    resources = raw.get("resources", {})
    if not isinstance(resources, dict) or set(resources) - RESOURCE_KEYS:
        raise _fail(path, "resources", f"a table of {sorted(RESOURCE_KEYS)}")
    for key, value in resources.items():
        _positive(path, f"resources.{key}", value)
    steps = raw.get("total_env_steps")
    if steps is not None:
        _positive(path, "total_env_steps", steps)
    eval_jobs = raw.get("eval_jobs", 1)
    _positive(path, "eval_jobs", eval_jobs)
    episodes = raw.get("eval_episodes")
    if episodes is not None:
        _positive(path, "eval_episodes", episodes)
    every = raw.get("checkpoint_every")
    if every is not None:
        _positive(path, "checkpoint_every", every)
    checkpoints = raw.get("checkpoints_dir")
    relative = isinstance(checkpoints, str) and bool(checkpoints) and not Path(checkpoints).is_absolute()
    if checkpoints is not None and (not relative or ".." in Path(checkpoints).parts or not checkpoints.isprintable()):
        raise _fail(path, "checkpoints_dir", "a folder inside the working directory (relative, no '..')")
    slurm = _slurm(path, raw.get("slurm", {}))
    spec = SweepSpec(
        name,
        budget,
        task,
        seeds,
        tuple(methods),
        tuple(splits),
        resources,
        slurm,
        steps,
        eval_jobs,
        checkpoints,
        every,
        episodes,
    )
    keys = [job.key for job in spec.jobs()]
    if len(set(keys)) != len(keys):
        raise _fail(path, "methods", "two methods train the same variant on the same objects")
    return spec


__all__ = ["EVAL_ONLY", "SPEC_FORMAT", "Job", "Method", "SweepSpec", "SweepSpecError", "load_spec"]
