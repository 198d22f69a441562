"""``DexHandEnv``: the Shadow hand turns one object to a goal orientation (the one env class of every task).

The task family (``task="rotate"``, ``"reorient"``: :data:`dexbench.tasks.TASKS`) supplies the config class,
the initial-pose and goal samplers, success and reward; the hand, scene, actions, observation and info keys are
the same for every family. Each family's version history is in its task module (:mod:`dexbench.tasks.rotate`,
:mod:`dexbench.tasks.reorient`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from dexbench import scene
from dexbench.checks import is_int
from dexbench.envs import reset_stages as stages
from dexbench.geometry import CollisionMode, check_collision_mode
from dexbench.hands import DEFAULT_HAND, get_hand
from dexbench.layout import observation_layout
from dexbench.rotations import quat_angle, quat_angle_scalar
from dexbench.scene_cache import ObjectIndices, ObjectModel, ObjectSim, object_sim
from dexbench.tasks import DEFAULT_TASK, TaskSpec, get_task
from dexbench.tasks.base import (
    ACTION_DIM,
    RESET_OPTIONS,
    REWARD_TYPES,
    RewardType,
    TaskConfig,
    action_space,
    check_reward_type,
    observation_space,
)

__all__ = ["ACTION_DIM", "REWARD_TYPES", "RESET_OPTIONS", "DexHandEnv", "DexRotateEnv", "ResetError"]

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class ResetError(RuntimeError):
    """The object could not be placed stably on the hand within the configured attempts."""


def check_seed(seed: Any) -> None:
    """A reset seed is ``None`` or a non-negative integer (not a bool): the vector env's rule too."""
    if seed is not None and (not is_int(seed) or seed < 0):
        raise TypeError(f"seed must be None or an int >= 0, got {seed!r:.60}")


def check_render_args(render_mode: str | None, width: Any, height: Any, render_modes: list[str]) -> None:
    """Raise ``ValueError`` for a render mode or an image size an env cannot take (single and vector envs)."""
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be None or one of {render_modes}")
    for name, value in (("width", width), ("height", height)):
        if not is_int(value) or not 1 <= value <= 8192:
            raise ValueError(f"{name} must be an integer number of pixels in [1, 8192], got {value!r}")


def check_registered(registered: Mapping[str, Any] | None, actual: Mapping[str, Any], suggestion: str) -> None:
    """Refuse ``gymnasium.make`` kwargs that contradict the id (``DexRotate-cube-v2`` with ``object_name="mug"``).

    ``registered`` holds the id and the values it fixes (registration puts them in its kwargs); ``suggestion`` is
    what to make instead.
    """
    if not registered:
        return
    for key, value in registered.items():
        if key != "id" and key in actual and actual[key] != value:
            raise ValueError(
                f"{registered.get('id', 'this id')} is the env of {key}={value!r}, not "
                f"{key}={actual[key]!r}: make {suggestion} instead"
            )


def reset_error(name: str, sim: ObjectSim, config: TaskConfig) -> ResetError:
    """The error of an object that did not come to rest in ``config.max_reset_attempts`` attempts."""
    return ResetError(
        f"{name}: the object did not come to rest on the hand in {config.max_reset_attempts} attempts (spawn"
        f" {sim.spawn_pos}, drop_height {config.drop_height}); check the prepared asset (`dexbench assets"
        f" verify`) or raise {type(config).__name__}.max_reset_attempts"
    )


class DexHandEnv(gym.Env):
    """One object on the Shadow hand's palm, to be turned to a goal orientation drawn by the task family.

    Observation (``Dict``): ``observation`` (61,), blocks named in :data:`dexbench.layout.OBS_LAYOUT`: hand
    joint positions (24), hand joint velocities (24), object position (3, its centre of mass, world frame),
    object quaternion (4, w x y z), object linear velocity (3, world frame), object angular velocity (3,
    object frame: MuJoCo's free-joint velocity); ``achieved_goal`` (4,) the object's quaternion;
    ``desired_goal`` (4,) the goal quaternion.

    Action: ``Box(-1, 1, (20,))`` absolute joint-position targets, mapped to each actuator's control range
    as ``centre + a * half_range`` (values outside [-1, 1] are clipped; NaN or inf raises ``ValueError``).

    Reset: see :mod:`dexbench.envs.reset_stages` (stages) and the task module (RNG draw order).
    ``options={"object": name}`` is accepted when it names this env's object (multi-object envs: any of
    theirs); other keys are refused.

    Args:
        object_name: one of the 114 benchmark objects, or a registered custom object.
        task: the task family, ``"rotate"`` (default: a goal yaw) or ``"reorient"`` (a goal in SO(3)), or a
            :class:`~dexbench.tasks.TaskSpec`.
        collision: ``"coacd"`` (convex decomposition, default) or ``"convex_hull"`` (MuJoCo's convex hull of
            the full mesh, the original code's collision geometry).
        reward_type: ``"sparse"`` (1 within ``success_threshold`` rad, else 0) or ``"dense"`` (minus angle).
        config: the task's config (e.g. a :class:`~dexbench.tasks.rotate.RotateConfig`) or a dict of overrides.
        render_mode: ``None``, ``"rgb_array"`` or ``"depth_array"`` (offscreen; set ``MUJOCO_GL=egl`` or ``osmesa``
            headless); ``render(camera=...)`` picks a camera of :data:`dexbench.scene.CAMERAS`.
        width: image width for rendering.
        height: image height for rendering.
        version: the env version whose dynamics to simulate (default: the task's current one; past ones:
            :mod:`dexbench.dynamics`); the registered ids set it.
        hand: the robot hand (:data:`dexbench.hands.HANDS`; default ``"shadow"``, the one of every id).
    """

    metadata = {"render_modes": ["rgb_array", "depth_array"], "render_fps": 25}

    def __init__(
        self,
        object_name: str = "cube",
        collision: CollisionMode = "coacd",
        reward_type: RewardType = "sparse",
        config: TaskConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 256,
        height: int = 256,
        task: str | TaskSpec = DEFAULT_TASK,
        version: int | None = None,
        hand: str = DEFAULT_HAND,
        _registered: Mapping[str, Any] | None = None,
    ) -> None:
        self.task = get_task(task)
        self.hand = get_hand(hand)
        self.version = self.task.version if version is None else version
        self.dynamics = self.task.dynamics_of(self.version)
        check_registered(
            _registered,
            {"object_name": object_name, "version": self.version, "task": self.task.name},
            repr(self.task.env_id(str(object_name), self.version)),
        )
        check_reward_type(reward_type)
        check_render_args(render_mode, width, height, self.metadata["render_modes"])
        check_collision_mode(collision)
        self._init_kwargs = dict(
            object_name=object_name,
            collision=collision,
            reward_type=reward_type,
            config=config,
            render_mode=render_mode,
            width=width,
            height=height,
            task=self.task.name,
            **({} if self.version == self.task.version else {"version": self.version}),
            **({} if self.hand.name == DEFAULT_HAND else {"hand": self.hand.name}),
        )
        self.config = self.task.config(config)
        self.reward_type = reward_type
        self.collision = collision
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self._renderer: mujoco.Renderer | None = None
        self._datas: dict[str, mujoco.MjData] = {}
        layout = observation_layout(self.hand.joints)
        self._object_quat = layout.object_quat.slice
        self.observation_space = observation_space(layout[-1].stop)
        self.action_space = action_space(self.hand.action_dim)
        self._load(object_name)

    # ----------------------------------------------------------------------------------------------- model
    def _load(self, object_name: str) -> None:
        """Switch to the compiled scene of ``object_name``; models are shared per process, data kept per env."""
        self._sim: ObjectSim = object_sim(
            object_name, self.collision, self.config.spawn_clearance, self.dynamics, self.hand
        )
        self.model = self._sim.model
        if self._sim.name not in self._datas:
            self._datas[self._sim.name] = mujoco.MjData(self.model)
        self.data = self._datas[self._sim.name]
        slices = self._sim.slices
        self._hand_q, self._hand_v, self._obj_q, self._obj_v = slices
        self._goal = np.array([1.0, 0.0, 0.0, 0.0])
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def object_name(self) -> str:
        """Name of the object in the hand."""
        return self._sim.name

    @property
    def object_sim(self) -> ObjectSim:
        """The current object's scene facts (the same the vector env uses)."""
        return self._sim

    @property
    def object_model(self) -> ObjectModel:
        """The current object's compiled scene and prepared geometry."""
        return self._sim.object_model

    @property
    def object_indices(self) -> ObjectIndices:
        """Where the current scene keeps the object (free-joint qpos slice, body, geoms, goal marker)."""
        return self._sim.indices

    @property
    def spawn_pos(self) -> tuple[float, float, float]:
        """Nominal spawn position of the current object's centre of mass (world, unrotated, before noise)."""
        return self._sim.spawn_pos

    @property
    def marker_pos(self) -> np.ndarray:
        """Where the goal marker is put at reset: beside the spawn position (copy)."""
        return self._sim.marker_pos.copy()

    @property
    def ctrl_center(self) -> np.ndarray:
        """Actuator controls of the zero action (copy)."""
        return self._sim.ctrl_center.copy()

    @property
    def ctrl_half_range(self) -> np.ndarray:
        """Half of each actuator's control range: ``ctrl = ctrl_center + action * ctrl_half_range`` (copy)."""
        return self._sim.ctrl_half.copy()

    @property
    def goal(self) -> np.ndarray:
        """Current goal quaternion (copy)."""
        return self._goal.copy()

    # ------------------------------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Place the object above the palm, let it settle with zero action, and draw the task's goal.

        The stages are :mod:`dexbench.envs.reset_stages`'s, the RNG draw order the task module's.
        """
        self._check_options(options)
        check_seed(seed)
        super().reset(seed=seed)
        cfg = self.config
        for _ in range(cfg.max_reset_attempts):
            if self._attempt_reset():
                break
        else:
            raise reset_error(self.object_name, self._sim, cfg)
        self._goal = self.task.sample_goal(self.np_random, cfg, self._start_quat)
        stages.finish(self.model, self.data, self._sim.indices, self._goal, self._sim.marker_pos)
        obs = self._get_obs()
        self._reset_done = True
        return obs, self._info(obs)

    def _check_options(self, options: Mapping[str, Any] | None) -> None:
        """Refuse unknown reset options and an ``object`` other than this env's."""
        if options is None:
            return
        if not isinstance(options, Mapping):
            raise TypeError(f"reset options must be a dict or None, got {type(options).__name__}")
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid options: {list(RESET_OPTIONS)}")
        name = options.get("object")
        if name is not None and name != self.object_name:
            raise ValueError(
                f"reset(options={{'object': {name!r}}}): this env only has {self.object_name!r}; use a"
                " multi-object env (DexHandMultiEnv) to choose the object per episode"
            )

    def _attempt_reset(self) -> bool:
        """One attempt: the task's draws, reset data, place + lift, settle, accept (see the reset stages)."""
        m, d, cfg, sim = self.model, self.data, self.config, self._sim
        sample = self.task.sample_pose(self.np_random, cfg, sim.spawn)
        self._start_quat = sample.quat
        mujoco.mj_resetData(m, d)
        if not stages.place_object(m, d, sim.indices, sample, cfg):
            return False
        stages.settle(m, d, sim.ctrl_center, cfg)
        return stages.settled(d, sim.indices, cfg, self.dynamics.settled_depth_check)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply joint-position targets for ``n_substeps`` physics steps (after a ``reset``)."""
        if not getattr(self, "_reset_done", False):
            raise gym.error.ResetNeeded("call reset() before step(): the object and the goal are placed at reset")
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"action must be a ({self.hand.action_dim},) array of numbers, got {action!r:.60}"
            ) from None
        if a.shape != (self.hand.action_dim,):
            raise ValueError(f"action must have shape ({self.hand.action_dim},), got {a.shape}")
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"action has non-finite values (NaN/inf) at indices {bad}; actions must be finite")
        self.data.ctrl[:] = self._sim.ctrl(a)
        mujoco.mj_step(self.model, self.data, nstep=self.config.n_substeps)
        obs = self._get_obs()
        info = self._info(obs)
        reward = float(self.task.reward(info["is_success"], info["rotation_error"], self.reward_type))
        return obs, reward, False, False, info

    def _get_obs(self) -> dict[str, np.ndarray]:
        d = self.data
        observation = np.concatenate(
            (d.qpos[self._hand_q], d.qvel[self._hand_v], d.qpos[self._obj_q], d.qvel[self._obj_v])
        )
        quat = observation[self._object_quat].copy()  # the object quaternion, already gathered above
        return {"observation": observation, "achieved_goal": quat, "desired_goal": self._goal.copy()}

    def _info(self, obs: dict[str, np.ndarray]) -> dict[str, Any]:
        angle = quat_angle_scalar(obs["achieved_goal"], obs["desired_goal"])
        return {
            "is_success": bool(self.task.success(angle, self.config)),
            "rotation_error": angle,
            "dropped": stages.dropped(self.data, self._sim.indices, self.config),
            "object": self.object_name,
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """Reward for (batches of) achieved and desired quaternions, as ``step`` gives it (for HER)."""
        angle = quat_angle(achieved_goal, desired_goal)
        reward = self.task.reward(self.task.success(angle, self.config), angle, self.reward_type)
        return float(reward) if np.ndim(reward) == 0 else reward

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> bool:
        """Episodes never terminate early (the paper's protocol); only the time limit ends them."""
        return False

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> bool:
        """Truncation is left to gymnasium's ``TimeLimit`` wrapper."""
        return False

    # ------------------------------------------------------------------------------------------ render
    def render(self, camera: str = "default") -> np.ndarray | None:
        """An image of the hand, the object and the translucent goal copy, from a camera of ``scene.CAMERAS``.

        ``rgb_array``: RGB (height, width, 3) uint8; ``depth_array``: depth (height, width) float32 in metres.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        view = scene.render_camera(camera, self.hand)
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
            if self.render_mode == "depth_array":
                self._renderer.enable_depth_rendering()
        self._renderer.update_scene(self.data, camera=view)
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        size = mujoco.mj_stateSize(self.model, _STATE_SPEC)
        state = np.empty(size)
        mujoco.mj_getState(self.model, self.data, state, _STATE_SPEC)
        return {
            "init_kwargs": self._init_kwargs,
            "object_name": self.object_name,
            "sim_state": state,
            "goal": self._goal.copy(),
            "np_random": self.np_random.bit_generator.state if self._np_random is not None else None,
            "extra": self._extra_state(),
            "reset_done": getattr(self, "_reset_done", False),
        }

    def _extra_state(self) -> dict[str, Any]:
        """Subclass state to carry through pickling."""
        return {}

    def _set_extra_state(self, extra: dict[str, Any]) -> None:
        """Restore what :meth:`_extra_state` returned."""

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["init_kwargs"])
        if state["object_name"] != self.object_name:
            self._load(state["object_name"])
        mujoco.mj_setState(self.model, self.data, state["sim_state"], _STATE_SPEC)
        self._goal = state["goal"]
        self.data.mocap_pos[self._sim.indices.mocap] = self._sim.marker_pos
        self.data.mocap_quat[self._sim.indices.mocap] = self._goal
        mujoco.mj_forward(self.model, self.data)
        if state["np_random"] is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["np_random"]
        self._set_extra_state(state.get("extra", {}))
        self._reset_done = state.get("reset_done", True)


#: The rotate task's env under its name before task families (the same class; ``task`` defaults to rotate).
DexRotateEnv = DexHandEnv
