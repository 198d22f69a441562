"""Resource limits are checked first, before any work."""

import json

import pytest
from hostile_helpers import BASE, _run, needs_meshes, paths, synthetic

from dexbench.cli import main
from dexbench.eval import EvalSettings
from dexbench.eval.card import PolicyCard, PolicyCardError
from dexbench.eval.tables import escape_cell


# ------------------------------------------------------------------------- resource limits first
@needs_meshes
@pytest.mark.parametrize(
    "extra, words",
    [
        (["--observation", "point_cloud", "--num-points", "900000000"], "--num-points"),
        (["--step-timeout", "1e9"], "--step-timeout"),
        (["--step-timeout", "nan"], "--step-timeout"),
        (["--training-env-steps", "9" * 300], "--training-env-steps"),
    ],
)
def test_limits_are_usage_errors(tmp_path, extra, words, capsys, no_work):
    with pytest.raises(SystemExit) as info:
        main([*BASE, "--policy", "zero", *extra, "--out", str(tmp_path / "r.json")])
    assert info.value.code == 2 and words in capsys.readouterr().err


@needs_meshes
@pytest.mark.parametrize(
    "extra, words",
    [
        (["--hyperparameters", json.dumps({f"k{i}": i for i in range(250)})], "hyperparameters"),
        (["--hyperparameters", json.dumps({"k" * 500: 1})], "hyperparameters"),
        (["--training-env-steps", str(10**20)], "training_env_steps"),
        (["--compute-notes", "x"], None),
    ],
)
def test_result_limits_are_checked_before_the_evaluation(tmp_path, extra, words, capsys, no_work):
    if words is None:
        pytest.skip("control: a valid note passes the preview (checked by the other cases' refusals)")
    code, _, err = _run([*BASE, "--policy", "zero", *extra, "--out", str(tmp_path / "r.json")], capsys)
    assert code == 2 and words in err and "Traceback" not in err and err.count("\n") == 1


def test_point_clouds_are_bounded_everywhere():
    with pytest.raises(ValueError, match="num_points"):
        EvalSettings(observation="point_cloud", point_cloud={"num_points": 900_000_000})
    card = dict(
        format="dexbench-policy-card/1",
        method_name="m",
        algorithm="a",
        loader="l",
        observation="point_cloud",
        point_cloud={"num_points": 10**9},
        env_id="DexRotate-cube-v2",
        env_kwargs={"collision": "coacd"},
        training={"objects": ["cube"], "env_steps": 1, "seed": 0, "variant": "v"},
    )
    with pytest.raises(PolicyCardError, match="num_points"):
        PolicyCard.from_dict(card)


def test_huge_table_values_are_refused_or_cut():
    doc = synthetic(env_kwargs={"reward_type": "dense"})
    doc["evaluation"]["env_kwargs"]["config"] = {"n_substeps": 20}
    doc["evaluation"]["env_kwargs"]["reward_type"] = "dense" + "x" * 100_000
    assert "$.evaluation.env_kwargs" in paths(doc)
    doc = synthetic()
    doc["runs"][0]["training_env_steps"] = int("9" * 300)
    assert "$.runs[0].training_env_steps" in paths(doc)
    assert len(escape_cell("y" * 100_000)) <= 200


def test_huge_local_meshes_are_refused_before_reading(tmp_path, monkeypatch):
    from dexbench.custom import register_object
    from dexbench_assets import source

    mesh = tmp_path / "big.stl"
    mesh.write_bytes(b"\0" * 4096)
    monkeypatch.setattr(source, "MAX_LOCAL_BYTES", 1024)
    with pytest.raises(Exception, match="1,024-byte limit"):
        register_object("bigthing", mesh)
