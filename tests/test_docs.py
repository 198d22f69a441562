"""The docs site: a strict Sphinx build (warnings are errors), served locally and checked in headless Chromium.

The ``docs`` tier: ``pytest -m docs``. It needs the ``docs`` extra (Sphinx, playwright) and Chromium
(``/usr/bin/chromium`` or ``$DEXBENCH_DOCS_CHROMIUM``); a missing one fails the tier, naming what to install.
"""

from __future__ import annotations

import functools
import http.server
import importlib
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.needs_meshes, pytest.mark.docs]

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path(os.environ.get("DEXBENCH_DOCS_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
PAGES = {
    "index": "index.html",
    "quickstart": "quickstart.html",
    "gallery": "gallery/index.html",
    "object_mug": "objects/mug.html",
    "object_flute": "objects/flute.html",
    "baselines": "baselines.html",
    "leaderboard": "leaderboard.html",
    "environment": "environment.html",
    "evaluation": "evaluation.html",
}
#: Pages whose tables other generators write and that do not fit the page column yet (the test reports them
#: as expected failures until their generator fixes them).
TABLES_NOT_FITTING_YET: dict[str, str] = {}


def _subcommands() -> list[str]:
    """``dexbench``, ``dexbench assets``, ``dexbench assets prepare``, ... from the CLI's parser."""
    import argparse

    from dexbench.cli import build_parser

    out = []

    def walk(parser: argparse.ArgumentParser, path: str) -> None:
        out.append(path)
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{path} {name}")

    walk(build_parser(), "dexbench")
    return out


def _require(module: str):
    """``module`` imported, or the test fails with one line saying how to install it (the ``docs`` extra)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        pytest.fail(f'the docs tier needs {module.split(".")[0]}: pip install -e ".[docs]"', pytrace=False)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build the docs strictly (quick gallery) into a temporary folder; returns the HTML folder.

    ``DEXBENCH_DOCS_SITE=DIR`` checks an HTML folder built beforehand instead (the browser checks only).
    """
    if os.environ.get("DEXBENCH_DOCS_SITE"):
        return Path(os.environ["DEXBENCH_DOCS_SITE"])
    for module in ("sphinx", "myst_parser", "furo"):
        _require(module)
    out = tmp_path_factory.mktemp("docs")
    html = out / "html"
    env = dict(os.environ, DEXBENCH_DOCS_GALLERY="quick")
    env.pop("DEXBENCH_DOCS_SKIP_GENERATE", None)
    cmd = [
        sys.executable,
        "-m",
        "sphinx",
        "-W",
        "--keep-going",
        "-q",
        "-b",
        "html",
        "-d",
        str(out / "doctrees"),
        "docs",
        str(html),
    ]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 0, f"sphinx build failed ({elapsed:.0f} s):\n{proc.stdout[-4000:]}\n{proc.stderr[-8000:]}"
    print(f"docs build: {elapsed:.1f} s")
    return html


def test_build_outputs(site: Path) -> None:
    """Every page exists; generated tables carry the data they are generated from."""
    import dexbench
    from dexbench.hands import shadow as hand

    for page in [*PAGES.values(), "cli.html", "api.html", "assets.html", "credits.html", "point_cloud.html"]:
        assert (site / page).is_file(), page
    env_page = (site / "environment.html").read_text()
    for joint in hand.JOINTS:
        assert joint in env_page
    for actuator in hand.ACTUATORS:
        assert actuator in env_page
    assert "Gaussian noise" in env_page  # RotateConfig's field descriptions made it into the table
    cli_page = (site / "cli.html").read_text()
    for path in _subcommands():
        assert f"usage: {path}" in cli_page, path
    api_page = (site / "api.html").read_text()
    for name in (
        "dexbench.DexRotateEnv",
        "dexbench.tasks.rotate.RotateConfig",
        "dexbench.eval.evaluate",
        "dexbench.wrappers.PointCloudObservation",
        "dexbench_assets.prepare",
    ):
        assert f'id="{name}"' in api_page, name
    sys.path.insert(0, str(REPO / "docs" / "_scripts"))
    from docgen_gallery import LANDING_OBJECT, gallery_objects, gallery_settings, rollout_objects

    settings = gallery_settings("quick")
    gallery = (site / "gallery" / "index.html").read_text()
    for split, names in gallery_objects(settings).items():
        assert f"All {len(dexbench.SPLITS[split])} {split} objects" in gallery
        for name in names:
            assert f"{name}.png" in gallery and f"objects/{name}.html" in gallery, (split, name)
            assert (site / "objects" / f"{name}.html").is_file(), name
    assert sum(len(v) for v in gallery_objects(settings).values()) == len(dexbench.ALL_OBJECTS)
    for name in rollout_objects(settings):
        assert f"{name}-random.webp" in (site / "objects" / f"{name}.html").read_text(), name
    assert f"{LANDING_OBJECT}-random.webp" in (site / "index.html").read_text()


def test_no_flag_is_dash_mangled(site: Path) -> None:
    """A command pasted from the site runs: no en or em dash where a flag's ``--`` was (Sphinx's smart quotes)."""
    import re

    mangled = re.compile(r"(?<![\w\u2013\u2014-])[\u2013\u2014][a-z][a-z-]+")
    bad = {
        str(page.relative_to(site)): found[:3]
        for page in site.rglob("*.html")
        if (found := mangled.findall(page.read_text(encoding="utf-8")))
    }
    assert not bad, f"dash-mangled flags: {bad}"


@pytest.fixture(scope="module")
def server(site: Path):
    """Serve the built site on 127.0.0.1 (an ephemeral port) from a thread."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, format: str, *args: object) -> None:  # noqa: A002
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(site)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory):
    """Headless Chromium through playwright (fails when either is missing)."""
    sync_api = _require("playwright.sync_api")
    if not CHROMIUM.is_file() or shutil.which(str(CHROMIUM)) is None:
        pytest.fail(f"no Chromium at {CHROMIUM}: apt-get install chromium, or set DEXBENCH_DOCS_CHROMIUM", False)
    with sync_api.sync_playwright() as pw:
        profile = tmp_path_factory.mktemp("chromium-profile")
        context = pw.chromium.launch_persistent_context(
            str(profile),
            executable_path=str(CHROMIUM),
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 1280, "height": 900},
        )
        try:
            yield context
        finally:
            context.close()


def _open(browser, url: str):
    page = browser.new_page()
    origin = url.split("/", 3)[:3]
    page.dexbench_offsite = []  # requests that leave the local server: the docs must read offline
    page.on("request", lambda r: None if r.url.split("/", 3)[:3] == origin else page.dexbench_offsite.append(r.url))
    response = page.goto(url, wait_until="load")
    assert response is not None and response.status == 200, f"{url}: HTTP {response and response.status}"
    return page


def _broken_images(page) -> list[str]:
    return page.evaluate(
        "() => Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)"
    )


@pytest.mark.parametrize("key", list(PAGES))
def test_page_loads_with_images(server: str, browser, key: str) -> None:
    """The page answers 200, has its title, and none of its images is broken."""
    page = _open(browser, f"{server}/{PAGES[key]}")
    try:
        assert "dexbench" in page.title(), page.title()
        assert page.locator("h1").count() >= 1
        assert _broken_images(page) == []
        assert page.dexbench_offsite == [], f"page loads remote resources: {page.dexbench_offsite}"
        if key == "gallery":
            n = page.evaluate("() => document.querySelectorAll('.object-grid img').length")
            assert n == 114, f"gallery shows {n} renders, not 114"
        _keep_screenshot(page, key)
    finally:
        page.close()


def _keep_screenshot(page, key: str) -> None:
    """A full-page screenshot into ``$DEXBENCH_DOCS_SCREENSHOT_DIR`` when it is set (to look at the pages)."""
    keep = os.environ.get("DEXBENCH_DOCS_SCREENSHOT_DIR")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(keep) / f"{key}.png"), full_page=True)


#: Tables wider than the article column (their content hidden behind a scroll bar or cut off), with widths.
_WIDE_TABLES = """() => {
  const article = document.querySelector('article');
  return Array.from(article.querySelectorAll('table')).map((t, i) => {
    const head = Array.from(t.querySelectorAll('th')).map(h => h.innerText.trim()).join(' | ').slice(0, 80);
    return {index: i, head, width: t.scrollWidth, column: article.clientWidth};
  }).filter(t => t.width > t.column + 2);
}"""


@pytest.mark.parametrize("key", list(PAGES))
def test_tables_fit(server: str, browser, key: str) -> None:
    """Every table of the page fits the article column at 1280 px: no column is cut off or scrolled away."""
    if key in TABLES_NOT_FITTING_YET:
        pytest.xfail(TABLES_NOT_FITTING_YET[key])
    page = _open(browser, f"{server}/{PAGES[key]}")
    try:
        wide = page.evaluate(_WIDE_TABLES)
    finally:
        page.close()
    assert wide == [], f"{PAGES[key]}: tables wider than the page column: {wide}"


@pytest.mark.parametrize("key", ["index", "object_mug"])
def test_rollout_animates(site: Path, server: str, browser, key: str) -> None:
    """The page's rollout is an animated WebP that the browser decodes (more than one frame in the file)."""
    from PIL import Image

    page = _open(browser, f"{server}/{PAGES[key]}")
    try:
        src, width = page.evaluate(
            "() => { const i = Array.from(document.images).find(i => i.src.endsWith('.webp'));"
            " return i ? [i.src, i.naturalWidth] : [null, 0]; }"
        )
    finally:
        page.close()
    assert src and width > 0, f"{PAGES[key]}: no decoded rollout ({src})"
    with Image.open(site / src.split("/", 3)[3]) as img:
        assert getattr(img, "n_frames", 1) > 50, "the rollout is not animated"


def test_leaderboard_rows(server: str, browser) -> None:
    """Per task and track: one row per ranked method in the ranked table, then the probability-of-improvement
    matrix (two or more ranked methods on the held-out split), then one row per other entry (custom subsets,
    superseded) in a last table; then one sub-table per other hand with entries."""
    from dexbench.eval.leaderboard import is_ranked, table_key
    from dexbench.eval.tables import build_sections
    from dexbench.eval.validation import load_result, result_env
    from dexbench.hands import DEFAULT_HAND

    entries = [load_result(p) for p in (REPO / "leaderboard" / "entries").glob("*.json")]
    sections = build_sections(REPO / "leaderboard" / "entries")
    page = _open(browser, f"{server}/leaderboard.html")
    try:
        containers = page.locator(".leaderboard-table")
        assert containers.count() == len(sections)
        for n, (key, _, _) in enumerate(sections):
            docs = [e for e in entries if table_key(e) == key]
            others = {result_env(e).hand for e in docs} - {DEFAULT_HAND}  # each: its own sub-table, unranked
            docs = [e for e in docs if result_env(e).hand == DEFAULT_HAND]
            ranked = sorted({e["method"]["name"] for e in docs if is_ranked(e)})  # one row per method
            tested = {e["method"]["name"] for e in docs if is_ranked(e) and e["task"]["split"] == "test"}
            unranked = [e["method"]["name"] for e in docs if not is_ranked(e)]
            tables = containers.nth(n).locator("table")
            count = bool(ranked) + (len(tested) >= 2) + bool(unranked)
            assert tables.count() == count + len(others), key
            for index, methods, column in ((0, ranked, 1), (count - 1, unranked, 1)):  # after the rank or number
                if not methods:
                    continue
                rows = tables.nth(index).locator("tbody tr")
                shown = [rows.nth(i).locator("td").nth(column).inner_text().strip() for i in range(rows.count())]
                assert sorted(shown) == sorted(methods), key
        if not entries:
            assert "no entries" in page.inner_text("article")
        else:
            assert _broken_images(page) == [] and page.locator("img[src*='success_per_object']").count() >= 1
    finally:
        page.close()


#: Tallest leaderboard table row at 1280 px, in lines of its text (a method name may wrap once).
MAX_ROW_LINES = 2.6


def test_leaderboard_rows_stay_short(server: str, browser) -> None:
    """At 1280 px no leaderboard table row is taller than two lines: numbers never break, files are in lists.

    ``DEXBENCH_DOCS_SHOTS=<folder>`` saves the page's screenshot there, and the tallest row of each table.
    """
    page = _open(browser, f"{server}/leaderboard.html")
    try:
        rows = page.evaluate("""() => Array.from(document.querySelectorAll('.leaderboard-table table')).map(t => {
            const td = t.querySelector('tbody td');
            const line = parseFloat(getComputedStyle(td).lineHeight) || 1.5 * parseFloat(getComputedStyle(td).fontSize);
            const heights = Array.from(t.querySelectorAll('tbody tr')).map(r => r.getBoundingClientRect().height);
            return {line, tallest: Math.max(...heights), rows: heights.length,
                    head: t.querySelector('thead').innerText.slice(0, 40)};
        })""")
        shots = os.environ.get("DEXBENCH_DOCS_SHOTS")
        if shots:
            Path(shots).mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(Path(shots) / "leaderboard-1280.png"), full_page=True)
            (Path(shots) / "leaderboard-rows.json").write_text(json.dumps(rows, indent=1))
    finally:
        page.close()
    tall = [r for r in rows if r["tallest"] > MAX_ROW_LINES * r["line"]]
    assert rows and not tall, f"leaderboard rows taller than {MAX_ROW_LINES} lines at 1280 px: {tall}"


def test_gallery_screenshot(server: str, browser, tmp_path: Path) -> None:
    """A full-page screenshot of the gallery is a real PNG with more than a blank page's content."""
    from PIL import Image

    page = _open(browser, f"{server}/gallery/index.html")
    try:
        shot = tmp_path / "gallery.png"
        page.screenshot(path=str(shot), full_page=True)
    finally:
        page.close()
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    with Image.open(shot) as img:
        assert img.width >= 1000 and img.height >= 600
        colours = img.convert("RGB").resize((200, 200)).getcolors(maxcolors=200 * 200)
        assert colours is not None and len(colours) > 100, "screenshot looks blank"
    keep = os.environ.get("DEXBENCH_DOCS_SCREENSHOT_DIR")
    if keep:
        shutil.copy(shot, Path(keep) / "gallery.png")
