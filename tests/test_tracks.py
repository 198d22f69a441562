"""Tracks as frozen values, and the engine a default install gets."""

import tomllib
from pathlib import Path

from packaging.requirements import Requirement

from dexbench.eval.protocol import TRACKS

ROOT = Path(__file__).resolve().parents[1]


def test_the_core_install_gets_every_tracks_engine():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (mujoco,) = [Requirement(d) for d in deps if Requirement(d).name == "mujoco"]
    for name, track in TRACKS.items():
        assert mujoco.specifier.contains(track.mujoco), (name, track.mujoco, str(mujoco.specifier))


def test_each_track_admits_its_own_settings_and_supersedes_only_its_past():
    for track in TRACKS.values():
        assert track.admits(track.episodes, track.max_steps, track.env)
        assert not track.admits(track.episodes + 1, track.max_steps, track.env)
        assert track.superseded_by(track.env) is None
        for past in track.past:
            assert past.version < track.version and track.superseded_by(past.env) == past.version
            assert not track.admits(track.episodes, track.max_steps, past.env)


def test_the_result_line_says_when_the_engine_is_not_the_tracks():
    import copy
    import json

    from dexbench.eval.cli_eval import ranking_line

    doc = json.loads((ROOT / "leaderboard" / "entries" / "random--test.json").read_text())
    assert ranking_line(doc).endswith(": ranked")
    other = copy.deepcopy(doc)
    other["libraries"]["mujoco"] = "4.2.0"
    assert ranking_line(other).endswith("mujoco 4.2.0 (track 4.1.0): does not reproduce the committed entries exactly")
