"""The policy card: what ``dexbench eval`` needs to know about a trained policy, written beside its ``model.zip``.

A card (``dexbench_policy.json``, :data:`CARD_FILE`) is a small versioned JSON document
(``"format": "dexbench-policy-card/1"``). Training code writes it (:meth:`PolicyCard.write`); the evaluation
reads it (:meth:`PolicyCard.read`) to build its settings: the task family it was trained on (``task``, optional:
a card that states one is evaluated on that task only), the observation (state or point clouds, with the cloud
settings), the env id and kwargs (collision geometry included), the declared
training facts (objects, env steps, seed, variant) and hyperparameters shown on the leaderboard. ``loader``
names an entry point of the ``dexbench.policy_loaders`` group, ``load(path, card, observation_space,
action_space) -> Policy``: the core never imports a training package by name.

Every field is checked by :meth:`PolicyCard.from_dict`; a bad card raises :class:`PolicyCardError` with a
one-line message naming the field.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from dexbench.env_settings import EnvSettings
from dexbench.geometry import MAX_POINTS  # the cards' bound is the settings' (re-exported)
from dexbench.objects import NAME_PATTERN
from dexbench.tasks import DEFAULT_TASK, TASKS
from dexbench_assets.params import COLLISION_MODES

#: File name of the card, beside ``model.zip`` in a run folder (the one place this name is defined).
CARD_FILE = "dexbench_policy.json"
#: The card format this module reads and writes.
CARD_FORMAT = "dexbench-policy-card/1"
#: What a policy observes: the state dict, or the state dict with point clouds (the one list of them).
ObservationType = Literal["state", "point_cloud"]
OBSERVATIONS: tuple[ObservationType, ...] = get_args(ObservationType)
#: Leaderboard method names: the result schema's rule (letters, digits, `` ._+()-``; at most 80 characters).
METHOD_NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9 ._+()-]{0,79}"
#: Display text (algorithm, variant): printable, no control characters or Markdown/HTML specials.
LABEL_PATTERN = r"[A-Za-z0-9][A-Za-z0-9 ._+()/:,-]{0,63}"
LOADER_PATTERN = r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}"
ENV_ID_PATTERN = r"[A-Za-z0-9_][A-Za-z0-9_.:/-]{0,199}"
TRAINING_KEYS = ("objects", "env_steps", "seed", "variant")
#: Fields a card file may leave out (their defaults: no cloud settings, no task stated, no kwargs or values).
OPTIONAL_FIELDS = ("point_cloud", "task", "env_kwargs", "hyperparameters")
#: Largest card file read (a card is a few kB; this bounds memory and parse time on hostile input).
MAX_CARD_BYTES = 1_000_000
#: Deepest nesting of JSON values inside ``env_kwargs`` / ``hyperparameters``.
MAX_DEPTH = 8


class PolicyCardError(ValueError):
    """A missing, unreadable or invalid policy card (the message names the file or field)."""


@dataclass(frozen=True, kw_only=True)
class PolicyCard:
    """How to load and evaluate one trained policy (see the module doc for each field's role)."""

    format: str = CARD_FORMAT
    method_name: str
    algorithm: str
    loader: str
    observation: str
    point_cloud: dict[str, Any] | None = None
    task: str | None = None
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    training: dict[str, Any]
    hyperparameters: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check(self.to_dict())

    @property
    def env(self) -> EnvSettings:
        """The env settings the policy was trained with (its ``env_kwargs``, on its task or the default one)."""
        return EnvSettings.from_kwargs(self.env_kwargs, task=self.task or DEFAULT_TASK)

    @property
    def collision(self) -> str:
        """The collision geometry the policy was trained with (``env_kwargs["collision"]``)."""
        return self.env.collision

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (the card file's content)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> PolicyCard:
        """Build a card from parsed JSON; raises :class:`PolicyCardError` naming the first bad field."""
        if not isinstance(data, Mapping):
            raise PolicyCardError(f"policy card must be a JSON object, got {type(data).__name__}")
        names = [f for f in cls.__dataclass_fields__]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise PolicyCardError(f"policy card: unknown field(s) {unknown} (known: {names})")
        if data.get("format") != CARD_FORMAT:
            raise PolicyCardError(f"policy card: format must be {CARD_FORMAT!r}, got {data.get('format')!r}")
        missing = [n for n in names if n not in data and n not in OPTIONAL_FIELDS]
        if missing:
            raise PolicyCardError(f"policy card: missing field(s) {missing}")
        return cls(**{k: data[k] for k in names if k in data})

    def write(self, folder: str | Path) -> Path:
        """Write the card atomically as ``folder/dexbench_policy.json``; returns its path."""
        from dexbench_assets.fsio import atomic_write_text

        path = Path(folder) / CARD_FILE
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")
        return path

    @classmethod
    def read(cls, path_or_folder: str | Path) -> PolicyCard:
        """Read a card file, or the card in a folder (``<folder>/dexbench_policy.json``)."""
        path = Path(path_or_folder)
        if path.is_dir():
            path = path / CARD_FILE
        try:
            with path.open("rb") as fh:
                raw = fh.read(MAX_CARD_BYTES + 1)
        except OSError as err:
            raise PolicyCardError(f"cannot read policy card {path}: {err.strerror or err}") from err
        if len(raw) > MAX_CARD_BYTES:
            raise PolicyCardError(f"policy card {path} is larger than {MAX_CARD_BYTES} bytes")
        try:
            data = strict_json_loads(raw)
        except (ValueError, RecursionError) as err:
            raise PolicyCardError(f"policy card {path} is not valid JSON: {_first_line(err)}") from err
        try:
            return cls.from_dict(data)
        except PolicyCardError as err:
            raise PolicyCardError(f"{path}: {err}") from None


def card_beside(model_path: str | Path) -> PolicyCard | None:
    """The card next to a model file (``model.zip``), or ``None`` when there is none."""
    path = Path(model_path).with_name(CARD_FILE)
    return PolicyCard.read(path) if path.is_file() else None


# ------------------------------------------------------------------------------------------ checks
def _first_line(err: BaseException) -> str:
    text = str(err) or type(err).__name__
    return text.splitlines()[0][:200]


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} (NaN/Infinity are not valid JSON numbers)")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:40]} is out of the float range (it would read as infinity)")
    return value


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    for key, value in pairs:
        if key in seen:
            raise ValueError(f"duplicate key {key!r}")
        seen[key] = value
    return seen


def strict_json_loads(text: str | bytes) -> Any:
    """``json.loads`` refusing NaN/Infinity and duplicate keys (``ValueError``; ``RecursionError`` if too deep).

    The one strict parser of the eval package: policy cards, result files, ``--hyperparameters``.
    """
    return json.loads(
        text, parse_constant=_reject_constant, parse_float=_finite_float, object_pairs_hook=_no_duplicate_keys
    )


def _fail(name: str, message: str) -> None:
    raise PolicyCardError(f"policy card field {name!r}: {message}")


def _text(name: str, value: Any, pattern: str) -> None:
    if not isinstance(value, str) or not re.fullmatch(pattern, value):
        _fail(name, f"must match {pattern} (no newlines or control characters), got {value!r:.100}")


def check_json_value(name: str, value: Any, depth: int = 0) -> None:
    """Plain JSON (str/int/float/bool/None, lists, str-keyed objects), finite, at most MAX_DEPTH deep."""
    if depth > MAX_DEPTH:
        _fail(name, f"nested deeper than {MAX_DEPTH} levels")
    if isinstance(value, float) and not math.isfinite(value):
        _fail(name, f"non-finite number {value}")
    if isinstance(value, Mapping):
        for key, item in value.items():
            if not isinstance(key, str):
                _fail(name, f"keys must be strings, got {key!r}")
            check_json_value(f"{name}.{key}", item, depth + 1)
    elif isinstance(value, (list, tuple)):
        for k, item in enumerate(value):
            check_json_value(f"{name}[{k}]", item, depth + 1)
    elif not isinstance(value, (str, int, float, bool, type(None))):
        _fail(name, f"not a JSON value: {type(value).__name__}")


def _check_identity(card: dict[str, Any]) -> None:
    if card["format"] != CARD_FORMAT:
        _fail("format", f"must be {CARD_FORMAT!r}, got {card['format']!r}")
    _text("method_name", card["method_name"], METHOD_NAME_PATTERN)
    _text("algorithm", card["algorithm"], LABEL_PATTERN)
    _text("loader", card["loader"], LOADER_PATTERN)


def _check_observation(card: dict[str, Any]) -> None:
    observation, cloud = card["observation"], card["point_cloud"]
    if observation not in OBSERVATIONS:
        _fail("observation", f"must be one of {OBSERVATIONS}, got {observation!r:.100}")
    if observation == "state" and cloud is not None:
        _fail("point_cloud", "must be null for a state-observation policy")
    if observation == "point_cloud":
        if not isinstance(cloud, Mapping):
            _fail("point_cloud", "a point_cloud policy needs its PointCloudSettings (a JSON object)")
        check_json_value("point_cloud", cloud)
        check_point_cloud_settings(cloud)


def check_point_cloud_settings(cloud: Mapping[str, Any]) -> None:
    """Check a point-cloud settings dict with ``PointCloudSettings.from_dict`` (its one owner)."""
    from dexbench.wrappers.point_cloud import PointCloudSettings

    points = cloud.get("num_points") if isinstance(cloud, Mapping) else None
    if _is_int(points) and points > MAX_POINTS:
        _fail("point_cloud.num_points", f"at most {MAX_POINTS} points per cloud, got {points}")
    try:
        PointCloudSettings.from_dict(dict(cloud))
    except (TypeError, ValueError, KeyError) as err:
        _fail("point_cloud", _first_line(err))


def _check_env(card: dict[str, Any]) -> None:
    if card["task"] is not None and card["task"] not in TASKS:
        _fail("task", f"must be one of {list(TASKS)} or null (not stated), got {card['task']!r:.100}")
    _text("env_id", card["env_id"], ENV_ID_PATTERN)
    kwargs = card["env_kwargs"]
    if not isinstance(kwargs, Mapping):
        _fail("env_kwargs", f"must be a JSON object, got {type(kwargs).__name__}")
    check_json_value("env_kwargs", kwargs)
    if kwargs.get("collision") not in COLLISION_MODES:
        _fail("env_kwargs.collision", f"must be one of {COLLISION_MODES}, got {kwargs.get('collision')!r:.100}")
    try:
        EnvSettings.from_kwargs(kwargs, task=card["task"] or DEFAULT_TASK)
    except ValueError as err:
        _fail("env_kwargs", _first_line(err))


def _is_int(value: Any) -> bool:
    """A JSON integer: a Python ``int``, not a bool (nor a numpy integer, which ``json`` cannot write)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _check_training(card: dict[str, Any]) -> None:
    training = card["training"]
    if not isinstance(training, Mapping) or sorted(training) != sorted(TRAINING_KEYS):
        keys = sorted(training) if isinstance(training, Mapping) else type(training).__name__
        _fail("training", f"must be an object with exactly the keys {list(TRAINING_KEYS)}, got {keys}")
    objects = training["objects"]
    if not isinstance(objects, (list, tuple)) or not objects:
        _fail("training.objects", "must be a non-empty list of object names")
    for name in objects:
        _text("training.objects", name, NAME_PATTERN.pattern)
    for key in ("env_steps", "seed"):
        if not _is_int(training[key]) or training[key] < 0:
            _fail(f"training.{key}", f"must be an integer >= 0, got {training[key]!r:.100}")
    _text("training.variant", training["variant"], LABEL_PATTERN)


def _check_hyperparameters(card: dict[str, Any]) -> None:
    if not isinstance(card["hyperparameters"], Mapping):
        _fail("hyperparameters", f"must be a JSON object, got {type(card['hyperparameters']).__name__}")
    check_json_value("hyperparameters", card["hyperparameters"])


CHECKS: tuple[Callable[[dict[str, Any]], None], ...] = (
    _check_identity,
    _check_observation,
    _check_env,
    _check_training,
    _check_hyperparameters,
)


def _check(card: dict[str, Any]) -> None:
    for check in CHECKS:
        check(card)


__all__ = [
    "CARD_FILE",
    "CARD_FORMAT",
    "PolicyCard",
    "PolicyCardError",
    "card_beside",
    "check_json_value",
    "check_point_cloud_settings",
]
