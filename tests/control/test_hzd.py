"""The HZD baseline walks the full model (Westervelt et al. 2003)."""

import numpy as np
import pytest

from hinfwalk.control.hzd import HZDController
from hinfwalk.gait import load
from hinfwalk.sim import simulate


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


def eta_of(gait, q):
    theta = q[:, 0] + q[:, 1] / 2
    return q[:, 1:] - gait.phi(theta)


def test_hzd_walks_50_steps_on_the_orbit(gait):
    m = gait.model
    q0, dq0 = gait.initial_state()
    res = simulate(m, HZDController(m, gait), q0, dq0, steps=50, mode="continuous")
    assert res.status == "completed" and res.steps == 50
    _, xc, _ = res.poincare()
    assert len(xc) == 50
    assert np.abs(np.diff(xc, axis=0)).max() < 1e-6
    assert np.abs(eta_of(gait, res.q)).max() < 1e-8
    assert np.abs(eta_of(gait, res.impact_q_plus)).max() < 1e-8
    assert np.mean(res.step_lengths()) == pytest.approx(0.45, rel=0.005)
    assert np.mean(res.step_durations()) == pytest.approx(0.5625, rel=0.005)
    speed = res.step_lengths()[1:].sum() / res.step_durations().sum()
    assert speed == pytest.approx(0.80, rel=0.005)
    assert res.grf[:, 1].min() > 0
    assert np.max(np.abs(res.grf[:, 0]) / res.grf[:, 1]) <= 0.6


def test_hzd_sampled_at_1ms_walks(gait):
    m = gait.model
    q0, dq0 = gait.initial_state()
    res = simulate(m, HZDController(m, gait), q0, dq0, steps=10, sample_time=1e-3)
    assert res.status == "completed"
    assert np.abs(eta_of(gait, res.q)).max() < 1e-3  # zero-order hold: small but not zero


@pytest.mark.parametrize("mode, factor", [("continuous", 1e-4), ("sampled", 0.03)])
def test_hzd_recovers_from_a_5_percent_deviation(gait, mode, factor):
    """Geometric convergence at the zero dynamics' rate; sampled at 1 ms it settles on a nearby orbit."""
    m = gait.model
    q0, dq0 = gait.deviated_initial_state(0.05)
    res = simulate(m, HZDController(m, gait), q0, dq0, steps=25, mode=mode)
    assert res.status == "completed", res.fall_reason
    _, xc, _ = res.poincare()
    _, dq_star = gait.state_on_section()
    dev = np.abs(xc[:, 5:] - dq_star).max(axis=1)
    assert dev[-1] < factor * dev[0]
