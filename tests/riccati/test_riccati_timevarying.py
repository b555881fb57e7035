"""Genuinely time-varying periodic systems with a non-trivial jump (n = 4).

Checks: small DRE residual; agreement of the two independent integrators
("magnus": Magnus/Moebius tree, "ode": solve_ivp on the scattering equations and
on the DRE); direct re-integration of the returned solution with solve_ivp
(written out here from the equations (16)/(17), independent of the package) for both
directions, which verifies the time reversal used for the forward equation and the
jump conventions P(T-) = J^T P(0+) J + W and Z(0+) = J Z(T-) J^T + W.
"""

import numpy as np
import pytest
from riccati_testsystems import time_varying_system
from scipy.integrate import solve_ivp

from hinfwalk.riccati import (
    solve_periodic_dre,
    solve_periodic_filter_riccati,
    solve_periodic_riccati,
)

EPS = 1e-2
GAMMA = 10.0


@pytest.fixture(scope="module")
def system():
    return time_varying_system()


@pytest.fixture(scope="module")
def control(system):
    d = system
    kw = dict(A=d["A"], B1=d["B1"], B2=d["B2"], C1=d["C1"], period=d["period"], jump=d["jump"])
    return {m: solve_periodic_riccati(**kw, gamma=GAMMA, eps=EPS, method=m) for m in ("magnus", "ode")}


@pytest.fixture(scope="module")
def filt(system, control):
    d = system
    return {
        m: solve_periodic_filter_riccati(
            d["A"], d["B1"], d["B2"], d["C2"], control["magnus"], d["period"], d["jump"], GAMMA, EPS, method=m
        )
        for m in ("magnus", "ode")
    }


def _rel(P, Pref):
    return float(np.max(np.linalg.norm(P - Pref, axis=(1, 2)) / np.linalg.norm(Pref, axis=(1, 2))))


def test_control_residual_and_methods_agree(control):
    """Residual < 1e-7 for both methods (observed 4.3e-9 magnus, 9.1e-9 ode; it is the
    finite-difference truncation in the boundary layer at t = T-); magnus vs ode agree to
    1e-7 relative (observed 3.9e-11)."""
    m, o = control["magnus"], control["ode"]
    assert m.residual < 1e-7 and o.residual < 1e-7
    assert _rel(m.P, o.P) < 1e-7
    assert m.spectral_radius == pytest.approx(o.spectral_radius, rel=1e-7)
    np.testing.assert_allclose(m.monodromy, o.monodromy, atol=1e-8 * np.abs(o.monodromy).max())
    assert m.periodicity_residual < 1e-12 and o.periodicity_residual < 1e-8
    for s in (m, o):
        assert s.jump_margin == pytest.approx(EPS, rel=1e-6)  # W = eps I
        assert np.all(s.eigenvalues > 0) and s.spectral_radius < 1
        assert s.P.shape == (2000, 4, 4) and np.array_equal(s.t, np.linspace(0, s.period, 2000))


def test_filter_residual_and_methods_agree(filt):
    """Same for the filter equation (17) (observed residual 1.3e-8 magnus, 5.6e-8 ode;
    agreement 2.3e-10)."""
    m, o = filt["magnus"], filt["ode"]
    assert m.direction == o.direction == "forward"
    assert m.residual < 1e-7 and o.residual < 1e-7
    assert _rel(m.P, o.P) < 1e-7
    assert m.spectral_radius == pytest.approx(o.spectral_radius, rel=1e-7)
    assert m.periodicity_residual < 1e-12 and o.periodicity_residual < 1e-8
    for s in (m, o):
        assert s.jump_margin == pytest.approx(EPS, rel=1e-6)
        assert np.all(s.eigenvalues > 0) and s.spectral_radius < 1


def test_control_solution_reintegrated_backward(system, control):
    """Integrating (16) backward from the returned P(T-) reproduces the grid values (1e-8) and
    P(T-) = J^T P(0+) J + eps I."""
    d, sol = system, control["magnus"]
    A, B1, B2, C1, J, T = d["A"], d["B1"], d["B2"], d["C1"], d["jump"], d["period"]
    n = 4

    def rhs(t, y):
        P = y.reshape(n, n)
        S = B1 @ B1.T / GAMMA**2 - B2(t) @ B2(t).T
        return -(P @ A(t) + A(t).T @ P + C1.T @ C1 + P @ S @ P + EPS * np.eye(n)).ravel()

    idx = np.arange(0, sol.t.size, 111)[::-1]
    ref = solve_ivp(
        rhs,
        (T, 0.0),
        sol.P[-1].ravel(),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        t_eval=np.r_[sol.t[idx], 0.0] if idx[-1] != 0 else sol.t[idx],
    )
    Pref = ref.y.T.reshape(-1, n, n)
    idx_all = np.r_[idx, 0] if idx[-1] != 0 else idx
    assert _rel(sol.P[idx_all], Pref) < 1e-8
    np.testing.assert_allclose(
        sol.P[-1], J.T @ Pref[-1] @ J + EPS * np.eye(n), rtol=0, atol=1e-8 * np.abs(sol.P[-1]).max()
    )


def test_filter_solution_reintegrated_forward(system, control, filt):
    """Integrating (17) forward from the returned Z(0+) reproduces the grid values (1e-8) and
    Z(0+) = J Z(T-) J^T + eps I: this checks the time reversal and the forward jump."""
    d, P, sol = system, control["magnus"], filt["magnus"]
    A, B1, B2, C2, J, T = d["A"], d["B1"], d["B2"], d["C2"], d["jump"], d["period"]
    n = 4

    def rhs(t, y):
        Z = y.reshape(n, n)
        Pt = P.P_at(min(t, T * (1 - 1e-15)))  # P(t) on [0, T) (no wrap at T)
        A_eps = A(t) + B1 @ B1.T @ Pt / GAMMA**2
        Sz = Pt @ B2(t) @ B2(t).T @ Pt / GAMMA**2 - C2.T @ C2
        return (A_eps @ Z + Z @ A_eps.T + B1 @ B1.T + Z @ Sz @ Z + EPS * np.eye(n)).ravel()

    idx = np.arange(0, sol.t.size, 111)
    ref = solve_ivp(
        rhs, (0.0, T), sol.P[0].ravel(), method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.r_[sol.t[idx], T]
    )
    Zref = ref.y.T.reshape(-1, n, n)
    assert _rel(sol.P[np.r_[idx, sol.t.size - 1]], Zref) < 1e-8
    np.testing.assert_allclose(
        sol.P[0], J @ Zref[-1] @ J.T + EPS * np.eye(n), rtol=0, atol=1e-8 * np.abs(sol.P[0]).max()
    )


def test_forward_core_is_time_reversed_transposed_backward(system):
    """solve_periodic_dre(direction="forward") for (A, Q, S, J) equals the backward problem for
    (A(T - t)^T, Q(T - t), S(T - t), J^T) read backwards in time."""
    d = system
    T, J = d["period"], d["jump"]
    rng = np.random.default_rng(7)
    Qc = rng.standard_normal((4, 4))
    Qc = Qc @ Qc.T + np.eye(4)
    Sc = -np.eye(4) + 0.05 * np.ones((4, 4))

    fwd = solve_periodic_dre(d["A"], Qc, Sc, T, J, direction="forward", jump_weight=0.1)
    bwd = solve_periodic_dre(lambda t: d["A"](T - t).T, Qc, Sc, T, J.T, direction="backward", jump_weight=0.1)
    assert _rel(fwd.P, bwd.P[::-1]) < 1e-9
    assert fwd.spectral_radius == pytest.approx(bwd.spectral_radius, rel=1e-8)
    assert fwd.jump_margin == pytest.approx(0.1, rel=1e-6)
    np.testing.assert_allclose(fwd.P[0], J @ fwd.P[-1] @ J.T + 0.1 * np.eye(4), atol=1e-9 * np.abs(fwd.P).max())


def test_sampled_and_callable_inputs_agree(system, control):
    """A and B2 given as sampled pairs (801 samples, cubic spline) give the same solution as the
    callables to 1e-7 (spline interpolation error)."""
    d = system
    ts = np.linspace(0.0, d["period"], 801)
    A_s = (ts, np.stack([d["A"](t) for t in ts]))
    B2_s = (ts, np.stack([d["B2"](t) for t in ts]))
    sol = solve_periodic_riccati(A_s, d["B1"], B2_s, d["C1"], d["period"], d["jump"], GAMMA, EPS)
    assert _rel(sol.P, control["magnus"].P) < 1e-7


def test_nonuniform_grid(system, control):
    """A user-supplied non-uniform grid gives the same solution (compared through P_at)."""
    d = system
    u = np.linspace(0.0, 1.0, 1500)
    grid = d["period"] * (u + 0.08 * np.sin(2 * np.pi * u) / (2 * np.pi))
    sol = solve_periodic_riccati(d["A"], d["B1"], d["B2"], d["C1"], d["period"], d["jump"], GAMMA, EPS, grid=grid)
    ref = control["magnus"]
    inner = slice(0, -1)  # P_at(T) is the 0+ value of the next period: compare the last point directly
    assert _rel(sol.P[inner], ref.P_at(sol.t[inner])) < 1e-7
    assert _rel(sol.P[-1:], ref.P[-1:]) < 1e-7
    assert sol.residual < 1e-6


def test_hermite_interpolation_between_nodes(system, control):
    """P_at between grid points is fourth-order accurate: against a solution on the grid with
    the midpoints added it is < 1e-7 off and much better than linear interpolation."""
    d, coarse = system, control["magnus"]
    fine_t = np.linspace(0.0, d["period"], 2 * coarse.t.size - 1)
    fine = solve_periodic_riccati(d["A"], d["B1"], d["B2"], d["C1"], d["period"], d["jump"], GAMMA, EPS, grid=fine_t)
    mids = fine.t[1::2]
    herm = coarse.P_at(mids)
    lin = 0.5 * (coarse.P[:-1] + coarse.P[1:])
    err_h = _rel(herm, fine.P[1::2])
    err_l = _rel(lin, fine.P[1::2])
    assert err_h < 1e-7
    assert err_h < 1e-3 * err_l
