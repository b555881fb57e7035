"""Finite-horizon L2 gains: the operator and its adjoint, exact LTI values, the design claim, the nonlinear loop."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hinfwalk.control.config import controller_config
from hinfwalk.control.output_feedback import design_output_feedback
from hinfwalk.control.registry import build_controller
from hinfwalk.gait import load
from hinfwalk.sim.l2gain import (
    ClosedLoopLinearization,
    check_nonlinear,
    design_l2_gain,
    gain_operator,
    l2_gain,
    linearize_closed_loop,
)


def _lti(a: float, period: float = 1.0, M: int = 400, S: float = 1.0, E: float = 0.0):
    """x' = -a x + w, z = x, with a 'jump' x+ = S x- + E p at the end of each period."""
    t = np.linspace(0.0, period, M + 1)
    h = np.diff(t)

    def maps(dt):
        Phi = np.exp(-a * dt).reshape(M, 1, 1)
        Gam = ((1 - np.exp(-a * dt)) / a).reshape(M, 1, 1)
        return Phi, np.concatenate([Gam, np.zeros((M, 1, 1))], axis=2)

    (Phi, Gam), (Ph, Gh) = maps(h), maps(h / 2)
    return ClosedLoopLinearization(
        t=t,
        Phi=Phi,
        Gam=Gam,
        Phi_half=Ph,
        Gam_half=Gh,
        C=np.ones((M, 1, 1)),
        Dz=np.zeros((M, 1, 2)),
        S=np.array([[S]]),
        E=np.array([[E]]),
        channels=["w", "impact_map"],
        units=["1", "1"],
        output="speed",
        meta={"period": period, "kinds": ["force", "impact"]},
    )


@settings(max_examples=10, deadline=None)
@given(st.floats(0.5, 20.0))
def test_a_first_order_lag_has_its_exact_finite_horizon_gain(a):
    """x' = -a x + w, z = x on [0, T]: gain 1/sqrt(a^2 + w^2), w the least positive root of tan(w T) = -w/a.

    (The Volterra operator's largest singular value; it tends to the H-infinity norm 1/a as a T grows.)
    """
    from scipy.optimize import brentq

    T = 6.0
    omega = brentq(lambda w: np.tan(w * T) + w / a, np.pi / (2 * T) + 1e-9, np.pi / T - 1e-9)
    exact = 1.0 / np.hypot(a, omega)
    g = l2_gain(_lti(a, period=2.0, M=600), "w", steps=3).gain
    assert g == pytest.approx(exact, rel=1e-4)
    assert g < 1.0 / a


def test_the_adjoint_is_exact():
    rng = np.random.default_rng(1)
    M, NX = 30, 4
    t = np.sort(np.concatenate([[0.0, 0.3], rng.uniform(0.0, 0.3, M - 1)]))
    lin = ClosedLoopLinearization(
        t=t,
        Phi=rng.normal(size=(M, NX, NX)) * 0.5,
        Gam=rng.normal(size=(M, NX, 3)),
        Phi_half=rng.normal(size=(M, NX, NX)) * 0.5,
        Gam_half=rng.normal(size=(M, NX, 3)),
        C=rng.normal(size=(M, 2, NX)),
        Dz=rng.normal(size=(M, 2, 3)),
        S=rng.normal(size=(NX, NX)),
        E=rng.normal(size=(NX, 1)),
        channels=["a", "b", "impact_map"],
        units=["1"] * 3,
        output="eta",
        meta={"period": 0.3, "kinds": ["force", "force", "impact"]},
    )
    for ch in ("a", ["a", "b"], "impact_map"):
        op = gain_operator(lin, ch, steps=3)
        u, v = rng.normal(size=op.shape[1]), rng.normal(size=op.shape[0])
        assert np.dot(op.matvec(u), v) == pytest.approx(np.dot(u, op.rmatvec(v)), rel=1e-12)


def test_the_impact_channel_is_one_value_per_impact():
    """x+ = x- + p at each impact of a lag: z = x over the next period."""
    a, T = 3.0, 1.0
    lin = _lti(a, period=T, E=1.0, S=0.0)
    g = l2_gain(lin, "impact_map", steps=1).gain
    # one impulse at the end of the only step: nothing after it is measured
    assert g == pytest.approx(0.0, abs=1e-12)
    g2 = l2_gain(lin, "impact_map", steps=2).gain
    assert g2 == pytest.approx(np.sqrt((1 - np.exp(-2 * a * T)) / (2 * a)), rel=1e-4)  # midpoint rule, h = T / 400


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def paper_design(gait):
    return design_output_feedback(gait.model, gait)


def test_the_paper_design_attenuates_below_its_gamma(gait, paper_design):
    """Theorem 1 on its own linear model: the L2 gain from w = (w_y, w_c) to z is below gamma = 1e4."""
    r = design_l2_gain(paper_design, gait, steps=3)
    assert 0 < r["gain"] < r["gamma"], r


@pytest.mark.slow
def test_the_linear_gain_is_the_nonlinear_loop_for_small_inputs(gait):
    """The worst-case hip force at 0.5 N peak drives the nonlinear closed loop to within 5 % of the linear gain."""
    ctrl = build_controller(gait, controller_config("hinf_output_feedback", gait, "paper"))
    lin = linearize_closed_loop(ctrl, gait, ["hip_force_x"], "speed", grid=300)
    assert lin.meta["orbit_output_residual"] < 1e-9
    g = l2_gain(lin, "hip_force_x", steps=4)
    nl = check_nonlinear(g, ctrl, gait, amplitudes=(0.5,))
    assert nl["status"] == ["completed"]
    assert nl["ratios"][0] == pytest.approx(g.gain, rel=0.05)
