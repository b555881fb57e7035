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
    """Bernstein basis [C(M,k) s^k (1-s)^(M-k)]_{k=0..M} as a list (NumPy or CasADi)."""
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
    """First derivative d/ds of the Bézier polynomials (same shapes as :func:`bezier`)."""
    rows, cols = _rows(alpha)
    M = cols - 1
    if M == 0:
        return 0 * bezier(alpha, s)
    diff = M * (alpha[:, 1:] - alpha[:, :-1])
    return bezier(diff, s)


def bezier_dss(alpha, s):
    """Second derivative d^2/ds^2 of the Bézier polynomials (same shapes as :func:`bezier`)."""
    rows, cols = _rows(alpha)
    M = cols - 1
    if M <= 1:
        return 0 * bezier(alpha, s)
    diff2 = M * (M - 1) * (alpha[:, 2:] - 2 * alpha[:, 1:-1] + alpha[:, :-2])
    return bezier(diff2, s)
