import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import dexbench
from dexbench.cli import build_parser, main
from dexbench.env_settings import EnvSettings

pytestmark = pytest.mark.needs_meshes


@pytest.fixture
def home(tmp_path, monkeypatch):
    monkeypatch.setenv("DEXBENCH_HOME", str(tmp_path / "home"))
    return tmp_path / "home"


def test_parser_accepts_lists():
    args = build_parser().parse_args(["assets", "prepare", "--objects", "cube", "mug", "--jobs", "2"])
    assert args.objects == ["cube", "mug"] and args.jobs == 2
    args = build_parser().parse_args(["eval", "--policy", "a", "--policy", "b", "--out", "r.json"])
    assert args.policy == ["a", "b"] and args.episodes is None  # protocol defaults are resolved in one place


def test_core_cli_never_imports_baselines():
    code = "import sys, dexbench.cli, dexbench.eval; print([m for m in sys.modules if m.startswith('baselines')])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ.copy())
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr


def test_duplicate_objects_are_refused(capsys):
    assert main(["assets", "list", "--objects", "cube", "cube"]) == 2
    assert "more than once" in capsys.readouterr().err


def test_prepare_list_verify(home, capsys):
    assert main(["assets", "list", "--objects", "cube", "mug", "--collision", "convex_hull", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed["objects"] == {"cube": "missing", "mug": "missing"}
    assert (
        main(["assets", "prepare", "--objects", "cube", "mug", "--collision", "convex_hull", "--jobs", "2", "--quiet"])
        == 0
    )
    assert "prepared 2 object(s)" in capsys.readouterr().err
    main(["assets", "list", "--objects", "cube", "mug", "--collision", "convex_hull", "--json"])
    assert json.loads(capsys.readouterr().out)["objects"] == {"cube": "ready", "mug": "ready"}
    assert main(["assets", "verify"]) == 0
    # Damage one file: verify reports it and exits non-zero.
    entry = next(p for p in home.iterdir() if p.name.startswith("mug-"))
    (entry / "visual.stl").write_bytes(b"broken")
    assert main(["assets", "verify"]) == 1
    assert "mug" in capsys.readouterr().out


def test_unknown_object_is_a_clear_error(home, capsys):
    assert main(["assets", "prepare", "--objects", "bleach_clenser"]) == 2
    err = capsys.readouterr().err
    assert "unknown object 'bleach_clenser'" in err and "bleach_cleanser" in err


def test_assets_add_registers_custom_object(home, tmp_path):
    mesh = trimesh.creation.capsule(height=0.3, radius=0.1)  # too big: the fit rule scales it down
    path = tmp_path / "capsule.stl"
    mesh.export(path)
    assert main(["assets", "add", "my_capsule", str(path), "--collision", "convex_hull"]) == 0
    assert dexbench.env_id("my_capsule") in gym.registry
    env = gym.make(dexbench.env_id("my_capsule"), collision="convex_hull")
    obs, info = env.reset(seed=0)
    ext = np.asarray(env.unwrapped.object_model.asset_metadata["extents"])
    assert max(ext) <= 0.130 + 1e-6 and min(ext) <= 0.065 + 1e-6
    assert np.isfinite(env.step(env.action_space.sample())[0]["observation"]).all()
    # Persisted: a fresh process sees the id after `import dexbench`.
    code = (
        f"import gymnasium as gym, dexbench; e = gym.make({dexbench.env_id('my_capsule')!r}, "
        "collision='convex_hull');"
        "print(e.reset(seed=0)[1]['object'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ.copy())
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("my_capsule")


def test_register_object_rejects_bad_input(tmp_path, home):
    with pytest.raises(ValueError, match="benchmark objects"):
        dexbench.register_object("cube", tmp_path / "x.stl")
    with pytest.raises(ValueError, match="lowercase letters, digits"):
        dexbench.register_object("My Mesh", tmp_path / "x.stl")
    with pytest.raises(FileNotFoundError, match="not found"):
        dexbench.register_object("nothing_here", tmp_path / "missing.stl")
    from dexbench_assets import InvalidMeshError

    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    with pytest.raises(InvalidMeshError):
        dexbench.register_object("empty_mesh", empty, collision="convex_hull")


def test_assets_download_writes_an_asset_source(tmp_path, capsys):
    from dexbench.cli import main

    out = tmp_path / "meshes"
    assert main(["assets", "download", "--to", str(out), "--objects", "cube", "--quiet"]) == 0
    assert (out / "contactdb_objects" / "cube.stl").is_file()
    assert capsys.readouterr().out.strip() == f"export DEXBENCH_ASSET_SOURCE={out}"
    assert main(["assets", "download", "--to", str(out), "--objects", "cube", "--quiet"]) == 0  # kept: verified
    assert "0 fetched, 1 already there" in capsys.readouterr().err


def test_prepare_progress_shows_objects_in_flight_and_a_measured_eta():
    """`assets prepare --jobs 2`: the objects in flight, one redraw per change, an ETA from the measured cost."""
    from tqdm import tqdm

    from dexbench_assets.parallel import BAR_FORMAT, PrepareProgress

    class Stream:
        def __init__(self):
            self.lines = []

        def write(self, s):
            self.lines += [x for x in s.split("\r") if x.strip()]

        def flush(self):
            pass

    now = [0.0]
    stream = Stream()
    bar = tqdm(total=4, file=stream, mininterval=0, bar_format=BAR_FORMAT, ascii=True)
    show = PrepareProgress(bar, 4, 2, clock=lambda: now[0])
    show.start("cube")
    show.start("mug")
    show.draw()
    assert "in flight: cube, mug | ETA after the first object" in stream.lines[-1]
    drawn = len(stream.lines)
    now[0] = 10.0
    show.finish("cube")
    show.start("apple")
    show.draw(1)
    assert len(stream.lines) == drawn + 1  # one change, one line
    # 1 queued x 10 s + mug's 0 s left + apple's 10 s, over 2 workers
    assert "1/4" in stream.lines[-1] and "in flight: mug, apple | ETA 0:10 (10.0 s/object)" in stream.lines[-1]
    now[0] = 20.0
    for name in ("mug", "apple"):
        show.finish(name)
    show.start("knife")
    show.draw(2)
    # mug took 20 s: the mean is 13.3 s, knife has all of it left, on the one worker still busy
    assert "3/4" in stream.lines[-1] and "in flight: knife | ETA 0:13 (13.3 s/object)" in stream.lines[-1]
    now[0] = 30.0
    show.finish("knife")
    show.draw(1)
    bar.close()
    assert stream.lines[-1].count("4/4") == 1 and "12.5 s/object" in stream.lines[-1]
    assert sum("4/4" in line for line in stream.lines) == 1  # the final state once


def test_unranked_reasons_name_the_setting_and_its_source():
    """A result says why it is unranked: each setting that differs from its track's, and where it came from."""
    import copy

    from dexbench.eval.cli_eval import ranking_line
    from dexbench.eval.leaderboard import ranking_issues as unranked_reasons
    from dexbench.eval.validation import load_result
    from dexbench.tasks import TASKS

    doc = load_result("leaderboard/entries/random--test.json")
    current = copy.deepcopy(doc)
    current["task"]["env_version"] = TASKS[doc["task"]["family"]].version
    current["evaluation"]["env_kwargs"] = {"collision": "coacd"}
    assert unranked_reasons(current) == [] and ranking_line(current).endswith(": ranked")
    if doc["task"]["env_version"] != current["task"]["env_version"]:
        assert unranked_reasons(doc)[0].startswith(f"env v{doc['task']['env_version']}, superseded by v")
    hull = copy.deepcopy(current)
    hull["evaluation"]["env_kwargs"] = {"collision": "convex_hull"}
    line = ranking_line(hull, {"env_kwargs.collision": "from the policy card"})
    assert line.startswith(f"track full (DexRotate v{TASKS['rotate'].version}, test split): unranked: ")
    assert "collision=convex_hull from the policy card (the full track uses coacd)" in line
    short = copy.deepcopy(current)
    short["evaluation"]["episodes_per_object"] = 2
    assert unranked_reasons(short) == ["episodes=2 (the full track uses 5)"]


def test_eval_and_validate_print_the_track_and_why_unranked(home, tmp_path, capsys):
    """`eval` and `leaderboard validate` name the result's track, and why it is unranked."""
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                "zero",
                "--objects",
                "cube",
                "--collision",
                "convex_hull",
                "--episodes",
                "1",
                "--track",
                "full",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "preparing" not in err
    assert "track full (DexRotate v" in err and "unranked: split=custom" in err
    assert "episodes=1 from --episodes (the full track uses 5)" in err
    assert "collision=convex_hull from --collision (the full track uses coacd)" in err
    assert main(["leaderboard", "validate", str(out)]) == 0
    line = capsys.readouterr().out
    assert line.startswith(f"{out}: valid; track full (DexRotate v") and "collision=convex_hull (the full" in line


def test_eval_without_track_lands_in_the_track_it_was_run_on(home, tmp_path, capsys):
    """Without ``--track``, convex-hull settings (the original's geometry) land in the hull track, not unranked."""
    from dexbench.eval.protocol import HULL_ENV, LITE1_ENV, LITE2_ENV, track_for

    out = tmp_path / "r.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                "zero",
                "--objects",
                "cube",
                "--collision",
                "convex_hull",
                "--episodes",
                "1",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "track hull (DexRotate v" in err and "collision" not in err.split("unranked:")[-1]
    assert json.loads(out.read_text())["track"] == "hull"
    assert track_for(HULL_ENV) == "hull" and track_for(EnvSettings()) == "full"
    assert track_for(HULL_ENV.replace(task="reorient")) == "hull"
    assert track_for(LITE1_ENV) == "lite" and track_for(LITE2_ENV.replace(collision="coacd")) == "full"
    assert track_for(LITE2_ENV) == "lite"  # the current version; v1's settings land there too
