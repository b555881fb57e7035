"""Numbers that summarize a run, as reported in ``summary.json`` and the report.

Definitions
-----------
* Poincaré deviation: |theta' - theta'*| (rad/s) at the crossings of the
  section theta = pi/2 (decreasing theta), theta'* the orbit's value there.
  :func:`max_poincare_deviation` is taken over the crossings after the first
  impact (the first step is the transient of the initial condition), as in
  the paper's reading of Figs. 5, 10, 12 and 18; the figures' legends use the
  same function, so a figure and ``summary.json`` never disagree.
  ``final_poincare_deviation`` is the deviation at the last crossing of a run
  that completed; a run that fell has none (its last crossing is wherever the
  fall interrupted it, not where the walk settled).
* Tracking error: e(t) = ||q_a(t) - phi_a(theta(t))||_2 (rad), the violation of
  the virtual constraints; the cumulative tracking error is E(t) = int_0^t e dt
  (rad s, trapezoidal rule on the samples), reported at each impact (Fig. 19).
* time_10_steps: the time of the tenth impact (s).
* Stance force: ``min_normal_force`` is the smallest F_y of the run;
  ``max_friction_ratio`` the largest |F_x/F_y| over the samples where F_y is
  at least 5 % of the robot's weight, ``unloaded_samples`` the samples below
  that (:meth:`hinfwalk.sim.SimResult.stance_force_summary`).
* Estimation record (:func:`estimation_record`, the estimation diagnosis of
  ``hinfwalk reproduce``): the estimation error x^ - x of an observer-based
  controller per coordinate, averaged over each step and from a first steady
  step on, beside the stance friction ratio its contact-aware torque predicted
  and the one that occurred.
"""

from __future__ import annotations

import numpy as np

from ..gait.gait import Gait
from ..sim.result import SimResult

__all__ = [
    "speed_per_step",
    "recovery_steps",
    "tracking_error",
    "cumulative_tracking_error",
    "cumulative_tracking_error_per_step",
    "poincare_deviations",
    "max_poincare_deviation",
    "final_poincare_deviation",
    "run_metrics",
    "estimation_record",
]


def tracking_error(res: SimResult, gait: Gait) -> np.ndarray:
    """e(t) = ||q_a - phi_a(theta)|| at each sample (rad).

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        The gait it walks (its virtual constraints).

    Returns
    -------
    (M,) array
    """
    if len(res.t) == 0:
        return np.zeros(0)
    return np.linalg.norm(res.q[:, 1:] - gait.phi(res.theta), axis=1)


def cumulative_tracking_error(res: SimResult, gait: Gait) -> np.ndarray:
    """E(t) = int_0^t e dt at each sample (rad s), by the trapezoidal rule on the samples.

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        The gait it walks (its virtual constraints).

    Returns
    -------
    (M,) array
    """
    e = tracking_error(res, gait)
    if len(e) < 2:
        return np.zeros(len(e))
    dt = np.diff(res.t)
    return np.concatenate([[0.0], np.cumsum(0.5 * (e[1:] + e[:-1]) * dt)])


def cumulative_tracking_error_per_step(res: SimResult, gait: Gait) -> np.ndarray:
    """E at each impact (one value per completed step).

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        The gait it walks (its virtual constraints).

    Returns
    -------
    (steps,) array
    """
    E = cumulative_tracking_error(res, gait)
    if len(res.impact_t) == 0 or len(E) == 0:
        return np.zeros(0)
    return np.interp(res.impact_t, res.t, E)


def poincare_deviations(res: SimResult, gait: Gait, section: float = np.pi / 2) -> tuple[np.ndarray, np.ndarray]:
    """(step index, |theta' - theta'*|) at each crossing of the section.

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        The gait it walks (its virtual constraints).
    section : float
        The Poincare section theta = section (rad).

    Returns
    -------
    steps : (K,) int array
        The step during which each crossing happened (0 before the first impact).
    deviations : (K,) array
        |theta' - theta'*(section)| (rad/s).
    """
    _, xc, st = res.poincare(section)
    if len(xc) == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    dth = xc[:, res.n :] @ res.phase_row  # theta' = phase_row @ dq (RABBIT: dq1 + dq2 / 2)
    ref = float(gait.orbit().dtheta_at(section))
    return st, np.abs(dth - ref)


def max_poincare_deviation(res: SimResult, gait: Gait, section: float = np.pi / 2) -> float | None:
    """Largest |theta' - theta'*| (rad/s) over the crossings after the first impact.

    The one definition of the maximum Poincaré deviation (``summary.json``,
    report.md and the legends of the Poincaré-map figures).

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        Its orbit gives theta'* on the section.
    section : float
        The section theta = ``section`` (rad).

    Returns
    -------
    float or None
        None when the run has no crossing after its first impact.
    """
    st, dev = poincare_deviations(res, gait, section)
    after = dev[st >= 1]
    return float(after.max()) if len(after) else None


def final_poincare_deviation(res: SimResult, gait: Gait, section: float = np.pi / 2) -> float | None:
    """|theta' - theta'*| (rad/s) at the last crossing of a completed run; None for a run that fell or never crossed.

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        The gait it walks (its virtual constraints).
    section : float
        The Poincare section theta = section (rad).

    Returns
    -------
    float or None
    """
    if not res.completed:
        return None
    _, dev = poincare_deviations(res, gait, section)
    return float(dev[-1]) if len(dev) else None


def run_metrics(res: SimResult, gait: Gait) -> dict:
    """The per-run record of ``summary.json`` (plain Python types).

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        The gait it walks (its virtual constraints).

    Returns
    -------
    dict
        Status, steps, fall reason, end time, the Poincare deviations, the time of 10 steps, the cumulative tracking
        error per step, the stance-force summary, the largest torque, the mean step length and the wall time.
    """
    st, dev = poincare_deviations(res, gait)
    cte = cumulative_tracking_error_per_step(res, gait)
    model = gait.model
    force = res.stance_force_summary(weight=float(model.total_mass) * float(model.gravity))
    return {
        "completed": bool(res.completed),
        "status": res.status,
        "steps": int(res.steps),
        "fall_reason": res.fall_reason,
        "end_time": float(res.end_time),
        "max_poincare_deviation": max_poincare_deviation(res, gait),
        "final_poincare_deviation": final_poincare_deviation(res, gait),
        "poincare_deviation": dev.tolist(),
        "time_10_steps": float(res.impact_t[9]) if len(res.impact_t) >= 10 else None,
        "cumulative_tracking_error": cte.tolist(),
        **force,
        "max_torque": float(np.abs(res.torque).max()) if len(res.torque) else None,
        "mean_step_length": float(np.mean(res.step_lengths())) if res.steps else None,
        "wall_time": float(res.meta.get("wall_time", np.nan)),
    }


def speed_per_step(res: SimResult) -> np.ndarray:
    """Average speed (m/s) of each completed step after the first impact: step length / step duration.

    Parameters
    ----------
    res : SimResult
        The run.

    Returns
    -------
    (K,) array
    """
    L = res.step_lengths()
    T = res.step_durations()
    n = min(len(L) - 1, len(T))
    if n <= 0:
        return np.zeros(0)
    return L[1 : n + 1] / T[:n]


def recovery_steps(speeds: np.ndarray, nominal: float, *, tolerance: float = 0.02, after: int = 0) -> int | None:
    """Steps (from index ``after``) until the speed stays within ``tolerance`` (relative) of ``nominal``;
    None if it never does.

    Parameters
    ----------
    speeds : (K,) array
        Speed of each step (m/s), :func:`speed_per_step`.
    nominal : float
        The gait's speed (m/s).
    tolerance : float
        Relative tolerance.
    after : int
        Index of the first step counted.

    Returns
    -------
    int or None
    """
    rel = np.abs(np.asarray(speeds) - nominal) / nominal
    for k in range(after, len(rel)):
        if np.all(rel[k:] <= tolerance):
            return k - after
    return None


def _counted_steps(res: SimResult) -> int:
    """Step indices an estimation record covers: every step of a run that fell (the last one is where it fell);
    only the completed steps of a run that completed (the samples logged after its last impact, before the
    controller learns of it, belong to no step and hold the pre-impact estimate against the post-impact state)."""
    last = int(res.step.max()) + 1 if len(res.t) else 0
    return min(last, int(res.steps)) if res.status == "completed" else last


def _per_step(res: SimResult, values: np.ndarray) -> list[float]:
    return [float(np.nanmean(values[res.step == k])) for k in range(_counted_steps(res)) if np.any(res.step == k)]


def estimation_record(res: SimResult, *, first_steady_step: int = 2) -> dict:
    """The estimation record of one run (module docstring); the estimate is the first 2n controller states (q^, dq^).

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
    steady = (res.step >= first_steady_step) & (res.step < _counted_steps(res))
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
