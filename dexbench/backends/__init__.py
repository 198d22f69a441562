"""Simulation backends of the vector env, by name (``backend=`` of :class:`~dexbench.DexHandVectorEnv`).

Adding one is a module with a class satisfying :class:`dexbench.backends.base.SimBackend` and one line in
:data:`BACKENDS`; it is imported only when a vector env asks for it.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Backend name -> ``module:Class``.
BACKENDS = {"cpu": "dexbench.backends.cpu.backend:CpuBackend", "warp": "dexbench.backends.warp.backend:WarpBackend"}
DEFAULT_BACKEND = "cpu"


def check_backend(name: Any) -> str:
    """``name`` if it is a backend; ``ValueError`` naming the valid ones otherwise."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {name!r}")
    return name


#: The pip extra each backend's third-party packages come from (backends not listed need none).
EXTRAS = {"warp": "warp"}


def backend_class(name: str) -> type:
    """The class of backend ``name`` (imports its module); a missing extra is a one-line ``ImportError``."""
    module, attr = BACKENDS[check_backend(name)].split(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except ModuleNotFoundError as err:
        if name not in EXTRAS or (err.name or "").startswith("dexbench"):
            raise
        raise ImportError(f'backend={name!r} needs {err.name}: pip install "dexbench[{EXTRAS[name]}]"') from None
