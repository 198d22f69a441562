"""How collision geometry is built: the collision modes and the pipeline parameters (every field is in the key)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal, get_args

#: The collision geometry of an object: CoACD convex pieces or one convex hull of the full mesh.
CollisionMode = Literal["coacd", "convex_hull"]
#: The values of :data:`CollisionMode`, in order (the one definition; ``dexbench`` re-exports it).
COLLISION_MODES: tuple[CollisionMode, ...] = get_args(CollisionMode)


@dataclass(frozen=True)
class PipelineParams:
    """How collision geometry is built. Every field is part of the cache key.

    Attributes:
        collision: ``"coacd"`` (approximate convex decomposition) or ``"convex_hull"`` (MuJoCo's convex hull of
            the full mesh, uncapped, as the original's single mesh geom).
        coacd_threshold: CoACD concavity threshold (lower = more, finer pieces, slower).
        coacd_seed: CoACD random seed (CoACD is deterministic for a fixed seed).
        max_hull_vertices: optional cap on the vertex count of every collision piece, CoACD's or the single
            hull (None: uncapped, the default; 64 is env v0's, :data:`dexbench.dynamics.V0`).
            ``benchmarks/hull_cap_study.py``: a 64 cap loses ~5% of the pieces' volume (2.7 mm max surface
            deviation, median) for ~9% step time; not worth it for the current version.
        coacd_mcts_iterations, coacd_mcts_max_depth: CoACD's tree-search budget, lighter than its defaults
            (150, 3): 2-3x faster at equal fidelity (``benchmarks/coacd_mcts_study.py``).
        coacd_*: remaining CoACD knobs, fixed at CoACD's defaults.
    """

    collision: CollisionMode = "coacd"
    coacd_threshold: float = 0.1
    coacd_seed: int = 0
    max_hull_vertices: int | None = None
    coacd_preprocess_mode: Literal["auto", "on", "off"] = "auto"
    coacd_preprocess_resolution: int = 50
    coacd_resolution: int = 2000
    coacd_mcts_nodes: int = 20
    coacd_mcts_iterations: int = 60
    coacd_mcts_max_depth: int = 2
    coacd_max_convex_hull: int = -1
    coacd_merge: bool = True
    coacd_pca: bool = False

    def __post_init__(self) -> None:
        if self.collision not in COLLISION_MODES:
            raise ValueError(f"collision must be one of {', '.join(COLLISION_MODES)}, got {self.collision!r}")
        if not (0.0 < float(self.coacd_threshold) <= 1.0):
            raise ValueError(f"coacd_threshold must be in (0, 1], got {self.coacd_threshold!r}")
        if self.max_hull_vertices is not None and int(self.max_hull_vertices) < 4:
            raise ValueError(f"max_hull_vertices must be None or >= 4, got {self.max_hull_vertices!r}")
        if self.coacd_preprocess_mode not in ("auto", "on", "off"):
            raise ValueError(f"coacd_preprocess_mode must be auto/on/off, got {self.coacd_preprocess_mode!r}")

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON form (used in cache keys and metadata)."""
        return dataclasses.asdict(self)


__all__ = ["COLLISION_MODES", "CollisionMode", "PipelineParams"]
