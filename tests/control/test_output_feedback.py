"""H-infinity output feedback from joint positions only (Theorems 1 and 4), and PD + Luenberger."""

import casadi as ca
import numpy as np
import pytest

from hinfwalk.control.output_feedback import (
    HinfOutputFeedback,
    PDLuenberger,
    design_output_feedback,
    pd_luenberger_gains,
)
from hinfwalk.gait import load
from hinfwalk.sim import JointSensor, SimOptions, Simulator, simulate
from hinfwalk.sim.poincare import poincare_jacobian

# runs that are not about the compiled code: CasADi's VM gives the same numbers (tests/sim/test_simulator.py) and,
# for a simulator built once, costs less than compiling its chunk (cold: 5-40 s of C per chunk)
VM = SimOptions(compile=False)
VM_CONTINUOUS = SimOptions(max_substep=2.5e-4, compile=False)


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def design(gait):
    return design_output_feedback(gait.model, gait)


def test_conditions_C1_to_C4_hold_and_are_named(design):
    assert set(design.conditions) == {"C1", "C2", "C3", "C4"}
    assert all(c["ok"] for c in design.conditions.values()), design.conditions
    assert design.conditions["C4"]["V_margin"] >= 0 and design.conditions["C4"]["W_margin"] >= 0
    assert design.P.eigenvalues.min() > 0 and design.Z.eigenvalues.min() > 0
    assert design.P.spectral_radius < 1 and design.Z.spectral_radius < 1


def test_the_controller_cannot_read_velocities(gait, design):
    c = HinfOutputFeedback(gait.model, gait, design)
    assert c.measures_velocities is False
    fn = c.casadi_update()
    assert fn.size1_in(fn.index_in("y")) == 5  # y = q + w_y: five joint positions, nothing else
    # the simulator gives it exactly that, and refuses a velocity-measuring sensor
    with pytest.raises(ValueError, match="expects"):
        Simulator(gait.model, c, sensor=JointSensor(velocities=True))
    sim = Simulator(gait.model, c)
    assert sim.sensor.n_y == 5 and not sim.sensor.measures_velocities
    # the torque depends on the measured positions and the controller's own state only
    t, h, imp = ca.SX.sym("t"), ca.SX.sym("h"), ca.SX.sym("i")
    y, z = ca.SX.sym("y", 5), ca.SX.sym("z", 11)
    tau, _ = fn(t, h, y, imp, z)
    assert ca.depends_on(tau, z) and not ca.depends_on(tau, imp)


def _est_error_at_step_ends(c, res):
    e = c.estimate_error(res.q, res.dq, res.controller_state)
    same = np.concatenate([[True], res.step[1:] == res.step[:-1]])
    return np.array([np.abs(e[np.flatnonzero((res.step == k) & same)[-1]]).max() for k in range(res.steps)])


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_converges_from_5_percent_with_the_observer_on_the_nominal_state(gait, design, mode):
    """Section 5.4.1: plant 5 % off the orbit, observer started on the nominal start-of-step state."""
    c = HinfOutputFeedback(gait.model, gait, design)
    q0, dq0 = gait.deviated_initial_state(0.05)
    opts = VM_CONTINUOUS if mode == "continuous" else None
    res = simulate(gait.model, c, q0, dq0, steps=10, mode=mode, options=opts)
    assert res.status == "completed", res.fall_reason
    _, xc, _ = res.poincare()
    _, dq_star = gait.state_on_section()
    dev = np.abs(xc[:, 5:] - dq_star).max(axis=1)
    err = _est_error_at_step_ends(c, res)
    if mode == "continuous":
        assert dev[-1] < 1e-3 * dev[0]
        assert err[-1] < 1e-3 * err[0]  # the estimation error goes to zero (measured: 4e-5 of the first)
        assert np.all(np.diff(err[2:]) < 0)
    else:
        # 1 ms sampling: the impact is learnt up to a sample late, which leaves a small residual
        assert dev[-1] < 0.02 * dev[0]
        assert err[-1] < 0.05
    assert res.grf[:, 1].min() > 0 and np.max(np.abs(res.grf[:, 0]) / res.grf[:, 1]) <= 0.6


def test_poincare_certificate_with_the_observer(gait, design):
    c = HinfOutputFeedback(gait.model, gait, design)
    sim = Simulator(gait.model, c, mode="continuous", options=VM_CONTINUOUS)
    q, dq = gait.state_on_section()
    z_star = np.concatenate([q, dq, [float(gait.orbit().time_at(np.pi / 2))]])
    pj = poincare_jacobian(sim, gait, z_star=z_star)
    assert pj.matrix.shape == (20, 20)
    assert pj.spectral_radius < 1
    assert pj.fixed_point_residual < 1e-8


def test_pd_luenberger_walks_undisturbed(gait, design):
    gains = pd_luenberger_gains(design)
    assert gains["L"].shape == (10, 5) and gains["K"].shape == (4, 10) and gains["K_perp"].shape == (4, 9)
    c = PDLuenberger(gait.model, gait, design, gains=gains)
    q0, dq0 = gait.initial_state()
    res = simulate(gait.model, c, q0, dq0, steps=8, options=VM)
    assert res.status == "completed", res.fall_reason
    _, xc, _ = res.poincare()
    _, dq_star = gait.state_on_section()
    assert np.abs(xc[:, 5:] - dq_star).max() < 0.05


def test_reference_indexing_options(gait, design):
    with pytest.raises(ValueError, match="reference"):
        HinfOutputFeedback(gait.model, gait, design, reference="other")
    c = HinfOutputFeedback(gait.model, gait, design, reference="time")
    q0, dq0 = gait.initial_state()
    res = simulate(gait.model, c, q0, dq0, steps=4, options=VM)
    assert res.status == "completed", res.fall_reason
