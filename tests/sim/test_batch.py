"""Run-time magnitudes and batched runs: the same compiled code for other magnitudes,
batches equal to single runs bit for bit.
"""

import casadi as ca
import numpy as np
import pytest

from hinfwalk.control import ZeroTorque
from hinfwalk.control.hzd import HZDController
from hinfwalk.gait import load
from hinfwalk.model.description import load_description
from hinfwalk.sim import (
    CompositeDisturbance,
    HipForce,
    HipPush,
    IMUSensor,
    JointFriction,
    JointSensor,
    MeasurementSine,
    SimOptions,
    Simulator,
    SlopeSequence,
)

RABBIT_FRICTION = load_description("rabbit").disturbances.joint_friction  # (88)


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def hzd(gait):
    return HZDController(gait.model, gait)


def _generated_source(sim: Simulator) -> str:
    cg = ca.CodeGenerator("chunk.c", {"with_header": False})
    cg.add(sim._chunk_fn)
    return cg.dump()


def test_magnitudes_are_not_compiled_in(gait, hzd):
    """Two disturbances that differ only in magnitudes generate the same C code (one compilation for a whole sweep)."""
    opts = SimOptions(compile=False, chunk=8)
    a = Simulator(
        gait.model, hzd, disturbance=CompositeDisturbance([HipForce((5.0, 0.0)), MeasurementSine(0.01)]), options=opts
    )
    b = Simulator(
        gait.model, hzd, disturbance=CompositeDisturbance([HipForce((-9.0, 2.0)), MeasurementSine(0.07)]), options=opts
    )
    c = Simulator(
        gait.model,
        hzd,
        disturbance=CompositeDisturbance([HipForce((5.0, 0.0), start=0.5), MeasurementSine(0.01)]),
        options=opts,
    )
    assert _generated_source(a) == _generated_source(b)
    assert _generated_source(a) != _generated_source(c)  # the start time is structure, not a magnitude
    assert a.accepts(b.disturbance) and not a.accepts(c.disturbance)


def test_run_with_other_magnitudes_equals_a_fresh_simulator(gait, hzd):
    q0, dq0 = gait.initial_state()
    sim = Simulator(gait.model, hzd, disturbance=HipForce((5.0, 0.0)))
    other = HipForce((12.0, -3.0))
    reused = sim.run(q0, dq0, steps=3, disturbance=other)
    fresh = Simulator(gait.model, hzd, disturbance=other).run(q0, dq0, steps=3)
    assert reused == fresh
    assert reused.impact_t[0] != sim.run(q0, dq0, steps=3).impact_t[0]  # the magnitude did change the run


def test_other_structure_is_refused_with_a_clear_error(gait, hzd):
    q0, dq0 = gait.initial_state()
    sim = Simulator(gait.model, hzd, disturbance=HipForce((5.0, 0.0)))
    with pytest.raises(ValueError, match="only magnitudes may change between runs"):
        sim.run(q0, dq0, steps=1, disturbance=HipPush((5.0, 0.0)))
    with pytest.raises(ValueError, match="only magnitudes may change"):
        sim.run(q0, dq0, steps=1, sensor=JointSensor(velocities=True, position_noise=1e-3))  # noise adds inputs
    with pytest.raises(TypeError, match="disturbance must be"):
        sim.run(q0, dq0, steps=1, disturbance="push")


def test_batch_equals_single_runs_bit_for_bit(gait, hzd):
    """Initial states, magnitudes and terrain in one batch: each result is the single run's,
    and falls end their slot.
    """
    m = gait.model
    q0, dq0 = gait.initial_state()
    sim = Simulator(
        m,
        hzd,
        disturbance=JointFriction(RABBIT_FRICTION),
        terrain=SlopeSequence([1.0, -1.0]),
        options=SimOptions(chunk=32),
    )
    scales = [0.0, 0.5, 1.0, 1.5, 40.0]  # 40 x the paper's friction: a fall within a step
    dists = [JointFriction(tuple(s * c for c in (0.0, 2.1, 1.02, 1.02, 2.1))) for s in scales]
    dq = np.array([dq0 * (1.0 + 0.02 * k) for k in range(len(scales))])
    batch = sim.run_batch(q0, dq, steps=4, disturbances=dists)
    assert len(batch) == len(scales)
    for k, res in enumerate(batch):
        single = sim.run(q0, dq[k], steps=4, disturbance=dists[k])
        assert res == single, k
        assert res.meta["batch_size"] == len(scales)
    assert batch[-1].status == "fall" and all(r.status == "completed" for r in batch[:-1])


def test_batch_with_noise_seeds_and_a_stateful_sensor(gait):
    """Seeds give each run its own noise; the IMU's state and its impact correction follow each run."""
    from hinfwalk.control.config import controller_config
    from hinfwalk.control.registry import build_controller

    m = gait.model
    ctrl = build_controller(gait, controller_config("pd_luenberger", gait, "paper"))
    q0, dq0 = gait.initial_state()
    sensors = [IMUSensor(q1_noise=a) for a in (0.001, 0.01, 0.02)]
    sim = Simulator(m, ctrl, sensor=sensors[0], options=SimOptions(chunk=16))
    batch = sim.run_batch(q0, dq0, steps=2, seeds=[1, 2, 3], sensors=sensors)
    for k, res in enumerate(batch):
        assert res == sim.run(q0, dq0, steps=2, seed=k + 1, sensor=sensors[k]), k
    assert not np.array_equal(batch[0].measurement, batch[1].measurement)


def test_batch_errors(gait, hzd, model):
    q0, dq0 = gait.initial_state()
    sim = Simulator(gait.model, hzd)
    with pytest.raises(ValueError, match="different lengths"):
        sim.run_batch(np.tile(q0, (3, 1)), np.tile(dq0, (2, 1)))
    with pytest.raises(ValueError, match="several runs"):
        sim.run_batch(q0, dq0)
    with pytest.raises(ValueError, match="q0 must have shape \\(5,\\)"):
        sim.run_batch(np.zeros((2, 4)), np.zeros((2, 5)))

    class PythonOnly(ZeroTorque):
        def casadi_update(self):
            return None

    py = Simulator(model, PythonOnly())
    with pytest.raises(ValueError, match="casadi_update"):
        py.run_batch(np.tile(q0, (2, 1)), np.tile(dq0, (2, 1)))
