"""Estimation diagnosis: how far the observer-based controllers' estimates are off under the disturbances they face.

For every observer-based controller (H-infinity output feedback, PD +
Luenberger; both variants) and four disturbances (a constant forward hip
force, a forward push at mid-step, a persistent impact-map error, a
constant bias on the measured positions), one run from the orbit
(:func:`diagnosis_scenarios`), and from it (:func:`estimation_table`):

* the estimation error x^ - x per coordinate, averaged over each step, and
  its average from the third step on (the steady part);
* what the contact-aware torque's QP predicted for the stance foot's
  friction ratio |F_x/F_y| beside what occurred (the predicted one is
  computed at the estimate, the real one by the plant): their largest
  values and the mean of their difference;
* the run's end (status, steps, fall reason).

:func:`figure_estimation` draws the q1' estimation error per step for each
controller and disturbance, and the predicted and real friction ratios
over the run of the hip-force case.
"""

from __future__ import annotations

import numpy as np

from ..sim.result import SimResult
from .schema import Scenario, scenario_from_dict

__all__ = ["DIAGNOSIS_CASES", "diagnosis_scenarios", "estimation_record", "estimation_table", "figure_estimation"]

#: The disturbances of the diagnosis: name -> (label, scenario overrides).
DIAGNOSIS_CASES = {
    "hip_force": ("constant 12 N forward hip force", {"disturbances": {"hip_force": [12.0, 0.0]}}),
    "push": ("12 N s forward push at mid-step 2", {"disturbances": {"push": [12.0, 0.0]}}),
    "impact_map": ("impact map +10 % at every impact", {"disturbances": {"impact_perturbation": 0.10}}),
    "measurement_bias": ("0.01 rad bias on every measured position", {"disturbances": {"measurement_bias": 0.01}}),
}
#: The observer-based controllers (position measurements only).
OBSERVER_CONTROLLERS = ("hinf_output_feedback", "pd_luenberger")


def diagnosis_scenarios(
    variants=("robust", "paper"), controllers=OBSERVER_CONTROLLERS, *, steps: int = 10, cases=None
) -> list[Scenario]:
    """One scenario per controller, variant and case (``diag_<case>_<type>[-paper]``), from the orbit.

    Parameters
    ----------
    variants : sequence of {"robust", "paper"}
        The configurations.
    controllers : sequence of str
        The controller types (default: the observer-based ones).
    steps : int
        Steps of each run.
    cases : sequence of str, optional
        Keys of ``DIAGNOSIS_CASES``; default: every case.

    Returns
    -------
    list of Scenario
    """
    out = []
    for case in cases or DIAGNOSIS_CASES:
        label, over = DIAGNOSIS_CASES[case]
        for v in variants:
            for t in controllers:
                out.append(
                    scenario_from_dict(
                        {
                            "name": f"diag_{case}_{t}" + ("" if v == "robust" else f"-{v}"),
                            "title": f"estimation diagnosis: {label}, {t} ({v})",
                            "steps": int(steps),
                            "controller": {"type": t, "variant": v},
                            **over,
                        }
                    )
                )
    return out


def _per_step(res: SimResult, values: np.ndarray) -> list[float]:
    return (
        [float(np.nanmean(values[res.step == k])) for k in range(int(res.step.max()) + 1) if np.any(res.step == k)]
        if len(res.t)
        else []
    )


def estimation_record(res: SimResult, *, first_steady_step: int = 2) -> dict:
    """The figures of one run (module docstring); the estimate is the first 2n controller states (q^, dq^).

    Parameters
    ----------
    res : SimResult
        A run of an observer-based controller.
    first_steady_step : int
        Steps from this index on count as steady (the means and biases).

    Returns
    -------
    dict
        ``status``, ``steps``, ``fall_reason``, ``error_per_step`` (coordinate -> mean error per step),
        ``mean_abs_error_steady``, ``bias_steady``, ``first_steady_step``, ``max_abs_dq1_error`` (rad/s),
        ``friction_ratio`` (predicted against real, or None) and, with a disturbance estimate,
        ``disturbance_estimate_steady``.
    """
    n = res.q.shape[1]
    z = res.controller_state
    err = z[:, : 2 * n] - np.hstack([res.q, res.dq])
    per_step = {f"{'d' if i >= n else ''}q{i % n + 1}": _per_step(res, err[:, i]) for i in range(2 * n)}
    steady = res.step >= first_steady_step
    mean_abs_steady = {
        k: (float(np.mean(np.abs(err[steady, i]))) if steady.any() else None) for i, k in enumerate(per_step)
    }
    bias_steady = {k: (float(np.mean(err[steady, i])) if steady.any() else None) for i, k in enumerate(per_step)}
    rec = {
        "status": res.status,
        "steps": int(res.steps),
        "fall_reason": res.fall_reason,
        "error_per_step": per_step,
        "mean_abs_error_steady": mean_abs_steady,
        "bias_steady": bias_steady,
        "first_steady_step": int(first_steady_step),
        "max_abs_dq1_error": float(np.max(np.abs(err[:, n]))) if len(err) else None,
    }
    names = list(res.meta.get("diagnostic_names", []))
    if "predicted_friction_ratio" in names and len(res.t):
        pred = res.diagnostics[:, names.index("predicted_friction_ratio")]
        real = np.abs(res.grf[:, 0]) / np.maximum(res.grf[:, 1], 1e-9)
        ok = np.isfinite(pred) & np.isfinite(real) & (res.grf[:, 1] > 1.0)
        rec["friction_ratio"] = {
            "max_predicted": float(pred[ok].max()) if ok.any() else None,
            "max_real": float(real[ok].max()) if ok.any() else None,
            "mean_real_minus_predicted": float(np.mean(real[ok] - pred[ok])) if ok.any() else None,
            "max_real_minus_predicted": float(np.max(real[ok] - pred[ok])) if ok.any() else None,
        }
    else:
        rec["friction_ratio"] = None
    labels = list(res.meta.get("controller_state_labels", []))
    dist = [i for i, lb in enumerate(labels) if "^ (" in lb]
    if dist and steady.any():
        rec["disturbance_estimate_steady"] = {labels[i]: float(np.mean(z[steady, i])) for i in dist}
    return rec


def estimation_table(runs: dict) -> list[dict]:
    """Rows (case, controller, variant, record) for the diagnosis runs in ``runs``
    (name -> ScenarioRun or SimResult).

    Parameters
    ----------
    runs : dict
        Scenario name -> ScenarioRun or SimResult; missing diagnosis runs are skipped.

    Returns
    -------
    list of dict
        ``case``, ``label``, ``controller``, ``variant`` and the :func:`estimation_record` of the run.
    """
    rows = []
    for case, (label, _) in DIAGNOSIS_CASES.items():
        for v in ("robust", "paper"):
            for t in OBSERVER_CONTROLLERS:
                name = f"diag_{case}_{t}" + ("" if v == "robust" else f"-{v}")
                r = runs.get(name)
                if r is None:
                    continue
                res = getattr(r, "result", r)
                rows.append({"case": case, "label": label, "controller": t, "variant": v, **estimation_record(res)})
    return rows


def figure_estimation(runs: dict, path, *, title: str = "Estimation error of the observer-based controllers"):
    """q1' estimation error per step (one panel per case) and, for the hip force, predicted vs real friction ratio.

    Parameters
    ----------
    runs : dict
        Scenario name -> ScenarioRun or SimResult (as for :func:`estimation_table`).
    path : str or path-like
        The PNG to write.
    title : str
        The figure's title.

    Returns
    -------
    Path
        ``path``.
    """
    from matplotlib.figure import Figure

    from .figures import save_figure

    cases = list(DIAGNOSIS_CASES)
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
        ax.set_title(DIAGNOSIS_CASES[case][0], fontsize=10)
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
