"""What an env version fixes of the physics, as one frozen value per version.

A task family maps each of its versions to a :class:`Dynamics` (``TaskSpec.dynamics``): how the object's mass
properties are computed, how its collision pieces are built (part of the asset cache key) and whether a reset
attempt that settles too deep in the hand is redrawn. Everything else (the reset's stages and RNG draw order,
observation, action mapping, reward) is every version's. The values below are the ``DexRotate`` versions'
(``DexReorient`` v1 and v2 share v1's and v2's):

- :data:`V0`: mass, centre of mass and inertia summed over the collision pieces at density 567 (trimesh), every
  piece capped at 64 vertices (CoACD's and the single hull alike), no settled-depth check;
- :data:`V1`: MuJoCo's legacy inertia of the full visual mesh (density 567), uncapped pieces, no check;
- :data:`V2`: the original engine's mass rule (the equivalent-inertia box, :mod:`dexbench_assets.original_mass`)
  on v1's inertia, and a reset attempt resting deeper than 0.8 x ``max_penetration`` after settling is redrawn.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from dexbench_assets.params import CollisionMode, PipelineParams

#: How an object's mass properties are computed (``ObjectGeometry.mass_rule``).
MassRule = Literal["collision-pieces", "mujoco-legacy", "mujoco-2-inertia-box"]
MASS_RULES: tuple[str, ...] = get_args(MassRule)


@dataclass(frozen=True)
class Dynamics:
    """The physics an env version fixes beyond the shared task definition.

    Attributes:
        mass_rule: ``collision-pieces`` (density x the collision pieces' volumes and inertia), ``mujoco-legacy``
            (MuJoCo's legacy inertia of the full mesh) or ``mujoco-2-inertia-box`` (the original engine's rule on it).
        max_hull_vertices: cap on every collision piece's vertex count (``None``: uncapped); part of the asset key.
        settled_depth_check: redraw a reset attempt whose object rests deeper than 0.8 x ``max_penetration``.
    """

    mass_rule: MassRule
    max_hull_vertices: int | None = None
    settled_depth_check: bool = True

    def __post_init__(self) -> None:
        if self.mass_rule not in MASS_RULES:
            raise ValueError(f"mass_rule must be one of {MASS_RULES}, got {self.mass_rule!r}")
        PipelineParams(max_hull_vertices=self.max_hull_vertices)  # its own check of the cap

    def pipeline_params(self, collision: CollisionMode) -> PipelineParams:
        """The asset pipeline's parameters of ``collision`` geometry under these dynamics."""
        return PipelineParams(collision=collision, max_hull_vertices=self.max_hull_vertices)


V0 = Dynamics(mass_rule="collision-pieces", max_hull_vertices=64, settled_depth_check=False)
V1 = Dynamics(mass_rule="mujoco-legacy", settled_depth_check=False)
V2 = Dynamics(mass_rule="mujoco-2-inertia-box")
#: The dynamics of every family's current version (what ``load_geometry`` and the scene cache default to).
CURRENT = V2

__all__ = ["CURRENT", "MASS_RULES", "V0", "V1", "V2", "Dynamics", "MassRule"]
