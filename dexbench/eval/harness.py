"""The evaluation harness: R training runs (one policy each), each on every object for E fixed-seed episodes.

Work is split into units (run, object). Each unit runs in a fresh env; episode ``e`` on an object is reset
with the protocol's fixed seed (:func:`~dexbench.eval.protocol.episode_seed`) whatever the run, and a policy
factory gets a seed of the run and object. Results therefore do not depend on how many processes run the
units (``jobs``) or in which order they finish. Success = success at the last step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dexbench.checks import is_int
from dexbench.eval.card import COLLISION_MODES, OBSERVATIONS, ObservationType, PolicyCard, check_point_cloud_settings
from dexbench.eval.policy import Policy, PolicyError, check_policy, load_policy_factory, resolve_policy_spec
from dexbench.eval.progress import Progress, fingerprint
from dexbench.eval.protocol import (
    DEFAULT_ENV_KWARGS,
    DEFAULT_EPISODES,
    DEFAULT_MAX_STEPS,
    PROTOCOL_VERSION,
    episode_seeds,
    policy_seed,
)
from dexbench.eval.provenance import asset_sha256, engine_record, policy_identity
from dexbench.eval.workers import (
    DEFAULT_STEP_TIMEOUT,
    LOAD_TIMEOUT_FACTOR,
    MAX_STEP_TIMEOUT,
    STEP_WATCH,
    StepTimeout,
    run_in_workers,
)
from dexbench.tasks import DEFAULT_TASK, TASKS, get_task
from dexbench_assets.params import CollisionMode

#: A policy as :func:`evaluate` takes it: a spec string (any ``jobs``) or a policy object (``jobs=1``).
PolicyLike = str | Policy
MAX_EPISODES = 10_000
RESERVED_ENV_KWARGS = ("collision", "max_episode_steps", "render_mode")
#: ``gymnasium.make`` kwargs an evaluation env takes besides the reserved ones (all of ``DexHandEnv``'s but the
#: object and the task, which the harness sets per unit).
ENV_KWARGS = ("reward_type", "config", "width", "height")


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


def check_env_kwargs(env_kwargs: Mapping[str, Any], task: str) -> None:
    """Refuse env kwargs an evaluation env cannot take: the object and task (set per unit), unknown ones, bad values."""
    from dexbench.envs.hand_env import check_reward_type

    for key in ("object_name", "task"):
        if key in env_kwargs:
            raise ValueError(
                f"env_kwargs must not set {key!r}: the harness sets it for every unit (the objects "
                "and the task are evaluation settings)"
            )
    unknown = sorted(set(map(str, env_kwargs)) - set(ENV_KWARGS) - set(RESERVED_ENV_KWARGS))
    if unknown:
        raise ValueError(f"env_kwargs: unknown env kwarg(s) {unknown}; an evaluation env takes {list(ENV_KWARGS)}")
    try:
        if "reward_type" in env_kwargs:
            check_reward_type(env_kwargs["reward_type"])
        get_task(task).config_class.from_value(env_kwargs.get("config"))
        for key in ("width", "height"):
            if key in env_kwargs and (not is_int(env_kwargs[key]) or not 1 <= env_kwargs[key] <= 8192):
                raise ValueError(f"{key} must be an integer in [1, 8192], got {env_kwargs[key]!r:.40}")
    except (TypeError, ValueError) as err:
        raise ValueError(f"env_kwargs: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None


def make_eval_env(object_name: str, settings: EvalSettings) -> gym.Env:
    """The env one unit runs in: the task's ``<prefix>-<object>-v<N>`` (+ point clouds if asked)."""
    import dexbench  # noqa: F401  (registers ids in worker processes)

    env = gym.make(settings.env_id(object_name), max_episode_steps=settings.max_steps, **settings.make_kwargs())
    if settings.observation == "point_cloud":
        env = _point_cloud_wrapper(env, settings.point_cloud)
    return env


def _point_cloud_wrapper(env: gym.Env, cloud: dict[str, Any] | None) -> gym.Env:
    from dexbench.wrappers import point_cloud

    if hasattr(point_cloud, "PointCloudSettings"):
        settings = point_cloud.PointCloudSettings.from_dict(cloud) if cloud else point_cloud.PointCloudSettings()
        return point_cloud.PointCloudObservation(env, settings=settings)
    return point_cloud.PointCloudObservation(env, **(cloud or {}))  # an env version before PointCloudSettings


def policy_label(policy: PolicyLike) -> str:
    """How a run's policy is named in messages and results."""
    return policy if isinstance(policy, str) else f"<in-memory {type(policy).__name__}>"


def make_policy(policy: PolicyLike, env: Any, run: int, object_name: str) -> Policy:
    """The policy of one unit: a factory call for a spec, the object itself otherwise."""
    if not isinstance(policy, str):
        return check_policy(policy, policy_label(policy))
    factory = load_policy_factory(policy)
    made = guarded(
        policy, "its factory", factory, env.observation_space, env.action_space, policy_seed(run, object_name)
    )
    return check_policy(made, policy)


def guarded(label: str, what: str, fn: Callable[..., Any], *args: Any) -> Any:
    """Call a policy's code under the per-step time limit; anything it raises becomes a one-line PolicyError.

    Any exception, ``SystemExit`` and other ``BaseException`` subclasses included (Ctrl-C excepted), so a policy
    never ends the evaluation as if it had finished.
    """
    try:
        with STEP_WATCH.call(LOAD_TIMEOUT_FACTOR if what == "its factory" else 1.0):
            return fn(*args)
    except PolicyError:
        raise
    except StepTimeout:
        raise PolicyError(
            f"policy {label!r}: {what} took longer than {STEP_WATCH.limit:g} s (the per-step time "
            "limit, dexbench eval --step-timeout)"
        ) from None
    except KeyboardInterrupt:
        raise
    except BaseException as err:  # noqa: BLE001 - see the docstring
        text = _first_line(err)
        raise PolicyError(f"policy {label!r}: {what} raised {type(err).__name__}({text})") from None


def _first_line(err: BaseException) -> str:
    try:
        text = str(err)
    except Exception:  # noqa: BLE001 - an exception whose __str__ raises
        return ""
    return text.splitlines()[0][:200] if text else ""


def checked_action(label: str, action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as float64 clipped to the action space's [-1, 1]; refuse what is not a real, finite array.

    Refused: a wrong shape, complex or non-numeric values, values beyond float64 (``10**400``), NaN/inf (the
    benchmark's rule), and objects whose conversion raises. A finite value outside [-1, 1] is clipped here, as
    the env clips it, so a huge finite value (``1e308``) is never turned into an infinity by the float32 cast.
    """
    try:
        raw = np.asarray(action)
        if raw.dtype.kind == "c":
            raise PolicyError(f"policy {label!r} returned a complex action; actions are real numbers")
        if raw.dtype.kind not in "biuf":
            raw = np.asarray(action, dtype=np.float64)
        if raw.dtype.kind == "b":
            raise PolicyError(f"policy {label!r} returned a boolean action; actions are real numbers in [-1, 1]")
        values = raw.astype(np.float64)
    except PolicyError:
        raise
    except OverflowError:
        raise PolicyError(f"policy {label!r} returned action values too large for a float64") from None
    except (Exception, RecursionError) as err:  # noqa: BLE001 - a policy's __array__ may raise anything
        raise PolicyError(
            f"policy {label!r} returned a non-numeric action ({type(err).__name__}: {_first_line(err)})"
        ) from None
    if values.shape != shape:
        raise PolicyError(f"policy {label!r} returned an action of shape {values.shape}, expected {shape}")
    bad = np.flatnonzero(~np.isfinite(values.reshape(-1)))
    if bad.size:
        raise PolicyError(
            f"policy {label!r} returned non-finite action values (NaN/inf) at indices {bad.tolist()[:10]}"
        )
    return np.clip(values, -1.0, 1.0)


def evaluate_unit(policy: PolicyLike, run: int, object_name: str, settings: EvalSettings) -> dict[str, Any]:
    """Run ``settings.episodes`` episodes of one run on one object; raw counts and final errors.

    A policy with ``act_batch`` runs the episodes side by side, one batched call per step for all of them: as
    the sub-envs of one :class:`~dexbench.DexHandVectorEnv` of the task when it is available, else in
    lockstep over one env per episode (the same calls, the same results). Others run the episodes one after
    the other in a single env. The choice depends only on the policy, never on ``jobs``.
    """
    label, seeds = policy_label(policy), episode_seeds(object_name, settings.episodes)
    envs = [make_eval_env(object_name, settings) for _ in seeds]
    try:
        agent = make_policy(policy, envs[0], run, object_name)
        if not callable(getattr(agent, "act_batch", None)):
            episodes = [_episode(agent, envs[0], seed, settings.max_steps, label) for seed in seeds]
        elif vector_env_class() is not None:
            episodes = _vector_episodes(agent, object_name, settings, seeds, label)
        else:
            episodes = _batched_episodes(agent, LockstepEnvs(envs), seeds, label)
        digest = asset_sha256(envs[0])
    finally:
        for env in envs:
            env.close()
    return {**_unit_record(run, settings.episodes, episodes), "asset_sha256": digest}


def vector_env_class() -> Any:
    """``DexHandVectorEnv``, or ``None`` when the batched backend cannot be imported."""
    try:
        from dexbench import DexHandVectorEnv
    except ImportError:
        return None
    return DexHandVectorEnv


class LockstepEnvs:
    """One env per episode stepped together: the vector env's interface (``Disabled`` autoreset) in Python."""

    def __init__(self, envs: list[gym.Env]) -> None:
        self.envs = envs
        self.single_action_space = envs[0].action_space

    @staticmethod
    def _stack(items: list[Any]) -> Any:
        if isinstance(items[0], dict):
            return {k: np.stack([item[k] for item in items]) for k in items[0]}
        return np.stack(items)

    def reset(self, seed: list[int]) -> tuple[Any, dict[str, np.ndarray]]:
        """Reset env ``i`` with ``seed[i]``."""
        results = [env.reset(seed=s) for env, s in zip(self.envs, seed, strict=True)]
        return self._stack([r[0] for r in results]), self._infos([r[1] for r in results])

    def step(self, actions: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step every env with its row of ``actions``."""
        results = [env.step(a) for env, a in zip(self.envs, actions, strict=True)]
        return (
            self._stack([r[0] for r in results]),
            np.array([r[1] for r in results]),
            np.array([r[2] for r in results]),
            np.array([r[3] for r in results]),
            self._infos([r[4] for r in results]),
        )

    @staticmethod
    def _infos(infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
        keys = ("is_success", "dropped", "rotation_error")
        return {k: np.array([info[k] for info in infos]) for k in keys if k in infos[0]}


def _vector_episodes(
    agent: Policy, object_name: str, settings: EvalSettings, seeds: list[int], label: str
) -> list[tuple[bool, bool, bool, float]]:
    vec = vector_env_class()(
        num_envs=len(seeds),
        task=settings.task,
        object_name=object_name,
        max_episode_steps=settings.max_steps,
        nthread=1,
        autoreset_mode="Disabled",
        **settings.make_kwargs(),
    )
    if settings.observation == "point_cloud":
        from dexbench.vector.point_cloud import BatchedPointCloudObservation

        vec = BatchedPointCloudObservation(vec, settings=settings.point_cloud)
    try:
        return _batched_episodes(agent, vec, seeds, label)
    finally:
        vec.close()


def _batched_episodes(agent: Policy, vec: Any, seeds: list[int], label: str) -> list[tuple[bool, bool, bool, float]]:
    """All episodes of a unit at once: sub-env ``i`` is reset with ``seeds[i]``, one ``act_batch`` per step."""
    obs, info = vec.reset(seed=seeds)
    guarded(label, "reset()", agent.reset)
    n = len(seeds)
    any_success, dropped, done = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    while not done.all():
        actions = checked_action(
            label, guarded(label, "act_batch()", agent.act_batch, obs), (n, *vec.single_action_space.shape)
        )
        obs, _, terminated, truncated, info = vec.step(actions.astype(vec.single_action_space.dtype))
        any_success |= info["is_success"].astype(bool)
        dropped |= info["dropped"].astype(bool)
        done |= terminated | truncated
    return [
        (bool(info["is_success"][i]), bool(any_success[i]), bool(dropped[i]), float(info["rotation_error"][i]))
        for i in range(n)
    ]


def _unit_record(run: int, n_episodes: int, episodes: list[tuple[bool, bool, bool, float]]) -> dict[str, Any]:
    return {
        "run": int(run),
        "episodes": n_episodes,
        "successes": sum(e[0] for e in episodes),
        "successes_any_step": sum(e[1] for e in episodes),
        "drops": sum(e[2] for e in episodes),
        "final_rotation_error": [e[3] for e in episodes],
    }


def _episode(agent: Policy, env: gym.Env, seed: int, max_steps: int, label: str) -> tuple[bool, bool, bool, float]:
    obs, info = env.reset(seed=seed)
    guarded(label, "reset()", agent.reset)
    any_success = dropped = False
    for _ in range(max_steps):
        action = checked_action(label, guarded(label, "act()", agent.act, obs), env.action_space.shape)
        obs, _, terminated, truncated, info = env.step(action.astype(env.action_space.dtype))
        any_success |= bool(info["is_success"])
        dropped |= bool(info["dropped"])
        if terminated or truncated:
            break
    return bool(info["is_success"]), any_success, dropped, float(info["rotation_error"])


def preflight(policies: Sequence[PolicyLike], object_name: str, settings: EvalSettings) -> None:
    """Load every run's policy and take one action on ``object_name``: fail before any long work."""
    env = make_eval_env(object_name, settings)
    try:
        obs, _ = env.reset(seed=episode_seeds(object_name, 1)[0])
        for run, policy in enumerate(policies):
            agent = make_policy(policy, env, run, object_name)
            label = policy_label(policy)
            guarded(label, "reset()", agent.reset)
            checked_action(label, guarded(label, "act()", agent.act, obs), env.action_space.shape)
    finally:
        env.close()


def evaluate(
    policies: PolicyLike | Sequence[PolicyLike],
    objects: str | Sequence[str],
    settings: EvalSettings = EvalSettings(),
    jobs: int = 1,
    progress: Callable[[int, int], None] | bool = False,
    progress_file: str | Path | None = None,
    *,
    isolate: bool | None = None,
    step_timeout: float | None = DEFAULT_STEP_TIMEOUT,
    trust_policy_code: bool = False,
) -> list[dict[str, Any]]:
    """Evaluate each run's policy on ``objects``; one record per object with its per-run units, in order.

    ``policies``: one policy or one per training run; spec strings (see :mod:`dexbench.eval.policy`) or, with
    ``jobs=1``, policy objects. ``objects``: object names (one name is one object). ``progress=True`` shows a
    tqdm bar; a callable gets ``(done, total)``. ``progress_file``: finished units are saved there and skipped
    by a re-run with the same fingerprint (spec strings only).

    ``isolate``: run the policies in worker processes (default: when ``jobs > 1``; ``dexbench eval`` always
    does), where a lost worker is detected (its unit is retried once) and a hung policy is killed.
    ``step_timeout``: seconds one policy call may take (``None``: no limit; in this process the limit needs
    the main thread and only interrupts Python code). ``trust_policy_code``: allow policy files whose loading runs
    code from them (:mod:`dexbench.eval.policy`, "Trust"); off, only weights-only checkpoints and built-ins load.
    """
    from dexbench.eval.policy import trust_policy_code as trusting

    with trusting(trust_policy_code):
        return _evaluate(policies, objects, settings, jobs, progress, progress_file, isolate, step_timeout)


def _evaluate(
    policies: PolicyLike | Sequence[PolicyLike],
    objects: str | Sequence[str],
    settings: EvalSettings,
    jobs: int,
    progress: Callable[[int, int], None] | bool,
    progress_file: str | Path | None,
    isolate: bool | None,
    step_timeout: float | None,
) -> list[dict[str, Any]]:
    runs = [policies] if isinstance(policies, str) or not isinstance(policies, Sequence) else list(policies)
    runs = [resolve_policy_spec(p) if isinstance(p, str) else p for p in runs]  # a checkpoint folder: its model
    objects = [objects] if isinstance(objects, str) else list(objects)
    _check_request(runs, objects, jobs, step_timeout)
    isolate = jobs > 1 if isolate is None else bool(isolate)
    in_memory = any(not isinstance(p, str) for p in runs)
    if isolate and in_memory:
        raise ValueError("in-memory policy objects run in this process; pass 'module:factory' specs to isolate them")
    for policy in runs:
        if isinstance(policy, str):
            load_policy_factory(policy)  # fail fast on a bad spec
    key = fingerprint(evaluation_identity(runs, objects, settings))
    store = Progress(
        None if in_memory or progress_file is None else Path(progress_file),
        key,
        checker=lambda name, unit: unit_problem(name, unit, len(runs), objects, settings),
    )
    units = [(run, name) for name in objects for run in range(len(runs))]
    todo = [(r, n) for r, n in units if f"{r}/{n}" not in store.units]
    report = _reporter(progress, len(units), len(units) - len(todo))
    try:
        for (run, name), unit in _run_units(runs, objects[0], todo, settings, jobs, isolate, step_timeout):
            store.add(f"{run}/{name}", unit)
            report(f"run {run} on {name}: {unit['successes']}/{unit['episodes']} successes")
    finally:
        report(close=True)
    return [_object_record(name, settings, [store.units[f"{r}/{name}"] for r in range(len(runs))]) for name in objects]


def evaluation_identity(runs: list[PolicyLike], objects: list[str], settings: EvalSettings) -> dict[str, Any]:
    """Everything a unit's result depends on (the resume fingerprint hashes it).

    The policies (spec and the digest of every file each reads: model, card, normaliser, factory code), the
    objects, the settings, the protocol, the env id and version, the dexbench, MuJoCo and asset pipeline
    versions. Each unit also records its object's asset digest, which the result compares.
    """
    return {
        "runs": [policy_identity(p) for p in runs],
        "objects": list(objects),
        "settings": settings.to_dict(),
        "protocol": PROTOCOL_VERSION,
        "env": settings.env_id(objects[0]),
        "engine": engine_record(),
    }


def _object_record(name: str, settings: EvalSettings, units: list[dict[str, Any]]) -> dict[str, Any]:
    digests = sorted({str(u.get("asset_sha256")) for u in units})
    if len(digests) > 1:
        raise RuntimeError(
            f"the units of {name!r} were evaluated on different prepared assets ({digests}); the "
            "asset cache changed during the evaluation: delete the progress file and re-run"
        )
    return {
        "object": name,
        "env_id": settings.env_id(name),
        "episode_seeds": episode_seeds(name, settings.episodes),
        "asset_sha256": units[0].get("asset_sha256"),
        "runs": [{k: v for k, v in u.items() if k != "asset_sha256"} for u in units],
    }


#: The keys of a unit record, as :func:`evaluate_unit` writes it.
UNIT_KEYS = frozenset(
    ["run", "episodes", "successes", "successes_any_step", "drops", "final_rotation_error", "asset_sha256"]
)


def unit_problem(name: str, unit: Any, n_runs: int, objects: list[str], settings: EvalSettings) -> str | None:
    """Why a saved unit ``"<run>/<object>"`` is not one this harness wrote for this evaluation (``None``: it is)."""
    run_text, _, obj = name.partition("/")
    if not run_text.isdigit() or int(run_text) >= n_runs or obj not in objects:
        return "not a unit of this evaluation"
    if not isinstance(unit, dict) or set(unit) != UNIT_KEYS:
        return f"keys must be {sorted(UNIT_KEYS)}"
    counts = [unit[k] for k in ("run", "episodes", "successes", "successes_any_step", "drops")]
    if not all(is_int(v) and v >= 0 for v in counts) or unit["run"] != int(run_text):
        return "counts must be integers >= 0 and run its run"
    if unit["episodes"] != settings.episodes or max(counts[2:]) > settings.episodes:
        return f"counts of {unit['episodes']} episodes, expected at most {settings.episodes}"
    errors = unit["final_rotation_error"]
    if (
        not isinstance(errors, list)
        or len(errors) != settings.episodes
        or not all(isinstance(e, float) and 0.0 <= e <= math.pi + 1e-9 for e in errors)
    ):
        return f"final_rotation_error must be {settings.episodes} angles in [0, pi]"
    config = get_task(settings.task).config_class.from_value(settings.env_kwargs.get("config"))
    successes = int(np.sum(get_task(settings.task).success(np.array(errors), config)))
    if unit["successes"] != successes or unit["successes"] > unit["successes_any_step"]:
        return "success counts do not match the final errors"
    digest = unit["asset_sha256"]
    if digest is not None and (not isinstance(digest, str) or len(digest) != 64):
        return "asset_sha256 must be a sha256 hex digest or null"
    return None


def _check_request(runs: list[PolicyLike], objects: list[str], jobs: int, step_timeout: float | None) -> None:
    if not runs:
        raise ValueError("give at least one policy (one per training run)")
    if not objects:
        raise ValueError("give at least one object")
    if not all(isinstance(o, str) for o in objects):
        raise ValueError(f"objects must be object names (strings), got {objects!r:.100}")
    if len(set(objects)) != len(objects):
        raise ValueError(f"objects must be distinct, got {list(objects)}")
    if not is_int(jobs) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if jobs > 1 and any(not isinstance(p, str) for p in runs):
        raise ValueError("in-memory policy objects run with jobs=1; pass a 'module:factory' spec for jobs > 1")
    if step_timeout is not None and (
        isinstance(step_timeout, bool)
        or not isinstance(step_timeout, (int, float))
        or not 0 < step_timeout <= MAX_STEP_TIMEOUT
    ):
        raise ValueError(f"step_timeout must be None or seconds in (0, {MAX_STEP_TIMEOUT:g}], got {step_timeout!r}")


def _reporter(progress: Callable[[int, int], None] | bool, total: int, done: int) -> Callable[..., None]:
    """``progress=True``: a tqdm bar on a terminal; off one (a log file, a CI job), one line per finished unit."""
    import sys

    bar, lines = None, False
    if progress is True:
        if sys.stderr.isatty():
            from tqdm.auto import tqdm

            bar = tqdm(total=total, initial=done, desc="dexbench eval", unit="unit")
        else:  # every redraw of a bar would be a line: say what finished instead
            lines = True
    count = [done]

    def report(what: str = "", close: bool = False) -> None:
        if close:
            if bar is not None:
                bar.close()
            return
        count[0] += 1
        if bar is not None:
            bar.update(1)
        elif lines:
            print(f"dexbench eval: {count[0]}/{total} units done ({what})", file=sys.stderr, flush=True)
        elif callable(progress):
            progress(count[0], total)

    return report


def _run_units(
    runs: list[PolicyLike],
    first: str,
    todo: list[tuple[int, str]],
    settings: EvalSettings,
    jobs: int,
    isolate: bool,
    step_timeout: float | None,
) -> Iterator[tuple[tuple[int, str], dict[str, Any]]]:
    """Yield ``((run, object), unit)`` as units finish, after a preflight on ``first`` (one action per run).

    In this process, or on ``jobs`` worker processes (:func:`~dexbench.eval.workers.run_in_workers`).
    """
    if not isolate:
        with STEP_WATCH.alarms(step_timeout):
            preflight(runs, first, settings)
            for run, name in todo:
                yield (run, name), evaluate_unit(runs[run], run, name, settings)
        return
    from dexbench.eval.policy import code_is_trusted

    trusted = code_is_trusted()  # the opt-in travels with each task: workers come from a long-lived forkserver
    tasks: list[tuple[Any, Any]] = [("preflight", (trusted, "preflight", runs, first, settings))]
    tasks += [((run, name), (trusted, "unit", runs[run], run, name, settings)) for run, name in todo]

    def label(key: Any) -> str:
        if key == "preflight":
            return f"preflight on {first!r}"
        return f"run {key[0]} ({policy_label(runs[key[0]])}) on {key[1]!r}"

    for key, unit in run_in_workers(_task, tasks, jobs, step_timeout, label):
        if key != "preflight":
            yield key, unit


def _task(task: tuple[Any, ...]) -> Any:
    """What a worker runs: the preflight, or one unit (under the caller's ``--trust-policy-code``)."""
    from dexbench.eval.policy import trust_policy_code

    trusted, kind, *args = task
    with trust_policy_code(trusted):
        return preflight(*args) if kind == "preflight" else evaluate_unit(*args)
