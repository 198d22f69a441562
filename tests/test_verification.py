"""Verification: a ranked number is one CI re-scored from committed files; everything else is self-reported."""

import copy
import json
from pathlib import Path

import pytest

from dexbench.eval.leaderboard import is_ranked, verified
from dexbench.eval.policy import model_sha256
from dexbench.eval.tables import build_table
from dexbench.eval.verification import SAMPLE_OBJECTS, entry_digest, proof_issues, rescore, sample_objects

ROOT = Path(__file__).resolve().parents[1]
ENTRIES = ROOT / "leaderboard" / "entries"


def _entries() -> dict[str, dict]:
    return {p.name: json.loads(p.read_text()) for p in sorted(ENTRIES.glob("*.json"))}


def _ranked_by_settings() -> list:
    """Every committed entry its track's settings rank: CI re-scores each (CoACD ones in the coacd tier)."""
    params = []
    for name, doc in _entries().items():
        if not is_ranked(doc):
            continue
        marks = [pytest.mark.coacd] if doc["evaluation"]["env_kwargs"]["collision"] == "coacd" else []
        params.append(pytest.param(name, marks=[pytest.mark.needs_meshes, *marks], id=name))
    return params


@pytest.mark.parametrize("name", _ranked_by_settings())
def test_every_ranked_entry_rescores_exactly(name):
    doc = _entries()[name]
    assert proof_issues(doc, ROOT) == [], name  # the project's own entries are all verifiable, hence ranked
    assert rescore(doc, ROOT) == [], name


def _lite_entry() -> dict:
    return copy.deepcopy(_entries()["vanilla-multi-task-ddpg-her--lite-test.json"])


def test_the_sample_is_drawn_from_the_entry_digest():
    doc = _lite_entry()
    sample = sample_objects(doc)
    assert len(sample) == SAMPLE_OBJECTS and set(sample) <= {r["object"] for r in doc["results"]}
    assert sample_objects(copy.deepcopy(doc)) == sample  # a fixed draw
    samples = set()
    for i in range(8):  # any change to the entry draws again
        changed = copy.deepcopy(doc)
        changed["method"]["name"] += f" {i}"
        assert entry_digest(changed) != entry_digest(doc)
        samples.add(tuple(sample_objects(changed)))
    assert len(samples) > 1


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda d: d["libraries"].update(mujoco="4.2.0"), "run on mujoco 4.2.0; the lite track's engine is 4.1.0"),
        (
            lambda d: d["runs"][0].update(policy="leaderboard/checkpoints/lite-v2/none/model.zip"),
            "no committed policy folder",
        ),
        (lambda d: d["runs"][0].update(policy="runs/mine/policy/model.zip"), "not a model.zip committed under"),
        (lambda d: d["runs"][0].update(policy="leaderboard/checkpoints/../../x/model.zip"), "not a model.zip"),
        (lambda d: d["runs"][0].update(policy="/abs/leaderboard/checkpoints/a/model.zip"), "not a model.zip"),
        (lambda d: d["runs"][0].update(policy="scripted_policy:make"), "not a model.zip committed under"),
        (lambda d: d["runs"][0].update(model_sha256="0" * 64), "not the one the entry recorded"),
    ],
    ids=["engine", "missing-folder", "outside-checkpoints", "dotdot", "absolute", "factory", "digest"],
)
def test_what_cannot_be_rescored_is_not_verifiable(change, needle):
    doc = _lite_entry()
    assert is_ranked(doc) and verified(doc, ROOT)
    change(doc)
    issues = proof_issues(doc, ROOT)
    assert any(needle in i for i in issues), issues
    assert not verified(doc, ROOT)
    with pytest.raises(ValueError, match="not verifiable"):
        rescore(doc, ROOT)


def test_a_forged_entry_is_listed_as_self_reported(tmp_path):
    """Invented digests and policy paths that do not exist: the track's settings, but never ranked."""
    doc = _lite_entry()
    doc["method"]["name"] = "forged"
    doc["runs"][0].update(policy="leaderboard/checkpoints/lite-v2/forged/model.zip", model_sha256="f" * 64)
    entries = tmp_path / "leaderboard" / "entries"
    entries.mkdir(parents=True)
    (entries / "forged--lite-test.json").write_text(json.dumps(doc))
    table = build_table(entries)
    lite = table.split("Lite track")[1].split("## ")[0]
    assert "| 1 | forged" not in lite and "Self-reported results" in lite
    assert "| forged | test |" in lite.split("Self-reported results")[1]


@pytest.mark.needs_meshes
def test_a_changed_number_fails_the_rescore():
    doc = copy.deepcopy(_entries()["random--hull-test.json"])
    entry = next(r for r in doc["results"] if r["object"] == "pear")
    entry["runs"][1]["final_rotation_error"][0] += 1e-12
    (mismatch,) = rescore(doc, ROOT, ["pear"])
    assert mismatch.startswith("run 1 on pear: re-scored episode 0's final error")


@pytest.mark.needs_meshes
@pytest.mark.parametrize("loader", ["dexddpg", "dexddpg-actor"])
def test_a_malicious_committed_folder_runs_no_payload(tmp_path, loader):
    """A pickle payload committed as a checkpoint: never verifiable (pickling loader) or fails to load; never runs."""
    from tests.test_trust import _card, _hostile_sb3_zip

    marker = tmp_path / "ran"
    folder = tmp_path / "leaderboard" / "checkpoints" / "evil"
    folder.mkdir(parents=True)
    _hostile_sb3_zip(folder / "model.zip", marker)
    _card(folder, loader)
    doc = copy.deepcopy(_entries()["random--hull-test.json"])
    doc["runs"] = [
        {
            "policy": "leaderboard/checkpoints/evil/model.zip",
            "training_seed": 0,
            "training_env_steps": 1,
            "model_sha256": model_sha256(str(folder / "model.zip")),
        }
    ]
    for r in doc["results"]:
        r["runs"] = r["runs"][:1]
    issues = proof_issues(doc, tmp_path)
    if loader == "dexddpg":
        assert any("not weights-only" in i for i in issues), issues
        with pytest.raises(ValueError, match="not verifiable"):
            rescore(doc, tmp_path)
    else:
        assert issues == []
        with pytest.raises(Exception):  # noqa: B017 - the weights-only loader refuses the file; how is its own test's
            rescore(doc, tmp_path, ["pear"])
    assert not marker.exists()


@pytest.mark.needs_meshes
def test_the_verify_command(tmp_path, capsys):
    from dexbench.cli import main

    entry = ENTRIES / "random--hull-test.json"
    assert main(["leaderboard", "verify", str(entry), "--root", str(ROOT / "leaderboard")]) == 0
    assert "verified: re-scored 3 run(s) x" in capsys.readouterr().out
    doc = _lite_entry()
    doc["runs"][0]["model_sha256"] = "0" * 64
    forged = tmp_path / "forged.json"
    forged.write_text(json.dumps(doc))
    assert main(["leaderboard", "verify", str(forged), "--root", str(ROOT / "leaderboard")]) == 1
    assert "self-reported: run 0: policy" in capsys.readouterr().out
    assert main(["leaderboard", "verify", str(tmp_path / "none.json"), "--root", str(ROOT / "leaderboard")]) == 2
    err = capsys.readouterr().err
    assert "none.json" in err and len(err.strip().splitlines()) == 1
