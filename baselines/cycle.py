"""The baselines' one trainer: the original's training cycle (``rl_modules/ddpg_agent.py:118-177``).

:class:`CycleTrainer` owns training; the :class:`~baselines.sb3_ext.DexDDPG` it trains only holds the networks,
optimisers and the normaliser. One cycle: collect ``rollouts_per_cycle`` whole episodes on the vector env
(every sub-env runs one episode per pass, exploring with :meth:`CycleTrainer.explore`), store each episode in its
object's buffer, update the running normaliser from HER samples of the new episodes, then ``updates_per_cycle``
updates, each summing the per-object actor and critic losses over one batch from every object's buffer (actor
step, then critic step, both from the same parameters; actor loss ``-Q(s, pi(s)) + action_l2 * mean(pi(s)^2)``,
critic target ``r + gamma * Q'(s', pi'(s'))`` clipped to the range of returns), then one polyak update of the
targets. Networks, normaliser statistics and batches live on ``device``; only the collected episodes and the
sampled indices are numpy.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import update_learning_rate

from baselines.clouds import CloudPoser
from baselines.configs import TrainConfig
from baselines.episodes import EpisodeReplay, RewardFn, future_probability, sample_new_episodes
from baselines.geometry_nets import POINT_FEATURE, StateCloudFeatures
from baselines.pointnet import FEATURE_DIM
from dexbench.registration import MAX_EPISODE_STEPS

#: Called after each vector step of a collection; False stops it (an SB3 callback's ``on_step``).
StepHook = Callable[[], bool]


def resolve_device(name: str) -> th.device:
    """``cuda``/``cpu``, or ``auto``: CUDA when available. ``cuda`` without a GPU is a one-line error."""
    if name == "auto":
        return th.device("cuda" if th.cuda.is_available() else "cpu")
    if name == "cuda" and not th.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available here (use --device cpu or auto)")
    return th.device(name)


@dataclass
class CycleStats:
    """What one cycle did (a row of ``progress.csv``)."""

    cycle: int
    env_steps: int
    success_rate: float
    actor_loss: float
    critic_loss: float
    collect_s: float
    update_s: float
    health: dict[str, float] | None = None


class CycleTrainer:
    """Runs cycles of collection and updates for ``model`` on the SB3 vector env ``env``.

    Args:
        model: the :class:`DexDDPG` holding actor, critic, targets, optimizers and the normaliser.
        env: SB3 ``VecEnv`` whose sub-env ``i`` runs object ``env.dexbench_objects[i]``.
        objects: the training objects (buffer order).
        config: the run's :class:`TrainConfig`.
        reward_fn: ``(achieved_goal, desired_goal) -> reward`` of the env, batched (HER recomputes rewards).
        seed: seeds the buffer, the exploration and the cloud draws.
        poser: regenerates point clouds of sampled batches (geometry variant).
        horizon: episode length (the env's time limit).
        reward_range: (min, max) reward per step (the tasks' sparse reward: (0, 1)); the critic's targets are
            clipped to ``reward_range / (1 - gamma)``.
    """

    def __init__(
        self,
        model: Any,
        env: Any,
        objects: Sequence[str],
        config: TrainConfig,
        reward_fn: RewardFn,
        seed: int = 0,
        poser: CloudPoser | None = None,
        horizon: int = MAX_EPISODE_STEPS,
        reward_range: tuple[float, float] = (0.0, 1.0),
    ) -> None:
        self.model, self.env, self.config, self.reward_fn, self.poser = model, env, config, reward_fn, poser
        self.reward_range = (float(reward_range[0]), float(reward_range[1]))
        self.objects = list(objects)
        index = {name: i for i, name in enumerate(self.objects)}
        self.env_objects = np.array([index[name] for name in env.dexbench_objects])
        self.horizon = int(horizon)
        self.device = model.device
        dims = {
            "obs": int(env.observation_space["observation"].shape[0]),
            "goal": int(env.observation_space["desired_goal"].shape[0]),
            "action": int(env.action_space.shape[0]),
        }
        #: The frozen encoder's feature of each collected observation is stored with it (``point_features``).
        self.cached = poser is not None and config.point_features == "cached"
        if self.cached:
            dims["emb"] = FEATURE_DIM
        if config.feature_norm and getattr(model, "feature_normalizer", None) is None:
            from baselines.sb3_ext import RunningNormalizer

            model.feature_normalizer = RunningNormalizer((POINT_FEATURE,), clip=config.norm_clip)
        copies = self.horizon + 1 if config.original_replay else 1
        self.replay = EpisodeReplay(
            len(self.objects), self.horizon, dims, config.buffer_capacity(len(objects)), seed, copies_per_episode=copies
        )
        self.rng = np.random.default_rng(seed + 1)
        self.future_p = future_probability(config.n_sampled_goal)
        self.updates = config.updates_per_cycle(len(self.objects), self.horizon)
        self.passes = config.rollouts_per_cycle // env.num_envs
        self.steps_per_cycle = config.rollouts_per_cycle * self.horizon
        self.env_steps, self.cycles = 0, 0
        self._obs: dict[str, np.ndarray] | None = None
        update_learning_rate(model.actor.optimizer, config.actor_lr)
        update_learning_rate(model.critic.optimizer, config.critic_lr)
        #: Train-mode batch norm (the geometry ``paper`` network) needs each object's batch on its own.
        self.per_object_forward = poser is not None and config.encoder_bn_train and len(self.objects) > 1
        self._one_encoder = False  # set per learn(): see _encode_once
        self.seed = int(seed)
        self.device_episodes: Any = None  # set by collect_on_device()
        self._collected: tuple[dict[str, np.ndarray], np.ndarray, float, float] | None = None
        model.cycle_trainer = self  # DexDDPG.learn runs this trainer's cycles in SB3's loop

    def collect_on_device(self) -> None:
        """Collect on the ``warp`` backend's device (:mod:`baselines.device_collection`); needs a warp env."""
        from baselines.device_collection import DeviceEpisodes, device_vector_env

        venv = device_vector_env(self.env)
        if venv is None:
            raise ValueError("collection on the device needs a training env on a backend with device steps (warp)")
        self.device_episodes = DeviceEpisodes(self, venv, self.seed)

    # ------------------------------------------------------------------------------------------ acting
    def _tensors(self, obs: dict[str, np.ndarray]) -> dict[str, th.Tensor]:
        return {k: th.as_tensor(np.asarray(v), dtype=th.float32, device=self.device) for k, v in obs.items()}

    def explore(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The baselines' one exploration rule (``ddpg_agent.py:183-192``).

        The online actor's actions plus Gaussian noise of std ``action_noise``, clipped to [-1, 1]; each is
        replaced by a uniform random action with probability ``random_eps``.
        """
        with th.no_grad():
            pi = self.model.actor(self.model.normalizer.normalize(self._tensors(obs))).cpu().numpy()
        action = np.clip(pi + self.config.action_noise * self.rng.standard_normal(pi.shape), -1.0, 1.0)
        replace = self.rng.random(len(action)) < self.config.random_eps
        action[replace] = self.rng.uniform(-1.0, 1.0, (int(replace.sum()), action.shape[1]))
        return action.astype(np.float32)

    def encode(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The frozen PointNet's feature (B, 512) of observations' clouds (the actor's copy, eval mode)."""
        clouds = self._tensors({k: obs[k] for k in ("point_cloud", "goal_point_cloud")})
        with th.no_grad():
            return self.model.actor.features.pointnet(clouds["point_cloud"], clouds["goal_point_cloud"]).cpu().numpy()

    def _one_pass(self, on_step: StepHook | None = None) -> tuple[dict[str, np.ndarray], np.ndarray] | None:
        """One episode on every sub-env: episode arrays (envs, T(+1), dim) and last-step success.

        ``on_step``: called after every vector step (on the device: after the pass, once per step); when it
        returns False the pass stops, its episodes are dropped and ``None`` is returned.
        """
        if self.device_episodes is not None:
            out = self.device_episodes.one_pass(self.seed)
            return out if on_step is None or all(on_step() for _ in range(self.horizon)) else None
        n, horizon = self.env.num_envs, self.horizon
        obs = self._obs if self._obs is not None else self.env.reset()
        out = {key: np.empty((n, *self.replay.arrays[key].shape[2:]), np.float32) for key in self.replay.keys}
        for t in range(horizon):
            if self.cached:  # acting encodes the clouds once; the feature is stored with the step
                out["emb"][:, t] = feature = self.encode(obs)
                obs = {**obs, POINT_FEATURE: feature}
            action = self.explore(obs)
            out["obs"][:, t], out["ag"][:, t], out["g"][:, t] = (
                obs["observation"],
                obs["achieved_goal"],
                obs["desired_goal"],
            )
            out["actions"][:, t] = action
            obs, _, dones, infos = self.env.step(action)
            if on_step is not None and not on_step():
                self._obs = None  # mid-episode: the next pass starts from a reset
                return None
            if bool(dones.any()) != (t == horizon - 1) or (t == horizon - 1 and not dones.all()):
                raise RuntimeError(f"episodes must all last {horizon} steps (the time limit); one ended at step {t}")
        last = [info["terminal_observation"] for info in infos]
        out["obs"][:, horizon] = np.stack([o["observation"] for o in last])
        out["ag"][:, horizon] = np.stack([o["achieved_goal"] for o in last])
        if self.cached:
            out["emb"][:, horizon] = self.encode(
                {k: np.stack([o[k] for o in last]) for k in ("point_cloud", "goal_point_cloud")}
            )
        self._obs = obs
        return out, np.array([bool(info["is_success"]) for info in infos])

    def collect(self, on_step: StepHook | None = None) -> tuple[dict[str, np.ndarray], np.ndarray, float] | None:
        """A cycle's episodes, their object indices, and the last-step success rate.

        ``None`` when ``on_step`` stopped it (see :meth:`_one_pass`).
        """
        self.model.policy.set_training_mode(False)
        parts, successes = [], []
        for _ in range(self.passes):
            one = self._one_pass(on_step)
            if one is None:
                return None
            episodes, success = one
            parts.append(episodes)
            successes.append(success)
        episodes = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        objects = np.tile(self.env_objects, self.passes)
        return episodes, objects, float(np.concatenate(successes).mean())

    # ---------------------------------------------------------------------------------------- learning
    def target_q_bounds(self) -> tuple[float, float]:
        """Range of possible discounted returns: ``reward_range / (1 - gamma)``."""
        lo, hi = self.reward_range
        return lo / (1.0 - self.config.gamma), hi / (1.0 - self.config.gamma)

    def actor_loss(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        """``-Q(s, pi(s)) + action_l2 * mean(pi(s)^2)`` (the mean over the critic's outputs)."""
        pi = self.model.actor(obs)
        return -self.model.critic.q1_forward(obs, pi).mean() + self.config.action_l2 * pi.pow(2).mean()

    def target_q(self, rewards: th.Tensor, next_obs: dict[str, th.Tensor]) -> th.Tensor:
        """``r + gamma * Q'(s', pi'(s'))`` clipped to :meth:`target_q_bounds`.

        Every stored transition bootstraps: episodes end only at the time limit (as the original).
        """
        model = self.model
        with th.no_grad():
            next_q = model.critic_target(next_obs, model.actor_target(next_obs))[0]
            return (rewards + self.config.gamma * next_q).clamp(*self.target_q_bounds())

    def update_normalizer(self, episodes: dict[str, np.ndarray]) -> None:
        """Running statistics from HER samples of the new episodes (``ddpg_agent.py:195-217``)."""
        batch = sample_new_episodes(
            episodes, self.config.normalizer_samples_per_cycle, self.future_p, self.rng, self.reward_fn
        )
        self.model.normalizer.update(
            {"observation": batch["obs"], "achieved_goal": batch["ag"], "desired_goal": batch["g"]}
        )

    def batch(self) -> tuple[dict[str, th.Tensor], dict[str, th.Tensor], th.Tensor, th.Tensor, np.ndarray]:
        """A stratified batch on the device: (obs, next_obs) normalised, actions, rewards, object rows."""
        s = self.replay.sample(self.config.batch_per_object, self.future_p, self.reward_fn)
        obs = self._tensors({"observation": s["obs"], "achieved_goal": s["ag"], "desired_goal": s["g"]})
        nxt = self._tensors({"observation": s["obs_next"], "achieved_goal": s["ag_next"], "desired_goal": s["g"]})
        if self.cached:  # the stored features: no PointNet pass in an update
            obs[POINT_FEATURE] = th.as_tensor(s["emb"], device=self.device)
            nxt[POINT_FEATURE] = th.as_tensor(s["emb_next"], device=self.device)
        elif self.poser is not None:
            body = self.poser.draw(s["obj"])
            obs["point_cloud"] = self.poser.pose(body, s["ag"])
            obs["goal_point_cloud"] = self.poser.pose_goal(body, s["g"])
            goal = obs["goal_point_cloud"]
            if self.config.clouds == "original":  # s and s' are two stored observations: two independent draws
                body = self.poser.draw(s["obj"])
                goal = self.poser.pose_goal(body, s["g"])
            nxt["point_cloud"], nxt["goal_point_cloud"] = self.poser.pose(body, s["ag_next"]), goal
        norm = self.model.normalizer.normalize
        actions = th.as_tensor(s["actions"], device=self.device)
        return norm(obs), norm(nxt), actions, th.as_tensor(s["r"], device=self.device), s["obj"]

    def _chunks(self, obj: np.ndarray) -> list[tuple[slice, float]]:
        """Row ranges with their loss weights: the sum of per-object mean losses."""
        if not self.per_object_forward:
            return [(slice(None), float(len(self.objects)))]
        b = self.config.batch_per_object
        return [(slice(i * b, (i + 1) * b), 1.0) for i in range(len(self.objects))]

    def update(self) -> tuple[float, float]:
        """One update: per-object summed losses, actor step then critic step (``ddpg_agent.py:254-301``)."""
        model = self.model
        obs, nxt, actions, rewards, obj = self.batch()
        actor_loss, critic_loss = th.zeros((), device=self.device), th.zeros((), device=self.device)
        for rows, weight in self._chunks(obj):
            o, n = {k: v[rows] for k, v in obs.items()}, {k: v[rows] for k, v in nxt.items()}
            self._encode_once(o, n)
            target = self.target_q(rewards[rows], n)
            current = model.critic(o, actions[rows])[0]
            critic_loss = critic_loss + weight * (target - current).pow(2).mean()
            actor_loss = actor_loss + weight * self.actor_loss(o)
        model.actor.optimizer.zero_grad()
        # The actor loss needs only dQ/da from the critic: no critic weight gradients (the original zeroes them).
        actor_loss.backward(inputs=[p for p in model.actor.parameters() if p.requires_grad])
        model.actor.optimizer.step()
        model.critic.optimizer.zero_grad()
        critic_loss.backward()
        model.critic.optimizer.step()
        return float(actor_loss.detach()), float(critic_loss.detach())

    def _encode_once(self, obs: dict[str, th.Tensor], nxt: dict[str, th.Tensor]) -> None:
        """Frozen PointNet: one pass per batch (the original runs five copies of it on two batches).

        The four networks hold copies of one frozen encoder (checked: the actor's and the critic's weights are
        equal; the targets' stay equal to each other under polyak), so a pass depends only on its batch
        (train-mode batch norm: the batch's statistics). The actor's copy encodes ``obs`` (its running
        statistics, which acting in eval mode reads, update as in the original: once per batch) and the target
        actor's copy encodes ``nxt``; the critics and the actor loss reuse those features. No effect with
        ``--finetune`` or with frozen copies that differ.
        """
        if not self._one_encoder:
            return
        actor, target = self.model.actor.features, self.model.actor_target.features
        with th.no_grad():
            obs[POINT_FEATURE] = actor.pointnet(obs["point_cloud"], obs["goal_point_cloud"])
            nxt[POINT_FEATURE] = target.pointnet(nxt["point_cloud"], nxt["goal_point_cloud"])

    def _set_train(self, mode: bool) -> None:
        for net in (self.model.actor, self.model.actor_target, self.model.critic, self.model.critic_target):
            net.set_training_mode(mode)

    def _copies_of_one_encoder(self) -> bool:
        """The ``paper`` geometry network, its PointNet frozen, the actor's and critic's copies equal."""
        actor, critic = (getattr(net, "features", None) for net in (self.model.actor, self.model.critic))
        if self.poser is None or not isinstance(actor, StateCloudFeatures) or not actor.freeze:
            return False
        nets = (actor.pointnet, critic.pointnet)
        pairs = zip(nets[0].parameters(), nets[1].parameters(), strict=True)
        return all(th.equal(a, b) for a, b in pairs)

    def learn(self) -> tuple[float, float]:
        """``updates_per_cycle`` updates (mean losses), then one polyak update of the targets."""
        self._one_encoder = not self.cached and self._copies_of_one_encoder()
        self._set_train(True)
        losses = [self.update() for _ in range(self.updates)]
        self._set_train(False)
        self.model.update_targets()
        self.model._n_updates += self.updates
        return float(np.mean([a for a, _ in losses])), float(np.mean([c for _, c in losses]))

    def update_feature_stats(self, episodes: dict[str, np.ndarray]) -> None:
        """The point feature's running mean and std from the new episodes' steps, into the four networks."""
        stats = getattr(self.model, "feature_normalizer", None)
        if stats is None or "emb" not in episodes:
            return
        stats.update({POINT_FEATURE: episodes["emb"].reshape(-1, episodes["emb"].shape[-1])})
        mean, std = (th.as_tensor(v, dtype=th.float32, device=self.device) for v in stats.stats(POINT_FEATURE))
        for features in self.model.policy.feature_modules():
            features.set_feature_stats(mean, std)

    def collect_cycle(self, on_step: StepHook | None = None) -> bool:
        """A cycle's first half: collect, store, normalise (False: ``on_step`` stopped it, nothing stored)."""
        start = time.perf_counter()
        collected = self.collect(on_step)
        if collected is None:
            return False
        episodes, objects, success = collected
        self.replay.store(objects, episodes)
        self.update_normalizer(episodes)
        self.update_feature_stats(episodes)
        self._collected = (episodes, objects, success, time.perf_counter() - start)
        return True

    def cycle(self) -> CycleStats:
        """Collect, store, normalise, learn; the point branch's health after the update (geometry runs)."""
        self.collect_cycle()
        return self.learn_cycle()

    def learn_cycle(self) -> CycleStats:
        """A cycle's second half (after :meth:`collect_cycle`): the updates, the counters, the branch's health."""
        if self._collected is None:
            raise RuntimeError("learn_cycle() needs a cycle collected first (collect_cycle())")
        (episodes, objects, success, collect_s), self._collected = self._collected, None
        collected = time.perf_counter()
        actor_loss, critic_loss = self.learn()
        self.env_steps += self.steps_per_cycle
        self.model.num_timesteps = self.env_steps
        self.cycles += 1
        health = None
        if self.poser is not None:
            from baselines.branch_health import trainer_health

            health = trainer_health(self, episodes, objects)
        return CycleStats(
            self.cycles,
            self.env_steps,
            success,
            actor_loss,
            critic_loss,
            collect_s,
            time.perf_counter() - collected,
            health,
        )

    def run(self, total_env_steps: int, on_cycle: Callable[[CycleStats], None] | None = None) -> None:
        """Cycles until ``total_env_steps`` (the last cycle completes)."""
        while self.env_steps < total_env_steps:
            stats = self.cycle()
            if on_cycle is not None:
                on_cycle(stats)
