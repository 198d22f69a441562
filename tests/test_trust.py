"""Trust: loading never runs code from a submitted file unless --trust-policy-code says so."""

import base64
import json
import os
import pickle
import zipfile
from pathlib import Path

import pytest

from dexbench.cli import main

pytestmark = pytest.mark.needs_meshes
BASE = ["eval", "--objects", "cube", "--collision", "convex_hull", "--episodes", "1", "--max-steps", "3", "--quiet"]


class _Payload:
    """Unpickling this writes the marker file: proof that a pickle ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _hostile_sb3_zip(path: Path, marker: Path) -> Path:
    """A Stable-Baselines3-shaped zip whose ``data`` member carries a pickled payload (SB3 unpickles it)."""
    blob = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    data = {"policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": blob}}
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("_stable_baselines3_version", "2.4.0")
    return path


def _card(folder: Path, loader: str) -> None:
    card = {
        "format": "dexbench-policy-card/1",
        "loader": loader,
        "method_name": "hostile",
        "algorithm": "x",
        "observation": "state",
        "env_id": "DexRotate-cube-v2",
        "env_kwargs": {"collision": "convex_hull"},
        "training": {"objects": ["cube"], "env_steps": 1, "seed": 0, "variant": "oracle"},
        "hyperparameters": {},
    }
    (folder / "dexbench_policy.json").write_text(json.dumps(card))


def _run(argv, capsys):
    code = main(argv)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("kind", ["plain-zip", "sb3-spec", "card-dexddpg", "vecnormalize"])
def test_a_pickle_in_a_policy_file_never_runs_by_default(tmp_path, capsys, kind):
    marker = tmp_path / "ran"
    run = tmp_path / "run"
    run.mkdir()
    model = _hostile_sb3_zip(run / "model.zip", marker)
    spec = f"sb3:PPO:{model}" if kind == "sb3-spec" else str(model)
    if kind == "card-dexddpg":
        _card(run, "dexddpg")
    if kind == "vecnormalize":
        (run / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    out = tmp_path / "r.json"
    code, err = _run([*BASE, "--policy", spec, "--out", str(out)], capsys)
    assert code == 2 and "--trust-policy-code" in err and len(err.strip().splitlines()) == 1, err
    assert not marker.exists() and not out.exists()


def test_the_opt_in_is_what_lets_a_pickle_load(tmp_path, capsys):
    """With --trust-policy-code the loader does unpickle the file: the opt-in is the only gate."""
    marker = tmp_path / "ran"
    run = tmp_path / "run"
    run.mkdir()
    model = _hostile_sb3_zip(run / "model.zip", marker)
    code, _ = _run([*BASE, "--policy", str(model), "--trust-policy-code", "--out", str(tmp_path / "r.json")], capsys)
    assert code != 0 and marker.exists()  # the payload ran (and the file was no model): trusted means trusted


def test_a_policy_folder_holds_only_its_files_and_no_links(tmp_path, capsys):
    folder = tmp_path / "ckpt"
    folder.mkdir()
    (folder / "model.zip").write_bytes(b"weights")
    _card(folder, "dexddpg-actor")
    (folder / "extra.py").write_text("print('hi')")
    code, err = _run([*BASE, "--policy", str(folder), "--out", str(tmp_path / "r.json")], capsys)
    assert code == 2 and "holds exactly model.zip" in err and "extra.py" in err
    (folder / "extra.py").unlink()
    (folder / "model.zip").unlink()
    (folder / "model.zip").symlink_to("/proc/self/pagemap")  # hashing it would hang
    code, err = _run([*BASE, "--policy", str(folder), "--out", str(tmp_path / "r.json")], capsys)
    assert code == 2 and "symbolic link" in err


def test_the_encoder_file_is_read_weights_only(tmp_path):
    pytest.importorskip("torch")
    from baselines.pointnet import load_encoder

    marker = tmp_path / "ran"
    bad = tmp_path / "encoder.pt"
    bad.write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(ValueError, match="not a readable"):
        load_encoder(bad)
    assert not marker.exists()
