"""Evaluation settings: the frozen value every evaluation runs under, and the env each unit builds from it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from dexbench.checks import is_int
from dexbench.eval.card import COLLISION_MODES, OBSERVATIONS, ObservationType, PolicyCard, check_point_cloud_settings
from dexbench.eval.env_kwargs import ENV_KWARGS, RESERVED_ENV_KWARGS, check_env_kwargs
from dexbench.eval.protocol import DEFAULT_ENV_KWARGS, DEFAULT_EPISODES, DEFAULT_MAX_STEPS
from dexbench.tasks import DEFAULT_TASK, TASKS, get_task
from dexbench_assets.params import CollisionMode

MAX_EPISODES = 10_000


@dataclass(frozen=True)
class EvalSettings:
    """Evaluation settings (defaults: the protocol's, :mod:`dexbench.eval.protocol`).

    Attributes:
        task: the task family of every env (a name of :data:`dexbench.tasks.TASKS`).
        episodes: episodes per object for each run (fixed per-object reset seeds).
        max_steps: steps per episode.
        collision: collision geometry of the envs.
        observation: ``state`` or ``point_cloud`` (adds :class:`~dexbench.PointCloudObservation`).
        point_cloud: the point-cloud settings (``PointCloudSettings.to_dict()``) with ``point_cloud``;
            ``None``: the wrapper's defaults.
        env_kwargs: further ``gymnasium.make`` kwargs of every env (e.g. ``reward_type``); results with any are
            not ranked.
    """

    episodes: int = DEFAULT_EPISODES
    max_steps: int = DEFAULT_MAX_STEPS
    task: str = DEFAULT_TASK
    collision: CollisionMode = DEFAULT_ENV_KWARGS["collision"]
    observation: ObservationType = "state"
    point_cloud: dict[str, Any] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.env_kwargs is None:
            object.__setattr__(self, "env_kwargs", {})
        if not isinstance(self.env_kwargs, Mapping):
            kind = type(self.env_kwargs).__name__
            raise ValueError(f"env_kwargs must be a dict of gymnasium.make kwargs, got {kind}")
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))
        if not isinstance(self.task, str):
            raise ValueError(f"task must be a task name {list(TASKS)}, got {self.task!r:.100}")
        get_task(self.task)  # ValueError naming the valid tasks
        for name, value in (("episodes", self.episodes), ("max_steps", self.max_steps)):
            if not is_int(value) or not 1 <= value <= MAX_EPISODES:
                raise ValueError(f"{name} must be an integer in [1, {MAX_EPISODES}], got {value!r}")
        if self.collision not in COLLISION_MODES:
            raise ValueError(f"collision must be one of {COLLISION_MODES}, got {self.collision!r}")
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {self.observation!r}")
        if self.point_cloud is not None:
            if self.observation != "point_cloud":
                raise ValueError("point_cloud settings need observation='point_cloud'")
            check_point_cloud_settings(self.point_cloud)
        clash = sorted(set(self.env_kwargs) & set(RESERVED_ENV_KWARGS))
        if clash:
            raise ValueError(f"env_kwargs must not set {clash}: they are evaluation settings")
        check_env_kwargs(self.env_kwargs, self.task)

    @classmethod
    def from_card(cls, card: PolicyCard, **overrides: Any) -> EvalSettings:
        """Settings for a trained policy: its task (if stated), observation, cloud settings and env kwargs."""
        env_kwargs = {k: v for k, v in card.env_kwargs.items() if k != "collision"}
        values = {
            "collision": card.collision,
            "observation": card.observation,
            "point_cloud": card.point_cloud,
            "env_kwargs": env_kwargs,
            **({"task": card.task} if card.task else {}),
        }
        return cls(**{**values, **overrides})

    def env_id(self, object_name: str) -> str:
        """The id of the evaluation env of ``object_name``: ``<task id prefix>-<object>-v<task version>``."""
        return get_task(self.task).env_id(object_name)

    def make_kwargs(self) -> dict[str, Any]:
        """The ``gymnasium.make`` kwargs of every env (recorded in the result)."""
        return {"collision": self.collision, **self.env_kwargs}

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "task": self.task,
            "episodes": self.episodes,
            "max_steps": self.max_steps,
            "collision": self.collision,
            "observation": self.observation,
            "point_cloud": self.point_cloud,
            "env_kwargs": dict(self.env_kwargs),
        }


def make_eval_env(object_name: str, settings: EvalSettings) -> gym.Env:
    """The env one unit runs in: the task's ``<prefix>-<object>-v<N>`` (+ point clouds if asked)."""
    import dexbench  # noqa: F401  (registers ids in worker processes)

    env = gym.make(settings.env_id(object_name), max_episode_steps=settings.max_steps, **settings.make_kwargs())
    if settings.observation == "point_cloud":
        env = _point_cloud_wrapper(env, settings.point_cloud)
    return env


def _point_cloud_wrapper(env: gym.Env, cloud: dict[str, Any] | None) -> gym.Env:
    from dexbench.wrappers.point_cloud import PointCloudObservation, PointCloudSettings

    settings = PointCloudSettings.from_dict(cloud) if cloud else PointCloudSettings()
    return PointCloudObservation(env, settings=settings)


#: The protocol's settings (what :func:`dexbench.eval.evaluate` uses by default).
DEFAULT_SETTINGS = EvalSettings()

__all__ = [
    "DEFAULT_SETTINGS",
    "ENV_KWARGS",
    "MAX_EPISODES",
    "RESERVED_ENV_KWARGS",
    "EvalSettings",
    "check_env_kwargs",
    "make_eval_env",
]
