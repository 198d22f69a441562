"""The object gallery and the per-object pages: a still of every object on the hand, rollouts, facts.

One pass over the objects: each env is made once, photographed after ``reset(seed=0)`` and, for the objects
that get one, run for an episode with a random policy into an animated WebP. The gallery pages show all 114
stills in a grid (``_generated/gallery_<split>.md``); each still links to the object's page
(``docs/objects/<name>.md``, written by :mod:`docgen_objects`).
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

from docgen_common import OUT, REPO, _write

GALLERY_MODES = ("quick", "full")
#: Objects whose random rollout the quick build renders (the full build renders every object's).
QUICK_ROLLOUTS = ("mug", "cube", "bleach_cleanser", "mustard_bottle")
#: The object of the landing page's rollout.
LANDING_OBJECT = "mug"
#: Seed of every docs rollout (env reset and the random policy's action space).
ROLLOUT_SEED = 0


@dataclasses.dataclass(frozen=True)
class GallerySettings:
    """How the object gallery is rendered.

    Attributes:
        mode: ``quick`` (CI: the convex hull, small stills, a few rollouts) or ``full`` (CoACD, every rollout).
        collision: the collision geometry of the rendered envs.
        size: still size in pixels (square).
        rollout_size: rollout frame size in pixels (square).
        rollouts: objects that get a rollout; None: every object.
    """

    mode: str
    collision: str
    size: int
    rollout_size: int
    rollouts: tuple[str, ...] | None


def gallery_settings(mode: str | None = None) -> GallerySettings:
    """Settings of a gallery mode (default: ``$DEXBENCH_DOCS_GALLERY`` or ``quick``)."""
    mode = mode or os.environ.get("DEXBENCH_DOCS_GALLERY", "quick")
    if mode not in GALLERY_MODES:
        raise ValueError(f"DEXBENCH_DOCS_GALLERY must be one of {GALLERY_MODES}, got {mode!r}")
    if mode == "full":
        return GallerySettings("full", "coacd", 256, 240, None)
    return GallerySettings("quick", "convex_hull", 200, 200, QUICK_ROLLOUTS)


def gallery_objects(settings: GallerySettings | None = None) -> dict[str, tuple[str, ...]]:
    """Objects shown per split (every object in both modes), sorted by name."""
    import dexbench

    return {"train": tuple(sorted(dexbench.TRAIN_OBJECTS)), "test": tuple(sorted(dexbench.TEST_OBJECTS))}


def rollout_objects(settings: GallerySettings) -> tuple[str, ...]:
    """Objects that get a random-policy rollout in this mode."""
    import dexbench

    return tuple(dexbench.ALL_OBJECTS) if settings.rollouts is None else settings.rollouts


def gen_gallery(settings: GallerySettings) -> dict[str, dict[str, Any]]:
    """Render every object, write the gallery fragments and the per-object pages; return the objects' facts."""
    from docgen_objects import gen_object_pages

    import dexbench
    from dexbench_assets import PipelineParams, prepare_many

    shown = gallery_objects(settings)
    names = sorted(n for split in shown.values() for n in split)
    requests = [dexbench.get_object(n).mesh_request() for n in names]
    prepare_many(requests, PipelineParams(collision=settings.collision), jobs=os.cpu_count() or 1, progress=False)
    with_rollout = set(rollout_objects(settings))
    facts: dict[str, dict[str, Any]] = {}
    timing = {"stills": 0.0, "rollouts": 0.0, "rollout_frames": 0, "rollout_bytes": 0}
    for name in names:
        facts[name] = _render_object(name, settings, name in with_rollout, timing)
    for split, split_names in shown.items():
        _write(OUT / f"gallery_{split}.md", _split_header(split, settings) + _grid(split_names, settings))
    gen_object_pages(facts, settings)
    _write(OUT / "landing_rollout.md", _landing(facts.get(LANDING_OBJECT, {}), settings, _leap_rollout(settings)))
    n_roll = max(1, len(with_rollout))
    _write(
        OUT / "gallery_timing.md",
        f"This build ({settings.mode} mode) rendered {len(names)} stills at {settings.size} x {settings.size} in "
        f"{timing['stills']:.0f} s (env creation included) and {len(with_rollout)} random-policy rollouts of "
        f"{timing['rollout_frames'] // n_roll} frames at {settings.rollout_size} x {settings.rollout_size} in "
        f"{timing['rollouts']:.0f} s, {timing['rollout_bytes'] / n_roll / 1000:.0f} KB per animated WebP "
        f"(`MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}`).\n",
    )
    return facts


def _render_object(name: str, settings: GallerySettings, rollout: bool, timing: dict[str, Any]) -> dict[str, Any]:
    """Make ``name``'s env once: its still after ``reset(seed=0)``, its rollout if asked, and its facts."""
    import gymnasium as gym
    from docgen_render import Camera, rollout_frames, save_png, webp_bytes

    import dexbench

    t0 = time.perf_counter()
    env = gym.make(dexbench.env_id(name), collision=settings.collision)
    env.reset(seed=0)
    camera = Camera(env.unwrapped.model, env.unwrapped.data, settings.size)
    save_png(camera.frame(), OUT / "gallery" / settings.mode / f"{name}.png")
    camera.close()
    facts = _facts(name, env, settings)
    facts["leap_still"] = _leap_still(name, settings)
    t1 = time.perf_counter()
    timing["stills"] += t1 - t0
    if rollout:
        camera = Camera(env.unwrapped.model, env.unwrapped.data, settings.rollout_size)
        env.action_space.seed(ROLLOUT_SEED)
        frames, info = rollout_frames(env, camera, lambda _obs: env.action_space.sample(), seed=ROLLOUT_SEED)
        camera.close()
        data = webp_bytes(frames, fps=env.metadata.get("render_fps", 25))
        path = OUT / "rollouts" / f"{name}-random.webp"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        facts["rollout"] = {
            "policy": "random",
            "frames": len(frames),
            "bytes": len(data),
            "seed": ROLLOUT_SEED,
            "final_rotation_error": float(info["rotation_error"]),
            "success": bool(info["is_success"]),
        }
        timing["rollouts"] += time.perf_counter() - t1
        timing["rollout_frames"] += len(frames)
        timing["rollout_bytes"] += len(data)
        trained = _trained_rollout(name, settings)
        if trained:
            facts["trained_rollout"] = trained
    env.close()
    return facts


#: The trained policy of the object pages' second rollout: a Lite v1 reference checkpoint (on Lite v1's settings).
TRAINED_CHECKPOINT = REPO / "leaderboard" / "checkpoints" / "lite" / "multitask-lite-s0"
#: The loaded checkpoint, once per build (every object's env has the same spaces).
_TRAINED_POLICY: list[Any] = []


def _trained_rollout(name: str, settings: GallerySettings) -> dict[str, Any] | None:
    """One episode of the Lite vanilla reference on ``name`` (the track's env settings), or None without it."""
    from docgen_render import Camera, rollout_frames, webp_bytes

    from dexbench.eval.card import PolicyCard
    from dexbench.eval.policy import policy_loader
    from dexbench.eval.protocol import LITE1_ENV

    if not (TRAINED_CHECKPOINT / "model.zip").is_file():
        return None
    env = LITE1_ENV.make(name)
    if not _TRAINED_POLICY:
        card = PolicyCard.read(TRAINED_CHECKPOINT / "dexbench_policy.json")
        _TRAINED_POLICY.append(
            policy_loader(card.loader)(TRAINED_CHECKPOINT / "model.zip", card, env.observation_space, env.action_space)
        )
    policy = _TRAINED_POLICY[0]
    camera = Camera(env.unwrapped.model, env.unwrapped.data, settings.rollout_size)
    frames, info = rollout_frames(env, camera, policy.act, seed=ROLLOUT_SEED)
    camera.close()
    env.close()
    data = webp_bytes(frames, fps=env.metadata.get("render_fps", 25))
    (OUT / "rollouts" / f"{name}-lite.webp").write_bytes(data)
    return {
        "policy": str(TRAINED_CHECKPOINT.relative_to(REPO)),
        "frames": len(frames),
        "seed": ROLLOUT_SEED,
        "final_rotation_error": float(info["rotation_error"]),
        "success": bool(info["is_success"]),
    }


def _facts(name: str, env: Any, settings: GallerySettings) -> dict[str, Any]:
    """An object's facts from its registry entry and its prepared assets (CoACD's only if cached)."""
    from dexbench_assets import PipelineParams, cached_asset

    model = env.unwrapped.object_model
    md, spec = model.asset_metadata, model.object_spec
    coacd = md if settings.collision == "coacd" else None
    if coacd is None:
        cached = cached_asset(spec.mesh_request(), PipelineParams(collision="coacd"))
        coacd = cached.metadata if cached is not None else None
    return {
        "name": name,
        "split": spec.split,
        "dataset": spec.dataset,
        "mass": float(md["mass"]),
        "extents_mm": [1000 * float(e) for e in md["extents"]],
        "pieces": coacd["hull_count"] if coacd else None,
        "visual_vertices": md.get("visual_vertices"),
        "visual_faces": md.get("visual_faces"),
        "verified": md.get("verified"),
        "mesh_scale": list(spec.mesh_scale),
        "source": md.get("source_relpath"),
        "collision": settings.collision,
    }


def _grid(names: tuple[str, ...], settings: GallerySettings) -> str:
    """A grid of linked stills, one card per object."""
    cards = [
        f":::{{container}} object-card\n[![{name}](/_generated/gallery/{settings.mode}/{name}.png)]"
        f"(/objects/{name}.md)\n[`{name}`](/objects/{name}.md)\n:::\n"
        for name in names
    ]
    return "::::{container} object-grid\n" + "\n".join(cards) + "::::\n"


def _split_header(split: str, settings: GallerySettings) -> str:
    """The paragraph above one split's grid."""
    import dexbench

    total = len(dexbench.SPLITS[split])
    return (
        f"All {total} {split} objects, sorted by name; each links to its page (facts, rollout, scores). "
        f'Rendered after `env.reset(seed=0)` with `collision="{settings.collision}"` at {settings.size} x '
        f"{settings.size}; the translucent blue copy beside the hand is the goal orientation.\n\n"
    )


#: The LEAP hand's camera: its palm is at the world origin, fingers along +x.
LEAP_VIEW = (-0.02, 0.03, 0.17), 0.42, 150.0, -30.0


def _leap_env(name: str, settings: GallerySettings) -> Any:
    """``name``'s env on the LEAP hand, reset with the docs' seed (its missing visual meshes not said each time)."""
    import warnings

    import gymnasium as gym

    import dexbench

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="the leap hand's model folder lacks")
        env = gym.make(dexbench.env_id(name), collision=settings.collision, hand="leap")
        env.reset(seed=ROLLOUT_SEED)
    return env


def _leap_camera(env: Any, size: int) -> Any:
    from docgen_render import Camera, View

    lookat, distance, azimuth, elevation = LEAP_VIEW
    return Camera(env.unwrapped.model, env.unwrapped.data, size, View(lookat, distance, azimuth, elevation))


def _leap_still(name: str, settings: GallerySettings) -> bool:
    """A still of ``name`` on the LEAP hand after ``reset(seed=0)`` (for its object page)."""
    from docgen_render import save_png

    env = _leap_env(name, settings)
    camera = _leap_camera(env, settings.size)
    save_png(camera.frame(), OUT / "gallery" / settings.mode / f"{name}-leap.png")
    camera.close()
    env.close()
    return True


def _leap_rollout(settings: GallerySettings) -> str | None:
    """The landing object's random rollout on the LEAP hand (its collision geometry without the visual meshes)."""
    from docgen_render import rollout_frames, webp_bytes

    env = _leap_env(LANDING_OBJECT, settings)
    camera = _leap_camera(env, settings.rollout_size)
    env.action_space.seed(ROLLOUT_SEED)
    frames, _ = rollout_frames(env, camera, lambda _obs: env.action_space.sample(), seed=ROLLOUT_SEED)
    camera.close()
    path = OUT / "rollouts" / f"{LANDING_OBJECT}-leap-random.webp"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(webp_bytes(frames, fps=env.metadata.get("render_fps", 25)))
    env.close()
    return path.name


def _landing(facts: dict[str, Any], settings: GallerySettings, leap: str | None = None) -> str:
    """The landing page's rollout figures: the Shadow hand, then the LEAP hand."""
    roll = facts.get("rollout")
    if not roll:
        return ""
    text = (
        f"```{{figure}} /_generated/rollouts/{LANDING_OBJECT}-random.webp\n:alt: a random policy on "
        f"{LANDING_OBJECT}\n:width: {settings.rollout_size}px\n\n"
        f"`DexRotate-{LANDING_OBJECT}-v2`, one episode (100 steps, 4 s) of a random policy: the hand must turn "
        f"the object to the translucent goal copy. Per-object pages: {{doc}}`/gallery/index`.\n```\n"
    )
    if leap:
        text += (
            f"\n```{{figure}} /_generated/rollouts/{leap}\n:alt: a random policy on {LANDING_OBJECT}, LEAP hand\n"
            f":width: {settings.rollout_size}px\n\n"
            f'The same id on the LEAP hand (`hand="leap"`, MuJoCo Menagerie\'s model, shown by its collision '
            "geometry), one episode of a random policy.\n```\n"
        )
    return text
