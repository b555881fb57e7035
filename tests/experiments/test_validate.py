"""The MuJoCo validation suite: files, records, the scenario runner on MuJoCo."""

import json

import pytest

from hinfwalk.control.synthesis import Syntheses
from hinfwalk.experiments.runner import ScenarioRun
from hinfwalk.experiments.schema import load_scenario, scenario_from_dict
from hinfwalk.experiments.validate import run_record, run_scenario_mujoco, validate
from hinfwalk.gait import load
from hinfwalk.sim.mujoco import ContactSettings

RECORD_KEYS = {
    "controller",
    "engine",
    "status",
    "steps",
    "period",
    "step_length",
    "poincare_last",
    "peak_torque",
    "stance_slip_mm",
    "airborne_ms",
}


@pytest.fixture(scope="module")
def designs():
    return Syntheses(load("rabbit"))


def test_validate_writes_its_files(tmp_path, designs, monkeypatch):
    # CasADi's VM for what is not compiled yet (the same numbers; the reproduction's validation compiles, for its
    # real-time factors): on a cold cache the slope scenario's chunk and the MuJoCo controllers are ~15 s of C
    monkeypatch.setenv("HINFWALK_COMPILE", "cached")
    slope = load_scenario("slope_5").model_copy(update={"steps": 2})
    s = validate(
        tmp_path,
        steps=3,
        controllers=("hzd",),
        scenarios=(slope,),
        stiffness=((1e-3, 2e-4), (4e-4, 2e-4)),
        stiffness_controller="hzd",
        designs=designs,
        # the two ends of the default soft-impact grid (SOFT_IMPACTS: 6 contacts, 24 MuJoCo runs here, 2/3 of the
        # test's time): the study's runs, rows, acceptance and table are the same code for any number of contacts
        soft_impacts=((4e-4, 1.0), (2e-3, 3.0)),
    )
    for name in ("validation.json", "validation.md", "validation_rigid_vs_mujoco.png", "contact_stiffness.png"):
        assert (tmp_path / name).stat().st_size > 0
    data = json.loads((tmp_path / "validation.json").read_text())
    assert len(data["runs"]) == 6  # (orbit, deviated, slope) x (rigid, mujoco)
    for r in data["runs"]:
        assert RECORD_KEYS <= set(r)
        assert ("start" in r) != ("scenario" in r)
        assert r["engine"] in ("rigid", "mujoco")
    assert {r["engine"] for r in data["runs"]} == {"rigid", "mujoco"}
    assert [r["timeconst"] for r in data["stiffness"]] == [1e-3, 4e-4]
    assert data["acceptance"]["all_walk"], data["acceptance"]
    assert data["real_time_factor"]["mujoco"] > 0
    # the soft-impact study: hzd x (paper, robust) x (orbit, deviated) x 2 contacts, each against its rigid run
    soft = data["soft_impacts"]
    assert len(soft) == 8 and {(r["timeconst"], r["dampratio"]) for r in soft} == {(4e-4, 1.0), (2e-3, 3.0)}
    assert {r["variant"] for r in soft} == {"paper", "robust"} and {r["start"] for r in soft} == {"orbit", "deviated"}
    assert all(r["rigid_status"] == "completed" for r in soft)
    assert "soft_impacts_walked" in data["acceptance"]
    md = (tmp_path / "validation.md").read_text()
    assert "| hzd | orbit |" in md and "## Independent validation on MuJoCo" in md
    assert s["section_markdown"] in md
    assert (tmp_path / "validation_rigid_vs_mujoco.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_scenario_mujoco_is_a_scenario_run(designs):
    sc = scenario_from_dict({"name": "short", "steps": 1, "controller": {"type": "hzd"}})
    run = run_scenario_mujoco(sc, designs, ContactSettings())
    assert isinstance(run, ScenarioRun)
    assert run.result.meta["engine"] == "mujoco" and run.metrics["steps"] == 1
    rec = run_record(run.result, designs.gait, engine="mujoco", controller="hzd", start="orbit")
    assert RECORD_KEYS <= set(rec) and rec["status"] == "completed"
    with pytest.raises(ValueError, match="scenario.mode"):
        run_scenario_mujoco(sc.model_copy(update={"mode": "continuous"}), designs)


def test_validate_checks_its_arguments(tmp_path):
    with pytest.raises(ValueError, match="steps"):
        validate(tmp_path, steps=1)
    with pytest.raises(ValueError, match="controllers"):
        validate(tmp_path, controllers=("lqr",))
    with pytest.raises(ValueError, match=r"contact\.timeconst"):
        validate(tmp_path, stiffness=((1e-5, 2e-4),))


def test_engine_key_runs_a_scenario_on_mujoco():
    """`engine = "mujoco"` in a scenario: the runner gives the same ScenarioRun, from MuJoCo."""
    from hinfwalk.control.synthesis import Syntheses
    from hinfwalk.experiments.runner import load_gait, run_scenario
    from hinfwalk.experiments.schema import ScenarioError, scenario_from_dict

    sc = scenario_from_dict({"name": "mj", "steps": 2, "engine": "mujoco", "controller": {"type": "hzd"}})
    run = run_scenario(sc, Syntheses(load_gait("rabbit")))
    assert run.result.completed and run.result.steps == 2 and "contact" in run.result.meta
    with pytest.raises(ScenarioError, match="engine"):
        scenario_from_dict({"name": "mj", "engine": "mujoco", "contact": "pinned"})
