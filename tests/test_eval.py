import copy
import hashlib
import json

import numpy as np
import pytest
from scipy.stats import trim_mean

from dexbench.cli import main
from dexbench.env_settings import EnvSettings
from dexbench.eval import EvalSettings, MethodInfo, RunRecord, build_result, evaluate, load_policy_factory
from dexbench.eval.protocol import episode_seeds
from dexbench.eval.results import comparable, result_schema
from dexbench.eval.stats import iqm, stratified_bootstrap_ci
from dexbench.eval.validation import ResultValidationError, load_result, parse_result, validate_result
from dexbench.registration import env_id
from dexbench.tasks import get_task

pytestmark = pytest.mark.needs_meshes
SETTINGS = EvalSettings(episodes=2, max_steps=15, env=EnvSettings(collision="convex_hull"))
OBJECTS = ["cube", "mug"]
RUNS = ["scripted_policy:make", "scripted_policy:make_other"]


@pytest.fixture(scope="module")
def scripted_runs():
    one = evaluate(RUNS, OBJECTS, SETTINGS, jobs=1)
    two = evaluate(RUNS, OBJECTS, SETTINGS, jobs=2)
    return one, two


def _doc(per_object, split="custom", name="wave"):
    runs = [RunRecord(policy=p) for p in RUNS[: len(per_object[0]["runs"])]]
    return build_result(
        per_object,
        SETTINGS,
        split=split,
        method=MethodInfo(name=name, algorithm="scripted"),
        runs=runs,
        command="pytest",
    )


def test_jobs_do_not_change_results(scripted_runs):
    one, two = scripted_runs
    assert one == two
    assert comparable(_doc(one)) == comparable(_doc(two))
    assert [e["object"] for e in one] == OBJECTS
    unit = one[0]["runs"][0]
    assert unit["episodes"] == 2 and len(unit["final_rotation_error"]) == 2
    assert one[0]["episode_seeds"] == episode_seeds("cube", 2)
    assert one[0]["runs"][0] != one[0]["runs"][1]  # two different training runs


def test_scripted_eval_writes_schema_valid_file(scripted_runs, tmp_path):
    doc = _doc(scripted_runs[0])
    path = tmp_path / "r.json"
    path.write_text(json.dumps(doc))
    assert load_result(path)["method"]["name"] == "wave"
    assert doc["task"]["env_ids"] == [env_id("cube"), env_id("mug")]
    assert doc["evaluation"]["env_kwargs"] == {"collision": "convex_hull"}
    assert doc["evaluation"]["env_config"]["success_threshold"] == 0.1


def test_in_memory_policy_matches_its_spec():
    from scripted_policy import make

    obj = make(None, None, 0)
    from_spec = evaluate("scripted_policy:make_fixed", ["cube"], SETTINGS)
    in_memory = evaluate(obj, ["cube"], SETTINGS)
    assert from_spec == in_memory
    with pytest.raises(ValueError, match="jobs=1"):
        evaluate(obj, ["cube"], SETTINGS, jobs=2)


def test_cli_eval_end_to_end(tmp_path, capsys):
    out = tmp_path / "zero.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                "zero",
                "--objects",
                "cube",
                "dice",
                "--episodes",
                "1",
                "--max-steps",
                "10",
                "--collision",
                "convex_hull",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    doc = load_result(out)
    assert doc["runs"] == [{"policy": "zero", "training_seed": None, "training_env_steps": 0, "model_sha256": None}]
    assert doc["evaluation"]["command"].startswith("dexbench eval --policy zero --objects cube dice ")
    assert main(["leaderboard", "validate", str(out)]) == 0
    assert not list(tmp_path.glob(".*progress*"))  # progress removed once the result is written


def test_policy_loaders():
    import gymnasium as gym

    space = gym.spaces.Box(-1, 1, (20,), np.float32)
    random_a = load_policy_factory("random")(None, space, 1)
    random_b = load_policy_factory("random")(None, space, 1)
    assert np.array_equal(random_a.act(None), random_b.act(None)) and space.contains(random_a.act(None))
    assert random_a.act_batch({"observation": np.zeros((3, 5))}).shape == (3, 20)
    assert not load_policy_factory("zero")(None, space, 0).act(None).any()
    with pytest.raises(ValueError, match="unknown policy"):
        load_policy_factory("greedy")
    with pytest.raises(ValueError, match="cannot import"):
        load_policy_factory("no_such_module:make")
    with pytest.raises(ValueError, match="ALGO"):
        load_policy_factory("sb3:NOPE:x.zip")
    with pytest.raises(FileNotFoundError):
        load_policy_factory("missing/model.zip")


def test_sb3_model_zip_policy(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import DDPG

    env = gym.make(env_id("cube"), collision="convex_hull")
    model = DDPG("MultiInputPolicy", env, learning_starts=10, buffer_size=100, policy_kwargs={"net_arch": [16]}, seed=0)
    path = tmp_path / "ddpg.zip"
    model.save(path)
    settings = EvalSettings(episodes=1, max_steps=5, env=EnvSettings(collision="convex_hull"))
    with pytest.raises(ValueError, match="--trust-policy-code"):  # a pickle: never loaded without the opt-in
        evaluate(str(path), ["cube"], settings)
    result = evaluate(str(path), ["cube"], settings, trust_policy_code=True)
    assert result[0]["runs"][0]["episodes"] == 1


# ------------------------------------------------------------------------------------- bad result files
@pytest.fixture
def good(scripted_runs):
    return _doc(scripted_runs[0])


def _issues(doc):
    with pytest.raises(ResultValidationError) as err:
        validate_result(doc)
    return err.value.issues


def _paths(doc):
    return {issue.path for issue in _issues(doc)}


def test_wrong_type_is_rejected_with_path(good):
    good["results"][1]["runs"][0]["successes"] = "2"
    assert "$.results[1].runs[0].successes" in _paths(good)


def test_unknown_key_is_rejected(good):
    good["method"]["secret_sauce"] = True
    issues = _issues(good)
    assert issues[0].path == "$.method" and "additionalProperties" in issues[0].rule


def test_successes_above_episodes(good):
    good["results"][0]["runs"][1]["successes"] = 3
    good["results"][0]["runs"][1]["successes_any_step"] = 3
    issue = next(i for i in _issues(good) if i.path == "$.results[0].runs[1].successes")
    assert issue.rule == "successes <= episodes"


def test_missing_object_of_split(good):
    good["task"]["split"] = "test"
    assert "$.results" in _paths(good)
    assert any("missing 29 test object" in i.message for i in _issues(good))


def test_duplicate_object(good):
    good["results"].append(copy.deepcopy(good["results"][0]))
    good["task"]["env_ids"].append(good["results"][0]["env_id"])
    assert "$.results[2].object" in _paths(good)


def test_runs_and_episode_seeds_are_checked(good):
    bad = copy.deepcopy(good)
    bad["results"][0]["runs"][1]["run"] = 0
    assert "$.results[0].runs" in _paths(bad)
    bad = copy.deepcopy(good)
    bad["results"][1]["episode_seeds"] = [0, 1]
    assert "$.results[1].episode_seeds" in _paths(bad)
    bad = copy.deepcopy(good)
    bad["runs"].append({"policy": "x", "training_seed": 2, "training_env_steps": 0, "model_sha256": None})
    assert "$.results[0].runs" in _paths(bad)


def test_nan_and_duplicate_keys_rejected_at_parse():
    with pytest.raises(ResultValidationError, match="NaN"):
        parse_result('{"a": NaN}')
    with pytest.raises(ResultValidationError, match="duplicate key"):
        parse_result('{"a": 1, "a": 2}')
    with pytest.raises(ResultValidationError, match="nested too deeply"):
        parse_result("[" * 100_000 + "]" * 100_000)


def test_nan_in_document_rejected(good):
    good["results"][0]["runs"][0]["final_rotation_error"][0] = float("nan")
    text = json.dumps(good)  # Python writes NaN; strict parsing refuses it
    with pytest.raises(ResultValidationError):
        parse_result(text)


def test_unknown_env_version(good):
    good["task"]["env_version"] = 7
    issue = next(i for i in _issues(good) if i.path == "$.task.env_version")
    assert issue.rule == "known env version of the task" and "DexRotate v7" in issue.message


def test_task_family_and_track_are_checked(good):
    bad = copy.deepcopy(good)
    bad["task"]["family"] = "juggle"
    assert [i.path for i in _issues(bad)] == ["$.task.family"]
    bad = copy.deepcopy(good)
    bad["track"] = "sprint"
    assert [i.path for i in _issues(bad)] == ["$.track"]
    # Rotation ids under the reorient family: each env id is the family's.
    bad = copy.deepcopy(good)
    bad["task"]["family"] = "reorient"
    issues = _issues(bad)
    assert {i.path for i in issues} == {"$.results[0].env_id", "$.results[1].env_id", "$.evaluation.env_config"}
    assert "expected DexReorient-cube-v2" in issues[0].message  # and a rotation config is not the reorient one
    good.pop("track")  # optional: the full track
    assert validate_result(good) is good


def test_other_schema_versions_are_refused_in_one_issue(good):
    for version in (1, 2, 3, 5):
        other = copy.deepcopy(good)
        other["schema_version"] = version
        (issue,) = _issues(other)
        assert issue.path == "$.schema_version" and "re-run" in issue.message


def test_committed_entries_stay_valid():
    from pathlib import Path

    entries = sorted((Path(__file__).resolve().parents[1] / "leaderboard" / "entries").glob("*.json"))
    assert entries
    for path in entries:
        doc = load_result(path)
        assert doc["task"]["family"] == "rotate" and doc["schema_version"] == 4


def test_tampered_aggregate(good):
    good["aggregates"]["final_success"]["iqm"]["estimate"] = 0.99
    issue = next(i for i in _issues(good) if i.path == "$.aggregates.final_success.iqm.estimate")
    assert "consistent" in issue.rule


@pytest.mark.parametrize(
    "key, value",
    [("level", 0.5), ("reps", 10**9), ("seed", 7), ("reps", 100), ("method", "stratified_over_seeds_per_object")],
)
def test_bootstrap_is_the_protocols(good, key, value):
    import time

    good["protocol"]["bootstrap"][key] = value
    start = time.perf_counter()
    assert "$.protocol.bootstrap" in _paths(good)
    assert time.perf_counter() - start < 5  # refused by the schema, never run


def test_schema_v1_files_are_refused_clearly(good):
    good["schema_version"] = 1
    issues = _issues(good)
    assert len(issues) == 1 and "later versions count independent training runs" in issues[0].message


@pytest.mark.parametrize(
    "where, value",
    [
        (("method", "name"), "zero\n"),
        (("method", "name"), "a | forged | row"),
        (("method", "algorithm"), "<script>"),
        (("method", "algorithm"), "x" * 65),
        (("compute", "notes"), "line\nbreak"),
        (("compute", "notes"), "n" * 501),
        (("runs", 0, "policy"), "p\x00"),
        (("evaluation", "command"), "dexbench\r\n| x |"),
    ],
)
def test_free_text_is_constrained(good, where, value):
    target = good
    for part in where[:-1]:
        target = target[part]
    target[where[-1]] = value
    path = "$." + ".".join(str(p) for p in where).replace(".0.", "[0].")
    assert path in _paths(good)


def test_hyperparameters_depth_is_bounded(good):
    nested = 1
    for _ in range(12):
        nested = {"k": nested}
    good["method"]["hyperparameters"] = nested
    assert "$.method.hyperparameters" in _paths(good)


def test_schema_copy_in_leaderboard_folder_is_generated(capsys):
    """``leaderboard/schema.json`` is ``dexbench leaderboard schema`` output: the packaged schema, byte for byte."""
    from pathlib import Path

    from dexbench.eval.schema import SCHEMA_VERSION, schema_text

    copy_ = (Path(__file__).resolve().parents[1] / "leaderboard" / "schema.json").read_text(encoding="utf-8")
    assert copy_ == schema_text(), "regenerate: dexbench leaderboard schema --out leaderboard/schema.json"
    assert main(["leaderboard", "schema"]) == 0 and capsys.readouterr().out == schema_text()
    schema = result_schema()
    assert schema["$schema"].endswith("2020-12/schema")
    assert schema["properties"]["schema_version"] == {"const": SCHEMA_VERSION}
    schema["title"] = "changed"
    assert result_schema()["title"] != "changed"  # callers get a copy


# ------------------------------------------------------------------------------------------ statistics
def test_iqm_matches_scipy():
    rng = np.random.default_rng(0)
    for shape in [(3, 29), (3, 85), (5, 7), (1, 4)]:
        x = rng.uniform(size=shape)
        assert iqm(x) == pytest.approx(trim_mean(x, 0.25, axis=None))
    assert iqm(np.arange(1, 9)) == 4.5


def test_bootstrap_known_cases():
    # One task, runs {0, 1}: a resample's mean is 0, 0.5 or 1 (probabilities 1/4, 1/2, 1/4).
    ci = stratified_bootstrap_ci(np.array([[0.0], [1.0]]), np.mean, reps=4000, seed=1)
    assert (ci.estimate, ci.low, ci.high) == (0.5, 0.0, 1.0)
    constant = stratified_bootstrap_ci(np.full((3, 10), 0.4), iqm)
    assert constant.low == constant.high == pytest.approx(0.4)
    x = np.random.default_rng(2).uniform(size=(3, 29))
    a, b = stratified_bootstrap_ci(x, iqm, seed=5), stratified_bootstrap_ci(x, iqm, seed=5)
    assert a == b and a.low <= a.estimate <= a.high
    # Stratified: each task keeps its own runs, so a task-constant matrix has a degenerate CI.
    cols = np.tile(np.linspace(0, 1, 10), (3, 1))
    strat = stratified_bootstrap_ci(cols, np.mean)
    assert strat.low == pytest.approx(strat.high)


# ---------------------------------------------------------------------------------------- policy card
def _card(**kw):
    from dexbench.eval.card import PolicyCard

    fields = dict(
        method_name="geometry s0",
        algorithm="DDPG+HER",
        loader="dexddpg",
        observation="point_cloud",
        point_cloud={"num_points": 64},
        env_id="DexRotate-Train-v2",
        env_kwargs={"collision": "coacd"},
        training={"objects": ["cube", "mug"], "env_steps": 3000, "seed": 0, "variant": "geometry"},
        hyperparameters={"lr": 1e-3, "net": [256, 256]},
    )
    fields.update(kw)
    return PolicyCard(**fields)


def test_policy_card_round_trip(tmp_path):
    from dexbench.eval.card import CARD_FILE, CARD_FORMAT, PolicyCard, card_beside

    card = _card()
    path = card.write(tmp_path)
    assert path.name == CARD_FILE and json.loads(path.read_text())["format"] == CARD_FORMAT
    assert PolicyCard.read(tmp_path) == card == PolicyCard.read(path) == card_beside(tmp_path / "model.zip")
    assert PolicyCard.from_dict(card.to_dict()) == card and card.collision == "coacd"
    assert card_beside(tmp_path / "sub" / "model.zip") is None


@pytest.mark.parametrize(
    "change, field",
    [
        ({"method_name": "a\nforged | row"}, "method_name"),
        ({"algorithm": "<script>alert(1)</script>"}, "algorithm"),
        ({"observation": "pixels"}, "observation"),
        ({"observation": "point_cloud", "point_cloud": None}, "point_cloud"),
        ({"observation": "state"}, "point_cloud"),  # a cloud for a state policy
        ({"env_kwargs": {}}, "env_kwargs.collision"),
        ({"training": {"objects": [], "env_steps": 1, "seed": 0, "variant": "x"}}, "training.objects"),
        ({"training": {"objects": ["cube"], "env_steps": -5, "seed": 0, "variant": "x"}}, "training.env_steps"),
        ({"training": {"objects": ["cube"], "env_steps": True, "seed": 0, "variant": "x"}}, "training.env_steps"),
        ({"training": {"objects": ["cube"]}}, "training"),
        ({"hyperparameters": {"lr": float("inf")}}, "hyperparameters.lr"),
        ({"hyperparameters": {"a": [[[[[[[[[[1]]]]]]]]]]}}, r"hyperparameters.a\[0\]"),
        ({"loader": "baselines.sb3_ext:DexDDPG"}, "loader"),
    ],
)
def test_policy_card_rejects_bad_fields(change, field):
    from dexbench.eval.card import PolicyCard, PolicyCardError

    with pytest.raises(PolicyCardError, match=f"'{field}") as err:
        PolicyCard.from_dict({**_card().to_dict(), **change})
    assert "\n" not in str(err.value)


def test_policy_card_task_is_optional_and_checked():
    from dexbench.eval.card import PolicyCard, PolicyCardError

    assert _card().task is None and "task" in _card().to_dict()
    old = {k: v for k, v in _card().to_dict().items() if k != "task"}  # a card written before cards had a task
    assert PolicyCard.from_dict(old) == _card()
    assert _card(task="reorient").task == "reorient"
    with pytest.raises(PolicyCardError, match="'task'.*rotate"):
        _card(task="juggle")
    assert EvalSettings.from_card(_card(task="reorient")).task == "reorient"
    assert EvalSettings.from_card(_card()).task == "rotate"


def test_policy_card_rejects_bad_files(tmp_path):
    from dexbench.eval.card import CARD_FILE, PolicyCard, PolicyCardError

    path = tmp_path / CARD_FILE
    for text, match in [
        ("[" * 100_000, "not valid JSON"),
        ('{"format": 1}', "format"),
        ("[]", "JSON object"),
        ('{"format": "dexbench-policy-card/1", "x": 1}', "unknown field"),
        ('{"format": "dexbench-policy-card/1"}', "missing field"),
        ('{"a": NaN}', "valid JSON"),
        ('{"format": 1, "format": 2}', "duplicate key"),
    ]:
        path.write_text(text)
        with pytest.raises(PolicyCardError, match=match):
            PolicyCard.read(tmp_path)
    with pytest.raises(PolicyCardError, match="cannot read"):
        PolicyCard.read(tmp_path / "missing")


def test_batched_episodes_match_the_single_env():
    """A policy with act_batch runs a unit's episodes as vector sub-envs: the same results as one env each."""

    class ZerosOneByOne:
        def act(self, observation):
            return np.zeros(20, np.float32)

        def reset(self):
            pass

    batched = evaluate("zero", OBJECTS, SETTINGS)
    assert batched == evaluate(ZerosOneByOne(), OBJECTS, SETTINGS)
    cloud = EvalSettings(
        episodes=2,
        max_steps=4,
        env=EnvSettings(collision="convex_hull"),
        observation="point_cloud",
        point_cloud={"num_points": 16, "sampling": "surface", "normalize": True, "normals": True},
    )
    assert evaluate("zero", ["cube"], cloud) == evaluate(ZerosOneByOne(), ["cube"], cloud)


def test_vector_backend_matches_lockstep_envs():
    from dexbench.eval import rollout
    from dexbench.eval.settings import make_eval_env

    if rollout.vector_env_class() is None:
        pytest.skip("dexbench.vector.env does not import here")
    seeds = episode_seeds("cube", 3)
    policy = load_policy_factory("random")(None, __import__("gymnasium").spaces.Box(-1, 1, (20,), np.float32), 0)
    again = load_policy_factory("random")(None, __import__("gymnasium").spaces.Box(-1, 1, (20,), np.float32), 0)
    settings = EvalSettings(episodes=3, max_steps=10, env=EnvSettings(collision="convex_hull"))
    envs = rollout.LockstepEnvs([make_eval_env("cube", settings) for _ in seeds])
    assert rollout._vector_episodes(policy, "cube", settings, seeds, "r") == rollout._batched_episodes(
        again, envs, seeds, "r"
    )


LOADER_MODULE = """
import json
from pathlib import Path

import numpy as np

LOG = Path(__file__).with_name("seen.jsonl")  # the loader runs in an eval worker process: it logs to a file


class _Seen(list):
    def append(self, item):
        with LOG.open("a") as fh:
            fh.write(json.dumps(item) + "\\n")
        super().append(item)


SEEN = _Seen()


class CloudPolicy:
    def reset(self):
        pass

    def act(self, obs):
        SEEN.append(sorted(obs))
        assert obs["point_cloud"].shape == (16, 6)
        return np.zeros(20, np.float32)


def load(path, card, observation_space, action_space):
    SEEN.append(("load", str(path), card.loader, sorted(observation_space.spaces)))
    return CloudPolicy()


load.weights_only = True  # it reads no pickle: dexbench loads it without --trust-policy-code
"""


@pytest.fixture
def card_run(tmp_path, monkeypatch):
    """A run folder with a model file, a point-cloud policy card, and its loader installed as an entry point."""
    import importlib

    site = tmp_path / "site"
    (site / "fake_loader-0.dist-info").mkdir(parents=True)
    (site / "fake_loader-0.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-loader\nVersion: 0\n")
    (site / "fake_loader-0.dist-info" / "entry_points.txt").write_text(
        "[dexbench.policy_loaders]\nfakecloud = fake_loader_mod:load\n"
    )
    (site / "fake_loader_mod.py").write_text(LOADER_MODULE)
    monkeypatch.syspath_prepend(str(site))
    importlib.invalidate_caches()
    run = tmp_path / "runs" / "geo-s3"
    run.mkdir(parents=True)
    (run / "model.zip").write_bytes(b"weights")
    _card(
        loader="fakecloud",
        point_cloud={"num_points": 16, "sampling": "surface", "normalize": True, "normals": True},
        env_kwargs={"collision": "convex_hull"},
        training={"objects": ["cube", "mug"], "env_steps": 3000, "seed": 3, "variant": "geometry"},
    ).write(run)
    return run


def test_cli_eval_reads_the_policy_card(card_run, tmp_path):
    out = tmp_path / "geo.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                str(card_run / "model.zip"),
                "--objects",
                "cube",
                "--episodes",
                "1",
                "--max-steps",
                "3",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    doc = load_result(out)
    seen = [json.loads(line) for line in (tmp_path / "site" / "seen.jsonl").read_text().splitlines()]
    assert seen[0][2] == "fakecloud" and "point_cloud" in seen[0][3]
    assert doc["method"]["observation"] == "point_cloud" and doc["evaluation"]["point_cloud"]["num_points"] == 16
    assert doc["evaluation"]["env_kwargs"] == {"collision": "convex_hull"}  # from the card
    assert doc["method"]["name"] == "geometry s0" and doc["method"]["training_objects"] == ["cube", "mug"]
    assert doc["runs"] == [
        {
            "policy": str(card_run / "model.zip"),
            "training_seed": 3,
            "training_env_steps": 3000,
            "model_sha256": hashlib.sha256(b"model.zip\0weights\0").hexdigest(),
        }
    ]
    assert doc["method"]["hyperparameters"] == {"lr": 1e-3, "net": [256, 256]}


def test_card_task_is_never_overridden(card_run, tmp_path, capsys):
    card = json.loads((card_run / "dexbench_policy.json").read_text())
    (card_run / "dexbench_policy.json").write_text(json.dumps({**card, "task": "reorient"}))
    out = tmp_path / "x.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                str(card_run / "model.zip"),
                "--task",
                "rotate",
                "--objects",
                "cube",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "trained on task 'reorient'" in err and "--task reorient" in err
    assert not out.exists()


def test_card_with_a_missing_loader_fails_before_work(card_run, tmp_path, capsys):
    card = json.loads((card_run / "dexbench_policy.json").read_text())
    card["loader"] = "not_installed"
    (card_run / "dexbench_policy.json").write_text(json.dumps(card))
    assert (
        main(
            [
                "eval",
                "--policy",
                str(card_run / "model.zip"),
                "--objects",
                "cube",
                "--out",
                str(tmp_path / "x.json"),
                "--quiet",
            ]
        )
        == 1
    )
    err = capsys.readouterr().err
    assert "not_installed" in err and "dexbench[train]" in err and "Traceback" not in err


# ------------------------------------------------------------------------------------------ tasks
def test_settings_name_a_known_task():
    reorient = EvalSettings(env=EnvSettings(task="reorient"))
    assert EvalSettings().task == "rotate" and reorient.env_id("cube") == "DexReorient-cube-v2"
    with pytest.raises(ValueError, match="reorient"):
        EnvSettings(task="juggle")


@pytest.fixture(scope="module")
def reorient_run():
    settings = EvalSettings(episodes=2, max_steps=6, env=EnvSettings(task="reorient", collision="convex_hull"))
    return settings, evaluate(["random", "zero"], ["cube"], settings)


def test_reorient_evaluation_is_a_valid_reorient_result(reorient_run):
    settings, per_object = reorient_run
    assert per_object[0]["env_id"] == "DexReorient-cube-v2"
    doc = build_result(
        per_object,
        settings,
        split="custom",
        method=MethodInfo(name="r", algorithm="random"),
        runs=[RunRecord(policy="random"), RunRecord(policy="zero")],
        command="pytest",
    )
    assert doc["task"]["family"] == "reorient" and doc["task"]["env_ids"] == ["DexReorient-cube-v2"]
    assert doc["task"]["env_version"] == get_task("reorient").version and doc["track"] == "full"
    assert doc["evaluation"]["env_config"] == get_task("reorient").config_class().to_dict()
    assert validate_result(doc) is doc
    rotate_ids = copy.deepcopy(doc)
    rotate_ids["task"]["family"] = "rotate"
    assert "$.results[0].env_id" in _paths(rotate_ids)


def test_reorient_batched_episodes_match_the_single_env(reorient_run):
    """The vector env of the reorient task gives what one reorient env per episode gives."""

    class ZerosOneByOne:
        def act(self, observation):
            return np.zeros(20, np.float32)

        def reset(self):
            pass

    settings, per_object = reorient_run
    one_by_one = evaluate(ZerosOneByOne(), ["cube"], settings)[0]["runs"][0]
    assert one_by_one == {**per_object[0]["runs"][1], "run": 0}  # "zero" has act_batch: the vector env ran it


def test_cli_eval_reorient_end_to_end(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "eval",
                "--task",
                "reorient",
                "--policy",
                "random",
                "--objects",
                "cube",
                "--collision",
                "convex_hull",
                "--episodes",
                "1",
                "--max-steps",
                "5",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert main(["leaderboard", "validate", str(out)]) == 0
    doc = load_result(out)
    assert doc["task"]["family"] == "reorient" and doc["results"][0]["env_id"] == "DexReorient-cube-v2"


def test_eval_modules_have_no_import_cycle():
    """The CLI and the eval package import one way: every import statement (module or function level) counts."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "dexbench"
    files = {"dexbench.cli": root / "cli.py", **{f"dexbench.eval.{p.stem}": p for p in (root / "eval").glob("*.py")}}
    files["dexbench.eval"] = files.pop("dexbench.eval.__init__")
    graph = {}
    for name, path in files.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                targets |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
            elif isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
        graph[name] = sorted(t for t in targets & set(files) if t != name and t != "dexbench.eval")

    def reach(start, node, seen):
        for nxt in graph[node]:
            if nxt == start:
                return True
            if nxt not in seen:
                seen.add(nxt)
                if reach(start, nxt, seen):
                    return True
        return False

    cyclic = [name for name in graph if reach(name, name, set())]
    assert cyclic == [], {name: graph[name] for name in cyclic}
    assert "dexbench.eval.results" not in graph["dexbench.eval.validation"]
    assert "dexbench.cli" not in graph["dexbench.eval.cli_eval"]


def test_asset_digest_is_the_same_for_two_preparations_of_one_object(tmp_path, monkeypatch):
    """Two fresh caches prepare the same geometry: the recorded digest is equal (metadata times left out)."""
    import subprocess
    import sys

    code = (
        "import gymnasium as gym, dexbench\n"
        "from dexbench.eval.provenance import asset_sha256\n"
        "print(asset_sha256(gym.make(dexbench.env_id('cube'), collision='convex_hull')))"
    )
    digests = []
    for home in ("a", "b"):
        env = dict(__import__("os").environ, DEXBENCH_HOME=str(tmp_path / home))
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        digests.append(out.stdout.strip().splitlines()[-1])
    assert digests[0] == digests[1] and len(digests[0]) == 64


def test_a_factorys_identity_covers_its_packages_data_files(tmp_path, monkeypatch):
    """A resume never reuses units of a factory whose package's data (weights it loads) changed."""
    import sys

    from dexbench.eval.provenance import policy_identity

    package = tmp_path / "datapolicy"
    package.mkdir()
    (package / "__init__.py").write_text("def make(obs_space, act_space, seed):\n    raise NotImplementedError\n")
    (package / "weights.bin").write_bytes(b"\x00" * 16)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "datapolicy", raising=False)
    before = policy_identity("datapolicy:make")
    (package / "weights.bin").write_bytes(b"\x01" * 16)
    assert policy_identity("datapolicy:make") != before


def test_eval_off_a_terminal_says_what_finished(tmp_path):
    """Off a terminal (a log file), ``dexbench eval`` prints one line per finished run x object, no bar redraws."""
    import subprocess
    import sys

    out = tmp_path / "r.json"
    argv = [
        "eval",
        "--policy",
        "zero",
        "--policy",
        "zero",
        "--objects",
        "cube",
        "mug",
        "--collision",
        "convex_hull",
        "--episodes",
        "1",
        "--max-steps",
        "2",
        "--out",
        str(out),
    ]
    proc = subprocess.run([sys.executable, "-m", "dexbench.cli", *argv], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("dexbench eval: ")]
    assert len(lines) == 4 and lines[-1].startswith("dexbench eval: 4/4 units done (run ")
    assert "\r" not in proc.stderr
