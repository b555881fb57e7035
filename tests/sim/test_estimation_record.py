"""The estimation record counts the steps a run walked: no trailing sample after the last impact, the fall step kept."""

import numpy as np
import pytest

import hinfwalk as hw
from hinfwalk.sim import HipForce
from hinfwalk.sim.metrics import estimation_record


@pytest.fixture(scope="module")
def gait():
    return hw.load_gait("three_link")


def test_a_completed_run_has_one_entry_per_step_and_no_post_impact_sample(gait):
    ctrl = hw.controller(gait, "hinf_output_feedback")
    res = hw.simulate(ctrl, gait.deviated_initial_state(0.02), steps=4)
    assert res.status == "completed" and res.steps == 4
    trailing = int(np.sum(res.step == res.steps))
    assert trailing >= 1  # logged after the last impact, before the controller learns of it
    rec = estimation_record(res, first_steady_step=1)
    assert all(len(v) == 4 for v in rec["error_per_step"].values())
    n = gait.model.n
    err = res.controller_state[:, n] - res.dq[:, 0]
    counted = (res.step >= 1) & (res.step < 4)
    assert rec["bias_steady"]["dq1"] == pytest.approx(float(np.mean(err[counted])), abs=0.0)
    assert abs(err[res.step == res.steps]).max() > 10 * abs(err[counted]).mean()  # what the record leaves out


def test_a_run_that_falls_keeps_its_last_step(gait):
    ctrl = hw.controller(gait, "hinf_output_feedback")
    # CasADi's VM: the same numbers as the compiled chunk, without 3-5 s of C for this one run
    res = hw.simulate(
        ctrl, gait.initial_state(), steps=6, disturbance=HipForce((400.0, 0.0)), options=hw.SimOptions(compile=False)
    )
    assert res.status == "fall"
    rec = estimation_record(res)
    assert len(rec["error_per_step"]["dq1"]) == int(res.step.max()) + 1
