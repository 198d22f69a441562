"""Evaluation settings: the frozen value every evaluation runs under, and the env each unit builds from it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from dexbench.checks import is_int
from dexbench.env_settings import EnvSettings
from dexbench.eval.card import OBSERVATIONS, ObservationType, PolicyCard, check_point_cloud_settings
from dexbench.eval.protocol import DEFAULT_ENV, DEFAULT_EPISODES, DEFAULT_MAX_STEPS, Track

MAX_EPISODES = 10_000


@dataclass(frozen=True)
class EvalSettings:
    """Evaluation settings (defaults: the protocol's, :mod:`dexbench.eval.protocol`).

    Attributes:
        episodes: episodes per object for each run (fixed per-object reset seeds).
        max_steps: steps per episode.
        env: the env settings of every env (task family, collision, task config, reward, hand); a result whose
            settings are not its track's is not ranked.
        observation: ``state`` or ``point_cloud`` (adds :class:`~dexbench.PointCloudObservation`).
        point_cloud: the point-cloud settings (``PointCloudSettings.to_dict()``) with ``point_cloud``;
            ``None``: the wrapper's defaults.
    """

    episodes: int = DEFAULT_EPISODES
    max_steps: int = DEFAULT_MAX_STEPS
    env: EnvSettings = DEFAULT_ENV
    observation: ObservationType = "state"
    point_cloud: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.env, EnvSettings):
            kind = type(self.env).__name__
            raise ValueError(f"env must be an EnvSettings (dexbench.EnvSettings), got {kind}")
        for name, value in (("episodes", self.episodes), ("max_steps", self.max_steps)):
            if not is_int(value) or not 1 <= value <= MAX_EPISODES:
                raise ValueError(f"{name} must be an integer in [1, {MAX_EPISODES}], got {value!r}")
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {self.observation!r}")
        if self.point_cloud is not None:
            if self.observation != "point_cloud":
                raise ValueError("point_cloud settings need observation='point_cloud'")
            check_point_cloud_settings(self.point_cloud)

    @property
    def task(self) -> str:
        """The task family of every env (``env.task``)."""
        return self.env.task

    @property
    def collision(self) -> str:
        """The collision geometry of every env (``env.collision``)."""
        return self.env.collision

    @classmethod
    def for_track(cls, track: Track, family: str, **settings: Any) -> EvalSettings:
        """The settings of ``track``'s ranked table for task ``family`` (``settings`` replace any of them)."""
        values = {"episodes": track.episodes, "max_steps": track.max_steps, "env": track.env_for(family)}
        return cls(**{**values, **settings})

    @classmethod
    def from_card(cls, card: PolicyCard, **overrides: Any) -> EvalSettings:
        """Settings for a trained policy: its env settings (task if stated), observation and cloud settings."""
        values = {"env": card.env, "observation": card.observation, "point_cloud": card.point_cloud}
        return cls(**{**values, **overrides})

    def replace(self, **changes: Any) -> EvalSettings:
        """A copy with ``changes`` (validated)."""
        return dataclasses.replace(self, **changes)

    def env_id(self, object_name: str) -> str:
        """The id of the evaluation env of ``object_name``: ``<task id prefix>-<object>-v<task version>``."""
        return self.env.env_id(object_name)

    def make_kwargs(self) -> dict[str, Any]:
        """The ``gymnasium.make`` kwargs of every env (recorded in the result)."""
        return self.env.make_kwargs()

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "task": self.task,
            "episodes": self.episodes,
            "max_steps": self.max_steps,
            "env_kwargs": self.env.to_json(),
            "observation": self.observation,
            "point_cloud": self.point_cloud,
        }


def make_eval_env(object_name: str, settings: EvalSettings) -> gym.Env:
    """The env one unit runs in: the task's ``<prefix>-<object>-v<N>`` (+ point clouds if asked)."""
    env = settings.env.make(object_name, max_episode_steps=settings.max_steps)
    if settings.observation == "point_cloud":
        env = _point_cloud_wrapper(env, settings.point_cloud)
    return env


def _point_cloud_wrapper(env: gym.Env, cloud: dict[str, Any] | None) -> gym.Env:
    from dexbench.wrappers.point_cloud import PointCloudObservation, PointCloudSettings

    settings = PointCloudSettings.from_dict(cloud) if cloud else PointCloudSettings()
    return PointCloudObservation(env, settings=settings)


#: The protocol's settings (what :func:`dexbench.eval.evaluate` uses by default).
DEFAULT_SETTINGS = EvalSettings()

__all__ = ["DEFAULT_SETTINGS", "MAX_EPISODES", "EvalSettings", "make_eval_env"]
