"""`hinfwalk reproduce` end to end (slow: a few minutes on 2 cores)."""

import json

import pytest

from hinfwalk.experiments.reproduce import COMPARED, STAGES, SUMMARY_NAMES, reproduce

pytestmark = pytest.mark.slow


def _stages(events):
    """{stage: [event kinds]} and a check that every stage ends at its total, once."""
    out = {}
    for e in events:
        out.setdefault(e.stage, []).append(e.event)
    for stage, kinds in out.items():
        assert kinds[0] == "start" and kinds[-1] == "end" and kinds.count("end") == 1, (stage, kinds)
        last = [e for e in events if e.stage == stage][-1]
        assert last.done == last.total, last
    return out


def test_reproduce_writes_summary_report_figures(tmp_path):
    events = []
    summary = reproduce(tmp_path / "paper", animations=True, progress=lambda stage, done, total, ev: events.append(ev))
    stages = _stages(events)
    assert list(stages) == list(STAGES)
    assert stages["synthesis"].count("item") == 5
    data = json.loads((tmp_path / "paper" / "summary.json").read_text())
    assert set(data["gait"]) >= {"period", "step_length", "speed"}
    assert data["gamma_min"] > 0 and data["gamma"] == 1e4
    for section in ("scenarios", "scenarios_paper"):
        for name in SUMMARY_NAMES:
            rec = data[section][name]
            for key in (
                "completed",
                "steps",
                "fall_reason",
                "max_poincare_deviation",
                "final_poincare_deviation",
                "time_10_steps",
                "cumulative_tracking_error",
                "spectral_radius",
                "min_normal_force",
                "max_friction_ratio",
            ):
                assert key in rec, (section, name, key)
        assert data[section]["undisturbed"]["spectral_radius"] < 1
        assert set(data[section]["max_slope"]) == set(COMPARED)
    for variant in ("robust", "paper"):
        assert set(data["contact_pinned"][variant]) >= set(SUMMARY_NAMES)
        assert all("contact_violations" in r for r in data["contact_pinned"][variant].values())
    # the robust-walking acceptance, as measured
    acc = data["acceptance"]
    assert acc["slope_alternating_5"]["ok"], acc["slope_alternating_5"]
    assert acc["max_slope"]["ok"], acc["max_slope"]
    p = acc["persistent_hinf"]
    # both observer-based robust designs estimate the disturbance (issue 16): the H-inf output feedback survives at
    # least PD + Luenberger's largest sine (measured: 0.045 and 0.0425 rad at the 0.0025 resolution; 0.0425 each
    # before its speed loop yielded to the estimate), the state feedback (which measures velocities) the largest
    assert p["ok"] or (p["hinf_survives_at_least_pd"] and p["an_hinf_design_survives_the_largest"]), p
    # the gamma searches with the paper's unit measurement weight
    g = data["gamma_min_output_feedback"]["by_rho3"]
    assert g["10"] < g["100"] < g["1000"]
    report = (tmp_path / "paper" / "report.md").read_text()
    for key, name in data["figures"].items():
        assert not str(name).startswith("FAILED"), (key, name)
        assert (tmp_path / "paper" / name).stat().st_size > 10_000
        assert f"]({name})" in report
    assert "## Robust walking" in report and "## What depends on the contact model" in report
    assert (tmp_path / "paper" / "undisturbed.gif").exists()
    # a second call resumes: nothing is simulated or measured again
    events.clear()
    again = reproduce(tmp_path / "paper", animations=True, progress=lambda stage, done, total, ev: events.append(ev))
    assert again["timings"]["runs_and_measurements"] < 0.1 * summary["timings"]["runs_and_measurements"] + 2.0
    assert again["acceptance"] == summary["acceptance"]
    # ... nor synthesized, nor drawn: every stage starts complete and ends at once
    assert set(_stages(events)) == set(STAGES)
    assert [e.event for e in events if e.event == "item"] == []
    assert again["timings"]["synthesis"] == 0.0
    assert again["figures"] == summary["figures"] and again["animations"] == summary["animations"]
    assert again["riccati"] == json.loads(json.dumps(summary["riccati"]))
