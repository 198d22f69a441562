"""The original's geometry-aware actor and critic (``models/actor.py``, ``models/critic.py``) as an SB3 policy.

Features (``StatePointCloud``): the state keys go through ``Linear(-> 512) + ReLU`` and are L2-normalised; the
two-stream PointNet feature of the current and goal clouds through ``Linear(512 -> 512) + ReLU``, L2-normalised;
both concatenated (1024). Actor: an MLP on the features, ``tanh``. Critic (``PointnetMLP_critic``): its own
features plus an L2-normalised ``Linear(action -> 512) + ReLU`` branch, an MLP to ``critic_outputs`` values (the
original: 20, the action dimension; each is regressed on its own target and the actor maximises their mean).
The PointNet is frozen (no gradients); with ``encoder_bn_train`` its batch norm follows the network's
train/eval mode as in the original (batch statistics during updates), otherwise it stays in eval mode.

``point_features`` (``baselines.configs.POINT_FEATURES``): ``encoder`` and ``cached`` take the PointNet's
feature (``cached``: the trainer hands in the stored feature of each observation as ``obs[POINT_FEATURE]``);
``constant`` is the architecture control: the same network with a constant (zero) point feature and no PointNet,
observing no clouds. ``feature_norm`` standardises the PointNet's feature before ``points_fc`` (buffers
``feature_mean``/``feature_std``, set by the trainer from the collected observations): the frozen feature is
mostly one constant vector, which the L2-normalised ReLU branch otherwise turns into dead units.
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.td3.policies import TD3Policy
from torch import nn
from torch.nn import functional as F  # noqa: N812

from baselines.pointnet import FEATURE_DIM, PointNetEncoder

#: The state keys the features take (the point clouds go through the PointNet).
STATE_KEYS = ("observation", "achieved_goal", "desired_goal")
#: Optional observation key: the frozen PointNet's feature of the clouds, computed once per batch by the trainer.
POINT_FEATURE = "point_feature"


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last): the original's ``MLPBase``."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class StateCloudFeatures(nn.Module):
    """``StatePointCloud``: L2-normalised state and PointNet projections, concatenated (2 x 512)."""

    def __init__(
        self,
        state_dim: int,
        in_channels: int,
        freeze: bool,
        bn_train: bool,
        point_features: str = "encoder",
        feature_norm: bool = False,
        feature_clip: float = 5.0,
    ) -> None:
        super().__init__()
        self.point_features = point_features
        self.pointnet = PointNetEncoder(in_channels=in_channels) if point_features != "constant" else None
        self.points_fc = nn.Linear(FEATURE_DIM, FEATURE_DIM)
        self.states_fc = nn.Linear(state_dim, FEATURE_DIM)
        self.freeze, self.bn_train = bool(freeze), bool(bn_train)
        self.feature_norm, self.feature_clip = bool(feature_norm), float(feature_clip)
        if self.feature_norm:
            self.register_buffer("feature_mean", th.zeros(FEATURE_DIM))
            self.register_buffer("feature_std", th.ones(FEATURE_DIM))
        if self.freeze and self.pointnet is not None:
            self.pointnet.requires_grad_(False)

    def train(self, mode: bool = True) -> StateCloudFeatures:
        """As ``nn.Module.train``; a frozen PointNet without ``bn_train`` stays in eval mode."""
        super().train(mode)
        if self.freeze and not self.bn_train and self.pointnet is not None:
            self.pointnet.eval()
        return self

    def set_feature_stats(self, mean: th.Tensor, std: th.Tensor) -> None:
        """The standardisation of the PointNet's feature (``feature_norm``)."""
        self.feature_mean.copy_(mean)
        self.feature_std.copy_(std)

    def point_feature(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        """The point feature entering ``points_fc``: the PointNet's (or the stored one), standardised if set."""
        if self.pointnet is None:
            state = obs[STATE_KEYS[0]]
            return state.new_zeros((state.shape[0], FEATURE_DIM))
        if self.freeze and POINT_FEATURE in obs:
            points = obs[POINT_FEATURE]
        elif self.freeze:
            with th.no_grad():
                points = self.pointnet(obs["point_cloud"], obs["goal_point_cloud"])
        else:
            points = self.pointnet(obs["point_cloud"], obs["goal_point_cloud"])
        if self.feature_norm:
            points = ((points - self.feature_mean) / self.feature_std).clamp(-self.feature_clip, self.feature_clip)
        return points

    def point_units(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        """The point branch's ReLU units (B, 512), before the L2 normalisation."""
        return F.relu(self.points_fc(self.point_feature(obs)))

    def forward(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        """Features of ``obs``; a frozen PointNet's pass is taken from ``obs[POINT_FEATURE]`` when given."""
        points = F.normalize(self.point_units(obs), dim=-1)
        states = th.cat([obs[k].flatten(1) for k in STATE_KEYS], dim=1)
        states = F.normalize(F.relu(self.states_fc(states)), dim=-1)
        return th.cat([states, points], dim=-1)


class GeometryActor(nn.Module):
    """``PointnetMLP``: features -> MLP -> tanh."""

    def __init__(
        self,
        state_dim: int,
        action_dim: int,
        hidden: list[int],
        in_channels: int,
        freeze: bool,
        bn_train: bool,
        **points: Any,
    ) -> None:
        super().__init__()
        self.features = StateCloudFeatures(state_dim, in_channels, freeze, bn_train, **points)
        self.mu = mlp([2 * FEATURE_DIM, *hidden, action_dim])

    def forward(self, obs: dict[str, th.Tensor]) -> th.Tensor:  # noqa: D102
        return th.tanh(self.mu(self.features(obs)))

    def set_training_mode(self, mode: bool) -> None:
        """SB3's hook: train / eval mode."""
        self.train(mode)


class GeometryCritic(nn.Module):
    """``PointnetMLP_critic``: features + normalised action branch -> MLP -> ``outputs`` values."""

    def __init__(
        self,
        state_dim: int,
        action_dim: int,
        hidden: list[int],
        in_channels: int,
        freeze: bool,
        bn_train: bool,
        outputs: int,
        **points: Any,
    ) -> None:
        super().__init__()
        self.features = StateCloudFeatures(state_dim, in_channels, freeze, bn_train, **points)
        self.action_fc = nn.Linear(action_dim, FEATURE_DIM)
        self.value = mlp([3 * FEATURE_DIM, *hidden, outputs])

    def q1_forward(self, obs: dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
        """Values (B, outputs)."""
        action_feat = F.normalize(F.relu(self.action_fc(actions)), dim=-1)
        return self.value(th.cat([self.features(obs), action_feat], dim=-1))

    def forward(self, obs: dict[str, th.Tensor], actions: th.Tensor) -> tuple[th.Tensor, ...]:  # noqa: D102
        return (self.q1_forward(obs, actions),)

    def set_training_mode(self, mode: bool) -> None:
        """SB3's hook: train / eval mode."""
        self.train(mode)


class GeometryPolicy(TD3Policy):
    """SB3 ``TD3Policy`` whose actor and critic are :class:`GeometryActor` / :class:`GeometryCritic`.

    Args:
        geometry: ``in_channels`` (2 x the cloud's channels), ``critic_outputs``, ``freeze``, ``bn_train``.
        args, kwargs: as ``TD3Policy`` (``net_arch`` is the hidden widths).
    """

    def __init__(self, *args: Any, geometry: dict[str, Any] | None = None, **kwargs: Any) -> None:
        self.geometry = dict(geometry or {})
        super().__init__(*args, **kwargs)

    def _dims(self) -> tuple[int, int]:
        state_dim = sum(int(self.observation_space[k].shape[0]) for k in STATE_KEYS)
        return state_dim, int(self.action_space.shape[0])

    def _common(self) -> dict[str, Any]:
        g = self.geometry
        return {
            "hidden": list(self.net_arch),
            "in_channels": int(g.get("in_channels", 12)),
            "freeze": bool(g.get("freeze", True)),
            "bn_train": bool(g.get("bn_train", True)),
            "point_features": str(g.get("point_features", "encoder")),
            "feature_norm": bool(g.get("feature_norm", False)),
            "feature_clip": float(g.get("feature_clip", 5.0)),
        }

    def make_actor(self, features_extractor: Any = None) -> GeometryActor:  # noqa: D102
        return GeometryActor(*self._dims(), **self._common()).to(self.device)

    def make_critic(self, features_extractor: Any = None) -> GeometryCritic:  # noqa: D102
        outputs = int(self.geometry.get("critic_outputs", 1))
        return GeometryCritic(*self._dims(), **self._common(), outputs=outputs).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["geometry"] = self.geometry
        return data

    def feature_modules(self) -> list[StateCloudFeatures]:
        """The features module of each of the four networks (actor, critic and their targets)."""
        return [net.features for net in (self.actor, self.actor_target, self.critic, self.critic_target)]

    def pointnets(self) -> list[PointNetEncoder]:
        """The PointNet of each of the four networks (none for the constant control)."""
        return [f.pointnet for f in self.feature_modules() if f.pointnet is not None]
