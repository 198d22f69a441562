"""The paper's two-stream PointNet encoder, its rotation loss, pre-training and checkpoint format.

Input: the current and the goal point cloud (points + normals) concatenated per point (12 channels); shared
1x1 convolutions 64-128-512 with batch norm and ReLU; max-pool to a 512-d feature. Pre-training heads: the
object class (log-softmax) and the relative rotation (9 values read as a 3x3 matrix). Loss:
``alpha * NLL + (1 - alpha) * L_rot`` with ``L_rot = 2 arcsin(min(1, ||R_hat - R||_F / (2 sqrt 2)))``.

Checkpoint (``torch.save`` dict, format ``dexbench-pointnet/1``): ``format``, ``encoder`` (state dict of
:class:`PointNetEncoder`), ``heads`` (state dict of the pre-training heads), ``config`` (the
:class:`EncoderConfig` as a dict), ``classes`` (object names of the class head), ``cloud`` (num_points,
normals, sampling, normalize: what the wrapper must produce), ``metrics``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from scipy.spatial.transform import Rotation
from torch import nn

CHECKPOINT_FORMAT = "dexbench-pointnet/1"
FEATURE_DIM = 512


class PointNetEncoder(nn.Module):
    """Two-stream PointNet: (B, N, 6) current + (B, N, 6) goal clouds -> (B, 512)."""

    def __init__(self, in_channels: int = 12, feature_dim: int = FEATURE_DIM) -> None:
        super().__init__()
        self.in_channels, self.feature_dim = in_channels, feature_dim
        self.net = nn.Sequential(
            nn.Conv1d(in_channels, 64, 1), nn.BatchNorm1d(64), nn.ReLU(),
            nn.Conv1d(64, 128, 1), nn.BatchNorm1d(128), nn.ReLU(),
            nn.Conv1d(128, feature_dim, 1), nn.BatchNorm1d(feature_dim),
        )  # fmt: skip

    def forward(self, current: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """Max-pooled per-point features of the concatenated clouds."""
        x = th.cat((current, goal), dim=-1).transpose(1, 2)  # (B, C, N)
        return self.net(x).max(dim=2).values


class PretrainHeads(nn.Module):
    """Class and relative-rotation heads on top of the 512-d feature."""

    def __init__(self, n_classes: int, feature_dim: int = FEATURE_DIM) -> None:
        super().__init__()
        self.cls = nn.Sequential(nn.Linear(feature_dim, 256), nn.ReLU(), nn.Linear(256, n_classes))
        self.rot = nn.Sequential(nn.Linear(feature_dim, 256), nn.ReLU(), nn.Linear(256, 9))

    def forward(self, feature: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """(log-probabilities (B, C), rotation (B, 3, 3))."""
        return th.log_softmax(self.cls(feature), dim=-1), self.rot(feature).view(-1, 3, 3)


def rotation_loss(r_hat: th.Tensor, r: th.Tensor) -> th.Tensor:
    """``2 arcsin(min(1, ||R_hat - R||_F / (2 sqrt 2)))`` per sample (the geodesic angle when R_hat is a rotation)."""
    frob = th.linalg.matrix_norm(r_hat - r)
    return 2.0 * th.asin(th.clamp(frob / (2.0 * math.sqrt(2.0)), max=1.0))


def geodesic_error(r_hat: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Angle (rad) between ``r`` and the rotation nearest to each ``r_hat`` (SVD projection)."""
    u, _, vt = np.linalg.svd(r_hat)
    d = np.sign(np.linalg.det(u @ vt))
    proj = u @ np.diag([1.0, 1.0, 0.0]) @ vt + np.einsum("b,bi,bj->bij", d, u[:, :, 2], vt[:, 2, :])
    cos = (np.einsum("bij,bij->b", proj, r) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


@dataclass(frozen=True)
class EncoderConfig:
    """Pre-training settings (defaults: the original code's)."""

    alpha: float = 0.459
    lr: float = 4.086e-4
    batch_size: int = 128
    epochs: int = 30
    samples_per_object: int = 100  # an epoch: this many samples of each training object
    num_points: int = 128
    jitter: float = 0.00384
    seed: int = 0
    eval_samples_per_object: int = 20


class CloudSampler:
    """Random (current, goal) cloud pairs of known objects in uniformly random SO(3) orientations."""

    def __init__(self, pools: Sequence[Any], num_points: int, jitter: float, rng: np.random.Generator) -> None:
        self.pools, self.num_points, self.jitter, self.rng = pools, num_points, jitter, rng

    def batch(self, labels: np.ndarray) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Clouds (B, N, 6) x 2 and relative rotations (B, 3, 3) for class ``labels``."""
        b, n = len(labels), self.num_points
        pts = np.empty((b, n, 3))
        nrm = np.empty((b, n, 3))
        for i, label in enumerate(labels):
            pool = self.pools[label]
            idx = self.rng.integers(0, len(pool.points), n)
            pts[i], nrm[i] = pool.points[idx], pool.normals[idx]
        r1 = Rotation.random(b, random_state=self.rng).as_matrix()
        r2 = Rotation.random(b, random_state=self.rng).as_matrix()

        def pose(rot: np.ndarray) -> np.ndarray:
            p = np.einsum("bij,bnj->bni", rot, pts) + self.rng.normal(0.0, self.jitter, pts.shape)
            return np.concatenate([p, np.einsum("bij,bnj->bni", rot, nrm)], axis=-1)

        rel = np.einsum("bij,bkj->bik", r2, r1)  # R2 R1^T maps the current cloud onto the goal cloud
        return (th.as_tensor(pose(r1), dtype=th.float32), th.as_tensor(pose(r2), dtype=th.float32),
                th.as_tensor(rel, dtype=th.float32))  # fmt: skip


def object_pools(names: Sequence[str], collision: str = "coacd") -> list[Any]:
    """Normalised surface pools (the wrapper's) of ``names``."""
    from dexbench.models import object_model
    from dexbench.wrappers.point_cloud import build_pool

    return [build_pool(object_model(name, collision), "surface", True) for name in names]


def evaluate_encoder(
    encoder: PointNetEncoder, heads: PretrainHeads, pools: Sequence[Any], config: EncoderConfig, seed: int,
    with_classes: bool = True,
) -> dict[str, float]:  # fmt: skip
    """Classification accuracy (if the pools are the classes) and mean geodesic rotation error, fresh rotations."""
    sampler = CloudSampler(pools, config.num_points, config.jitter, np.random.default_rng(seed))
    labels = np.repeat(np.arange(len(pools)), config.eval_samples_per_object)
    encoder.eval()
    heads.eval()
    correct, errors = 0, []
    with th.no_grad():
        for start in range(0, len(labels), 256):
            lab = labels[start : start + 256]
            cur, goal, rel = sampler.batch(lab)
            logp, r_hat = heads(encoder(cur, goal))
            correct += int((logp.argmax(-1).numpy() == lab).sum())
            errors.append(geodesic_error(r_hat.numpy().astype(np.float64), rel.numpy().astype(np.float64)))
    out = {"rotation_error_mean_rad": float(np.concatenate(errors).mean())}
    if with_classes:
        out["accuracy"] = correct / len(labels)
    return out


def pretrain(
    train_objects: Sequence[str],
    heldout_objects: Sequence[str],
    out_dir: Path,
    config: EncoderConfig = EncoderConfig(),
    collision: str = "coacd",
    log: Any = print,
) -> tuple[Path, dict[str, Any]]:
    """Pre-train the encoder on ``train_objects``; write ``encoder.pt`` and ``metrics.json`` into ``out_dir``."""
    th.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    pools = object_pools(train_objects, collision)
    encoder, heads = PointNetEncoder(), PretrainHeads(len(train_objects))
    optim = th.optim.Adam([*encoder.parameters(), *heads.parameters()], lr=config.lr)
    sampler = CloudSampler(pools, config.num_points, config.jitter, rng)
    per_epoch = config.samples_per_object * len(train_objects)
    start = time.perf_counter()
    history = []
    for epoch in range(config.epochs):
        encoder.train()
        heads.train()
        labels = rng.permutation(np.repeat(np.arange(len(train_objects)), config.samples_per_object))
        losses = []
        for b in range(0, per_epoch, config.batch_size):
            lab = labels[b : b + config.batch_size]
            cur, goal, rel = sampler.batch(lab)
            logp, r_hat = heads(encoder(cur, goal))
            nll = nn.functional.nll_loss(logp, th.as_tensor(lab))
            loss = config.alpha * nll + (1 - config.alpha) * rotation_loss(r_hat, rel).mean()
            optim.zero_grad()
            loss.backward()
            optim.step()
            losses.append(loss.item())
        history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "seconds": time.perf_counter() - start})
        log(f"epoch {epoch + 1}/{config.epochs}: loss {history[-1]['loss']:.4f} ({history[-1]['seconds']:.0f} s)")
    metrics = {
        "train_objects": evaluate_encoder(encoder, heads, pools, config, seed=config.seed + 1),
        "heldout_objects": evaluate_encoder(encoder, heads, object_pools(heldout_objects, collision), config,
                                            seed=config.seed + 2, with_classes=False) if heldout_objects else {},
        "train_seconds": time.perf_counter() - start,
        "history": history,
    }  # fmt: skip
    path = out_dir / "encoder.pt"
    save_checkpoint(path, encoder, heads, config, list(train_objects), metrics)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
    return path, metrics


def save_checkpoint(path: Path, encoder: PointNetEncoder, heads: PretrainHeads, config: EncoderConfig,
                    classes: list[str], metrics: dict[str, Any]) -> None:  # fmt: skip
    """Write a checkpoint in the documented format (atomically)."""
    tmp = Path(path).with_suffix(".tmp")
    th.save({
        "format": CHECKPOINT_FORMAT,
        "encoder": encoder.state_dict(),
        "heads": heads.state_dict(),
        "config": dataclasses.asdict(config),
        "classes": classes,
        "cloud": {"num_points": config.num_points, "normals": True, "sampling": "surface", "normalize": True},
        "metrics": metrics,
    }, tmp)  # fmt: skip
    tmp.replace(path)


def load_encoder(path: str | Path) -> tuple[PointNetEncoder, dict[str, Any]]:
    """The encoder of a checkpoint and the checkpoint dict; a wrong file gets a clear error."""
    ckpt = th.load(path, map_location="cpu", weights_only=False)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint (make one with `dexbench train encoder`)")
    encoder = PointNetEncoder()
    encoder.load_state_dict(ckpt["encoder"])
    return encoder, ckpt
