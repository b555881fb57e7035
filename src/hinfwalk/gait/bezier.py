"""Bézier polynomials of degree M (5 for the gait of section 5.2) and their exact derivatives.

b(s) = sum_k alpha_k C(M, k) s^k (1 - s)^(M - k), s in [0, 1] (the
polynomial extends smoothly outside). Every function works on NumPy arrays
and on CasADi expressions alike (only arithmetic is used), so the same code
defines the gait numerically and symbolically.

``alpha`` has shape (rows, M + 1): row i is one polynomial, column k its
coefficient k.
"""

from __future__ import annotations

from math import comb

import numpy as np

__all__ = ["bezier", "bezier_ds", "bezier_dss", "bernstein"]


def bernstein(M: int, s):
    """Bernstein basis [C(M,k) s^k (1-s)^(M-k)]_{k=0..M} as a list (NumPy or CasADi).

    Parameters
    ----------
    M : int
        Degree.
    s : float, ndarray or CasADi expression
        The polynomial's argument (in [0, 1] on the step).

    Returns
    -------
    list
        M + 1 terms, each of the type and shape of ``s``.
    """
    return [comb(M, k) * s**k * (1 - s) ** (M - k) for k in range(M + 1)]


def _rows(alpha):
    return alpha.shape[0], alpha.shape[1]


def bezier(alpha, s):
    """Value of the Bézier polynomials at ``s``.

    Parameters
    ----------
    alpha : ndarray or CasADi matrix, (rows, M + 1)
    s : float, ndarray (N,) or CasADi scalar

    Returns
    -------
    ndarray (rows,) for scalar s, (N, rows) for an array of s; CasADi column for symbolic s.
    """
    rows, cols = _rows(alpha)
    basis = bernstein(cols - 1, s)
    if isinstance(alpha, np.ndarray) and np.ndim(s) > 0:
        return np.stack(basis, axis=-1) @ alpha.T
    out = 0
    for k in range(cols):
        out = out + alpha[:, k] * basis[k]
    return out


def bezier_ds(alpha, s):
    """First derivative d/ds of the Bézier polynomials (same shapes as :func:`bezier`).

    Parameters
    ----------
    alpha : ndarray or CasADi matrix, (rows, M + 1)
        Coefficients, one polynomial per row.
    s : float, ndarray (N,) or CasADi scalar
        The argument.

    Returns
    -------
    As for :func:`bezier`.
    """
    rows, cols = _rows(alpha)
    M = cols - 1
    if M == 0:
        return 0 * bezier(alpha, s)
    diff = M * (alpha[:, 1:] - alpha[:, :-1])
    return bezier(diff, s)


def bezier_dss(alpha, s):
    """Second derivative d^2/ds^2 of the Bézier polynomials (same shapes as :func:`bezier`).

    Parameters
    ----------
    alpha : ndarray or CasADi matrix, (rows, M + 1)
        Coefficients, one polynomial per row.
    s : float, ndarray (N,) or CasADi scalar
        The argument.

    Returns
    -------
    As for :func:`bezier`.
    """
    rows, cols = _rows(alpha)
    M = cols - 1
    if M <= 1:
        return 0 * bezier(alpha, s)
    diff2 = M * (M - 1) * (alpha[:, 2:] - 2 * alpha[:, 1:-1] + alpha[:, :-2])
    return bezier(diff2, s)


def constraint_profile(alpha, s):
    """Virtual-constraint polynomials and their s-derivatives, extended beyond [0, 1].

    Inside [0, 1] this is the Bézier polynomial. Outside, a degree-5
    polynomial extrapolates wildly (its high derivatives are large), which
    matters when the ground is lower or higher than planned and the step
    ends at s > 1 (or starts at s < 0): there the profile continues as the
    second-order Taylor polynomial at the end point, so that b, b' and b'' are
    continuous and b'' is constant outside.

    Returns
    -------
    (b, b_s, b_ss) with the shapes of :func:`bezier`.
    """
    b = bezier(alpha, s)
    bs = bezier_ds(alpha, s)
    bss = bezier_dss(alpha, s)
    numeric = isinstance(alpha, np.ndarray) and not hasattr(s, "is_symbolic") and not _is_casadi(s)
    ends = []
    for s0 in (0.0, 1.0):
        b0, b1, b2 = bezier(alpha, s0), bezier_ds(alpha, s0), bezier_dss(alpha, s0)
        d = s - s0
        if numeric and np.ndim(s) > 0:
            d = np.asarray(d)[:, None]
        ends.append((b0 + b1 * d + 0.5 * b2 * d**2, b1 + b2 * d, b2 + 0 * d))
    if numeric:
        s_arr = np.asarray(s)
        hi = (s_arr > 1.0)[..., None] if np.ndim(s) > 0 else s_arr > 1.0
        lo = (s_arr < 0.0)[..., None] if np.ndim(s) > 0 else s_arr < 0.0
        return tuple(np.where(hi, e1, np.where(lo, e0, inner)) for inner, e0, e1 in zip((b, bs, bss), ends[0], ends[1]))
    import casadi as ca

    return tuple(
        ca.if_else(s > 1.0, e1, ca.if_else(s < 0.0, e0, inner)) for inner, e0, e1 in zip((b, bs, bss), ends[0], ends[1])
    )


def _is_casadi(x) -> bool:
    return type(x).__module__.startswith("casadi")
