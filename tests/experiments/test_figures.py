"""Figures and animation of section 5.4 on short real runs (fast: a few seconds of simulation)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from hinfwalk.control.hzd import HZDController
from hinfwalk.report import figures as F
from hinfwalk.report.animate import animate, frame_times
from hinfwalk.sim import simulate


@pytest.fixture(scope="module")
def hzd_run(hzd_walk):
    return hzd_walk


@pytest.fixture(scope="module")
def observer_run(gait):
    from hinfwalk.control.output_feedback import HinfOutputFeedback, design_output_feedback

    m = gait.model
    c = HinfOutputFeedback(m, gait, design_output_feedback(m, gait))
    q0, dq0 = gait.deviated_initial_state(0.05)
    res = simulate(m, c, q0, dq0, steps=2)
    assert res.completed and res.steps == 2
    return c, res


def _check_png(fig, path):
    assert isinstance(fig, Figure)
    assert path.exists() and path.stat().st_size > 10_000
    with Image.open(path) as im:
        assert im.format == "PNG"
    # atomic write: no temporary file left behind
    assert [p.name for p in path.parent.iterdir() if p.name.startswith(".")] == []


def test_phase_plane(tmp_path, gait, hzd_run, observer_run):
    path = tmp_path / "phase.png"
    fig = F.phase_plane([("HZD", hzd_run), ("H-inf output feedback", observer_run[1])], gait, path)
    _check_png(fig, path)
    ax = fig.axes[0]
    assert "theta" in ax.get_xlabel() and "(rad)" in ax.get_xlabel() and "(rad/s)" in ax.get_ylabel()
    # a single SimResult is accepted, and no file is written without a path
    assert isinstance(F.phase_plane(hzd_run, gait), Figure)


def test_poincare_map(tmp_path, gait, hzd_run, observer_run):
    path = tmp_path / "poincare.png"
    fig = F.poincare_map([("HZD", hzd_run), ("H-inf", observer_run[1])], gait, path)
    _check_png(fig, path)
    # the nominal fixed point is drawn at the orbit's theta' on the section
    ref = float(gait.orbit().dtheta_at(np.pi / 2))
    ys = [line.get_ydata() for line in fig.axes[0].get_lines()]
    assert any(np.allclose(y, ref) for y in ys)


def test_joint_positions(tmp_path, gait, hzd_run):
    path = tmp_path / "joints.png"
    fig = F.joint_positions(hzd_run, gait, path, steps=2)
    _check_png(fig, path)
    assert len(fig.axes) == 5
    assert fig.axes[-1].get_xlim()[1] == pytest.approx(hzd_run.impact_t[1])


def test_riccati_eigenvalues(tmp_path, gait):
    from hinfwalk.control.state_feedback import design_state_feedback

    sol = design_state_feedback(gait.model, gait).riccati
    path = tmp_path / "riccati.png"
    fig = F.riccati_eigenvalues(sol, path)
    _check_png(fig, path)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    assert ax.get_xlim()[1] == pytest.approx(2 * sol.period)


def test_estimation_error(tmp_path, observer_run):
    c, res = observer_run
    err = c.estimate_error(res.q, res.dq, res.controller_state)
    path = tmp_path / "xi2.png"
    fig = F.estimation_error(res, err, path)
    _check_png(fig, path)
    # the samples where the logged estimate is still in the old labels are masked out
    start = np.flatnonzero(F.step_start_mask(res))
    assert len(start) == res.steps
    line = fig.axes[0].get_lines()[0]
    y = np.asarray(line.get_ydata(), dtype=float)
    assert np.isfinite(y).sum() == len(res.t) - len(start)
    assert np.nanmax(np.abs(y)) < np.abs(err[:, 5]).max() + 1e-12
    path2 = tmp_path / "xi.png"
    _check_png(F.estimation_error(res, None, path2, which="both"), path2)
    with pytest.raises(ValueError):
        F.estimation_error(res, err, which="acceleration")


def test_q1_estimate(tmp_path, observer_run):
    _, res = observer_run
    rng = np.random.default_rng(1)
    measured = res.q[:, 0] * (1 + 0.01 * rng.standard_normal(len(res.t)))
    path = tmp_path / "q1.png"
    fig = F.q1_estimate(res, measured, path)
    _check_png(fig, path)
    t = fig.axes[0].get_lines()[0].get_xdata()
    assert t.max() < res.impact_t[0]  # one step only
    with pytest.raises(ValueError):
        F.q1_estimate(res, measured[:-1])


def test_cumulative_tracking_error(tmp_path, gait, hzd_run, observer_run):
    path = tmp_path / "cte.png"
    fig = F.cumulative_tracking_error([("HZD", hzd_run), ("H-inf", observer_run[1])], gait, path)
    _check_png(fig, path)
    for res in (hzd_run, observer_run[1]):
        per = F.cumulative_tracking_error_per_step(res, gait)
        assert per.shape == (res.steps,)
        assert np.all(np.diff(per) >= 0) and per[0] > 0
        E = F.cumulative_error(res, gait)
        assert E[0] == 0 and np.all(np.diff(E) >= 0)
        assert per[-1] == pytest.approx(E[-1])  # the run ends at its last impact


def test_cumulative_tracking_error_on_orbit_is_zero(gait):
    m = gait.model
    q0, dq0 = gait.initial_state()
    res = simulate(m, HZDController(m, gait), q0, dq0, steps=2, mode="continuous")
    per = F.cumulative_tracking_error_per_step(res, gait)
    assert per.shape == (2,)
    assert np.all(np.diff(per) >= 0)
    assert per[-1] < 1e-8


def test_tracking_error_matches_metrics(gait, hzd_run):
    metrics = pytest.importorskip("hinfwalk.sim.metrics")
    np.testing.assert_allclose(
        F.cumulative_tracking_error_per_step(hzd_run, gait),
        metrics.cumulative_tracking_error_per_step(hzd_run, gait),
        rtol=1e-12,
    )


def test_stick_figures(tmp_path, gait, hzd_run):
    path = tmp_path / "stick.png"
    fig = F.stick_figures(hzd_run, gait.model, path, every=0.1)
    _check_png(fig, path)
    ax = fig.axes[0]
    assert ax.get_xlim()[1] > hzd_run.stance_foot[-1, 0]  # world coordinates: the walk moves forward


def test_animate_gif(tmp_path, gait, hzd_run):
    path = tmp_path / "walk.gif"
    fps, speed = 20, 1.0
    out = animate(hzd_run, gait.model, path, fps=fps, speed=speed)
    assert out == path and path.exists()
    assert path.stat().st_size > 50_000
    n = len(frame_times(hzd_run, fps, speed))
    assert n == int(np.floor((hzd_run.t[-1] - hzd_run.t[0]) * fps / speed + 1e-9)) + 1
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == n
        assert im.size == (640, 360)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    # speed-up halves the number of frames
    assert len(frame_times(hzd_run, fps, 2.0)) == pytest.approx(n / 2, abs=1)


def test_save_is_atomic_on_failure(tmp_path, gait, hzd_run, monkeypatch):
    path = tmp_path / "phase.png"
    path.write_bytes(b"old")

    def boom(self, *a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(Figure, "savefig", boom)
    with pytest.raises(RuntimeError):
        F.phase_plane(hzd_run, gait, path)
    assert path.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["phase.png"]
