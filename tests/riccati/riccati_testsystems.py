"""Test systems and independent reference computations for hinfwalk.riccati tests."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sl


def random_lti(seed: int, n: int, m_w: int = 2, m_u: int = 2, p: int | None = None):
    """Random (generically stabilizable and detectable) LTI data A, B1, B2, C1."""
    rng = np.random.default_rng(seed)
    p = n if p is None else p
    A = rng.standard_normal((n, n))
    B1 = rng.standard_normal((n, m_w))
    B2 = rng.standard_normal((n, m_u))
    C1 = rng.standard_normal((p, n))
    return A, B1, B2, C1


def are_stabilizing_solution(A, Q, S):
    """Stabilizing solution of A^T X + X A + Q + X S X = 0 via the ordered real Schur form of the
    Hamiltonian [[A, S], [-Q, -A^T]]; None if it does not exist or is not positive definite."""
    n = A.shape[0]
    H = np.block([[A, S], [-Q, -A.T]])
    ev = np.linalg.eigvals(H)
    if np.min(np.abs(ev.real)) < 1e-9 * max(1.0, np.max(np.abs(ev))):
        return None  # eigenvalues on the imaginary axis
    _, Z, sdim = sl.schur(H, output="real", sort="lhp")
    if sdim != n:
        return None
    U11, U21 = Z[:n, :n], Z[n:, :n]
    if np.linalg.cond(U11) > 1e12:
        return None
    X = U21 @ np.linalg.inv(U11)
    X = 0.5 * (X + X.T)
    if np.linalg.eigvalsh(X)[0] <= 0:
        return None
    return X


def hinf_are_feasible(A, B1, B2, C1, eps, gamma) -> bool:
    Q = C1.T @ C1 + eps * np.eye(A.shape[0])
    S = B1 @ B1.T / gamma**2 - B2 @ B2.T
    return are_stabilizing_solution(A, Q, S) is not None


def hinf_gamma_opt(A, B1, B2, C1, eps, rtol=1e-8) -> float:
    """Optimal state-feedback H-infinity level of an LTI system, by bisection on the Hamiltonian test
    (independent of hinfwalk.riccati)."""
    lo, hi = 1e-3, 1.0
    while not hinf_are_feasible(A, B1, B2, C1, eps, hi):
        lo, hi = hi, hi * 10.0
        assert hi < 1e9, "not stabilizable"
    while hinf_are_feasible(A, B1, B2, C1, eps, lo):
        hi, lo = lo, lo / 10.0
        assert lo > 1e-12
    while hi / lo > 1 + rtol:
        mid = np.sqrt(lo * hi)
        if hinf_are_feasible(A, B1, B2, C1, eps, mid):
            hi = mid
        else:
            lo = mid
    return hi


def time_varying_system(seed: int = 3, n: int = 4, T: float = 1.3):
    """A genuinely time-varying periodic system with a non-trivial jump (sin/cos entries)."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi / T
    A0 = rng.standard_normal((n, n))
    A1 = rng.standard_normal((n, n))
    A2 = rng.standard_normal((n, n))
    B1 = rng.standard_normal((n, 2)) * 0.7
    B20 = rng.standard_normal((n, 2))
    C1 = rng.standard_normal((n, n))
    C2 = rng.standard_normal((2, n))
    U, _, Vt = np.linalg.svd(rng.standard_normal((n, n)))
    J = U @ np.diag(np.linspace(1.1, 0.4, n)) @ Vt

    def A(t):
        return A0 + A1 * np.sin(w * t) + 0.5 * A2 * np.cos(2 * w * t)

    def B2(t):
        return B20 * (1.0 + 0.3 * np.sin(w * t))

    return dict(A=A, B1=B1, B2=B2, C1=C1, C2=C2, period=T, jump=J)
