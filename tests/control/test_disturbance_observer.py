"""The disturbance-estimating observer: augmented synthesis, detectability, the estimate, its impact rule."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hinfwalk.control.config import VARIANT_VALUES, DisturbanceObserverConfig, controller_config
from hinfwalk.control.disturbance_observer import (
    DetectabilityError,
    DisturbanceModel,
    augmented_filter_system,
    check_detectability,
)
from hinfwalk.control.output_feedback import HinfOutputFeedback, design_output_feedback
from hinfwalk.control.state_feedback import design_state_feedback
from hinfwalk.gait import load
from hinfwalk.sim import HipForce, ImpactPerturbation, SimOptions, Simulator

# runs that are not about the compiled code: CasADi's VM gives the same numbers as the compiled chunks
# (tests/sim/test_simulator.py) and, for a configuration simulated once, costs less than compiling its chunk
# (cold: 2-5 s of C each)
VM = SimOptions(compile=False)

HIP = DisturbanceModel(("hip_force_x", "hip_force_y"), (1000.0, 1000.0))


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def sf(gait):
    return design_state_feedback(gait.model, gait)


@pytest.fixture(scope="module")
def design(gait, sf):
    return design_output_feedback(
        gait.model,
        gait,
        state_feedback=sf,
        disturbance=DisturbanceModel(("hip_force_x", "hip_force_y", "impact_map"), (1000.0, 1000.0, 0.05)),
    )


def test_augmented_design_is_a_valid_filter(design):
    n = 5
    assert design.n_disturbance == 3
    assert design.Z.n == 2 * n + 3 and design.P.n == 2 * n
    assert all(c["ok"] for c in design.conditions.values()), design.conditions
    assert design.Z.eigenvalues.min() > 0 and design.Z.spectral_radius < 1
    t, P, L, K = design.tables()
    assert L.shape == (len(t), 2 * n + 3, n) and P.shape == (len(t), 2 * n, 2 * n)
    assert design.meta["detectability"]["detectable"] and design.meta["detectability"]["margin"] > 0.1


def test_augmented_matrices(gait, design):
    aug = augmented_filter_system(design.error, gait.model, design.disturbance)
    n = 5
    # the disturbance enters the velocity rows through D^-1 G, and the velocities nowhere else
    np.testing.assert_array_equal(aug["A"][:, :n, 2 * n :], 0.0)
    assert np.abs(aug["A"][:, n : 2 * n, 2 * n : 2 * n + 2]).max() > 0
    # kappa has no flow, enters the post-impact velocities along dq*(0+) and persists
    np.testing.assert_array_equal(aug["A"][:, :, -1], 0.0)
    np.testing.assert_allclose(aug["jump"][n : 2 * n, -1], design.error.x_star[0, n:])
    assert aug["jump"][-1, -1] == 1.0 and aug["jump_weight"][-1, -1] == pytest.approx(0.05**2)


@pytest.mark.parametrize(
    "channels, match",
    [
        (("ankle_moment", "generalized:1"), "ankle_moment.*generalized:1|generalized:1.*ankle_moment"),
        (
            ("hip_force_x", "torque:stance_knee", "generalized:2"),
            "torque:stance_knee.*generalized:2|generalized:2.*torque:stance_knee",
        ),
    ],
)
def test_an_invisible_combination_is_an_error_that_names_it(gait, channels, match):
    dist = DisturbanceModel(channels, (1.0,) * len(channels))
    q_star = gait.orbit().q[gait.orbit().step]
    with pytest.raises(DetectabilityError, match=match):
        check_detectability(gait.model, dist, q_star)
    # a disturbance that decays is detectable even where it is invisible
    decaying = DisturbanceModel(channels, (1.0,) * len(channels), time_constant=0.1)
    assert check_detectability(gait.model, decaying, q_star)["detectable"]


def test_bad_disturbance_models_are_refused():
    with pytest.raises(ValueError, match="one rate per channel"):
        DisturbanceModel(("hip_force_x",), (1.0, 2.0))
    with pytest.raises(ValueError, match="rate of channel 'hip_force_x'"):
        DisturbanceModel(("hip_force_x",), (0.0,))
    with pytest.raises(ValueError, match="at_impact"):
        DisturbanceModel(("hip_force_x",), (1.0,), at_impact="forget")
    with pytest.raises(ValueError, match="last channel"):
        DisturbanceModel(("impact_map", "hip_force_x"), (0.1, 1.0))


def _run(gait, design, disturbance, steps=6, **kw):
    ctrl = HinfOutputFeedback(gait.model, gait, design, **kw)
    sim = Simulator(gait.model, ctrl, disturbance=disturbance, options=VM)
    q0, dq0 = gait.initial_state()
    return ctrl, sim.run(q0, dq0, steps=steps)


def test_a_constant_hip_force_is_estimated_and_the_velocity_bias_removed(gait, design):
    """Issue 16's acceptance: 12 N forward, |mean(dq1^ - dq1)| <= 0.03 rad/s per step from the third step on."""
    ctrl, res = _run(gait, design, HipForce(force=(12.0, 0.0)))
    assert res.status == "completed" and res.steps == 6
    err = ctrl.estimate_error(res.q, res.dq, res.controller_state)[:, 5]
    bias = [abs(err[res.step == k].mean()) for k in range(2, 6)]
    assert max(bias) <= 0.03, bias
    d = ctrl.disturbance_estimate(res.controller_state)
    late = res.step >= 2
    assert abs(d[late, 0].mean() - 12.0) < 1.0 and abs(d[late, 1].mean()) < 2.0
    # the paper's filter on the same run keeps a bias 5x larger
    plain = design_output_feedback(gait.model, gait, state_feedback=design.state_feedback)
    c0, r0 = _run(gait, plain, HipForce(force=(12.0, 0.0)), steps=2)
    e0 = c0.estimate_error(r0.q, r0.dq, r0.controller_state)[:, 5]
    assert abs(e0[r0.step == 1].mean()) > 5 * max(bias)


def test_the_estimate_persists_or_restarts_at_impacts(gait, sf):
    """at_impact = keep: d^ is the same just after an impact; reset: it is zero."""
    for rule in ("keep", "reset"):
        d = design_output_feedback(
            gait.model,
            gait,
            state_feedback=sf,
            disturbance=DisturbanceModel(("hip_force_x", "hip_force_y"), (1000.0, 1000.0), at_impact=rule),
        )
        ctrl = HinfOutputFeedback(gait.model, gait, d)
        z = ctrl.nominal_state(gait.theta_minus)
        z[10:12] = [12.0, -3.0]
        zp = np.array(ctrl.casadi_sample_reset()(z)).ravel()
        np.testing.assert_allclose(zp[10:12], [12.0, -3.0] if rule == "keep" else [0.0, 0.0])


def test_a_persistent_impact_map_error_is_learned(gait, design):
    """Post-impact velocities 10 % too large at every impact: kappa^ approaches 0.1 within a few steps."""
    ctrl, res = _run(gait, design, ImpactPerturbation(0.10), steps=6)
    assert res.status == "completed"
    kappa = ctrl.disturbance_estimate(res.controller_state)[:, -1]
    last = kappa[res.step == 5]
    assert abs(last.mean() - 0.10) < 0.02, last.mean()


def test_the_estimate_starts_at_the_measured_positions(gait, design):
    """initial_positions = "measured": the first sample takes q^ from y (velocities from the estimate);
    "nominal" keeps it.
    """
    q0, dq0 = gait.deviated_initial_state(0.075)
    for mode in ("measured", "nominal"):
        ctrl = HinfOutputFeedback(gait.model, gait, design, initial_positions=mode)
        z0 = ctrl.initial_state(0.0, None)
        _, z1 = ctrl.update(0.0, 1e-6, q0, False, z0)
        # after a microsecond the estimate is still where it started (within 1 % of the initial position error)
        start = q0 if mode == "measured" else ctrl.initial_estimate[:5]
        gap = np.abs(q0 - ctrl.initial_estimate[:5]).max()
        assert np.abs(z1[:5] - start).max() < 0.01 * gap
        assert (z1[-1] == 1.0) if mode == "measured" else (ctrl.n_state == len(z0))
    # 7.5 % off with the observer on the nominal start: the initial position error is read as a force
    runs = {}
    for mode in ("measured", "nominal"):
        ctrl = HinfOutputFeedback(gait.model, gait, design, initial_positions=mode)
        runs[mode] = Simulator(gait.model, ctrl, options=VM).run(q0, dq0, steps=2)
    assert runs["measured"].completed and runs["measured"].steps == 2


# ---- the rates follow the controller's sample time --------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(h1=st.floats(1e-3, 0.1), h2=st.floats(1e-3, 0.1))
def test_rates_keep_the_increment_per_sample_and_compose(h1, h2):
    cfg = VARIANT_VALUES["robust"]["disturbance_observer"]
    assert cfg.sample_time == 1e-3
    one = cfg.scaled_to_sample_time(h1)
    for k, r in cfg.channels.items():
        if k == "impact_map":
            assert one.channels[k] == r  # a fraction per impact: no time in it
        elif h1 > 1e-3 * (1 + 1e-12):
            assert np.isclose(one.channels[k] * np.sqrt(h1), r * np.sqrt(1e-3), rtol=1e-13)
        else:
            assert one is cfg  # a faster controller keeps the stated rates
    two = one.scaled_to_sample_time(h2)
    direct = cfg.scaled_to_sample_time(max(h1, h2))
    for k in cfg.channels:
        assert np.isclose(two.channels[k], direct.channels[k], rtol=1e-13)


def test_the_configuration_states_the_rates_of_its_sample_time(gait):
    at_1ms = controller_config("hinf_output_feedback", gait, sample_time=1e-3).disturbance_observer
    assert at_1ms == VARIANT_VALUES["robust"]["disturbance_observer"]
    assert controller_config("hinf_output_feedback", gait).disturbance_observer == at_1ms
    slow = controller_config("pd_luenberger", gait, sample_time=0.032).disturbance_observer
    assert slow.sample_time == 0.032
    assert np.isclose(slow.channels["hip_force_x"], 1000.0 * np.sqrt(1e-3 / 0.032), rtol=1e-15)
    assert np.isclose(slow.channels["torso_moment"], 50.0 * np.sqrt(1e-3 / 0.032), rtol=1e-15)
    assert slow.channels["impact_map"] == 0.05
    # rates given without a sample time hold at every sample time
    given_rates = {"channels": {"hip_force_x": 300.0}}
    cfg = controller_config("hinf_output_feedback", gait, sample_time=0.032, disturbance_observer=given_rates)
    assert cfg.disturbance_observer.channels == {"hip_force_x": 300.0} and cfg.disturbance_observer.sample_time is None
    with pytest.raises(ValueError, match="sample_time"):
        DisturbanceObserverConfig(channels={"hip_force_x": 1.0}, sample_time=0.0)


@pytest.mark.slow
def test_the_robust_output_feedback_walks_32_ms_samples(gait):
    """With the 1 ms rates it slipped from 22 ms samples on (the filter too fast for its samples)."""
    import hinfwalk as hw

    h = 0.032
    ctrl = hw.controller(gait, "hinf_output_feedback", **_sample_time_config(gait, h))
    res = hw.simulate(ctrl, gait.initial_state(), steps=10, sample_time=h)
    assert res.status == "completed" and res.steps == 10, res.fall_reason


def _sample_time_config(gait, h):
    cfg = controller_config("hinf_output_feedback", gait, sample_time=h)
    return {"observer_substeps": cfg.observer_substeps, "disturbance_observer": cfg.disturbance_observer}
