"""The output feedback's speed loop yielding to an estimated persistent disturbance (SpeedYield)."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hinfwalk as hw
from hinfwalk.control.config import VARIANT_VALUES, SpeedYieldConfig, controller_config
from hinfwalk.control.output_feedback import SpeedYield
from hinfwalk.sim import HipForce, SimOptions

MEAN = np.array([-0.3, -0.7, 1.4, 0.6])
YIELD = SpeedYield(indices=(0, 3), scales=(10.0, 0.1), forward_only=(True, False), mean_gain=MEAN)


def _gain(d):
    K = ca.DM(np.arange(36.0).reshape(4, 9) - 10.0)
    return np.array(YIELD.gain(K, ca.DM(d))), np.array(K)


# runs that are not about the compiled code: CasADi's VM gives the same numbers as the compiled chunks
# (tests/sim/test_simulator.py) and, for a configuration simulated once, costs less than compiling its chunk
# (cold: 4-10 s of C each)
VM = SimOptions(compile=False)


@pytest.fixture(scope="module")
def gait():
    return hw.load_gait("rabbit")


def test_no_estimate_is_the_design_gain():
    G, K = _gain([0.0, 3.0, -2.0, 0.0])  # hip y and the torso moment do not enter
    np.testing.assert_array_equal(G, K)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-200.0, 200.0),
    st.floats(-200.0, 200.0),
    st.floats(-1.0, 1.0),
)
def test_factor_and_blend(fx, fy, kappa):
    d = [fx, fy, 0.0, kappa]
    a = float(YIELD.factor(ca.DM(d)))
    expected = 1.0 / (1.0 + (max(fx, 0.0) / 10.0) ** 2 + (kappa / 0.1) ** 2)
    assert a == pytest.approx(expected, rel=1e-12)
    assert 0.0 < a <= 1.0
    G, K = _gain(d)
    np.testing.assert_allclose(G[:, 0], a * K[:, 0] + (1 - a) * MEAN, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(G[:, 1:], K[:, 1:])  # only the speed column yields


def test_half_yield_at_the_scale_and_backward_force_keeps_the_loop():
    assert float(YIELD.factor(ca.DM([10.0, 0, 0, 0]))) == pytest.approx(0.5)
    assert float(YIELD.factor(ca.DM([0, 0, 0, -0.1]))) == pytest.approx(0.5)
    assert float(YIELD.factor(ca.DM([-50.0, 0, 0, 0]))) == 1.0


def test_config_variants_and_errors(gait):
    robust = controller_config("hinf_output_feedback", gait)
    assert robust.speed_yield == VARIANT_VALUES["robust"]["speed_yield"]
    assert robust.speed_yield.scales() == {"hip_force_x": 10.0, "impact_map": 0.1}
    assert controller_config("hinf_output_feedback", gait, "paper").speed_yield is None
    # switching the observer (or a channel of it) off switches the variant's yield to it off, not an error
    assert controller_config("hinf_output_feedback", gait, disturbance_observer=False).speed_yield is None
    only_hip = controller_config(
        "hinf_output_feedback", gait, disturbance_observer={"channels": {"hip_force_x": 1000.0}}
    )
    assert only_hip.speed_yield.scales() == {"hip_force_x": 10.0}
    # an explicit yield to a channel the observer does not estimate is an error naming both fields
    with pytest.raises(ValueError, match=r"speed_yield.impact_map.*disturbance_observer.channels"):
        controller_config(
            "hinf_output_feedback",
            gait,
            disturbance_observer={"channels": {"hip_force_x": 1000.0}},
            speed_yield={"impact_map": 0.1},
        )
    with pytest.raises(ValueError, match="speed_yield needs hip_force_x"):
        SpeedYieldConfig()
    with pytest.raises(ValueError, match="hip_force_x"):
        SpeedYieldConfig(hip_force_x=-1.0)
    # a dumped configuration validates to itself, the yield off as false
    off = controller_config("hinf_output_feedback", gait, speed_yield=False)
    assert off.to_table()["speed_yield"] is False
    assert type(off).model_validate(off.to_table()) == off
    assert type(robust).model_validate(robust.to_table()) == robust


def test_yield_walks_a_hip_force_the_design_gain_falls_on(gait):
    # 55 N forward at the hip: with the design's gain the robust output feedback falls (the touchdown impulse
    # leaves the friction cone after 4 steps); yielding to the estimated force it walks
    force = HipForce((55.0, 0.0))
    yielded = hw.controller(gait, "hinf_output_feedback")
    plain = hw.controller(gait, "hinf_output_feedback", speed_yield=False)
    assert yielded.speed_yield is not None and plain.speed_yield is None
    r_plain = hw.simulate(plain, gait.initial_state(), steps=10, disturbance=force, options=VM)
    r_yield = hw.simulate(yielded, gait.initial_state(), steps=10, disturbance=force, options=VM)
    assert r_plain.status == "fall" and "friction cone" in (r_plain.fall_reason or "")
    assert r_yield.status == "completed" and r_yield.steps == 10


def test_undisturbed_walk_barely_moves(gait):
    # on the orbit the estimate stays near zero: the yield changes the undisturbed walk by round-off-sized amounts
    a = hw.simulate(hw.controller(gait, "hinf_output_feedback"), gait.initial_state(), steps=4, options=VM)
    b = hw.simulate(
        hw.controller(gait, "hinf_output_feedback", speed_yield=False), gait.initial_state(), steps=4, options=VM
    )
    assert a.completed and b.completed
    assert np.abs(a.dq - b.dq).max() < 1e-3
