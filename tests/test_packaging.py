"""The pip-installed package is whole: its dependencies, the data files the code opens, the built wheel and sdist.

Static checks read the source (what the core imports, which package files it opens with ``importlib.resources``);
the wheel checks read a built wheel's zip listing and metadata. ``.ci/run`` builds the sdist and wheel first and
passes them in ``DEXBENCH_SDIST`` / ``DEXBENCH_WHEEL``; without them the tests build both from a copy of the
sources with ``python -m build`` (the ``dev`` extra installs it).
"""

from __future__ import annotations

import ast
import email
import os
import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
#: The core: everything `pip install dexbench` (no extras) must run.
CORE_PACKAGES = ("dexbench", "dexbench_assets")
#: Every package in the wheel.
SHIPPED_PACKAGES = (*CORE_PACKAGES, "baselines")
#: Shipped, but only usable with the `train` extra: the core may import these only inside functions.
TRAIN_ONLY_MODULES = {"torch": "torch", "stable_baselines3": "stable-baselines3", "baselines": None}
#: Core modules that exist for SB3 users only (they import SB3 at module level); no other core module imports them
#: at module level, so `import dexbench` and everything else works without the extra.
TRAIN_ONLY_CORE_MODULES = ("dexbench.vector.sb3",)
#: Third-party modules of the other extras: module -> (extra, distribution); and the core modules (the backend
#: behind ``backend="warp"``) that import them at module level. Nothing else imports them.
EXTRA_MODULES = {"warp": ("warp", "warp-lang"), "mujoco_warp": ("warp", "mujoco-warp")}
EXTRA_CORE_MODULES = ("dexbench.backends.warp.backend", "dexbench.backends.warp.kernels")
#: importlib.resources / pkgutil functions that open a package file.
RESOURCE_CALLS = {"files", "read_text", "read_binary", "open_text", "open_binary", "path", "get_data"}


def _source_files(packages: tuple[str, ...] = CORE_PACKAGES) -> list[Path]:
    return sorted(p for pkg in packages for p in (REPO / pkg).rglob("*.py") if "__pycache__" not in p.parts)


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _requirement_names(reqs: list[str]) -> set[str]:
    return {canonicalize_name(Requirement(r).name) for r in reqs}


# --- what the core imports ----------------------------------------------------------------------------------------


class _Imports(ast.NodeVisitor):
    """Absolute, non-stdlib imports of one module: ``(top-level module, line, runs at import time?)``."""

    def __init__(self) -> None:
        self.found: list[tuple[str, int, bool]] = []
        self._lazy = 0  # > 0 inside a function body or an `if TYPE_CHECKING:` block

    def _nested(self, node: ast.AST) -> None:
        self._lazy += 1
        self.generic_visit(node)
        self._lazy -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _nested

    def visit_If(self, node: ast.If) -> None:
        if ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
            self._nested(node)
        else:
            self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        self._add([a.name for a in node.names], node.lineno)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level == 0 and node.module:
            self._add([node.module], node.lineno)

    def _add(self, names: list[str], line: int) -> None:
        for top in {n.split(".")[0] for n in names}:
            if top not in sys.stdlib_module_names and top not in CORE_PACKAGES:
                self.found.append((top, line, self._lazy == 0))


def _third_party_imports(tree: ast.Module) -> list[tuple[str, int, bool]]:
    visitor = _Imports()
    visitor.visit(tree)
    return visitor.found


def test_core_imports_are_base_dependencies():
    base = _requirement_names(PYPROJECT["project"]["dependencies"])
    train = _requirement_names(PYPROJECT["project"]["optional-dependencies"]["train"])
    dists = packages_distributions()
    problems = []
    for path in _source_files():
        where = path.relative_to(REPO)
        for module, line, eager in _third_party_imports(ast.parse(path.read_text(), str(path))):
            if module in EXTRA_MODULES:
                extra, dist = EXTRA_MODULES[module]
                extra_names = _requirement_names(PYPROJECT["project"]["optional-dependencies"][extra])
                if eager and _module_name(path) not in EXTRA_CORE_MODULES:
                    problems.append(f"{where}:{line}: `{module}` ({extra} extra) imported at module level")
                if canonicalize_name(dist) not in extra_names:
                    problems.append(f"{where}:{line}: `{module}` needs {dist} in the {extra} extra")
                continue
            if module in TRAIN_ONLY_MODULES:
                extra = TRAIN_ONLY_MODULES[module]
                if eager and _module_name(path) not in TRAIN_ONLY_CORE_MODULES:
                    problems.append(f"{where}:{line}: `{module}` (train extra) imported at module level")
                if extra and canonicalize_name(extra) not in train:
                    problems.append(f"{where}:{line}: `{module}` needs {extra} in the train extra")
                continue
            names = {canonicalize_name(d) for d in dists.get(module, [])}
            if not names:
                problems.append(f"{where}:{line}: `{module}` is not installed here: which distribution provides it?")
            elif not names & base:
                problems.append(f"{where}:{line}: `{module}` ({', '.join(sorted(names))}) is not a base dependency")
    assert not problems, "\n".join(problems)


def test_core_imports_without_the_train_extra():
    """Every core module imports with torch, SB3 and baselines unimportable (a `pip install dexbench` venv).

    The SB3-only modules fail with an ImportError naming the missing package, nothing worse.
    """
    skip = (*TRAIN_ONLY_CORE_MODULES, *EXTRA_CORE_MODULES)  # EXTRA_CORE_MODULES: the warp extra's (its own tier)
    modules = [m for m in map(_module_name, _source_files()) if m not in skip]
    assert set(TRAIN_ONLY_CORE_MODULES) <= set(map(_module_name, _source_files())), "update TRAIN_ONLY_CORE_MODULES"
    code = f"""
import importlib, importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {sorted(TRAIN_ONLY_MODULES)!r}:
            raise ModuleNotFoundError(f"blocked: {{name}}", name=name)
sys.meta_path.insert(0, Block())
for name in {modules!r}:
    importlib.import_module(name)
for name in {TRAIN_ONLY_CORE_MODULES!r}:
    try:
        importlib.import_module(name)
        sys.exit(f"{{name}} imported without the train extra: drop it from TRAIN_ONLY_CORE_MODULES")
    except ImportError as err:
        assert err.name.split(".")[0] in {sorted(TRAIN_ONLY_MODULES)!r}, err
print(len({modules!r}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == str(len(modules))


# --- what the core opens -------------------------------------------------------------------------------------------


def _string_constants(tree: ast.Module) -> dict[str, str]:
    consts = {}
    for node in tree.body:
        target = node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None
        target = node.target if isinstance(node, ast.AnnAssign) else target
        value = getattr(node, "value", None)
        if isinstance(target, ast.Name) and isinstance(value, ast.Constant) and isinstance(value.value, str):
            consts[target.id] = value.value
    return consts


def _literal(node: ast.AST, consts: dict[str, str], module: str, package: str) -> str | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name):
        return {"__name__": module, "__package__": package}.get(node.id, consts.get(node.id))
    return None


def _call_name(node: ast.AST) -> str | None:
    if isinstance(node, ast.Call):
        func = node.func
        return func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    return None


def _resource_path(call: ast.Call, parents: dict[int, ast.AST], lit) -> str | None:
    """The path under the package that ``files(pkg)`` is joined with (``.joinpath(...)`` and ``/`` chains)."""
    parts, node = [], call
    while True:
        parent = parents.get(id(node))
        if isinstance(parent, ast.Attribute) and parent.attr == "joinpath":
            join = parents.get(id(parent))
            args = [lit(a) for a in getattr(join, "args", [])]
            if not args or None in args:
                return None
            parts += args
            node = join
        elif isinstance(parent, ast.BinOp) and isinstance(parent.op, ast.Div) and parent.left is node:
            part = lit(parent.right)
            if part is None:
                return None
            parts.append(part)
            node = parent
        else:
            return "/".join(parts) or None


def _opened_in(path: Path) -> tuple[set[tuple[str, str]], list[str]]:
    """``({(package, resource)}, [unresolvable call sites])`` of one module."""
    tree = ast.parse(path.read_text(), str(path))
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    consts = _string_constants(tree)

    def lit(node: ast.AST) -> str | None:
        return _literal(node, consts, module, package)

    parents = {id(child): node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    opened, unknown = set(), []
    for node in ast.walk(tree):
        name = _call_name(node)
        if name not in RESOURCE_CALLS or not node.args or not _is_resource_api(node):
            continue
        pkg = lit(node.args[0])
        rel = _resource_path(node, parents, lit) if name == "files" else (lit(node.args[1]) if node.args[1:] else None)
        if pkg is None or rel is None:
            unknown.append(f"{path.relative_to(REPO)}:{node.lineno}")
        else:
            opened.add((pkg, rel))
    return opened, unknown


def _is_resource_api(call: ast.Call) -> bool:
    func = call.func
    if isinstance(func, ast.Attribute):
        owner = ast.unparse(func.value)
        return owner in ("resources", "importlib.resources", "pkgutil") or owner.endswith(".resources")
    return func.id == "files"  # `from importlib.resources import files`


def opened_resources() -> set[tuple[str, str]]:
    """Every ``(package, resource)`` the shipped packages open with ``importlib.resources`` or ``pkgutil``."""
    opened, unknown = set(), []
    for path in _source_files(SHIPPED_PACKAGES):
        found, where = _opened_in(path)
        opened |= found
        unknown += where
    assert not unknown, f"cannot tell which package file is opened at {', '.join(unknown)}: use string literals"
    return opened


def _wheel_path(package: str, resource: str) -> str:
    return "/".join([*package.split("."), resource])


def test_resources_the_code_opens_exist():
    opened = opened_resources()
    # The two the core has always opened: a scanner that finds nothing must not pass.
    assert {("dexbench.eval", "result_schema.json"), ("dexbench_assets", "data/manifest.json")} <= opened
    missing = [_wheel_path(*r) for r in sorted(opened) if not (REPO / _wheel_path(*r)).is_file()]
    assert not missing, f"opened but not in the source tree: {missing}"


# --- project metadata ------------------------------------------------------------------------------------------------


def test_pyproject_metadata():
    project = PYPROJECT["project"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "dexbench._version.__version__"}
    assert project["dynamic"] == ["version"] and "version" not in project
    assert project["license"] == "MIT" and (REPO / "LICENSE").read_text().startswith("MIT License")
    assert any(c.startswith("Programming Language :: Python :: 3") for c in project["classifiers"])
    assert all(u.startswith("https://") and "github.com/dexbench/" not in u for u in project["urls"].values())
    entry_points = project["entry-points"]
    assert entry_points["dexbench.commands"]["train"] == "baselines.cli:register"
    assert entry_points["dexbench.policy_loaders"]["dexddpg"] == "baselines.policy_loader:load"
    assert project["scripts"] == {"dexbench": "dexbench.cli:main"}
    assert "torch" not in _requirement_names(project["dependencies"])


# --- the built distributions ------------------------------------------------------------------------------------------

BUILD_INPUTS = ("pyproject.toml", "README.md", "LICENSE", "MANIFEST.in", *SHIPPED_PACKAGES)


@pytest.fixture(scope="module")
def dists(tmp_path_factory) -> dict[str, Path]:
    """``{"wheel": ..., "sdist": ...}``: from .ci/run's build, else built here from a copy of the sources."""
    given = {k: os.environ.get(f"DEXBENCH_{k.upper()}") for k in ("wheel", "sdist")}
    if all(given.values()):
        return {k: Path(v) for k, v in given.items()}
    pytest.importorskip("build", reason="`python -m build` (the dev extra) builds the wheel")
    src, out = tmp_path_factory.mktemp("src"), tmp_path_factory.mktemp("dist")
    junk = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in BUILD_INPUTS:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=junk)
        elif (REPO / name).is_file():
            shutil.copy2(REPO / name, src / name)
    run = subprocess.run(
        [sys.executable, "-m", "build", "--outdir", str(out), str(src)], capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    return {"wheel": next(out.glob("*.whl")), "sdist": next(out.glob("*.tar.gz"))}


def _version() -> str:
    return re.search(r'__version__ = "([^"]+)"', (REPO / "dexbench/_version.py").read_text()).group(1)


def test_wheel_holds_every_opened_resource(dists):
    names = set(zipfile.ZipFile(dists["wheel"]).namelist())
    missing = [_wheel_path(*r) for r in sorted(opened_resources()) if _wheel_path(*r) not in names]
    assert not missing, f"{dists['wheel'].name} lacks {missing}: add them to [tool.setuptools.package-data]"


def _shipped_sources() -> list[str]:
    """Source files the wheel must hold: every module of the three packages and every JSON file of the core."""
    files = []
    for pkg in SHIPPED_PACKAGES:
        for path in (REPO / pkg).rglob("*"):
            wanted = path.suffix == ".py" or (path.suffix == ".json" and pkg != "baselines")
            if wanted and "__pycache__" not in path.parts:
                files.append(path.relative_to(REPO).as_posix())
    return files


def test_wheel_holds_every_module_and_json(dists):
    names = set(zipfile.ZipFile(dists["wheel"]).namelist())
    source = _shipped_sources()
    assert len(source) > 30
    missing = sorted(set(source) - names)
    assert not missing, f"{dists['wheel'].name} lacks {missing}"
    tops = {n.split("/")[0] for n in names}
    assert tops == {*SHIPPED_PACKAGES, f"dexbench-{_version()}.dist-info"}, tops


def test_wheel_metadata(dists):
    wheel = zipfile.ZipFile(dists["wheel"])
    info = f"dexbench-{_version()}.dist-info"
    meta = email.message_from_string(wheel.read(f"{info}/METADATA").decode())
    assert meta["Version"] == _version() and meta["License-Expression"] == "MIT"
    requires = [Requirement(r) for r in meta.get_all("Requires-Dist")]
    unconditional = {canonicalize_name(r.name) for r in requires if r.marker is None}
    assert unconditional == _requirement_names(PYPROJECT["project"]["dependencies"])
    assert "jsonschema" in unconditional and "torch" not in unconditional
    assert {"train", "dev", "docs"} <= set(meta.get_all("Provides-Extra"))
    assert meta.get_all("Project-URL") and meta.get_all("Classifier")
    entry_points = wheel.read(f"{info}/entry_points.txt").decode()
    expected = [
        "[console_scripts]",
        "dexbench = dexbench.cli:main",
        "[dexbench.commands]",
        "train = baselines.cli:register",
        "[dexbench.policy_loaders]",
        "dexddpg = baselines.policy_loader:load",
    ]
    missing = [line for line in expected if line not in entry_points.splitlines()]
    assert not missing, f"entry_points.txt lacks {missing}:\n{entry_points}"
    assert f"{info}/licenses/LICENSE" in wheel.namelist()


def test_sdist_contents(dists):
    root = f"dexbench-{_version()}"
    names = set(tarfile.open(dists["sdist"]).getnames())
    for required in (
        "pyproject.toml",
        "README.md",
        "LICENSE",
        "dexbench/_version.py",
        "dexbench_assets/README.md",
        *(_wheel_path(*r) for r in opened_resources()),
    ):
        assert f"{root}/{required}" in names, required
    assert not [n for n in names if n.startswith(f"{root}/tests/")], "a partial test suite in the sdist (MANIFEST.in)"
    junk = [n for n in names if re.search(r"(^|/)(\.ci-venv|\.venv|__pycache__|runs|results)(/|$)|\.(stl|obj|pyc)$", n)]
    assert not junk, junk
