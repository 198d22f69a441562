"""Whole-episode collection on the ``warp`` backend with the networks on the same device.

The cycle trainer collects ``rollouts_per_cycle`` whole episodes per cycle; every episode of a pass starts
together (a reset of every sub-env) and ends together at the time limit. On the ``warp`` backend
:class:`DeviceEpisodes` runs such a pass without the vector env's per-step host work: each step, the observation
is gathered on the device (``WarpBackend.observation_torch``), the actor, the exploration noise and the action to
control map run there (torch), and the controls go straight into the worlds (``WarpBackend.step_torch``).
What crosses to the host: the reset at the start of a pass (the task's samplers run on the host, as on every
backend), the whole episode once at its end (for the replay buffers), and the overflow flags once per pass.

The exploration rule is the trainer's (``CycleTrainer.explore``: Gaussian noise of std ``action_noise``,
clipped, each action replaced by a uniform one with probability ``random_eps``), drawn from a torch generator on
the device, so a device run is not the host run's bit for bit (neither is the ``warp`` backend's physics).
The geometry variant's clouds are made on the device too, by the trainer's cloud poser (the run's cloud settings:
points drawn from each object's point set, posed by the achieved and the desired goal), so its draws are not the
vector env's point-cloud wrapper's (which only serves the reset observation here).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th

from dexbench.layout import OBS_LAYOUT
from dexbench.vector import observe


def device_vector_env(env: Any) -> Any | None:
    """The ``DexHandVectorEnv`` under an SB3 ``VecEnv`` of the training env, or None.

    Only when its backend supports device steps (``dexbench.backends.base.DeviceSteps``).
    """
    inner = env
    while not hasattr(inner, "backend"):
        nxt = getattr(inner, "venv", None) or getattr(inner, "env", None)
        if nxt is None:
            return None
        inner = nxt
    inner = inner.unwrapped
    return inner if getattr(inner.backend, "supports_device_steps", False) else None


class DeviceEpisodes:
    """One episode on every world of a warp vector env, acted by ``trainer``'s actor on its device.

    Args:
        trainer: the :class:`~baselines.cycle.CycleTrainer` (its model, config, horizon and buffer sizes).
        venv: the ``DexHandVectorEnv`` on a backend with device steps (:func:`device_vector_env`).
        seed: seeds the device generator of the exploration noise.
    """

    def __init__(self, trainer: Any, venv: Any, seed: int) -> None:
        self.trainer, self.venv = trainer, venv
        self.device = th.device(trainer.device)
        worlds = str(venv.backend.device)
        if (worlds == "cpu") != (self.device.type == "cpu"):
            raise ValueError(
                f"the networks are on {self.device} and the warp worlds on {worlds}: put both on one "
                "device (--device, and DEXBENCH_WARP_DEVICE or warp_options(device=...))"
            )
        self.generator = th.Generator(device=self.device)
        self.generator.manual_seed(int(seed) + 2)
        hand = venv.sub_env_sim(0)  # every scene has the same hand (the vector env checks it)
        self.ctrl_center = th.as_tensor(hand.ctrl_center, dtype=th.float32, device=self.device)
        self.ctrl_half = th.as_tensor(hand.ctrl_half, dtype=th.float32, device=self.device)
        self.started = False

    def explore(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        """The trainer's exploration rule on the device (float32 actions in [-1, 1])."""
        model, cfg, gen = self.trainer.model, self.trainer.config, self.generator
        with th.no_grad():
            pi = model.actor(model.normalizer.normalize(obs))
        noise = th.randn(pi.shape, generator=gen, device=self.device, dtype=pi.dtype)
        action = (pi + cfg.action_noise * noise).clamp(-1.0, 1.0)
        replace = th.rand(pi.shape[0], generator=gen, device=self.device) < cfg.random_eps
        uniform = th.rand(pi.shape, generator=gen, device=self.device, dtype=pi.dtype) * 2.0 - 1.0
        return th.where(replace[:, None], uniform, action)

    def one_pass(self, seed: int | None) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Reset every sub-env (``seed`` on the first pass), run ``horizon`` steps on the device.

        Returns the episode arrays (envs, T(+1), dim) as :meth:`CycleTrainer._one_pass` does, and last-step
        success.
        """
        venv, backend, horizon = self.venv, self.venv.backend, self.trainer.horizon
        venv.reset(seed=seed if not self.started else None)
        self.started = True
        backend.start_device_steps()
        first = backend.observe_torch()
        goal = first["desired_goal"].clone()
        n = venv.num_envs
        obs_buf = th.empty((n, horizon + 1, first["observation"].shape[1]), dtype=th.float32, device=self.device)
        act_buf = th.empty((n, horizon, self.ctrl_center.shape[0]), dtype=th.float32, device=self.device)
        observation = first["observation"]
        quat = OBS_LAYOUT.object_quat.slice
        poser = self.trainer.poser
        rows = th.as_tensor(self.trainer.env_objects, device=self.device)
        for t in range(horizon):
            obs_buf[:, t] = observation
            obs = {"observation": observation, "achieved_goal": observation[:, quat], "desired_goal": goal}
            if poser is not None:  # the geometry variant: its clouds, drawn and posed on the device
                body = poser.draw(rows)
                obs["point_cloud"] = poser.pose(body, obs["achieved_goal"])
                obs["goal_point_cloud"] = poser.pose_goal(body, goal)
            action = self.explore(obs)
            act_buf[:, t] = action
            backend.step_torch(self.ctrl_center + action * self.ctrl_half)
            observation = backend.observation_torch()
        obs_buf[:, horizon] = observation
        backend.check_overflow()
        observations = obs_buf.cpu().numpy()  # the episode crosses to the host once, for the replay buffers
        ag = np.ascontiguousarray(observations[:, :, quat])
        g = np.repeat(goal.cpu().numpy()[:, None], horizon, axis=1)
        angle = observe.rotation_error(ag[:, -1].astype(np.float64), g[:, -1].astype(np.float64))
        success = venv.task.success(angle, venv.config)
        episodes = {"obs": observations, "ag": ag, "g": g, "actions": act_buf.cpu().numpy()}
        return episodes, np.asarray(success, dtype=bool)
