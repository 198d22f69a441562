"""``DexRotateVectorEnv``: N DexRotate sub-envs in one process on MuJoCo 4's ``mujoco.batch``."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dexbench import scene
from dexbench.batched import observe, pool
from dexbench.batched.options import actions_of, objects_option, reset_mask_of, seeds_of
from dexbench.batched.pool import SimPool, copy_rows
from dexbench.batched.reset import Mapper, in_turn, reset_rows
from dexbench.batched.sims import ObjectSim, load_object_sim
from dexbench.checks import is_int
from dexbench.envs.config import RewardType, RotateConfig
from dexbench.envs.multi import OBJECT_SAMPLINGS, ObjectSampling
from dexbench.envs.rotate import ACTION_DIM, REWARD_TYPES, DexRotateEnv
from dexbench.geometry import CollisionMode, check_collision_mode
from dexbench.layout import GOAL_DIM, OBS_DIM
from dexbench.objects import get_object, objects_of
from dexbench.rotations import quat_angle

#: One unit of thread-pool work: an object, its sub-envs to reset, its sub-envs to step (sorted ids).
WorkItem = tuple[str, np.ndarray, np.ndarray]
_NO_ROWS = np.zeros(0, dtype=np.int32)


class DexRotateVectorEnv(VectorEnv):
    """N DexRotate sub-envs stepped together on ``mujoco.batch`` batches over a thread pool.

    Sub-env ``i`` behaves exactly as a ``gymnasium.make`` DexRotate env (time limit included) would in a
    ``SyncVectorEnv``: same spaces, observations, rewards and infos, and the same trajectory bit for bit for
    the same seed and actions, at any ``nthread``.

    Args:
        num_envs: number of sub-envs N.
        object_name: one object for every sub-env, or a list of N names (sub-env ``i`` runs ``object_name[i]``).
        objects: instead of ``object_name``: a split (``"train"``, ``"test"``, ``"all"``) or a list of names;
            every reset draws each sub-env's object as ``DexRotateMultiEnv`` does (its own RNG).
        object_sampling: with ``objects``: ``"uniform"`` or ``"round_robin"`` (per sub-env, restarting at the
            first object when that sub-env gets a seed).
        collision, reward_type, config, render_mode, width, height: as :class:`DexRotateEnv`.
        max_episode_steps: steps after which a sub-env's episode is truncated (``None``: never).
        nthread: threads (default: all CPUs, at most N); results do not depend on it. Each object in use has
            one ``mujoco.batch.Batch`` (row ``i`` = sub-env ``i``). With one object for all sub-envs, its batch
            runs on ``nthread`` threads (MuJoCo's pool); with several, the objects' single-threaded batches are
            spread over ``nthread`` lanes (threads; batch calls release the GIL), largest groups first. Memory:
            a batch copies its model (~13 MB); batches of objects no sub-env runs are kept up to 8.
        autoreset_mode: ``"NextStep"`` (gymnasium's default: the step after an episode ends resets that
            sub-env and returns its first observation, reward 0, no termination), ``"SameStep"`` (the ending
            step resets at once and returns the first observation; the last one is in ``infos["final_obs"]``
            with ``infos["final_info"]``, as SB3 needs) or ``"Disabled"`` (reset ended sub-envs yourself).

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
        config: RotateConfig | dict[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 256,
        height: int = 256,
        max_episode_steps: int | None = 100,
        nthread: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        self._check_args(num_envs, reward_type, render_mode, object_sampling, max_episode_steps)
        check_collision_mode(collision)
        for name, value in (("width", width), ("height", height)):
            if not is_int(value) or not 1 <= value <= 8192:
                raise ValueError(f"{name} must be an integer number of pixels in [1, 8192], got {value!r}")
        self.num_envs = int(num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.config = RotateConfig.from_value(config)
        self.collision, self.reward_type, self.render_mode = collision, reward_type, render_mode
        self.width, self.height = int(width), int(height)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.objects, self.object_sampling = self._object_pool(objects), object_sampling
        self._fixed = self._fixed_objects(object_name, objects)
        self._sims: dict[str, ObjectSim] = {}
        for name in self._fixed or self.objects[:1]:
            self._sim(name)  # fixed objects compile up front (bad assets fail here); a pool's on first draw
        self._make_spaces()
        self._make_pool(nthread)
        n = self.num_envs
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._next_index = np.zeros(n, dtype=np.int64)
        self._goals = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n, 1))
        self._current: list[str] = list(self._fixed) if self._fixed else [self.objects[0]] * n
        self._started = np.zeros(n, dtype=bool)  # reset at least once (its state is in a batch)
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._renderers: dict[str, mujoco.Renderer] = {}

    # ------------------------------------------------------------------------------------------ setup
    @staticmethod
    def _check_args(
        num_envs: int, reward_type: str, render_mode: str | None, sampling: str, max_steps: int | None
    ) -> None:
        if not is_int(num_envs) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
        if render_mode is not None and render_mode not in DexRotateEnv.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {DexRotateEnv.metadata['render_modes']}")
        if sampling not in OBJECT_SAMPLINGS:
            raise ValueError(f"object_sampling must be one of {OBJECT_SAMPLINGS}, got {sampling!r}")
        if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) < 1):
            raise ValueError(f"max_episode_steps must be None or an int >= 1, got {max_steps!r}")

    @staticmethod
    def _object_pool(objects: str | Sequence[str] | None) -> tuple[str, ...] | None:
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
            sim = load_object_sim(name, self.collision, self.config.spawn_clearance)
            hand = next(iter(self._sims.values()), sim)
            same = sim.slices == hand.slices and np.array_equal(sim.ctrl_center, hand.ctrl_center)
            if not (same and np.array_equal(sim.ctrl_half, hand.ctrl_half)):
                raise RuntimeError(f"{name}: its scene's hand differs from {hand.name}'s (state slices or controls)")
            self._sims[name] = sim
        return sim

    def _make_spaces(self) -> None:
        inf = np.inf
        self.single_observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-inf, inf, (OBS_DIM,), np.float64),
                "achieved_goal": spaces.Box(-inf, inf, (GOAL_DIM,), np.float64),
                "desired_goal": spaces.Box(-inf, inf, (GOAL_DIM,), np.float64),
            }
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def _make_pool(self, nthread: int | None) -> None:
        if nthread is None:
            nthread = os.cpu_count() or 1
        if not is_int(nthread) or nthread < 1:
            raise ValueError(f"nthread must be None or an int >= 1, got {nthread!r}")
        self.nthread = min(int(nthread), self.num_envs)
        # one object: its batch's own pool runs all rows; several: single-threaded batches on our lanes (a
        # batch's pool spin-waits for its threads, wasted CPU when a call has fewer rows than threads)
        one_object = self._fixed is not None and len(set(self._fixed)) == 1
        self._sim_pool = SimPool(self.num_envs, self.nthread if one_object else 1, keep_idle=pool.KEEP_IDLE)
        self._executor = ThreadPoolExecutor(self.nthread - 1, "dexbench-vec") if self.nthread > 1 else None
        self._unit_seconds: dict[str, float] = {}  # measured seconds per substep row, per object (scheduling)

    def _items(self, resetting: np.ndarray, stepping: np.ndarray) -> list[WorkItem]:
        """Per object in use: its sub-envs to reset and to step."""
        groups = self._sim_pool.groups()
        if not resetting.any() and stepping.all():
            return [(name, _NO_ROWS, rows) for name, rows in groups.items()]
        items = []
        for name, rows in groups.items():
            reset, step = rows[resetting[rows]], rows[stepping[rows]]
            if reset.size or step.size:
                items.append((name, reset, step))
        return items

    def _run(self, items: list[WorkItem]) -> None:
        """Run the work items: one object on this thread (its batch's pool), several spread over lanes.

        Several objects: ``nthread`` lanes (this thread is lane 0) take items from one queue, the costliest
        first (longest-processing-time order, by each object's measured seconds per substep row), so a lane
        that finishes early takes the next item and the lanes end together. Which lane runs an item does not
        change its result. Waits for every lane before raising the first error, so no batch is still in use.
        """
        if len(items) <= 1 or self._executor is None:
            for item in items:
                self._work(item, self._map_lanes)
            return
        queue = iter(sorted(items, key=self._cost, reverse=True))
        lock = threading.Lock()

        def lane() -> None:
            while True:
                with lock:
                    item = next(queue, None)
                if item is None:
                    return
                start = time.perf_counter()
                self._work(item, in_turn)
                self._learn_cost(item, time.perf_counter() - start)

        futures = [self._executor.submit(lane) for _ in range(min(self.nthread, len(items)) - 1)]
        error: BaseException | None = None
        for task in [lane, *(f.result for f in futures)]:
            try:
                task()
            except BaseException as exc:  # noqa: BLE001  (re-raised below, after the other lanes)
                error = error or exc
        if error is not None:
            raise error

    def _units(self, item: WorkItem) -> int:
        """Substep rows an item runs: one per stepping row, ``settle_steps + 1`` per resetting row."""
        _, reset, step = item
        return step.size + (self.config.settle_steps + 1) * reset.size

    def _cost(self, item: WorkItem) -> float:
        """Estimated seconds of an item (objects not timed yet: the mean of those that are)."""
        known = self._unit_seconds
        unit = known.get(item[0]) or (sum(known.values()) / len(known) if known else 1.0)
        return unit * self._units(item)

    def _learn_cost(self, item: WorkItem, seconds: float) -> None:
        """Fold an item's measured seconds into its object's seconds per unit (moving average)."""
        unit = seconds / max(1, self._units(item))
        old = self._unit_seconds.get(item[0])
        self._unit_seconds[item[0]] = unit if old is None else 0.8 * old + 0.2 * unit

    def _work(self, item: WorkItem, mapper: Mapper) -> None:
        """Reset, then step, one object's sub-envs (on whichever thread runs the item)."""
        name, reset, step = item
        ob = self._sim_pool.batches[name]
        if reset.size:
            rngs = [self._rngs[i] for i in reset.tolist()]
            self._goals[reset] = reset_rows(ob, reset, rngs, self.config, mapper)
        ob.step(step, self.config.n_substeps)

    def _map_lanes(self, place: Callable[[int, list[int]], list[int]], rows: list[int]) -> list[int]:
        """Placements of one object's resetting rows split over the lanes (this thread is lane 0)."""
        if self._executor is None or len(rows) < 2:
            return place(0, rows)
        chunks = [chunk.tolist() for chunk in np.array_split(np.asarray(rows), min(self.nthread, len(rows)))]
        futures = [self._executor.submit(place, lane, chunk) for lane, chunk in enumerate(chunks[1:], 1)]
        placed: list[int] = []
        error: BaseException | None = None
        for task in [lambda: place(0, chunks[0]), *(f.result for f in futures)]:
            try:
                placed += task()
            except BaseException as exc:  # noqa: BLE001  (re-raised once every lane is done)
                error = error or exc
        if error is not None:
            raise error
        return placed

    # ------------------------------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset the sub-envs (all, or those of ``options["reset_mask"]``); see the class doc for ``seed``."""
        if self.closed:
            raise RuntimeError("reset() on a closed DexRotateVectorEnv")
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict or None, got {type(options).__name__}")
        options = dict(options or {})
        unknown = sorted(set(options) - {"reset_mask", "object"}, key=str)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: 'reset_mask', 'object'")
        mask = reset_mask_of(options, self.num_envs)
        seeds = seeds_of(seed, self.num_envs)
        chosen = objects_option(options.get("object"), self.objects, self.num_envs)
        ids = np.flatnonzero(mask)
        for i in ids.tolist():
            self._seed_sub_env(i, seeds[i])
        self._plan_resets(ids, chosen)
        self._run(self._items(mask, np.zeros(self.num_envs, dtype=bool)))
        self._elapsed[ids] = 0
        self._autoreset[ids] = False
        self._started[ids] = True
        obs, height = self._gather()
        return obs, self._infos(obs, height, mask)

    def _seed_sub_env(self, i: int, seed: int | None) -> None:
        """Seed sub-env ``i``'s RNG as ``gym.Env.reset(seed=...)`` does (unseeded: fresh entropy once)."""
        if seed is not None:
            self._rngs[i] = seeding.np_random(seed)[0]
            self._next_index[i] = 0
        elif self._rngs[i] is None:
            self._rngs[i] = seeding.np_random()[0]

    def _plan_resets(self, ids: np.ndarray, chosen: Sequence[str | None]) -> None:
        """Pick each resetting sub-env's object (as ``DexRotateMultiEnv``) and move it to that object's batch."""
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
            self._sim_pool.assign(i, self._sim(name))

    # ------------------------------------------------------------------------------------------ step
    def step(
        self, actions: np.ndarray
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env (``NextStep``: the ones whose episode ended are reset instead)."""
        if self.closed:
            raise RuntimeError("step() on a closed DexRotateVectorEnv")
        a = actions_of(actions, self.num_envs, ACTION_DIM)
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
        self._write_controls(a, stepping)
        self._run(self._items(resetting, stepping))
        obs, height = self._gather()
        angle = observe.rotation_error(obs["achieved_goal"], obs["desired_goal"])
        rewards = np.where(stepping, self._reward(angle), 0.0)
        self._elapsed = np.where(stepping, self._elapsed + 1, 0)
        terminated = np.zeros(self.num_envs, dtype=bool)
        limit = self.max_episode_steps
        truncated = stepping & (self._elapsed >= limit) if limit is not None else terminated.copy()
        infos = self._infos(obs, height, None, angle)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            final_info = self._infos(obs, height, done, angle)
            obs, infos = self._reset_same_step(obs, final_info, done)
        else:
            self._autoreset = done
        return obs, rewards, terminated, truncated, infos

    def _write_controls(self, actions: np.ndarray, stepping: np.ndarray) -> None:
        """``ctrl = centre + clip(a, -1, 1) * half_range`` for the stepping sub-envs (as the single env)."""
        hand = next(iter(self._sims.values()))  # every scene has the same hand (checked in _sim)
        ctrl = hand.ctrl_center + np.clip(actions, -1.0, 1.0) * hand.ctrl_half
        every = stepping.all()
        for name, rows in self._sim_pool.groups().items():
            ob = self._sim_pool.batches[name]
            if every and rows.size == self.num_envs:
                ob.ctrl[:] = ctrl
                continue
            copy_rows(ob.ctrl, ctrl, rows if every else rows[stepping[rows]])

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
        self._run(self._items(done, np.zeros(self.num_envs, dtype=bool)))
        self._elapsed[ids] = 0
        self._autoreset[:] = False
        obs, height = self._gather()
        infos = self._infos(obs, height, None)
        infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
        return obs, infos

    # ------------------------------------------------------------------------------------- observation
    def _gather(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        return observe.gather_state(self._sim_pool, self._goals)

    def _infos(
        self, obs: dict[str, np.ndarray], height: np.ndarray, mask: np.ndarray | None, angle: np.ndarray | None = None
    ) -> dict[str, Any]:
        if angle is None:
            angle = observe.rotation_error(obs["achieved_goal"], obs["desired_goal"])
        cfg = self.config
        return observe.batch_infos(angle, height, self._current, cfg.success_threshold, cfg.drop_height, mask)

    def _reward(self, angle: np.ndarray) -> np.ndarray:
        if self.reward_type == "sparse":
            return (angle < self.config.success_threshold).astype(np.float64)
        return -angle

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> np.ndarray:
        """Reward for (batches of) achieved and desired quaternions, as ``DexRotateEnv.compute_reward`` (HER)."""
        return self._reward(quat_angle(achieved_goal, desired_goal))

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

    @property
    def goals(self) -> np.ndarray:
        """Each sub-env's goal quaternion (N, 4), a copy."""
        return self._goals.copy()

    def get_model(self, index: int) -> mujoco.MjModel:
        """The compiled model sub-env ``index`` runs on (shared: never mutate it)."""
        return self._sims[self._object_of(index)].model

    def get_data(self, index: int) -> mujoco.MjData:
        """A fresh MjData with sub-env ``index``'s state and ``mj_forward`` run on it (render, inspect)."""
        name = self._object_of(index)
        data = self._sim_pool.batches[name].batch.get_data(int(index))
        mujoco.mj_forward(self._sims[name].model, data)
        return data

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

    def render_sub_env(self, index: int) -> np.ndarray:
        """An RGB image (height, width, 3) of sub-env ``index``, with the single env's camera."""
        name = self._object_of(index)
        renderer = self._renderers.get(name)
        if renderer is None:
            renderer = self._renderers[name] = mujoco.Renderer(self._sims[name].model, self.height, self.width)
        renderer.update_scene(self.get_data(index), camera=scene.render_camera())
        return renderer.render()

    def close_extras(self, **kwargs: Any) -> None:
        """Free the thread pool, the batches and the renderers."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
        self._sim_pool.close()
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
