"""The figures of the MuJoCo validation (:func:`hinfwalk.experiments.validate.validate`), from its records:
``validation_rigid_vs_mujoco.png`` (:func:`comparison_figure`) and ``contact_stiffness.png``
(:func:`stiffness_figure`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from .figures import save_figure

__all__ = ["comparison_figure", "stiffness_figure"]

_COLORS = {
    "hzd": "tab:blue",
    "hinf_state_feedback": "tab:orange",
    "hinf_output_feedback": "tab:green",
    "pd_luenberger": "tab:red",
}


def _new_figure(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def comparison_figure(runs: list[dict], comparisons: list[dict], path: Path) -> Path:
    """Step durations, step lengths and Poincaré sections per step (rigid dashed, MuJoCo solid), and the differences.

    Parameters
    ----------
    runs : list of dict
        The validation's run records (``validation.json``'s ``runs``); those of the deviated start are drawn.
    comparisons : list of dict
        The comparisons of the controller runs (``comparisons`` with a ``start``): their period and step-length
        differences (%) are the bars.
    path : str or path-like
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    fig = _new_figure((11, 7.5))
    axes = fig.subplots(2, 2)
    by = {(r["controller"], r.get("start"), r["engine"]): r for r in runs if "start" in r}
    for ctrl in _COLORS:
        for eng, ls in (("rigid", "--"), ("mujoco", "-")):
            r = by.get((ctrl, "deviated", eng))
            if r is None:
                continue
            col = _COLORS[ctrl]
            lab = f"{ctrl} ({'rigid' if eng == 'rigid' else 'MuJoCo'})"
            axes[0, 0].plot(
                np.arange(2, len(r["step_durations"]) + 2), r["step_durations"], ls, color=col, label=lab, lw=1.2
            )
            axes[0, 1].plot(np.arange(1, len(r["step_lengths"]) + 1), r["step_lengths"], ls, color=col, lw=1.2)
            axes[1, 0].plot(
                np.arange(len(r["poincare"])),
                r["poincare"],
                ls,
                marker="." if eng == "mujoco" else None,
                color=col,
                lw=1.2,
            )
    axes[0, 0].set(title="step durations, 5 % off the orbit", xlabel="step", ylabel="duration (s)")
    axes[0, 1].set(title="step lengths", xlabel="step", ylabel="length (m)")
    axes[1, 0].set(title="Poincaré section θ = π/2", xlabel="crossing", ylabel="θ̇ (rad/s)")
    axes[0, 0].legend(fontsize=7, ncol=2)
    labels = [f"{c['controller'].replace('hinf_', 'H∞ ').replace('_', ' ')}\n{c['start']}" for c in comparisons]
    x = np.arange(len(comparisons))
    dp = [c["period_diff_pct"] if c["period_diff_pct"] is not None else np.nan for c in comparisons]
    dl = [c["step_length_diff_pct"] if c["step_length_diff_pct"] is not None else np.nan for c in comparisons]
    ax = axes[1, 1]
    ax.bar(x - 0.2, dp, 0.4, label="period")
    ax.bar(x + 0.2, dl, 0.4, label="step length")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.axhline(-1.0, color="k", lw=0.8, ls=":")
    ax.set_xticks(x, labels, fontsize=6, rotation=45, ha="right")
    ax.set(title="MuJoCo − rigid (last 5 steps)", ylabel="difference (%)")
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def stiffness_figure(rows: list[dict], controller: str, path: Path) -> Path:
    """Differences to the rigid simulator, slip and penetration against MuJoCo's contact time constant.

    Parameters
    ----------
    rows : list of dict
        The rows of the stiffness study (``validation.json``'s ``stiffness``); none: a figure that says so.
    controller : str
        The controller of the stiffness study (the left panel's title).
    path : str or path-like
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    fig = _new_figure((10, 4))
    a1, a2 = fig.subplots(1, 2)
    if rows:
        tc = np.array([1e3 * r["timeconst"] for r in rows])
        dp = np.array([abs(r["period_diff_pct"]) if r["period_diff_pct"] is not None else np.nan for r in rows])
        dl = np.array(
            [abs(r["step_length_diff_pct"]) if r["step_length_diff_pct"] is not None else np.nan for r in rows]
        )
        a1.loglog(tc, np.maximum(dp, 1e-4), "o-", label="|Δ period|")
        a1.loglog(tc, np.maximum(dl, 1e-4), "s-", label="|Δ step length|")
        a1.axhline(1.0, color="k", lw=0.8, ls=":")
        for ax in (a1, a2):
            ax.set_xticks(tc, [f"{v:g}" for v in tc])
            ax.xaxis.set_minor_formatter(NullFormatter())
        a1.invert_xaxis()
        a1.set(
            xlabel="contact time constant (ms), stiffer →",
            ylabel="difference to rigid (%)",
            title=f"{controller}, from the orbit",
        )
        a1.legend(fontsize=8)
        a2.loglog(tc, [max(r["stance_slip_mm"] or 0, 1e-4) for r in rows], "o-", label="stance slip (mm)")
        a2.loglog(tc, [max(r["max_penetration_mm"] or 0, 1e-4) for r in rows], "s-", label="max penetration (mm)")
        a2.invert_xaxis()
        a2.set(xlabel="contact time constant (ms), stiffer →", title="what the rigid model neglects")
        a2.legend(fontsize=8)
    else:
        a1.text(0.5, 0.5, "no stiffness study", ha="center", va="center")
    return save_figure(fig, path)
