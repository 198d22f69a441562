"""Bad asset sources, registries and names are one-line errors naming the input."""

import json
import os
import subprocess
import sys
import threading

import pytest
from hostile_helpers import REPO, _run, needs_meshes

from dexbench.cli import main


@pytest.mark.parametrize("value", ["http://[::1", "http://host:99999999/", "bad\x00value"])
def test_malformed_asset_source_names_the_variable(monkeypatch, value):
    from dexbench_assets import AssetError
    from dexbench_assets.source import asset_source

    monkeypatch.setenv("DEXBENCH_ASSET_SOURCE", value) if "\x00" not in value else monkeypatch.setattr(
        "os.environ", {**os.environ, "DEXBENCH_ASSET_SOURCE": value}
    )
    with pytest.raises(AssetError, match="DEXBENCH_ASSET_SOURCE") as info:
        asset_source()
    assert "\n" not in str(info.value)


def test_http_redirect_loop_is_one_line(tmp_path):
    import http.server

    from dexbench_assets import AssetError
    from dexbench_assets.source import _fetch_url

    class Loop(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802
            self.send_response(302)
            self.send_header("Location", self.path)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Loop)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with pytest.raises(AssetError) as info:
            _fetch_url(f"http://127.0.0.1:{server.server_port}/mesh.stl", "cube")
    finally:
        server.shutdown()
    assert "\n" not in str(info.value) and "redirect" in str(info.value)


@needs_meshes
def test_assets_add_refuses_an_existing_name(tmp_path, monkeypatch, capsys):
    import trimesh

    monkeypatch.setenv("DEXBENCH_HOME", str(tmp_path / "home"))
    mesh = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.05, 0.05)).export(mesh)
    other = tmp_path / "other.stl"
    trimesh.creation.box((0.04, 0.05, 0.06)).export(other)
    assert main(["assets", "add", "mybox", str(mesh), "--collision", "convex_hull"]) == 0
    first = json.loads((tmp_path / "home" / "custom_objects.json").read_text())
    code, _, err = _run(["assets", "add", "mybox", str(other), "--collision", "convex_hull"], capsys)
    assert code == 2 and "already exists" in err and "--replace" in err
    registry = json.loads((tmp_path / "home" / "custom_objects.json").read_text())
    assert registry == first  # the refused add changed nothing
    before = registry["objects"]["mybox"]["mesh"]
    assert main(["assets", "add", "mybox", str(other), "--collision", "convex_hull", "--replace"]) == 0
    after = json.loads((tmp_path / "home" / "custom_objects.json").read_text())["objects"]["mybox"]["mesh"]
    assert after != before


def test_a_stale_registry_entry_warns_once_in_one_line(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (home / "custom_objects.json").write_text(
        json.dumps(
            {
                "format": "dexbench-custom-objects/1",
                "objects": {"gone": {"mesh": str(tmp_path / "missing.stl"), "geom_euler": [0, 0, 0]}},
            }
        )
    )
    env = {**os.environ, "DEXBENCH_HOME": str(home), "PYTHONPATH": str(REPO)}
    proc = subprocess.run(
        [sys.executable, "-c", "import dexbench; dexbench.register_persisted()"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "gone" in lines[0], proc.stderr
