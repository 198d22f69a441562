"""Policies for the evaluation harness: the protocol, built-ins and loaders.

A policy spec is one of:

- ``random``: uniform actions in the action space (seeded per run and object);
- ``zero``: the all-zeros action, i.e. every actuator at the centre of its range;
- ``module:factory`` (e.g. ``mypkg.policies:make``): ``factory(observation_space, action_space, seed)``
  returning a :class:`Policy`;
- a model file with a policy card beside it (``runs/x/model.zip`` + ``dexbench_policy.json``, see
  :mod:`dexbench.eval.card`): loaded by the card's ``loader``, an entry point of the ``dexbench.policy_loaders``
  group;
- a plain Stable-Baselines3 model zip (``path/to/model.zip``, or ``sb3:ALGO:path`` to name the algorithm),
  acting deterministically. A ``vecnormalize.pkl`` beside the zip, if present, normalises its observations.

**Trust.** Loading never runs code from a submitted file by default. A card's loader runs without opt-in only when
it declares itself weights-only (``load.weights_only = True``: tensors and JSON, as the ``dexddpg-actor``
checkpoints, read with ``torch.load(weights_only=True)``). Every pickle-based path (an SB3 ``model.zip``, whose
``data`` member is a pickle; a ``vecnormalize.pkl``; a card loader that is not weights-only) is refused with a
one-line error naming ``--trust-policy-code`` unless that opt-in is given (``evaluate(trust_policy_code=True)``;
in-process it is :class:`trust_policy_code`'s ``DEXBENCH_TRUST_POLICY_CODE``, and the harness hands it to its
workers with each task), as Hugging Face's ``trust_remote_code``. ``module:factory`` imports the code it names:
that is what the spec asks for.

:func:`evaluate <dexbench.eval.evaluate>` also takes a policy object (anything with ``reset()`` and ``act(obs)``)
when it runs in one process.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from dexbench.eval.card import CARD_FILE, PolicyCard, card_beside

Observation = Any
#: Entry-point group of the loaders a policy card names: ``load(path, card, observation_space, action_space)``.
LOADER_GROUP = "dexbench.policy_loaders"
SB3_ALGORITHMS = ("DDPG", "TD3", "SAC", "PPO", "A2C", "DQN")
#: Most source files of a factory's package hashed for its code digest (beyond: its own module file only).
MAX_CODE_FILES = 500
#: Most bytes a factory's package may hold for all of them to enter its identity (else its module file only).
MAX_CODE_BYTES = 512 * 2**20


class PolicyError(RuntimeError):
    """A policy that cannot be loaded, or misbehaves while acting (the message names it)."""


@runtime_checkable
class Policy(Protocol):
    """What the harness calls: ``reset()`` at each episode start, ``act(observation)`` every step.

    A policy may also define ``act_batch(observations) -> (N, 20)`` for a dict of stacked observations
    (one row per sub-env); the harness uses it when it steps several episodes at once.
    """

    def act(self, observation: Observation) -> np.ndarray:
        """The action for one (unbatched) observation."""
        ...

    def reset(self) -> None:
        """Forget any per-episode state."""
        ...


PolicyFactory = Callable[[gym.Space, gym.Space, int], Policy]


def batch_size(observations: Observation) -> int:
    """Number of rows of a batched observation (a dict of stacked arrays, or one array)."""
    first = next(iter(observations.values())) if isinstance(observations, dict) else observations
    return int(np.asarray(first).shape[0])


class RandomPolicy:
    """Uniform random actions from a seeded generator."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, seed: int) -> None:
        self.low, self.high = action_space.low, action_space.high
        self.dtype = action_space.dtype
        self.rng = np.random.default_rng(seed)

    def act(self, observation: Observation) -> np.ndarray:
        """A uniform sample."""
        return self.rng.uniform(self.low, self.high).astype(self.dtype)

    def act_batch(self, observations: Observation) -> np.ndarray:
        """One uniform sample per row of ``observations``."""
        return self.rng.uniform(self.low, self.high, size=(batch_size(observations), *self.low.shape)).astype(
            self.dtype
        )

    def reset(self) -> None:
        """Nothing to forget."""


class ZeroPolicy:
    """The all-zeros action: every actuator at the centre of its control range."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, seed: int) -> None:
        self.action = np.zeros(action_space.shape, dtype=action_space.dtype)

    def act(self, observation: Observation) -> np.ndarray:
        """Zeros."""
        return self.action.copy()

    def act_batch(self, observations: Observation) -> np.ndarray:
        """Zeros for each row."""
        return np.zeros((batch_size(observations), *self.action.shape), dtype=self.action.dtype)

    def reset(self) -> None:
        """Nothing to forget."""


class SB3Policy:
    """A saved Stable-Baselines3 model acting deterministically (optionally with saved VecNormalize stats)."""

    def __init__(self, path: Path, algorithm: str | None = None) -> None:
        _refuse_untrusted(str(path), "a Stable-Baselines3 zip is unpickled to load it")
        self.path = path
        self.model = _load_sb3(path, algorithm)
        self.normalizer = None
        stats = path.with_name("vecnormalize.pkl")
        if stats.is_file():  # a pickle: only reached past the --trust-policy-code check above
            import pickle

            with stats.open("rb") as f:
                self.normalizer = pickle.load(f)
            self.normalizer.training = False

    def act(self, observation: Observation) -> np.ndarray:
        """The model's deterministic action."""
        if self.normalizer is not None:
            observation = self.normalizer.normalize_obs(observation)
        action, _ = self.model.predict(observation, deterministic=True)
        return np.asarray(action)

    def act_batch(self, observations: Observation) -> np.ndarray:
        """Deterministic actions for a batch: one forward pass."""
        return self.act(observations).reshape(batch_size(observations), -1)

    def reset(self) -> None:
        """Nothing to forget (feed-forward policies)."""


def _load_sb3(path: Path, algorithm: str | None) -> Any:
    import stable_baselines3 as sb3
    from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

    names = [algorithm.upper()] if algorithm else list(SB3_ALGORITHMS)
    errors = []
    for cls in (getattr(sb3, name) for name in names):
        # Acting needs no replay buffer: a plain one avoids HER's need for an env at load time.
        buffer = DictReplayBuffer if cls.policy_aliases.get("MultiInputPolicy") else ReplayBuffer
        try:
            return cls.load(
                str(path), device="cpu", custom_objects={"replay_buffer_class": buffer, "replay_buffer_kwargs": {}}
            )
        except Exception as err:  # noqa: BLE001 - try the next algorithm, report all below
            errors.append(f"{cls.__name__}: {str(err).splitlines()[0] if str(err) else type(err).__name__}")
    raise PolicyError(f"could not load SB3 model {path}: " + "; ".join(errors))


BUILTINS: dict[str, type] = {"random": RandomPolicy, "zero": ZeroPolicy}
#: The environment variable of the opt-in to pickle-based policy files (``dexbench eval --trust-policy-code``).
TRUST_ENV = "DEXBENCH_TRUST_POLICY_CODE"
#: The files a policy folder (a checkpoint) may hold: its weights and its card.
FOLDER_FILES = frozenset({"model.zip", CARD_FILE})


def code_is_trusted() -> bool:
    """Whether pickle-based policy files may be loaded in this process (``--trust-policy-code``)."""
    return os.environ.get(TRUST_ENV) == "1"


class trust_policy_code:  # noqa: N801 - used as a context manager, like a function
    """``with trust_policy_code(flag): ...``: pickle-based policy files allowed there iff ``flag`` (then restored)."""

    def __init__(self, trusted: bool = True) -> None:
        self.trusted, self.previous = bool(trusted), None

    def __enter__(self) -> None:
        self.previous = os.environ.get(TRUST_ENV)
        if self.trusted:
            os.environ[TRUST_ENV] = "1"
        else:  # an untrusted call is untrusted, whatever a caller or a long-lived worker had set
            os.environ.pop(TRUST_ENV, None)

    def __exit__(self, *exc: object) -> None:
        if self.previous is None:
            os.environ.pop(TRUST_ENV, None)
        else:
            os.environ[TRUST_ENV] = self.previous


def _refuse_untrusted(spec: str, what: str) -> None:
    if not code_is_trusted():
        raise ValueError(
            f"policy {spec}: {what}, which runs code from the file; evaluate a weights-only checkpoint "
            "(dexbench train writes one in its run folder's policy/), or pass --trust-policy-code if "
            "you trust the file"
        )


def _regular_file(path: Path, spec: str) -> None:
    """Refuse a link, a FIFO, a device or a folder before anything reads or hashes it."""
    import stat

    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISLNK(mode) or not stat.S_ISREG(mode):
        kind = "a symbolic link" if stat.S_ISLNK(mode) else "not a regular file"
        raise ValueError(f"policy {spec}: {path} is {kind}; a policy's files are regular files")


def resolve_policy_spec(spec: str) -> str:
    """A policy folder (a checkpoint: ``model.zip`` with its card) as the path of its ``model.zip``; others as given."""
    path = Path(spec) if isinstance(spec, str) and spec and spec.isprintable() and len(spec) <= 1000 else None
    if path is None or not path.is_dir() or path.is_symlink():
        if path is not None and path.is_symlink():
            raise ValueError(f"--policy {spec}: a symbolic link; give the policy folder itself")
        return spec
    names = {p.name for p in path.iterdir()}
    if names != FOLDER_FILES:
        extra = sorted(names - FOLDER_FILES)
        why = f"it also holds {', '.join(extra[:3])}" if extra else "this one does not"
        raise ValueError(f"--policy {spec}: a policy folder holds exactly model.zip and {CARD_FILE}; {why}")
    for name in sorted(FOLDER_FILES):
        _regular_file(path / name, spec)
    return str(path / "model.zip")


def load_policy_factory(spec: str) -> PolicyFactory:
    """Resolve a policy spec (see the module doc) to a factory ``(obs_space, action_space, seed) -> Policy``."""
    if not isinstance(spec, str) or not spec or len(spec) > 1000 or not spec.isprintable():
        raise ValueError(f"policy spec must be a printable string of at most 1000 characters, got {spec!r:.80}")
    if spec in BUILTINS:
        return BUILTINS[spec]
    if spec.startswith("sb3:"):
        parts = spec.split(":", 2)
        if len(parts) != 3 or parts[1].upper() not in SB3_ALGORITHMS:
            raise ValueError(f"policy {spec!r}: use sb3:ALGO:path with ALGO one of {', '.join(SB3_ALGORITHMS)}")
        return _model_factory(Path(parts[2]), parts[1])
    if spec.endswith(".zip"):
        return _model_factory(Path(spec), None)
    if ":" in spec:
        return _import_factory(spec)
    raise ValueError(
        f"unknown policy {spec!r}: use one of {sorted(BUILTINS)}, 'module:factory', or a path to a model .zip"
    )


def _model_factory(path: Path, algorithm: str | None) -> PolicyFactory:
    _regular_file(path, str(path))
    if not path.is_file():
        raise FileNotFoundError(f"policy model not found: {path}")
    for name in ("vecnormalize.pkl", CARD_FILE):
        _regular_file(path.with_name(name), str(path))
    card = card_beside(path) if algorithm is None else None
    if card is not None:
        loader = policy_loader(card.loader)  # fail now if the card's loader is not installed
        if not getattr(loader, "weights_only", False):
            _refuse_untrusted(str(path), f"its card's loader {card.loader!r} unpickles the model")
        return _CardFactory(str(path), card.to_dict())
    _refuse_untrusted(str(path), "a Stable-Baselines3 zip (no policy card) is unpickled to load it")
    return _SB3Factory(str(path), algorithm)


def _import_factory(spec: str) -> PolicyFactory:
    module_name, _, attr = spec.partition(":")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError, ValueError) as err:
        raise ValueError(f"policy {spec!r}: cannot import {attr!r} from {module_name!r} ({err})") from err
    except Exception as err:  # noqa: BLE001 - a module failing at import is the user's policy's problem
        raise PolicyError(f"policy {spec!r}: importing {module_name!r} raised {type(err).__name__}: {err}") from err
    if not callable(factory) or isinstance(factory, type) and issubclass(factory, BaseException):
        raise ValueError(f"policy {spec!r}: {attr!r} is not a policy factory")
    return factory


def policy_loader(name: str) -> Callable[..., Policy]:
    """The loader a policy card names, from the ``dexbench.policy_loaders`` entry points."""
    from importlib.metadata import entry_points

    found = list(entry_points(group=LOADER_GROUP, name=name))
    if not found:
        known = sorted(ep.name for ep in entry_points(group=LOADER_GROUP))
        raise PolicyError(
            f"policy card loader {name!r} is not installed (installed {LOADER_GROUP}: {known}); "
            'install the package that trained the policy, e.g. pip install "dexbench[train]"'
        )
    try:
        return found[0].load()
    except ImportError as err:
        raise PolicyError(
            f'policy card loader {name!r} cannot be imported ({err}); pip install "dexbench[train]"'
        ) from err


def check_policy(policy: Any, spec: str) -> Policy:
    """``policy`` if it has callable ``act`` and ``reset``; a :class:`PolicyError` naming ``spec`` otherwise."""
    missing = [name for name in ("act", "reset") if not callable(getattr(policy, name, None))]
    if missing:
        raise PolicyError(f"policy {spec!r} gave a {type(policy).__name__}, not a policy (no {' or '.join(missing)}())")
    return policy


class _SB3Factory:
    """Picklable factory loading an SB3 model once per process."""

    _loaded: dict[tuple[str, str | None], SB3Policy] = {}

    def __init__(self, path: str, algorithm: str | None) -> None:
        self.path, self.algorithm = path, algorithm

    def __call__(self, observation_space: gym.Space, action_space: gym.Space, seed: int) -> Policy:
        key = (self.path, self.algorithm)
        if key not in self._loaded:
            self._loaded[key] = SB3Policy(Path(self.path), self.algorithm)
        return self._loaded[key]


class _CardFactory:
    """Picklable factory: a model loaded by its card's loader entry point, once per process."""

    _loaded: dict[str, Policy] = {}

    def __init__(self, path: str, card: dict[str, Any]) -> None:
        self.path, self.card = path, card

    def __call__(self, observation_space: gym.Space, action_space: gym.Space, seed: int) -> Policy:
        if self.path not in self._loaded:
            card = PolicyCard.from_dict(self.card)
            loaded = policy_loader(card.loader)(Path(self.path), card, observation_space, action_space)
            self._loaded[self.path] = check_policy(loaded, self.path)
        return self._loaded[self.path]


# ------------------------------------------------------------------------------------------ identity
def model_path(spec: str) -> Path | None:
    """The model file a spec names (``path.zip`` or ``sb3:ALGO:path``), else ``None``."""
    if spec.startswith("sb3:"):
        return Path(spec.split(":", 2)[-1])
    return Path(spec) if spec.endswith(".zip") else None


def code_files(module_name: str) -> list[Path]:
    """The files a factory's code may read: every regular file of its top-level package, else its module file.

    Source and data alike (weights it loads from its folder), not ``__pycache__``. A package with more than
    :data:`MAX_CODE_FILES` files or :data:`MAX_CODE_BYTES` bytes (a large library) counts only the module's own
    file.
    """
    module = sys.modules.get(module_name)
    if module is None:
        module = importlib.import_module(module_name)
    own = getattr(module, "__file__", None)
    if not own:
        return []
    top = sys.modules.get(module_name.split(".")[0])
    roots = list(getattr(top, "__path__", None) or [])
    if not roots:
        return [Path(own)]
    import stat

    files: list[Path] = []
    size = 0
    for folder, dirs, names in os.walk(roots[0]):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(names):
            path = Path(folder) / name
            mode = os.lstat(path)
            if stat.S_ISREG(mode.st_mode) and not name.endswith((".pyc", ".pyo")):
                files.append(path)
                size += mode.st_size
        if len(files) > MAX_CODE_FILES or size > MAX_CODE_BYTES:
            return [Path(own)]
    return files


def policy_files(spec: str) -> list[Path]:
    """The files a policy spec reads: a model file with its card and ``vecnormalize.pkl``, or a factory's code."""
    if spec in BUILTINS:
        return []
    path = model_path(spec)
    if path is not None:
        names = ("vecnormalize.pkl",) if spec.startswith("sb3:") else ("vecnormalize.pkl", CARD_FILE)
        return [f for f in (path, *(path.with_name(n) for n in names)) if f.is_file()]
    return code_files(spec.partition(":")[0])


def files_sha256(files: list[Path]) -> str:
    """sha256 over the names and contents of ``files`` (in order): what a re-run must find unchanged.

    Only regular files are read (a link or a special file such as ``/proc/self/pagemap`` is refused first).
    """
    digest = hashlib.sha256()
    for path in files:
        _regular_file(Path(path), str(path))
        digest.update(f"{path.name}\0".encode())
        with path.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                digest.update(chunk)
        digest.update(b"\0")
    return digest.hexdigest()


def model_sha256(spec: str) -> str | None:
    """sha256 of a model-file policy's model file (``None`` for built-ins and factories)."""
    path = model_path(spec)
    return files_sha256([path]) if path is not None and path.is_file() else None
