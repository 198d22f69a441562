"""Generate the docs' data-driven fragments, pages and images from the code and committed data.

Run by ``docs/conf.py`` before Sphinx reads any page (so ``python -m sphinx docs docs/_build/html`` is the
whole build), or by hand::

    python docs/_scripts/gen_pages.py            # writes docs/_generated/

Gallery modes (``DEXBENCH_DOCS_GALLERY``):

- ``quick`` (default, CI): a still of every object with ``collision="convex_hull"`` (200 x 200 pixels) and a
  random-policy rollout (animated WebP) of the few objects in ``docgen_gallery.QUICK_ROLLOUTS``;
- ``full``: the default CoACD collision geometry and a rollout of every object (prepares every object's CoACD
  decomposition first, in parallel over the machine's cores).

The per-object pages go to ``docs/objects/`` (git-ignored), everything else to ``docs/_generated/``.
"""

from __future__ import annotations

import sys
import time

from docgen_cli import gen_cli
from docgen_common import OUT
from docgen_curves import gen_curves
from docgen_gallery import gallery_settings, gen_gallery
from docgen_leaderboard import gen_leaderboard
from docgen_lite import gen_lite_gain, gen_lite_pilot
from docgen_spec import gen_spec


def generate(gallery: str | None = None) -> None:
    """Write every generated fragment, page and image."""
    settings = gallery_settings(gallery)
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    gen_spec()
    gen_cli()
    gen_leaderboard()
    gen_lite_gain()
    gen_lite_pilot()
    gen_curves()
    gen_gallery(settings)
    print(
        f"docs/_scripts/gen_pages.py: generated in {time.perf_counter() - t0:.1f} s (gallery {settings.mode})",
        file=sys.stderr,
    )


if __name__ == "__main__":
    generate(sys.argv[1] if len(sys.argv) > 1 else None)
