"""The sensor and disturbance contracts: every shipped plug-in keeps the interface the engines rely on.

As the controller and engine contract tests, one test class per interface runs every shipped plug-in:
sizes of the CasADi signatures, the state and impact hooks, and the run-time magnitudes (a copy with
symbols in place of the magnitudes gives the same numbers, and a plug-in of the same structure with other
magnitudes shares the compiled simulator).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hinfwalk.gait import load
from hinfwalk.sim import (
    CompositeDisturbance,
    HipForce,
    HipPush,
    ImpactPerturbation,
    IMUSensor,
    JointFriction,
    JointSensor,
    MeasurementBias,
    MeasurementSine,
    NoDisturbance,
    RandomGeneralizedForce,
)


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


SENSORS = {
    "joints": lambda: JointSensor(velocities=True),
    "joints_noisy": lambda: JointSensor(velocities=True, position_noise=1e-3, velocity_noise=1e-2),
    "positions": lambda: JointSensor(velocities=False, position_noise=1e-3),
    "imu": lambda: IMUSensor(),
}

DISTURBANCES = {
    "none": lambda: NoDisturbance(),
    "hip_force": lambda: HipForce((7.0, -2.0)),
    "push": lambda: HipPush(impulse=(12.0, 0.0)),
    "friction": lambda: JointFriction(coefficients=(0.0, 4.2, 2.04, 2.04, 4.2)),
    "impact_map": lambda: ImpactPerturbation(0.05),
    "bias": lambda: MeasurementBias(0.01),
    "sine": lambda: MeasurementSine(0.02),
    "random": lambda: RandomGeneralizedForce(amplitude=3.0, duration=2.0, seed=3),
    "composite": lambda: CompositeDisturbance([HipForce((5.0, 0.0)), ImpactPerturbation(0.02), MeasurementSine(0.01)]),
}


def _numbers(f: ca.Function, args) -> list[np.ndarray]:
    return [np.asarray(v, dtype=float).ravel() for v in f.call(args)]


@pytest.mark.parametrize("name", sorted(SENSORS))
class TestSensorContract:
    def test_signature_sizes(self, name, gait):
        model = gait.model
        sensor = SENSORS[name]().bind(model)
        f = sensor.casadi_function(model)
        n, n_u = model.n, model.n_u
        assert [f.size1_in(i) for i in range(f.n_in())] == [1, 2 * n, n_u, sensor.n_state, sensor.n_noise, 1, 2 * n]
        assert [f.size1_out(i) for i in range(f.n_out())] == [sensor.n_y, sensor.n_state]
        assert sensor.n_y == (2 * n if sensor.measures_velocities else n)

    def test_states_and_the_impact_hook(self, name, gait):
        model = gait.model
        sensor = SENSORS[name]().bind(model)
        q0, dq0 = gait.initial_state()
        s0 = np.asarray(sensor.initial_state(model, q0, dq0), dtype=float)
        assert s0.shape == (sensor.n_state,) and np.all(np.isfinite(s0))
        x = np.concatenate([q0, dq0])
        y, s1 = _numbers(
            sensor.casadi_function(model),
            [0.0, x, np.zeros(model.n_u), s0, np.zeros(sensor.n_noise), 0.0, np.zeros(2 * model.n)],
        )
        assert y.shape == (sensor.n_y,) and np.all(np.isfinite(y)) and s1.shape == (sensor.n_state,)
        assert np.allclose(y[: model.n], q0, atol=1e-9) or name == "imu"  # noise-free: the positions
        s2 = np.asarray(sensor.on_impact(model, s1, x, x, dt_after=5e-4), dtype=float)
        assert s2.shape == (sensor.n_state,)

    def test_magnitudes_are_run_time_parameters(self, name, gait):
        model = gait.model
        sensor = SENSORS[name]().bind(model)
        p = ca.SX.sym("p", sensor.n_parameters)
        symbolic = sensor.symbolic(p).bind(model)
        q0, dq0 = gait.initial_state()
        args = [0.1, np.concatenate([q0, dq0]), np.ones(model.n_u), sensor.initial_state(model, q0, dq0)]
        args += [np.full(sensor.n_noise, 0.3), 0.0, np.zeros(2 * model.n)]
        inputs = [ca.SX.sym(f"a{i}", np.size(a)) for i, a in enumerate(args)]
        y_sym, s_sym = symbolic.expressions(model, *inputs)
        g = ca.Function("g", [*inputs, p], [y_sym, s_sym])
        want = _numbers(sensor.casadi_function(model), args)
        got = _numbers(g, [*args, sensor.parameter_values()])
        for a, b in zip(want, got):
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12)
        assert hash(sensor.structure()) == hash(SENSORS[name]().bind(model).structure())


@pytest.mark.parametrize("name", sorted(DISTURBANCES))
class TestDisturbanceContract:
    def test_expression_sizes_and_the_impact_hook(self, name, gait):
        model = gait.model
        dist = DISTURBANCES[name]()
        t, q, dq = ca.SX.sym("t"), ca.SX.sym("q", model.n), ca.SX.sym("dq", model.n)
        w = ca.densify(ca.reshape(dist.generalized_force(model, t, q, dq), -1, 1))
        assert w.shape == (model.n_e, 1)
        off = ca.densify(ca.reshape(dist.measurement_offset(t, model.n), -1, 1))
        assert off.shape == (model.n, 1)
        q0, dq0 = gait.initial_state()
        qp, dqp = dist.impact(1, q0.copy(), dq0.copy())
        assert np.shape(qp) == (model.n,) and np.shape(dqp) == (model.n,)
        assert np.all(np.isfinite(qp)) and np.all(np.isfinite(dqp))

    def test_magnitudes_are_run_time_parameters(self, name, gait):
        model = gait.model
        dist = DISTURBANCES[name]()
        assert dist.parameter_values().shape == (dist.n_parameters,)
        p = ca.SX.sym("p", dist.n_parameters)
        t, q, dq = ca.SX.sym("t"), ca.SX.sym("q", model.n), ca.SX.sym("dq", model.n)
        q0, dq0 = gait.initial_state()
        for expr in (lambda d: d.generalized_force(model, t, q, dq), lambda d: d.measurement_offset(t, model.n)):
            numeric = ca.Function("n", [t, q, dq], [ca.densify(ca.reshape(expr(dist), -1, 1))])
            symbolic = ca.Function("s", [t, q, dq, p], [ca.densify(ca.reshape(expr(dist.symbolic(p)), -1, 1))])
            for time in (0.0, 0.85, 1.7):
                a = np.asarray(numeric(time, q0, dq0), dtype=float)
                b = np.asarray(symbolic(time, q0, dq0, dist.parameter_values()), dtype=float)
                assert np.allclose(a, b, rtol=1e-12, atol=1e-12)
        assert hash(dist.structure()) == hash(DISTURBANCES[name]().structure())
