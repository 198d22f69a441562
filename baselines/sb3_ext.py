"""The baselines' SB3 algorithm: ``DDPG``'s networks and optimisers, a running normaliser and the original's cycle.

:class:`DexDDPG` holds the actor, the critic, their targets and optimisers (SB3's ``DDPG``, no fork), the
:class:`RunningNormalizer` of observations and goals, ``save``/``load`` (the normaliser travels in the zip) and
``predict`` (normalise, then act). It trains in SB3's own loop: ``learn(total_timesteps, callback=...)`` runs
SB3's ``OffPolicyAlgorithm.learn``, whose ``collect_rollouts`` is a cycle's collection (every sub-env one whole
episode per pass, into the per-object episode buffers) and whose ``train`` is the cycle's updates and target
step, as the attached :class:`baselines.cycle.CycleTrainer` defines them (it attaches itself when made). SB3's
callbacks see every vector step (``on_step``: ``CheckpointCallback``, ``ProgressBarCallback``, ``EvalCallback``,
``StopTraining...``) and its logger gets each cycle's losses, timings and branch health.

A second algorithm plugs in the same way: an SB3 algorithm whose ``collect_rollouts`` and ``train`` run its
trainer's halves of a cycle (``collect_cycle`` / ``learn_cycle``), and a trainer that makes them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import MaybeCallback, RolloutReturn
from stable_baselines3.common.utils import polyak_update

#: Observation keys that are normalised (point clouds are normalised spatially by their wrapper instead).
NORMALIZED_KEYS = ("observation", "achieved_goal", "desired_goal")


class RunningNormalizer:
    """Per-key running mean / std (float64), applied as ``clip((x - mean) / std, -clip, clip)``.

    As in the original code: the std is floored at ``eps`` and observations are first clipped to
    ``+-obs_clip``. Statistics are updated from every training batch, i.e. including HER-relabelled goals.

    ``prior``: the original's start (``normalizer.py:16-25``): a count of 1 with zero sums, so every mean is
    ``sum / (n + 1)``, and before the first update values are normalised by mean 0 and std 1 (clipped to
    ``+-clip``). Without it the statistics are the samples' own and values pass raw until the first update.
    """

    def __init__(
        self, keys: Iterable[str], clip: float = 5.0, eps: float = 0.01, obs_clip: float = 200.0, prior: bool = False
    ) -> None:
        self.keys = tuple(keys)
        self.clip, self.eps, self.obs_clip = float(clip), float(eps), float(obs_clip)
        self.prior = bool(prior)
        self.count = 1.0 if self.prior else 0.0
        self.sum: dict[str, np.ndarray] = {}
        self.sumsq: dict[str, np.ndarray] = {}

    def update(self, batch: dict[str, np.ndarray]) -> None:
        """Add a batch (leading axis = samples) to the statistics."""
        n = None
        for key in self.keys:
            if key not in batch:
                continue
            x = np.clip(np.asarray(batch[key], dtype=np.float64), -self.obs_clip, self.obs_clip)
            x = x.reshape(x.shape[0], -1)
            n = x.shape[0]
            self.sum[key] = self.sum.get(key, 0.0) + x.sum(axis=0)
            self.sumsq[key] = self.sumsq.get(key, 0.0) + np.square(x).sum(axis=0)
        if n is not None:
            self.count += n

    def stats(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) of ``key``."""
        mean = self.sum[key] / self.count
        var = np.maximum(self.sumsq[key] / self.count - np.square(mean), 0.0)
        return mean, np.maximum(np.sqrt(var), self.eps)

    def _tensor_stats(self, key: str, x: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """(mean, std) of ``key`` as tensors like ``x``, cached until the statistics change."""
        cache = self.__dict__.setdefault("_cache", {})
        tag = (key, x.device, x.dtype, self.count)
        if tag not in cache:
            mean, std = self.stats(key)
            for stale in [k for k in cache if k[3] != self.count]:
                del cache[stale]
            cache[tag] = (
                th.as_tensor(mean, dtype=x.dtype, device=x.device).reshape(x.shape[1:]),
                th.as_tensor(std, dtype=x.dtype, device=x.device).reshape(x.shape[1:]),
            )
        return cache[tag]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_cache", None)  # device tensors are rebuilt on demand
        return state

    def normalize(self, obs: dict[str, Any]) -> dict[str, Any]:
        """A new dict with the normalised keys replaced (numpy arrays or torch tensors); others kept."""
        if self.count == 0:
            return dict(obs)
        out = dict(obs)
        for key in self.keys:
            if key not in obs:
                continue
            x = obs[key]
            if key not in self.sum:  # no update yet: the prior's mean 0 and std 1, or the raw value
                if getattr(self, "prior", False):
                    clip = th.clamp if isinstance(x, th.Tensor) else np.clip
                    out[key] = clip(clip(x, -self.obs_clip, self.obs_clip), -self.clip, self.clip)
                    if not isinstance(x, th.Tensor):
                        out[key] = np.asarray(out[key], dtype=np.float32)
                continue
            if isinstance(x, th.Tensor):  # cached device statistics: no numpy work per call
                m, s = self._tensor_stats(key, x)
                out[key] = th.clamp((th.clamp(x, -self.obs_clip, self.obs_clip) - m) / s, -self.clip, self.clip)
            else:
                mean, std = self.stats(key)
                x = np.asarray(x, dtype=np.float64)
                shape = x.shape[-len(np.shape(mean)) :] if x.ndim > 1 else x.shape
                norm = (np.clip(x, -self.obs_clip, self.obs_clip) - mean.reshape(shape)) / std.reshape(shape)
                out[key] = np.clip(norm, -self.clip, self.clip).astype(np.float32)
        return out


class DexDDPG(DDPG):
    """SB3 ``DDPG`` as a container of networks, optimisers and the running normaliser (see the module doc).

    Args:
        norm_clip: clip of normalised values.
        obs_clip: clip of raw observations before normalising.
        norm_prior: the normaliser starts as the original's (:class:`RunningNormalizer`'s ``prior``).
        **kwargs: passed to SB3's ``DDPG`` (``tau``: the polyak step of :meth:`update_targets`).
    """

    def __init__(
        self, *args: Any, norm_clip: float = 5.0, obs_clip: float = 200.0, norm_prior: bool = False, **kwargs: Any
    ) -> None:
        self.normalizer = RunningNormalizer(NORMALIZED_KEYS, clip=norm_clip, obs_clip=obs_clip, prior=norm_prior)
        #: The point feature's running statistics (``TrainConfig.feature_norm``; the networks hold their mean and
        #: std as buffers, this keeps the sums a resumed run continues from).
        self.feature_normalizer: RunningNormalizer | None = None
        self._on_cycle: Callable[[Any], None] | None = None
        super().__init__(*args, **kwargs)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        """Normalise the observation with the running statistics, then act as SB3 does."""
        if isinstance(observation, dict):
            observation = self.normalizer.normalize(observation)
        return super().predict(observation, state, episode_start, deterministic)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "cycle_trainer", "_on_cycle"]

    def _trainer(self) -> Any:
        trainer = getattr(self, "cycle_trainer", None)
        if trainer is None:
            raise RuntimeError(_NO_TRAINER)
        return trainer

    def learn(  # type: ignore[override]
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "DexDDPG",
        progress_bar: bool = False,
        on_cycle: Callable[[Any], None] | None = None,
    ) -> DexDDPG:
        """Train ``total_timesteps`` more env steps in SB3's loop (the last cycle completes).

        The counts continue from the trainer's (a resumed run goes on). ``on_cycle(stats)``: called with each
        cycle's :class:`~baselines.cycle.CycleStats` after its updates (``dexbench train`` writes its run folder
        there). Training is the same, bit for bit, as :meth:`CycleTrainer.run` to the same step count.
        """
        trainer = self._trainer()
        self.num_timesteps = trainer.env_steps
        self.learning_starts, self.gradient_steps = 0, -1  # every cycle's collection is followed by its updates
        if self._last_obs is None:
            self._last_obs = {}  # the trainer holds the envs' state: SB3 must not reset them
        self._on_cycle = on_cycle
        try:
            return super().learn(
                total_timesteps,
                callback,
                log_interval,
                tb_log_name,
                reset_num_timesteps=False,
                progress_bar=progress_bar,
            )
        finally:
            self._on_cycle = None

    def collect_rollouts(  # type: ignore[override]
        self, env: Any, callback: BaseCallback, train_freq: Any, replay_buffer: Any, *args: Any, **kwargs: Any
    ) -> RolloutReturn:
        """One cycle's collection (:meth:`CycleTrainer.collect_cycle`); the callbacks see every vector step."""
        trainer = self._trainer()
        callback.on_rollout_start()

        def on_step() -> bool:
            self.num_timesteps += env.num_envs
            callback.update_locals({"env": env, "trainer": trainer})
            return bool(callback.on_step())

        keep = trainer.collect_cycle(on_step)
        callback.on_rollout_end()
        return RolloutReturn(trainer.steps_per_cycle, trainer.config.rollouts_per_cycle, keep)

    def train(self, gradient_steps: int, batch_size: int = 0) -> None:
        """One cycle's updates and target step (:meth:`CycleTrainer.learn_cycle`), logged to SB3's logger."""
        stats = self._trainer().learn_cycle()
        self.num_timesteps = stats.env_steps
        record_cycle(self.logger, {**stats.__dict__})
        for key, value in (stats.health or {}).items():
            self.logger.record(f"health/{key}", float(value))
        if self._on_cycle is not None:
            self._on_cycle(stats)
        self.logger.dump(step=stats.env_steps)

    def update_targets(self) -> None:
        """One polyak step of the target networks towards the online ones (``tau = 1 - polyak``)."""
        polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
        polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
        polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
        polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)


#: SB3 logger keys of a cycle's figures (the ``progress.csv`` columns; ``train/`` and ``time/`` as SB3 logs them).
SB3_KEYS = {
    "success_rate": "rollout/success_rate",
    "actor_loss": "train/actor_loss",
    "critic_loss": "train/critic_loss",
    "collect_s": "time/collect_s",
    "update_s": "time/update_s",
    "cycle": "time/cycles",
    "env_steps": "time/total_timesteps",
}


def record_cycle(logger: Any, row: dict[str, Any]) -> None:
    """Record one cycle's figures (a ``CycleStats`` or a ``progress.csv`` row) under :data:`SB3_KEYS`."""
    for column, key in SB3_KEYS.items():
        logger.record(key, float(row[column]))


_NO_TRAINER = (
    "DexDDPG.learn runs a baselines.cycle.CycleTrainer's cycles: make one for this model first "
    "(baselines.train.train does; CycleTrainer(model, env, objects, config, reward_fn) attaches itself)"
)
