"""Time-dependent matrix coefficients of the Riccati equations.

Every matrix input (``A``, ``Q``, ``S``, ``B1``, ``B2``, ``C1``, ``C2``) can be

* a constant 2-D array,
* a callable ``t -> 2-D array`` (``t`` in seconds, called with a float),
* a sampled pair ``(t_samples, values)`` with ``t_samples`` of shape ``(N,)``
  (strictly increasing, covering ``[0, period]``) and ``values`` of shape
  ``(N, r, c)``; it is interpolated by :class:`scipy.interpolate.CubicSpline`
  along ``axis=0``.

Internally each input becomes a :class:`Coefficient` that evaluates a whole
array of times at once (``eval``) and caches recent evaluations, so that a
bisection on ``gamma`` evaluates user callables only once per time point.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cached_property

import numpy as np

from hinfwalk._validation import as_array

from .._io import reraise_interrupt

__all__ = ["Coefficient", "as_coefficient", "Constant", "Combined", "Reversed"]

_CACHE_SIZE = 8


class Coefficient:
    """A matrix-valued function of time, evaluated on arrays of times.

    Attributes
    ----------
    name : str
        Argument name used in error messages.
    shape : tuple of int
        Shape ``(r, c)`` of the value at one time.
    constant : bool
        True if the value does not depend on time.
    """

    name: str
    shape: tuple[int, int]
    constant: bool = False

    def __init__(self) -> None:
        self._cache: list[tuple[np.ndarray, np.ndarray]] = []

    def eval(self, ts: np.ndarray) -> np.ndarray:
        """Values at the times ``ts`` (any shape ``s``); returns shape ``s + (r, c)``."""
        ts = np.asarray(ts, dtype=float)
        for key, val in self._cache:
            if key.shape == ts.shape and np.array_equal(key, ts):
                return val
        val = self._eval(ts.reshape(-1)).reshape(ts.shape + self.shape)
        val.setflags(write=False)
        self._cache.append((ts.copy(), val))
        if len(self._cache) > _CACHE_SIZE:
            self._cache.pop(0)
        return val

    def eval1(self, t: float) -> np.ndarray:
        """Value at one time ``t`` (shape ``(r, c)``); not cached."""
        return self._eval(np.array([float(t)]))[0]

    def _eval(self, ts: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class Constant(Coefficient):
    """A constant matrix."""

    constant = True

    def __init__(self, value: np.ndarray, name: str) -> None:
        super().__init__()
        self.value = np.array(value, dtype=float)
        self.value.setflags(write=False)
        self.name = name
        self.shape = self.value.shape

    def _eval(self, ts):
        return np.broadcast_to(self.value, ts.shape + self.shape).copy()

    def eval1(self, t):
        return self.value


class _Callable(Coefficient):
    def __init__(self, fn: Callable, name: str, shape: tuple) -> None:
        super().__init__()
        self.fn = fn
        self.name = name
        self.shape = shape

    def _call(self, t: float) -> np.ndarray:
        return as_array(self.fn(float(t)), f"{self.name}(t={float(t):.6g})", self.shape)

    def _eval(self, ts):
        out = np.empty(ts.shape + self.shape)
        fn, shape = self.fn, self.shape
        for i, t in enumerate(ts):
            v = np.asarray(fn(float(t)), dtype=float)
            if v.shape != shape:
                self._call(t)  # raises the ValueError naming the argument and shape
            out[i] = v
        if not np.all(np.isfinite(out)):
            self._call(ts[int(np.argmax(~np.all(np.isfinite(out), axis=(-2, -1))))])  # raises
        return out

    def eval1(self, t):
        return self._call(t)


class _Spline(Coefficient):
    def __init__(self, t: np.ndarray, values: np.ndarray, name: str) -> None:
        super().__init__()
        self.t = np.array(t, copy=True)  # copies: the spline is built later, from these
        self.values = np.array(values, copy=True)
        self.name = name
        self.shape = values.shape[1:]

    @cached_property
    def spline(self):
        """The cubic spline through ``(t, values)``, built on first use (scipy.interpolate costs ~0.6 s to import)."""
        from scipy.interpolate import CubicSpline

        return CubicSpline(self.t, self.values, axis=0)

    def __getstate__(self):
        # a stored design holds the data, not the spline: loading it does not import scipy.interpolate
        state = dict(self.__dict__)
        state.pop("spline", None)
        return state

    def _eval(self, ts):
        return np.asarray(self.spline(ts), dtype=float)


class Combined(Coefficient):
    """``fn(*(p.eval(ts) for p in parts))`` with ``fn`` acting on stacked arrays."""

    def __init__(self, fn: Callable, parts: Sequence[Coefficient], name: str, shape: tuple) -> None:
        super().__init__()
        self.fn = fn
        self.parts = tuple(parts)
        self.name = name
        self.shape = tuple(shape)
        self.constant = all(p.constant for p in self.parts)

    def _eval(self, ts):
        return np.asarray(self.fn(*(p.eval(ts) for p in self.parts)), dtype=float)

    def eval1(self, t):
        return np.asarray(self.fn(*(p.eval1(t)[None] for p in self.parts))[0], dtype=float)


class Reversed(Coefficient):
    """``parent(period - tau)`` (transposed if ``transpose``): the time reversal ``t -> T - t``."""

    def __init__(self, parent: Coefficient, period: float, transpose: bool = False) -> None:
        super().__init__()
        self.parent = parent
        self.period = float(period)
        self.transpose = transpose
        self.name = parent.name
        self.shape = parent.shape[::-1] if transpose else parent.shape
        self.constant = parent.constant

    def _eval(self, ts):
        val = self.parent.eval(self.period - ts)
        return np.swapaxes(val, -1, -2).copy() if self.transpose else np.array(val)

    def eval1(self, t):
        val = self.parent.eval1(self.period - float(t))
        return val.T if self.transpose else val


def _is_sampled_pair(value) -> bool:
    if not isinstance(value, (tuple, list)) or len(value) != 2 or callable(value):
        return False
    try:
        return np.ndim(value[0]) == 1 and np.ndim(value[1]) == 3
    except Exception as exc:  # ragged nested sequences
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        return False


def _fmt_shape(shape) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"


def as_coefficient(value, name: str, shape: tuple[int | None, int | None], period: float) -> Coefficient:
    """Validate one matrix input and wrap it as a :class:`Coefficient`.

    Parameters
    ----------
    value : array_like, callable or (array_like, array_like)
        Constant matrix, callable ``t -> matrix`` or sampled pair
        ``(t_samples (N,), values (N, r, c))``.
    name : str
        Argument name for error messages.
    shape : tuple of (int or None)
        Expected shape ``(r, c)``; ``None`` matches any size.
    period : float
        Period in seconds; sampled inputs must cover ``[0, period]``.

    Returns
    -------
    Coefficient

    Raises
    ------
    ValueError
        On a wrong shape, non-finite entries, or samples that are not strictly
        increasing or do not cover ``[0, period]``.
    """
    if isinstance(value, Coefficient):
        _check_shape(value.shape, shape, name)
        return value
    if callable(value):
        try:
            v0 = value(0.0)
        except Exception as exc:  # the user's function failed
            reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
            raise ValueError(f"{name}(t) could not be evaluated at t = 0: {exc}") from exc
        v0 = as_array(v0, f"{name}(t=0)", shape)
        return _Callable(value, name, v0.shape)
    if _is_sampled_pair(value):
        ts = as_array(value[0], f"{name} sample times", (None,))
        vals = as_array(value[1], f"{name} sample values", (ts.shape[0],) + tuple(shape))
        if ts.shape[0] < 2:
            raise ValueError(f"{name} sample times must contain at least 2 points; got {ts.shape[0]}")
        if np.any(np.diff(ts) <= 0):
            raise ValueError(f"{name} sample times must be strictly increasing")
        slack = 1e-9 * period
        if ts[0] > slack or ts[-1] < period - slack:
            raise ValueError(
                f"{name} sample times must cover [0, period] = [0, {period:g}] s; got [{ts[0]:g}, {ts[-1]:g}]"
            )
        return _Spline(ts, vals, name)
    arr = as_array(value, name, shape)
    return Constant(arr, name)


def _check_shape(actual, expected, name):
    if len(actual) != len(expected) or any(e is not None and a != e for a, e in zip(actual, expected)):
        raise ValueError(f"{name} must have shape {_fmt_shape(expected)}; got shape {tuple(actual)}")
