"""``import dexbench`` is cheap and side-effect free: it writes nothing and loads no heavy library."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dexbench.registration import ENV_VERSION

REPO = Path(__file__).resolve().parents[1]
#: ``dexbench_assets``' light modules (names, keys, cache root) load at import to read the custom-object registry.
HEAVY = ("trimesh", "scipy", "torch", "baselines", "coacd", "stable_baselines3", "filelock", "mujoco")

PROBE = f"""
import json, os, sys
import dexbench
import gymnasium as gym
dexbench.RotateConfig.from_value(dexbench.presets.EASY)  # configs and layouts are cheap too
dexbench.OBS_LAYOUT.object_quat.slice
print(json.dumps({{
    "heavy": sorted(m for m in {HEAVY!r} if m in sys.modules),
    "home_exists": os.path.exists(os.environ["DEXBENCH_HOME"]),
    "ids": {{p: sum(1 for i in gym.registry if i.startswith(p + "-")) for p in ("DexRotate", "DexReorient")}},
}}))
"""


def _probe(home: Path, code: str = PROBE) -> dict:
    env = {"DEXBENCH_HOME": str(home), "PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_writes_nothing_and_loads_no_heavy_module(tmp_path):
    home = tmp_path / "fresh-home"
    result = _probe(home)
    assert result["heavy"] == [], f"import dexbench loaded {result['heavy']}"
    assert not result["home_exists"], "import dexbench created DEXBENCH_HOME"
    assert not home.exists()
    # every object and the Train/Test/All ids of every task family, registered by the import
    assert result["ids"] == {"DexRotate": (114 + 3) * 3, "DexReorient": (114 + 3) * 2}  # v0-v2, v1-v2


@pytest.mark.parametrize(
    "registry",
    [
        '{"objects": {"bad\\nname": {"mesh": "/nope.stl"}}}',
        "[1, 2, 3]",
        "not json at all",
        '{"objects": 5}',
        '{"objects": ' + "[" * 100_000 + "]" * 100_000 + "}",
    ],
    ids=["bad-name", "a-list", "not-json", "objects-not-a-mapping", "nested-too-deep"],
)
def test_import_ignores_a_bad_custom_registry(tmp_path, registry):
    home = tmp_path / "home"
    home.mkdir()
    (home / "custom_objects.json").write_text(registry)
    before = sorted(p.name for p in home.iterdir())
    assert _probe(home)["heavy"] == []
    assert sorted(p.name for p in home.iterdir()) == before  # nothing written beside it


def test_import_survives_a_home_that_is_a_file(tmp_path):
    home = tmp_path / "home-file"
    home.write_text("not a folder")
    assert _probe(home)["home_exists"]  # untouched, and import still works
    assert home.read_text() == "not a folder"


def test_lazy_names_resolve_and_unknown_names_raise():
    import dexbench

    for name in dexbench.__all__:
        getattr(dexbench, name)  # a lazy name whose module or attribute is gone raises here
    assert set(dexbench.__all__) <= set(dir(dexbench))
    with pytest.raises(AttributeError, match="no attribute 'DexRotateEnvv'"):
        dexbench.DexRotateEnvv  # noqa: B018


def test_persisted_custom_objects_are_registered_at_import(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    mesh = tmp_path / "thing.stl"
    mesh.write_bytes(b"solid t\nendsolid t\n")  # never read: registering needs no asset work
    (home / "custom_objects.json").write_text(
        json.dumps({"format": "dexbench-custom-objects/1", "objects": {"my_thing": {"mesh": str(mesh)}}})
    )
    code = (
        "import json, gymnasium as gym, dexbench\n"
        "ids = [i for i in gym.registry if 'my_thing' in i]\n"
        "print(json.dumps([ids, gym.spec(ids[0]).kwargs['object_name'], dexbench.get_object('my_thing').split]))"
    )
    ids, name, split = _probe(home, code)
    assert ids == [f"DexRotate-my_thing-v{ENV_VERSION}", "DexReorient-my_thing-v2"]  # every task family
    assert name == "my_thing" and split == "custom"
    assert sorted(p.name for p in home.iterdir()) == ["custom_objects.json"]


@pytest.mark.needs_meshes
def test_make_does_not_import_the_vector_entry_point():
    import os

    code = (
        "import json, sys, gymnasium as gym, dexbench\n"
        "from gymnasium.envs.registration import load_env_creator\n"
        "env = gym.make(dexbench.env_id('cube'), collision='convex_hull')\n"
        "env.reset(seed=0)\n"
        "module = env.spec.vector_entry_point.split(':')[0]\n"
        "imported = module in sys.modules\n"
        "print(json.dumps([module, imported, callable(load_env_creator(env.spec.vector_entry_point))]))"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    module, imported, loads = json.loads(out.stdout.strip().splitlines()[-1])
    assert not imported, f"gymnasium.make imported the vector entry point's module {module}"
    assert loads, "the vector entry point does not load"
