"""Generate the docs' data-driven fragments, pages and images from the code and committed data.

Run by ``docs/conf.py`` before Sphinx reads any page (so ``python -m sphinx docs docs/_build/html`` is the
whole build), or by hand::

    python docs/_scripts/gen_pages.py            # writes docs/_generated/

Everything lands in ``docs/_generated/`` (git-ignored). Gallery modes (``DEXBENCH_DOCS_GALLERY``):

- ``quick`` (default, CI): the first ``QUICK_PER_SPLIT`` objects of each split in the paper's order,
  ``collision="convex_hull"``, 128 x 128 pixels;
- ``full``: all 114 objects with the default CoACD collision geometry, 256 x 256 pixels (prepares every
  object's CoACD decomposition first, in parallel over the machine's cores).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
REPO = DOCS.parent
OUT = DOCS / "_generated"
GALLERY_MODES = ("quick", "full")
QUICK_PER_SPLIT = 6


@dataclasses.dataclass(frozen=True)
class GallerySettings:
    """How the object gallery is rendered."""

    mode: str
    collision: str
    size: int
    per_split: int | None  # None: every object


def gallery_settings(mode: str | None = None) -> GallerySettings:
    """Settings of a gallery mode (default: ``$DEXBENCH_DOCS_GALLERY`` or ``quick``)."""
    mode = mode or os.environ.get("DEXBENCH_DOCS_GALLERY", "quick")
    if mode not in GALLERY_MODES:
        raise ValueError(f"DEXBENCH_DOCS_GALLERY must be one of {GALLERY_MODES}, got {mode!r}")
    if mode == "full":
        return GallerySettings("full", "coacd", 256, None)
    return GallerySettings("quick", "convex_hull", 128, QUICK_PER_SPLIT)


def _write(path: Path, text: str) -> None:
    """Write ``text`` only if it changed (keeps Sphinx's incremental builds incremental)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _table(header: list[str], rows: list[list[str]], align: str | None = None) -> str:
    align = align or "|" + "|".join("---" for _ in header) + "|"
    lines = ["| " + " | ".join(header) + " |", align]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------- env spec
def gen_spec() -> None:
    """Observation layout, action mapping, config fields, version history, registered ids."""
    import mujoco

    import dexbench
    from dexbench import hand
    from dexbench.envs import rotate
    from dexbench.models import hand_joint_slices, object_model
    from dexbench.registration import MAX_EPISODE_STEPS, MULTI_ENVS, env_id

    model = object_model("cube", "convex_hull").model
    hq, hv, oq, ov = hand_joint_slices(model)
    rows: list[list[str]] = []
    idx = 0
    for j in hand.JOINTS:
        rows.append([str(idx), "hand joint position", f"`{j}`", "rad", "`s_r` joint angles"])
        idx += 1
    for j in hand.JOINTS:
        rows.append([str(idx), "hand joint velocity", f"`{j}`", "rad/s", "`s_r` joint velocities"])
        idx += 1
    obj = [
        ("object position (centre of mass, world frame)", ("x", "y", "z"), "m", "`s_o` Cartesian coordinates"),
        ("object quaternion (`w x y z`)", ("w", "x", "y", "z"), "-", "`s_o` quaternion"),
        ("object linear velocity (world frame)", ("x", "y", "z"), "m/s", "`s_o` translational velocities"),
        ("object angular velocity (object frame)", ("x", "y", "z"), "rad/s", "`s_o` rotational velocities"),
    ]
    for what, comps, unit, paper in obj:
        for c in comps:
            rows.append([str(idx), what, c, unit, paper])
            idx += 1
    if idx != rotate.OBS_DIM or (hq.stop - hq.start) + (hv.stop - hv.start) + 13 != rotate.OBS_DIM:
        raise RuntimeError(f"observation layout ({idx}) disagrees with OBS_DIM ({rotate.OBS_DIM})")
    _write(OUT / "obs_table.md", _table(["index", "quantity", "component", "unit", "paper"], rows,
                                        "|---:|---|---|---|---|"))  # fmt: skip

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
    _write(OUT / "action_table.md", _table(
        ["index", "actuator", "joint", "ctrl low (rad)", "ctrl high (rad)", "centre", "half range"], arows,
        "|---:|---|---|---:|---:|---:|---:|"))  # fmt: skip
    coupled = [j for j in hand.JOINTS if not any(model.joint(int(model.actuator_trnid[i, 0])).name == j
                                                  for i in range(model.nu))]  # fmt: skip
    _write(
        OUT / "action_facts.md",
        f"The compiled model has {model.nu} actuators (all joint transmissions) and "
        f"`opt.timestep` = {model.opt.timestep:g} s. The {len(coupled)} hand joints no actuator drives "
        f"(coupled to their neighbours by the model's tendons): {', '.join(f'`{j}`' for j in coupled)}.\n",
    )

    cfg = dexbench.RotateConfig()
    descs = _described_fields(dexbench.RotateConfig)
    crow = []
    for f in dataclasses.fields(cfg):
        crow.append([f"`{f.name}`", f"`{getattr(cfg, f.name)!r}`", descs.get(f.name, "")])
    _write(OUT / "config_table.md", _table(["field", "default", "meaning"], crow))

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
        + f"\nPer object: {len(ev.seeds)} seeds x {ev.episodes} episodes = {len(ev.seeds) * ev.episodes} "
        f"episodes of {ev.max_steps} steps.\n",
    )
    _write(
        OUT / "bootstrap.md",
        _table(["`aggregates.bootstrap` key", "value"], [[f"`{k}`", f"`{v!r}`"] for k, v in BOOTSTRAP.items()]),
    )

    history = _version_history(rotate.__doc__ or "")
    _write(OUT / "version_history.md", history)

    ids = [
        ["`DexRotate-<object>-v0`", f"{len(dexbench.ALL_OBJECTS)} ids, one per object", "`DexRotateEnv`"],
    ] + [
        [f"`{env_id(label)}`", f"`{split}` split ({len(dexbench.SPLITS[split])} objects)", "`DexRotateMultiEnv`"]
        for label, split in MULTI_ENVS.items()
    ]
    _write(
        OUT / "ids_table.md",
        _table(["id", "objects", "class"], ids)
        + f"\nEvery id has `max_episode_steps={MAX_EPISODE_STEPS}` (gymnasium's `TimeLimit`).\n",
    )


def _attribute_docs(doc: str) -> dict[str, str]:
    """``name: description`` pairs of a google-style ``Attributes:`` section."""
    out: dict[str, str] = {}
    lines = doc.split("Attributes:", 1)[-1].splitlines()[1:]
    base, current = None, None
    for line in lines:
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        base = indent if base is None else base
        m = re.match(r"^(\w+): (.*)$", line.strip())
        if indent < base:
            break
        if indent == base and m:
            current = m.group(1)
            out[current] = m.group(2).strip()
        elif current:
            out[current] += " " + line.strip()
    return {k: _rst_to_myst(v) for k, v in out.items()}


def _rst_to_myst(text: str) -> str:
    """Docstring reST (````code````, ``:class:`X```) as MyST inline markup."""
    return re.sub(r":(class|func|meth|attr|mod|data|exc):`", r"{py:\1}`", text.replace("``", "`"))


#: Descriptions for fields their class's docstring lacks (taken from the code that uses them); report upstream.
UNDOCUMENTED_FIELDS = {
    "EvalSettings.extra_env_kwargs": "extra keyword arguments of every `gymnasium.make` in the harness "
    "(`dexbench.eval.harness.make_eval_env`; missing from the class docstring)",
}


def _described_fields(cls: type) -> dict[str, str]:
    """Descriptions of every dataclass field of ``cls`` (a field without one fails the build)."""
    descs = _attribute_docs(cls.__doc__ or "")
    for key, text in UNDOCUMENTED_FIELDS.items():
        owner, _, name = key.partition(".")
        if owner == cls.__qualname__ and name not in descs:
            descs[name] = text
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in descs]
    if missing:
        raise RuntimeError(f"{cls.__qualname__}'s docstring describes no {missing} (Attributes: section)")
    return descs


def _version_history(doc: str) -> str:
    """The bullet list under "Version history" in the env module docstring, as Markdown."""
    part = doc.split("Version history", 1)[-1]
    bullets, current = [], None
    for line in part.splitlines():
        if line.startswith("- "):
            current = [line[2:].strip()]
            bullets.append(current)
        elif current is not None and line.startswith("  ") and line.strip():
            current.append(line.strip())
        elif current is not None and not line.strip():
            current = None
    if not bullets:
        raise RuntimeError("no version history found in dexbench.envs.rotate's docstring")
    return "\n".join("- " + _rst_to_myst(" ".join(b)) for b in bullets) + "\n"


# ------------------------------------------------------------------------------------------------ CLI
def gen_cli() -> None:
    """Every subcommand's ``--help``, from ``dexbench.cli.build_parser()``."""
    import argparse

    from dexbench.cli import build_parser

    os.environ["COLUMNS"] = "100"
    parts = ["Generated from `dexbench.cli.build_parser()`; the same text as `dexbench <command> --help`.\n"]

    def walk(parser: argparse.ArgumentParser, path: list[str], level: int) -> None:
        title = " ".join(path)
        parts.append(f"{'#' * level} `{title}`\n\n```text\n{parser.format_help().rstrip()}\n```\n")
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, [*path, name], min(level + 1, 4))

    walk(build_parser(), ["dexbench"], 2)
    _write(OUT / "cli.md", "\n".join(parts))


# ---------------------------------------------------------------------------------------- leaderboard
def leaderboard_entries() -> list[dict]:
    """The committed leaderboard entries (parsed JSON), sorted by file name."""
    return [json.loads(p.read_text()) for p in sorted((REPO / "leaderboard" / "entries").glob("*.json"))]


def gen_leaderboard() -> None:
    """The ranked table (``dexbench leaderboard build``) and a success-per-object bar chart."""
    table = OUT / "leaderboard_table.md"
    table.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [sys.executable, "-m", "dexbench.cli", "leaderboard", "build", "--root", str(REPO / "leaderboard"),
         "--out", str(table)],
        check=True, cwd=REPO, capture_output=True, text=True,
    )  # fmt: skip
    entries = leaderboard_entries()
    rows = [[f"`{p.name}`", f"`{json.loads(p.read_text())['evaluation']['command']}`"]
            for p in sorted((REPO / "leaderboard" / "entries").glob("*.json"))]  # fmt: skip
    _write(OUT / "leaderboard_commands.md", _table(["entry", "command"], rows) if rows else "No entries yet.\n")
    methods = sorted({e["method"]["name"] for e in entries})
    if not entries:
        note = ("```{note}\nThere are no entries in `leaderboard/entries/` yet: the table below is empty. "
                "See *Submitting* below.\n```\n")  # fmt: skip
    else:
        note = f"{len(entries)} entr{'y' if len(entries) == 1 else 'ies'} from {len(methods)} method(s).\n"
    _write(OUT / "leaderboard_note.md", note)
    _write(OUT / "success_figure.md", _success_figure(entries))


def _success_figure(entries: list[dict]) -> str:
    if not entries:
        return ("```{note}\nNo committed leaderboard entries: the success-per-object chart is drawn once "
                "`leaderboard/entries/` holds a result file.\n```\n")  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    parts = []
    for split in ("test", "train", "all"):
        docs = [e for e in entries if e["task"]["split"] == split]
        if not docs:
            continue
        objects = [r["object"] for r in docs[0]["results"]]
        width = 0.8 / len(docs)
        fig, ax = plt.subplots(figsize=(max(8, 0.28 * len(objects)), 3.6), dpi=100)
        for k, doc in enumerate(docs):
            by = {r["object"]: r["summary"]["final_success"] for r in doc["results"]}
            ax.bar(np.arange(len(objects)) + k * width, [by.get(o, 0.0) for o in objects], width,
                   label=doc["method"]["name"])  # fmt: skip
        ax.set_xticks(np.arange(len(objects)) + 0.4 - width / 2, objects, rotation=90, fontsize=7)
        ax.set_ylim(0, 1)
        ax.set_ylabel("final success")
        ax.set_title(f"{split} split: success at the last step, per object")
        ax.legend(fontsize=7, loc="upper right")
        fig.tight_layout()
        name = f"success_per_object_{split}.png"
        fig.savefig(OUT / name)
        plt.close(fig)
        parts.append(f"```{{figure}} /_generated/{name}\n:alt: success per object, {split} split\n\n"
                     f"Final success per object on the {split} split ({len(docs)} entries; "
                     f"`summary.final_success` of each result file).\n```\n")  # fmt: skip
    return "\n".join(parts)


# ------------------------------------------------------------------------------------ learning curves
CURVES = REPO / "baselines" / "results"


def gen_curves() -> None:
    """Learning curves from the CSVs committed in ``baselines/results/`` (see its README)."""
    import csv

    files = sorted(CURVES.glob("*.csv")) if CURVES.is_dir() else []
    if not files:
        _write(OUT / "curves.md", "```{note}\nNo learning curves are committed in `baselines/results/` yet.\n```\n")
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = []
    for path in files:
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            continue
        fig, ax = plt.subplots(figsize=(6, 3.2), dpi=100)
        if "env_steps" in rows[0]:  # benchmarks/learning_check.py: evaluated success vs env steps
            x = [float(r["env_steps"]) for r in rows]
            ax.plot(x, [float(r["success"]) for r in rows], marker="o", label="DDPG+HER, deterministic eval")
            ax.plot(x, [float(r["zero_policy"]) for r in rows], ls="--", color="gray", label="zero action")
        else:  # an SB3 progress.csv: training-episode success (with exploration noise)
            rows = [r for r in rows if r.get("rollout/success_rate")]
            ax.plot([float(r["time/total_timesteps"]) for r in rows],
                    [float(r["rollout/success_rate"]) for r in rows], label="rollout success (training)")  # fmt: skip
        ax.set(xlabel="env steps", ylabel="last-step success", ylim=(-0.02, 1.02), title=path.stem)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(OUT / f"curve_{path.stem}.png")
        plt.close(fig)
        parts.append(f"```{{figure}} /_generated/curve_{path.stem}.png\n:alt: learning curve {path.stem}\n\n"
                     f"`baselines/results/{path.name}`\n```\n")  # fmt: skip
    _write(OUT / "curves.md", "\n".join(parts))


# -------------------------------------------------------------------------------------------- gallery
def gallery_objects(settings: GallerySettings) -> dict[str, tuple[str, ...]]:
    """Objects shown per split."""
    import dexbench

    splits = {"train": dexbench.TRAIN_OBJECTS, "test": dexbench.TEST_OBJECTS}
    if settings.per_split is None:
        return {k: tuple(sorted(v)) for k, v in splits.items()}
    return {k: tuple(sorted(v[: settings.per_split])) for k, v in splits.items()}


def gen_gallery(settings: GallerySettings) -> None:
    """Render the objects on the hand and write one gallery fragment per split."""
    import gymnasium as gym
    from PIL import Image

    import dexbench
    from dexbench_assets import PipelineParams, cached_asset, prepare_many

    img_dir = OUT / "gallery" / f"{settings.mode}"
    img_dir.mkdir(parents=True, exist_ok=True)
    shown = gallery_objects(settings)
    requests = [dexbench.get_object(n).mesh_request() for names in shown.values() for n in names]
    prepare_many(requests, PipelineParams(collision=settings.collision), jobs=os.cpu_count() or 1, progress=False)
    first_times, repeat_times = [], []
    for split, names in shown.items():
        rows = []
        for name in names:
            env = gym.make(dexbench.env_id(name), render_mode="rgb_array", width=settings.size,
                           height=settings.size, collision=settings.collision)  # fmt: skip
            env.reset(seed=0)
            png = img_dir / f"{name}.png"
            t0 = time.perf_counter()
            frame = env.render()
            t1 = time.perf_counter()
            env.render()
            t2 = time.perf_counter()
            first_times.append(t1 - t0)
            repeat_times.append(t2 - t1)
            Image.fromarray(frame).save(png, optimize=True)
            md = env.unwrapped.object_model.asset_metadata
            spec = env.unwrapped.object_model.spec
            env.close()
            coacd = md if settings.collision == "coacd" else None
            if coacd is None:
                cached = cached_asset(spec.mesh_request(), PipelineParams(collision="coacd"))
                coacd = cached.metadata if cached is not None else None
            hulls = str(coacd["hull_count"]) if coacd else "not prepared"
            ext = " x ".join(f"{1000 * e:.0f}" for e in md["extents"])
            verified = {True: "yes", False: "**no** (allowed stand-in)", None: "n/a"}[md.get("verified")]
            rows.append([f"![{name}](gallery/{settings.mode}/{name}.png)", f"`{name}`", spec.dataset,
                         spec.split, ext, hulls, verified])  # fmt: skip
        total = len(dexbench.SPLITS[split])
        if settings.per_split is None:
            scope = f"All {total} {split} objects"
        else:
            scope = (f"Quick build: the first {len(names)} of the {total} {split} objects (paper order), shown "
                     f"sorted by name; build with `DEXBENCH_DOCS_GALLERY=full` for all of them")  # fmt: skip
        head = (f"{scope}. Rendered with `gymnasium.make(id, render_mode=\"rgb_array\", width={settings.size}, "
                f"height={settings.size}, collision=\"{settings.collision}\")` after `env.reset(seed=0)`; the "
                "translucent copy beside the hand shows the goal orientation. Extents are the prepared mesh's "
                "axis-aligned box in millimetres (mesh frame); *CoACD hulls* is the number of convex pieces of "
                "the default collision geometry (\"not prepared\": no CoACD cache entry on the machine that "
                "built these docs).\n\n")  # fmt: skip
        table = _table(["render", "object", "dataset", "split", "extents (mm)", "CoACD hulls", "verified"], rows)
        _write(OUT / f"gallery_{split}.md", head + table)
    fps_first = len(first_times) / sum(first_times)
    fps_repeat = len(repeat_times) / sum(repeat_times)
    _write(
        OUT / "gallery_timing.md",
        f"This build ({settings.mode} mode) rendered {len(first_times)} objects at {settings.size} x "
        f"{settings.size}: first frame of each env (creates the renderer) {fps_first:.1f} frames/s, "
        f"repeat frames {fps_repeat:.1f} frames/s (`MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}`).\n",
    )


def generate(gallery: str | None = None) -> None:
    """Write every generated fragment, page and image."""
    settings = gallery_settings(gallery)
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    gen_spec()
    gen_cli()
    gen_leaderboard()
    gen_curves()
    gen_gallery(settings)
    print(f"docs/_scripts/gen_pages.py: generated in {time.perf_counter() - t0:.1f} s "
          f"(gallery {settings.mode})", file=sys.stderr)  # fmt: skip


if __name__ == "__main__":
    generate(sys.argv[1] if len(sys.argv) > 1 else None)
