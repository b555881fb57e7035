"""Honest figures and verdicts: falls marked, one definition of the Poincaré deviation,
verdicts that say what matches and what differs.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from hinfwalk.control.hzd import HZDController
from hinfwalk.report import figures as F
from hinfwalk.report.paper import NOT, PARTLY, REPRODUCED, claims_table, write_report
from hinfwalk.sim import SlopeSequence, metrics, simulate


@pytest.fixture(scope="module")
def walked(hzd_walk):
    return hzd_walk


@pytest.fixture(scope="module")
def fell(gait):
    """HZD onto a 15 degree down-slope at the first impact: slips in the second step (crossings in steps 0 and 1)."""
    m = gait.model
    q0, dq0 = gait.deviated_initial_state(0.05)
    res = simulate(m, HZDController(m, gait), q0, dq0, steps=3, terrain=SlopeSequence([0.0, -15.0]))
    assert not res.completed and res.steps >= 1
    assert len(res.poincare()[2]) >= 2
    return res


# -- metrics: one definition ------------------------------------------------------------------------
def test_max_poincare_deviation_excludes_the_crossing_before_the_first_impact(gait, walked):
    st, dev = metrics.poincare_deviations(walked, gait)
    assert st[0] == 0 and np.all(st[1:] >= 1)
    assert metrics.max_poincare_deviation(walked, gait) == pytest.approx(dev[st >= 1].max())
    # from 5 % off the orbit the first crossing is the largest: counting it would change the number
    assert dev[0] > dev[st >= 1].max()
    m = metrics.run_metrics(walked, gait)
    assert m["max_poincare_deviation"] == metrics.max_poincare_deviation(walked, gait)
    assert m["final_poincare_deviation"] == pytest.approx(dev[-1])


def test_a_run_that_fell_has_no_final_deviation(gait, fell):
    m = metrics.run_metrics(fell, gait)
    assert m["final_poincare_deviation"] is None
    assert m["max_poincare_deviation"] is not None  # it crossed the section after its first impact


def test_poincare_legend_uses_the_metric(gait, walked, tmp_path):
    fig = F.poincare_map([("HZD", walked)], gait, tmp_path / "p.png")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    want = f"{metrics.max_poincare_deviation(walked, gait):.3g}"
    first = f"{metrics.poincare_deviations(walked, gait)[1][0]:.3g}"
    assert any(f"= {want} rad/s" in t for t in labels), labels
    assert not any(f"= {first} rad/s" in t for t in labels), labels  # the pre-impact crossing is not the maximum


# -- figures: falls marked ------------------------------------------------------------------------------
def _fall_markers(ax):
    return [ln for ln in ax.get_lines() if ln.get_marker() == F.FALL_MARKER["marker"]]


@pytest.mark.parametrize("which", ["poincare", "phase", "tracking"])
def test_falls_are_marked_in_legend_and_at_the_end_point(gait, walked, fell, which, tmp_path):
    runs = [("walks", walked), ("falls", fell)]
    if which == "poincare":  # Figs. 5, 10, 12, 18
        fig = F.poincare_map(runs, gait, tmp_path / "f.png")
        axes = [fig.axes[0]]
        _, xc, st = fell.poincare()
        ends = [(st[-1], xc[-1, fell.n :] @ fell.phase_row)]
    elif which == "phase":  # Figs. 4, 8, 13-16
        fig = F.phase_plane(runs, gait, tmp_path / "f.png")
        axes = [fig.axes[0]]
        ends = [(fell.theta[-1], fell.dtheta[-1])]
    else:  # Fig. 19
        fig = F.cumulative_tracking_error(runs, gait, tmp_path / "f.png")
        axes = list(fig.axes[:2])
        e = metrics.tracking_error(fell, gait)
        E = metrics.cumulative_tracking_error(fell, gait)
        ends = [(fell.t[-1], e[-1]), (fell.t[-1], E[-1])]
    for ax, (x, y) in zip(axes, ends):
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any(
            t.startswith(f"falls: FELL after {fell.steps} steps, t = {fell.end_time:.2f} s (") for t in labels
        ), labels
        assert not any(t.startswith("walks: FELL") for t in labels), labels
        assert "fall (end of the run)" in labels
        marks = _fall_markers(ax)
        assert len(marks) == 1  # only the run that fell
        assert marks[0].get_xdata()[0] == pytest.approx(x) and marks[0].get_ydata()[0] == pytest.approx(y)
    # no marker when nothing fell
    fig = F.poincare_map([("walks", walked)], gait)
    assert _fall_markers(fig.axes[0]) == []


def test_fig19_log_axis_starts_at_a_meaningful_value(gait, walked, tmp_path):
    # a run that starts on the orbit has e(0) at round-off level: it must not stretch the axis to 1e-15
    m = gait.model
    res = simulate(m, HZDController(m, gait), *gait.initial_state(), steps=1)
    e = metrics.tracking_error(res, gait)
    assert e.min() < 1e-12  # the case the floor is for
    fig = F.cumulative_tracking_error([("on the orbit", res), ("5 % off", walked)], gait, tmp_path / "f19.png")
    bottom = fig.axes[0].get_ylim()[0]
    above = np.concatenate([e[e > F.TRACKING_ERROR_FLOOR], metrics.tracking_error(walked, gait)])
    assert bottom >= F.TRACKING_ERROR_FLOOR
    assert (
        bottom <= above[above > F.TRACKING_ERROR_FLOOR].min() < 10 * bottom
    )  # the decade below the smallest meaningful value


# -- verdicts ------------------------------------------------------------------------------------------
def _summary():
    run = {
        "completed": True,
        "status": "completed",
        "steps": 12,
        "fall_reason": None,
        "end_time": 6.7,
        "max_poincare_deviation": 0.1,
        "final_poincare_deviation": 0.005,
        "poincare_deviation": [0.2, 0.1, 0.01, 0.005],
        "time_10_steps": 5.6,
        "cumulative_tracking_error": [0.1, 0.2, 0.3],
        "min_normal_force": 100.0,
        "max_friction_ratio": 0.4,
    }
    rs = {
        "min_eigenvalue": 0.04,
        "max_eigenvalue": 4.5e5,
        "spectral_radius": 0.5,
        "jump_margin": 1e-3,
        "distinct_eigenvalues_mid_period": 3,
    }
    names = (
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
    )
    s = {
        "gait": {"period": 0.5625, "step_length": 0.45, "speed": 0.8, "cost": 1000.0, "delta2_psi": 0.5},
        "gamma_min": 1.23,
        "gamma_min_printed": 1.0,
        "gamma_min_with_C3": 1.41,
        "gamma": 1e4,
        "eps": 1e-3,
        "rho": [1, 200, 10],
        "rho3": 100,
        "sigma_y": 1e-3,
        "riccati": {"state_feedback": rs},
        "conditions": {k: {"ok": True, "V_margin": 1e-3, "W_margin": 0.2} for k in ("C1", "C2", "C3", "C4")},
        "certificates": {"hinf_output_feedback": {"spectral_radius": 0.5}},
        "scenarios": {**{n: copy.deepcopy(run) for n in names}, "max_slope": {}},
        "figures": {},
    }
    s["scenarios"]["imu_10pct"]["max_poincare_deviation"] = 0.0231
    s["scenarios"]["sample_1ms"]["max_poincare_deviation"] = 0.003
    return s


def _row(summary, where):
    return next(r for r in claims_table(summary) if r["where"] == where)


def test_every_reproduced_verdict_says_what_matches():
    for r in claims_table(_summary()):
        assert r["verdict"] in (REPRODUCED, PARTLY, NOT) or r["verdict"].startswith((REPRODUCED, PARTLY, NOT)), r
        if r["verdict"].startswith(REPRODUCED):
            assert r["matches"], r
        if r["verdict"].startswith((PARTLY, NOT)):
            assert r["differs"], r


def test_imu_10pct_an_order_of_magnitude_below_the_paper_is_partly():
    r = _row(_summary(), "Figs. 8–10")
    assert r["verdict"] == PARTLY
    assert "walk" in r["matches"]
    assert "0.0231" in r["differs"] and "0.23" in r["differs"] and "smaller" in r["differs"]
    s = _summary()
    s["scenarios"]["imu_10pct"]["max_poincare_deviation"] = 0.2
    assert _row(s, "Figs. 8–10")["verdict"] == REPRODUCED


def test_fig3_three_distinct_eigenvalues_is_partly():
    r = _row(_summary(), "Fig. 3")
    assert r["verdict"] == PARTLY
    assert "positive definite" in r["matches"] and "3 distinct" in r["differs"] and "not 4" in r["differs"]
    s = _summary()
    s["riccati"]["state_feedback"]["distinct_eigenvalues_mid_period"] = 4
    assert _row(s, "Fig. 3")["verdict"] == REPRODUCED
    s["riccati"]["state_feedback"]["min_eigenvalue"] = -1.0
    assert _row(s, "Fig. 3")["verdict"] == NOT


def test_a_run_that_fell_shows_no_last_deviation():
    s = _summary()
    alt = s["scenarios"]["slope_alternating_5"]
    alt.update(
        completed=False,
        status="fall",
        steps=1,
        fall_reason="stance foot lifted off (F_y = -5.81 N <= 0) at t = 0.84 s",
        max_poincare_deviation=None,
        final_poincare_deviation=0.00032,
    )  # a stale final deviation must not be shown
    r = _row(s, "Fig. 12")
    part = next(p for p in r["measured"].split("; ") if p.startswith("slope_alternating_5"))
    assert "FELL" in part and "last" not in part, part
    assert "slope_5: completed 12 steps, last |Δθ̇| 0.005" in r["measured"]
    assert r["verdict"] == PARTLY and "slope_alternating_5 fell" in r["differs"]
    text = write_report(s)
    assert "0.00032" not in text


def test_report_cell_shows_verdict_matches_and_differs():
    text = write_report(_summary())
    line = next(ln for ln in text.splitlines() if ln.startswith("| Figs. 8–10"))
    assert "**partly reproduced**; matches: " in line and "; differs: " in line
