"""Result files that are not what they claim to be are parse or schema errors, with a path."""

import json

import pytest
from hostile_helpers import _run, paths, synthetic

from dexbench.eval.validation import ResultValidationError, parse_result


# ------------------------------------------------------------------------ tracebacks, unclear errors
@pytest.mark.parametrize(
    "where, value",
    [
        (("evaluation", "episodes_per_object"), 3.0),
        (("evaluation", "max_steps"), 100.0),
        (("runs", 0, "training_env_steps"), 5.0),
    ],
)
def test_integers_written_as_floats_are_schema_errors(where, value, tmp_path, capsys):
    doc = synthetic()
    target = doc
    for key in where[:-1]:
        target = target[key]
    target[where[-1]] = value
    (tmp_path / "r.json").write_text(json.dumps(doc))
    code, _, err = _run(["leaderboard", "validate", str(tmp_path / "r.json")], capsys)
    assert code == 1 and "integer" in err and "Traceback" not in err


@pytest.mark.parametrize("text", ['{"a": 1e400}', '{"a": -1e999}', '{"a": [1E+400]}'])
def test_overflowing_numbers_are_parse_errors(text):
    with pytest.raises(ResultValidationError, match="float range"):
        parse_result(text)


@pytest.mark.parametrize(
    "stamp",
    ["2024-13-45T99:99:99+00:00", "1999-01-01T00:00:00+00:00", "2999-01-01T00:00:00+00:00", "2024-01-01T00:00:00"],
)
def test_impossible_timestamps(stamp):
    doc = synthetic()
    doc["timestamp"] = stamp
    assert "$.timestamp" in paths(doc)


class _ArrayRaises:
    def __array__(self, dtype=None, copy=None):
        raise RuntimeError("no array for you")
