"""The policy sandbox: a run's policy built from its spec, every call guarded, every action checked.

A policy that raises (even ``SystemExit``), returns a wrong shape, a non-numeric or non-finite action ends the
evaluation with a one-line :class:`~dexbench.eval.policy.PolicyError` naming it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from dexbench.eval.policy import Policy, PolicyError, check_policy, load_policy_factory
from dexbench.eval.protocol import policy_seed
from dexbench.eval.workers import LOAD_TIMEOUT_FACTOR, STEP_WATCH, StepTimeout

#: A policy as :func:`evaluate` takes it: a spec string (any ``jobs``) or a policy object (``jobs=1``).
PolicyLike = str | Policy


def policy_label(policy: PolicyLike) -> str:
    """How a run's policy is named in messages and results."""
    return policy if isinstance(policy, str) else f"<in-memory {type(policy).__name__}>"


def make_policy(policy: PolicyLike, env: Any, run: int, object_name: str) -> Policy:
    """The policy of one unit: a factory call for a spec, the object itself otherwise."""
    if not isinstance(policy, str):
        return check_policy(policy, policy_label(policy))
    factory = load_policy_factory(policy)
    made = guarded(
        policy, "its factory", factory, env.observation_space, env.action_space, policy_seed(run, object_name)
    )
    return check_policy(made, policy)


def guarded(label: str, what: str, fn: Callable[..., Any], *args: Any) -> Any:
    """Call a policy's code under the per-step time limit; anything it raises becomes a one-line PolicyError.

    Any exception, ``SystemExit`` and other ``BaseException`` subclasses included (Ctrl-C excepted), so a policy
    never ends the evaluation as if it had finished.
    """
    try:
        with STEP_WATCH.call(LOAD_TIMEOUT_FACTOR if what == "its factory" else 1.0):
            return fn(*args)
    except PolicyError:
        raise
    except StepTimeout:
        raise PolicyError(
            f"policy {label!r}: {what} took longer than {STEP_WATCH.limit:g} s (the per-step time "
            "limit, dexbench eval --step-timeout)"
        ) from None
    except KeyboardInterrupt:
        raise
    except BaseException as err:  # noqa: BLE001 - see the docstring
        text = _first_line(err)
        raise PolicyError(f"policy {label!r}: {what} raised {type(err).__name__}({text})") from None


def _first_line(err: BaseException) -> str:
    try:
        text = str(err)
    except Exception:  # noqa: BLE001 - an exception whose __str__ raises
        return ""
    return text.splitlines()[0][:200] if text else ""


def checked_action(label: str, action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as float64 clipped to the action space's [-1, 1]; refuse what is not a real, finite array.

    Refused: a wrong shape, complex or non-numeric values, values beyond float64 (``10**400``), NaN/inf (the
    benchmark's rule), and objects whose conversion raises. A finite value outside [-1, 1] is clipped here, as
    the env clips it, so a huge finite value (``1e308``) is never turned into an infinity by the float32 cast.
    """
    try:
        raw = np.asarray(action)
        if raw.dtype.kind == "c":
            raise PolicyError(f"policy {label!r} returned a complex action; actions are real numbers")
        if raw.dtype.kind not in "biuf":
            raw = np.asarray(action, dtype=np.float64)
        if raw.dtype.kind == "b":
            raise PolicyError(f"policy {label!r} returned a boolean action; actions are real numbers in [-1, 1]")
        values = raw.astype(np.float64)
    except PolicyError:
        raise
    except OverflowError:
        raise PolicyError(f"policy {label!r} returned action values too large for a float64") from None
    except (Exception, RecursionError) as err:  # noqa: BLE001 - a policy's __array__ may raise anything
        raise PolicyError(
            f"policy {label!r} returned a non-numeric action ({type(err).__name__}: {_first_line(err)})"
        ) from None
    if values.shape != shape:
        raise PolicyError(f"policy {label!r} returned an action of shape {values.shape}, expected {shape}")
    bad = np.flatnonzero(~np.isfinite(values.reshape(-1)))
    if bad.size:
        raise PolicyError(
            f"policy {label!r} returned non-finite action values (NaN/inf) at indices {bad.tolist()[:10]}"
        )
    return np.clip(values, -1.0, 1.0)


__all__ = ["PolicyLike", "checked_action", "guarded", "make_policy", "policy_label"]
