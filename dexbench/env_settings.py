"""Env settings: what an env is made with besides its object, as one frozen value with one validator.

An :class:`EnvSettings` is the task family, the collision geometry, the task config (overrides of the family's
:class:`~dexbench.tasks.base.TaskConfig`), the reward type and the hand. It is the currency between the layers:
tracks, evaluation settings, policy cards and the training recipes hold one, and a result file stores its JSON
form (:meth:`EnvSettings.to_json`, the ``gymnasium.make`` kwargs of every env, as ``evaluation.env_kwargs``).
Two settings are equal when they make the same envs: a config given as a dict of overrides equals the same config
given as a :class:`~dexbench.tasks.base.TaskConfig`.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from dexbench.hands import DEFAULT_HAND, get_hand
from dexbench.tasks import DEFAULT_TASK, get_task
from dexbench.tasks.base import REWARD_TYPES, RewardType, TaskConfig
from dexbench_assets.params import COLLISION_MODES, CollisionMode

#: The ``gymnasium.make`` kwargs an :class:`EnvSettings` stands for (besides the id's object and task).
SETTING_KWARGS = ("collision", "config", "reward_type", "hand")
DEFAULT_COLLISION: CollisionMode = "coacd"
DEFAULT_REWARD_TYPE: RewardType = "sparse"


def _plain(value: Any) -> Any:
    """A JSON value from a config override (tuples become lists), deep-copied."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return copy.deepcopy(value)


@dataclass(frozen=True, eq=False)
class EnvSettings:
    """The settings of an env besides its object (defaults: the benchmark's, ``DexRotate`` on CoACD).

    Attributes:
        task: the task family (a name of :data:`dexbench.tasks.TASKS`).
        collision: collision geometry (``coacd`` or ``convex_hull``).
        config: overrides of the family's task config as a dict (JSON), or ``None`` for its defaults; a
            :class:`~dexbench.tasks.base.TaskConfig` given here is stored as its dict.
        reward_type: ``sparse`` or ``dense``.
        hand: the hand (a name of :data:`dexbench.HANDS`).
    """

    task: str = DEFAULT_TASK
    collision: CollisionMode = DEFAULT_COLLISION
    config: Mapping[str, Any] | None = None
    reward_type: RewardType = DEFAULT_REWARD_TYPE
    hand: str = DEFAULT_HAND

    def __post_init__(self) -> None:
        if not isinstance(self.task, str):
            raise ValueError(f"task must be a task name, got {self.task!r:.100}")
        spec = get_task(self.task)  # ValueError naming the valid tasks
        if self.collision not in COLLISION_MODES:
            raise ValueError(f"collision must be one of {', '.join(COLLISION_MODES)}, got {self.collision!r:.100}")
        if self.reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {self.reward_type!r:.100}")
        if not isinstance(self.hand, str):
            raise ValueError(f"hand must be a hand name, got {self.hand!r:.100}")
        get_hand(self.hand)  # ValueError naming the hands
        config = self.config
        if isinstance(config, TaskConfig):
            config = config.to_dict()
        if config is not None:
            try:
                spec.config_class.from_value(config)
            except (TypeError, ValueError) as err:
                raise ValueError(f"config: {str(err).splitlines()[0]}") from None
            config = _plain(config)
        object.__setattr__(self, "config", config)

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any], task: str = DEFAULT_TASK) -> EnvSettings:
        """The settings of ``gymnasium.make`` kwargs (a result's ``env_kwargs``); unknown kwargs are refused."""
        if not isinstance(kwargs, Mapping):
            raise ValueError(f"env kwargs must be a dict of gymnasium.make kwargs, got {type(kwargs).__name__}")
        for key in ("object_name", "task"):
            if key in kwargs:
                raise ValueError(f"env kwargs must not set {key!r}: the env id names it")
        unknown = sorted(set(map(str, kwargs)) - set(SETTING_KWARGS))
        if unknown:
            raise ValueError(f"unknown env setting(s) {unknown}; the env settings are {list(SETTING_KWARGS)}")
        return cls(task=task, **dict(kwargs))

    @property
    def task_config(self) -> TaskConfig:
        """The resolved task config (the family's defaults with :attr:`config`'s overrides)."""
        return get_task(self.task).config_class.from_value(self.config)

    def replace(self, **changes: Any) -> EnvSettings:
        """A copy with ``changes`` (validated)."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """The ``gymnasium.make`` kwargs (JSON): the collision always; the config, reward and hand when set."""
        out: dict[str, Any] = {"collision": self.collision}
        if self.config is not None:
            out["config"] = _plain(self.config)
        if self.reward_type != DEFAULT_REWARD_TYPE:
            out["reward_type"] = self.reward_type
        if self.hand != DEFAULT_HAND:
            out["hand"] = self.hand
        return out

    def make_kwargs(self) -> dict[str, Any]:
        """The kwargs of ``gymnasium.make(<id>, **kwargs)`` for an id of :attr:`task` (a fresh dict)."""
        return self.to_json()

    def env_id(self, object_name: str, version: int | None = None) -> str:
        """The env id of ``object_name`` in this task family (its current version unless ``version``)."""
        return get_task(self.task).env_id(object_name, version)

    def make(self, object_name: str, **kwargs: Any) -> Any:
        """``gymnasium.make`` of ``object_name``'s env with these settings.

        ``kwargs``: further ``gymnasium.make`` kwargs that are not settings (``max_episode_steps``, ``render_mode``).
        """
        import gymnasium as gym

        import dexbench  # noqa: F401  (registers the ids)

        return gym.make(self.env_id(object_name), **self.make_kwargs(), **kwargs)

    def _key(self) -> tuple[Any, ...]:
        config = json.dumps(self.task_config.to_dict(), sort_keys=True)
        return (self.task, self.collision, config, self.reward_type, self.hand)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, EnvSettings) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def describe(self) -> str:
        """One line for messages: the non-default settings."""
        return ", ".join(f"{k}={json.dumps(v)}" for k, v in self.to_json().items())


__all__ = ["DEFAULT_COLLISION", "DEFAULT_REWARD_TYPE", "SETTING_KWARGS", "EnvSettings"]
