"""Custom objects: names, a hostile registry, import without writes, locking.

Each test runs with its own hermetic ``DEXBENCH_HOME``; ``import dexbench`` runs in fresh processes.
"""

# Fixtures are imported from assets_helpers, which pyflakes sees as unused / redefined:
# ruff: noqa: F401, F811
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from assets_helpers import REPO, asset_env, write_stl

import dexbench_assets as da
from dexbench.custom import REGISTRY_FILE, check_custom_name, register_object


def _env(home: Path | str) -> dict[str, str]:
    env = os.environ.copy()
    env["DEXBENCH_HOME"] = str(home)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    return env


def _python(code: str, home: Path | str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-W", "always", "-c", code],
        capture_output=True,
        text=True,
        env=_env(home),
        cwd=cwd,
        timeout=300,
    )


def _box(tmp_path: Path, name: str = "box.stl", extents: tuple[float, ...] = (0.05, 0.04, 0.03)) -> Path:
    return write_stl(trimesh.creation.box(extents=extents), tmp_path / name)


def _files_under(root: Path) -> list[str]:
    """Everything under ``root`` except lock files (infrastructure, not content)."""
    if not root.exists():
        return []
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if ".locks" not in p.parts)


@pytest.mark.parametrize(
    "name",
    [
        "thing\n",
        "thing\n\n",
        "\nthing",
        "Thing",
        "my-thing",
        "my thing",
        "",
        "thing.stl",
        "../x",
        "a" * 65,
        "a" * 230,
        "_x",
        "mug",
        "cube",
        "all",
        "train",
        "test",
        "custom",
        5,
        None,
    ],
)
def test_bad_custom_names_are_refused(name: object, asset_env: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError) as err:
        check_custom_name(name)
    assert isinstance(err.value, da.InvalidNameError) and "\n" not in str(err.value)
    with pytest.raises(ValueError):
        register_object(name, _box(tmp_path), collision="convex_hull", persist=True)  # type: ignore[arg-type]
    assert _files_under(asset_env) == []  # nothing stored


def test_good_names_pass() -> None:
    for name in ("thing", "a", "my_thing_2", "a" * 64, "x_", "9lives"):
        assert check_custom_name(name) == name


_GOOD = {"mesh": "MESH_PATH", "geom_euler": [0, 0, 0]}  # MESH_PATH: replaced by a real file in the test
FORMAT = "dexbench-custom-objects/1"


@pytest.mark.parametrize(
    "content",
    [
        "[]",
        '"text"',
        "42",
        "null",
        '{"objects": []}',
        '{"objects": "x"}',
        '{"no_objects": {}}',
        "{not json",
        "\x00\xff binary",
        "",
        json.dumps({"format": FORMAT, "objects": {"bad\n": _GOOD, "ok_one": _GOOD}}),
        json.dumps(
            {
                "format": FORMAT,
                "objects": {"ok_one": _GOOD, "x": "not a dict", "y": {"mesh": 5}, "mug": _GOOD, "all": _GOOD},
            }
        ),
        json.dumps(
            {
                "format": FORMAT,
                "objects": {"ok_one": _GOOD, "z": {"mesh": "/a.stl", "geom_euler": [1, "x"]}, "a" * 300: _GOOD},
            }
        ),
        json.dumps({"format": FORMAT, "objects": {"ok_one": _GOOD, "gone": {"mesh": "/nonexistent/gone.stl"}}}),
        json.dumps({"objects": {"ok_two": _GOOD}}),  # no format key (no release wrote one): ignored
    ],
)
def test_bad_registry_never_breaks_import(content: str, tmp_path: Path) -> None:
    home = tmp_path / "home"
    home.mkdir()
    (home / REGISTRY_FILE).write_text(content.replace("MESH_PATH", str(_box(tmp_path))))
    before = _files_under(home)
    code = (
        "import dexbench, gymnasium as gym; dexbench.register_persisted(); "
        "print('DexRotate-ok_one-v' in str(list(gym.registry)))"
    )
    out = _python(code, home)
    assert out.returncode == 0, out.stderr
    assert _files_under(home) == before  # import wrote nothing
    if "ok_one" in content:
        assert out.stdout.strip() == "True"  # the good entry survives the bad ones
        assert out.stderr.count("skipping custom object") >= 1
    else:
        assert "ignoring the custom-object registry" in out.stderr
    assert str(home / REGISTRY_FILE) in out.stderr  # the warning names the file


def test_dexbench_home_a_file_fails_on_use_not_at_import(tmp_path: Path) -> None:
    home = tmp_path / "home_is_a_file"
    home.write_text("not a folder")
    out = _python("import dexbench; dexbench.register_persisted(); print('imported')", home)
    assert out.returncode == 0 and "imported" in out.stdout, out.stderr
    code = (
        "import dexbench_assets as da\n"
        "try:\n    da.prepare(da.request_for_object('cube'), da.PipelineParams(collision='convex_hull'))\n"
        "except da.CacheAccessError as e:\n    print('ERR', e)\n"
    )
    out = _python(code, home)
    assert out.stdout.startswith("ERR") and "is a file" in out.stdout and str(home) in out.stdout, out.stderr
    assert home.read_text() == "not a folder"


def test_import_never_writes(tmp_path: Path) -> None:
    home = tmp_path / "not_yet"
    out = _python("import dexbench, dexbench_assets as da; dexbench.register_persisted(); print(da.cache_root())", home)
    assert out.returncode == 0, out.stderr
    assert not home.exists()  # created lazily, at the first write


def test_relative_home_is_made_absolute(tmp_path: Path) -> None:
    box = _box(tmp_path)
    code = (
        "import dexbench_assets as da, os\n"
        f"a = da.prepare(da.MeshRequest(name='rel_box', local_path={str(box)!r}), "
        "da.PipelineParams(collision='convex_hull'), progress=False)\n"
        "print(a.directory.is_absolute(), a.directory)\nos.chdir('/')\nprint(da.cached_asset("
        f"da.MeshRequest(name='rel_box', local_path={str(box)!r}), da.PipelineParams(collision='convex_hull')) == a)\n"
    )
    out = _python(code, "rel_home", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0].startswith("True " + str(tmp_path / "rel_home")) and lines[1] == "True"


def _add(i: int, box: Path, home: Path) -> subprocess.Popen[str]:
    code = (
        f"import dexbench\ndexbench.register_object('thing{i}', {str(box)!r}, collision='convex_hull', persist=True)\n"
    )
    return subprocess.Popen([sys.executable, "-c", code], env=_env(home), text=True, stderr=subprocess.PIPE)


def test_parallel_adds_keep_every_entry(tmp_path: Path) -> None:
    home = tmp_path / "home"
    boxes = [_box(tmp_path, f"box{i}.stl", (0.03 + 0.002 * i, 0.04, 0.05)) for i in range(8)]
    procs = [_add(i, boxes[i], home) for i in range(8)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    objects = json.loads((home / REGISTRY_FILE).read_text())["objects"]
    assert sorted(objects) == sorted(f"thing{i}" for i in range(8))
    out = _python(
        "import dexbench, gymnasium as gym; dexbench.register_persisted(); print(sum(f'DexRotate-thing{i}-v'"
        " in str(list(gym.registry)) for i in range(8)))",
        home,
    )
    assert out.stdout.strip() == "8", out.stderr


def test_failed_add_leaves_nothing(asset_env: Path, tmp_path: Path) -> None:
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(os.urandom(3000))
    flat = write_stl(
        trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], faces=[[0, 1, 2], [1, 3, 2]]),
        tmp_path / "flat.stl",
    )
    for i, path in enumerate((empty, garbage, flat)):
        with pytest.raises(da.InvalidMeshError):
            register_object(f"bad_{i}", path, collision="convex_hull", persist=True)
    with pytest.raises(FileNotFoundError):
        register_object("missing_one", tmp_path / "nope.stl", persist=True)
    with pytest.raises(ValueError, match="geom_euler"):
        register_object("bad_euler", _box(tmp_path), geom_euler=(0, float("nan"), 0), persist=True)
    assert _files_under(asset_env) == []


@pytest.mark.parametrize("content", ["[]", "{bad json", '{"objects": 3}'])
def test_add_refuses_an_unusable_registry_before_any_work(asset_env: Path, tmp_path: Path, content: str) -> None:
    asset_env.mkdir(parents=True)
    (asset_env / REGISTRY_FILE).write_text(content)
    with pytest.raises(ValueError, match=REGISTRY_FILE):
        register_object("fine_name", _box(tmp_path), collision="convex_hull", persist=True)
    assert _files_under(asset_env) == [REGISTRY_FILE]  # no entry, no mesh copy
    assert (asset_env / REGISTRY_FILE).read_text() == content  # the user's file untouched


def test_mesh_over_mujoco_face_limit_is_refused_at_add(asset_env: Path, tmp_path: Path) -> None:
    big = trimesh.creation.icosphere(subdivisions=7)  # 327,680 triangles
    path = write_stl(big, tmp_path / "big.stl")
    with pytest.raises(da.InvalidMeshError, match=r"327,680 triangles.*200,000.*decimate") as err:
        register_object("big_sphere", path, collision="convex_hull", persist=True)
    assert "\n" not in str(err.value)
    assert _files_under(asset_env) == []


def test_non_watertight_mesh_warns_and_gets_legacy_mass(asset_env: Path, tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    open_box = trimesh.Trimesh(vertices=box.vertices, faces=box.faces[:-2], process=False)  # one side missing
    path = write_stl(open_box, tmp_path / "open_box.stl")
    with pytest.warns(da.MeshWarning, match="not watertight.*legacy"):
        register_object("open_box", path, collision="convex_hull")
    md = da.cached_asset(
        da.MeshRequest(name="open_box", local_path=str(path), apply_fit_rule=True),
        da.PipelineParams(collision="convex_hull"),
    ).metadata  # type: ignore[union-attr]
    # MuJoCo's legacy rule on the 10 remaining triangles (as an independent compile gives), under the closed box's
    import mujoco

    xml = (
        f'<mujoco><asset><mesh name="m" file="{path}" inertia="legacy"/></asset><worldbody><body><freejoint/>'
        '<geom type="mesh" mesh="m" density="567"/></body></worldbody></mujoco>'
    )
    assert md["mass"] == pytest.approx(float(mujoco.MjModel.from_xml_string(xml).body_mass[1]), rel=1e-6)
    assert 0.5 * 567.0 * 0.05**3 < md["mass"] < 567.0 * 0.05**3
    assert md["visual_watertight"] is False
    assert np.isfinite(md["inertia"]).all()
