"""Symbolic explicit Runge-Kutta steps (Dormand-Prince 5(4)) for compiled simulators.

The simulator integrates the swing phase with the fifth-order Dormand-Prince
formula and uses the embedded fourth-order solution as an error estimate:
a sample whose scaled error exceeds 1 is integrated again with twice as many
substeps (see :mod:`hinfwalk.sim.simulator`). Writing the step symbolically
lets CasADi compile a whole controller sample, plant integration included,
into one C function.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["dopri5_step", "integrate_fixed", "DOPRI5_ORDER"]

DOPRI5_ORDER = 5

_C = [0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0]
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
_B5 = [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0]
_B4 = [5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40]
_E = [b5 - b4 for b5, b4 in zip(_B5, _B4)]


def dopri5_step(f, t, x, h, *, rtol: float, atol: float):
    """One Dormand-Prince 5(4) step of ``dx/dt = f(t, x)``.

    Parameters
    ----------
    f : callable
        ``f(t, x)`` returning a CasADi expression of the shape of ``x``.
    t, x, h : CasADi expressions
        Time (s), state and step (s).
    rtol, atol : float
        Tolerances used to scale the error estimate.

    Returns
    -------
    x_next : expression
        Fifth-order solution at ``t + h``.
    err : expression (scalar)
        Max-norm of the embedded error estimate scaled by ``atol + rtol |x|``;
        a value <= 1 means the step meets the tolerance.
    """
    k = []
    for i in range(7):
        xi = x
        for j, a in enumerate(_A[i]):
            if a != 0.0:
                xi = xi + h * a * k[j]
        k.append(f(t + _C[i] * h, xi))
    x_next = x
    for b, ki in zip(_B5, k):
        if b != 0.0:
            x_next = x_next + h * b * ki
    e = 0
    for c, ki in zip(_E, k):
        if c != 0.0:
            e = e + h * c * ki
    scale = atol + rtol * ca.fmax(ca.fabs(x), ca.fabs(x_next))
    err = ca.mmax(ca.fabs(e) / scale)
    return x_next, err


def integrate_fixed(f, t, x, h, n_sub: int, *, rtol: float, atol: float):
    """Integrate over ``[t, t + h]`` with ``n_sub`` equal Dormand-Prince steps.

    Returns the final state and the largest scaled error estimate of the substeps.

    Parameters
    ----------
    f : callable
        ``f(t, x)`` returning a CasADi expression of the shape of ``x``.
    t, x, h : CasADi expressions
        Start time (s), state and interval length (s).
    n_sub : int
        Number of substeps.
    rtol, atol : float
        Tolerances used to scale the error estimate.

    Returns
    -------
    x_end : CasADi expression
    error : CasADi scalar
    """
    dt = h / n_sub
    err = 0
    for i in range(n_sub):
        x, e = dopri5_step(f, t + i * dt, x, dt, rtol=rtol, atol=atol)
        err = ca.fmax(err, e)
    return x, err
