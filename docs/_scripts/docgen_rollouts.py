"""Write one object's rollout as an animated WebP (Pillow only): the README's picture, or any object's.

    python docs/_scripts/docgen_rollouts.py                          # docs/_static/rollout.webp (the README's)
    python docs/_scripts/docgen_rollouts.py --object dice --out dice.webp --size 240

The docs build renders its rollouts itself (``docgen_gallery``); this script only refreshes the one committed
picture, which the README shows (GitHub cannot show a file the docs build generates). Keep it under 100 KB.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from docgen_common import DOCS  # noqa: E402

README_PICTURE = DOCS / "_static" / "rollout.webp"


def write_rollout(
    name: str, out: Path, size: int = 200, collision: str = "convex_hull", quality: int = 40, seed: int = 0
) -> int:
    """Render one random-policy episode of ``name`` into ``out``; return its size in bytes."""
    import gymnasium as gym
    from docgen_render import Camera, rollout_frames, webp_bytes

    import dexbench

    env = gym.make(dexbench.env_id(name), collision=collision)
    env.reset(seed=seed)
    camera = Camera(env.unwrapped.model, env.unwrapped.data, size)
    env.action_space.seed(seed)
    frames, _ = rollout_frames(env, camera, lambda _obs: env.action_space.sample(), seed=seed)
    camera.close()
    env.close()
    data = webp_bytes(frames, fps=env.metadata.get("render_fps", 25), quality=quality)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(data)
    return len(data)


def main() -> None:
    """Command line: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="mug")
    parser.add_argument("--out", type=Path, default=README_PICTURE)
    parser.add_argument("--size", type=int, default=200)
    parser.add_argument("--quality", type=int, default=40)
    args = parser.parse_args()
    n = write_rollout(args.object, args.out, size=args.size, quality=args.quality)
    print(f"{args.out}: {n / 1000:.0f} KB")


if __name__ == "__main__":
    main()
