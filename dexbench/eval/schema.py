"""The result file format: its version, its one JSON Schema, the reading of older versions, its keys.

The package ships the schema (``dexbench/eval/result_schema.json``, draft 2020-12); ``leaderboard/schema.json``
is a copy written by ``dexbench leaderboard schema --out leaderboard/schema.json`` for readers of a checkout.

Versions:

- 4 (written now): what produced the result: ``assets`` (the asset pipeline version and the collision
  mode), ``results[].asset_sha256`` (each object's prepared asset digest) and ``runs[].model_sha256`` (each
  model file's sha256), beside ``benchmark.version`` (dexbench) and ``libraries.mujoco``; free text may not
  hold C1 controls, bidirectional overrides or line separators. Versions 2 and 3 are read as version 4 with
  those fields null (not recorded): the upgrade adds nothing it cannot know.
- 3: ``task.family`` names the task family (``rotate``, ``reorient``) and env ids are that
  family's (``DexReorient-cube-v1``); an optional ``track`` names the leaderboard track (default ``full``).
- 2: rotation only. Read as version 3 with ``task.family = "rotate"`` (:func:`upgrade_result`): the
  upgrade adds what version 2 implied and changes nothing else.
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
#: Older versions read by upgrading them to :data:`SCHEMA_VERSION` (:func:`upgrade_result`).
UPGRADABLE_VERSIONS = (2, 3)
#: The file of the schema inside the package (``dexbench.eval``).
SCHEMA_RESOURCE = "result_schema.json"
#: The one task family of version 2 files.
VERSION_2_FAMILY = "rotate"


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


def upgrade_result(doc: Any) -> Any:
    """A version 2 or 3 document as version 4 (a new dict); anything else is returned unchanged.

    Version 2 knew one task family, rotation: its upgrade adds ``task.family = "rotate"``. Versions 2 and 3
    did not record what produced them: the upgrade sets ``assets``, every ``results[].asset_sha256`` and every
    ``runs[].model_sha256`` to null (not recorded). Raw counts, aggregates and every other field stay as they
    were.
    """
    if not isinstance(doc, dict) or doc.get("schema_version") not in UPGRADABLE_VERSIONS:
        return doc
    task = doc.get("task")
    if not isinstance(task, dict) or (doc["schema_version"] == 2) == ("family" in task):
        return doc  # not a file of the version it claims: validation names what is wrong
    upgraded = dict(doc)
    upgraded["schema_version"] = SCHEMA_VERSION
    upgraded["task"] = {"family": VERSION_2_FAMILY, **task}
    upgraded.setdefault("assets", None)
    if isinstance(doc.get("runs"), list):
        upgraded["runs"] = [
            {**r, "model_sha256": None} if isinstance(r, dict) and "model_sha256" not in r else r for r in doc["runs"]
        ]
    if isinstance(doc.get("results"), list):
        upgraded["results"] = [
            {**e, "asset_sha256": None} if isinstance(e, dict) and "asset_sha256" not in e else e
            for e in doc["results"]
        ]
    return upgraded


__all__ = ["SCHEMA_VERSION", "UPGRADABLE_VERSIONS", "objects_sha256", "result_schema", "schema_text", "upgrade_result"]
