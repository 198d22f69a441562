"""The result file format: its version, its one JSON Schema, its keys.

The package ships the schema (``dexbench/eval/result_schema.json``, draft 2020-12); ``leaderboard/schema.json``
is a copy written by ``dexbench leaderboard schema --out leaderboard/schema.json`` for readers of a checkout.

Versions:

- 4 (written now): what produced the result: ``assets`` (the asset pipeline version and the collision
  mode), ``results[].asset_sha256`` (each object's prepared asset digest) and ``runs[].model_sha256`` (each
  model file's sha256), beside ``benchmark.version`` (dexbench) and ``libraries.mujoco``; free text may not
  hold C1 controls, bidirectional overrides or line separators. ``task.family`` names the task family
  (``rotate``, ``reorient``) and env ids are that family's; an optional ``track`` names the leaderboard track
  (default ``full``). The only version a release has written; files of any other are refused.
- 1: evaluation seeds of one policy, not training runs; refused (they cannot be migrated honestly).
"""

from __future__ import annotations

import copy
import hashlib
import json
from functools import cache
from importlib import resources
from typing import Any

#: The schema version of the files this package writes.
SCHEMA_VERSION = 4
#: The file of the schema inside the package (``dexbench.eval``).
SCHEMA_RESOURCE = "result_schema.json"


def schema_text() -> str:
    """The schema file's text, exactly as shipped (``leaderboard/schema.json`` is this text)."""
    return resources.files("dexbench.eval").joinpath(SCHEMA_RESOURCE).read_text(encoding="utf-8")


@cache
def _schema() -> dict[str, Any]:
    return json.loads(schema_text())


def result_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a result file (a copy: callers may change it)."""
    return copy.deepcopy(_schema())


def objects_sha256(names: list[str] | tuple[str, ...]) -> str:
    """sha256 of the comma-joined object names (in the given order): ``task.objects_sha256``."""
    return hashlib.sha256(",".join(names).encode()).hexdigest()


__all__ = ["SCHEMA_VERSION", "objects_sha256", "result_schema", "schema_text"]
