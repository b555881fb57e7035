"""An observer-based controller told an external force (ObserverBasedController.with_known_force)."""

import numpy as np
import pytest

import hinfwalk as hw
from hinfwalk.sim import HipForce, HipPush, SimOptions

# runs that are not about the compiled code: CasADi's VM gives the same numbers as the compiled chunks
# (tests/sim/test_simulator.py) and, for a controller simulated once, costs less than compiling its chunk
VM = SimOptions(compile=False)


@pytest.fixture(scope="module")
def gait():
    return hw.load_gait("rabbit")


@pytest.fixture(scope="module")
def robust(gait):
    return hw.controller(gait, "hinf_output_feedback")


def _update(ctrl, t, y, z):
    out = ctrl.casadi_update()(t, 1e-3, y, 0.0, z)
    return [np.array(o).ravel() for o in out]


def _sample_inputs(ctrl, gait, seed=0):
    rng = np.random.default_rng(seed)
    q, dq = gait.initial_state()
    z = ctrl.initial_state(0.0, None)
    z[: 2 * len(q)] += rng.normal(0, 0.01, 2 * len(q))
    return q + rng.normal(0, 1e-3, len(q)), z


def test_a_zero_known_force_changes_nothing(gait, robust):
    informed = robust.with_known_force(HipForce((0.0, 0.0)))
    for seed in range(3):
        y, z = _sample_inputs(robust, gait, seed)
        for a, b in zip(_update(robust, 0.3, y, z), _update(informed, 0.3, y, z)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_the_force_is_known_from_after_on_and_the_original_is_unchanged(gait, robust):
    push = HipPush((20000.0, 0.0), start=0.0, duration=10.0)  # 2000 N
    informed = robust.with_known_force(push, after=0.5)
    assert robust.known_force is None and informed.known_force == (push, 0.5)
    y, z = _sample_inputs(robust, gait)
    before = _update(informed, 0.499, y, z)
    for a, b in zip(_update(robust, 0.499, y, z), before):
        np.testing.assert_array_equal(a, b)  # a sample before `after` sees no force
    after = _update(informed, 0.5, y, z)
    plain = _update(robust, 0.5, y, z)
    # 2000 N forward at the hip: the observer's velocity prediction and the torque both change
    assert np.max(np.abs(after[1][5:10] - plain[1][5:10])) > 1e-2
    assert np.max(np.abs(after[0] - plain[0])) > 1.0


def test_knowing_a_constant_force_removes_the_estimation_bias(gait):
    """The paper's filter (17) (no disturbance model) under a constant 5 N forward hip force is biased on q1'
    (issue 16: 0.04-0.07 rad/s per step); told the force, its model is the plant's again and the bias goes."""
    ctrl = hw.controller(gait, "hinf_output_feedback", variant="paper")
    force = HipForce((5.0, 0.0))
    bias = {}
    for name, c in (("plain", ctrl), ("informed", ctrl.with_known_force(force))):
        r = hw.simulate(c, gait.initial_state(), steps=3, disturbance=force, options=VM)
        assert r.status == "completed"
        err = c.estimate_error(r.q, r.dq, r.controller_state)[:, 5]
        late = r.step >= 1
        bias[name] = abs(float(np.mean(err[late])))
    assert bias["plain"] > 0.03
    assert bias["informed"] < 0.1 * bias["plain"]


def test_bad_input_names_the_field(robust):
    with pytest.raises(ValueError, match="generalized_force"):
        robust.with_known_force(12.0)
    with pytest.raises(ValueError, match="after must be a finite time >= 0"):
        robust.with_known_force(HipForce((1.0, 0.0)), after=-1.0)
