"""Training entry points of the three methods, with run folders, progress, checkpoints and resume.

A run folder holds ``run.json`` (format ``dexbench-run/1``, :mod:`baselines.run_folder`: task, variant, objects,
seed, config), ``progress.csv`` (one row per cycle), ``checkpoints/`` (``latest-<cycle>.zip`` model + normaliser,
``replay-<cycle>.npz`` episodes, ``state.json`` counters and those names; every ``checkpoint_every`` env steps;
``resume`` continues from them), and the final ``model.zip`` with the policy card ``dexbench_policy.json`` beside it
(how ``dexbench eval`` loads and feeds the policy).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import dexbench
from baselines.configs import BUDGETS, TrainConfig, variant_spec
from dexbench.backends import DEFAULT_BACKEND, backend_class
from dexbench.checks import is_int
from dexbench.env_settings import EnvSettings
from dexbench_assets.fsio import atomic_write_json, atomic_write_text

LOG_FIELDS = ("cycle", "env_steps", "success_rate", "actor_loss", "critic_loss", "collect_s", "update_s")


def budget_config(budget: str, variant: str, n_objects: int | None = None) -> TrainConfig:
    """The config of ``variant`` under a named budget (``smoke``, ``short``, ``paper``).

    With ``n_objects`` training objects other than the budget's, a multi-task config keeps its envs and
    rollouts *per object* (the paper: 5 of each per object).
    """
    from dexbench.objects import objects_of

    if budget not in BUDGETS:
        raise ValueError(f"budget must be one of {sorted(BUDGETS)}, got {budget!r}")
    config = BUDGETS[budget].configs[variant]
    if variant_spec(variant).one_object or n_objects is None:
        return config
    base = len(objects_of(BUDGETS[budget].multitask_objects))
    envs_per_object = max(1, config.num_envs // base)
    passes = config.rollouts_per_cycle // config.num_envs
    return config.replace(num_envs=envs_per_object * n_objects, rollouts_per_cycle=passes * envs_per_object * n_objects)


def make_vec_env(
    variant: str,
    objects: Sequence[str],
    config: TrainConfig,
    seed: int,
    cloud: Any = None,
    env: EnvSettings | None = None,
    task: str = "rotate",
    backend: str = "cpu",
    max_episode_steps: int | None = None,
):
    """SB3 ``VecEnv`` over the batched vector env of ``task``: ``num_envs`` sub-envs, each object its own.

    ``dexbench.make_sb3_vec_env(..., vectorization="batched")``: one process, MuJoCo's batched stepping on a
    thread pool, autoreset in the ending step; the geometry variant adds the batched point-cloud wrapper with the
    run's ``cloud`` settings. ``env``: the budget's env settings (:func:`training_env`: on the config's
    collision); ``max_episode_steps``: the episode length (the task's by default). ``backend``: the vector env's
    simulation backend (``cpu``, or ``warp`` with the ``warp`` extra).
    """
    from functools import partial

    from dexbench.vector.point_cloud import BatchedPointCloudObservation

    kwargs = {
        **training_env(config, task, env).make_kwargs(),
        "max_episode_steps": episode_steps(task, max_episode_steps),
    }
    shared = config.clouds == "original"  # the original's envs of one object drew the same points
    wrappers = (
        (partial(BatchedPointCloudObservation, settings=cloud, shared_object_draws=shared),)
        if observes_clouds(variant, config)
        else ()
    )
    if backend != DEFAULT_BACKEND:
        kwargs["backend"] = backend
    return dexbench.make_sb3_vec_env(
        list(objects),
        config.num_envs,
        vectorization="batched",
        wrappers=wrappers,
        seed=seed,
        task=task,
        **kwargs,
    )


def observes_clouds(variant: str, config: TrainConfig) -> bool:
    """Whether a run observes point clouds: the geometry variant, but for its constant-feature control."""
    return variant_spec(variant).geometry and config.observes_clouds


def _policy(variant: str, config: TrainConfig, cloud: Any, finetune: bool) -> tuple[Any, dict[str, Any]]:
    from baselines.geometry_nets import GeometryPolicy

    kwargs: dict[str, Any] = {"net_arch": list(config.hidden)}
    if not variant_spec(variant).geometry:
        return "MultiInputPolicy", kwargs
    kwargs["geometry"] = {
        "in_channels": 2 * cloud.channels,
        "critic_outputs": config.critic_outputs,
        "freeze": not finetune,
        "bn_train": config.encoder_bn_train,
    }
    if config.point_features != "encoder" or config.feature_norm:  # the keys older runs' models never had
        kwargs["geometry"] |= {
            "point_features": config.point_features,
            "feature_norm": config.feature_norm,
            "feature_clip": config.norm_clip,
        }
    return GeometryPolicy, kwargs


def make_model(
    variant: str,
    env: Any,
    config: TrainConfig,
    seed: int = 0,
    finetune: bool = False,
    cloud: Any = None,
    device: str = "cpu",
):
    """A :class:`~baselines.sb3_ext.DexDDPG` for ``variant`` on ``env`` (trained by :mod:`baselines.cycle`)."""
    from stable_baselines3.common.buffers import DictReplayBuffer

    from baselines.clouds import run_settings
    from baselines.sb3_ext import DexDDPG

    variant_spec(variant)  # a ValueError naming the variants
    policy, policy_kwargs = _policy(variant, config, cloud or run_settings(config), finetune)
    return DexDDPG(
        policy,
        env,
        norm_clip=config.norm_clip,
        obs_clip=config.obs_clip,
        norm_prior=config.normalizer_prior,
        buffer_size=1,
        replay_buffer_class=DictReplayBuffer,  # the cycle trainer keeps its own episode buffers
        tau=1.0 - config.polyak,
        gamma=config.gamma,
        policy_kwargs=policy_kwargs,
        seed=seed,
        device=device,
        verbose=0,
    )


def load_encoder_into(model: Any, checkpoint: str | Path, cloud: Any = None) -> None:
    """Copy a pre-trained PointNet into the four networks of ``model`` (actor, critic, targets)."""
    from baselines.pointnet import load_encoder
    from dexbench.geometry import PointCloudSettings

    encoder, ckpt = load_encoder(checkpoint)
    if cloud is not None and encoder.in_channels != 2 * cloud.channels:
        raise ValueError(
            f"{checkpoint}: the encoder takes {encoder.in_channels} channels, the run's clouds give "
            f"{2 * cloud.channels}; pre-train with the same cloud settings"
        )
    theirs = ckpt.get("cloud") or {}
    if cloud is not None and theirs:
        differ = [
            k
            for k in ("sampling", "normalization", "vertex_normals", "normals")
            if theirs.get(k, PointCloudSettings().to_dict()[k]) != getattr(cloud, k)
        ]
        if differ:
            pairs = ", ".join(f"{k} {theirs.get(k)!r} vs {getattr(cloud, k)!r}" for k in differ)
            kind = "original" if cloud.per_cloud else "surface"
            raise ValueError(
                f"{checkpoint}: the encoder was pre-trained on other clouds than the run's ({pairs}); "
                f"pre-train with `dexbench train encoder --clouds {kind}`"
            )
    if not getattr(model.policy, "pointnets", lambda: [])():
        raise ValueError("the model has no PointNet to load an encoder into")
    for net in model.policy.pointnets():
        net.load_state_dict(encoder.state_dict())


def training_env(config: TrainConfig, task: str = "rotate", env: EnvSettings | None = None) -> EnvSettings:
    """The training envs' settings: the budget's ``env`` (else the task's defaults) on ``config.collision``.

    The one place a recipe's collision meets the env settings (the card, the run record and every env take it).
    """
    return (env or EnvSettings(task=task)).replace(task=task, collision=config.collision)


def episode_steps(task: str = "rotate", max_episode_steps: int | None = None) -> int:
    """Episode length of the training envs: ``max_episode_steps``, by default the task's (100)."""
    from dexbench.tasks import get_task

    return int(get_task(task).max_episode_steps if max_episode_steps is None else max_episode_steps)


def reward_function(objects: Sequence[str], env: EnvSettings) -> Callable:
    """The env's batched ``compute_reward(achieved_goal, desired_goal)`` (one in-process env, for HER)."""
    probe = env.make(objects[0]).unwrapped
    return lambda achieved, desired: probe.compute_reward(achieved, desired, None)


def check_inputs(
    variant: str,
    objects: Sequence[str],
    config: TrainConfig,
    seed: int,
    encoder: str | Path | None,
    task: str = "rotate",
    finetune: bool = False,
) -> None:
    """Every argument, before any work: one-line ``ValueError``/``FileNotFoundError`` naming the input."""
    from dexbench.tasks import get_task

    get_task(task)  # a ValueError naming the tasks
    variant_spec(variant)  # a ValueError naming the variants
    if not is_int(seed) or not 0 <= seed < 2**32:
        raise ValueError(f"--seed must be an integer in [0, 2**32), got {seed!r}")
    config.check(len(objects))
    if variant_spec(variant).geometry and not config.observes_clouds:
        if encoder is not None or finetune:
            raise ValueError(
                "the constant-feature control (point_features='constant') has no PointNet: drop "
                "--encoder and --finetune"
            )
    elif variant_spec(variant).geometry:
        if finetune and config.point_features == "cached":
            raise ValueError("point_features='cached' stores a frozen encoder's feature: it cannot --finetune")
        if encoder is None:
            raise ValueError("the geometry-aware variant needs --encoder (a checkpoint from `dexbench train encoder`)")
        if not Path(encoder).is_file():
            raise FileNotFoundError(f"--encoder {encoder}: no such file (make one with `dexbench train encoder`)")
        from baselines.pointnet import load_encoder

        load_encoder(encoder)  # a wrong file fails here, before any env is built


def _log_row(path: Path, stats: Any, fresh: bool) -> None:
    row = dataclasses.asdict(stats)
    with path.open("w" if fresh else "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(LOG_FIELDS))
        if fresh:
            writer.writeheader()
        writer.writerow({k: row[k] for k in LOG_FIELDS})


class _Progress:
    """A progress bar (env steps, success rate, ETA) on stderr, or nothing."""

    def __init__(self, total: int, initial: int, label: str, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="step", unit_scale=True, desc=label, smoothing=0.1)

    def update(self, stats: Any, steps: int) -> None:
        if self.bar is not None:
            self.bar.set_postfix(success=f"{stats.success_rate:.2f}", refresh=False)
            self.bar.update(steps)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _checkpoint(run_dir: Path, trainer: Any) -> None:
    """Model + normaliser, episodes and counters: what ``resume`` needs.

    The model and episodes go to new files named by the cycle; ``state.json``, written atomically last, names
    them. A process killed at any point leaves the previous checkpoint whole (its files go only after the swap); what a
    killed one left behind (a half-written temp file, the files it had not yet removed) goes at the next checkpoint.
    """
    ckpt = run_dir / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    for stale in ckpt.glob(".*.tmp"):  # a killed run's half-written file (the run folder's lock is ours)
        stale.unlink(missing_ok=True)
    old = _checkpoint_files(ckpt)
    files = {"model": f"latest-{trainer.cycles}.zip", "replay": f"replay-{trainer.cycles}.npz"}
    trainer.model.save(ckpt / files["model"])
    trainer.replay.save(ckpt / files["replay"])
    atomic_write_json(ckpt / "state.json", {"env_steps": trainer.env_steps, "cycles": trainer.cycles, **files})
    stale = set(old.values()) | {
        p.name for p in ckpt.iterdir() if any(r.fullmatch(p.name) for r in CHECKPOINT_NAMES.values())
    }
    for name in stale - set(files.values()):  # the previous checkpoint's, and any a killed run left unswept
        (ckpt / name).unlink(missing_ok=True)


#: The files ``state.json`` may name: those the trainer writes, inside ``checkpoints/``.
CHECKPOINT_NAMES = {"model": re.compile(r"latest(-\d{1,12})?\.zip"), "replay": re.compile(r"replay(-\d{1,12})?\.npz")}


def read_state(ckpt: Path) -> dict[str, Any]:
    """``checkpoints/state.json``, every field checked; a damaged one is a one-line ``ValueError`` naming it."""
    path = ckpt / "state.json"
    if not path.is_file():
        return {}
    try:
        state = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
        raise ValueError(
            f"{path} is damaged ({type(err).__name__}); remove the run folder's checkpoints/ to start afresh"
        ) from None
    if not isinstance(state, dict):
        raise ValueError(f"{path} is not a checkpoint state (a JSON object)")
    for key in ("env_steps", "cycles"):
        value = state.get(key)
        if type(value) is not int or not 0 <= value <= 10**13:
            raise ValueError(f"{path}: {key} must be a non-negative integer, got {value!r:.40}")
    for key, pattern in CHECKPOINT_NAMES.items():
        name = state.get(key, "latest.zip" if key == "model" else "replay.npz")
        if not isinstance(name, str) or not pattern.fullmatch(name):
            raise ValueError(f"{path}: {key} must name a file the trainer writes in checkpoints/, got {name!r:.60}")
    return state


def _checkpoint_files(ckpt: Path) -> dict[str, str]:
    """The model and episode files ``state.json`` names (a checkpoint written before it named them: fixed names)."""
    state = read_state(ckpt)
    return {"model": state.get("model", "latest.zip"), "replay": state.get("replay", "replay.npz")}


def _truncate_progress(path: Path, cycles: int) -> None:
    """Drop the ``progress.csv`` rows of cycles after the checkpoint (a resumed run logs them again)."""
    if not path.is_file():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = lines[:1] + [line for line in lines[1:] if int(line.split(",", 1)[0]) <= cycles]
    if len(kept) != len(lines):
        atomic_write_text(path, "".join(kept))


def _resume(run_dir: Path, trainer: Any, log: Callable[[str], None]) -> bool:
    """Load the run folder's checkpoint into ``trainer``; False when there is none."""
    from baselines.sb3_ext import DexDDPG

    ckpt = run_dir / "checkpoints"
    if not (ckpt / "state.json").is_file():
        log(f"no checkpoint in {ckpt}; starting fresh")
        return False
    files = _checkpoint_files(ckpt)
    try:
        loaded = DexDDPG.load(ckpt / files["model"], env=trainer.env, device=trainer.device)
    except Exception as err:  # noqa: BLE001 - any damage of the run's own checkpoint is one line
        raise ValueError(
            f"{ckpt / files['model']} cannot be resumed ({type(err).__name__}); remove the run "
            "folder's checkpoints/ to start afresh"
        ) from None
    trainer.model.policy.load_state_dict(loaded.policy.state_dict())
    trainer.model.actor.optimizer.load_state_dict(loaded.actor.optimizer.state_dict())
    trainer.model.critic.optimizer.load_state_dict(loaded.critic.optimizer.state_dict())
    trainer.model.normalizer = loaded.normalizer
    trainer.model.feature_normalizer = getattr(loaded, "feature_normalizer", None)
    try:
        trainer.replay.load(ckpt / files["replay"])
    except (OSError, ValueError, KeyError, SyntaxError, TypeError, EOFError) as err:
        raise ValueError(
            f"{ckpt / files['replay']} cannot be resumed ({str(err).splitlines()[0][:120] or err!r}); "
            "remove the run folder's checkpoints/ to start afresh"
        ) from None
    state = read_state(ckpt)
    trainer.env_steps, trainer.cycles = state["env_steps"], state["cycles"]
    _truncate_progress(run_dir / "progress.csv", trainer.cycles)
    _truncate_progress(run_dir / "health.csv", trainer.cycles)
    trainer.model.num_timesteps = trainer.env_steps
    log(f"resumed from {ckpt} at {trainer.env_steps} env steps")
    return True


def write_card(
    run_dir: Path,
    variant: str,
    objects: Sequence[str],
    config: TrainConfig,
    seed: int,
    env_steps: int,
    cloud: Any,
    hyperparameters: dict[str, Any],
    env: EnvSettings,
) -> Path:
    """The policy card (``dexbench.eval.card.PolicyCard``) beside ``model.zip``: how ``dexbench eval`` loads it.

    It states the ``task`` (and the task's ``env_id``, e.g. ``DexReorient-cube-v2``): ``dexbench eval`` evaluates
    the policy on that task only.
    """
    from dexbench.eval.card import PolicyCard

    observation = "point_cloud" if observes_clouds(variant, config) else "state"
    card = PolicyCard(
        method_name=f"ddpg-her-{variant}",
        algorithm="DDPG+HER",
        loader="dexddpg",
        observation=observation,
        point_cloud=cloud.to_dict() if observes_clouds(variant, config) else None,
        task=env.task,
        env_id=env.env_id(objects[0]),
        env_kwargs=env.to_json(),
        training={"objects": list(objects), "env_steps": int(env_steps), "seed": int(seed), "variant": variant},
        hyperparameters=hyperparameters,
    )
    return card.write(run_dir)


def _stored_run(run_dir: Path, resume: bool, meta: dict[str, Any], log: Callable[[str], None]) -> dict | None:
    """The folder's run.json when ``resume`` continues it (checked against ``meta``); None for a new run."""
    from baselines.run_folder import RUN_FILE, check_resumable, read_run

    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"--run-dir {run_dir} is a file; choose a folder")
    if not (run_dir / RUN_FILE).exists():
        if resume:
            log(f"no run in {run_dir}; starting fresh")
        return None
    if not resume:
        raise ValueError(f"{run_dir} already holds a run: pass --resume to continue it, or choose another --run-dir")
    stored = read_run(run_dir)
    check_resumable(run_dir, stored, meta)
    return stored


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
    env: EnvSettings | None = None,
    task: str = "rotate",
    log: Callable[[str], None] = print,
    progress: bool = True,
    threads: int = 1,
    backend: str = "cpu",
    callback: Any = None,
) -> Path:
    """Train ``variant`` on ``objects`` of ``task`` with the cycle scheme; returns ``run_dir/model.zip``.

    ``threads``: torch threads on a CPU device (1 by default: the vector env's batch threads use the others).
    ``backend``: the training envs' simulation backend. On ``warp`` every variant collects on the device
    (:mod:`baselines.device_collection`: actor, noise, controls and the geometry variant's clouds there, the
    episode to the host once at its end). Evaluation runs on ``cpu`` either way. One training per run folder at a
    time: a second one (a re-run while a killed sweep's job still trains there, say) fails at once, saying so.
    ``env``: the budget's env settings (:func:`training_env`). ``callback``: SB3 callback(s) of the training
    loop (``DexDDPG.learn``: ``CheckpointCallback``, ``EvalCallback``, ...), beside the run folder's own logging.
    """
    import filelock

    from dexbench.eval.outputs import path_lock

    args = dict(
        objects=objects,
        config=config,
        seed=seed,
        encoder=encoder,
        finetune=finetune,
        resume=resume,
        budget=budget,
        env=training_env(config, task, env),
        log=log,
        progress=progress,
        threads=threads,
        backend=backend,
        callback=callback,
    )
    try:
        with path_lock(Path(run_dir)):
            return _train_run(variant, Path(run_dir), **args)
    except filelock.Timeout:
        raise ValueError(
            f"{run_dir}: another training is writing this run folder now; wait for it to end (then "
            "--resume it) or choose another --run-dir"
        ) from None


def _train_run(
    variant: str,
    run_dir: Path,
    *,
    objects: Sequence[str],
    config: TrainConfig,
    seed: int,
    encoder: str | Path | None,
    finetune: bool,
    resume: bool,
    budget: str | None,
    env: EnvSettings,
    log: Callable[[str], None],
    progress: bool,
    threads: int,
    backend: str,
    callback: Any,
) -> Path:
    """:func:`train`, holding the run folder's lock."""
    import torch

    from baselines.clouds import CloudPoser, run_settings
    from baselines.cycle import CycleTrainer, resolve_device
    from baselines.run_folder import run_meta, write_run

    run_dir, task = Path(run_dir), env.task
    check_inputs(variant, objects, config, seed, encoder, task, finetune)
    meta = run_meta(
        task=task,
        variant=variant,
        objects=list(objects),
        seed=seed,
        budget=budget,
        config=config.to_dict(),
        encoder=str(encoder) if encoder else None,
        finetune=finetune,
        env=env,
        backend=backend,
    )
    stored = _stored_run(run_dir, resume, json.loads(json.dumps(meta)), log)
    device = resolve_device(config.device)
    if device.type == "cpu":
        torch.set_num_threads(threads)
    cloud = run_settings(config)
    venv = make_vec_env(variant, objects, config, seed, cloud, env, task, backend)
    try:
        model = make_model(variant, venv, config, seed, finetune, cloud, device=str(device))
        if encoder is not None:
            load_encoder_into(model, encoder, cloud)
        poser = CloudPoser(objects, cloud, config.collision, device) if observes_clouds(variant, config) else None
        reward = reward_function(objects, env)
        trainer = CycleTrainer(
            model, venv, objects, config, reward, seed=seed, poser=poser, horizon=episode_steps(task)
        )
        if backend_class(backend).supports_device_steps:  # collect whole passes on the worlds' device
            if config.point_features == "cached":
                raise ValueError("point_features='cached' collects on the cpu backend (drop --backend warp)")
            trainer.collect_on_device()
        resumed = stored is not None and _resume(run_dir, trainer, log)
        run_dir.mkdir(parents=True, exist_ok=True)
        write_run(run_dir, stored if resumed else meta)
        _loop(run_dir, trainer, config, variant, fresh_log=not resumed, progress=progress, callback=callback)
        final = run_dir / "model.zip"
        model.save(final)
        write_card(
            run_dir,
            variant,
            objects,
            config,
            seed,
            trainer.env_steps,
            cloud,
            {k: meta[k] for k in ("budget", "config", "finetune")},
            env,
        )
        from baselines.checkpoint import export_policy

        export_policy(final, run_dir / POLICY_DIR)  # weights only: dexbench eval loads it without trusting code
    finally:
        venv.close()
    return final


#: The run folder's weights-only policy checkpoint (actor, normaliser and card; ``baselines.checkpoint``).
POLICY_DIR = "policy"


def sb3_logger(run_dir: Path) -> Any:
    """SB3's logger writing ``<run_dir>/logs/``: CSV always, TensorBoard event files when tensorboard is installed."""
    import importlib.util

    from stable_baselines3.common.logger import configure

    formats = ["csv"] + (["tensorboard"] if importlib.util.find_spec("tensorboard") else [])
    return configure(str(run_dir / "logs"), formats)


def _log_health(path: Path, stats: Any) -> None:
    """A ``health.csv`` row: cycle, env steps, the figures (the SB3 logger gets them as ``health/`` keys)."""
    row = {"cycle": stats.cycle, "env_steps": stats.env_steps, **stats.health}
    fresh = not path.is_file()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if fresh:
            writer.writeheader()
        writer.writerow(row)


def _record(logger: Any, row: dict[str, Any]) -> None:
    from baselines.sb3_ext import record_cycle

    record_cycle(logger, row)
    logger.dump(step=int(row["env_steps"]))


def _loop(
    run_dir: Path,
    trainer: Any,
    config: TrainConfig,
    variant: str,
    fresh_log: bool,
    progress: bool,
    callback: Any = None,
) -> None:
    """Cycles to the budget in SB3's loop with the bar, ``progress.csv`` rows, SB3's logger and checkpoints.

    ``DexDDPG.learn`` runs the cycles, with SB3 ``callback`` (if any) on every vector step. The SB3 logger
    (``logs/``) mirrors ``progress.csv``: a resumed run writes the kept rows into it again first.
    """
    bar = _Progress(config.total_env_steps, trainer.env_steps, variant, progress)
    state = {"fresh": fresh_log, "next_ckpt": trainer.env_steps + (config.checkpoint_every or config.total_env_steps)}
    logger = sb3_logger(run_dir)
    if not fresh_log and (run_dir / "progress.csv").is_file():
        with (run_dir / "progress.csv").open(newline="") as f:
            for row in csv.DictReader(f):
                _record(logger, row)

    def on_cycle(stats: Any) -> None:
        _log_row(run_dir / "progress.csv", stats, state["fresh"])
        if stats.health is not None:  # the point branch's health (baselines.branch_health)
            _log_health(run_dir / "health.csv", stats)
        state["fresh"] = False
        bar.update(stats, trainer.steps_per_cycle)
        if trainer.env_steps >= state["next_ckpt"] or trainer.env_steps >= config.total_env_steps:
            _checkpoint(run_dir, trainer)
            state["next_ckpt"] = trainer.env_steps + (config.checkpoint_every or config.total_env_steps)

    trainer.model.set_logger(logger)
    try:
        trainer.model.learn(config.total_env_steps - trainer.env_steps, callback=callback, on_cycle=on_cycle)
    finally:
        bar.close()
        logger.close()


def eval_command(
    run_dir: Path, split: str, objects: Sequence[str] | None = None, task: str = "rotate", track: str | None = None
) -> str:
    """The ``dexbench eval`` command that puts a trained run on the leaderboard (of ``task``, on ``track``).

    It evaluates the run's weights-only checkpoint (``<run_dir>/policy``), which loads without
    ``--trust-policy-code``, and writes its result into the working directory.
    """
    target = f"--objects {' '.join(objects)}" if objects else f"--split {split}"
    on_track = f" --track {track}" if track else ""
    name = Path(run_dir).name
    return (
        f"dexbench eval --policy {Path(run_dir) / POLICY_DIR} --task {task}{on_track} {target} "
        f"--out {name}-{objects[0] if objects else split}.json"
    )
