"""Time-invariant problems: the periodic solutions must equal the algebraic Riccati solutions.

With constant data and no jump (J = I, W = 0) the periodic solution of (16) is the
constant stabilizing solution of the H-infinity ARE, and that of (17) the
stabilizing solution of the dual (filter) ARE. References come from
scipy.linalg.solve_continuous_are; the optimal gamma comes from an independent
Hamiltonian/Schur bisection (riccati_testsystems.hinf_gamma_opt).
"""

import numpy as np
import pytest
import scipy.linalg as sl
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from riccati_testsystems import are_stabilizing_solution, hinf_gamma_opt, random_lti

from hinfwalk.riccati import (
    RiccatiError,
    find_gamma_min,
    solve_periodic_filter_riccati,
    solve_periodic_riccati,
)

EPS = 1e-2
KINDS = {"finite_escape", "not_positive_definite", "no_convergence", "not_stabilizing"}


def _hinf_are(A, B1, B2, C1, gamma, eps):
    n, m_w, m_u = A.shape[0], B1.shape[1], B2.shape[1]
    R = sl.block_diag(np.eye(m_u), -(gamma**2) * np.eye(m_w))
    return sl.solve_continuous_are(A, np.hstack([B2, B1]), C1.T @ C1 + eps * np.eye(n), R)


def _max_rel(Ps, X):
    return float(np.max(np.linalg.norm(Ps - X, axis=(-2, -1)) / np.linalg.norm(X)))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 6), m_w=st.integers(1, 3), m_u=st.integers(1, 3))
def test_lti_control_equals_are(seed, n, m_w, m_u):
    """P(t) = X_ARE on the whole grid to 1e-8 (observed ~1e-12); spectral radius = rho(exp(A_cl T)).

    Examples with ||X|| > 1e5 (e.g. n = 6 driven by a single random input) are skipped: there the
    closed loop A + S X has gains ~||X|| and is so non-normal that even a tight solve_ivp run
    started exactly at X drifts away from it at the 1e-7 level (the problem, not the method).
    """
    A, B1, B2, C1 = random_lti(seed, n, m_w, m_u)
    gamma = 2.0 * hinf_gamma_opt(A, B1, B2, C1, EPS, rtol=1e-4)
    T = 1.0
    X = _hinf_are(A, B1, B2, C1, gamma, EPS)
    assume(np.linalg.norm(X) < 1e5)
    sol = solve_periodic_riccati(A, B1, B2, C1, T, np.eye(n), gamma, EPS, jump_weight=0.0)
    assert _max_rel(sol.P, X) < 1e-8
    S = B1 @ B1.T / gamma**2 - B2 @ B2.T
    rho = np.max(np.abs(np.linalg.eigvals(sl.expm((A + S @ X) * T))))
    assert sol.spectral_radius == pytest.approx(rho, rel=1e-7)
    assert sol.spectral_radius < 1.0
    assert sol.periodicity_residual < 1e-10
    assert sol.gamma == gamma and sol.eps == EPS and sol.direction == "backward" and sol.converged


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 5))
def test_lti_filter_equals_dual_are(seed, n):
    """Z(t) of (17) = stabilizing solution of the dual ARE
    A_eps Z + Z A_eps^T + B1 B1^T + eps I + Z (gamma^-2 P B2 B2^T P - C2^T C2) Z = 0, to 1e-8."""
    A, B1, B2, C1 = random_lti(seed, n)
    rng = np.random.default_rng(seed + 1)
    C2 = rng.standard_normal((2, n))
    gamma = 2.0 * hinf_gamma_opt(A, B1, B2, C1, EPS, rtol=1e-4)
    for _ in range(12):  # the filter needs a larger gamma than the state feedback
        X = _hinf_are(A, B1, B2, C1, gamma, EPS)
        A_eps = A + B1 @ B1.T @ X / gamma**2
        Qf = B1 @ B1.T + EPS * np.eye(n)
        Sf = X @ B2 @ B2.T @ X / gamma**2 - C2.T @ C2
        Zref = are_stabilizing_solution(A_eps.T, Qf, Sf)
        if Zref is not None and np.linalg.eigvalsh(X)[0] > 0:
            break
        gamma *= 2.0
    else:
        pytest.skip("no feasible filter gamma found for this example")
    P = solve_periodic_riccati(A, B1, B2, C1, 1.0, np.eye(n), gamma, EPS, jump_weight=0.0)
    Z = solve_periodic_filter_riccati(A, B1, B2, C2, P, 1.0, np.eye(n), gamma, EPS, jump_weight=0.0)
    R = sl.block_diag(np.eye(C2.shape[0]), -(gamma**2) * np.eye(B2.shape[1]))
    Zare = sl.solve_continuous_are(A_eps.T, np.hstack([C2.T, X @ B2]), Qf, R)
    assert _max_rel(Z.P, Zare) < 1e-8
    assert _max_rel(Zare, Zref) < 1e-8  # the two references agree
    assert Z.direction == "forward" and Z.spectral_radius < 1.0
    # forward monodromy J Phi(T, 0), Phi the transition matrix of A_eps + Z S
    Phi = sl.expm((A_eps + Zare @ Sf) * 1.0)
    assert np.max(np.abs(Z.monodromy - Phi)) < 1e-7 * max(1.0, np.max(np.abs(Phi)))


CASES = [(0, 2), (1, 3), (2, 4), (3, 5), (4, 6)]


@pytest.mark.parametrize("seed,n", CASES)
def test_gamma_below_optimum_is_refused(seed, n):
    """Just below the independent optimum (-2 %) a RiccatiError is raised, just above (+2 %) a
    solution exists."""
    A, B1, B2, C1 = random_lti(seed, n)
    gopt = hinf_gamma_opt(A, B1, B2, C1, EPS, rtol=1e-9)
    with pytest.raises(RiccatiError) as info:
        solve_periodic_riccati(A, B1, B2, C1, 1.0, np.eye(n), 0.98 * gopt, EPS, jump_weight=0.0)
    err = info.value
    assert err.kind in KINDS
    assert err.gamma == pytest.approx(0.98 * gopt)
    assert f"gamma = {0.98 * gopt:.6g}" in str(err)
    sol = solve_periodic_riccati(A, B1, B2, C1, 1.0, np.eye(n), 1.02 * gopt, EPS, jump_weight=0.0)
    assert np.all(sol.eigenvalues > 0) and sol.spectral_radius < 1


@pytest.mark.parametrize("seed,n", CASES)
def test_find_gamma_min_matches_independent_optimum(seed, n):
    """gamma_min agrees with the independent optimum within rtol = 1e-3, and it is never below it
    (no infeasible gamma is accepted).

    The infeasible end of the bracket may lie slightly *above* the optimum: within ~1e-4 of it
    the closed loop A + S P has gains ~||P|| ~ 1e5 and the grid solution cannot be computed to
    the 1e-6 periodicity guard (the refusal zone observed for seed 2 is 7.6e-5 relative).
    """
    A, B1, B2, C1 = random_lti(seed, n)
    gopt = hinf_gamma_opt(A, B1, B2, C1, EPS, rtol=1e-9)
    calls = []
    res = find_gamma_min(
        A, B1, B2, C1, 1.0, np.eye(n), EPS, rtol=1e-3, jump_weight=0.0, progress=lambda g, ok: calls.append((g, ok))
    )
    assert res.gamma_min > gopt * (1 - 1e-7)
    assert res.gamma_infeasible < gopt * (1 + 2e-4)
    assert res.gamma_min / res.gamma_infeasible <= 1 + 1e-3
    assert abs(res.gamma_min / gopt - 1) <= 1e-3
    assert res.converged
    assert res.solution.gamma == res.gamma_min
    assert [(g, ok) for g, ok, _ in res.history] == calls
    assert (res.gamma_min, True, "ok") in res.history
    bad = [r for g, ok, r in res.history if g == res.gamma_infeasible]
    assert bad and bad[0].startswith("no bounded positive definite periodic solution for gamma")
