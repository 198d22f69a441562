"""Small argument checks shared by the envs, the wrappers and the eval harness."""

from __future__ import annotations

from typing import Any

import numpy as np


def is_int(value: Any) -> bool:
    """True for a Python or numpy integer, False for a bool (``True`` is an ``int`` to Python, not a count)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
