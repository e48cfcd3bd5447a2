"""Checks of user arguments, shared by every module: each failure names the value and what was expected."""

from __future__ import annotations

import math

import numpy as np

from fokker_planck.errors import InvalidParameterError, InvalidTypeError

__all__ = ["real", "integer", "float_array", "finite_array", "function"]


def real(name: str, value, *, minimum: float | None = None, strict: bool = False) -> float:
    """A finite real number, optionally ≥ ``minimum`` (> when ``strict``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidTypeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InvalidParameterError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (v <= minimum if strict else v < minimum):
        raise InvalidParameterError(f"{name} must be {'>' if strict else '>='} {minimum:g}, got {value!r}")
    return v


def integer(name: str, value, *, minimum: int | None = None) -> int:
    """An integer (not a bool), optionally ≥ ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidTypeError(f"{name} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise InvalidParameterError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def float_array(name: str, value) -> np.ndarray:
    """``value`` as a float array (any shape and values); a string or anything not numbers is refused."""
    if isinstance(value, (str, bytes)):
        raise InvalidTypeError(f"{name} must be an array of real numbers, got {value!r}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(f"{name} must be an array of real numbers, got {value!r}") from exc


def function(name: str, value, *, optional: bool = False):
    """A callable (or None when ``optional``)."""
    if not (callable(value) or (optional and value is None)):
        what = "a function or None" if optional else "a function"
        raise InvalidTypeError(f"{name} must be {what}, got {value!r}")
    return value


def finite_array(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """A float array of finite values, optionally of a given shape."""
    arr = float_array(name, value)
    if shape is not None and arr.shape != shape:
        raise InvalidTypeError(f"{name} must have shape {shape}, got shape {arr.shape}: {value!r}")
    # (a few numbers, as for vectors and 3 × 3 matrices: plain Python, cheaper than numpy's first calls in a fresh process)
    finite = all(map(math.isfinite, arr.ravel().tolist())) if arr.size <= 27 else bool(np.all(np.isfinite(arr)))
    if not finite:
        raise InvalidParameterError(f"{name} must be finite, got {value!r}")
    return arr
