"""Results that lie (counts, configs, copied runs, stale resumes) are refused."""

import json
import os

import pytest
from hostile_helpers import _results_in_another_order, issues, needs_meshes, paths, synthetic

import dexbench
from dexbench.env_settings import EnvSettings
from dexbench.eval import EvalSettings, MethodInfo, RunRecord, build_result, evaluate
from dexbench.eval.card import PolicyCard, PolicyCardError
from dexbench.eval.leaderboard import LeaderboardError, submit
from dexbench.eval.resume import evaluation_identity
from dexbench.eval.tables import build_sections


# ------------------------------------------------------------------------------ results that lie
def test_success_counts_must_match_the_final_errors():
    assert issues(synthetic()) == []
    doc = synthetic()
    for entry in doc["results"]:
        for unit in entry["runs"]:
            unit["successes"] = unit["successes_any_step"] = unit["episodes"]  # all "succeeded", errors >= 0.05
    assert any("threshold" in i.rule for i in issues(doc))
    doc = synthetic(errors=(0.5, 0.6, 0.7))
    doc["results"][0]["runs"][0]["successes"] = 0
    doc["results"][0]["runs"][0]["final_rotation_error"] = [0.01, 0.02, 0.03]  # three under the threshold, 0 counted
    assert "$.results[0].runs[0].successes" in paths(doc)


@pytest.mark.parametrize(
    "change",
    [
        lambda ev: ev["env_config"].update(success_threshold=3.0),
        lambda ev: ev["env_config"].update(n_substeps=1),
        lambda ev: ev["env_config"].pop("drop_height"),
    ],
)
def test_env_config_must_be_the_one_env_kwargs_give(change):
    doc = synthetic()
    change(doc["evaluation"])
    assert "$.evaluation.env_config" in paths(doc)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"object_name": "mug"}, "object_name"),
        ({"task": "reorient"}, "task"),
        ({"frobnicate": 1}, "unknown env setting"),
        ({"reward_type": "bogus"}, "reward"),
        ({"config": {"n_substeps": 0}}, "n_substeps"),
        ({"config": {"warp": 9}}, "warp"),
        ({"width": -5}, "width"),
    ],
)
def test_env_kwargs_the_harness_could_never_have_used(kwargs, words):
    doc = synthetic()
    doc["evaluation"]["env_kwargs"].update(kwargs)
    found = [i for i in issues(doc) if i.path == "$.evaluation.env_kwargs"]
    assert found and words in found[0].message
    with pytest.raises(ValueError, match=words):
        EnvSettings.from_kwargs(kwargs)


@pytest.mark.parametrize("objects, words", [(["cube", "cube"], "once"), (["cube", "no_such_thing"], "unknown")])
def test_training_objects_known_and_distinct(objects, words):
    found = issues(synthetic(training=objects))
    assert found and found[0].path == "$.method.training_objects" and words in found[0].rule + found[0].message


def test_the_same_model_twice_is_one_run():
    doc = synthetic(policies=[("a/model.zip", "b" * 64), ("c/model.zip", "b" * 64)])
    assert "$.runs[1].model_sha256" in paths(doc)


def test_a_card_may_not_set_the_object_or_unknown_kwargs():
    card = dict(
        format="dexbench-policy-card/1",
        method_name="m",
        algorithm="a",
        loader="l",
        observation="state",
        env_id="DexRotate-cube-v2",
        training={"objects": ["cube"], "env_steps": 1, "seed": 0, "variant": "v"},
    )
    for kwargs, words in (
        ({"collision": "coacd", "object_name": "mug"}, "object_name"),
        ({"collision": "coacd", "frobnicate": 2}, "unknown env setting"),
    ):
        with pytest.raises(PolicyCardError, match=words):
            PolicyCard.from_dict({**card, "env_kwargs": kwargs})


@needs_meshes
def test_forged_progress_units_are_run_again(tmp_path, capsys):
    settings = EvalSettings(episodes=2, max_steps=3, env=EnvSettings(collision="convex_hull"))
    progress = tmp_path / ".r.json.progress.json"
    first = evaluate(["zero", "random"], ["cube"], settings, progress_file=progress)
    real = first[0]["runs"][0]
    key = fingerprint_of(["zero", "random"], ["cube"], settings)
    forged_units = [
        {**real, "asset_sha256": first[0]["asset_sha256"], "successes": 2, "successes_any_step": 2},  # errors say 0
        {**real, "asset_sha256": None, "extra": 1},
        {**real, "asset_sha256": None, "episodes": 2.0},
        {**real, "asset_sha256": None, "final_rotation_error": [0.0, "x"]},
        "mangled",
    ]
    for forged in forged_units:
        progress.write_text(
            json.dumps(
                {
                    "format": "dexbench-eval-progress/1",
                    "fingerprint": key,
                    "units": {"0/cube": forged, "7/cube": forged},
                }
            )
        )
        again = evaluate(["zero", "random"], ["cube"], settings, progress_file=progress)
        assert again == first
        assert "running it again" in capsys.readouterr().err


def fingerprint_of(runs, objects, settings):
    from dexbench.eval.progress import fingerprint

    return fingerprint(evaluation_identity(runs, objects, settings))


def test_a_run_copied_as_another_run_is_refused(tmp_path):
    entries = tmp_path / "entries"
    entries.mkdir()
    base = synthetic(n_runs=2)
    for entry in base["results"]:  # the copy, its episodes in another order: the same run
        entry["runs"][1] = {
            **entry["runs"][0],
            "run": 1,
            "final_rotation_error": entry["runs"][0]["final_rotation_error"][::-1],
        }
    doc = build_result(
        [{k: v for k, v in e.items() if k != "summary"} for e in base["results"]],
        EvalSettings(episodes=3, env=EnvSettings(collision="convex_hull")),
        split="custom",
        method=MethodInfo("copied", "scripted"),
        runs=[RunRecord("p0"), RunRecord("p1")],
    )
    path = tmp_path / "a.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(LeaderboardError, match="run 1 repeats run 0"):
        submit(path, entries)
    assert list(entries.iterdir()) == []
    (entries / "a.json").write_text(json.dumps(doc))  # placed by hand: the build refuses it too
    with pytest.raises(LeaderboardError, match="run 1 repeats run 0"):
        build_sections(entries)


def _entries_with_one(tmp_path):
    """An entries folder holding ``synthetic()``, submitted."""
    entries = tmp_path / "entries"
    entries.mkdir()
    first = tmp_path / "a.json"
    first.write_text(json.dumps(synthetic()))
    submit(first, entries)
    return entries


def test_a_resubmission_with_its_episodes_permuted_is_a_duplicate(tmp_path):
    entries = _entries_with_one(tmp_path)
    other = synthetic()
    for entry in other["results"]:
        for unit in entry["runs"]:
            unit["final_rotation_error"] = unit["final_rotation_error"][::-1]
    other["method"]["name"] = "permuted copy"
    again = build_result(
        [{k: v for k, v in e.items() if k != "summary"} for e in other["results"]],
        EvalSettings(episodes=3, env=EnvSettings(collision="convex_hull")),
        split="custom",
        method=MethodInfo("permuted copy", "scripted"),
        runs=[RunRecord("q0"), RunRecord("q1")],
    )
    (tmp_path / "b.json").write_text(json.dumps(again))
    with pytest.raises(LeaderboardError, match="duplicates"):
        submit(tmp_path / "b.json", entries)


def test_duplicates_in_another_run_order_are_refused(tmp_path):
    entries = _entries_with_one(tmp_path)
    copy_ = tmp_path / "b.json"
    copy_.write_text(json.dumps(_results_in_another_order(synthetic())))
    with pytest.raises(LeaderboardError, match="duplicates"):
        submit(copy_, entries)
    same_models = synthetic(policies=[("x/model.zip", "c" * 64), ("y/model.zip", "d" * 64)], seed_shift=0.001)
    same_models["method"]["name"] = "models"
    (tmp_path / "c.json").write_text(json.dumps(same_models))
    submit(tmp_path / "c.json", entries)
    again = synthetic(policies=[("z/model.zip", "c" * 64)], n_runs=1, seed_shift=0.002)
    again["method"]["name"] = "another name"
    (tmp_path / "d.json").write_text(json.dumps(again))
    with pytest.raises(LeaderboardError, match="same model"):
        submit(tmp_path / "d.json", entries)


# -------------------------------------------------------------------------- resume trusts stale work
@needs_meshes
def test_fingerprint_holds_the_policy_code_the_model_bytes_and_the_versions(tmp_path, monkeypatch):
    settings = EvalSettings(episodes=1, max_steps=2, env=EnvSettings(collision="convex_hull"))
    (tmp_path / "edited_policy.py").write_text("from hostile_policies import zero as make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = fingerprint_of(["edited_policy:make"], ["cube"], settings)
    (tmp_path / "edited_policy.py").write_text("from hostile_policies import zero as make  # edited\n")
    assert fingerprint_of(["edited_policy:make"], ["cube"], settings) != before
    model = tmp_path / "run" / "model.zip"
    model.parent.mkdir()
    model.write_bytes(b"weights-1")
    stat = model.stat()
    first = fingerprint_of([str(model)], ["cube"], settings)
    model.write_bytes(b"weights-2")  # same size, same mtime: only the bytes differ
    os.utime(model, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert fingerprint_of([str(model)], ["cube"], settings) != first
    base = fingerprint_of(["zero"], ["cube"], settings)
    monkeypatch.setattr(dexbench, "__version__", "99.0.0")
    assert fingerprint_of(["zero"], ["cube"], settings) != base
    monkeypatch.setattr("mujoco.__version__", "9.9.9")
    assert fingerprint_of(["zero"], ["cube"], settings) != base
