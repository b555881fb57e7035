"""Piecewise cubic Hermite interpolation without importing scipy.interpolate.

Importing :mod:`scipy.interpolate` costs about 0.3-0.6 s (it pulls scipy.optimize and
scipy.special), which every CLI start and every worker process would pay just to evaluate
the gait's and the Riccati solution's splines. :class:`CubicHermite` builds the same
piecewise polynomial as :class:`scipy.interpolate.CubicHermiteSpline` (power basis in the
local coordinate, same coefficient formulas) and evaluates it in the same order of floating
point operations, so its values are the same to the last bit (tested against scipy).
"""

from __future__ import annotations

import numpy as np

_COEFFICIENTS = 4  # a cubic: four power-basis coefficients per interval


class CubicHermite:
    r"""Cubic Hermite interpolant of ``y`` with slopes ``dydx`` at strictly increasing ``x`` (along axis 0).

    On :math:`[x_i, x_{i+1}]`, with :math:`s = x - x_i` and :math:`h = x_{i+1} - x_i`,

    .. math::

        p(x) = y_i + y'_i s + \left(\frac{m - y'_i}{h} - t\right) s^2 + \frac{t}{h} s^3,
        \qquad m = \frac{y_{i+1} - y_i}{h},\quad t = \frac{y'_i + y'_{i+1} - 2m}{h}.

    Outside ``[x[0], x[-1]]`` the end polynomials are extrapolated; NaN gives NaN.

    Parameters
    ----------
    x : (N,) array_like
        Strictly increasing breakpoints, N >= 2.
    y : (N, ...) array_like
        Values at the breakpoints.
    dydx : (N, ...) array_like
        Derivatives at the breakpoints, same shape as ``y``.
    """

    def __init__(self, x, y, dydx) -> None:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        dydx = np.asarray(dydx, dtype=float)
        if x.ndim != 1 or x.size < 2:
            raise ValueError(f"x must be one-dimensional with at least 2 points, got shape {x.shape}")
        if y.shape[:1] != x.shape or dydx.shape != y.shape:
            raise ValueError(f"y {y.shape} and dydx {dydx.shape} must both have {x.size} rows (one per x)")
        dx = np.diff(x)
        if not np.all(dx > 0):
            raise ValueError("x must be strictly increasing")
        dxr = dx.reshape((dx.size,) + (1,) * (y.ndim - 1))
        slope = np.diff(y, axis=0) / dxr
        t = (dydx[:-1] + dydx[1:] - 2 * slope) / dxr
        c = np.empty((_COEFFICIENTS, x.size - 1) + y.shape[1:])
        c[0] = t / dxr
        c[1] = (slope - dydx[:-1]) / dxr - t
        c[2] = dydx[:-1]
        c[3] = y[:-1]
        self.x = x
        self.c = c  # power-basis coefficients, highest degree first: (degree + 1, N - 1, ...)

    @classmethod
    def _from_coefficients(cls, c: np.ndarray, x: np.ndarray) -> CubicHermite:
        self = cls.__new__(cls)
        self.x, self.c = x, c
        return self

    def derivative(self) -> CubicHermite:
        """The first derivative, a piecewise quadratic on the same breakpoints.

        Returns
        -------
        CubicHermite
            Evaluates ``dp/dx`` (its coefficients are the cubic's times 3, 2, 1).
        """
        k = self.c.shape[0]
        factor = np.arange(k - 1, 0, -1, dtype=float).reshape((k - 1,) + (1,) * (self.c.ndim - 1))
        return CubicHermite._from_coefficients(self.c[:-1] * factor, self.x)

    def __call__(self, xv) -> np.ndarray:
        """Values at ``xv``.

        Parameters
        ----------
        xv : float or array_like
            Evaluation points (any shape).

        Returns
        -------
        ndarray
            Shape ``np.shape(xv) + y.shape[1:]``.
        """
        xv = np.asarray(xv, dtype=float)
        flat = xv.ravel()
        x, c = self.x, self.c
        # interval i with x[i] <= xv < x[i+1]; the last one is closed on the right; ends extrapolate
        idx = np.clip(np.searchsorted(x, flat, side="right") - 1, 0, x.size - 2)
        s = (flat - x[idx]).reshape((flat.size,) + (1,) * (c.ndim - 2))
        # same sum and order as scipy's evaluation: sum_k c[deg - k] s^k, with s^k built by repeated products
        res = 0.0 + c[-1][idx]
        z = s
        for row in range(c.shape[0] - 2, -1, -1):
            res = res + c[row][idx] * z
            if row:
                z = z * s
        res = np.where(np.isnan(s), np.nan, res)
        return res.reshape(xv.shape + c.shape[2:])
