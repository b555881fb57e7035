"""Properties of the swing-phase dynamics (1), (58)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hinfwalk.model import INPUT_MATRIX, BipedParameters, PlanarBiped, rabbit
from hinfwalk.model.symbolic import derive_reference

angles = arrays(float, 5, elements=st.floats(-np.pi, np.pi))
rates = arrays(float, 5, elements=st.floats(-10, 10))


@settings(max_examples=60, deadline=None)
@given(q=angles)
def test_inertia_symmetric_positive_definite(model, q):
    D = model.D(q)
    assert np.allclose(D, D.T, atol=1e-13)
    assert np.linalg.eigvalsh(D).min() > 1e-3


@settings(max_examples=60, deadline=None)
@given(q=angles, dq=rates)
def test_Ddot_minus_2C_is_skew(model, q, dq):
    # dD/dt = sum_i dD/dq_i dq_i by central differences along dq (D is smooth)
    eps = 1e-6
    Ddot = (model.D(q + eps * dq) - model.D(q - eps * dq)) / (2 * eps)
    N = Ddot - 2 * model.C(q, dq)
    scale = 1 + np.abs(Ddot).max()
    assert np.abs(N + N.T).max() < 1e-7 * scale


@settings(max_examples=40, deadline=None)
@given(q=angles, dq=rates)
def test_H_equals_C_dq_plus_G(model, q, dq):
    assert np.allclose(model.H(q, dq), model.C(q, dq) @ dq + model.G(q), atol=1e-10, rtol=0)


def test_gravity_is_gradient_of_potential(model):
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 5)
        eps = 1e-6
        num = np.array(
            [(model.potential_energy(q + eps * e) - model.potential_energy(q - eps * e)) / (2 * eps) for e in np.eye(5)]
        )
        assert np.allclose(num, model.G(q), atol=1e-7)


def test_against_independent_derivation():
    """Production formulas (absolute angles) vs Jacobians + Christoffel symbols: agree to 1e-10."""
    import casadi as ca

    for rotor in (True, False):
        m = rabbit(rotor_inertia=rotor)
        ref = derive_reference(m.params)
        fD = ca.Function("D", [ref.q], [ref.D])
        fG = ca.Function("G", [ref.q], [ref.G])
        fH = ca.Function("H", [ref.q, ref.dq], [ref.H])
        rng = np.random.default_rng(2)
        for _ in range(50):
            q = rng.uniform(-np.pi, np.pi, 5)
            dq = rng.uniform(-8, 8, 5)
            assert np.abs(np.array(fD(q)) - m.D(q)).max() < 1e-10
            assert np.abs(np.array(fG(q)).ravel() - m.G(q)).max() < 1e-10
            assert np.abs(np.array(fH(q, dq)).ravel() - m.H(q, dq)).max() < 1e-10


def test_rotor_inertia_on_the_actuated_diagonal():
    with_rotor, without = rabbit(True), rabbit(False)
    q = np.array([1.7, 0.3, -0.2, 0.4, 0.5])
    diff = with_rotor.D(q) - without.D(q)
    assert np.allclose(diff, np.diag([0, 0.83, 0.83, 0.83, 0.83]), atol=1e-3)
    assert np.allclose(diff, np.diag([0] + [3.32e-4 * 50**2] * 4), atol=1e-14)


def test_parameters_and_constants(model):
    assert model.n == 5
    assert np.array_equal(model.B, INPUT_MATRIX)
    assert model.params.total_mass == pytest.approx(32.0)
    assert model.params.leg_length == pytest.approx(0.8)


def test_forward_dynamics_solves_equation_of_motion(model):
    rng = np.random.default_rng(3)
    q, dq = rng.uniform(-1, 1, 5), rng.uniform(-2, 2, 5)
    tau, w = rng.normal(size=4), rng.normal(size=5)
    ddq = model.forward_dynamics(q, dq, tau, w)
    assert np.allclose(model.D(q) @ ddq + model.H(q, dq), model.B @ tau + w, atol=1e-11)


def test_batch_evaluation_matches_single(model):
    rng = np.random.default_rng(4)
    Q = rng.uniform(-1, 1, (7, 5))
    dQ = rng.uniform(-1, 1, (7, 5))
    Db, Hb = model.D(Q), model.H(Q, dQ)
    assert Db.shape == (7, 5, 5) and Hb.shape == (7, 5)
    for i in range(7):
        assert np.allclose(Db[i], model.D(Q[i]), atol=1e-14)
        assert np.allclose(Hb[i], model.H(Q[i], dQ[i]), atol=1e-13)
    pts = model.points(Q)
    assert pts["hip"].shape == (7, 2)


def test_custom_parameters_change_the_model():
    heavy = PlanarBiped(BipedParameters(torso_mass=20.0))
    assert heavy.params.total_mass == pytest.approx(40.0)
