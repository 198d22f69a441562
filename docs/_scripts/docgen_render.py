"""Offscreen pictures for the docs: one GL context for the whole build, stills and animated WebP rollouts.

``env.render()`` creates a renderer per env (about a second with software OpenGL); the gallery renders 114
objects, so this module keeps one GL context and makes only a MuJoCo render context per model. The camera
frames the whole hand, wrist included, and the goal copy beside it.
"""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path
from typing import Any

import numpy as np

#: The goal copy in the docs' pictures: translucent blue, which stands out from the green floor and the
#: orange object (the env's own marker colour is ``dexbench.scene.TARGET_RGBA``).
GOAL_RGBA = (0.2, 0.45, 1.0, 0.5)


@dataclasses.dataclass(frozen=True)
class View:
    """A free camera: where it looks, from how far, and at what angles (degrees)."""

    lookat: tuple[float, float, float] = (1.02, 0.88, 0.22)
    distance: float = 0.46
    azimuth: float = 62.0
    elevation: float = -30.0


VIEW = View()

_GL: Any = None


def _gl_context(size: int) -> Any:
    """The build's one offscreen GL context (``MUJOCO_GL`` picks egl / osmesa), large enough for ``size``."""
    global _GL
    if _GL is None:
        from mujoco import gl_context

        _GL = gl_context.GLContext(max(size, 640), max(size, 640))
        _GL.make_current()
    return _GL


class Camera:
    """Renders frames of one compiled model and data at ``size`` x ``size`` pixels."""

    def __init__(self, model: Any, data: Any, size: int, view: View = VIEW) -> None:
        import mujoco

        _gl_context(size)
        self._mj, self.model, self.data, self.size = mujoco, model, data, size
        if model.vis.global_.offwidth < size or model.vis.global_.offheight < size:
            model.vis.global_.offwidth = model.vis.global_.offheight = size
        self._recolour_goal()
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = view.lookat
        self._camera.distance, self._camera.azimuth, self._camera.elevation = (
            view.distance,
            view.azimuth,
            view.elevation,
        )
        self._option = mujoco.MjvOption()
        self._rect = mujoco.MjrRect(0, 0, size, size)
        self._pixels = np.empty((size, size, 3), np.uint8)

    def _recolour_goal(self) -> None:
        """Paint the goal copy's geoms :data:`GOAL_RGBA` (in this model only)."""
        target = self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_BODY, "target")
        if target >= 0:
            self.model.geom_rgba[self.model.geom_bodyid == target] = GOAL_RGBA

    def frame(self) -> np.ndarray:
        """The current state as an RGB array (size, size, 3), top row first."""
        mj = self._mj
        mj.mjv_updateScene(self.model, self.data, self._option, None, self._camera, mj.mjtCatBit.mjCAT_ALL, self._scene)
        mj.mjr_render(self._rect, self._scene, self._context)
        mj.mjr_readPixels(self._pixels, None, self._rect, self._context)
        return np.flipud(self._pixels).copy()

    def close(self) -> None:
        """Free the render context (the GL context stays for the next model)."""
        self._context.free()


def save_png(frame: np.ndarray, path: Path) -> None:
    """Save one frame as an optimised PNG."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame).save(path, optimize=True)


def webp_bytes(frames: list[np.ndarray], fps: float, quality: int = 45) -> bytes:
    """``frames`` as a looping animated WebP (Pillow only: no ffmpeg)."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="WEBP",
        save_all=True,
        append_images=images[1:],
        duration=round(1000 / fps),
        loop=0,
        quality=quality,
        method=4,
    )
    return buf.getvalue()


def rollout_frames(env: Any, camera: Camera, policy: Any, seed: int, steps: int | None = None) -> tuple[list, dict]:
    """Reset ``env`` with ``seed`` and run ``policy(obs) -> action`` for an episode; one frame per step.

    Returns the frames (the reset state first) and the last step's ``info``.
    """
    obs, info = env.reset(seed=seed)
    frames = [camera.frame()]
    steps = steps or env.spec.max_episode_steps
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        frames.append(camera.frame())
        if terminated:
            break
    return frames, info
