"""The evaluation protocol's fixed numbers (one place): episodes, steps, episode seeds and the statistics.

A result names its protocol version; the bootstrap (method, level, replicates, seed) is the protocol's, not the
submitter's, and validation checks it against :data:`PROTOCOLS`. A result also names its leaderboard track
(:data:`TRACKS`, default :data:`DEFAULT_TRACK`): a track ranks the results evaluated with its episodes, steps
and env settings (:func:`is_default_protocol`).
"""

from __future__ import annotations

import copy
import zlib
from typing import Any

from dexbench.objects import LITE_TRAIN_OBJECTS, SPLITS

#: The protocol version written into new results.
PROTOCOL_VERSION = 1
#: Episodes per object for each training run (the paper: 425 = 85 x 5 and 145 = 29 x 5 episodes).
DEFAULT_EPISODES = 5
#: Control steps per episode (the env's time limit).
DEFAULT_MAX_STEPS = 100
#: The benchmark's env settings: ``gymnasium.make`` kwargs of every evaluation env.
DEFAULT_ENV_KWARGS: dict[str, Any] = {"collision": "coacd"}
#: Per protocol version: the bootstrap of every aggregate (rliable's stratified bootstrap over runs per object).
PROTOCOLS: dict[int, dict[str, Any]] = {
    1: {
        "bootstrap": {"method": "stratified_over_runs_per_object", "reps": 2000, "level": 0.95, "seed": 0},
        "episode_seeds": "crc32(object:episode)",
        "success": "last_step",
    },
}
BOOTSTRAP: dict[str, Any] = PROTOCOLS[PROTOCOL_VERSION]["bootstrap"]
#: The Lite track's env settings: the original's collision (convex hull of the whole mesh: no CoACD to prepare)
#: and a short turn of 0.3-0.5 rad from yaw 0, the goal range a DDPG+HER learner solves within its budget.
LITE_ENV_KWARGS: dict[str, Any] = {
    "collision": "convex_hull", "config": {"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.3, 0.5]},
}  # fmt: skip
#: The original's geometry (every object one mesh geom, which MuJoCo collides by its convex hull), on which the
#: paper's numbers were measured: the full protocol's episodes and steps on it are the ``hull`` track.
HULL_ENV_KWARGS: dict[str, Any] = {"collision": "convex_hull"}
#: Leaderboard tracks by name: what each one ranks (its episodes per object, steps and env settings, the task
#: families and splits it ranks) and, where it has them, its training rules: the objects a ranked run may train
#: on (``training_objects``) and its env-step budget (``max_training_env_steps``, per run, every env step the
#: policy and any pre-trained part of it saw). ``train_split`` is the split of a method's training objects, whose
#: result gives the table's train column and generalisation gap. ``mujoco``: the engine its reference numbers
#: come from. ``version`` names the track's definition: changing any value of a track is a new version (full
#: v2: its engine moved from mujoco 4.0.1 to 4.1.0, where its references were re-run on env v2).
TRACKS: dict[str, dict[str, Any]] = {
    "full": dict(title="full protocol", version=2, episodes=DEFAULT_EPISODES, max_steps=DEFAULT_MAX_STEPS,
                 env_kwargs=DEFAULT_ENV_KWARGS, tasks=None, ranked_splits=("train", "test", "all"),
                 train_split="train", training_objects=None, max_training_env_steps=None, mujoco="4.1.0"),
    "hull": dict(title="original geometry (convex hull)", version=1, episodes=DEFAULT_EPISODES,
                 max_steps=DEFAULT_MAX_STEPS, env_kwargs=HULL_ENV_KWARGS, tasks=None,
                 ranked_splits=("train", "test", "all"), train_split="train", training_objects=None,
                 max_training_env_steps=None, mujoco="4.1.0"),
    "lite": dict(title="Lite", version=1, episodes=DEFAULT_EPISODES, max_steps=DEFAULT_MAX_STEPS,
                 env_kwargs=LITE_ENV_KWARGS, tasks=("rotate",), ranked_splits=("test", "lite"), train_split="lite",
                 training_objects=LITE_TRAIN_OBJECTS, max_training_env_steps=100_000, mujoco="4.1.0"),
}  # fmt: skip
#: The track of a result that names none.
DEFAULT_TRACK = "full"
#: The engine the full track's numbers come from (each track names its own, ``TRACKS[name]["mujoco"]``). A result
#: reproduces a ranked entry exactly only with the same MuJoCo version and the same prepared assets; the
#: leaderboard says so next to every result run on another.
PROTOCOL_MUJOCO = TRACKS["full"]["mujoco"]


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


def track_offers(track: str, family: str) -> bool:
    """Whether ``track`` has a table for task ``family``."""
    tasks = TRACKS[track]["tasks"]
    return tasks is None or family in tasks


def track_for(env_kwargs: dict[str, Any], family: str) -> str:
    """The track whose env settings are exactly ``env_kwargs`` (collision included) and that ranks ``family``.

    ``dexbench eval`` without ``--track`` puts a result in the track it was run on: a policy card of the
    original's geometry lands in ``hull``, not unranked in ``full``. Settings of no track: :data:`DEFAULT_TRACK`.
    """
    for name, spec in TRACKS.items():
        if spec["env_kwargs"] == env_kwargs and track_offers(name, family):
            return name
    return DEFAULT_TRACK


def training_issues(track: str, training_objects: str | list[str], env_steps: list[int]) -> list[str]:
    """Why a method's declared training does not fit ``track``'s rules (empty when it fits).

    ``training_objects``: a split name, ``none`` or object names; ``env_steps``: each run's training env steps.
    """
    spec, out = TRACKS[track], []
    allowed = spec["training_objects"]
    if allowed is not None and training_objects != "none":
        names = SPLITS[training_objects] if isinstance(training_objects, str) else training_objects
        extra = sorted(set(names) - set(allowed))
        if extra:
            shown = ", ".join(extra[:3]) + (f" and {len(extra) - 3} more" if len(extra) > 3 else "")
            out.append(f"trained on {shown}, outside the {track} track's {len(allowed)} training objects")
    budget = spec["max_training_env_steps"]
    if budget is not None and any(steps > budget for steps in env_steps):
        out.append(f"a run trained {max(env_steps):,} env steps (the {track} track allows {budget:,})")
    return out


def is_default_protocol(episodes: int, max_steps: int, env_kwargs: dict[str, Any], track: str = DEFAULT_TRACK) -> bool:
    """Whether an evaluation used the track's episodes, steps and env settings (its ranked table)."""
    spec = TRACKS[track]
    return episodes == spec["episodes"] and max_steps == spec["max_steps"] and env_kwargs == spec["env_kwargs"]
