"""The robust design's pieces: blended jumps, the steady jump weight (gains near the impact),
gamma_min with the estimator.
"""

import numpy as np
import pytest

from hinfwalk.control.hzd import HZDController
from hinfwalk.control.output_feedback import gamma_min_output_feedback
from hinfwalk.control.state_feedback import design_state_feedback
from hinfwalk.experiments.robustness import gain_profile
from hinfwalk.gait import load
from hinfwalk.gait.blend import ImpactBlend
from hinfwalk.sim import SimOptions, Simulator
from hinfwalk.transverse import (
    TransverseCoordinates,
    blended_error_jump,
    blended_jump,
    linearize,
    linearize_error_system,
)
from hinfwalk.transverse.error_system import zero_dynamics_projection


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def lin(gait):
    return linearize(gait.model, gait, (1.0, 200.0, 10.0), 400)


def test_blended_jump_keeps_only_the_speed(lin):
    Fb = blended_jump(lin.F)
    assert np.array_equal(Fb[0], lin.F[0]) and np.all(Fb[1:] == 0)


def test_zero_dynamics_projection_is_a_projection_onto_the_orbit_tangent(gait):
    th, dth = gait.theta_plus, gait.dtheta_plus
    Pi = zero_dynamics_projection(gait, th, dth)
    assert np.allclose(Pi @ Pi, Pi, atol=1e-12)
    # a state moved along the zero-dynamics surface (other theta, other theta') is left alone
    tc = TransverseCoordinates(gait)
    x0 = np.concatenate(tc.from_transverse(th, np.zeros(9)))
    e = 1e-6
    for dtheta_rel, I in ((e, 0.0), (0.0, e)):
        x1 = np.concatenate(tc.from_transverse(th + dtheta_rel, np.r_[I, np.zeros(8)]))
        d = (x1 - x0) / e
        assert np.allclose(Pi @ d, d, atol=1e-4)
    # an output error (eta) is removed
    x2 = np.concatenate(tc.from_transverse(th, np.r_[0.0, e, 0, 0, 0, 0, 0, 0, 0]))
    assert np.abs(Pi @ ((x2 - x0) / e)).max() < 1e-6


def test_blended_error_jump(gait):
    err = linearize_error_system(gait.model, gait, rho3=100.0, n=200)
    J = blended_error_jump(err, gait)
    Pi = zero_dynamics_projection(gait, gait.theta_plus, gait.dtheta_plus)
    assert np.allclose(J, Pi @ err.jump) and np.linalg.matrix_rank(J) == 2


def test_gains_near_the_impact(gait, lin):
    """The paper's jump makes the eta gain rise ~x8 before the impact; the blended jump alone lets it collapse;
    the steady weight keeps it flat.
    """
    paper = gain_profile(design_state_feedback(gait.model, gait, linearization=lin))
    collapse = gain_profile(design_state_feedback(gait.model, gait, linearization=lin, jump="blended"))
    steady = gain_profile(design_state_feedback(gait.model, gait, linearization=lin, jump="blended", terminal="steady"))
    assert paper["eta_ratio_0.98"] > 5
    assert collapse["eta_ratio_0.98"] < 0.1
    assert 0.8 < steady["eta_ratio_0.98"] < 1.25 and steady["eta_max_ratio"] < 1.3


def test_gamma_min_with_the_estimator_grows_with_the_output_weight(gait):
    a = gamma_min_output_feedback(gait.model, gait, rho3=10.0, sigma_y=1.0, rtol=0.05, n=400)
    b = gamma_min_output_feedback(gait.model, gait, rho3=100.0, sigma_y=1.0, rtol=0.05, n=400)
    assert 10 < a.gamma_min < b.gamma_min < 1e4
    assert a.gamma_infeasible is not None and a.gamma_min / a.gamma_infeasible <= 1.05
    # the paper's unit weight needs a far larger gamma than the default 1 mrad
    c = gamma_min_output_feedback(gait.model, gait, rho3=100.0, sigma_y=1e-3, rtol=0.05, n=400)
    assert c.gamma_min < 0.05 * b.gamma_min


def test_continuous_mode_restarts_the_blend_at_the_impact(gait):
    """In the idealized loop the blend state is reset from the post-impact state (jump (z, y+) -> z+)."""
    ctrl = HZDController(gait.model, gait, blend=0.5)
    # CasADi's VM: the same numbers as the compiled closed loop, without 8-14 s of C for one 2-step run
    sim = Simulator(gait.model, ctrl, mode="continuous", options=SimOptions(compile=False))
    q0, dq0 = gait.deviated_initial_state(0.05)
    res = sim.run(q0, dq0, steps=2)
    assert res.completed and res.steps == 2
    k = np.flatnonzero(res.step == 1)[0]  # first logged sample after the first impact
    expected = ImpactBlend(gait, 0.5).state_numeric(res.impact_q_plus[0], res.impact_dq_plus[0])
    assert np.allclose(res.controller_state[k], expected, atol=1e-9)
