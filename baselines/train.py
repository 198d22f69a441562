"""Training entry points of the three methods (and the encoder), with run folders, logs and resume.

A run folder holds ``run.json`` (variant, objects, seed, config), ``progress.csv`` (SB3's logger),
``checkpoints/`` (model + replay buffer every ``checkpoint_every`` env steps, used by ``resume``) and the final
``model.zip`` with ``dexbench_policy.json`` beside it (how ``dexbench eval`` loads and feeds the policy).
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.configs import BUDGETS, VARIANTS, TrainConfig
from dexbench.registration import MAX_EPISODE_STEPS

POLICY_SIDECAR = "dexbench_policy.json"


def _vec_env(variant: str, objects: Sequence[str], config: TrainConfig, seed: int):
    from dexbench.vector import make_sb3_vec_env
    from dexbench.wrappers import PointCloudObservation

    wrappers = [functools.partial(PointCloudObservation, num_points=config.num_points)] if variant == "geometry" else []
    n = len(objects) * config.envs_per_object
    return make_sb3_vec_env(list(objects), n, vectorization="subproc" if n > 4 else "dummy", wrappers=wrappers,
                            seed=seed, collision=config.collision)  # fmt: skip


def make_model(variant: str, env: Any, config: TrainConfig, seed: int = 0, finetune: bool = False):
    """A :class:`~baselines.sb3_ext.DexDDPG` with HER for ``variant`` on the SB3 vector env ``env``."""
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.her import HerReplayBuffer

    from baselines.buffers import CompactCloudHerReplayBuffer
    from baselines.extractors import GeometryAwareExtractor
    from baselines.sb3_ext import DexDDPG

    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    policy_kwargs: dict[str, Any] = {"net_arch": list(config.hidden)}
    buffer_kwargs: dict[str, Any] = {"n_sampled_goal": config.n_sampled_goal,
                                     "goal_selection_strategy": config.goal_selection_strategy}  # fmt: skip
    buffer_class = HerReplayBuffer
    if variant == "geometry":
        policy_kwargs |= {"features_extractor_class": GeometryAwareExtractor,
                          "features_extractor_kwargs": {"freeze": not finetune}}  # fmt: skip
        buffer_class = CompactCloudHerReplayBuffer
        buffer_kwargs |= {"collision": config.collision}
    n_actions = env.action_space.shape[0]
    return DexDDPG(
        "MultiInputPolicy",
        env,
        actor_lr=config.actor_lr,
        critic_lr=config.critic_lr,
        action_l2=config.action_l2,
        random_eps=config.random_eps,
        norm_clip=config.norm_clip,
        buffer_size=config.buffer_size,
        # HER samples whole episodes only: learn after every sub-env has finished one.
        learning_starts=max(config.learning_starts, env.num_envs * MAX_EPISODE_STEPS),
        batch_size=config.batch_size,
        tau=1.0 - config.polyak,
        gamma=config.gamma,
        train_freq=(config.steps_per_cycle, "step"),
        gradient_steps=config.updates_per_cycle,
        action_noise=NormalActionNoise(np.zeros(n_actions), config.action_noise * np.ones(n_actions)),
        replay_buffer_class=buffer_class,
        replay_buffer_kwargs=buffer_kwargs,
        policy_kwargs=policy_kwargs,
        seed=seed,
        device="cpu",
        verbose=0,
    )


def load_encoder_into(model: Any, checkpoint: str | Path) -> None:
    """Copy a pre-trained encoder into every features extractor of ``model`` (actor, critic, targets)."""
    from baselines.extractors import GeometryAwareExtractor
    from baselines.pointnet import load_encoder

    encoder, _ = load_encoder(checkpoint)
    copied = 0
    for module in model.policy.modules():
        if isinstance(module, GeometryAwareExtractor):
            module.encoder.load_state_dict(encoder.state_dict())
            copied += 1
    if copied == 0:
        raise ValueError("the model has no GeometryAwareExtractor to load an encoder into")


def train(
    variant: str,
    run_dir: str | Path,
    *,
    objects: Sequence[str],
    config: TrainConfig,
    seed: int = 0,
    encoder: str | Path | None = None,
    finetune: bool = False,
    resume: bool = False,
    budget: str | None = None,
    log: Any = print,
) -> Path:
    """Train ``variant`` on ``objects``; returns the final model path (``run_dir/model.zip``)."""
    import torch
    from stable_baselines3.common.logger import configure

    from baselines.sb3_ext import DexDDPG

    torch.set_num_threads(1)
    run_dir = Path(run_dir)
    ckpt_dir = run_dir / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    if variant == "geometry" and encoder is None:
        raise ValueError("the geometry-aware variant needs --encoder (a checkpoint from `dexbench train encoder`)")
    meta = {"variant": variant, "objects": list(objects), "seed": seed, "budget": budget, "config": config.to_dict(),
            "encoder": str(encoder) if encoder else None, "finetune": finetune}  # fmt: skip
    env = _vec_env(variant, objects, config, seed)
    latest = ckpt_dir / "latest.zip"
    if resume and latest.is_file():
        model = DexDDPG.load(latest, env=env, device="cpu")
        model.load_replay_buffer(ckpt_dir / "latest_replay_buffer.pkl")
        log(f"resumed from {latest} at {model.num_timesteps} env steps")
    else:
        if resume:
            log(f"no checkpoint in {ckpt_dir}; starting fresh")
        model = make_model(variant, env, config, seed, finetune)
        if encoder is not None:
            load_encoder_into(model, encoder)
        (run_dir / "run.json").write_text(json.dumps(meta, indent=1))
    model.set_logger(configure(str(run_dir), ["csv"]))
    chunk = config.checkpoint_every or config.total_env_steps
    start = time.perf_counter()
    while model.num_timesteps < config.total_env_steps:
        steps = min(chunk, config.total_env_steps - model.num_timesteps)
        model.learn(steps, reset_num_timesteps=False, log_interval=1)
        model.save(ckpt_dir / "latest.zip")
        model.save_replay_buffer(ckpt_dir / "latest_replay_buffer.pkl")
        rate = model.num_timesteps / max(time.perf_counter() - start, 1e-9)
        log(f"{variant}: {model.num_timesteps}/{config.total_env_steps} env steps ({rate:.0f} steps/s this session)")
    final = run_dir / "model.zip"
    model.save(final)
    sidecar = {"algorithm": "baselines.sb3_ext:DexDDPG", "variant": variant,
               "observation": "point_cloud" if variant == "geometry" else "state",
               "num_points": config.num_points, "collision": config.collision,
               "training_env_steps": int(model.num_timesteps), "training_objects": list(objects)}  # fmt: skip
    (run_dir / POLICY_SIDECAR).write_text(json.dumps(sidecar, indent=1))
    env.close()
    return final


def budget_config(budget: str, variant: str) -> TrainConfig:
    """The config of ``variant`` under a named budget (``smoke``, ``short``, ``paper``)."""
    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {sorted(BUDGETS)}, got {budget!r}")
    return BUDGETS[budget].configs[variant]


def eval_command(run_dir: Path, split: str, objects: Sequence[str] | None = None) -> str:
    """The ``dexbench eval`` command that puts a trained run on the leaderboard."""
    side = json.loads((Path(run_dir) / POLICY_SIDECAR).read_text())
    target = f"--objects {' '.join(objects)}" if objects else f"--split {split}"
    obs = ""
    if side["observation"] == "point_cloud":
        obs = f" --observation point_cloud --num-points {side['num_points']}"
    model = Path(run_dir) / "model.zip"
    return f"dexbench eval --policy {model} {target}{obs} --collision {side['collision']} --out results/<name>.json"
