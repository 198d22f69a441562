"""The benchmark's 114 objects and the paper's fixed 85 / 29 train / held-out split (frozen data).

Object facts (mesh path, scale, geom euler, density, upstream checksum) come from the asset manifest shipped
in :mod:`dexbench_assets` (read on first use, not at import); the split is spelled out here, in the original
code's order. Custom objects are added by :mod:`dexbench.custom` (``import dexbench`` registers the ones saved by
``dexbench assets add``).
"""

from __future__ import annotations

import difflib
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal

from dexbench_assets.records import NAME_RE

if TYPE_CHECKING:
    from dexbench_assets import MeshRequest

Split = Literal["train", "test", "custom"]

#: The paper's 85 training objects (original code's order).
TRAIN_OBJECTS: tuple[str, ...] = (
    "e_toy_airplane",
    "knife",
    "flat_screwdriver",
    "elephant",
    "apple",
    "scissors",
    "i_cups",
    "cup",
    "foam_brick",
    "pudding_box",
    "wristwatch",
    "padlock",
    "power_drill",
    "binoculars",
    "b_lego_duplo",
    "ps_controller",
    "mouse",
    "hammer",
    "f_lego_duplo",
    "piggy_bank",
    "can",
    "extra_large_clamp",
    "peach",
    "a_lego_duplo",
    "racquetball",
    "tuna_fish_can",
    "a_cups",
    "pan",
    "strawberry",
    "d_toy_airplane",
    "wood_block",
    "small_marker",
    "sugar_box",
    "ball",
    "torus",
    "i_toy_airplane",
    "chain",
    "j_cups",
    "c_toy_airplane",
    "airplane",
    "nine_hole_peg_test",
    "water_bottle",
    "c_cups",
    "medium_clamp",
    "large_marker",
    "h_cups",
    "b_colored_wood_blocks",
    "j_lego_duplo",
    "f_toy_airplane",
    "toothbrush",
    "tennis_ball",
    "mug",
    "sponge",
    "k_lego_duplo",
    "phillips_screwdriver",
    "f_cups",
    "c_lego_duplo",
    "d_marbles",
    "d_cups",
    "camera",
    "d_lego_duplo",
    "golf_ball",
    "k_toy_airplane",
    "b_cups",
    "softball",
    "wine_glass",
    "chips_can",
    "cube",
    "master_chef_can",
    "alarm_clock",
    "gelatin_box",
    "h_lego_duplo",
    "baseball",
    "light_bulb",
    "banana",
    "rubber_duck",
    "headphones",
    "i_lego_duplo",
    "b_toy_airplane",
    "pitcher_base",
    "j_toy_airplane",
    "g_lego_duplo",
    "cracker_box",
    "orange",
    "e_cups",
)

#: The paper's 29 held-out (zero-shot test) objects (original code's order).
TEST_OBJECTS: tuple[str, ...] = (
    "rubiks_cube",
    "dice",
    "bleach_cleanser",
    "pear",
    "e_lego_duplo",
    "pyramid",
    "stapler",
    "flashlight",
    "large_clamp",
    "a_toy_airplane",
    "tomato_soup_can",
    "fork",
    "cell_phone",
    "m_lego_duplo",
    "toothpaste",
    "flute",
    "stanford_bunny",
    "a_marbles",
    "potted_meat_can",
    "timer",
    "lemon",
    "utah_teapot",
    "train",
    "g_cups",
    "l_lego_duplo",
    "bowl",
    "door_knob",
    "mustard_bottle",
    "plum",
)

#: The Lite track's 10 training objects: the 85 training objects sorted by elongation (longest over shortest
#: extent of the scaled mesh, ties by name), taken at 10 evenly spaced ranks (0, 9, 19, ..., 84), so that they run
#: from round (can, ratio 1.0) to thin (knife, 15.0). Frozen: the Lite track's version names this list.
LITE_TRAIN_OBJECTS: tuple[str, ...] = (
    "can",
    "k_lego_duplo",
    "f_lego_duplo",
    "peach",
    "rubber_duck",
    "elephant",
    "i_toy_airplane",
    "camera",
    "banana",
    "knife",
)

#: All 114 benchmark objects, sorted by name.
ALL_OBJECTS: tuple[str, ...] = tuple(sorted(TRAIN_OBJECTS + TEST_OBJECTS))

SPLITS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"train": TRAIN_OBJECTS, "test": TEST_OBJECTS, "all": ALL_OBJECTS, "lite": LITE_TRAIN_OBJECTS}
)

#: Object names: the asset pipeline's rule (1-64 of ``[a-z0-9_]``; use with ``fullmatch``).
NAME_PATTERN = NAME_RE


class UnknownObjectError(KeyError):
    """An object name that is neither a benchmark object nor a registered custom object."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class ObjectSpec:
    """One object of the benchmark (or a registered custom object).

    Attributes:
        name: object id, used in env ids (``dexbench.env_id(name)``).
        split: ``train``, ``test`` or ``custom``.
        dataset: ``ycb``, ``contactdb`` or ``custom``.
        mesh: path under the asset source root (benchmark objects) or ``None``.
        mesh_scale: per-axis scale the original XML applied to the mesh.
        geom_euler: rotation (MuJoCo ``xyz`` euler, radians) put on the object's geoms (its resting pose).
        density: kg / m^3.
        git_sha1: upstream git blob SHA-1 of the mesh file (``None`` for custom objects).
        local_path: a custom object's mesh file.
    """

    name: str
    split: Split
    dataset: str
    mesh: str | None
    mesh_scale: tuple[float, float, float]
    geom_euler: tuple[float, float, float]
    density: float
    git_sha1: str | None = None
    local_path: str | None = None

    def mesh_request(self) -> MeshRequest:
        """The asset pipeline's request for this object's mesh."""
        from dexbench_assets import MeshRequest

        return MeshRequest(
            name=self.name,
            relpath=self.mesh,
            local_path=self.local_path,
            git_sha1=self.git_sha1,
            mesh_scale=self.mesh_scale,
            density=self.density,
            apply_fit_rule=self.split == "custom",
        )


def _benchmark_objects() -> dict[str, ObjectSpec]:
    from dexbench_assets import load_manifest

    split_of = {name: "train" for name in TRAIN_OBJECTS} | {name: "test" for name in TEST_OBJECTS}
    specs = {}
    for entry in load_manifest()["objects"]:
        specs[entry["name"]] = ObjectSpec(
            name=entry["name"],
            split=split_of[entry["name"]],
            dataset=entry["dataset"],
            mesh=entry["mesh"],
            mesh_scale=tuple(entry["mesh_scale"]),
            geom_euler=tuple(entry["geom_euler"]),
            density=float(entry["density"]),
            git_sha1=entry["upstream_git_blob_sha1"],
        )
    return specs


class _BenchmarkObjects(Mapping[str, ObjectSpec]):
    """Read-only mapping of the 114 benchmark objects, built from the asset manifest on first use."""

    def __init__(self) -> None:
        self._specs: dict[str, ObjectSpec] | None = None
        self._lock = threading.Lock()

    def _load(self) -> dict[str, ObjectSpec]:
        if self._specs is None:
            with self._lock:
                if self._specs is None:
                    self._specs = _benchmark_objects()
        return self._specs

    def __getitem__(self, name: str) -> ObjectSpec:
        return self._load()[name]

    def __contains__(self, name: object) -> bool:
        return name in _ALL_NAMES

    def __iter__(self) -> Iterator[str]:
        return iter(self._load())

    def __len__(self) -> int:
        return len(ALL_OBJECTS)


_ALL_NAMES = frozenset(ALL_OBJECTS)

#: The 114 benchmark objects by name (read-only; the manifest is read on first use).
OBJECTS: Mapping[str, ObjectSpec] = _BenchmarkObjects()

_CUSTOM: dict[str, ObjectSpec] = {}


def add_custom_object(object_spec: ObjectSpec) -> None:
    """Make a custom object known to :func:`get_object` (see :func:`dexbench.register_object`)."""
    if object_spec.name in OBJECTS:
        raise ValueError(f"{object_spec.name!r} is a benchmark object; choose another name for a custom object")
    _CUSTOM[object_spec.name] = object_spec


def get_object(name: str) -> ObjectSpec:
    """The object called ``name``; an unknown name raises :class:`UnknownObjectError` listing close names."""
    if not isinstance(name, str):
        raise TypeError(f"an object name must be a string, got {name!r}")
    if name in _ALL_NAMES:
        return OBJECTS[name]
    if name in _CUSTOM:
        return _CUSTOM[name]
    known = [*ALL_OBJECTS, *_CUSTOM]
    close = difflib.get_close_matches(name, known, n=5, cutoff=0.5)
    hint = f"did you mean {', '.join(close)}?" if close else "see dexbench.ALL_OBJECTS for the 114 names"
    raise UnknownObjectError(
        f"unknown object {name!r}: {hint} (custom meshes: dexbench.register_object(name, mesh_path))"
    )


def objects_of(split_or_names: str | tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Object names of a split name (``train``, ``test``, ``all``, ``lite``) or of an explicit list (validated)."""
    if isinstance(split_or_names, str):
        if split_or_names in SPLITS:
            return SPLITS[split_or_names]
        return (get_object(split_or_names).name,)
    return tuple(get_object(name).name for name in split_or_names)
