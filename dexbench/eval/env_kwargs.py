"""Which ``gymnasium.make`` kwargs an evaluation env takes, and their check (shared by the settings and the reader)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from dexbench.checks import is_int
from dexbench.hands import get_hand
from dexbench.tasks import get_task

RESERVED_ENV_KWARGS = ("collision", "max_episode_steps", "render_mode")


#: ``gymnasium.make`` kwargs an evaluation env takes besides the reserved ones (all of ``DexHandEnv``'s but the
#: object and the task, which the harness sets per unit).
ENV_KWARGS = ("reward_type", "config", "width", "height", "hand")


def check_env_kwargs(env_kwargs: Mapping[str, Any], task: str) -> None:
    """Refuse env kwargs an evaluation env cannot take: the object and task (set per unit), unknown ones, bad values."""
    from dexbench.envs.hand_env import check_reward_type

    for key in ("object_name", "task"):
        if key in env_kwargs:
            raise ValueError(
                f"env_kwargs must not set {key!r}: the harness sets it for every unit (the objects "
                "and the task are evaluation settings)"
            )
    unknown = sorted(set(map(str, env_kwargs)) - set(ENV_KWARGS) - set(RESERVED_ENV_KWARGS))
    if unknown:
        raise ValueError(f"env_kwargs: unknown env kwarg(s) {unknown}; an evaluation env takes {list(ENV_KWARGS)}")
    try:
        if "reward_type" in env_kwargs:
            check_reward_type(env_kwargs["reward_type"])
        if "hand" in env_kwargs:
            get_hand(env_kwargs["hand"])
        get_task(task).config_class.from_value(env_kwargs.get("config"))
        for key in ("width", "height"):
            if key in env_kwargs and (not is_int(env_kwargs[key]) or not 1 <= env_kwargs[key] <= 8192):
                raise ValueError(f"{key} must be an integer in [1, 8192], got {env_kwargs[key]!r:.40}")
    except (TypeError, ValueError) as err:
        raise ValueError(f"env_kwargs: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None


__all__ = ["ENV_KWARGS", "RESERVED_ENV_KWARGS", "check_env_kwargs"]
