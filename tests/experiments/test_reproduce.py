"""`hinfwalk reproduce` end to end (slow: about two minutes on 2 cores)."""

import json

import pytest

from hinfwalk.experiments.reproduce import SUMMARY_NAMES, reproduce

pytestmark = pytest.mark.slow


def test_reproduce_writes_summary_report_figures(tmp_path):
    summary = reproduce(tmp_path / "paper", animations=True)
    data = json.loads((tmp_path / "paper" / "summary.json").read_text())
    assert set(data["gait"]) >= {"period", "step_length", "speed"}
    assert data["gamma_min"] > 0 and data["gamma"] == 1e4
    for name in SUMMARY_NAMES:
        rec = data["scenarios"][name]
        for key in ("completed", "steps", "fall_reason", "max_poincare_deviation", "final_poincare_deviation", "time_10_steps",
                    "cumulative_tracking_error", "spectral_radius", "min_normal_force", "max_friction_ratio"):
            assert key in rec, (name, key)
    assert data["scenarios"]["undisturbed"]["spectral_radius"] < 1
    assert set(data["scenarios"]["max_slope"]) == {"hinf_output_feedback", "hzd", "pd_luenberger"}
    report = (tmp_path / "paper" / "report.md").read_text()
    for key, name in data["figures"].items():
        assert not str(name).startswith("FAILED"), (key, name)
        assert (tmp_path / "paper" / name).stat().st_size > 10_000
        assert f"]({name})" in report
    assert (tmp_path / "paper" / "undisturbed.gif").exists()
    # a second call resumes: nothing is simulated again
    again = reproduce(tmp_path / "paper", animations=False)
    assert again["timings"]["scenarios"] < 0.2 * summary["timings"]["scenarios"] + 1.0
