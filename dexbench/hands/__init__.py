"""Hands as values: one :class:`HandSpec` per robot hand, and :data:`HANDS` by name (the ``hand=`` of the envs).

A spec is everything the scene, the spaces, the spawn frame and the observation layout read of a hand.

Adding a hand is its spec module (``dexbench/hands/<name>.py``: one :class:`HandSpec` value) and its model
source (the MJCF scene and meshes it locates), plus one line in :data:`HANDS`: ``shadow`` (gymnasium-robotics'
model) and ``leap`` (MuJoCo Menagerie's, fetched and verified by :mod:`dexbench_assets.hand_source`).
"""

from __future__ import annotations

from types import MappingProxyType

from dexbench.hands.leap import LEAP
from dexbench.hands.shadow import SHADOW
from dexbench.hands.spec import HandSpec

#: The hands by name.
HANDS: MappingProxyType[str, HandSpec] = MappingProxyType({SHADOW.name: SHADOW, LEAP.name: LEAP})
#: The hand of every id and result unless stated otherwise.
DEFAULT_HAND = "shadow"


def get_hand(hand: str | HandSpec) -> HandSpec:
    """The :class:`HandSpec` of ``hand`` (a name of :data:`HANDS`, or a spec); ``ValueError`` naming the hands."""
    if isinstance(hand, HandSpec):
        return hand
    if not isinstance(hand, str) or hand not in HANDS:
        raise ValueError(f"hand must be one of {list(HANDS)}, got {hand!r:.40}")
    return HANDS[hand]


__all__ = ["DEFAULT_HAND", "HANDS", "HandSpec", "get_hand"]
