"""The figure of the estimation diagnosis (:mod:`hinfwalk.experiments.diagnosis`): how far the observer-based
controllers' estimates are off under the disturbances they face.

It reads the diagnosis runs (``diag_<case>_<controller>`` for the robust
configuration, ``diag_<case>_<controller>-paper`` for the paper's) of the
H-infinity output feedback and PD + Luenberger controllers: the q1' estimation
error per step (:func:`hinfwalk.sim.metrics.estimation_record`) for each case,
and the stance friction ratio the contact-aware torque predicted beside the
real one over the runs of the ``hip_force`` case.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..sim.metrics import estimation_record
from .figures import save_figure

__all__ = ["figure_estimation"]


def figure_estimation(
    runs: dict, path, *, cases: dict[str, str], title: str = "Estimation error of the observer-based controllers"
):
    """q1' estimation error per step (one panel per case) and, for the hip force, predicted vs real friction ratio.

    Parameters
    ----------
    runs : dict
        Scenario name (``diag_<case>_<controller>[-paper]``) -> ScenarioRun or SimResult; missing runs are left out.
    path : str or path-like
        The PNG to write.
    cases : dict of str to str
        The diagnosis cases in panel order (at most four are drawn): case key -> panel title
        (:data:`hinfwalk.experiments.diagnosis.DIAGNOSIS_CASES`'s labels).
    title : str
        The figure's title.

    Returns
    -------
    Path
        ``path``.
    """
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3)
    styles = {
        ("hinf_output_feedback", "robust"): ("C3", "-"),
        ("hinf_output_feedback", "paper"): ("C3", "--"),
        ("pd_luenberger", "robust"): ("k", "-"),
        ("pd_luenberger", "paper"): ("k", "--"),
    }
    for ax, case in zip(axes.flat[:4], cases):
        for (t, v), (color, ls) in styles.items():
            r = runs.get(f"diag_{case}_{t}" + ("" if v == "robust" else f"-{v}"))
            if r is None:
                continue
            res = getattr(r, "result", r)
            e = estimation_record(res)["error_per_step"]["dq1"]
            ax.plot(
                range(len(e)),
                e,
                ls,
                color=color,
                marker="o",
                ms=3,
                label=f"{t.replace('_', ' ')} ({v})" + ("" if res.completed else " fell"),
            )
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_title(cases[case], fontsize=10)
        ax.set_xlabel("step")
        ax.set_ylabel("mean of dq1^ - dq1 over the step (rad/s)")
    axes.flat[0].legend(fontsize=8)
    ax = axes.flat[4]
    for (t, v), (color, ls) in styles.items():
        r = runs.get(f"diag_hip_force_{t}" + ("" if v == "robust" else f"-{v}"))
        if r is None:
            continue
        res = getattr(r, "result", r)
        names = list(res.meta.get("diagnostic_names", []))
        real = np.abs(res.grf[:, 0]) / np.maximum(res.grf[:, 1], 1e-9)
        ax.plot(res.t, real, ls, color=color, lw=0.8, label=f"real, {t.replace('_', ' ')} ({v})")
        if "predicted_friction_ratio" in names:
            ax.plot(
                res.t,
                res.diagnostics[:, names.index("predicted_friction_ratio")],
                ":",
                color=color,
                lw=1.2,
                label=f"predicted, {t.replace('_', ' ')} ({v})",
            )
    ax.set_ylim(0, 0.8)
    ax.axhline(0.6, color="0.4", lw=0.8)
    ax.set_title("12 N hip force: stance friction ratio |F_x/F_y|", fontsize=10)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|F_x / F_y|")
    ax.legend(fontsize=7)
    axes.flat[5].axis("off")
    fig.suptitle(title)
    return save_figure(fig, path)
