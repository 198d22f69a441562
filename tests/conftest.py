"""Test setup: the asset source, a hermetic asset cache per run, the test tiers and the mesh check.

Asset source: on machines without internet the meshes come from ``<repo>/../shared/objects/meshes`` (a copy
of geometry-dex's ``dex_envs/assets/stls/hand``) unless ``DEXBENCH_ASSET_SOURCE`` names another folder or an
http(s) URL. ``banana`` and ``stanford_bunny`` there are stand-ins whose checksums differ from upstream, so
the tests opt in to them explicitly. Without the meshes the tests that need them are not run and the session
fails with one line saying how to get them; the tests that need no mesh still run.

Hand source: the LEAP hand's model comes from ``<repo>/../shared/hands/mujoco_menagerie`` (an offline copy of
MuJoCo Menagerie's ``leap_hand/`` without its visual meshes) unless ``DEXBENCH_HAND_SOURCE`` names another.

Cache: unless the caller sets ``DEXBENCH_HOME`` (CI sets one per run; a developer may point it at a warm
shared cache), every test session gets a fresh temporary ``DEXBENCH_HOME`` that is deleted when the session
ends, so no test run sees assets a previous run left behind.

Tiers: plain ``pytest`` runs the fast tier (``addopts`` in ``pyproject.toml`` deselects the named tiers).
The named tiers run with ``pytest -m TIER`` (CI runs each as its own step, see ``.ci/run``):

- ``docs``: the strict Sphinx build and the headless-browser checks of the site (``tests/test_docs.py``).
- ``coacd``: the invariant, mass and physics checks on CoACD geometry (the fast tier runs them on the convex
  hull of every object) for :data:`COACD_OBJECTS`, preparing each asset it needs.
- ``bench``: the benchmarks' own tests (``benchmarks/**/test_*.py``, marked here by path).
- ``warp``: the warp backend on Warp's CPU device.
- ``rliable``: dexbench's statistics against rliable itself (``tests/test_rliable_crosscheck.py``; rliable needs
  pandas < 3, so CI runs this tier in a venv of its own).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_MESHES = REPO.parent / "shared" / "objects" / "meshes"
#: The offline copy of MuJoCo Menagerie's hand models (the LEAP hand) beside the checkout.
SHARED_HANDS = REPO.parent / "shared" / "hands" / "mujoco_menagerie"

os.environ.setdefault("DEXBENCH_ASSET_SOURCE", str(SHARED_MESHES))
if SHARED_HANDS.is_dir():
    os.environ.setdefault("DEXBENCH_HAND_SOURCE", str(SHARED_HANDS))
os.environ.setdefault("DEXBENCH_ALLOW_UNVERIFIED", "banana,stanford_bunny")
os.environ.setdefault("MUJOCO_GL", "egl")

from assets_helpers import needs_meshes as _asset_helpers_needs_meshes  # noqa: E402  (reads the source above)

#: The session's own cache folder (None when the caller chose DEXBENCH_HOME).
HERMETIC_HOME: Path | None = None
if not os.environ.get("DEXBENCH_HOME", "").strip():
    HERMETIC_HOME = Path(tempfile.mkdtemp(prefix="dexbench-test-home-"))
    os.environ["DEXBENCH_HOME"] = str(HERMETIC_HOME)
    # Deleted when the test process exits (also when benchmarks/conftest.py imports this module).
    atexit.register(shutil.rmtree, HERMETIC_HOME, ignore_errors=True)

#: Objects the ``coacd`` tier checks on CoACD geometry. CoACD runs on one core and its cost varies a
#: hundredfold (on 2 cores shared with other work: bleach_cleanser 0.4 s, cube 1 s, knife 1.5 s, banana 4.5 s,
#: power_drill 11 s, mug 14 s, wine_glass 16 s, scissors 30 s, airplane 37 s, stanford_bunny 40 s,
#: headphones 73 s, f_cups 288 s; median 15 s): all 114 would cost ~30 minutes of CI by
#: themselves. So CI checks these 12, prepared two at a time before the first test (``coacd_assets``): about
#: f_cups' time, ~5 minutes. They cover what differs between objects: the most pieces (f_cups: 83), one piece
#: (bleach_cleanser, cube), thin (knife, scissors, wine_glass), hollow (f_cups, mug, wine_glass), large
#: (power_drill), test-split objects (bleach_cleanser, stanford_bunny), the two stand-in meshes (banana,
#: stanford_bunny), and the benchmarks' objects (cube, bleach_cleanser, f_cups: cached for the ``bench`` tier).
#: The slowest comes first so that it is prepared beside the others, not after them.
#: ``DEXBENCH_TEST_COACD_OBJECTS=all`` (or a comma list) runs the tier on other objects.
COACD_OBJECTS = (
    "f_cups",
    "airplane",
    "banana",
    "bleach_cleanser",
    "cube",
    "headphones",
    "knife",
    "mug",
    "power_drill",
    "scissors",
    "stanford_bunny",
    "wine_glass",
)
#: The named tiers (pytest markers, registered in pyproject.toml) and the tier of files marked by path.
TIERS = ("docs", "coacd", "bench", "warp", "rliable")
TIER_BY_PATH = {"benchmarks": "bench"}
HOW_TO_GET_MESHES = (
    "set DEXBENCH_ASSET_SOURCE to a local copy of geometry-dex's dex_envs/assets/stls/hand "
    "(the folder holding ycb_objects/ and contactdb_objects/), or to an http(s) URL of that folder"
)


def coacd_objects() -> tuple[str, ...]:
    """The ``coacd`` tier's objects: ``$DEXBENCH_TEST_COACD_OBJECTS`` (``all`` or a comma list), else the subset."""
    raw = os.environ.get("DEXBENCH_TEST_COACD_OBJECTS", "").strip()
    if not raw:
        return COACD_OBJECTS
    from dexbench.objects import ALL_OBJECTS, get_object

    if raw == "all":
        return tuple(ALL_OBJECTS)
    names = tuple(n.strip() for n in raw.split(",") if n.strip())
    for name in names:
        get_object(name)  # an unknown name fails collection, naming the valid ones
    return names


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """A test taking ``coacd_object`` runs once per object of the ``coacd`` tier."""
    if "coacd_object" in metafunc.fixturenames:
        metafunc.parametrize("coacd_object", coacd_objects(), indirect=True)


@pytest.fixture(scope="session")
def coacd_assets() -> None:
    """Every ``coacd``-tier object's CoACD asset, prepared (one process per core) before the tier's first test."""
    import dexbench_assets as da
    from dexbench.objects import get_object

    requests = [get_object(name).mesh_request() for name in coacd_objects()]
    da.prepare_many(requests, da.PipelineParams(collision="coacd"), jobs=os.cpu_count() or 1, progress=False)


@pytest.fixture
def coacd_object(request: pytest.FixtureRequest, coacd_assets: None) -> str:
    """One object of the ``coacd`` tier (its CoACD asset prepared)."""
    return request.param


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by marker
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the tests of the folders in :data:`TIER_BY_PATH` (files this suite does not own) with their tier."""
    for item in items:
        try:
            top = item.path.relative_to(REPO).parts[0]
        except ValueError:
            continue
        if top in TIER_BY_PATH:
            item.add_marker(TIER_BY_PATH[top])


def _meshes_missing() -> str | None:
    """Why the benchmark meshes are unavailable (None when they are: a URL is trusted, a folder is looked in)."""
    from dexbench.objects import get_object
    from dexbench_assets.source import asset_source, is_url, locate

    source = asset_source()
    if is_url(source):
        return None
    cube = get_object("cube")
    found = Path(locate(cube.mesh_request(), source)).is_file()
    return None if found else f"no benchmark meshes at {source} (it has no {cube.mesh})"


def _needs_meshes(item: pytest.Item) -> bool:
    return item.get_closest_marker("needs_meshes") is not None or any(
        mark == _asset_helpers_needs_meshes.mark for mark in item.iter_markers("skipif")
    )


class MeshCheck:
    """Without the meshes: deselect the tests that need them, run the rest, fail the session with one line."""

    def __init__(self) -> None:
        self.missing: str | None = None
        self.dropped = 0

    @pytest.hookimpl(trylast=True)  # after `-m`: count only the tests this run would have run
    def pytest_collection_modifyitems(self, config: pytest.Config, items: list[pytest.Item]) -> None:
        needing = [item for item in items if _needs_meshes(item)]
        if not needing or (reason := _meshes_missing()) is None:
            return
        self.missing, self.dropped = reason, len(needing)
        items[:] = [item for item in items if not _needs_meshes(item)]
        config.hook.pytest_deselected(items=needing)

    def message(self) -> str:
        return f"{self.dropped} tests not run: {self.missing}; {HOW_TO_GET_MESHES}"

    def pytest_terminal_summary(self, terminalreporter) -> None:  # noqa: ANN001  (pytest's TerminalReporter)
        if self.missing:
            terminalreporter.write_line(f"ERROR: {self.message()}", red=True, bold=True)

    def pytest_sessionfinish(self, session: pytest.Session) -> None:
        if self.missing and session.exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
            session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(MeshCheck(), "dexbench-mesh-check")


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if an evaluation starts: these inputs must be refused before any work."""

    def refuse(*args, **kwargs):
        raise AssertionError("the evaluation started before the arguments were checked")

    monkeypatch.setattr("dexbench.eval.harness._run_units", refuse)
    monkeypatch.setattr("dexbench.eval.harness.evaluate_unit", refuse)
