"""``<Task>-{Train,Test,All}-v<N>``: one env over many objects, switching object at ``reset`` (any task)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np

from dexbench.envs.hand_env import DexHandEnv, check_registered, check_seed
from dexbench.geometry import prepare_geometries
from dexbench.objects import get_object, objects_of
from dexbench.tasks import DEFAULT_TASK, get_task

ObjectSampling = Literal["uniform", "round_robin"]
#: How a multi-object env picks each episode's object.
OBJECT_SAMPLINGS: tuple[ObjectSampling, ...] = ("uniform", "round_robin")


class DexHandMultiEnv(DexHandEnv):
    """A task over a set of objects; each ``reset`` picks the object of the next episode.

    One compiled model per object is built on first use and kept (switching never recompiles); spaces are
    the same for every object. The current object is ``env.object_name`` and ``info["object"]``.

    Args:
        objects: a split name (``"train"``, ``"test"``, ``"all"``) or a list of object names.
        object_sampling: ``"uniform"`` (drawn with the env's seeded RNG) or ``"round_robin"`` (the list's
            order, restarting at the first object whenever ``reset`` gets a seed).
        **env_kwargs: ``task``, ``collision``, ``reward_type``, ``config``, ``render_mode``, ``width``,
            ``height`` as :class:`~dexbench.envs.hand_env.DexHandEnv`.

    ``reset(options={"object": name})`` picks the object of that episode.

    RNG draw order of a reset (env's ``np_random``): with ``"uniform"`` sampling and no ``object`` option,
    first the object, ``np_random.integers(len(objects))``; then the task's draws (its module's docstring).
    """

    def __init__(
        self,
        objects: str | Sequence[str] = "train",
        object_sampling: ObjectSampling = "uniform",
        **env_kwargs: Any,
    ) -> None:
        if object_sampling not in OBJECT_SAMPLINGS:
            raise ValueError(f"object_sampling must be one of {OBJECT_SAMPLINGS}, got {object_sampling!r}")
        if not isinstance(objects, (str, Sequence)):
            raise TypeError(f"objects must be a split name or a list of object names, got {objects!r:.80}")
        objects = objects if isinstance(objects, str) else list(objects)
        registered = env_kwargs.pop("_registered", None)
        if registered:
            task = get_task(env_kwargs.get("task", DEFAULT_TASK))
            version = task.version if env_kwargs.get("version") is None else env_kwargs["version"]
            instead = f"DexHandMultiEnv(objects={objects!r}, task={task.name!r}, version={version})"
            check_registered(registered, {"objects": objects, "version": version, "task": task.name}, instead)
        names = objects_of(objects)
        if not names:
            raise ValueError("objects must name at least one object")
        task = get_task(env_kwargs.get("task", DEFAULT_TASK))
        version = task.version if env_kwargs.get("version") is None else env_kwargs["version"]
        prepare_geometries(names, env_kwargs.get("collision", "coacd"), task.dynamics_of(version))
        self.objects: tuple[str, ...] = names
        self.object_sampling = object_sampling
        self._next_index = 0
        super().__init__(names[0], **env_kwargs)
        self._init_kwargs = {
            "objects": objects,
            "object_sampling": object_sampling,
            **env_kwargs,
            "task": self.task.name,
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Pick the episode's object (see the class doc), then reset as :class:`DexHandEnv` does."""
        self._check_options(options)
        check_seed(seed)
        if seed is not None:
            self._next_index = 0
            super(DexHandEnv, self).reset(seed=seed)  # seed the RNG before drawing the object
        name = (options or {}).get("object")
        if name is not None:
            name = get_object(name).name
        elif self.object_sampling == "uniform":
            name = self.objects[int(self.np_random.integers(len(self.objects)))]
        else:
            name = self.objects[self._next_index % len(self.objects)]
            self._next_index += 1
        if name != self.object_name:
            self._load(name)
        return super().reset(seed=None, options=options)

    def _check_options(self, options: Mapping[str, Any] | None) -> None:
        """Refuse unknown reset options and an ``object`` that is not one of this env's objects."""
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"reset options must be a dict or None, got {type(options).__name__}")
        name = (options or {}).get("object")
        if name is not None and name not in self.objects:
            get_object(name)  # an unknown name: the error lists close names
            raise ValueError(f"object {name!r} is not one of this env's {len(self.objects)} objects")
        super()._check_options({k: v for k, v in (options or {}).items() if k != "object"} if options else None)

    def _extra_state(self) -> dict[str, Any]:
        return {"next_index": self._next_index}

    def _set_extra_state(self, extra: dict[str, Any]) -> None:
        self._next_index = int(extra.get("next_index", 0))


#: The rotate task's multi-object env under its name before task families (the same class).
DexRotateMultiEnv = DexHandMultiEnv
