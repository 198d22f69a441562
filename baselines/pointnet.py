"""The paper's two-stream PointNet encoder, its rotation loss, pre-training and checkpoint format.

Input: the current and the goal point cloud (points + normals) concatenated per point (2 x the cloud settings'
channels: 12 with normals); shared
1x1 convolutions 64-128-512 with batch norm and ReLU; max-point set to a 512-d feature. Pre-training heads: the
object class (log-softmax) and the relative rotation (9 values read as a 3x3 matrix). Loss:
``alpha * NLL + (1 - alpha) * L_rot`` with ``L_rot = 2 arcsin(min(1, ||R_hat - R||_F / (2 sqrt 2)))``.

Checkpoint (``torch.save`` dict, format ``dexbench-pointnet/1``): ``format``, ``encoder`` (state dict of
:class:`PointNetEncoder`), ``heads`` (state dict of the pre-training heads), ``config`` (the
:class:`EncoderConfig` as a dict), ``classes`` (object names of the class head), ``cloud`` (num_points,
normals, sampling, normalize: the ``PointCloudSettings`` the wrapper must produce), ``in_channels``, ``metrics``.
"""

from __future__ import annotations

import dataclasses
import io
import math
import pickle
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from scipy.spatial.transform import Rotation
from torch import nn

from dexbench.geometry import normalize_clouds
from dexbench_assets.fsio import atomic_write_bytes, atomic_write_json

CHECKPOINT_FORMAT = "dexbench-pointnet/1"
CPU = th.device("cpu")
FEATURE_DIM = 512


class PointNetEncoder(nn.Module):
    """Two-stream PointNet: (B, N, 6) current + (B, N, 6) goal clouds -> (B, 512)."""

    def __init__(self, in_channels: int = 12, feature_dim: int = FEATURE_DIM) -> None:
        super().__init__()
        self.in_channels, self.feature_dim = in_channels, feature_dim
        self.net = nn.Sequential(
            nn.Conv1d(in_channels, 64, 1),
            nn.BatchNorm1d(64),
            nn.ReLU(),
            nn.Conv1d(64, 128, 1),
            nn.BatchNorm1d(128),
            nn.ReLU(),
            nn.Conv1d(128, feature_dim, 1),
            nn.BatchNorm1d(feature_dim),
        )

    def forward(self, current: th.Tensor, goal: th.Tensor) -> th.Tensor:
        """Max-pooled per-point features of the concatenated clouds."""
        x = th.cat((current, goal), dim=-1).transpose(1, 2)  # (B, C, N)
        return self.net(x).max(dim=2).values


def _head(feature_dim: int, outputs: int) -> nn.Sequential:
    """The original's head (``models/pointnet.py:54-82``): fc 512, BN, ReLU, fc 256, dropout 0.3, BN, ReLU, fc."""
    return nn.Sequential(
        nn.Linear(feature_dim, 512),
        nn.BatchNorm1d(512),
        nn.ReLU(),
        nn.Linear(512, 256),
        nn.Dropout(p=0.3),
        nn.BatchNorm1d(256),
        nn.ReLU(),
        nn.Linear(256, outputs),
    )


class PretrainHeads(nn.Module):
    """Class and relative-rotation heads on top of the 512-d feature (512-256 with batch norm, dropout 0.3)."""

    def __init__(self, n_classes: int, feature_dim: int = FEATURE_DIM) -> None:
        super().__init__()
        self.cls = _head(feature_dim, n_classes)
        self.rot = _head(feature_dim, 9)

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
    """Pre-training settings (defaults: the original's ``arguments_pointnet.py`` / ``train_pointnet.py``).

    An epoch is ``samples_per_epoch`` samples. ``balanced_classes``: sample ``i`` of a shuffled epoch is of class
    ``i % n_classes``, so every class appears equally often (the original's ``target = index % num_classes``,
    ``train_pointnet.py:90``, under ``shuffle=True``); off, classes are drawn uniformly. The learning rate halves
    every ``lr_step_epochs`` epochs (``StepLR(5, 0.5)``, ``train_pointnet.py:167``); ``scheduler_before_epoch``
    steps it before each epoch, as ``train_pointnet.py:171-172`` does, so the first halving comes at epoch index 4
    (off: after each epoch, PyTorch's documented order, first halving at index 5). The jitter is added to
    training samples only (``data_aug``, ``train_pointnet.py:131-136``). ``clouds``: ``surface`` or
    ``original`` (``baselines.configs.CLOUD_KINDS``: the original draws mesh vertices, its engine's normals and
    normalises each cloud on its own, ``train_pointnet.py:62-80``).

    ``worker_streams``: 0 draws every sample's points, rotations and jitter from one stream over the whole run.
    ``W > 0`` replays the original's ``W`` DataLoader workers on torch 1.7.1: each worker process starts every
    epoch from the same copy of the dataset's ``RandomState`` and of NumPy's global state (which
    ``R.random()`` reads), so batch ``b`` is drawn by worker ``b % W`` from a stream that restarts each epoch and
    is the same in every worker. With the original's 4 workers and 100,000 samples per epoch that is about 25,000
    distinct rotation pairs over a 3M-sample run (the original: ``--workers 4``, ``arguments_pointnet.py:20``).
    """

    alpha: float = 0.459
    lr: float = 4.086e-4
    batch_size: int = 128
    epochs: int = 30
    samples_per_epoch: int = 100_000
    lr_step_epochs: int = 5
    lr_gamma: float = 0.5
    num_points: int = 128
    jitter: float = 0.00384
    seed: int = 0
    eval_samples_per_object: int = 20
    clouds: str = "original"
    balanced_classes: bool = True
    scheduler_before_epoch: bool = True
    worker_streams: int = 0


class CloudSampler:
    """Random (current, goal) cloud pairs of known objects in uniformly random SO(3) orientations."""

    def __init__(
        self,
        point_sets: Sequence[Any],
        num_points: int,
        jitter: float,
        rng: np.random.Generator,
        normals: bool = True,
        per_cloud: bool = False,
    ) -> None:
        self.point_sets, self.num_points, self.jitter = point_sets, num_points, jitter
        self.rng, self.normals, self.per_cloud = rng, normals, per_cloud

    def batch(self, labels: np.ndarray, rng: np.random.Generator | None = None) -> tuple[th.Tensor, ...]:
        """Clouds (B, N, C) x 2 and relative rotations (B, 3, 3) for class ``labels`` (jitter on points only).

        ``rng``: the stream to draw from (default: the sampler's own).
        """
        rng = self.rng if rng is None else rng
        b, n = len(labels), self.num_points
        pts = np.empty((b, n, 3))
        nrm = np.empty((b, n, 3))
        for i, label in enumerate(labels):
            pset = self.point_sets[label]
            idx = rng.integers(0, len(pset.points), n)
            pts[i], nrm[i] = pset.points[idx], pset.normals[idx]
        if self.per_cloud:
            pts = normalize_clouds(pts)
        r1 = Rotation.random(b, random_state=rng).as_matrix()
        r2 = Rotation.random(b, random_state=rng).as_matrix()

        def pose(rot: np.ndarray) -> np.ndarray:
            p = np.einsum("bij,bnj->bni", rot, pts)
            if self.jitter > 0:
                p = p + rng.normal(0.0, self.jitter, pts.shape)
            return np.concatenate([p, np.einsum("bij,bnj->bni", rot, nrm)], axis=-1) if self.normals else p

        rel = np.einsum("bij,bkj->bik", r2, r1)  # R2 R1^T maps the current cloud onto the goal cloud
        return (
            th.as_tensor(pose(r1), dtype=th.float32),
            th.as_tensor(pose(r2), dtype=th.float32),
            th.as_tensor(rel, dtype=th.float32),
        )


def object_point_sets(names: Sequence[str], settings: Any, collision: str = "coacd") -> list[Any]:
    """The wrapper's point sets of ``names`` under the cloud ``settings``."""
    from dexbench.geometry import point_set

    return [point_set(name, settings, collision) for name in names]


def evaluate_encoder(
    encoder: PointNetEncoder,
    heads: PretrainHeads,
    point_sets: Sequence[Any],
    config: EncoderConfig,
    seed: int,
    with_classes: bool = True,
    device: th.device = CPU,
    per_cloud: bool = False,
) -> dict[str, float]:
    """Accuracy (if the point sets are the classes) and mean geodesic rotation error; fresh rotations, no jitter."""
    sampler = CloudSampler(point_sets, config.num_points, 0.0, np.random.default_rng(seed), per_cloud=per_cloud)
    labels = np.repeat(np.arange(len(point_sets)), config.eval_samples_per_object)
    encoder.eval()
    heads.eval()
    correct, errors = 0, []
    with th.no_grad():
        for start in range(0, len(labels), 256):
            lab = labels[start : start + 256]
            cur, goal, rel = (x.to(device) for x in sampler.batch(lab))
            logp, r_hat = heads(encoder(cur, goal))
            correct += int((logp.argmax(-1).cpu().numpy() == lab).sum())
            r_hat64, rel64 = r_hat.cpu().numpy().astype(np.float64), rel.cpu().numpy().astype(np.float64)
            errors.append(geodesic_error(r_hat64, rel64))
    out = {"rotation_error_mean_rad": float(np.concatenate(errors).mean())}
    if with_classes:
        out["accuracy"] = correct / len(labels)
    return out


def epoch_labels(n_classes: int, config: EncoderConfig, rng: np.random.Generator) -> np.ndarray:
    """One epoch's class labels: a shuffled ``i % n_classes`` (``balanced_classes``) or uniform draws."""
    if config.balanced_classes:
        return rng.permutation(config.samples_per_epoch) % n_classes
    return rng.integers(0, n_classes, config.samples_per_epoch)


def epoch_streams(config: EncoderConfig, epoch_seed: int) -> list[np.random.Generator] | None:
    """The ``worker_streams`` draw streams of one epoch (``None``: the sampler's own stream).

    Every worker starts from the same state, and the state is the same every epoch (``epoch_seed`` is the
    run's, not the epoch's): the original's forked DataLoader workers, which never reseed NumPy.
    """
    if config.worker_streams <= 0:
        return None
    return [np.random.default_rng(epoch_seed) for _ in range(config.worker_streams)]


def _train_epoch(
    encoder: PointNetEncoder,
    heads: PretrainHeads,
    optim: Any,
    sampler: CloudSampler,
    n_classes: int,
    config: EncoderConfig,
    rng: np.random.Generator,
    device: th.device,
) -> float:
    """One epoch of ``samples_per_epoch`` samples; the mean loss."""
    encoder.train()
    heads.train()
    labels = epoch_labels(n_classes, config, rng)
    streams = epoch_streams(config, config.seed + 10_000)
    losses = []
    for k, b in enumerate(range(0, config.samples_per_epoch, config.batch_size)):
        lab = labels[b : b + config.batch_size]
        if len(lab) < 2:  # batch norm needs two samples
            continue
        stream = None if streams is None else streams[k % len(streams)]
        cur, goal, rel = (x.to(device) for x in sampler.batch(lab, stream))
        logp, r_hat = heads(encoder(cur, goal))
        nll = nn.functional.nll_loss(logp, th.as_tensor(lab, device=device))
        loss = config.alpha * nll + (1 - config.alpha) * rotation_loss(r_hat, rel).mean()
        optim.zero_grad()
        loss.backward()
        optim.step()
        losses.append(loss.item())
    return float(np.mean(losses))


def pretrain(
    train_objects: Sequence[str],
    heldout_objects: Sequence[str],
    out_dir: Path,
    config: EncoderConfig = EncoderConfig(),
    collision: str = "coacd",
    log: Any = print,
    device: th.device = CPU,
    settings: Any = None,
) -> tuple[Path, dict[str, Any]]:
    """Pre-train the encoder on ``train_objects``; write ``encoder.pt`` and ``metrics.json`` into ``out_dir``."""
    from baselines.clouds import make_settings

    settings = settings or make_settings(config.num_points, config.clouds)
    th.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    point_sets = object_point_sets(train_objects, settings, collision)
    encoder = PointNetEncoder(in_channels=2 * settings.channels).to(device)
    heads = PretrainHeads(len(train_objects)).to(device)
    optim = th.optim.Adam([*encoder.parameters(), *heads.parameters()], lr=config.lr)
    scheduler = th.optim.lr_scheduler.StepLR(optim, step_size=config.lr_step_epochs, gamma=config.lr_gamma)
    sampler = CloudSampler(
        point_sets, config.num_points, config.jitter, rng, normals=settings.normals, per_cloud=settings.per_cloud
    )
    start = time.perf_counter()
    history = []
    for epoch in range(config.epochs):
        if config.scheduler_before_epoch:  # the original's order; PyTorch warns of it, so quietly
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=r"Detected call of `lr_scheduler.step\(\)`")
                scheduler.step()
        loss = _train_epoch(encoder, heads, optim, sampler, len(train_objects), config, rng, device)
        history.append(
            {"epoch": epoch + 1, "loss": loss, "lr": scheduler.get_last_lr()[0], "seconds": time.perf_counter() - start}
        )
        if not config.scheduler_before_epoch:
            scheduler.step()
        log(f"epoch {epoch + 1}/{config.epochs}: loss {loss:.4f} ({history[-1]['seconds']:.0f} s)")
    heldout = object_point_sets(heldout_objects, settings, collision) if heldout_objects else []
    metrics = {
        "train_objects": evaluate_encoder(
            encoder, heads, point_sets, config, config.seed + 1, device=device, per_cloud=settings.per_cloud
        ),
        "heldout_objects": evaluate_encoder(
            encoder,
            heads,
            heldout,
            config,
            config.seed + 2,
            with_classes=False,
            device=device,
            per_cloud=settings.per_cloud,
        )
        if heldout
        else {},
        "train_seconds": time.perf_counter() - start,
        "history": history,
    }
    path = out_dir / "encoder.pt"
    save_checkpoint(path, encoder.cpu(), heads.cpu(), config, list(train_objects), metrics, settings)
    atomic_write_json(out_dir / "metrics.json", metrics)
    return path, metrics


def save_checkpoint(
    path: Path,
    encoder: PointNetEncoder,
    heads: PretrainHeads,
    config: EncoderConfig,
    classes: list[str],
    metrics: dict[str, Any],
    settings: Any,
) -> None:
    """Write a checkpoint in the documented format (atomically)."""
    buf = io.BytesIO()
    th.save(
        {
            "format": CHECKPOINT_FORMAT,
            "encoder": encoder.state_dict(),
            "in_channels": encoder.in_channels,
            "heads": heads.state_dict(),
            "config": dataclasses.asdict(config),
            "classes": classes,
            "cloud": settings.to_dict(),
            "metrics": metrics,
        },
        buf,
    )
    atomic_write_bytes(path, buf.getvalue())


def load_encoder(path: str | Path) -> tuple[PointNetEncoder, dict[str, Any]]:
    """The encoder of a checkpoint and the checkpoint dict; a wrong file gets a clear error."""
    try:
        ckpt = th.load(path, map_location="cpu", weights_only=True)  # tensors and plain data: no code runs
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as err:
        raise ValueError(
            f"{path} is not a readable {CHECKPOINT_FORMAT} checkpoint ({type(err).__name__}); make "
            "one with `dexbench train encoder`"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint (make one with `dexbench train encoder`)")
    encoder = PointNetEncoder(in_channels=int(ckpt.get("in_channels", 12)))
    encoder.load_state_dict(ckpt["encoder"])
    return encoder, ckpt
