"""H-infinity state feedback (Theorem 3) on the full model."""

import casadi as ca
import numpy as np
import pytest

from hinfwalk.control.hzd import HZDController
from hinfwalk.control.state_feedback import HinfStateFeedback, design_state_feedback
from hinfwalk.gait import load
from hinfwalk.gait.outputs import outputs
from hinfwalk.sim import SimOptions, Simulator, simulate
from hinfwalk.sim.disturbances import RandomGeneralizedForce
from hinfwalk.sim.poincare import poincare_jacobian
from hinfwalk.transverse import TransverseCoordinates

# runs that are not about the compiled code: CasADi's VM gives the same numbers as the compiled chunks
# (tests/sim/test_simulator.py) and, for a configuration simulated once, costs less than compiling its chunk
# (cold: 3-12 s of C each)
VM = SimOptions(compile=False)


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def design(gait):
    return design_state_feedback(gait.model, gait, rho=(1, 200, 10), eps=1e-3, gamma=1e4)


@pytest.fixture(scope="module")
def controller(gait, design):
    return HinfStateFeedback(gait.model, gait, design)


def test_eta_ddot_equals_v_to_round_off(gait, controller):
    m = gait.model
    q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    tau, x_perp, v = controller.law(q, dq)
    ddq = m.casadi.forward_dynamics(q, dq, tau, ca.DM.zeros(5))
    o = outputs(gait, q, dq)
    ddeta = o["J"] @ ddq - o["ddphi"] * o["dtheta"] ** 2
    f = ca.Function("check", [q, dq], [ddeta - v, v])
    tc = TransverseCoordinates(gait)
    rng = np.random.default_rng(0)
    for th in np.linspace(gait.theta_minus + 0.02, gait.theta_plus - 0.02, 6):
        qs, dqs = tc.from_transverse(th, rng.normal(scale=0.03, size=9))
        err, vv = (np.array(a).ravel() for a in f(qs, dqs))
        assert np.abs(err).max() < 1e-9 * max(1.0, np.abs(vv).max())


def test_design_is_a_valid_periodic_solution(design):
    sol = design.riccati
    assert sol.eigenvalues.min() > 0
    assert sol.jump_margin >= 0
    assert sol.spectral_radius < 1
    assert design.gain.shape == (len(design.gain_t), 4, 9)


def test_converges_from_5_percent_off_the_orbit(gait, controller):
    m = gait.model
    q0, dq0 = gait.deviated_initial_state(0.05)
    res = simulate(m, controller, q0, dq0, steps=18, sample_time=1e-3, options=VM)
    assert res.status == "completed", res.fall_reason
    _, xc, _ = res.poincare()
    _, dq_star = gait.state_on_section()
    dev = np.abs(xc[:, 5:] - dq_star).max(axis=1)
    assert dev[-1] < 0.01 * dev[0]
    assert res.grf[:, 1].min() > 0
    assert np.max(np.abs(res.grf[:, 0]) / res.grf[:, 1]) <= 0.6


def test_poincare_certificate(gait, controller, design):
    sim = Simulator(gait.model, controller, mode="continuous", options=VM)
    pj = poincare_jacobian(sim, gait, step=1e-6)
    assert pj.spectral_radius < 1
    # the linear analysis (closed-loop monodromy with the jump) predicts the same leading eigenvalue
    assert pj.spectral_radius == pytest.approx(design.riccati.spectral_radius, rel=1e-3)
    assert pj.fixed_point_residual < 1e-8


def test_empirical_l2_gain_below_gamma(gait, controller, design):
    """Small finite-energy w_c on the first two steps, start on the orbit: energy(z) / energy(w) < gamma^2."""
    m = gait.model
    q0, dq0 = gait.initial_state()
    dist = RandomGeneralizedForce(amplitude=0.5, duration=1.0, seed=3)
    res = simulate(m, controller, q0, dq0, steps=6, mode="continuous", disturbance=dist, sample_time=5e-4, options=VM)
    assert res.status == "completed"
    trans = controller.transverse_state()
    xs = np.array([np.array(trans(q, dq)[0]).ravel() for q, dq in zip(res.q, res.dq)])
    vs = np.array([np.array(trans(q, dq)[1]).ravel() for q, dq in zip(res.q, res.dq)])
    C1 = design.linearization.C1
    z2 = np.sum((xs @ C1.T) ** 2, axis=1) + np.sum(vs**2, axis=1)
    w2 = np.array([np.sum(dist.signal(float(t)) ** 2) for t in res.t])
    keep = np.concatenate([[True], np.diff(res.t) > 0])
    ez = np.trapezoid(z2[keep], res.t[keep])
    ew = np.trapezoid(w2[keep], res.t[keep])
    tc = TransverseCoordinates(gait)
    ez += sum(np.sum(tc.to_transverse(q, dq) ** 2) for q, dq in zip(res.impact_q_plus, res.impact_dq_plus))
    assert ew > 0
    assert ez / ew < design.gamma**2
    assert np.sqrt(ez / ew) < 10.0  # measured: ~1 (see the closing note); far below gamma = 1e4


def test_hzd_and_hinf_certificates_compare(gait, controller):
    hzd = poincare_jacobian(Simulator(gait.model, HZDController(gait.model, gait), mode="continuous"), gait)
    hinf = poincare_jacobian(Simulator(gait.model, controller, mode="continuous", options=VM), gait)
    # HZD cannot act on the zero dynamics: its leading eigenvalue is delta^2 Psi of the gait
    assert hzd.spectral_radius == pytest.approx(gait.orbit().stability, rel=1e-3)
    assert hinf.spectral_radius <= hzd.spectral_radius + 1e-6
