"""Benchmarks share the test setup (asset source, cache); run with ``pytest benchmarks --benchmark-only``."""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import SHARED_MESHES  # noqa: E402,F401  (sets DEXBENCH_* defaults)

os.environ.setdefault("MUJOCO_GL", "egl")
