"""The simulation-backend seam: what a vector env's backend does, whatever runs the physics.

The vector env (:class:`dexbench.vector.env.DexHandVectorEnv`) is the gymnasium API layer: seeds and
per-sub-env RNGs, which object each sub-env runs, autoreset modes, time limits, rewards, infos,
``call``/``get_attr`` and rendering. A backend holds the sub-envs' simulation state (one row per sub-env,
goals included) and runs resets and steps on it. Every backend passes
:func:`dexbench.vector.checker.check_vector_env`.

Each backend states its reproducibility promise (:attr:`SimBackend.bit_exact`): ``cpu`` gives every sub-env the
trajectory of the single env, bit for bit, for the same seed and actions, at any thread count.
"""

from __future__ import annotations

import inspect
from typing import Any, Protocol

import mujoco
import numpy as np

from dexbench.scene_cache import ObjectSim

#: The constructor's positional arguments every backend takes, in order: ``cls(num_envs, task, config, nthread,
#: one_object, **options)``; its other keyword parameters are its options (``backend_options=`` of the vector env).
CONSTRUCTOR_ARGS = ("num_envs", "task", "config", "nthread", "one_object")


class SimBackend(Protocol):
    """What the vector env asks of a backend (rows are sub-env indices ``0 .. num_envs - 1``).

    Constructed as ``cls(num_envs, task, config, nthread, one_object, **options)`` (:data:`CONSTRUCTOR_ARGS`);
    then :meth:`plan` once with every object it may run.
    """

    #: Backend name (the ``backend=`` of the vector env).
    name: str
    #: Whether a sub-env's trajectory equals the single env's bit for bit (same seed, same actions).
    bit_exact: bool
    #: Whether it also offers :class:`DeviceSteps` (observation and controls as device tensors).
    supports_device_steps: bool
    num_envs: int

    def plan(self, sims: list[ObjectSim]) -> None:
        """Learn every object the env may run before the first reset (a backend building one model for all)."""

    def assign(self, index: int, sim: ObjectSim) -> None:
        """Sub-env ``index`` runs ``sim``'s object from its next reset on."""

    def run(self, resetting: np.ndarray, stepping: np.ndarray, rngs: list[np.random.Generator | None]) -> None:
        """Reset the ``resetting`` rows and step the ``stepping`` rows (bool masks).

        A resetting row runs the task's reset with its RNG; a stepping row advances ``config.n_substeps`` with its
        current controls. Raises ``ResetError`` for a row whose object never came to rest.
        """

    def write_controls(self, ctrl: np.ndarray, rows: np.ndarray) -> None:
        """Set the controls (N, nu) of the rows in the bool mask ``rows``."""

    def observe(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Fresh observation arrays of every row (``OBS_LAYOUT`` order, goals included) and the object heights."""

    def get_data(self, index: int) -> mujoco.MjData:
        """A fresh ``MjData`` with row ``index``'s state and ``mj_forward`` run on it."""

    def close(self) -> None:
        """Free the backend's threads and simulations."""


class DeviceSteps(Protocol):
    """The optional device-stepping protocol (``supports_device_steps``): a whole pass of steps without host work.

    Training collection on the device (``baselines.device_collection``) asks for it by this capability, never by a
    backend's name.
    """

    #: The device the worlds live on (a torch device string).
    device: str

    def start_device_steps(self) -> None:
        """Enter device stepping after a host reset (the pass's first observation is on the device)."""

    def observe_torch(self) -> dict[str, Any]:
        """Every row's observation dict as device tensors."""

    def observation_torch(self) -> Any:
        """Every row's state observation (N, obs_dim) as a device tensor."""

    def step_torch(self, ctrl: Any) -> None:
        """Write the controls (a device tensor, N x nu) and advance every row ``config.n_substeps``."""

    def check_overflow(self) -> None:
        """Raise if any world overflowed its contact or constraint buffers during the pass."""


def backend_options(cls: type) -> list[str]:
    """The option names a backend class takes: its keyword parameters beyond :data:`CONSTRUCTOR_ARGS`."""
    return sorted(set(inspect.signature(cls).parameters) - set(CONSTRUCTOR_ARGS))


__all__ = ["CONSTRUCTOR_ARGS", "DeviceSteps", "SimBackend", "backend_options"]
