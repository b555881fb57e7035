"""The engine contract (hinfwalk.sim.loop): every engine, run through the shared loop, keeps the same rules.

Like the controller contract test, one test class runs every registered engine.
"""

from __future__ import annotations

import numpy as np
import pytest

import hinfwalk as hw
from hinfwalk.sim import HipForce
from hinfwalk.sim.loop import Engine

FIELDS = ("t", "q", "dq", "torque", "grf", "step", "stance_foot", "controller_state", "measurement", "diagnostics")
IMPACT_FIELDS = ("impact_t", "impact_q_minus", "impact_dq_minus", "impact_q_plus", "impact_dq_plus", "impact_impulse")


@pytest.fixture(scope="module")
def gait():
    return hw.load_gait("rabbit")


@pytest.fixture(scope="module")
def hzd(gait):
    return hw.controller(gait, "hzd")


def _same(a, b):
    for name in FIELDS + IMPACT_FIELDS + ("section_t", "section_x", "section_step"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), name
    assert (a.status, a.fall_reason, a.end_time, a.steps) == (b.status, b.fall_reason, b.end_time, b.steps)


@pytest.mark.parametrize("engine", sorted(hw.ENGINES))
class TestEngineContract:
    def test_an_engine_is_an_engine(self, engine, hzd):
        sim = hw.simulator(hzd, engine=engine)
        assert isinstance(sim, Engine) and sim.engine_name == engine

    def test_a_completed_walk_logs_every_sample_and_every_impact(self, engine, gait, hzd):
        run = hw.simulate(hzd, gait.deviated_initial_state(0.05), steps=2, engine=engine)
        assert run.status == "completed" and run.fall_reason is None and run.steps == 2
        m = len(run.t)
        for name in FIELDS:
            assert len(getattr(run, name)) == m, name
        assert np.all(np.diff(run.t) > 0)
        assert np.all(np.diff(run.step) >= 0) and set(np.unique(run.step)) == {0, 1, 2}
        assert len(run.impact_t) == 2 and np.all((run.impact_t > 0) & (run.impact_t <= run.end_time))
        for name in IMPACT_FIELDS:
            assert len(getattr(run, name)) == 2, name
        # post-impact states are in the new labels: the relabelled pre-impact configuration
        relabel = gait.model.relabel
        for k in range(2):
            assert np.allclose(run.impact_q_plus[k], relabel @ run.impact_q_minus[k], atol=0.05)
        assert len(run.section_t) >= 2 and np.all(np.diff(run.section_t) > 0)
        meta = run.meta
        assert meta["engine"] == engine and meta["controller"] == hzd.name and meta["sample_time"] == 1e-3
        for key in ("robot", "n", "phase_row", "coordinate_labels", "torque_labels", "weight", "wall_time"):
            assert key in meta, key
        assert list(meta["diagnostic_names"]) == list(run.diagnostics.names)

    def test_zero_steps_is_complete_at_once(self, engine, gait, hzd):
        run = hw.simulate(hzd, gait.initial_state(), steps=0, engine=engine)
        assert run.status == "completed" and len(run.t) == 0 and run.steps == 0

    def test_a_fall_says_when_and_why_and_ends_at_the_last_sample(self, engine, gait, hzd):
        run = hw.simulate(hzd, gait.initial_state(), steps=4, engine=engine, disturbance=HipForce((120.0, 0.0)))
        assert run.status == "fall" and "t = " in run.fall_reason
        assert run.end_time == run.t[-1]

    def test_the_time_limit_ends_a_run(self, engine, gait, hzd):
        run = hw.simulate(hzd, gait.initial_state(), steps=4, engine=engine, t_max=0.2)
        assert run.status == "t_max" and run.t[-1] <= 0.2 + 1e-12 and run.steps == 0

    def test_a_batch_is_its_single_runs_bit_for_bit(self, engine, gait, hzd):
        sim = hw.simulator(hzd, engine=engine)
        q0, dq0 = gait.deviated_initial_state(0.05)
        q1, dq1 = gait.initial_state()
        batch = sim.run_batch(np.stack([q0, q1]), np.stack([dq0, dq1]), steps=2)
        assert [r.meta["batch_size"] for r in batch] == [2, 2]
        _same(batch[0], sim.run(q0, dq0, steps=2))
        _same(batch[1], sim.run(q1, dq1, steps=2))

    def test_bad_arguments_name_the_field(self, engine, gait, hzd):
        sim = hw.simulator(hzd, engine=engine)
        q0, dq0 = gait.initial_state()
        with pytest.raises(ValueError, match="steps"):
            sim.run(q0, dq0, steps=-1)
        with pytest.raises(ValueError, match="q0"):
            sim.run(q0[:2], dq0, steps=1)
        with pytest.raises(ValueError, match="different lengths"):
            sim.run_batch(np.stack([q0, q0]), np.stack([dq0, dq0, dq0]), steps=1)

    def test_the_estimate_is_a_run_option(self, engine, gait):
        """An observer's initial estimate given to the run is the controller built with it, bit for bit."""
        from hinfwalk.control.config import controller_config
        from hinfwalk.control.registry import build_controller

        config = controller_config("hinf_output_feedback", gait, "paper")
        q0, dq0 = gait.initial_state()
        estimate = np.concatenate([q0, 1.1 * dq0])
        built = build_controller(gait, config, initial_estimate=estimate)
        nominal = hw.controller(gait, "hinf_output_feedback", variant="paper")
        a = hw.simulate(built, (q0, dq0), steps=1, engine=engine)
        b = hw.simulate(nominal, (q0, dq0), steps=1, engine=engine, estimate=estimate)
        c = hw.simulate(nominal, (q0, dq0), steps=1, engine=engine)
        _same(a, b)
        assert not np.array_equal(a.controller_state[0], c.controller_state[0])

    def test_a_batch_takes_a_terrain_per_run(self, engine, gait, hzd):
        """Runs on other slopes share a batch, each bit for bit its single run on that terrain."""
        sim = hw.simulator(hzd, engine=engine)
        q0, dq0 = gait.initial_state()
        terrains = [hw.SlopeSequence([-3.0]), hw.FlatGround(), hw.SlopeSequence([2.0, -1.0])]
        batch = sim.run_batch(q0, dq0, steps=2, terrains=terrains)
        for res, terrain in zip(batch, terrains):
            _same(res, sim.run(q0, dq0, steps=2, terrain=terrain))
        assert not np.array_equal(batch[0].q, batch[1].q)
        assert [r.meta["terrain"] for r in batch] == ["SlopeSequence", "FlatGround", "SlopeSequence"]
