"""Prepared object geometry without a MuJoCo scene: meshes, frames, mass properties, spawn pose, point sets.

Built from the asset cache entry (``dexbench_assets.prepare``); nothing here compiles a MuJoCo scene, so the
point-cloud wrapper, replay buffers and encoder pre-training get point sets cheaply::

    from dexbench.geometry import PointCloudSettings, load_geometry, point_set

    geometry = load_geometry("mug", collision="convex_hull")
    pset = point_set("mug", PointCloudSettings(sampling="vertices"), collision="convex_hull")

Frames: the *mesh frame* is the prepared mesh's own (metres, after ``mesh_scale``); the *body frame* is the
object body's: origin at the centre of mass, axes the mesh axes turned by ``geom_euler``.

Mass properties: the cache entry records the full visual mesh's MuJoCo legacy inertia (``inertia_rule`` =
``mujoco-legacy``, mass ``density * V_mesh``); :func:`load_geometry` turns it into the original engine's
(:mod:`dexbench_assets.original_mass`: the mass of the equivalent-inertia box at the object's density, the
inertia scaled by the same factor, the centre of mass unchanged). The conversion is done here, at load time, so
a change of mass rule never rebuilds an entry (CoACD's pieces do not depend on the mass).
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from dexbench.checks import is_int
from dexbench.dynamics import CURRENT, Dynamics
from dexbench.rotations import euler_to_quat, quat_to_mat
from dexbench_assets.original_mass import original_mass_from_metadata
from dexbench_assets.params import COLLISION_MODES, CollisionMode  # the one definition; re-exported here

__all__ = [
    "COLLISION_MODES",
    "CollisionMode",
    "ObjectGeometry",
    "PointCloudSettings",
    "PointSet",
    "build_point_set",
    "check_collision_mode",
    "load_geometry",
    "mesh_vertices",
    "normalize_clouds",
    "original_vertex_normals",
    "point_set",
    "prepare_geometries",
]

#: Most points per cloud (``PointCloudSettings.num_points``; a cloud of this size is 1.5 MB per observation).
MAX_POINTS = 65_536
#: Surface points presampled once per object; each step draws ``num_points`` of them uniformly.
POINT_SET_SIZE = 16384
#: Seed of the per-object surface point set (the point set is a property of the object, not of the episode).
POINT_SET_SEED = 0
#: The mass rule of every env's object body (``ObjectGeometry.mass_rule``): the original engine's
#: equivalent-inertia box (MuJoCo <= 3.0.0) applied to the full mesh's legacy inertia.
MASS_RULE = "mujoco-2-inertia-box"
#: Point-cloud samplings: ``surface`` (area-weighted surface points, face normals) or ``vertices``
#: (MuJoCo's compiled mesh vertices, vertex normals).
POINT_SAMPLINGS: tuple[str, ...] = ("surface", "vertices")

Sampling = Literal["surface", "vertices"]
#: Vertex normals of ``sampling="vertices"``: ``compiled`` (the installed MuJoCo's compiled normals) or
#: ``original`` (the original engine's: MuJoCo 2.x's ``MakeNormal`` with its scale rule,
#: :mod:`dexbench_assets.original_normals`).
VERTEX_NORMALS: tuple[str, ...] = ("compiled", "original")

VertexNormals = Literal["compiled", "original"]
#: How ``normalize=True`` normalises a cloud: ``object`` (dexbench's: every cloud of an object by one centre and
#: scale, those of its point set) or ``cloud`` (the original code's ``_normalize_points``, ``wrappers.py:27-33``:
#: each drawn cloud by its own centroid and largest radius).
NORMALIZATIONS: tuple[str, ...] = ("object", "cloud")

Normalization = Literal["object", "cloud"]
#: What orientation the goal cloud shows (``PointCloudSettings.goal_pose``): the goal's, or the body frame's.
GOAL_POSES: tuple[str, ...] = ("goal", "fixed")
GoalPose = Literal["goal", "fixed"]


@dataclass(frozen=True)
class PointCloudSettings:
    """What a point-cloud observation holds (one owner of these facts; JSON via ``to_dict``).

    Attributes:
        num_points: points per cloud (the paper: 128).
        sampling: ``"surface"`` (area-weighted surface points, face normals, from a per-object point set) or
            ``"vertices"`` (MuJoCo's compiled mesh vertices, vertex normals).
        normalize: centre and scale every object's points into the unit sphere (see ``dexbench.wrappers.point_cloud``).
        normalization: with ``normalize``, ``"object"`` (one centre and scale per object: the point set's) or
            ``"cloud"`` (each drawn cloud by its own centroid and largest radius, as the original code did).
        normals: append unit normals to each point.
        goal_pose: what orientation the goal cloud shows (:data:`GOAL_POSES`): ``"goal"`` (the goal's, the
            default) or ``"fixed"`` (the object's body frame, the same draw unrotated: the original's target
            cloud, whose geom stayed at its compiled pose because gym posed it only when rendering). With
            ``"fixed"`` the pair of clouds depends on the current observation alone, so a frozen encoder's
            feature of it can be stored with each step and reused under HER's relabelled goals.
        vertex_normals: with ``sampling="vertices"``, whose vertex normals: ``"compiled"`` (MuJoCo 4's, of the
            scaled mesh) or ``"original"`` (the original engine's: MuJoCo 2.x's crease rule on the unscaled file,
            then multiplied by the mesh scale; needs the source mesh, read through the asset source). Surface
            sampling takes face normals and accepts only ``"compiled"``.
    """

    num_points: int = 128
    sampling: Sampling = "surface"
    normalize: bool = True
    normals: bool = True
    vertex_normals: VertexNormals = "compiled"
    normalization: Normalization = "object"
    goal_pose: GoalPose = "goal"

    def __post_init__(self) -> None:
        if not is_int(self.num_points):
            raise TypeError(f"PointCloudSettings.num_points must be an integer >= 1, got {self.num_points!r}")
        if not 1 <= int(self.num_points) <= MAX_POINTS:
            raise ValueError(
                f"PointCloudSettings.num_points must be an integer in [1, {MAX_POINTS}], got {self.num_points!r}"
            )
        if self.sampling not in POINT_SAMPLINGS:
            raise ValueError(f"PointCloudSettings.sampling must be one of {POINT_SAMPLINGS}, got {self.sampling!r}")
        if self.vertex_normals not in VERTEX_NORMALS:
            raise ValueError(
                f"PointCloudSettings.vertex_normals must be one of {VERTEX_NORMALS}, got {self.vertex_normals!r}"
            )
        if self.vertex_normals == "original" and self.sampling != "vertices":
            raise ValueError(
                "PointCloudSettings.vertex_normals='original' needs sampling='vertices' (surface points take face"
                f" normals), got sampling={self.sampling!r}"
            )
        if self.normalization not in NORMALIZATIONS:
            raise ValueError(
                f"PointCloudSettings.normalization must be one of {NORMALIZATIONS}, got {self.normalization!r}"
            )
        if self.goal_pose not in GOAL_POSES:
            raise ValueError(f"PointCloudSettings.goal_pose must be one of {GOAL_POSES}, got {self.goal_pose!r}")
        for name in ("normalize", "normals"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"PointCloudSettings.{name} must be a bool, got {getattr(self, name)!r}")
        object.__setattr__(self, "num_points", int(self.num_points))
        object.__setattr__(self, "normalize", bool(self.normalize))
        object.__setattr__(self, "normals", bool(self.normals))

    @property
    def per_cloud(self) -> bool:
        """Whether each drawn cloud is normalised on its own (``normalize`` with ``normalization="cloud"``)."""
        return self.normalize and self.normalization == "cloud"

    @property
    def point_set_normalize(self) -> bool:
        """Whether the object's point set is normalised (per-object constants); per-cloud clouds draw raw points."""
        return self.normalize and self.normalization == "object"

    @property
    def channels(self) -> int:
        """Values per point: 6 (xyz + normal) with normals, 3 without."""
        return 6 if self.normals else 3

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-friendly dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PointCloudSettings:
        """Settings from :meth:`to_dict`'s output; unknown keys raise ``TypeError`` naming them."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names, key=str)
        if unknown:
            raise TypeError(f"unknown PointCloudSettings field(s) {unknown}; valid fields: {sorted(names)}")
        return cls(**dict(data))


@dataclass(frozen=True)
class ObjectGeometry:
    """A prepared object's geometry (mesh frame, metres, kg), read from its cache entry.

    Attributes:
        name: object name.
        visual_mesh: full-resolution mesh file (rendering, point clouds).
        collision_meshes: convex pieces (collision only).
        geom_euler: rotation put on every object geom (MuJoCo ``xyz`` euler, radians).
        mass: total mass (by ``mass_rule``; an entry's own ``metadata["mass"]`` is the mesh's legacy-rule mass).
        center_of_mass: centre of mass in the mesh frame.
        inertia: 3x3 inertia tensor about the centre of mass, mesh frame (by ``mass_rule``).
        bounds: axis-aligned bounds of the visual mesh in the mesh frame, ``[[min], [max]]``.
        collision: collision mode the entry was built for.
        vertices_file: the entry's ``vertices.npz``: MuJoCo's compiled vertices of the visual mesh and their
            unit vertex normals (arrays ``vertices``, ``normals``; mesh frame); ``None`` for geometry built
            by hand (scene studies), which then has no ``sampling="vertices"`` point set.
        metadata: the entry's metadata (source checksum, verified flag, hull counts, ...).
        mass_rule: how ``mass`` and ``inertia`` were computed (:data:`dexbench.dynamics.MASS_RULES`):
            :data:`MASS_RULE` for the current env version's geometry; geometry built by hand states its own.
    """

    name: str
    visual_mesh: Path
    collision_meshes: tuple[Path, ...]
    geom_euler: tuple[float, float, float]
    mass: float
    center_of_mass: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]]
    collision: str = "coacd"
    vertices_file: Path | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)
    mass_rule: str = "given"

    def geom_quat(self) -> np.ndarray:
        """Quaternion of the geom frame relative to the object body (from ``geom_euler``)."""
        return euler_to_quat(self.geom_euler)

    def geom_rotation(self) -> np.ndarray:
        """Rotation matrix of the geom frame relative to the object body."""
        return quat_to_mat(self.geom_quat())

    def mesh_to_body(self, points: np.ndarray) -> np.ndarray:
        """Map points (..., 3) from the mesh frame to the body frame (shift by the COM, turn by ``geom_euler``)."""
        return (np.asarray(points) - np.asarray(self.center_of_mass)) @ self.geom_rotation().T

    def body_frame_bounds(self) -> np.ndarray:
        """Axis-aligned bounds (2, 3) of the visual mesh's bounding box in the body frame."""
        lo, hi = np.asarray(self.bounds[0]), np.asarray(self.bounds[1])
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        rotated = self.mesh_to_body(corners)
        return np.stack([rotated.min(axis=0), rotated.max(axis=0)])

    def spawn_position(self, clearance: float, palm: tuple[float, float, float]) -> tuple[float, float, float]:
        """Nominal spawn point of the COM above ``palm`` (a hand's palm point): ``clearance`` under the lowest point."""
        z_min = float(self.body_frame_bounds()[0, 2])
        return (palm[0], palm[1], palm[2] + clearance - z_min)


def check_collision_mode(collision: str) -> None:
    """Raise ``ValueError`` naming the valid modes unless ``collision`` is one."""
    if collision not in COLLISION_MODES:
        raise ValueError(f"collision must be one of {tuple(COLLISION_MODES)}, got {collision!r}")


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _mass_properties(asset: Any, rule: str, density: float) -> tuple[float, Any, Any]:
    meta = asset.metadata
    if rule == MASS_RULE:
        original = original_mass_from_metadata(meta, density)
        return float(original.mass), original.center_of_mass, original.inertia
    if rule == "mujoco-legacy":
        return float(meta["mass"]), meta["center_of_mass"], meta["inertia"]
    pieces = meta.get("collision_mass_properties")
    if not isinstance(pieces, Mapping) or not pieces:
        import trimesh

        from dexbench_assets.processing import pieces_mass_properties

        hulls = [trimesh.load(str(p), file_type="stl", force="mesh", process=False) for p in asset.collision_meshes]
        pieces = pieces_mass_properties(hulls, density)  # an entry written before the pieces' record
    return float(pieces["mass"]), pieces["center_of_mass"], pieces["inertia"]


def _from_asset(
    asset: Any, name: str, geom_euler: tuple[float, ...], collision: str, density: float, rule: str = MASS_RULE
) -> ObjectGeometry:
    meta = asset.metadata
    mass, com, inertia = _mass_properties(asset, rule, density)
    return ObjectGeometry(
        name=name,
        collision=collision,
        visual_mesh=Path(asset.visual_mesh),
        collision_meshes=tuple(Path(p) for p in asset.collision_meshes),
        geom_euler=_floats(geom_euler),
        mass=float(mass),
        center_of_mass=_floats(com),
        inertia=tuple(_floats(row) for row in inertia),
        bounds=tuple(_floats(row) for row in meta["bounds"]),
        vertices_file=Path(asset.vertices_file),
        metadata=dict(meta),
        mass_rule=rule,
    )


_GEOMETRIES: dict[tuple[str, str, Dynamics], ObjectGeometry] = {}
_POINT_SETS: dict[tuple[Path, str, bool, str], PointSet] = {}
_LOCK = threading.Lock()


def load_geometry(name: str, collision: CollisionMode = "coacd", dynamics: Dynamics = CURRENT) -> ObjectGeometry:
    """The prepared geometry of object ``name``, cached per process; no hand scene is compiled.

    Reads the cache entry of ``dynamics``' pipeline parameters (building it first if missing: that build is the
    asset pipeline's). The mass properties follow ``dynamics.mass_rule``: by default the original engine's
    (:data:`MASS_RULE`), from the entry's legacy mesh inertia; past env versions' rules on request.
    """
    from dexbench.objects import get_object
    from dexbench_assets import prepare

    check_collision_mode(collision)
    object_spec = get_object(name)
    key = (object_spec.name, collision, dynamics)
    with _LOCK:
        cached = _GEOMETRIES.get(key)
        if cached is None:
            asset = prepare(object_spec.mesh_request(), dynamics.pipeline_params(collision))
            cached = _GEOMETRIES[key] = _from_asset(
                asset, object_spec.name, object_spec.geom_euler, collision, object_spec.density, dynamics.mass_rule
            )
        return cached


def prepare_geometries(names: Sequence[str], collision: CollisionMode = "coacd", dynamics: Dynamics = CURRENT) -> int:
    """Prepare the cache entries of ``names`` that are missing, up front, with one overall progress bar.

    A multi-object env calls this when it is made, so a cold cache's work (CoACD: seconds to minutes per object)
    happens there, visibly, instead of inside the ``reset`` that first draws each object. With two or more missing,
    it first says so in one line, with the command that prepares them ahead of time on every core. Returns how
    many it prepared.
    """
    import sys

    from dexbench.objects import SPLITS, get_object
    from dexbench_assets.cache import cached_asset
    from dexbench_assets.parallel import prepare_many

    check_collision_mode(collision)
    if len(names) < 2:  # one object: its own load prepares it, as a single env does (no lookup twice per unit)
        return 0
    params = dynamics.pipeline_params(collision)
    requests = [get_object(name).mesh_request() for name in names]
    missing = [r for r in requests if cached_asset(r, params) is None]
    if len(missing) >= 2:
        split = next((k for k, v in SPLITS.items() if sorted(v) == sorted(names)), None)
        which = (
            f"--split {split}"
            if split
            else "--objects " + " ".join(r.name for r in missing[:3]) + (" ..." if len(missing) > 3 else "")
        )
        ahead = (
            f"; ahead of time, on every core: dexbench assets prepare {which} --collision {collision} --jobs N"
            if dynamics == CURRENT
            else ""
        )
        print(
            f"dexbench: {len(missing)} of {len(names)} objects have no prepared {collision} geometry yet; "
            f"preparing them now{ahead}",
            file=sys.stderr,
            flush=True,
        )
        prepare_many(missing, params, jobs=1, progress=sys.stderr.isatty())  # off a terminal, the line says it
    return len(missing) if len(missing) >= 2 else 0


def clear_cache() -> None:
    """Forget the geometries and point sets of this process (tests; after re-preparing assets)."""
    with _LOCK:
        _GEOMETRIES.clear()
        _POINT_SETS.clear()


@dataclass(frozen=True)
class PointSet:
    """Presampled points and unit normals of one object, body frame, already normalised if asked.

    Attributes:
        points: (P, 3) points.
        normals: (P, 3) unit normals.
        center: body-frame centre subtracted when normalising (zeros otherwise).
        scale: divisor applied after centring (1 otherwise).
    """

    points: np.ndarray
    normals: np.ndarray
    center: np.ndarray
    scale: float


def mesh_vertices(geometry: ObjectGeometry) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's compiled vertices (V, 3) of the visual mesh and unit vertex normals (V, 3), mesh frame.

    Read from the cache entry's ``vertices.npz`` (written by the asset pipeline when it compiled the mesh;
    repeated STL corners merged, MuJoCo's re-centring undone), so no MuJoCo compile happens here.
    """
    if geometry.vertices_file is None:
        raise ValueError(f"{geometry.name}: this geometry has no compiled-vertex file (vertices.npz)")
    with np.load(geometry.vertices_file) as data:
        vertices = np.asarray(data["vertices"], dtype=np.float64)
        normals = np.asarray(data["normals"], dtype=np.float64)
    return vertices, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def original_vertex_normals(geometry: ObjectGeometry) -> np.ndarray:
    """The original engine's unit vertex normals (V, 3) on :func:`mesh_vertices`' vertices, mesh frame.

    Reads the object's source mesh through the asset source (the cache entry keeps the compiled vertices, not
    the file's faces) and checks it is the file the entry was built from.

    Raises:
        ValueError: the geometry has no vertices file, the source differs from the entry's, or is not an STL.
    """
    from dexbench.objects import get_object
    from dexbench_assets.original_normals import normals_on
    from dexbench_assets.original_normals import original_vertex_normals as rule
    from dexbench_assets.source import read_source

    vertices, _ = mesh_vertices(geometry)
    source = read_source(get_object(geometry.name).mesh_request())
    built_from = geometry.metadata.get("source_git_sha1")
    if built_from is not None and source.git_sha1 != built_from:
        raise ValueError(
            f"{geometry.name}: the source mesh at {source.location} is not the one its asset was built from"
            " (re-prepare the asset, or point DEXBENCH_ASSET_SOURCE at the original file)"
        )
    scale = np.asarray(geometry.metadata.get("mesh_scale", (1.0, 1.0, 1.0)), dtype=np.float64)
    scale = scale * float(geometry.metadata.get("fit_scale", 1.0))
    try:
        ref_vertices, ref_normals = rule(source.data, scale)
        return normals_on(vertices, ref_vertices, ref_normals)
    except ValueError as exc:
        raise ValueError(f"{geometry.name}: no original vertex normals: {exc}") from exc


def _surface_samples(visual_mesh: Path, size: int) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    mesh = trimesh.load(visual_mesh, force="mesh", process=False)
    points, faces = trimesh.sample.sample_surface(mesh, size, seed=POINT_SET_SEED)
    return points, mesh.face_normals[faces]


def build_point_set(
    geometry: ObjectGeometry,
    sampling: str,
    normalize: bool,
    size: int = POINT_SET_SIZE,
    vertex_normals: str = "compiled",
) -> PointSet:
    """An object's point set: ``size`` surface points (face normals) or MuJoCo's vertices (vertex normals).

    ``vertex_normals="original"`` (vertices only) takes the original engine's vertex normals.
    """
    if sampling not in POINT_SAMPLINGS:
        raise ValueError(f"sampling must be one of {POINT_SAMPLINGS}, got {sampling!r}")
    if vertex_normals not in VERTEX_NORMALS or (vertex_normals == "original" and sampling != "vertices"):
        raise ValueError(f"vertex_normals must be one of {VERTEX_NORMALS} ('original' with sampling='vertices')")
    if sampling == "surface":
        points, normals = _surface_samples(geometry.visual_mesh, size)
    else:
        points, normals = mesh_vertices(geometry)
        if vertex_normals == "original":
            normals = original_vertex_normals(geometry)
    points = geometry.mesh_to_body(np.asarray(points, dtype=np.float64))
    normals = np.asarray(normals, dtype=np.float64) @ geometry.geom_rotation().T
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    center, scale = np.zeros(3), 1.0
    if normalize:
        center = points.mean(axis=0)
        scale = float(np.linalg.norm(points - center, axis=1).max())
        points = (points - center) / scale
    return PointSet(np.ascontiguousarray(points), np.ascontiguousarray(normals), center, scale)


def normalize_clouds(points: np.ndarray) -> np.ndarray:
    """Clouds ``(..., N, 3)`` each centred on its own centroid and divided by its largest radius (the original's).

    ``wrappers.py:27-33`` of the original normalises after posing; rotation keeps the centroid and the radii, so
    normalising the body-frame draw first gives the same cloud up to rounding.
    """
    centred = points - points.mean(axis=-2, keepdims=True)
    radius = np.sqrt((centred**2).sum(axis=-1)).max(axis=-1)[..., None, None]
    return centred / np.where(radius > 0, radius, 1.0)


def point_set(name: str, settings: PointCloudSettings, collision: CollisionMode = "coacd") -> PointSet:
    """The point set of object ``name`` for ``settings`` (``sampling``, ``normalize``, ``vertex_normals``); cached.

    ``collision`` only selects which cache entry is read (the visual mesh is the same in every mode): pass
    the env's, so no other entry is prepared.
    """
    geometry = load_geometry(name, collision)
    normalize = settings.point_set_normalize
    key = (geometry.visual_mesh, settings.sampling, normalize, settings.vertex_normals)
    with _LOCK:
        pset = _POINT_SETS.get(key)
    if pset is None:
        pset = build_point_set(geometry, settings.sampling, normalize, vertex_normals=settings.vertex_normals)
        with _LOCK:
            pset = _POINT_SETS.setdefault(key, pset)
    return pset
