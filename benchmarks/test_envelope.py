"""The result envelope: what it records, that it round-trips, and that the committed (bare) results still read."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from benchmarks import envelope

RESULTS = sorted((Path(__file__).resolve().parent / "results").glob("*.json"))


def test_write_then_read_round_trips(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(envelope, "_start", dict(envelope._start))  # the session's own start stays as it was
    envelope.mark_start()
    payload = {"rows": [{"rate": 1.5, "ratio": (0.9, 1.1), "n": np.int64(3), "x": np.float32(0.25)}], "nan": math.nan}
    path = envelope.write_result(tmp_path / "deep" / "result.json", payload)
    assert [p.name for p in path.parent.iterdir()] == ["result.json"]  # no temporary file left beside it
    doc = json.loads(path.read_text())
    assert doc["format"] == envelope.FORMAT and doc["format_version"] == envelope.FORMAT_VERSION
    env, result = envelope.read_result(path)
    assert result == {"rows": [{"rate": 1.5, "ratio": [0.9, 1.1], "n": 3, "x": 0.25}], "nan": None}
    assert env == doc["environment"]


def test_environment_fields() -> None:
    env = envelope.environment()
    assert set(env) == {
        "commit",
        "dirty",
        "started_utc",
        "finished_utc",
        "machine",
        "cpu_count",
        "cpu_affinity",
        "load_average",
        "python",
        "versions",
    }
    assert env["commit"] == "unknown" or len(env["commit"]) == 40
    assert env["dirty"] in (True, False, None)
    assert set(env["machine"]) == {"platform", "architecture", "cpu_model"}
    assert len(env["load_average"]["start"]) == len(env["load_average"]["end"]) == 3
    assert set(env["versions"]) == {"dexbench", "numpy", "mujoco", "gymnasium", "torch"}
    assert env["versions"]["numpy"] == np.__version__
    assert env["started_utc"] <= env["finished_utc"]


def test_outside_a_checkout_the_commit_is_unknown(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(envelope, "REPO", tmp_path)
    env = envelope.environment()
    assert env["commit"] == "unknown" and env["dirty"] is None


@pytest.mark.parametrize("path", RESULTS, ids=[p.name for p in RESULTS])
def test_committed_results_read(path: Path) -> None:
    """The files committed before the envelope are bare payloads: read as such, numbers untouched."""
    env, result = envelope.read_result(path)
    assert result == json.loads(path.read_text()) if env is None else result is not None


def test_a_newer_envelope_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"format": envelope.FORMAT, "format_version": 99, "result": {}}))
    with pytest.raises(ValueError, match="version 99"):
        envelope.read_result(path)
