"""Input checks shared by every public function.

Errors name the argument and the expected shape or range, so that a user
sees at once what to fix.
"""

from __future__ import annotations

import math

import numpy as np

_isfinite = math.isfinite


def as_array(value, name: str, shape: tuple[int | None, ...], *, allow_batch: bool = False) -> np.ndarray:
    """Return ``value`` as a finite float array of the given shape.

    Parameters
    ----------
    value : array_like
        The user's input.
    name : str
        The argument's name, used in the error message.
    shape : tuple of int or None
        Expected shape; ``None`` matches any length along that axis.
    allow_batch : bool
        If true, one extra leading batch axis is accepted.

    Raises
    ------
    ValueError
        If the shape does not match or any entry is NaN or infinite.
    """
    # Fast path: a float array of exactly the expected shape whose sum is finite
    # (the sum of finite floats is finite unless it overflows; then check fully).
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == shape:
        if _isfinite(value.sum()):
            return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {_fmt(shape)}; got {value!r}") from exc
    ok = _shape_matches(arr.shape, shape)
    if not ok and allow_batch:
        ok = arr.ndim == len(shape) + 1 and _shape_matches(arr.shape[1:], shape)
    if not ok:
        expected = _fmt(shape) + (f" or (N, {_fmt(shape)[1:-1]})" if allow_batch else "")
        raise ValueError(f"{name} must have shape {expected}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))
        raise ValueError(f"{name} must be finite; non-finite entries at index {bad[0].tolist()}")
    return arr


def as_vector(value, name: str, n: int) -> np.ndarray:
    """Return ``value`` as a finite float vector of length ``n`` (see :func:`as_array`)."""
    return as_array(value, name, (n,))


def check_positive(value: float, name: str, *, strict: bool = True) -> float:
    """Check a scalar is finite and positive (or non-negative if ``strict`` is false)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number; got {value!r}") from exc
    if not np.isfinite(v) or (v <= 0 if strict else v < 0):
        rng = "> 0" if strict else ">= 0"
        raise ValueError(f"{name} must be finite and {rng}; got {value!r}")
    return v


def check_range(value: float, name: str, low: float, high: float) -> float:
    """Check ``low <= value <= high``."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number in [{low}, {high}]; got {value!r}") from exc
    if not np.isfinite(v) or v < low or v > high:
        raise ValueError(f"{name} must be in [{low}, {high}]; got {value!r}")
    return v


def _shape_matches(actual: tuple[int, ...], expected: tuple[int | None, ...]) -> bool:
    if len(actual) != len(expected):
        return False
    return all(e is None or a == e for a, e in zip(actual, expected))


def _fmt(shape: tuple[int | None, ...]) -> str:
    inner = ", ".join("N" if s is None else str(s) for s in shape)
    if len(shape) == 1:
        inner += ","
    return f"({inner})"
