"""Scenario files, their runs (reduced), determinism, resume, and the report's claims."""

import numpy as np
import pytest

from hinfwalk.control.synthesis import Syntheses
from hinfwalk.experiments.runner import ScenarioRun, load_gait, run_scenario, scenario_options
from hinfwalk.experiments.schema import ScenarioError, list_scenarios, load_scenario, scenario_from_dict
from hinfwalk.report.paper import claims_table, write_report

EXPECTED = {
    "undisturbed",
    "imu_1pct",
    "imu_10pct",
    "slope_5",
    "slope_m2_10",
    "slope_alternating_5",
    "friction",
    "sample_1ms",
    "sample_10ms",
    "persistent_hinf",
    "persistent_pd",
    "persistent_hinf_partial",
    "persistent_pd_partial",
}


@pytest.fixture(scope="module")
def designs():
    return Syntheses(load_gait("rabbit"))


def reduced(name, steps, **updates):
    d = load_scenario(name).model_dump()
    d["steps"] = steps
    for k, v in updates.items():
        sec, key = k.split(".")
        d[sec][key] = v
    return scenario_from_dict(d)


def test_shipped_scenarios_load():
    names = {s.name for s in list_scenarios()}
    assert EXPECTED <= names


@pytest.mark.parametrize(
    "change, field",
    [
        ({"stepz": 3}, "stepz"),
        ({"steps": 0}, "steps"),
        ({"steps": "many"}, "steps"),
        ({"sample_time": 1.0}, "sample_time"),
        ({"controller": {"type": "lqr"}}, "controller.type"),
        ({"controller": {"gama": 1.0}}, "controller.gama"),
        ({"terrain": {"slopes_deg": [45.0]}}, "terrain.slopes_deg"),
        ({"initial": {"deviation": -0.1}}, "initial.deviation"),
        ({"disturbances": {"measurement_joints": [7]}}, "disturbances.measurement_joints"),
    ],
)
def test_invalid_scenarios_name_the_field(change, field):
    d = {"name": "x", **change}
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        scenario_from_dict(d)


def test_scenario_file_errors(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('name = "bad"\nsteps = [\n')
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(p)
    with pytest.raises(ScenarioError, match="no scenario named"):
        load_scenario("nope")
    p.write_text('name = "mine"\nsteps = 2\n[controller]\ntype = "hzd"\n')
    assert load_scenario(p).controller.type == "hzd"


def run_in_vm(scenario, designs):
    """``run_scenario`` in CasADi's VM: the same numbers as the compiled chunks (tests/sim/test_simulator.py), and
    cheaper for a configuration run once than compiling its chunk (5-35 s of C on a cold cache), as the
    reproduction runs its scenarios (``TASK_COMPILE``)."""
    return run_scenario(scenario, designs, options=scenario_options(scenario, compile=False))


def _dev(run):
    return np.array(run.metrics["poincare_deviation"])


def test_undisturbed_converges(designs):
    run = run_scenario(reduced("undisturbed", 6), designs)
    assert run.metrics["completed"], run.metrics["fall_reason"]
    dev = _dev(run)
    assert dev[-1] < 0.2 * dev[0]


@pytest.mark.parametrize("name", ["imu_1pct", "imu_10pct"])
def test_imu_walks_within_the_papers_deviation(designs, name):
    run = run_in_vm(reduced(name, 4), designs)
    assert run.metrics["completed"], run.metrics["fall_reason"]
    assert run.metrics["max_poincare_deviation"] < 0.23


@pytest.mark.parametrize("name", ["slope_5", "slope_m2_10"])
def test_slopes_stable_and_back_to_the_cycle(designs, name):
    run = run_scenario(reduced(name, 6), designs)
    assert run.metrics["completed"], run.metrics["fall_reason"]
    dev = _dev(run)
    assert dev[-1] < 0.2 * dev.max()  # back towards the nominal fixed point once the slope ends


def test_alternating_slopes_stay_near_the_cycle(designs):
    """The robust default walks the alternating -5/+5 degree slopes (the acceptance run has 12 steps)."""
    run = run_scenario(reduced("slope_alternating_5", 6), designs)
    assert run.metrics["completed"], run.metrics["fall_reason"]
    assert run.metrics["max_poincare_deviation"] < 0.6


@pytest.mark.xfail(
    strict=True,
    reason="paper configuration: after the first -5 degree step the "
    "stance foot lifts off (F_y < 0) at the next step's start",
)
def test_alternating_slopes_paper_configuration(designs):
    run = run_scenario(reduced("slope_alternating_5", 4, **{"controller.variant": "paper"}), designs)
    assert run.metrics["completed"]


def test_friction_stable_on_a_new_orbit(designs):
    run = run_in_vm(reduced("friction", 6), designs)
    assert run.metrics["completed"], run.metrics["fall_reason"]
    dev = _dev(run)
    assert dev[-1] > 1e-3 and abs(dev[-1] - dev[-2]) < 0.2 * dev[-1]  # a new orbit, settled


def test_sample_time_degrades_but_stays_bounded(designs):
    fast = run_in_vm(reduced("sample_1ms", 4), designs)
    slow = run_in_vm(reduced("sample_10ms", 4), designs)
    assert fast.metrics["completed"] and slow.metrics["completed"]
    assert fast.metrics["max_poincare_deviation"] < 0.01
    assert fast.metrics["max_poincare_deviation"] < slow.metrics["max_poincare_deviation"] < 0.2


@pytest.mark.xfail(
    strict=True,
    reason="not reproduced: from joint positions disturbed by 0.05 sin(2t) rad (with 5 N, "
    "+5 % impact map, 5 % velocity estimate) no observer-based controller walks 10 steps; largest amplitudes survived "
    "(report.md, robust designs): H-inf output feedback 0.045, PD + Luenberger 0.0425, HZD 0.045, H-inf state "
    "feedback (velocities measured) 0.05125 rad. Taken apart (persistent_parts): the same run walks 10 steps with the "
    "sine on q1 only, on the joints only, or without the sine, and falls (5 steps) without the hip force or without "
    "the impact error: a slow sine on every measured position is indistinguishable from motion of the joints (y = q + "
    "w_y), the estimate follows it and the swing foot strikes the ground behind the stance foot",
)
def test_persistent_disturbances_bounded(designs):
    run = run_in_vm(reduced("persistent_hinf", 4), designs)
    assert run.metrics["completed"]


@pytest.mark.parametrize("variant", ["robust", "paper"])
def test_hinf_beats_pd_on_the_partial_persistent_disturbances(designs, variant):
    """Figs. 18-19 (5 N at the hip, 5 % velocity-estimate error): H-inf closer to the fixed point than PD + Luenberger.

    The paper configuration also has the lower cumulative tracking error after three steps (0.039 against
    0.046 rad s). In the robust one both observers estimate the disturbance and track about 4x better
    (0.0088 and 0.0077 rad s after three steps): there PD + Luenberger's is the lower one.
    """
    h = run_in_vm(reduced("persistent_hinf_partial", 4, **{"controller.variant": variant}), designs)
    p = run_in_vm(reduced("persistent_pd_partial", 4, **{"controller.variant": variant}), designs)
    assert h.metrics["completed"] and p.metrics["completed"]
    assert h.metrics["max_poincare_deviation"] < p.metrics["max_poincare_deviation"]
    if variant == "paper":
        assert h.metrics["cumulative_tracking_error"][2] < p.metrics["cumulative_tracking_error"][2]
    else:
        assert max(h.metrics["cumulative_tracking_error"][2], p.metrics["cumulative_tracking_error"][2]) < 0.012
    # the estimation error stays bounded
    e = h.controller.estimate_error(h.result.q, h.result.dq, h.result.controller_state)
    same = np.concatenate([[True], h.result.step[1:] == h.result.step[:-1]])
    assert np.abs(e[same, 5:]).max() < 1.0


def test_seeded_noise_is_deterministic(designs):
    sc = reduced("imu_1pct", 1)
    a = run_in_vm(sc, designs).result
    b = run_in_vm(sc, designs).result
    assert np.array_equal(a.q, b.q) and np.array_equal(a.measurement, b.measurement, equal_nan=True)
    d = sc.model_dump()
    d["seed"] = 99
    c = run_in_vm(scenario_from_dict(d), designs).result
    assert not np.array_equal(a.measurement[:, 0], c.measurement[:, 0], equal_nan=True)


def test_saved_runs_resume_only_with_the_same_settings(designs, tmp_path):
    sc = reduced("sample_1ms", 1)
    run = run_scenario(sc, designs)
    run.save(tmp_path)
    back = ScenarioRun.load(tmp_path, sc)
    assert back is not None and back.metrics == run.metrics
    assert ScenarioRun.load(tmp_path, reduced("sample_1ms", 2)) is None


def _fake_summary():
    run = {
        "completed": True,
        "status": "completed",
        "steps": 10,
        "fall_reason": None,
        "end_time": 5.6,
        "max_poincare_deviation": 0.01,
        "final_poincare_deviation": 0.001,
        "poincare_deviation": [0.2, 0.01, 0.001],
        "time_10_steps": 5.6,
        "cumulative_tracking_error": [0.1, 0.2, 0.3],
        "min_normal_force": 100.0,
        "max_friction_ratio": 0.4,
    }
    cert = {"spectral_radius": 0.5}
    rs = {
        "min_eigenvalue": 0.1,
        "max_eigenvalue": 10.0,
        "spectral_radius": 0.5,
        "jump_margin": 1e-3,
        "distinct_eigenvalues_mid_period": 3,
    }
    return {
        "gait": {"period": 0.5625, "step_length": 0.45, "speed": 0.8, "cost": 1000.0, "delta2_psi": 0.5},
        "gamma_min": 1.2,
        "gamma_min_printed": 1.0,
        "gamma_min_with_C3": 1.41,
        "gamma": 1e4,
        "eps": 1e-3,
        "rho": [1, 200, 10],
        "rho3": 100,
        "sigma_y": 1e-3,
        "riccati": {"state_feedback": rs},
        "conditions": {k: {"ok": True, "V_margin": 1e-3, "W_margin": 0.2} for k in ("C1", "C2", "C3", "C4")},
        "certificates": {"hinf_output_feedback": cert},
        "scenarios": {
            **{n: dict(run) for n in EXPECTED},
            "max_slope": {"hinf_output_feedback": {"up": {"max_deg": 10}, "down": {"max_deg": 2}}},
        },
        "figures": {"fig03": "fig03.png"},
    }


def test_report_has_every_claim_of_the_spec():
    rows = claims_table(_fake_summary())
    wheres = [r["where"] for r in rows]
    for w in (
        "§5.4 gait",
        "§5.4 state feedback",
        "Fig. 3",
        "Figs. 4–6",
        "Figs. 8–10",
        "Fig. 12",
        "Fig. 13",
        "Figs. 14–15",
        "Figs. 16–17",
        "Figs. 18–19",
    ):
        assert w in wheres
    text = write_report(_fake_summary())
    assert "8000" in text and "5.6 s nominal" in text and "![fig03](fig03.png)" in text
    # a claim that is not met is shown as such
    s = _fake_summary()
    s["scenarios"]["friction"]["completed"] = False
    s["scenarios"]["friction"]["fall_reason"] = "stance foot slipped (|F_x/F_y| = 0.7)"
    row = next(r for r in claims_table(s) if r["where"] == "Fig. 13")
    assert row["verdict"].startswith("NOT")
    assert "\\|F_x/F_y\\|" in write_report(s)  # pipes escaped inside the table
