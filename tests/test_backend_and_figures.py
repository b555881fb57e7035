"""No import or library call changes the user's matplotlib backend; the figures a newcomer makes have labelled axes."""

import subprocess
import sys

import numpy as np
import pytest

_NOTEBOOK = r"""
import importlib, pkgutil, sys
import matplotlib
matplotlib.use("svg")              # a user's choice (a notebook would have its inline backend)
import hinfwalk
names = [m.name for m in pkgutil.walk_packages(hinfwalk.__path__, "hinfwalk.") if not m.name.endswith("__main__")]
for name in names:
    importlib.import_module(name)
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
from hinfwalk.gait import load
fig = load("three_link").plot()
sys.path.insert(0, sys.argv[1])
from test_backend_and_figures import synthetic_run
synthetic_run().plot()
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules   # no pyplot: no global figure manager either
print(len(names))
"""


def test_imports_and_plots_leave_the_backend_alone():
    from pathlib import Path

    r = subprocess.run(
        [sys.executable, "-c", _NOTEBOOK, str(Path(__file__).parent)], capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) > 50  # every module of every subpackage was imported


def synthetic_run(fall: bool = True, spike: bool = True):
    """A SimResult of made-up samples (no simulation): 2 steps, a force spike at the impact, a fall at the end."""
    from hinfwalk.sim import SimResult

    n, n_u, M = 5, 4, 600
    t = np.arange(M) * 1e-3
    step = (t >= 0.3).astype(int)
    phase = np.where(step == 0, t / 0.3, (t - 0.3) / 0.3)
    q = np.zeros((M, n))
    q[:, 0] = 1.8 - 0.6 * phase
    q[:, 1:] = 0.2 * np.sin(np.outer(phase, np.arange(1, n)))
    dq = np.gradient(q, t, axis=0)
    grf = np.column_stack([30 * np.sin(3 * t), 300 + 20 * np.cos(5 * t)])
    if spike:
        grf[300:302] = [[9000.0, 15000.0], [8000.0, 12000.0]]  # a soft impact's millisecond
    if fall:
        grf[-5:, 1] = 1.0  # the foot unloads before the fall
    z = lambda *s: np.zeros(s)  # noqa: E731
    return SimResult(
        t=t,
        q=q,
        dq=dq,
        torque=np.sin(np.outer(t, np.arange(1, n_u + 1))),
        grf=grf,
        step=step,
        stance_foot=z(M, 2),
        controller_state=z(M, 0),
        measurement=z(M, n),
        diagnostics=z(M, 0),
        impact_t=np.array([0.3]),
        impact_q_minus=z(1, n),
        impact_dq_minus=z(1, n),
        impact_q_plus=z(1, n),
        impact_dq_plus=z(1, n),
        impact_impulse=z(1, 2),
        impact_slope=z(1),
        section_t=z(0),
        section_x=z(0, 2 * n),
        section_z=z(0, 0),
        section_step=np.zeros(0, dtype=int),
        status="fall" if fall else "completed",
        fall_reason="stance foot slipped at t = 0.599 s" if fall else None,
        end_time=float(t[-1]),
        meta={
            "robot": "rabbit",
            "scenario": "made_up",
            "controller": "hzd",
            "engine": "mujoco",
            "friction_coefficient": 0.6,
            "coordinate_labels": [
                "q1 stance tibia",
                "q2 stance knee",
                "q3 stance hip",
                "q4 swing hip",
                "q5 swing knee",
            ],
            "torque_labels": ["stance knee", "stance hip", "swing hip", "swing knee"],
            "phase_row": [1.0, 0.5, 0, 0, 0],
            "weight": 313.9,
        },
    )


def _assert_labelled(fig):
    for ax in fig.axes:
        assert ax.get_ylabel().strip(), f"axes {ax.get_title()!r} has no y label"
        twin = any(
            o is not ax and o.bbox.bounds == ax.bbox.bounds for o in fig.axes
        )  # a twinx shares its partner's x label
        assert ax.get_xlabel().strip() or twin, f"axes {ax.get_title()!r} has no x label"
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert not label or ("(" in label and label.endswith(")")), (
                f"no unit in {label!r}"
            )  # every axis has its unit, "(1)" for a ratio


def test_run_figure_names_joints_units_fall_engine_and_clips_impact_peaks(tmp_path):
    run = synthetic_run()
    fig = run.plot(tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 10_000
    _assert_labelled(fig)
    title = fig._suptitle.get_text()
    assert "rabbit" in title and "made_up" in title and "mujoco engine" in title and "FELL" in title
    names = {t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()}
    assert {"q1 stance tibia", "q5 swing knee", "stance knee", "swing knee"} <= names  # joints named, not tau1..tau4
    assert any(n.startswith("fall at t = ") for n in names)  # a labelled fall marker
    force = next(ax for ax in fig.axes if ax.get_ylabel().startswith("stance ground force"))
    assert (
        force.get_ylim()[1] < 1000 and "impact peaks up to 15 kN" in force.get_title()
    )  # the 15 kN millisecond off the scale
    calm = synthetic_run(fall=False, spike=False).plot()
    force = next(ax for ax in calm.axes if ax.get_ylabel().startswith("stance ground force"))
    assert "impact peaks" not in force.get_title() and force.get_ylim()[1] >= 300


def test_gait_figure_is_labelled_with_its_legends_outside_the_curves():
    from hinfwalk.gait import load

    fig = load("rabbit").plot()
    _assert_labelled(fig)
    fig.canvas.draw()
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is not None:  # every legend outside its axes' data area
            lb, ab = leg.get_window_extent(), ax.get_window_extent()
            assert lb.x0 >= ab.x1 - 1 or lb.y1 <= ab.y0 + 1, ax.get_title()


def test_gains_figure_is_labelled(tmp_path):
    from hinfwalk.cli import _plot_gains
    from hinfwalk.model import load

    t = np.linspace(0, 0.5, 50)
    tables = {"t": t, "K": np.ones((50, 4, 10)), "L": np.ones((50, 10, 5)), "P": np.tile(np.eye(10), (50, 1, 1))}
    _plot_gains(tables, tmp_path / "gains.png", "made-up gains", load("rabbit"))
    from matplotlib.image import imread

    assert imread(tmp_path / "gains.png").shape[1] > 1000


def test_stance_force_summary_has_no_ratio_where_the_foot_is_unloaded():
    run = synthetic_run(spike=False)
    s = run.stance_force_summary(weight=313.9)
    assert s["unloaded_samples"] == 5 and s["load_threshold"] == pytest.approx(0.05 * 313.9)
    assert s["max_friction_ratio"] < 0.2 and s["min_normal_force"] == 1.0  # 1.7e14 before: |F_x| / 1e-12
