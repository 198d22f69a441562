"""Test setup: the local asset source in ../shared and a persistent test cache.

On machines without internet the meshes come from ``<repo>/../shared/objects/meshes`` (the geometry-dex
mirror). ``banana`` and ``stanford_bunny`` there are stand-ins whose checksums differ from upstream, so the
tests opt in to them explicitly. Set DEXBENCH_ASSET_SOURCE / DEXBENCH_HOME yourself to override.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_MESHES = REPO.parent / "shared" / "objects" / "meshes"

os.environ.setdefault("DEXBENCH_ASSET_SOURCE", str(SHARED_MESHES))
os.environ.setdefault("DEXBENCH_ALLOW_UNVERIFIED", "banana,stanford_bunny")
os.environ.setdefault("DEXBENCH_HOME", str(REPO / ".pytest_cache" / "dexbench_home"))
os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip tests that need the benchmark meshes when the asset source folder is absent."""
    source = os.environ["DEXBENCH_ASSET_SOURCE"]
    if source.startswith(("http://", "https://")) or Path(source).is_dir():
        return
    skip = pytest.mark.skip(reason=f"asset source {source} not found; set DEXBENCH_ASSET_SOURCE")
    for item in items:
        if "needs_meshes" in item.keywords:
            item.add_marker(skip)
