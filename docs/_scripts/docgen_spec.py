"""Environment reference fragments: observation, action, config, pipeline, eval and id tables."""

from __future__ import annotations

import dataclasses

from docgen_common import OUT, _described_fields, _table, _version_history, _write


def gen_spec() -> None:
    """Observation layout, action mapping, config fields, version history, registered ids."""
    from dexbench.scene_cache import object_model

    model = object_model("cube", "convex_hull").model
    gen_obs_table(model)
    gen_action_tables(model)
    gen_settings_tables()
    gen_ids_table()


#: The paper's name (section *Environment*) of each observation block of ``dexbench.layout.OBS_LAYOUT``.
PAPER_NAMES = {
    "hand_qpos": "`s_r` joint angles",
    "hand_qvel": "`s_r` joint velocities",
    "object_pos": "`s_o` Cartesian coordinates",
    "object_quat": "`s_o` quaternion",
    "object_linvel": "`s_o` translational velocities",
    "object_angvel": "`s_o` rotational velocities",
}


def gen_obs_table(model) -> None:
    """One row per observation index (from ``OBS_LAYOUT``), checked against the compiled model's slices."""
    from dexbench.layout import OBS_DIM, OBS_LAYOUT
    from dexbench.scene_cache import state_slices

    rows = [
        [
            str(block.start + i),
            block.description,
            f"`{label}`" if block.name.startswith("hand") else label,
            block.unit,
            PAPER_NAMES[block.name],
        ]
        for block in OBS_LAYOUT
        for i, label in enumerate(block.labels)
    ]
    hand_q = state_slices(model).hand_qpos
    if len(rows) != OBS_DIM or hand_q.stop - hand_q.start != OBS_LAYOUT.hand_qpos.size:
        raise RuntimeError(f"observation layout ({len(rows)} rows) disagrees with OBS_DIM ({OBS_DIM}) or the model")
    _write(
        OUT / "obs_table.md",
        _table(["index", "quantity", "component", "unit", "paper"], rows, "|---:|---|---|---|---|"),
    )


def gen_action_tables(model) -> None:
    """Each actuator's joint and control range, and the facts about coupled joints."""
    import mujoco

    from dexbench.hands import shadow as hand

    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    arows = []
    for i, name in enumerate(hand.ACTUATORS):
        act = model.actuator(name)
        if int(act.id) != i:
            raise RuntimeError(f"actuator {name} is not at ctrl index {i}")
        trn = int(model.actuator_trnid[i, 0])
        target = model.joint(trn).name if int(model.actuator_trntype[i]) == int(mujoco.mjtTrn.mjTRN_JOINT) else "?"
        c, h = (hi[i] + lo[i]) / 2, (hi[i] - lo[i]) / 2
        arows.append([str(i), f"`{name}`", f"`{target}`", f"{lo[i]:.3f}", f"{hi[i]:.3f}", f"{c:.4f}", f"{h:.4f}"])
    _write(
        OUT / "action_table.md",
        _table(
            ["index", "actuator", "joint", "ctrl low (rad)", "ctrl high (rad)", "centre", "half range"],
            arows,
            "|---:|---|---|---:|---:|---:|---:|",
        ),
    )
    coupled = [
        j
        for j in hand.JOINTS
        if not any(model.joint(int(model.actuator_trnid[i, 0])).name == j for i in range(model.nu))
    ]
    _write(
        OUT / "action_facts.md",
        f"The compiled model has {model.nu} actuators (all joint transmissions) and "
        f"`opt.timestep` = {model.opt.timestep:g} s. The {len(coupled)} hand joints no actuator drives "
        f"(coupled to their neighbours by the model's tendons): {', '.join(f'`{j}`' for j in coupled)}.\n",
    )


def gen_settings_tables() -> None:
    """Each task's config table and version history, PipelineParams, EvalSettings and bootstrap tables."""
    from dexbench.tasks import TASKS

    for task in TASKS.values():
        cfg = task.default_config()
        descs = _described_fields(task.config_class)
        crow = [[f"`{f.name}`", f"`{getattr(cfg, f.name)!r}`", descs.get(f.name, "")] for f in dataclasses.fields(cfg)]
        _write(OUT / f"config_table_{task.name}.md", _table(["field", "default", "meaning"], crow))
        _write(OUT / f"version_history_{task.name}.md", _version_history(task.doc))

    from dexbench_assets import PIPELINE_VERSION, PipelineParams

    prow = [[f"`{f.name}`", f"`{f.default!r}`"] for f in dataclasses.fields(PipelineParams)]
    _write(
        OUT / "pipeline_params.md",
        _table(["`PipelineParams` field", "default"], prow)
        + f"\n`PIPELINE_VERSION` = {PIPELINE_VERSION} (part of every cache key).\n",
    )

    from dexbench.eval import EvalSettings
    from dexbench.eval.results import BOOTSTRAP

    edescs = _described_fields(EvalSettings)
    ev = EvalSettings()
    erow = [[f"`{f.name}`", f"`{getattr(ev, f.name)!r}`", edescs.get(f.name, "")] for f in dataclasses.fields(ev)]
    _write(
        OUT / "eval_settings.md",
        _table(["field", "default", "meaning"], erow)
        + f"\nPer object and training run: {ev.episodes} episodes of {ev.max_steps} steps (fixed per-object "
        "episode seeds).\n",
    )
    _write(
        OUT / "bootstrap.md",
        _table(["`protocol.bootstrap` key", "value"], [[f"`{k}`", f"`{v!r}`"] for k, v in BOOTSTRAP.items()]),
    )


def gen_ids_table() -> None:
    """The registered ids: per task family, one per object and the multi-object ids."""
    import dexbench
    from dexbench.registration import MAX_EPISODE_STEPS, MULTI_ENVS
    from dexbench.tasks import TASKS

    ids = []
    for task in TASKS.values():
        ids.append(
            [
                f"`{task.env_id('<object>')}`",
                f"{len(dexbench.ALL_OBJECTS)} ids, one per object",
                f"`{task.name}`",
                "`DexHandEnv`",
            ]
        )
        ids += [
            [
                f"`{task.env_id(label)}`",
                f"`{split}` split ({len(dexbench.SPLITS[split])} objects)",
                f"`{task.name}`",
                "`DexHandMultiEnv`",
            ]
            for label, split in MULTI_ENVS.items()
        ]
    _write(
        OUT / "ids_table.md",
        _table(["id", "objects", "task", "class"], ids)
        + f"\nEvery id has `max_episode_steps={MAX_EPISODE_STEPS}` (gymnasium's `TimeLimit`) and the kwargs"
        " `task` and `object_name` (or `objects`).\n",
    )
