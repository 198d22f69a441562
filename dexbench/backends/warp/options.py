"""Options of the warp backend that the vector env does not pass: keyword arguments, a context, or variables.

A ``WarpBackend`` takes each option from (first that is set): its own keyword argument, the innermost
:func:`warp_options` context, the environment variable, the default.

=============  ===========================  ======================================================
option         variable                     default
=============  ===========================  ======================================================
``device``     ``DEXBENCH_WARP_DEVICE``     ``"cuda:0"`` where Warp sees a GPU, else ``"cpu"``
``nconmax``    ``DEXBENCH_WARP_NCONMAX``    sized from the objects (contacts per world)
``njmax``      ``DEXBENCH_WARP_NJMAX``      sized from the objects (constraint rows per world)
``objects``    (none)                       the objects assigned so far (the model grows)
``graph``      ``DEXBENCH_WARP_GRAPH``      ``1`` on CUDA (substeps replayed as one CUDA graph)
=============  ===========================  ======================================================
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from contextvars import ContextVar
from typing import Any

OPTION_NAMES = ("device", "nconmax", "njmax", "objects", "graph")
VARIABLES = {
    "device": "DEXBENCH_WARP_DEVICE",
    "nconmax": "DEXBENCH_WARP_NCONMAX",
    "njmax": "DEXBENCH_WARP_NJMAX",
    "graph": "DEXBENCH_WARP_GRAPH",
}
_CONTEXT: ContextVar[dict[str, Any] | None] = ContextVar("dexbench_warp_options", default=None)


@contextlib.contextmanager
def warp_options(**options: Any) -> Iterator[None]:
    """Warp backends made inside this ``with`` block take these options (``device``, ``nconmax``, ...)."""
    unknown = sorted(set(options) - set(OPTION_NAMES))
    if unknown:
        raise ValueError(f"unknown warp backend option(s) {unknown}; valid: {list(OPTION_NAMES)}")
    token = _CONTEXT.set({**(_CONTEXT.get() or {}), **options})
    try:
        yield
    finally:
        _CONTEXT.reset(token)


def resolve(name: str, given: Any) -> Any:
    """Option ``name``: ``given`` if not None, else the context's, else its variable's (a string), else None."""
    if given is not None:
        return given
    value = (_CONTEXT.get() or {}).get(name)
    if value is not None:
        return value
    variable = VARIABLES.get(name)
    return os.environ.get(variable) if variable else None


def positive_int(name: str, value: Any) -> int | None:
    """``value`` as an int >= 1 (None stays None); ``ValueError`` naming the option otherwise."""
    if value is None:
        return None
    try:
        number = int(value)
    except (TypeError, ValueError):
        number = 0
    if number < 1 or (isinstance(value, float) and value != number):
        raise ValueError(f"warp backend option {name} must be an int >= 1, got {value!r}")
    return number
