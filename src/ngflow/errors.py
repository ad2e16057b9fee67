"""Typed exceptions and the table of solver messages, in one place."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["NgflowError", "InputError", "ConvergenceError", "MESSAGES", "check_real", "check_int", "check_bool",
           "check_choice"]


class NgflowError(Exception):
    """Base class of every error ngflow raises on purpose."""


class InputError(NgflowError, ValueError):
    """A parameter is outside its allowed range; the message names it and the range."""


class ConvergenceError(NgflowError, RuntimeError):
    """Raised only where a caller asked for it (``result.raise_for_status()``)."""


#: Every message a solver can put in ``result.message``, keyed by status code.
MESSAGES = {
    0: "converged: drive matched to the requested tolerance",
    1: "solved: the stress field is prescribed, a single linear solve",
    2: "no convergence: the wall-stress iteration hit its iteration limit",
    3: "no convergence: the linear solve produced non-finite values",
    4: "no convergence: the drive residual stalled above the tolerance",
    5: "no flow: the friction is below mu_s everywhere, so the fluidity vanishes (no longer returned: a static "
       "case is an answer, status 6)",
    6: "static: the friction is at or below mu_s everywhere, so the material does not flow (g = 0 and v = 0 "
       "exactly)",
    7: "failed the post-solve self-check, so no answer is returned",
    # the dynamic form and transients (issue 10)
    20: "at rest: below the size-dependent flow threshold of the dynamic form, g = 0 is the only stable steady "
        "state (g = 0 and v = 0 exactly)",
    21: "no convergence: Newton's method and its pseudo-transient continuation failed on the fluidity equation",
    22: "solved: the stress field is prescribed; Newton's method converged on the fluidity equation",
    23: "integrated to the final time",
    24: "stopped: steady state reached (every rate below the requested tolerance)",
    25: "no convergence: the time step fell below its minimum (Newton failed or the error could not be controlled)",
    26: "stopped: the step limit was reached before the final time",
    27: "stopped by an observer",
    # finite elements (ngflow.fem)
    30: "no convergence: the preconditioned conjugate-gradient solve hit its iteration limit above the tolerance",
    31: "converged: Newton's method on velocity, pressure and fluidity reached the tolerance",
    32: "no convergence: Newton's method on the coupled flow hit its iteration limit",
    33: "no convergence: the Newton step found no decrease of the residual (line search failed)",
    34: "no convergence: the initial-state search found no wall stress matching the wall velocity",
    35: "converged: pseudo-transient Newton on the azimuthal angular velocity and the fluidity reached the "
        "tolerance",
    36: "no convergence: pseudo-transient Newton on the azimuthal flow hit its iteration limit",
    37: "no convergence: the pseudo-transient Newton step found no decrease of the residual",
}


def check_real(name: str, value: Any, *, low: float | None = None, high: float | None = None,
               low_open: bool = True, high_open: bool = True) -> float:
    """Return ``value`` as a float, or raise :class:`InputError` naming ``name`` and the range."""
    if (type(value) is float and value - value == 0.0      # a finite float within the range: as it is
            and (low is None or (value > low if low_open else value >= low))
            and (high is None or (value < high if high_open else value <= high))):
        return value
    if isinstance(value, (bool, str, bytes)):   # a string is text, not a number: '50' is refused, not parsed
        raise InputError(f"{name} must be a real number {_range_text(low, high, low_open, high_open)}, "
                         f"got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a real number {_range_text(low, high, low_open, high_open)}, "
                         f"got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be a finite number {_range_text(low, high, low_open, high_open)}, "
                         f"got {value!r}")
    if ((low is not None and (x <= low if low_open else x < low))
            or (high is not None and (x >= high if high_open else x > high))):
        raise InputError(f"{name} must be {_range_text(low, high, low_open, high_open)}, got {x:g}")
    return x


def check_int(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> int:
    """Return ``value`` as an ``int`` (Python or NumPy integer, never a bool, float or string), or raise
    :class:`InputError` naming ``name`` and the allowed range ``low <= value <= high``."""
    if type(value) is int and (low is None or value >= low) and (high is None or value <= high):
        return value   # a plain int within the range: as it is (the message below is built only when needed)
    import numbers

    if low is not None and high is not None:
        rng = f"in [{low}, {high}]"
    elif low is not None:
        rng = f">= {low}"
    elif high is not None:
        rng = f"<= {high}"
    else:
        rng = "(any integer)"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name} must be an integer {rng}, got {value!r}")
    n = int(value)
    if (low is not None and n < low) or (high is not None and n > high):
        raise InputError(f"{name} must be an integer {rng}, got {n}")
    return n


def check_bool(name: str, value: Any) -> bool:
    """Return ``value`` if it is a boolean (Python or NumPy; never a string such as ``"false"`` or a number),
    or raise :class:`InputError` naming ``name``."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise InputError(f"{name} must be true or false (a boolean, not a string or a number), got {value!r}")


def check_choice(name: str, value: Any, allowed) -> Any:
    """Raise :class:`InputError` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        names = ", ".join(repr(a) for a in allowed)
        raise InputError(f"{name} must be one of {names}, got {value!r}")
    return value


def _range_text(low, high, low_open, high_open) -> str:
    if low is None and high is None:
        return "(any finite value)"
    if high is None:
        return f"{'>' if low_open else '>='} {low:g}"
    if low is None:
        return f"{'<' if high_open else '<='} {high:g}"
    return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
