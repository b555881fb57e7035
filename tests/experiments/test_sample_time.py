"""Long samples: validated range, no minutes-long compile, and the observer substeps that keep them walking."""

import pytest

from hinfwalk.experiments.runner import run_scenario
from hinfwalk.experiments.schema import ScenarioError, load_scenario, scenario_from_dict
from hinfwalk.sim.simulator import COMPILE_MAX_SUBSTEPS


@pytest.mark.parametrize("h", [0.0, 5e-5, 0.2, float("nan")])
def test_sample_time_outside_the_supported_range_is_an_error_that_says_why(h):
    with pytest.raises(ScenarioError, match=r"sample_time must be in \[1e-4, 0.1\] s"):
        scenario_from_dict({"name": "x", "sample_time": h})


@pytest.mark.parametrize("steps", [True, 2.5])
def test_steps_must_be_an_integer(steps):
    with pytest.raises(ScenarioError, match="steps"):
        scenario_from_dict({"name": "x", "steps": steps})


def test_a_20_ms_sample_runs_in_the_vm_and_walks_with_observer_substeps():
    sc = scenario_from_dict({**load_scenario("undisturbed").model_dump(), "sample_time": 0.02, "steps": 4})
    assert sc.controller.observer_substeps == 10  # one per 2 ms
    run = run_scenario(sc)
    assert run.result.meta["plant_substeps_per_sample"] == 20 > COMPILE_MAX_SUBSTEPS
    assert run.result.meta["compiled"] is False
    assert run.metrics["status"] == "completed" and run.metrics["steps"] == 4
    assert abs(run.result.torque).max() <= 150.0 + 1e-9  # the robust variant's motor limit


def test_the_observer_default_takes_one_substep_per_2_ms():
    assert scenario_from_dict({"name": "x", "sample_time": 0.001}).controller.observer_substeps == 1
    assert scenario_from_dict({"name": "x", "sample_time": 0.002}).controller.observer_substeps == 1
    assert scenario_from_dict({"name": "x", "sample_time": 0.005}).controller.observer_substeps == 3
    assert scenario_from_dict({"name": "x", "sample_time": 0.01}).controller.observer_substeps == 5
    assert (
        scenario_from_dict(
            {"name": "x", "sample_time": 0.02, "controller": {"observer_substeps": 3}}
        ).controller.observer_substeps
        == 3
    )
