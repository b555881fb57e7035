"""Impact-aware references: the blend polynomial's properties, the reset, and eta~'' = v under the linearization."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hinfwalk.gait import load
from hinfwalk.gait.blend import ImpactBlend
from hinfwalk.gait.outputs import io_linearization, outputs

BLEND_STATE_SIZE = 9  # RABBIT: 2 n_u + 1


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def blend_fns(gait):
    blend = ImpactBlend(gait, 0.5)
    th = ca.SX.sym("th")
    b = ca.SX.sym("b", BLEND_STATE_SIZE)
    c, c1, c2 = blend.offset(th, b)
    return blend, ca.Function("off", [th, b], [c, c1, c2])


vec4 = st.lists(st.floats(-0.5, 0.5), min_size=4, max_size=4)


@settings(max_examples=40, deadline=None)
@given(eta0=vec4, slope0=vec4, lam=st.floats(0.0, 1.5))
def test_blend_starts_at_the_output_and_ends_flat(blend_fns, gait, eta0, slope0, lam):
    blend, f = blend_fns
    th0 = gait.theta_plus
    b = np.concatenate([eta0, slope0, [th0]])
    # start: the correction equals the post-impact output and its theta-slope, zero curvature
    c, c1, c2 = (np.asarray(v).ravel() for v in f(th0, b))
    assert np.allclose(c, eta0, atol=1e-14) and np.allclose(c1, slope0, atol=1e-12) and np.allclose(c2, 0, atol=1e-12)
    # end of the blend and after it: exactly zero with zero derivatives
    for th in (th0 - blend.length, th0 - blend.length * (1 + lam)):
        c, c1, c2 = (np.asarray(v).ravel() for v in f(th, b))
        assert np.allclose(c, 0, atol=1e-13) and np.allclose(c1, 0, atol=1e-12) and np.allclose(c2, 0, atol=1e-11)
    # inside: the derivatives are those of c (central differences in theta)
    th = th0 - blend.length * min(lam, 1.0) * 0.999 - 1e-3
    e = 1e-6
    cp, cm = (np.asarray(f(th + s * e, b)[0]).ravel() for s in (1, -1))
    c, c1, c2 = (np.asarray(v).ravel() for v in f(th, b))
    assert np.allclose((cp - cm) / (2 * e), c1, atol=1e-6)
    assert np.allclose((cp - 2 * c + cm) / e**2, c2, atol=2e-3 * (1 + np.abs(c2).max()))


def test_zero_blend_state_is_no_correction(blend_fns, gait):
    _, f = blend_fns
    for th in (gait.theta_plus + 0.1, gait.theta_plus, 1.5, gait.theta_minus - 0.1):
        assert all(np.allclose(np.asarray(v), 0) for v in f(th, np.zeros(BLEND_STATE_SIZE)))


def _random_state(gait, rng):
    q0, dq0 = gait.initial_state()
    q = q0 + rng.normal(size=5) * np.array([0.05, 0.1, 0.1, 0.1, 0.1])
    dq = dq0 * (1 + 0.2 * rng.normal(size=5)) + 0.3 * rng.normal(size=5)
    return q, dq


def test_reset_makes_the_output_and_its_rate_zero(gait):
    """At the state the blend starts from, eta~ = 0 and eta~' = 0 to round-off."""
    blend = ImpactBlend(gait, 0.4)
    rng = np.random.default_rng(3)
    qs, dqs = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    bs = ca.SX.sym("b", BLEND_STATE_SIZE)
    o = outputs(gait, qs, dqs, blend.offset(qs[0] + qs[1] / 2, bs))
    f = ca.Function("o", [qs, dqs, bs], [o["eta"], o["deta"]])
    for _ in range(20):
        q, dq = _random_state(gait, rng)
        b = blend.state_numeric(q, dq)
        eta, deta = (np.asarray(v).ravel() for v in f(q, dq, b))
        assert np.abs(eta).max() < 1e-13 and np.abs(deta).max() < 1e-12
        plain = np.asarray(ca.Function("p", [qs], [outputs(gait, qs, dqs)["eta"]])(q)).ravel()
        assert np.abs(plain).max() > 1e-3  # the plain output is not zero there


def test_io_linearization_with_blend_gives_eta_ddot_v(gait):
    """eta~'' = v exactly (round-off) with the blended reference, computed by AD of eta~(q) along the flow."""
    m = gait.model
    blend = ImpactBlend(gait, 0.5)
    q, dq, v, b = ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("v", 4), ca.SX.sym("b", BLEND_STATE_SIZE)
    theta = q[0] + q[1] / 2
    off = blend.offset(theta, b)
    tau, _ = io_linearization(m, gait, q, dq, v, offset=off)
    ddq = m.casadi.forward_dynamics(q, dq, tau, ca.DM.zeros(5))
    eta = outputs(gait, q, dq, off)["eta"]  # eta~(q) (the reference depends on q through theta only)
    J = ca.jacobian(eta, q)
    ddeta = J @ ddq + ca.jacobian(J @ dq, q) @ dq
    f = ca.Function("ddeta", [q, dq, v, b], [ddeta])
    rng = np.random.default_rng(5)
    for _ in range(20):
        qn, dqn = _random_state(gait, rng)
        bn = np.concatenate([0.2 * rng.normal(size=4), rng.normal(size=4), [qn[0] + qn[1] / 2 + 0.05]])
        vn = 50 * rng.normal(size=4)
        assert np.allclose(np.asarray(f(qn, dqn, vn, bn)).ravel(), vn, atol=1e-8 * (1 + np.abs(vn).max()))


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, float("nan")])
def test_bad_blend_fraction(gait, bad):
    with pytest.raises(ValueError, match="fraction"):
        ImpactBlend(gait, bad)
