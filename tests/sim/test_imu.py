"""The hip IMU of the paper's section 5.4.2: q1 reconstructed from double-integrated hip accelerations."""

import casadi as ca
import numpy as np
import pytest

from hinfwalk.control import Controller
from hinfwalk.sim import SimOptions, simulate
from hinfwalk.sim.disturbances import HipForce, MeasurementSine
from hinfwalk.sim.sensors import IMUSensor, JointSensor

Q0 = np.array([np.pi / 2 + 0.01, 0.0, 0.0, -0.4, 0.8])  # one-leg stance, swing foot lifted


class PositionPD(Controller):
    """PD on the measured joint positions only (finite-difference velocity).

    Its state z = (previous q_a (4), last measurement y (5)) is logged by the
    simulator, so ``res.controller_state[k + 1, 4]`` is the q1 the sensor gave
    at sample k.
    """

    name = "position_pd"
    measures_velocities = False
    n_state = 9

    def __init__(self, q_ref, kp=100.0, kd=5.0):
        self.q_ref = np.asarray(q_ref, dtype=float)
        self.kp, self.kd = kp, kd

    def initial_state(self, t0, y0):
        y0 = np.asarray(y0, dtype=float).ravel()
        return np.concatenate([y0[1:5], y0])

    def casadi_update(self):
        t, h, y, impact, z = ca.SX.sym("t"), ca.SX.sym("h"), ca.SX.sym("y", 5), ca.SX.sym("impact"), ca.SX.sym("z", 9)
        qa = y[1:5]
        tau = self.kp * (ca.DM(self.q_ref) - qa) - self.kd * (qa - z[:4]) / h
        return ca.Function("position_pd", [t, h, y, impact, z], [tau, ca.vertcat(qa, y)])


def q1_error(res):
    """q1_hat - q1 at every sample but the last."""
    return res.controller_state[1:, 4] - res.q[:-1, 0]


VM = SimOptions(compile=False)  # short runs: the CasADi VM is as fast as compiling


def run(model, sensor, dq0=(-1.0, 0, 0, 0, 0), seed=0, options=VM, **kw):
    return simulate(
        model,
        PositionPD(Q0[1:]),
        Q0,
        np.asarray(dq0, dtype=float),
        steps=1,
        t_max=0.3,
        sensor=sensor,
        seed=seed,
        options=options,
        **kw,
    )


def test_noise_free_imu_tracks_q1(model):
    """precision 0: the error is the integrator's discretization error alone."""
    res = run(model, IMUSensor(precision=0.0), options=SimOptions())  # compiled C chunks
    assert res.meta["compiled_chunks"]
    assert res.status == "t_max", res.fall_reason
    assert np.ptp(res.q[:, 0]) > 0.3  # q1 really moves (0.36 rad)
    err = np.abs(q1_error(res))
    assert err.max() < 2e-5  # measured 1.3e-5 rad over 0.3 s (leapfrog, h = 1 ms)
    # encoders pass through
    assert np.allclose(res.controller_state[1:, 5:9], res.q[:-1, 1:5], atol=1e-15)
    # the first-order 'hold' integrator: same order, larger constant
    hold = np.abs(q1_error(run(model, IMUSensor(precision=0.0, integrator="hold"))))
    assert 1e-4 < hold.max() < 4e-4  # measured 2.4e-4 rad


def test_discretization_error_is_first_order(model):
    e1 = np.abs(q1_error(run(model, IMUSensor(precision=0.0, sample_time=1e-3)))).max()
    e2 = np.abs(q1_error(run(model, IMUSensor(precision=0.0, sample_time=2e-3), sample_time=2e-3))).max()
    assert 1.6 < e2 / e1 < 2.4  # measured 1.9


def test_noisy_imu_random_walk(model):
    """precision 1 %: bounded error, growing like an integrated random walk, reproducible by seed."""
    imu = IMUSensor(precision=0.01)
    sigma = 0.01 * 2.0 * 9.81
    h = 1e-3
    errs = []
    for seed in range(24):
        res = run(model, imu, seed=seed)
        assert res.status == "t_max", res.fall_reason
        errs.append(q1_error(res))
    errs = np.array(errs)  # (seeds, 300)
    again = q1_error(run(model, imu, seed=3))
    assert np.array_equal(again, errs[3])  # deterministic
    assert not np.allclose(errs[0], errs[1])
    assert np.abs(errs).max() < 6e-3  # measured 2.5e-3 rad
    # Leapfrog: p_n = p_0 + h^2 sum_j (n - j) sigma xi_j, so the angle error after n samples
    # has std sigma h^2 sqrt(sum_{m<=n} m^2) / r (r ~ 0.8 m, the hip's distance): 1.4e-4 rad
    # at n = 100, 7.3e-4 rad at n = 299 (over 150 seeds the measured RMS is within 2 %).
    # With 24 seeds, RMS / predicted lies in [0.56, 1.49] with probability 99.9 %.
    r = 0.8
    for n in (100, 299):
        predicted = sigma * h**2 * np.sqrt(np.sum(np.arange(1, n + 1) ** 2)) / r
        rms = np.sqrt(np.mean(errs[:, n] ** 2))
        assert 0.56 < rms / predicted < 1.49, (n, rms, predicted)  # measured 1.09 and 1.21
    # growth ~ n^{3/2}: from 100 to 300 samples, about 5.2x
    growth = np.sqrt(np.mean(errs[:, 299] ** 2) / np.mean(errs[:, 99] ** 2))
    assert 3.0 < growth < 9.0


def test_q1_white_noise_modes(model):
    x = np.concatenate([Q0, np.zeros(5)])
    q1 = Q0[0]
    for mode, level, expected in [("relative", 0.1, 0.1 * abs(q1)), ("absolute", 0.02, 0.02)]:
        imu = IMUSensor(precision=0.0, q1_noise=level, noise_mode=mode)
        assert imu.n_noise == 3
        f = imu.casadi_function(model)
        s0 = imu.initial_state(model, Q0, np.zeros(5))
        y, _ = f(0.0, x, np.zeros(4), s0, np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(10))
        assert float(y[0]) - q1 == pytest.approx(expected, rel=1e-9)
    assert IMUSensor(q1_noise=0.0).n_noise == 2


def test_sensor_function_outputs(model):
    """One evaluation: the offset is added to y, the state advances by the leapfrog step with the true acceleration."""
    imu = IMUSensor(precision=0.0)
    f = imu.casadi_function(model)
    assert imu.n_y == 5 and imu.n_state == 4 and not imu.measures_velocities
    q = Q0 + np.array([-0.2, 0.1, 0.0, 0.0, 0.0])
    dq = np.array([-1.0, 0.5, 0.3, -0.2, 0.1])
    tau = np.array([1.0, -2.0, 0.5, 3.0])
    p, v = imu.hip_state(model, q, dq)
    s = np.concatenate([p, v])
    off = np.array([0.01, -0.02, 0.03, 0.0, 0.05])
    y, s_next = f(0.0, np.concatenate([q, dq]), tau, s, np.zeros(2), 0.0, np.concatenate([off, np.zeros(5)]))
    assert np.allclose(np.asarray(y).ravel(), q + off, atol=1e-13)
    # the acceleration, checked against a finite difference of the hip velocity along the flow
    ddq = model.forward_dynamics(q, dq, tau)
    eps = 1e-6
    _, v2 = imu.hip_state(model, q + eps * dq, dq + eps * ddq)
    _, v1 = imu.hip_state(model, q - eps * dq, dq - eps * ddq)
    a = (v2 - v1) / (2 * eps)
    s_next = np.asarray(s_next).ravel()
    h = imu.sample_time
    assert np.allclose(s_next[2:], v + h * a, atol=1e-9)
    assert np.allclose(s_next[:2], p + h * s_next[2:], atol=1e-15)
    # a disturbance given to the sensor is felt by the accelerometer
    imu_f = IMUSensor(precision=0.0, disturbance=HipForce(force=(50.0, 0.0)))
    _, s_f = imu_f.casadi_function(model)(0.0, np.concatenate([q, dq]), tau, s, np.zeros(2), 0.0, np.zeros(10))
    assert np.asarray(s_f).ravel()[2] > s_next[2] + 1e-3


def test_unactuated_from_hip_is_rabbits_closed_form(model):
    """The generic reconstruction (rotate the robot about the stance foot) equals RABBIT's q1 = atan2(p) - q2 / 2."""
    rng = np.random.default_rng(3)
    imu = IMUSensor()
    for _ in range(20):
        q = Q0 + rng.uniform(-0.3, 0.3, 5)
        p = model.points(q)["hip"] - model.points(q)["stance_foot"]
        assert imu.estimate_unactuated(model, np.concatenate([p, [0.0, 0.0]]), q) == pytest.approx(q[0], abs=1e-13)
        scaled = 0.7 * p  # only the direction of p matters
        assert imu.estimate_unactuated(model, np.concatenate([scaled, [0.0, 0.0]]), q) == pytest.approx(
            np.arctan2(p[1], p[0]) - q[1] / 2, abs=1e-13
        )


def test_initial_state(model):
    dq0 = np.array([-1.0, 0.2, 0.0, 0.1, 0.0])
    hold = IMUSensor(integrator="hold").initial_state(model, Q0, dq0)
    pts = model.points(Q0)
    assert np.allclose(hold[:2], pts["hip"] - pts["stance_foot"], atol=1e-15)
    assert np.allclose(hold[2:], model.point_velocities(Q0, dq0)["hip"], atol=1e-14)
    assert IMUSensor().estimate_unactuated(model, hold, Q0) == pytest.approx(Q0[0], abs=1e-14)
    leap = IMUSensor().initial_state(model, Q0, dq0)
    assert np.array_equal(leap[:2], hold[:2])
    assert 0 < np.linalg.norm(leap[2:] - hold[2:]) < 1e-2  # the half-sample velocity v(-h/2)


# ---- impacts -------------------------------------------------------------------------------


def _strike(model):
    from test_simulator import near_strike_state

    q0, dq0 = near_strike_state(model, 0.0)
    imp = model.impact(q0, dq0)
    return np.concatenate([q0, dq0]), np.concatenate([imp.q, imp.dq])


def test_on_impact_continuity(model):
    """A noise-free estimate at the impact instant stays exact after it (new stance foot, velocity jump)."""
    imu = IMUSensor(precision=0.0)
    x_minus, x_plus = _strike(model)
    s = np.concatenate(imu.hip_state(model, x_minus[:5], x_minus[5:]))
    s_plus = imu.on_impact(model, s, x_minus, x_plus)
    p_true, v_true = imu.hip_state(model, x_plus[:5], x_plus[5:])
    assert np.allclose(s_plus[:2], p_true, atol=1e-14)
    assert np.allclose(s_plus[2:], v_true, atol=1e-13)
    assert np.linalg.norm(v_true - s[2:]) > 0.05  # the impact does change the hip velocity
    assert imu.estimate_unactuated(model, s_plus, x_plus[:5]) == pytest.approx(x_plus[0], abs=1e-13)
    # an orientation error before the impact carries over unchanged (the whole estimate is rotated)
    eps = 0.01
    rot = np.array([[np.cos(eps), -np.sin(eps)], [np.sin(eps), np.cos(eps)]])
    s_rot = np.concatenate([rot @ s[:2], s[2:]])
    s_rot_plus = imu.on_impact(model, s_rot, x_minus, x_plus)
    assert imu.estimate_unactuated(model, s_rot_plus, x_plus[:5]) - x_plus[0] == pytest.approx(eps, abs=1e-12)


def test_on_impact_with_time_to_next_sample(model):
    """With dt_after the mid-sample impact is exact; without it the error is of order dt_after * hip speed."""
    imu = IMUSensor(precision=0.0)
    x_minus, x_plus = _strike(model)
    p_m, v_m = imu.hip_state(model, x_minus[:5], x_minus[5:])
    p_p, v_p = imu.hip_state(model, x_plus[:5], x_plus[5:])
    delta = 0.6e-3
    s_next = np.concatenate([p_m + delta * v_m, v_m])  # extrapolated to the next sample, pre-impact
    exact = imu.on_impact(model, s_next, x_minus, x_plus, dt_after=delta)
    assert np.allclose(exact, np.concatenate([p_p + delta * v_p, v_p]), atol=1e-14)
    rough = imu.on_impact(model, s_next, x_minus, x_plus)
    q1_true_next = np.arctan2(*(p_p + delta * v_p)[::-1]) - x_plus[1] / 2
    err = imu.estimate_unactuated(model, rough, x_plus[:5]) - q1_true_next
    assert 1e-5 < abs(err) < 1e-3  # measured 2.6e-4 rad
    with pytest.raises(ValueError, match="dt_after"):
        imu.on_impact(model, s_next, x_minus, x_plus, dt_after=2e-3)


def test_simulated_impact_keeps_q1_estimate(model):
    from test_simulator import near_strike_state

    q0, dq0 = near_strike_state(model, 0.01)
    imu = IMUSensor(precision=0.0)
    res = simulate(model, PositionPD(q0[1:], 0.0, 0.0), q0, dq0, steps=2, t_max=0.08, sensor=imu, options=VM)
    assert len(res.impact_t) == 1, res.fall_reason
    err = q1_error(res)
    after = res.t[:-1] > res.impact_t[0]
    assert np.abs(err[~after]).max() < 1e-6  # measured 5e-8 rad
    assert np.abs(err[after]).max() < 2e-4  # measured 6.1e-5 rad (impact mid-sample, see on_impact)
    assert np.all(res.step[1:][after] == 1)


# ---- parameters ------------------------------------------------------------------------------


def test_check_sample_time():
    imu = IMUSensor(sample_time=1e-3)
    imu.check_sample_time(1e-3)
    with pytest.raises(ValueError, match="sample_time"):
        imu.check_sample_time(1e-2)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"precision": -0.01}, "precision"),
        ({"precision": 2.0}, "precision"),
        ({"range_g": 0.0}, "range_g"),
        ({"q1_noise": -0.1}, "q1_noise"),
        ({"q1_noise": 1.5}, "q1_noise"),
        ({"noise_mode": "percent"}, "noise_mode"),
        ({"sample_time": 0.0}, "sample_time"),
        ({"sample_time": 0.5}, "sample_time"),
        ({"integrator": "rk4"}, "integrator"),
    ],
)
def test_imu_bad_parameters(kwargs, field):
    with pytest.raises(ValueError, match=field):
        IMUSensor(**kwargs)


def test_imu_needs_position_only_controller(model):
    from hinfwalk.control import ZeroTorque

    with pytest.raises(ValueError, match="q only"):
        simulate(model, ZeroTorque(), Q0, np.zeros(5), steps=1, t_max=0.01, sensor=IMUSensor())
    assert JointSensor(velocities=False).bind(model).n_y == IMUSensor().bind(model).n_y == 5


def test_imu_with_measurement_offset(model):
    """The offset w_y adds to every measured entry, q1_hat included."""
    res = run(model, IMUSensor(precision=0.0), disturbance=MeasurementSine(0.05, 2.0))
    t = res.t[:-1]
    err = q1_error(res) - 0.05 * np.sin(2 * t)
    # measured 2.9e-5 rad: the PD sees the disturbed encoders, so its torque (and the
    # torque-change part of the discretization error) varies more than without the offset
    assert np.abs(err).max() < 6e-5
