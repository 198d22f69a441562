"""Lite v2 pilot: candidate Lite settings, judged against the track's written criteria.

Candidates (``CANDIDATES``: ``gym.make`` kwargs of ``DexRotate``, convex hull as Lite v1):

- ``v1``: Lite v1 (start at yaw 0, goal yaw in [0.3, 0.5]), the reference point;
- ``either_0.3-0.5``: a uniform initial yaw and a goal 0.3-0.5 rad from it, either way;
- ``either_0.4-0.8``: a uniform initial yaw and a goal 0.4-0.8 rad from it, either way;
- ``start0_either_0.4-0.8``: Lite v1's start (yaw 0) and a goal 0.4-0.8 rad from it, either way;
- ``either_0.6-1.0``: a uniform initial yaw and a goal 0.6-1.0 rad from it, either way;
- ``full``: the paper's full-range goals (uniform initial and goal yaw).

Criteria: *shape-blind floor* (``lite_v2_floor``: a random policy's any-step success on the held-out objects
<= 0.12), *headroom* (``lite_v2_headroom``: an oracle trained on a held-out object beats vanilla multi-task on it,
on >= 6 objects of mixed shape, by a margin whose CI excludes 0) and *cost* (one run, train + eval, <= 1 h on
2 cores).
"""

from __future__ import annotations

import math
from typing import Any

_HULL = "convex_hull"
CANDIDATES: dict[str, dict[str, Any]] = {
    "v1": {"collision": _HULL, "config": {"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.3, 0.5]}},
    "either_0.3-0.5": {
        "collision": _HULL,
        "config": {
            "init_yaw_range": [-math.pi, math.pi],
            "goal_yaw_range": [0.3, 0.5],
            "goal_mode": "relative_either_way",
        },
    },
    "either_0.4-0.8": {
        "collision": _HULL,
        "config": {
            "init_yaw_range": [-math.pi, math.pi],
            "goal_yaw_range": [0.4, 0.8],
            "goal_mode": "relative_either_way",
        },
    },
    "start0_either_0.4-0.8": {
        "collision": _HULL,
        "config": {"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.4, 0.8], "goal_mode": "relative_either_way"},
    },
    "either_0.6-1.0": {
        "collision": _HULL,
        "config": {
            "init_yaw_range": [-math.pi, math.pi],
            "goal_yaw_range": [0.6, 1.0],
            "goal_mode": "relative_either_way",
        },
    },
    "full": {"collision": _HULL},
}
