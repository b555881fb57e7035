"""The other shipped robots through the whole pipeline: their scenario converges from 5 % off under the
H-inf output feedback, and the closed loop has a Poincaré certificate rho < 1 (slow)."""

import pytest

from hinfwalk.control.config import controller_config
from hinfwalk.control.registry import build_controller
from hinfwalk.control.synthesis import Syntheses
from hinfwalk.experiments.runner import run_scenario, scenario_gait, scenario_options
from hinfwalk.experiments.schema import load_scenario
from hinfwalk.sim import SimOptions, Simulator
from hinfwalk.sim.poincare import poincare_jacobian

ROBOTS = ["three_link", "five_link_2003"]


@pytest.mark.parametrize("robot", ROBOTS)
def test_undisturbed_scenario_converges_under_output_feedback(robot):
    sc = load_scenario(f"{robot}_undisturbed")
    assert sc.robot == robot and sc.gait == robot and sc.controller.type == "hinf_output_feedback"
    # CasADi's VM: the same numbers as the compiled chunk, without 2-5 s of C for this one run
    run = run_scenario(sc, options=scenario_options(sc, compile=False))
    m = run.metrics
    assert m["status"] == "completed" and m["steps"] == sc.steps
    # converging to the orbit: the deviation of theta' at the Poincaré section shrinks (0.097 -> 0.0056 rad/s
    # for the three-link biped, 0.028 -> 0.0033 for the five-link walker, over 18 steps)
    assert m["final_poincare_deviation"] < 0.25 * m["max_poincare_deviation"]
    # with the robust observer's disturbance estimate the three-link biped settles slower (0.116 -> 0.0107 rad/s;
    # 0.087 -> 0.0040 without it): the disturbance rates are RABBIT's
    assert m["final_poincare_deviation"] < 0.015


def _certificate(robot, ctype):
    sc = load_scenario(f"{robot}_undisturbed")
    gait = scenario_gait(sc)
    designs = Syntheses(gait)
    # the contact QP and the torque limit are inactive near the orbit: the Jacobian is the same without them
    ctrl = build_controller(gait, controller_config(ctype, gait, contact_aware=False, torque_limit=False), designs)
    section = 0.5 * (gait.theta_plus + gait.theta_minus)
    sim = Simulator(gait.model, ctrl, mode="continuous", options=SimOptions(max_substep=2.5e-4))
    return gait, poincare_jacobian(sim, gait, z_star=ctrl.nominal_state(section), section=section)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_output_feedback_poincare_certificate(robot):
    _, cert = _certificate(robot, "hinf_output_feedback")
    assert cert.fixed_point_residual < 1e-6
    assert cert.spectral_radius < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_hzd_certificate_is_the_restricted_poincare_map(robot):
    """Under HZD control the only slow eigenvalue is delta^2 Psi of the zero dynamics (the gait's)."""
    gait, cert = _certificate(robot, "hzd")
    assert cert.spectral_radius == pytest.approx(gait.meta["margins"]["delta2_psi"], rel=1e-5)
