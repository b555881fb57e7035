"""Transverse coordinates, linearization (68)-(73) and the impact jump (51)-(54)."""

import numpy as np
import pytest

from hinfwalk.gait import load
from hinfwalk.transverse import TransverseCoordinates, impact_jump, linearize, transverse_dynamics


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def lin(gait):
    return linearize(gait.model, gait, n=400)


def test_coordinates_vanish_on_the_orbit_and_round_trip(gait):
    tc = TransverseCoordinates(gait)
    orb = gait.orbit()
    for j in np.linspace(orb.i_plus, orb.i_minus, 7).astype(int):
        th = orb.theta[j]
        q, dq = tc.from_transverse(th, np.zeros(9))
        assert np.abs(tc.to_transverse(q, dq)).max() < 1e-10
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.normal(scale=0.05, size=9)
        q, dq = tc.from_transverse(1.5, x)
        assert np.allclose(tc.to_transverse(q, dq), x, atol=1e-10)
        assert q[0] + q[1] / 2 == pytest.approx(1.5)


def test_impact_jump_ad_agrees_with_projection_formula(gait):
    Fa = impact_jump(gait.model, gait, method="ad")
    Fp = impact_jump(gait.model, gait, method="projection")
    assert Fa.shape == (9, 9)
    assert np.abs(Fa - Fp).max() < 1e-8 * max(1.0, np.abs(Fa).max())


def test_impact_jump_matches_finite_differences_of_the_nonlinear_map(gait):
    """x_perp- -> guard -> impact -> x_perp+, evaluated numerically (NumPy root finding)."""
    from scipy.optimize import brentq

    model = gait.model
    tc = TransverseCoordinates(gait)
    F = impact_jump(model, gait)

    def composite(x):
        def height(th):
            q, _ = tc.from_transverse(th, x)
            return model.swing_foot_height(q)

        th = brentq(height, gait.theta_minus - 0.05, gait.theta_minus + 0.05, xtol=1e-15)
        q, dq = tc.from_transverse(th, x)
        res = model.impact(q, dq)
        return tc.to_transverse(res.q, res.dq)

    h = 1e-6
    J = np.column_stack([(composite(h * e) - composite(-h * e)) / (2 * h) for e in np.eye(9)])
    assert np.abs(J - F).max() < 2e-5 * max(1.0, np.abs(F).max())


def test_linearization_is_the_jacobian_of_the_transverse_dynamics(gait, lin):
    f = transverse_dynamics(gait.model, gait)
    orb = gait.orbit()
    k = len(lin.t) // 3
    th = lin.theta[k]
    zs = float(orb.zeta_at(th))
    dzs = float(orb.ddtheta_at(th))
    h = 1e-6
    fx = lambda x, v=np.zeros(4), w=np.zeros(5): np.array(f(th, zs, dzs, x, v, w)).ravel()  # noqa: E731
    A_fd = np.column_stack([(fx(h * e) - fx(-h * e)) / (2 * h) for e in np.eye(9)])
    B2_fd = np.column_stack([(fx(np.zeros(9), h * e) - fx(np.zeros(9), -h * e)) / (2 * h) for e in np.eye(4)])
    B1_fd = np.column_stack(
        [(fx(np.zeros(9), np.zeros(4), h * e) - fx(np.zeros(9), np.zeros(4), -h * e)) / (2 * h) for e in np.eye(5)]
    )
    assert np.allclose(lin.A[k], A_fd, atol=1e-6)
    assert np.allclose(lin.B2[k], B2_fd, atol=1e-6)
    assert np.allclose(lin.B1[k], B1_fd, atol=1e-6)
    assert lin.meta["orbit_residual"] < 1e-10  # the orbit is an equilibrium of the transverse dynamics


def test_linearization_structure(lin):
    # eta'' = v exactly: rows 5..8 of B2 are the identity, of A are zero; eta' integrates
    assert np.allclose(lin.B2[:, 5:, :], np.eye(4), atol=1e-10)
    assert np.allclose(lin.A[:, 5:, :], 0, atol=1e-9)
    assert np.allclose(lin.A[:, 1:5, 5:], np.eye(4))
    assert lin.C1.shape == (13, 9) and lin.D12.shape == (13, 4)
    assert np.allclose(lin.D12.T @ lin.D12, np.eye(4)) and np.allclose(lin.C1.T @ lin.D12, 0)
    assert lin.t[0] == 0 and lin.t[-1] == pytest.approx(lin.period)


def test_printed_form_keeps_the_I_row_diagonal_and_matches_the_exact_I_term(gait, lin):
    pr = linearize(gait.model, gait, n=400, form="printed")
    assert np.allclose(pr.A[:, 0, 1:], 0)
    # the I-I entry -2 theta' beta/alpha and the v-coupling (70) are the same in both forms
    assert np.allclose(pr.A[:, 0, 0], lin.A[:, 0, 0], rtol=1e-8, atol=1e-10)
    assert np.allclose(pr.B2[:, 0, :], lin.B2[:, 0, :], rtol=1e-8, atol=1e-10)
    # the exact form has the coupling terms (45) that (68) drops
    assert np.abs(lin.A[:, 0, 1:]).max() > 0.1


def test_save_load(lin, tmp_path):
    lin.save(tmp_path / "lin")
    back = type(lin).load(tmp_path / "lin")
    assert np.array_equal(back.A, lin.A) and back.rho == lin.rho and back.form == lin.form


def test_bad_arguments(gait):
    with pytest.raises(ValueError, match="form"):
        linearize(gait.model, gait, form="other")
    with pytest.raises(ValueError, match="rho"):
        linearize(gait.model, gait, rho=(1, -2, 3))
    with pytest.raises(ValueError, match="method"):
        impact_jump(gait.model, gait, method="nope")
