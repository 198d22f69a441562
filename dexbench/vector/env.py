"""``DexHandVectorEnv``: N sub-envs of a task family in one process, as a gymnasium ``VectorEnv``.

This is the API layer (seeds, per-sub-env RNGs, object choice, autoreset modes, time limits, rewards, infos,
``call``/``get_attr``, rendering); the simulation runs on a backend (:mod:`dexbench.backends`), ``cpu`` by
default: MuJoCo 4's ``mujoco.batch`` over thread lanes.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dexbench import scene
from dexbench.backends import DEFAULT_BACKEND, backend_class, check_backend
from dexbench.backends.base import SimBackend, backend_options
from dexbench.checks import is_int
from dexbench.envs.hand_env import check_registered, check_render_args
from dexbench.envs.multi import OBJECT_SAMPLINGS, ObjectSampling
from dexbench.geometry import CollisionMode, check_collision_mode, prepare_geometries
from dexbench.hands import DEFAULT_HAND, get_hand
from dexbench.layout import observation_layout
from dexbench.objects import get_object, objects_of
from dexbench.rotations import quat_angle
from dexbench.scene_cache import ObjectSim, object_sim
from dexbench.tasks import DEFAULT_TASK, TaskSpec, get_task
from dexbench.tasks.base import (
    RESET_OPTIONS,
    RewardType,
    TaskConfig,
    action_space,
    check_reward_type,
    observation_space,
)
from dexbench.vector import observe
from dexbench.vector.options import actions_of, objects_option, reset_mask_of, seeds_of

#: Keys ``reset(options=...)`` of the vector env accepts: the single env's, plus ``reset_mask``.
VECTOR_RESET_OPTIONS = ("reset_mask", *RESET_OPTIONS)


class DexHandVectorEnv(VectorEnv):
    """N sub-envs of one task family stepped together on a simulation backend.

    Sub-env ``i`` behaves exactly as a ``gymnasium.make`` env of the same id (time limit included) would in a
    ``SyncVectorEnv``: same spaces (``batch_space`` of the single env's), observations, rewards and infos. On
    the ``cpu`` backend it is also the same trajectory bit for bit for the same seed and actions, at any
    ``nthread`` (each backend states its promise: :attr:`dexbench.backends.base.SimBackend.bit_exact`).

    Args:
        num_envs: number of sub-envs N.
        object_name: one object for every sub-env, or a list of N names (sub-env ``i`` runs ``object_name[i]``).
        objects: instead of ``object_name``: a split (``"train"``, ``"test"``, ``"all"``) or a list of names;
            every reset draws each sub-env's object as ``DexHandMultiEnv`` does (its own RNG).
        object_sampling: with ``objects``: ``"uniform"`` or ``"round_robin"`` (per sub-env, restarting at the
            first object when that sub-env gets a seed).
        task, collision, reward_type, config, render_mode, width, height, hand: as :class:`DexHandEnv`.
        max_episode_steps: steps after which a sub-env's episode is truncated (default: the task's episode
            length; ``None``: never).
        nthread: threads (default: all CPUs, at most N); results do not depend on it. On ``cpu``: each object
            in use has one ``mujoco.batch.Batch`` (row ``i`` = sub-env ``i``); one object for all sub-envs runs
            on ``nthread`` threads (MuJoCo's pool), several are spread over ``nthread`` lanes. Memory: a batch
            copies its model (~13 MB); batches of objects no sub-env runs are kept up to 8.
        autoreset_mode: ``"NextStep"`` (gymnasium's default: the step after an episode ends resets that
            sub-env and returns its first observation, reward 0, no termination), ``"SameStep"`` (the ending
            step resets at once and returns the first observation; the last one is in ``infos["final_obs"]``
            with ``infos["final_info"]``, as SB3 needs) or ``"Disabled"`` (reset ended sub-envs yourself).
        backend: the simulation backend (:data:`dexbench.backends.BACKENDS`): ``"cpu"`` (default) or ``"warp"``
            (MuJoCo Warp; needs the ``warp`` extra).
        backend_options: keyword options of the backend (``warp``: ``device``, ``nconmax``, ``njmax``, ...);
            an option the backend does not take is refused naming the ones it does.

    ``reset(seed=..., options=...)``: ``seed`` is ``None``, an int (sub-env ``i`` gets ``seed + i``) or a list
    of N ints/None; ``options["reset_mask"]`` (bool array (N,)) resets only those sub-envs (the others keep
    their state and RNG; their entries of the returned observation are unchanged); ``options["object"]``
    (multi-object envs) is one name for every reset sub-env or a list of N names/None.

    Infos (from ``reset`` and ``step``), each with its ``_key`` mask: ``is_success`` (bool), ``rotation_error``
    (float, rad), ``dropped`` (bool), ``object`` (object array of names). ``SameStep`` adds ``final_obs``
    (object array of the ended sub-envs' last observation dicts) and ``final_info`` (the infos above of the
    ended sub-envs). Actions with NaN/inf raise ``ValueError`` naming the (sub-env, joint) entries.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        object_name: str | Sequence[str] | None = None,
        objects: str | Sequence[str] | None = None,
        object_sampling: ObjectSampling = "uniform",
        collision: CollisionMode = "coacd",
        reward_type: RewardType = "sparse",
        config: TaskConfig | dict[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 256,
        height: int = 256,
        max_episode_steps: int | None | str = "task",
        nthread: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        task: str | TaskSpec = DEFAULT_TASK,
        backend: str = DEFAULT_BACKEND,
        backend_options: Mapping[str, Any] | None = None,
        hand: str = DEFAULT_HAND,
        _registered: Mapping[str, Any] | None = None,
    ) -> None:
        self.task = get_task(task)
        self.hand = get_hand(hand)
        actual = {"object_name": object_name, "objects": objects, "task": self.task.name, "version": self.task.version}
        instead = f"DexHandVectorEnv(num_envs, object_name=..., objects=..., task={self.task.name!r})"
        check_registered(_registered, {k: v for k, v in actual.items() if v is not None}, instead)
        if max_episode_steps == "task":
            max_episode_steps = self.task.max_episode_steps
        self._check_args(num_envs, object_sampling, max_episode_steps)
        check_reward_type(reward_type)
        check_render_args(render_mode, width, height, self.metadata["render_modes"])
        check_collision_mode(collision)
        check_backend(backend)
        self.num_envs = int(num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.config = self.task.config(config)
        self.collision, self.reward_type, self.render_mode = collision, reward_type, render_mode
        self.width, self.height = int(width), int(height)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.objects, self.object_sampling = self._object_choices(objects), object_sampling
        self._fixed = self._fixed_objects(object_name, objects)
        prepare_geometries(sorted(set(self._fixed or self.objects or ())), collision)  # cold cache: up front, a bar
        self._sims: dict[str, ObjectSim] = {}
        for name in self._fixed or self.objects[:1]:
            self._sim(name)  # fixed objects compile up front (bad assets fail here); a pool's on first draw
        self.single_observation_space = observation_space(observation_layout(self.hand.joints)[-1].stop)
        self.single_action_space = action_space(self.hand.action_dim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.backend: SimBackend = self._make_backend(backend, nthread, backend_options)
        n = self.num_envs
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._next_index = np.zeros(n, dtype=np.int64)
        self._current: list[str] = list(self._fixed) if self._fixed else [self.objects[0]] * n
        self._started = np.zeros(n, dtype=bool)  # reset at least once (its state is in the backend)
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._renderers: dict[str, mujoco.Renderer] = {}

    # ------------------------------------------------------------------------------------------ setup
    @staticmethod
    def _check_args(num_envs: int, sampling: str, max_steps: int | None) -> None:
        if not is_int(num_envs) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if sampling not in OBJECT_SAMPLINGS:
            raise ValueError(f"object_sampling must be one of {OBJECT_SAMPLINGS}, got {sampling!r}")
        if max_steps is not None and (not is_int(max_steps) or int(max_steps) < 1):
            raise ValueError(f"max_episode_steps must be None or an int >= 1, got {max_steps!r}")

    @staticmethod
    def _object_choices(objects: str | Sequence[str] | None) -> tuple[str, ...] | None:
        if objects is None:
            return None
        names = objects_of(objects if isinstance(objects, str) else list(objects))
        if not names:
            raise ValueError("objects must name at least one object")
        return names

    def _fixed_objects(self, object_name: str | Sequence[str] | None, objects: Any) -> list[str] | None:
        if object_name is not None and objects is not None:
            raise ValueError("pass object_name (fixed objects) or objects (drawn at reset), not both")
        if objects is not None:
            return None
        if object_name is None:
            object_name = "cube"
        names = [object_name] * self.num_envs if isinstance(object_name, str) else list(object_name)
        if len(names) != self.num_envs:
            raise ValueError(f"object_name as a list must have num_envs={self.num_envs} names, got {len(names)}")
        return [get_object(name).name for name in names]

    def _sim(self, name: str) -> ObjectSim:
        sim = self._sims.get(name)
        if sim is None:
            sim = object_sim(name, self.collision, self.config.spawn_clearance, hand=self.hand)
            hand = next(iter(self._sims.values()), sim)
            same = sim.slices == hand.slices and np.array_equal(sim.ctrl_center, hand.ctrl_center)
            if not (same and np.array_equal(sim.ctrl_half, hand.ctrl_half)):
                raise RuntimeError(f"{name}: its scene's hand differs from {hand.name}'s (state slices or controls)")
            self._sims[name] = sim
        return sim

    def _make_backend(self, backend: str, nthread: int | None, options: Mapping[str, Any] | None) -> SimBackend:
        if nthread is None:
            nthread = os.cpu_count() or 1
        if not is_int(nthread) or nthread < 1:
            raise ValueError(f"nthread must be None or an int >= 1, got {nthread!r}")
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"backend_options must be a dict or None, got {type(options).__name__}")
        self.nthread = min(int(nthread), self.num_envs)
        one_object = self._fixed is not None and len(set(self._fixed)) == 1
        cls = backend_class(backend)
        accepted = backend_options(cls)
        unknown = sorted(set(options or {}) - set(accepted), key=str)
        if unknown:
            raise ValueError(f"backend {backend!r} takes no option(s) {unknown}; its options: {accepted}")
        made = cls(self.num_envs, self.task, self.config, self.nthread, one_object, **dict(options or {}))
        made.plan([self._sim(name) for name in dict.fromkeys(self._fixed or self.objects)])
        return made

    # ------------------------------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset the sub-envs (all, or those of ``options["reset_mask"]``); see the class doc for ``seed``."""
        if self.closed:
            raise RuntimeError(f"reset() on a closed {type(self).__name__}")
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict or None, got {type(options).__name__}")
        options = dict(options or {})
        unknown = sorted(set(options) - set(VECTOR_RESET_OPTIONS), key=str)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(VECTOR_RESET_OPTIONS)}")
        mask = reset_mask_of(options, self.num_envs)
        seeds = seeds_of(seed, self.num_envs)
        chosen = objects_option(options.get("object"), self.objects, self.num_envs)
        ids = np.flatnonzero(mask)
        for i in ids.tolist():
            self._seed_sub_env(i, seeds[i])
        self._plan_resets(ids, chosen)
        self.backend.run(mask, np.zeros(self.num_envs, dtype=bool), self._rngs)
        self._elapsed[ids] = 0
        self._autoreset[ids] = False
        self._started[ids] = True
        obs, height = self.backend.observe()
        return obs, self._infos(obs, height, mask)

    def _seed_sub_env(self, i: int, seed: int | None) -> None:
        """Seed sub-env ``i``'s RNG as ``gym.Env.reset(seed=...)`` does (unseeded: fresh entropy once)."""
        if seed is not None:
            self._rngs[i] = seeding.np_random(seed)[0]
            self._next_index[i] = 0
        elif self._rngs[i] is None:
            self._rngs[i] = seeding.np_random()[0]

    def _plan_resets(self, ids: np.ndarray, chosen: Sequence[str | None]) -> None:
        """Pick each resetting sub-env's object (as ``DexHandMultiEnv``) and hand it to the backend."""
        for i in ids.tolist():
            if self._fixed is not None:
                name = self._fixed[i]
            elif chosen[i] is not None:
                name = chosen[i]
            elif self.object_sampling == "uniform":
                name = self.objects[int(self._rngs[i].integers(len(self.objects)))]
            else:
                name = self.objects[int(self._next_index[i]) % len(self.objects)]
                self._next_index[i] += 1
            self._current[i] = name
            self.backend.assign(i, self._sim(name))

    # ------------------------------------------------------------------------------------------ step
    def step(
        self, actions: np.ndarray
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env (``NextStep``: the ones whose episode ended are reset instead)."""
        if self.closed:
            raise RuntimeError(f"step() on a closed {type(self).__name__}")
        a = actions_of(actions, self.num_envs, self.hand.action_dim)
        if not self._started.all():
            raise RuntimeError(f"sub-envs {np.flatnonzero(~self._started).tolist()} were never reset: call reset()")
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            ended = np.flatnonzero(self._autoreset).tolist()
            raise RuntimeError(f"sub-envs {ended} ended; reset them with options={{'reset_mask': mask}} first")
        resetting = np.zeros(self.num_envs, dtype=bool)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = self._autoreset.copy()
            self._plan_resets(np.flatnonzero(resetting), [None] * self.num_envs)
        stepping = ~resetting
        hand = next(iter(self._sims.values()))  # every scene has the same hand (checked in _sim)
        self.backend.write_controls(hand.ctrl(a), stepping)
        self.backend.run(resetting, stepping, self._rngs)
        obs, height = self.backend.observe()
        angle = observe.rotation_error(obs["achieved_goal"], obs["desired_goal"])
        success = self.task.success(angle, self.config)
        rewards = np.where(stepping, self.task.reward(success, angle, self.reward_type), 0.0)
        self._elapsed = np.where(stepping, self._elapsed + 1, 0)
        terminated = np.zeros(self.num_envs, dtype=bool)
        limit = self.max_episode_steps
        truncated = stepping & (self._elapsed >= limit) if limit is not None else terminated.copy()
        infos = self._infos(obs, height, None, angle, success)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            final_info = self._infos(obs, height, done, angle, success)
            obs, infos = self._reset_same_step(obs, final_info, done)
        else:
            self._autoreset = done
        return obs, rewards, terminated, truncated, infos

    def _reset_same_step(
        self, obs: dict[str, np.ndarray], final_info: dict[str, Any], done: np.ndarray
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """``SameStep``: keep the ended sub-envs' last observation and info, reset them, return the new ones."""
        ids = np.flatnonzero(done)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in ids:
            final_obs[i] = observe.single_obs(obs, int(i))
        for i in ids.tolist():
            self._seed_sub_env(i, None)
        self._plan_resets(ids, [None] * self.num_envs)
        self.backend.run(done, np.zeros(self.num_envs, dtype=bool), self._rngs)
        self._elapsed[ids] = 0
        self._autoreset[:] = False
        obs, height = self.backend.observe()
        infos = self._infos(obs, height, None)
        infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
        return obs, infos

    # ------------------------------------------------------------------------------------- observation
    def _infos(
        self,
        obs: dict[str, np.ndarray],
        height: np.ndarray,
        mask: np.ndarray | None,
        angle: np.ndarray | None = None,
        success: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """Vector infos of ``obs``; ``angle`` and ``success`` when the caller has them already (``step``)."""
        if angle is None:
            angle = observe.rotation_error(obs["achieved_goal"], obs["desired_goal"])
        if success is None:
            success = self.task.success(angle, self.config)
        return observe.batch_infos(angle, success, height, self._current, self.config.drop_height, mask)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> np.ndarray:
        """Reward for (batches of) achieved and desired quaternions, as ``DexHandEnv.compute_reward`` (HER)."""
        angle = quat_angle(achieved_goal, desired_goal)
        return self.task.reward(self.task.success(angle, self.config), angle, self.reward_type)

    # ------------------------------------------------------------------------------------------ access
    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """One result per sub-env, as ``SyncVectorEnv.call``.

        ``object_name`` is each sub-env's object; other names are this env's attributes or methods
        (``compute_reward``, ``reward_type``, ...), called once per sub-env.
        """
        if name == "object_name":
            return self.sub_env_objects
        value = getattr(self, name)
        return tuple(value(*args, **kwargs) if callable(value) else value for _ in range(self.num_envs))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """``call(name)`` for an attribute (as ``SyncVectorEnv.get_attr``)."""
        return self.call(name)

    @property
    def sub_env_objects(self) -> tuple[str, ...]:
        """Each sub-env's current object (before its first reset: its fixed object, or the pool's first)."""
        return tuple(self._current)

    def sub_env_sim(self, index: int) -> ObjectSim:
        """The scene facts (control map, state slices, spawn frame) of sub-env ``index``'s current object."""
        return self._sim(self._current[index])

    @property
    def goals(self) -> np.ndarray:
        """Each sub-env's goal quaternion (N, 4), a copy."""
        return np.array(self.backend.goals)

    def get_model(self, index: int) -> mujoco.MjModel:
        """The compiled model sub-env ``index`` runs on (shared: never mutate it)."""
        return self._sims[self._object_of(index)].model

    def get_data(self, index: int) -> mujoco.MjData:
        """A fresh MjData with sub-env ``index``'s state and ``mj_forward`` run on it (render, inspect)."""
        self._object_of(index)
        return self.backend.get_data(int(index))

    def _object_of(self, index: int) -> str:
        if not 0 <= int(index) < self.num_envs:
            raise IndexError(f"sub-env index must be in [0, {self.num_envs}), got {index}")
        if not self._started[int(index)]:
            raise RuntimeError(f"sub-env {index} has not been reset yet")
        return self._current[int(index)]

    # ------------------------------------------------------------------------------------------ render
    def render(self) -> tuple[np.ndarray, ...] | None:
        """RGB images of every sub-env (``render_mode="rgb_array"``), as ``SyncVectorEnv.render``."""
        if self.render_mode is None:
            return None
        return tuple(self.render_sub_env(i) for i in range(self.num_envs))

    def render_sub_env(self, index: int, camera: str = "default") -> np.ndarray:
        """An RGB image (height, width, 3) of sub-env ``index``, from a camera of ``scene.CAMERAS``."""
        view = scene.render_camera(camera, self.hand)
        name = self._object_of(index)
        renderer = self._renderers.get(name)
        if renderer is None:
            renderer = self._renderers[name] = mujoco.Renderer(self._sims[name].model, self.height, self.width)
        renderer.update_scene(self.get_data(index), camera=view)
        return renderer.render()

    def close_extras(self, **kwargs: Any) -> None:
        """Free the backend (threads, simulations) and the renderers."""
        self.backend.close()
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()


#: The rotate task's vector env under its name before task families (the same class).
DexRotateVectorEnv = DexHandVectorEnv
