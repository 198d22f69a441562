"""``DexRotate``: the Shadow hand rotates one object about z to a goal orientation (the one env class).

Version history (an id's dynamics, observation and reward are a contract):

- ``v0``: the paper's task, modelled on the original code's ``<object>-rotate-v1`` (differences: the
  environment page's *Differences from the original*), on mujoco 4: 0.002 s timestep,
  20 substeps (25 Hz), 100 steps; 20-d absolute joint-position action; 61-d state, 4-d quaternion goal;
  sparse {0, 1} reward within 0.1 rad (``reward_type="dense"``: minus the angle); object spawned above the
  palm with N(0, 0.005 m) position noise and uniform yaw, goal yaw uniform and independent.
- ``v1``: changed dynamics (issue 10): the object's mass, centre of mass and inertia come from the full
  visual mesh by MuJoCo's legacy rule at density 567 (the rule MuJoCo 1.50 used for the original), in
  both collision modes; ``collision="convex_hull"`` is MuJoCo's uncapped convex hull of the full mesh.
  Also: non-finite actions raise ``ValueError`` (no silent clipping of NaN); ``RotateConfig`` validates
  every field; ``reset(options=...)`` refuses unknown keys and, on a single-object env, another object;
  every id has a ``vector_entry_point`` (``gymnasium.make_vec``). Unchanged from v0: the reset's stages and
  RNG draw order (:mod:`dexbench.envs.reset`), observation layout (:data:`dexbench.layout.OBS_LAYOUT`),
  action mapping and reward. The spawn position is now computed at reset (not compiled into the model):
  this moves no state (same trajectory bit for bit on the same geometry).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from dexbench import hand, scene
from dexbench.checks import is_int
from dexbench.envs import reset as stages
from dexbench.envs.config import RewardType, RotateConfig
from dexbench.geometry import CollisionMode, check_collision_mode
from dexbench.layout import GOAL_DIM, OBS_DIM, OBS_LAYOUT
from dexbench.models import ObjectModel, object_model, state_slices
from dexbench.rotations import quat_angle, quat_angle_scalar

ACTION_DIM = 20
REWARD_TYPES: tuple[RewardType, ...] = ("sparse", "dense")
#: Keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("object",)
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
_OBJECT_QUAT = OBS_LAYOUT.object_quat.slice


class ResetError(RuntimeError):
    """The object could not be placed stably on the hand within the configured attempts."""


class DexRotateEnv(gym.Env):
    """Rotate an object held on the Shadow hand's palm to a goal yaw.

    Observation (``Dict``): ``observation`` (61,), blocks named in :data:`dexbench.layout.OBS_LAYOUT`: hand
    joint positions (24), hand joint velocities (24), object position (3, its centre of mass, world frame),
    object quaternion (4, w x y z), object linear velocity (3, world frame), object angular velocity (3,
    object frame: MuJoCo's free-joint velocity); ``achieved_goal`` (4,) the object's quaternion;
    ``desired_goal`` (4,) the goal quaternion.

    Action: ``Box(-1, 1, (20,))`` absolute joint-position targets, mapped to each actuator's control range
    as ``centre + a * half_range`` (values outside [-1, 1] are clipped; NaN or inf raises ``ValueError``).

    Reset: see :mod:`dexbench.envs.reset` (stages and RNG draw order). ``options={"object": name}`` is
    accepted when it names this env's object (multi-object envs: any of theirs); other keys are refused.

    Args:
        object_name: one of the 114 benchmark objects, or a registered custom object.
        collision: ``"coacd"`` (convex decomposition, default) or ``"convex_hull"`` (MuJoCo's convex hull of
            the full mesh, the original code's collision geometry).
        reward_type: ``"sparse"`` (1 within ``success_threshold`` rad, else 0) or ``"dense"`` (minus angle).
        config: a :class:`RotateConfig` or a dict of overrides.
        render_mode: ``None`` or ``"rgb_array"`` (offscreen; set ``MUJOCO_GL=egl`` or ``osmesa`` headless).
        width: image width for rendering.
        height: image height for rendering.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        object_name: str = "cube",
        collision: CollisionMode = "coacd",
        reward_type: RewardType = "sparse",
        config: RotateConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 256,
        height: int = 256,
    ) -> None:
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}")
        check_collision_mode(collision)
        for name, value in (("width", width), ("height", height)):
            if not is_int(value) or not 1 <= value <= 8192:
                raise ValueError(f"{name} must be an integer number of pixels in [1, 8192], got {value!r}")
        self._init_kwargs = dict(
            object_name=object_name, collision=collision, reward_type=reward_type, config=config,
            render_mode=render_mode, width=width, height=height,
        )  # fmt: skip
        self.config = RotateConfig.from_value(config)
        self.reward_type = reward_type
        self.collision = collision
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self._renderer: mujoco.Renderer | None = None
        self._datas: dict[str, mujoco.MjData] = {}
        self._spawn_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)

        inf = np.inf
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-inf, inf, (OBS_DIM,), np.float64),
                "achieved_goal": spaces.Box(-inf, inf, (GOAL_DIM,), np.float64),
                "desired_goal": spaces.Box(-inf, inf, (GOAL_DIM,), np.float64),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._load(object_name)

    # ----------------------------------------------------------------------------------------------- model
    def _load(self, object_name: str) -> None:
        """Switch to the compiled scene of ``object_name``; models are shared per process, data kept per env."""
        self._object: ObjectModel = object_model(object_name, self.collision)
        self.model = m = self._object.model
        if object_name not in self._datas:
            self._datas[object_name] = mujoco.MjData(m)
        self.data = self._datas[object_name]
        self._spawn_pos = self._object.geometry.spawn_position(self.config.spawn_clearance)
        self._hand_q, self._hand_v, self._obj_q, self._obj_v = state_slices(m)
        act_ids = np.array([m.actuator(a).id for a in hand.ACTUATORS])
        if not np.array_equal(act_ids, np.arange(ACTION_DIM)):
            raise RuntimeError("actuator order differs from dexbench.hand.ACTUATORS; the hand model changed")
        lo, hi = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
        self._ctrl_center, self._ctrl_half = (hi + lo) / 2.0, (hi - lo) / 2.0
        body = m.body(scene.OBJECT_BODY).id
        self._layout = stages.ObjectLayout(
            qpos=self._obj_q, body=body, geoms=np.flatnonzero(m.geom_bodyid == body),
            mocap=int(m.body_mocapid[m.body(scene.TARGET_BODY).id]),
        )  # fmt: skip
        self._goal = np.array([1.0, 0.0, 0.0, 0.0])
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def object_name(self) -> str:
        """Name of the object in the hand."""
        return self._object.object_spec.name

    @property
    def object_model(self) -> ObjectModel:
        """The current object's compiled scene and prepared geometry."""
        return self._object

    @property
    def object_layout(self) -> stages.ObjectLayout:
        """Where the current scene keeps the object (free-joint qpos slice, body, geoms, goal marker)."""
        return self._layout

    @property
    def spawn_pos(self) -> tuple[float, float, float]:
        """Nominal spawn position of the current object's centre of mass (world, before noise)."""
        return self._spawn_pos

    @property
    def marker_pos(self) -> np.ndarray:
        """Where the goal marker is put at reset: beside the spawn position."""
        return np.asarray(self._spawn_pos) + np.asarray(hand.GOAL_MARKER_OFFSET)

    @property
    def ctrl_center(self) -> np.ndarray:
        """Actuator controls of the zero action (copy)."""
        return self._ctrl_center.copy()

    @property
    def ctrl_half_range(self) -> np.ndarray:
        """Half of each actuator's control range: ``ctrl = ctrl_center + action * ctrl_half_range`` (copy)."""
        return self._ctrl_half.copy()

    @property
    def goal(self) -> np.ndarray:
        """Current goal quaternion (copy)."""
        return self._goal.copy()

    # ------------------------------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Place the object above the palm, let it settle with zero action, and draw a goal yaw.

        The stages and the RNG draw order are :mod:`dexbench.envs.reset`'s.
        """
        self._check_options(options)
        super().reset(seed=seed)
        cfg = self.config
        for _ in range(cfg.max_reset_attempts):
            if self._attempt_reset():
                break
        else:
            raise ResetError(
                f"{self.object_name}: the object did not come to rest on the hand in {cfg.max_reset_attempts}"
                f" attempts (spawn {self._spawn_pos}, drop_height {cfg.drop_height}); check the prepared"
                " asset (`dexbench assets verify`) or raise RotateConfig.max_reset_attempts"
            )
        self._goal = stages.sample_goal(self.np_random, cfg)
        stages.finish(self.model, self.data, self._layout, self._goal, self.marker_pos)
        obs = self._get_obs()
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
                " multi-object env (DexRotateMultiEnv) to choose the object per episode"
            )

    def _attempt_reset(self) -> bool:
        """One attempt: draws 1-2, reset data, place + lift, settle, accept (see :mod:`dexbench.envs.reset`)."""
        m, d, cfg = self.model, self.data, self.config
        sample = stages.sample_attempt(self.np_random, cfg, self._spawn_pos)
        mujoco.mj_resetData(m, d)
        if not stages.place_object(m, d, self._layout, sample, cfg):
            return False
        stages.settle(m, d, self._ctrl_center, cfg)
        return stages.settled(d, self._layout, cfg)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply joint-position targets for ``n_substeps`` physics steps."""
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be a ({ACTION_DIM},) array of numbers, got {action!r:.60}") from None
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have shape ({ACTION_DIM},), got {a.shape}")
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"action has non-finite values (NaN/inf) at indices {bad}; actions must be finite")
        self.data.ctrl[:] = self._ctrl_center + np.clip(a, -1.0, 1.0) * self._ctrl_half
        mujoco.mj_step(self.model, self.data, nstep=self.config.n_substeps)
        obs = self._get_obs()
        info = self._info(obs)
        if self.reward_type == "sparse":
            reward = float(info["is_success"])
        else:
            reward = -info["rotation_error"]
        return obs, reward, False, False, info

    def _get_obs(self) -> dict[str, np.ndarray]:
        d = self.data
        observation = np.concatenate(
            (d.qpos[self._hand_q], d.qvel[self._hand_v], d.qpos[self._obj_q], d.qvel[self._obj_v])
        )
        quat = observation[_OBJECT_QUAT].copy()  # the object quaternion, already gathered above
        return {"observation": observation, "achieved_goal": quat, "desired_goal": self._goal.copy()}

    def _info(self, obs: dict[str, np.ndarray]) -> dict[str, Any]:
        angle = quat_angle_scalar(obs["achieved_goal"], obs["desired_goal"])
        return {
            "is_success": angle < self.config.success_threshold,
            "rotation_error": angle,
            "dropped": stages.dropped(self.data, self._layout, self.config),
            "object": self.object_name,
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """Reward for (batches of) achieved and desired quaternions, as ``step`` gives it (for HER)."""
        angle = quat_angle(achieved_goal, desired_goal)
        if self.reward_type == "sparse":
            reward = (angle < self.config.success_threshold).astype(np.float64)
        else:
            reward = -angle
        return float(reward) if np.ndim(reward) == 0 else reward

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> bool:
        """Episodes never terminate early (the paper's protocol); only the time limit ends them."""
        return False

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> bool:
        """Truncation is left to gymnasium's ``TimeLimit`` wrapper."""
        return False

    # ------------------------------------------------------------------------------------------ render
    def render(self) -> np.ndarray | None:
        """An RGB image (height, width, 3) of the hand, the object and the translucent goal copy."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
            self._camera = scene.render_camera()
        self._renderer.update_scene(self.data, camera=self._camera)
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
        self.data.mocap_pos[self._layout.mocap] = self.marker_pos
        self.data.mocap_quat[self._layout.mocap] = self._goal
        mujoco.mj_forward(self.model, self.data)
        if state["np_random"] is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["np_random"]
        self._set_extra_state(state.get("extra", {}))

