"""The controller contract, checked on every registered controller (and the model-free ones), on two robots.

For each controller: ``bind`` then sizes (state, labels, nominal state,
measurement, torque) agree with each other and with the robot; ``update``
equals ``casadi_update``; on the orbit with the nominal internal state every
controller commands the zero-dynamics torque (the HZD one); the sampled update
is consistent with the continuous form (same torque, (z+ - z)/h -> dz/dt).
"""

import numpy as np
import pytest

from hinfwalk.control import ConstantTorque, Controller, HZDController, JointPD, ZeroTorque
from hinfwalk.control.config import HZDConfig, controller_config
from hinfwalk.control.registry import (
    CONTROLLERS,
    build_controller,
    controller_entry,
    controller_names,
    register_controller,
    unregister_controller,
)
from hinfwalk.control.synthesis import Syntheses
from hinfwalk.gait import load

ROBOTS = ["rabbit", "three_link"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    gait = load(request.param)
    return gait, Syntheses(gait)


def _config(name, variant, gait):
    return controller_config(name, gait, variant)  # robust: the robot's torque limit


def _orbit_point(gait, share=0.4):
    theta = gait.theta_plus + share * (gait.theta_minus - gait.theta_plus)
    q, dq = gait.state_on_section(theta)
    return theta, q, dq, float(gait.orbit().time_at(theta))


def _measure(ctrl, q, dq):
    return np.concatenate([q, dq]) if ctrl.measures_velocities else np.asarray(q, dtype=float)


@pytest.mark.parametrize("variant", ["paper", "robust"])
@pytest.mark.parametrize("name", controller_names())
def test_registered_controller_contract(robot, name, variant):
    gait, syntheses = robot
    m = gait.model
    ctrl = build_controller(gait, _config(name, variant, gait), syntheses).bind(m)
    entry = controller_entry(name)
    assert ctrl.measures_velocities == entry.measures_velocities
    n_z = int(ctrl.n_state)
    assert len(ctrl.state_labels) == n_z and len(set(ctrl.state_labels)) == n_z
    theta, q, dq, t = _orbit_point(gait)
    z = ctrl.nominal_state(theta)
    assert z.shape == (n_z,)
    y = _measure(ctrl, q, dq)
    fn = ctrl.casadi_update()
    assert fn.size1_in(2) == y.size == (2 * m.n if ctrl.measures_velocities else m.n)
    assert fn.size1_in(4) == n_z and fn.size1_out(0) == m.n_u and fn.size1_out(1) == n_z
    h = 1e-3
    tau, z_next = ctrl.update(t, h, y, False, z)
    out = fn(t, h, y, 0.0, z)
    assert tau.shape == (m.n_u,) and z_next.shape == (n_z,)
    np.testing.assert_array_equal(tau, np.asarray(out[0]).ravel())
    np.testing.assert_array_equal(z_next, np.asarray(out[1]).ravel())
    # on the orbit, every controller commands the zero-dynamics torque (that of the HZD controller)
    hzd = build_controller(gait, _config("hzd", variant, gait), syntheses).bind(m)
    tau_star, _ = hzd.update(t, h, np.concatenate([q, dq]), False, hzd.nominal_state(theta))
    scale = max(1.0, float(np.abs(tau_star).max()))
    assert np.abs(tau - tau_star).max() <= 1e-6 * scale, (tau, tau_star)
    # the continuous form: the same torque, and the sampled state update is its Euler step to O(h^2)
    cont = ctrl.casadi_continuous()
    if cont is not None:
        tau_c, dz = (np.asarray(v).ravel() for v in cont(t, y, z))
        assert np.abs(tau_c - tau).max() <= 1e-6 * scale
        if n_z:
            # (z+ - z)/h - dz/dt = O(h): small at h = 1 us, or (for the large gains of a disturbance
            # estimate, O(h L q')) shrinking tenfold with h
            errs = []
            for hs in (1e-6, 1e-7):
                _, z_small = ctrl.update(t, hs, y, False, z)
                errs.append(np.abs((z_small - z) / hs - dz).max())
            tol = 1e-3 * max(1.0, float(np.abs(dz).max()))
            assert errs[0] <= tol or errs[1] <= 0.15 * errs[0], (errs, dz)


@pytest.mark.parametrize(
    "make",
    [
        lambda m: ZeroTorque(),
        lambda m: ConstantTorque(np.full(m.n_u, 2.0)),
        lambda m: JointPD(np.zeros(m.n_u), 100.0, 10.0),
    ],
    ids=["zero", "constant", "joint_pd"],
)
def test_model_free_controllers_python_update_equals_casadi(robot, make):
    gait, _ = robot
    m = gait.model
    ctrl = make(m).bind(m)
    _, q, dq, t = _orbit_point(gait)
    y = _measure(ctrl, q, dq)
    fn = ctrl.casadi_update()
    tau, z_next = ctrl.update(t, 1e-3, y, False, np.zeros(ctrl.n_state))
    out = fn(t, 1e-3, y, 0.0, np.zeros(ctrl.n_state))
    assert tau.shape == (m.n_u,)
    np.testing.assert_allclose(tau, np.asarray(out[0]).ravel(), rtol=0, atol=1e-12)


def test_unknown_controller_is_an_error_listing_the_known_ones():
    with pytest.raises(ValueError, match="hinf_output_feedback.*got 'lqr'"):
        controller_entry("lqr")


def test_register_a_controller_and_use_it_in_a_scenario():
    from hinfwalk.experiments.runner import run_scenario
    from hinfwalk.experiments.schema import scenario_from_dict

    def build(gait, config, designs, initial_estimate=None):
        return HZDController(gait.model, gait, kp=config.kp, kd=config.kd)

    register_controller(
        "test_plain_hzd",
        build,
        summary="HZD without shaping",
        measures_velocities=True,
        config=HZDConfig,
        controller_class=HZDController,
        replace=True,
    )
    try:
        with pytest.raises(ValueError, match="already registered"):
            register_controller("test_plain_hzd", build, summary="again", measures_velocities=True)
        sc = scenario_from_dict(
            {"name": "mine", "robot": "three_link", "steps": 3, "controller": {"type": "test_plain_hzd", "kp": 300.0}}
        )
        assert isinstance(sc.controller, HZDConfig) and sc.controller.kp == 300.0
        run = run_scenario(sc)
        assert run.metrics["status"] == "completed" and run.metrics["steps"] == 3
    finally:
        unregister_controller("test_plain_hzd")
    with pytest.raises(Exception, match="test_plain_hzd"):
        scenario_from_dict({"name": "mine", "controller": {"type": "test_plain_hzd"}})


def test_an_incomplete_controller_fails_at_definition_and_at_registration():
    with pytest.raises(TypeError, match="neither casadi_update"):

        class NoUpdate(Controller):
            name = "no_update"

    class Base(Controller, abstract=True):  # an intermediate base may leave the update to its subclasses
        pass

    with pytest.raises(TypeError, match="neither casadi_update"):
        register_controller(
            "test_incomplete", lambda *a, **k: None, summary="x", measures_velocities=True, controller_class=Base
        )
    assert "test_incomplete" not in CONTROLLERS


def test_a_field_of_another_family_is_an_error_naming_it():
    from hinfwalk.experiments.schema import ScenarioError, scenario_from_dict

    with pytest.raises(ScenarioError, match=r"controller\.rho3"):
        scenario_from_dict({"name": "x", "controller": {"type": "hzd", "rho3": 10.0}})
    with pytest.raises(ScenarioError, match=r"controller\.kp"):
        scenario_from_dict({"name": "x", "controller": {"type": "hinf_output_feedback", "kp": 10.0}})
