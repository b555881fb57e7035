"""Gain tables as CasADi interpolants: over a grid, or over the phase theta (one lookup per sample)."""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["grid_table", "phase_table"]


def grid_table(grid: np.ndarray, values: np.ndarray, name: str) -> ca.Function:
    """CasADi function x -> values(x) (a matrix) by linear interpolation on an increasing grid.

    ``values`` is (N,), (N, r) or (N, r, c) at the N grid points; x is clamped
    to the grid's range. A uniform grid is looked up in O(1).

    Parameters
    ----------
    grid : (N,) array
        Increasing grid.
    values : (N,), (N, r) or (N, r, c) array
        The table.
    name : str
        Name of the CasADi function.

    Returns
    -------
    casadi.Function
        ``x -> (r, c)`` matrix.
    """
    grid = np.asarray(grid, dtype=float)
    vals = np.asarray(values, dtype=float)
    r, c = (vals.shape[1:] + (1, 1))[:2]
    # per grid point, the matrix in column-major order (CasADi's), grid points outermost
    flat = vals.reshape(len(grid), r, c).transpose(0, 2, 1).ravel()
    uniform = len(grid) > 1 and bool(np.allclose(np.diff(grid), grid[1] - grid[0], rtol=1e-9, atol=0))
    # CasADi's lookup modes: "exact" is the closed-form index of an equidistant grid (O(1)); "linear" is a
    # search loop and "binary" (its default above 100 points) a bisection, both O(N) or O(log N) per lookup
    interp = ca.interpolant(name, "linear", [grid], flat, {"lookup_mode": ["exact"]} if uniform else {})
    x = ca.SX.sym("x")
    xc = ca.fmin(ca.fmax(x, float(grid[0])), float(grid[-1]))
    return ca.Function(name, [x], [ca.reshape(interp(xc), r, c)])


def phase_table(orbit, t: np.ndarray, values: np.ndarray, name: str) -> ca.Function:
    """CasADi function theta -> values(s(theta)) by linear interpolation in theta.

    ``values`` (N, ...) are given at the nominal times ``t``; theta is clamped
    to the step [theta-, theta+].

    Parameters
    ----------
    orbit : NominalOrbit
        The orbit (theta*(t)).
    t : (N,) array
        Nominal times (s) of the table's rows.
    values : (N,), (N, r) or (N, r, c) array
        The table.
    name : str
        Name of the CasADi function.

    Returns
    -------
    casadi.Function
        ``theta -> (r, c)`` matrix.
    """
    theta = orbit.theta_at(t)
    order = np.argsort(theta)
    return grid_table(theta[order], np.asarray(values, dtype=float)[order], name)
