"""The original benchmark's object mass properties, compiled from its own XMLs by an engine of its generation.

Usage::

    GEOMETRY_DEX_REPO=<geometry-dex clone or git dir> python -m benchmarks.fidelity.original_engine \\
        --out benchmarks/fidelity/results/original_engine.json

What it does:

1. Makes (once) a ``mujoco==2.3.7`` venv with ``make_original_venv.sh`` (``--python`` takes an existing
   interpreter instead). 2.3.7 is the last release of the 2.x line; up to 3.0.0 a mesh geom took its mass from the
   volume of its equivalent-inertia box (``dexbench_assets.original_mass``), and 3.0.1 dropped that rule. The
   original ran MuJoCo 1.50 (mujoco-py), whose source is not public; the 2.x engine is its nearest open record.
2. Lays out, in a temporary folder, geometry-dex's ``dex_envs/assets/`` at commit ``ORIGINAL_COMMIT``: every
   ``hand/*.xml`` (the 114 ``manipulate_<name>.xml``, ``robot.xml``, ``shared*.xml``), the hand's STLs, the textures,
   and the object STL each ``manipulate_<name>.xml`` references. The XMLs are written byte for byte as committed.
3. Compiles each ``manipulate_<name>.xml`` unchanged with mujoco 2.3.7 (in that venv) and records, per object, the
   ``object`` body's mass, centre of mass in the body frame (``body_ipos``: the body origin is the mesh file's
   origin), principal inertia (``body_inertia``) and its axes (``body_iquat``), the object geom's compiled pose, the
   mesh ``scale`` and geom ``euler`` as the XML declares them, and the spawn penetration: the deepest hand-object
   contact after ``mj_forward`` with the hand at its initial pose and the object body at its XML position turned by
   ``--yaws`` evenly spaced yaws (gym 0.17.3 ``ManipulateEnv._reset_sim``, before its position noise).
4. Writes the table through ``benchmarks.envelope.write_result``.

Where the files come from: the XMLs, hand meshes and textures from the geometry-dex repository
(``--original`` or ``$GEOMETRY_DEX_REPO``: a clone, its git directory, or a plain copy of the repository's files;
with neither, it is cloned into ``~/.cache/dexbench/geometry-dex``, which needs the network). The object STLs come
from the mesh folder (``--meshes``, default ``$DEXBENCH_ASSET_SOURCE``: the geometry-dex mesh mirror, laid out as
``dex_envs/assets/stls/hand/``) when it has them, else from the repository. Without a mesh mirror, pass
``--meshes none``: a full clone of geometry-dex holds every object STL. Each object's mesh is checked against the
git blob SHA-1 the repository's tree records; one that differs (the mirror's two stand-ins, banana and
stanford_bunny) is recorded as ``mesh_matches_upstream: false``.

The same file is the worker that runs inside the 2.3.7 venv (``--worker``): that path imports nothing but the
standard library, numpy and mujoco.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

ORIGINAL_REPOSITORY = "huangwl18/geometry-dex"
ORIGINAL_URL = f"https://github.com/{ORIGINAL_REPOSITORY}"
ORIGINAL_COMMIT = "0c629316258ef560b360c6103d83d5cb828e3ccd"
ENGINE_VERSION = "2.3.7"
ASSETS = "dex_envs/assets"
HAND_XML = f"{ASSETS}/hand"
MESH_ROOT = f"{ASSETS}/stls/hand"
OBJECT_FOLDERS = ("ycb_objects", "contactdb_objects")
DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "original_engine.json"
VENV_SCRIPT = Path(__file__).resolve().parent / "make_original_venv.sh"
XML_PATTERN = re.compile(r"manipulate_(.+)\.xml$")


# ---------------------------------------------------------------------------------------------------------------
# The original repository: a git repository (read at ORIGINAL_COMMIT) or a plain folder of its files.


def git_blob_sha1(data: bytes) -> str:
    """Git's blob id of ``data`` (sha1 of ``b"blob <size>\\0" + data``)."""
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


class OriginalRepo:
    """Files of geometry-dex at ``ORIGINAL_COMMIT`` (``files``: path -> blob id, or None in a plain folder)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.git_dir = self._git_dir(path)
        if self.git_dir is not None:
            out = self._git("ls-tree", "-r", ORIGINAL_COMMIT, "--", ASSETS)
            self.files: dict[str, str | None] = {}
            for line in out.decode().splitlines():
                meta, name = line.split("\t", 1)
                self.files[name] = meta.split()[2]
            self.commit = ORIGINAL_COMMIT
        else:
            if not (path / HAND_XML).is_dir():
                raise SystemExit(f"{path} is neither a git repository nor a copy of {ORIGINAL_REPOSITORY}")
            self.files = {p.relative_to(path).as_posix(): None for p in (path / ASSETS).rglob("*") if p.is_file()}
            self.commit = "unknown (a plain folder: taken to be the files at the pinned commit)"

    @staticmethod
    def _git_dir(path: Path) -> str | None:
        out = subprocess.run(["git", "-C", str(path), "rev-parse", "--absolute-git-dir"], capture_output=True)
        return out.stdout.decode().strip() if out.returncode == 0 else None

    def _git(self, *args: str) -> bytes:
        out = subprocess.run(["git", "--git-dir", str(self.git_dir), *args], capture_output=True)
        if out.returncode != 0:
            raise SystemExit(
                f"git {' '.join(args)} failed in {self.path}: {out.stderr.decode().strip()}"
                f" (is commit {ORIGINAL_COMMIT} there? git fetch it)"
            )
        return out.stdout

    def read(self, name: str) -> bytes | None:
        """The file's bytes, or None when this copy lacks them (a git blob missing from a partial mirror)."""
        if self.git_dir is None:
            file = self.path / name
            return file.read_bytes() if file.is_file() else None
        out = subprocess.run(
            ["git", "--git-dir", self.git_dir, "cat-file", "blob", self.files[name] or ""], capture_output=True
        )
        return out.stdout if out.returncode == 0 else None


def locate_repo(given: str | None) -> Path:
    """The geometry-dex copy to read: ``given``, else ``$GEOMETRY_DEX_REPO``, else a clone in the user cache."""
    value = given or os.environ.get("GEOMETRY_DEX_REPO", "").strip()
    if value:
        return Path(value).expanduser()
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "dexbench" / "geometry-dex"
    if not cache.exists():
        print(f"cloning {ORIGINAL_URL} into {cache}", file=sys.stderr)
        done = subprocess.run(["git", "clone", "--quiet", ORIGINAL_URL, str(cache)])
        if done.returncode != 0:
            raise SystemExit(f"could not clone {ORIGINAL_URL}; clone it yourself and pass --original PATH")
    return cache


def materialise(repo: OriginalRepo, meshes: Path | None, root: Path, names: list[str] | None) -> dict[str, dict]:
    """Write the original's asset tree under ``root``; returns, per object, its XML and mesh provenance."""
    objects: dict[str, dict] = {}
    for name in sorted(repo.files):
        if name.startswith(f"{MESH_ROOT}/") and name.split("/")[len(MESH_ROOT.split("/"))] in OBJECT_FOLDERS:
            continue  # object meshes: only those the XMLs reference, below
        if name.startswith(f"{HAND_XML}/"):
            match = XML_PATTERN.search(name)
            if match and names is not None and match.group(1) not in names:
                continue
        elif not name.startswith((f"{MESH_ROOT}/", f"{ASSETS}/textures/")):
            continue
        data = repo.read(name)
        if data is None:
            raise SystemExit(f"{repo.path} lacks {name}")
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data)
        match = XML_PATTERN.search(name)
        if match and name.startswith(f"{HAND_XML}/"):
            objects[match.group(1)] = {"xml": name}
    missing = sorted(set(names or ()) - set(objects))
    if missing:
        raise SystemExit(f"no manipulate_<name>.xml for {missing}")
    for name, info in objects.items():
        xml = ET.parse(root / info["xml"])
        mesh = xml.find(".//asset/mesh[@name='mesh:object']")
        rel = f"{MESH_ROOT}/{mesh.get('file')}"
        data, source = None, "repository"
        if meshes is not None and (meshes / mesh.get("file")).is_file():
            data, source = (meshes / mesh.get("file")).read_bytes(), "mesh folder"
        if data is None:
            data = repo.read(rel)
        if data is None:
            raise SystemExit(f"{name}: {mesh.get('file')} is in neither the mesh folder nor {repo.path}")
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(data)
        upstream = repo.files.get(rel)
        info.update(
            mesh_file=mesh.get("file"),
            mesh_from=source,
            mesh_git_blob_sha1=git_blob_sha1(data),
            mesh_matches_upstream=None if upstream is None else git_blob_sha1(data) == upstream,
        )
    return objects


def engine_python(given: str | None) -> str:
    """The mujoco 2.3.7 interpreter: ``given``, else the one ``make_original_venv.sh`` makes (once)."""
    if given:
        return given
    out = subprocess.run(["bash", str(VENV_SCRIPT)], stdout=subprocess.PIPE, text=True)
    if out.returncode != 0:
        raise SystemExit("make_original_venv.sh failed; pass --python with a mujoco 2.3.7 interpreter")
    return out.stdout.strip().splitlines()[-1]


# ---------------------------------------------------------------------------------------------------------------
# The worker: runs in the mujoco 2.3.7 venv.


def _floats(text: str | None, default: list[float]) -> list[float]:
    return [float(x) for x in text.split()] if text else list(default)


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _deepest(model: Any, data: Any, geoms: set[int]) -> float:
    deepest = 0.0
    for i in range(data.ncon):
        c = data.contact[i]
        if int(c.geom1) in geoms or int(c.geom2) in geoms:
            deepest = max(deepest, -float(c.dist))
    return deepest


def compile_object(xml_path: Path, yaws: int) -> dict[str, Any]:
    """Compile one original XML unchanged; the object body's mass properties and spawn penetration."""
    import mujoco
    import numpy as np

    declared = ET.parse(xml_path)
    mesh = declared.find(".//asset/mesh[@name='mesh:object']")
    geom = declared.find(".//body[@name='object']/geom[@name='object']")
    start = time.perf_counter()
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    seconds = time.perf_counter() - start
    body, gid = model.body("object").id, model.geom("object").id
    mid = int(model.geom_dataid[gid])
    row: dict[str, Any] = {
        "mesh_file": mesh.get("file"),
        "mesh_scale": _floats(mesh.get("scale"), [1.0, 1.0, 1.0]),
        "geom_euler": _floats(geom.get("euler"), [0.0, 0.0, 0.0]),
        "density": float(geom.get("density")),
        "mass": float(model.body_mass[body]),
        "center_of_mass": model.body_ipos[body].tolist(),
        "principal_inertia": model.body_inertia[body].tolist(),
        "inertia_quat": model.body_iquat[body].tolist(),
        "geom_pos": model.geom_pos[gid].tolist(),
        "geom_quat": model.geom_quat[gid].tolist(),
        "mesh_vertices": int(model.mesh_vertnum[mid]),
        "mesh_faces": int(model.mesh_facenum[mid]),
        "compile_seconds": seconds,
    }
    if yaws > 0:
        data = mujoco.MjData(model)
        adr = int(model.jnt_qposadr[model.joint("object:joint").id])
        geoms = set(np.flatnonzero(model.geom_bodyid == body).tolist())
        depth = []
        for k in range(yaws):
            mujoco.mj_resetData(model, data)
            data.qpos[adr : adr + 7] = list(model.body_pos[body]) + _yaw_quat(-math.pi + 2 * math.pi * k / yaws)
            mujoco.mj_forward(model, data)
            depth.append(_deepest(model, data, geoms))
        row["spawn_penetration_max"] = max(depth)
        row["spawn_penetration_share_over_1mm"] = sum(d > 0.001 for d in depth) / yaws
    return row


#: gym 0.17.3 ``ManipulateEnv._reset_sim`` (``manipulate.py`` 156-203): position noise per axis, zero-action
#: steps after placing the object, substeps per step, and the height of the object origin below which it redoes
#: the reset (``is_on_palm``).
SETTLE_NOISE, SETTLE_STEPS, SETTLE_SUBSTEPS, ON_PALM_Z = 0.005, 10, 20, 0.04
#: dexbench's drop rule (centre of mass below this height), applied to the original's state for comparison.
DROP_HEIGHT = 0.1


def settle_object(xml_path: Path, resets: int, seed: int) -> list[list[float]]:
    """The original's reset on its own XML: per reset (linear speed m/s, angular speed rad/s, dropped, redone).

    Hand at the model's initial pose; the object body at its XML position plus N(0, 5 mm) per axis, turned by a
    uniform yaw about that origin; the zero action (each actuator's mid-range) for 10 steps of 20 substeps; read
    the free joint's velocity, whether the centre of mass is below dexbench's drop height, and whether the
    original would redo the reset (object origin at or below z = 0.04).
    """
    import mujoco
    import numpy as np

    model = mujoco.MjModel.from_xml_path(str(xml_path))
    data = mujoco.MjData(model)
    joint = model.joint("object:joint")
    q0, v0 = int(joint.qposadr[0]), int(joint.dofadr[0])
    body = model.body("object").id
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(resets):
        mujoco.mj_resetData(model, data)
        pos = np.asarray(model.body_pos[body]) + rng.normal(0.0, SETTLE_NOISE, 3)
        data.qpos[q0 : q0 + 7] = list(pos) + _yaw_quat(float(rng.uniform(-math.pi, math.pi)))
        data.ctrl[:] = (hi + lo) / 2.0
        for _ in range(SETTLE_STEPS * SETTLE_SUBSTEPS):
            mujoco.mj_step(model, data)
        vel = data.qvel[v0 : v0 + 6]
        out.append(
            [
                float(np.linalg.norm(vel[:3])),
                float(np.linalg.norm(vel[3:])),
                float(data.xipos[body, 2] < DROP_HEIGHT),
                float(data.xpos[body, 2] <= ON_PALM_Z),
            ]
        )
    return out


def worker(root: Path, names: list[str], yaws: int, out: Path, settle_resets: int = 0, seed: int = 0) -> None:
    """Compile every ``manipulate_<name>.xml`` under ``root``; write the rows (JSON) to ``out``.

    ``settle_resets``: also run that many of the original's resets per object (``settle``).
    """
    import mujoco

    rows = {}
    for name in names:
        xml = root / HAND_XML / f"manipulate_{name}.xml"
        rows[name] = compile_object(xml, yaws)
        if settle_resets:
            rows[name]["settle"] = settle_object(xml, settle_resets, seed)
    out.write_text(json.dumps({"mujoco": mujoco.__version__, "objects": rows}))


# ---------------------------------------------------------------------------------------------------------------
# The driver.


def summary(objects: dict[str, dict]) -> list[str]:
    """Lines printed after a run."""
    mass = {n: r["mass"] for n, r in objects.items()}
    lines = [f"objects: {len(objects)}; mass {min(mass.values()):.4f}-{max(mass.values()):.4f} kg"]
    if all("spawn_penetration_max" in r for r in objects.values()):
        depth = {n: r["spawn_penetration_max"] for n, r in objects.items()}
        worst = max(depth, key=depth.get)
        lines.append(
            f"spawn penetration > 1 mm at some yaw: {sum(d > 0.001 for d in depth.values())};"
            f" max {depth[worst] * 1e3:.1f} mm ({worst})"
        )
    stand_ins = sorted(n for n, r in objects.items() if r["mesh_matches_upstream"] is False)
    lines.append(f"meshes not matching upstream (stand-ins): {stand_ins or 'none'}")
    return lines


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--original", help="geometry-dex clone, git dir or plain copy (default $GEOMETRY_DEX_REPO)")
    parser.add_argument(
        "--meshes",
        help="object mesh folder laid out as dex_envs/assets/stls/hand"
        " (default $DEXBENCH_ASSET_SOURCE); 'none': take every STL from the repository",
    )
    parser.add_argument("--python", help="a mujoco 2.3.7 interpreter (default: make_original_venv.sh's venv)")
    parser.add_argument("--objects", nargs="+", metavar="NAME", help="default: all 114")
    parser.add_argument("--yaws", type=int, default=36, help="spawn yaws for the penetration (0: skip)")
    parser.add_argument(
        "--settle-resets",
        type=int,
        default=0,
        help="also run this many of the original's resets "
        "per object (its settle steps; benchmarks.fidelity.spawn_settle)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the settle resets")
    parser.add_argument("--keep", type=Path, help="lay the original's tree out here and keep it")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--worker", nargs=2, metavar=("ROOT", "OUT"), help=argparse.SUPPRESS)
    return parser


def run_engine(
    names: list[str] | None,
    yaws: int,
    settle_resets: int = 0,
    seed: int = 0,
    *,
    original: str | None = None,
    meshes_arg: str | None = None,
    python: str | None = None,
    keep: Path | None = None,
) -> tuple[dict[str, dict], dict[str, Any]]:
    """Lay the original's tree out, compile (and settle) its XMLs in the 2.3.7 venv: per-object rows, and facts.

    ``meshes_arg``: the object mesh folder (default ``$DEXBENCH_ASSET_SOURCE``; ``"none"``: the repository's STLs).
    """
    started = time.perf_counter()
    python = engine_python(python)
    venv_seconds = time.perf_counter() - started
    meshes_arg = meshes_arg if meshes_arg is not None else os.environ.get("DEXBENCH_ASSET_SOURCE")
    meshes = None if not meshes_arg or meshes_arg == "none" else Path(meshes_arg)
    if meshes is not None and not meshes.is_dir():
        raise SystemExit(f"--meshes {meshes} is not a folder (pass 'none' to read the meshes from the repository)")
    repo = OriginalRepo(locate_repo(original))
    root = keep or Path(tempfile.mkdtemp(prefix="geometry-dex-"))
    try:
        objects = materialise(repo, meshes, root, names)
        out_json = root / "original_engine_rows.json"
        compile_start = time.perf_counter()
        subprocess.run(
            [
                python,
                str(Path(__file__).resolve()),
                "--worker",
                str(root),
                str(out_json),
                "--yaws",
                str(yaws),
                "--settle-resets",
                str(settle_resets),
                "--seed",
                str(seed),
                "--objects",
                *sorted(objects),
            ],
            check=True,
        )
        compile_seconds = time.perf_counter() - compile_start
        rows = json.loads(out_json.read_text())
    finally:
        if keep is None:
            shutil.rmtree(root, ignore_errors=True)
    if rows["mujoco"] != ENGINE_VERSION:
        raise SystemExit(f"{python} runs mujoco {rows['mujoco']}, not {ENGINE_VERSION}")
    for name, row in rows["objects"].items():
        objects[name] = {**objects[name], **row}
    facts = {
        "engine": {"mujoco": rows["mujoco"], "python": python_version(python)},
        "commit": repo.commit,
        "seconds": {"venv": venv_seconds, "compile": compile_seconds, "total": time.perf_counter() - started},
    }
    return objects, facts


def main() -> None:
    """Parse, materialise, compile in the 2.3.7 venv, write the envelope."""
    parser = _parser()
    args = parser.parse_args()
    if args.worker:
        worker(Path(args.worker[0]), args.objects, args.yaws, Path(args.worker[1]), args.settle_resets, args.seed)
        return

    import benchmarks.defaults  # noqa: F401  (asset source default)
    from benchmarks.envelope import mark_start, write_result

    mark_start()
    objects, facts = run_engine(
        args.objects,
        args.yaws,
        args.settle_resets,
        args.seed,
        original=args.original,
        meshes_arg=args.meshes,
        python=args.python,
        keep=args.keep,
    )
    payload = {
        "engine": facts["engine"],
        "original": {
            "repository": ORIGINAL_REPOSITORY,
            "commit": facts["commit"],
            "xml": f"{HAND_XML}/manipulate_<name>.xml, compiled unchanged",
        },
        "spawn_yaws": args.yaws,
        "seconds": facts["seconds"],
        "objects": objects,
    }
    path = write_result(args.out, payload)
    print("\n".join(summary(objects)))
    print(f"wrote {path} in {facts['seconds']['total']:.0f} s (compile {facts['seconds']['compile']:.0f} s)")


def python_version(python: str) -> str:
    """The interpreter's version string."""
    out = subprocess.run(
        [python, "-c", "import platform; print(platform.python_version())"], capture_output=True, text=True
    )
    return out.stdout.strip()


if __name__ == "__main__":
    main()
