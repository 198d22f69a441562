"""The evaluation protocol's fixed numbers (one place): episodes, steps, episode seeds and the statistics.

A result names its protocol version; the bootstrap (method, level, replicates, seed) is the protocol's, not the
submitter's, and validation checks it against :data:`PROTOCOLS`. A result also names its leaderboard track
(:data:`TRACKS`, default :data:`DEFAULT_TRACK`): a track ranks the results evaluated with its episodes, steps
and env settings (:meth:`Track.admits`).
"""

from __future__ import annotations

import copy
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from dexbench.env_settings import EnvSettings
from dexbench.objects import LITE_TRAIN_OBJECTS, SPLITS
from dexbench.tasks import rotate

#: The protocol version written into new results.
PROTOCOL_VERSION = 1
#: Episodes per object for each training run (the paper: 425 = 85 x 5 and 145 = 29 x 5 episodes).
DEFAULT_EPISODES = 5
#: Control steps per episode (the env's time limit).
DEFAULT_MAX_STEPS = 100
#: Per protocol version: the bootstrap of every aggregate (rliable's stratified bootstrap over runs per object).
PROTOCOLS: dict[int, dict[str, Any]] = {
    1: {
        "bootstrap": {"method": "stratified_over_runs_per_object", "reps": 2000, "level": 0.95, "seed": 0},
        "episode_seeds": "crc32(object:episode)",
        "success": "last_step",
    },
}
BOOTSTRAP: dict[str, Any] = PROTOCOLS[PROTOCOL_VERSION]["bootstrap"]
#: The Lite track's env-step budget per run (version 2; version 1 allowed 100,000).
LITE_MAX_TRAINING_ENV_STEPS = 500_000
#: The benchmark's env settings: every evaluation env's unless its track says otherwise (CoACD collision).
DEFAULT_ENV = EnvSettings()
#: The Lite track's version-1 env settings: the original's collision (convex hull of the whole mesh: no CoACD to
#: prepare) and a short turn of 0.3-0.5 rad from yaw 0 (``rotate.EASY``), which a DDPG+HER learner solves within
#: its budget, but which a random policy reaches at some step in a quarter of the episodes.
LITE1_ENV = EnvSettings(task="rotate", collision="convex_hull", config=rotate.EASY)
#: The Lite track's current env settings (version 2): a goal 0.4-0.8 rad either way from yaw 0
#: (``rotate.EITHER_WAY``), on the original's collision.
LITE2_ENV = EnvSettings(task="rotate", collision="convex_hull", config=rotate.EITHER_WAY)
#: The original's geometry (every object one mesh geom, which MuJoCo collides by its convex hull), on which the
#: paper's numbers were measured: the full protocol's episodes and steps on it are the ``hull`` track.
HULL_ENV = EnvSettings(collision="convex_hull")


@dataclass(frozen=True)
class TrackVersion:
    """A past definition of a track: its results are listed as superseded, never ranked."""

    version: int
    env: EnvSettings
    max_training_env_steps: int | None


@dataclass(frozen=True)
class Track:
    """A leaderboard track: what it ranks, how it evaluates and what training it admits (one frozen value).

    Attributes:
        name: the track's key in :data:`TRACKS` (a result's ``track``).
        title: its heading on the leaderboard.
        version: its definition's version; changing any value below is a new version (``past`` keeps the old).
        episodes, max_steps: episodes per object and run, steps per episode.
        env: the env settings of every evaluation env (its task: the family they are given for; on a track of
            several families, :meth:`env_for` gives another family the same collision and defaults).
        tasks: the task families it ranks (``None``: every family).
        ranked_splits: the splits it ranks; ``train_split`` gives the tables' train column (generalisation gap).
        training_objects: the objects a ranked run may train on (``None``: any).
        max_training_env_steps: a ranked run's env-step budget, every env step the policy and any pre-trained
            part of it saw (``None``: no budget).
        mujoco: the engine its reference numbers come from (a result on another does not reproduce them exactly).
        past: its earlier definitions (:class:`TrackVersion`).
    """

    name: str
    title: str
    version: int
    episodes: int
    max_steps: int
    env: EnvSettings
    tasks: tuple[str, ...] | None
    ranked_splits: tuple[str, ...]
    train_split: str
    training_objects: tuple[str, ...] | None
    max_training_env_steps: int | None
    mujoco: str
    past: tuple[TrackVersion, ...] = ()

    def offers(self, family: str) -> bool:
        """Whether the track has a table for task ``family``."""
        return self.tasks is None or family in self.tasks

    def env_for(self, family: str, version: int | None = None) -> EnvSettings:
        """The env settings of family ``family``'s evaluation envs (of past ``version``, else the current one)."""
        env = self.env if version is None else next(p.env for p in self.past if p.version == version)
        return env if family == env.task else env.replace(task=family)

    def admits(self, episodes: int, max_steps: int, env: EnvSettings) -> bool:
        """Whether an evaluation used the track's episodes, steps and env settings (its ranked table)."""
        same = self.offers(env.task) and env == self.env_for(env.task)
        return same and episodes == self.episodes and max_steps == self.max_steps

    def superseded_by(self, env: EnvSettings) -> int | None:
        """The past version whose env settings ``env`` are (its results are superseded), else ``None``."""
        if not self.offers(env.task) or env == self.env_for(env.task):
            return None
        return next((p.version for p in self.past if env == self.env_for(env.task, p.version)), None)

    def training_issues(self, training_objects: str | list[str], env_steps: list[int]) -> list[str]:
        """Why a method's declared training does not fit the track's rules (empty when it fits).

        ``training_objects``: a split name, ``none`` or object names; ``env_steps``: each run's training env steps.
        """
        out = []
        allowed = self.training_objects
        if allowed is not None and training_objects != "none":
            names = SPLITS[training_objects] if isinstance(training_objects, str) else training_objects
            extra = sorted(set(names) - set(allowed))
            if extra:
                shown = ", ".join(extra[:3]) + (f" and {len(extra) - 3} more" if len(extra) > 3 else "")
                out.append(f"trained on {shown}, outside the {self.name} track's {len(allowed)} training objects")
        budget = self.max_training_env_steps
        if budget is not None and any(steps > budget for steps in env_steps):
            out.append(f"a run trained {max(env_steps):,} env steps (the {self.name} track allows {budget:,})")
        return out


#: Leaderboard tracks by name (full v2: its engine moved from mujoco 4.0.1 to 4.1.0, where its references were re-run
#: on env v2; Lite v2: goals 0.4-0.8 rad either way from yaw 0, and a 500k env-step budget).
TRACKS: Mapping[str, Track] = MappingProxyType(
    {
        "full": Track(
            "full",
            "full protocol",
            2,
            DEFAULT_EPISODES,
            DEFAULT_MAX_STEPS,
            DEFAULT_ENV,
            None,
            ("train", "test", "all"),
            "train",
            None,
            None,
            "4.1.0",
        ),
        "hull": Track(
            "hull",
            "original geometry (convex hull)",
            1,
            DEFAULT_EPISODES,
            DEFAULT_MAX_STEPS,
            HULL_ENV,
            None,
            ("train", "test", "all"),
            "train",
            None,
            None,
            "4.1.0",
        ),
        "lite": Track(
            "lite",
            "Lite",
            2,
            DEFAULT_EPISODES,
            DEFAULT_MAX_STEPS,
            LITE2_ENV,
            ("rotate",),
            ("test", "lite"),
            "lite",
            LITE_TRAIN_OBJECTS,
            LITE_MAX_TRAINING_ENV_STEPS,
            "4.1.0",
            past=(TrackVersion(1, LITE1_ENV, 100_000),),
        ),
    }
)
#: The track of a result that names none.
DEFAULT_TRACK = "full"
#: The engine the full track's numbers come from (each track names its own, ``TRACKS[name].mujoco``). A result
#: reproduces a ranked entry exactly only with the same MuJoCo version and the same prepared assets; the
#: leaderboard says so next to every result run on another.
PROTOCOL_MUJOCO = TRACKS["full"].mujoco


def episode_seed(object_name: str, episode: int) -> int:
    """Seed of ``env.reset`` for episode ``episode`` on ``object_name``: the same for every run and policy."""
    return zlib.crc32(f"{object_name}:{int(episode)}".encode()) & 0x7FFFFFFF


def episode_seeds(object_name: str, episodes: int) -> list[int]:
    """The fixed reset seeds of one object's episodes."""
    return [episode_seed(object_name, e) for e in range(episodes)]


def policy_seed(run: int, object_name: str) -> int:
    """Seed handed to a policy factory for run ``run`` on ``object_name`` (stable across machines)."""
    return zlib.crc32(f"run{int(run)}:{object_name}".encode())


def protocol_record(version: int = PROTOCOL_VERSION) -> dict[str, Any]:
    """The ``protocol`` block of a result file."""
    return copy.deepcopy({"version": version, **PROTOCOLS[version]})  # never hand out the protocol's own dicts


def track_for(env: EnvSettings) -> str:
    """The track whose env settings (current or past) ``env`` are and that ranks its family.

    ``dexbench eval`` without ``--track`` puts a result in the track it was run on: a policy card of the
    original's geometry lands in ``hull``, not unranked in ``full``; one of a past track version's settings in that
    track (superseded). Settings of no track: :data:`DEFAULT_TRACK`.
    """
    for name, track in TRACKS.items():
        versions = [None, *(past.version for past in track.past)]
        if track.offers(env.task) and any(env == track.env_for(env.task, v) for v in versions):
            return name  # a past version's settings land there too, listed as superseded
    return DEFAULT_TRACK
