"""The training run folder's metadata file, ``run.json`` (format ``dexbench-run/1``).

A run folder (what ``dexbench train`` writes) holds ``run.json``, ``progress.csv``, ``checkpoints/``
(``latest-<cycle>.zip``, ``replay-<cycle>.npz``, ``state.json`` naming them), the final ``model.zip`` and its policy
card. ``run.json`` is the folder's versioned record: ``format``, ``task``, ``variant``, ``objects``, ``seed``,
``budget``, ``config`` (a :class:`~baselines.configs.TrainConfig` dict), ``encoder``, ``finetune`` and
``env_kwargs``. ``--resume`` reads it and refuses a run that would continue with another task, variant, objects,
seed or hyperparameters.

Folders written before run folders were versioned have no ``format`` key: they are read as version 1 of the rotate
task (the only one then), and ``--resume`` writes the key.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dexbench.backends import DEFAULT_BACKEND
from dexbench.env_settings import EnvSettings
from dexbench_assets.fsio import atomic_write_json

#: The run-folder format this module reads and writes.
RUN_FORMAT = "dexbench-run/1"
#: The metadata file of a run folder.
RUN_FILE = "run.json"
KEYS = ("format", "task", "variant", "objects", "seed", "budget", "config", "encoder", "finetune", "env_kwargs")
#: ``run.json`` keys that must match when a run resumes (the config: all but the budget-like fields below).
MUST_MATCH = ("task", "variant", "objects", "seed", "finetune", "env_kwargs")
#: Config fields a resumed run may change: how long it trains, how often it saves, where it computes.
RESUME_MAY_CHANGE = ("total_env_steps", "checkpoint_every", "device")


class RunFolderError(ValueError):
    """An unreadable run folder, or one that does not fit the run asked for (one line naming the file)."""


def run_meta(
    *,
    task: str,
    variant: str,
    objects: list[str],
    seed: int,
    budget: str | None,
    config: dict[str, Any],
    encoder: str | None,
    finetune: bool,
    env: EnvSettings,
    backend: str = "cpu",
) -> dict[str, Any]:
    """The content of ``run.json`` for a new run (``backend`` recorded when it is not ``cpu``).

    Its ``env_kwargs`` are the env settings but the collision, which the config records.
    """
    return {
        "format": RUN_FORMAT,
        "task": task,
        "variant": variant,
        "objects": list(objects),
        "seed": int(seed),
        "budget": budget,
        "config": config,
        "encoder": encoder,
        "finetune": bool(finetune),
        "env_kwargs": run_env_kwargs(env),
        **({"backend": backend} if backend != DEFAULT_BACKEND else {}),
    }


def run_env_kwargs(env: EnvSettings) -> dict[str, Any]:
    """A run record's ``env_kwargs``: the training env settings but the collision (the record's config has it)."""
    return {k: v for k, v in env.to_json().items() if k != "collision"}


def write_run(run_dir: Path, meta: dict[str, Any]) -> Path:
    """Write ``run_dir/run.json`` atomically; returns its path."""
    path = Path(run_dir) / RUN_FILE
    atomic_write_json(path, meta)
    return path


def read_run(run_dir: Path) -> dict[str, Any]:
    """``run_dir/run.json`` as a dict in the current format; :class:`RunFolderError` for anything else."""
    path = Path(run_dir) / RUN_FILE
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise RunFolderError(f"{path}: cannot read the run folder's metadata ({err.strerror or err})") from None
    except ValueError as err:
        raise RunFolderError(
            f"{path}: not valid JSON ({str(err).splitlines()[0]}); train into a new --run-dir"
        ) from None
    if not isinstance(data, dict):
        raise RunFolderError(f"{path}: must hold a JSON object; train into a new --run-dir")
    if data.get("format") != RUN_FORMAT:
        raise RunFolderError(
            f"{path}: run-folder format {data.get('format')!r} is not {RUN_FORMAT!r}, the one this "
            "version reads; resume it with the dexbench version that wrote it, or train into a new "
            "--run-dir"
        )
    missing = [k for k in KEYS if k not in data]
    if missing:
        raise RunFolderError(f"{path}: missing key(s) {missing}; train into a new --run-dir")
    return data


def first_difference(
    stored: dict[str, Any], asked: dict[str, Any], keys: tuple[str, ...] = MUST_MATCH
) -> tuple[str, Any, Any, bool] | None:
    """What first differs between two run records: ``(name, stored value, asked value, is a config field)``.

    ``keys`` (those ``stored`` holds) first, then the config fields a resume may not change; ``None``: one run.
    """
    for key in keys:
        if key in stored and stored[key] != asked[key]:
            return key, stored[key], asked[key], False
    old, new = stored.get("config") or {}, asked["config"]
    for name in sorted(set(old) | set(new)):
        if name not in RESUME_MAY_CHANGE and old.get(name) != new.get(name):
            return name, old.get(name), new.get(name), True
    return None


def check_resumable(run_dir: Path, stored: dict[str, Any], asked: dict[str, Any]) -> None:
    """Refuse to resume ``stored`` (the folder's run.json) as the run ``asked``, naming the first difference."""
    found = first_difference(stored, asked)
    if found is not None:
        name, have, want, field = found
        have_text = f"{name}={have!r}" if field else f"{name} {have!r}"
        raise RunFolderError(
            f"{Path(run_dir) / RUN_FILE}: the run has {have_text}, this command asks {want!r}; resume with the "
            "run's settings or train into a new --run-dir"
        )
