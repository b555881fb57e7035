"""Robustness measurements: largest disturbances survived, speed recovery, gains near the impact, contact-torque
activity.

* :func:`largest_survived`: bisection on a disturbance magnitude between 0
  (survived) and a cap, to a stated resolution, with the fall reason just
  beyond the survived value;
* :func:`max_slope`: the largest single-step virtual slope (degrees) a
  controller survives (first step sloped, flat after);
* :func:`max_measurement_sine`: the largest amplitude of the measurement
  disturbance a sin(2t) rad (on every joint) a scenario survives, the other
  disturbances unchanged;
* :func:`speed_recovery_scenarios`, :func:`speed_per_step`: how fast the
  walking speed returns after a push and after a slope step;
* :func:`gain_profile`: the eta and I gains of a design along the period
  (the pre-impact rise of the paper's design, and the blended jump's remedy);
* :func:`contact_torque_activity`: how often and how much the contact-aware
  torque changed the controller's command in a run.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..gait.gait import Gait
from ..sim import SimOptions, Simulator, SlopeSequence
from ..sim.metrics import recovery_steps, speed_per_step
from ..sim.result import SimResult
from .schema import Scenario, scenario_from_dict

__all__ = [
    "largest_survived",
    "max_slope",
    "max_measurement_sine",
    "speed_recovery_scenarios",
    "speed_per_step",
    "recovery_steps",
    "gain_profile",
    "contact_torque_activity",
]


def largest_survived(
    survives: Callable[[float], tuple[bool, str | None]],
    *,
    high: float,
    resolution: float,
    scan_step: float | None = None,
) -> dict:
    """Largest magnitude in [0, high] for which ``survives(m)`` holds, by bisection.

    Survival need not be monotone in the magnitude (a larger slope can be
    survived where a smaller one falls). With ``scan_step`` the magnitudes
    0, scan_step, 2 scan_step, ... are tried first, up to the first failure,
    and the bisection runs between the last survived one and it: the result
    is then "every magnitude of the scan up to ``max`` survived" (islands of
    failure narrower than ``scan_step`` can be missed). Without it, plain
    bisection between 0 and ``high``.

    Parameters
    ----------
    survives : callable m -> (survived, fall_reason)
    high : float
        The cap of the search (> 0).
    resolution : float
        Stop when the bracket is narrower than this (> 0).
    scan_step : float, optional
        Step of the ascending scan before the bisection.

    Returns
    -------
    dict
        ``max`` (largest survived, None if 0 already fails), ``first_failure``
        (smallest failing magnitude found, None if the cap survives),
        ``fall_reason`` just beyond, ``evaluations``, ``resolution``, ``capped``.
    """
    if not high > 0 or not resolution > 0:
        raise ValueError(f"high and resolution must be > 0; got high={high!r}, resolution={resolution!r}")
    seen: dict[float, tuple[bool, str | None]] = {}

    def test(m):
        if m not in seen:
            seen[m] = survives(m)
        return seen[m]

    ok0, why0 = test(0.0)
    if not ok0:
        return {
            "max": None,
            "first_failure": 0.0,
            "fall_reason": why0,
            "evaluations": len(seen),
            "resolution": resolution,
            "capped": False,
        }
    lo, hi, reason = 0.0, high, None
    if scan_step is not None:
        if not scan_step > 0:
            raise ValueError(f"scan_step must be > 0; got {scan_step!r}")
        m = scan_step
        while m < high - 1e-12:
            ok, why = test(m)
            if not ok:
                hi, reason = m, why
                break
            lo = m
            m += scan_step
    if reason is None:
        ok, why = test(high)
        if ok:
            return {
                "max": high,
                "first_failure": None,
                "fall_reason": None,
                "evaluations": len(seen),
                "resolution": resolution,
                "capped": True,
                "scan_step": scan_step,
            }
        reason = why
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        ok, why = test(mid)
        if ok:
            lo = mid
        else:
            hi, reason = mid, why
    return {
        "max": lo,
        "first_failure": hi,
        "fall_reason": reason,
        "evaluations": len(seen),
        "resolution": resolution,
        "capped": False,
        "scan_step": scan_step,
    }


def max_slope(
    controller,
    gait: Gait,
    *,
    direction: float,
    steps: int = 8,
    tol_deg: float = 0.25,
    hi_deg: float = 30.0,
    scan_deg: float | None = 1.0,
    options: SimOptions | None = None,
) -> dict:
    """Largest single-step virtual slope (degrees; first step only, flat after) that ``controller`` survives.

    ``direction`` is +1 (up) or -1 (down); a run survives if it completes
    ``steps`` steps. Slopes 0, 1, 2, ... degrees (``scan_deg``) are tried up to
    the first failure, then bisected to ``tol_deg``: every slope of the scan
    up to ``max_deg`` is survived. Returns the :func:`largest_survived` record
    with the keys ``max_deg``, ``first_failure_deg``, ``tolerance_deg``, ``scan_deg``.

    Parameters
    ----------
    controller : Controller
        The controller.
    gait : Gait
        The gait (its model and initial state).
    direction : float
        +1 (up) or -1 (down).
    steps : int
        Steps a run must complete.
    tol_deg : float
        Bisection resolution (deg).
    hi_deg : float
        The cap of the search (deg).
    scan_deg : float, optional
        Step of the ascending scan (deg); None: plain bisection.
    options : SimOptions, optional
        Simulator options; default: 3 s per step at most, no Poincare section.

    Returns
    -------
    dict
    """
    m = gait.model
    q0, dq0 = gait.initial_state()
    opts = options or SimOptions(max_step_time=3.0, section=None)

    def survives(a: float):
        sim = Simulator(m, controller, terrain=SlopeSequence([direction * a]), options=opts)
        res = sim.run(q0, dq0, steps=steps, t_max=3.0 * steps)
        return res.completed, res.fall_reason

    r = largest_survived(survives, high=hi_deg, resolution=tol_deg, scan_step=scan_deg)
    out = {
        "max_deg": r["max"],
        "first_failure_deg": r["first_failure"],
        "fall_reason": r["fall_reason"],
        "evaluations": r["evaluations"],
        "tolerance_deg": tol_deg,
        "scan_deg": scan_deg,
    }
    if r["max"] is None:
        out["note"] = "falls on flat ground"
    elif r["capped"]:
        out["note"] = f"survives the cap {hi_deg} deg"
    return out


def max_measurement_sine(
    scenario: Scenario, designs, *, high: float = 0.1, resolution: float = 0.0025, scan_step: float | None = 0.01
) -> dict:
    """Largest amplitude (rad) of the measurement sine of ``scenario`` that it survives (``steps`` steps), the rest
    unchanged.

    Amplitudes 0, 0.01, 0.02, ... rad (``scan_step``) are tried up to the first failure, then bisected to
    ``resolution``.

    Parameters
    ----------
    scenario : Scenario
        The scenario whose ``disturbances.measurement_amplitude`` is searched.
    designs : Syntheses
        The design cache the runs use.
    high : float
        The cap of the search (rad).
    resolution : float
        Bisection resolution (rad).
    scan_step : float, optional
        Step of the ascending scan (rad); None: plain bisection.

    Returns
    -------
    dict
        The :func:`largest_survived` record, with ``scenario``.
    """
    from .runner import run_scenario

    base = scenario.model_dump()

    def survives(a: float):
        d = {**base, "disturbances": {**base["disturbances"], "measurement_amplitude": a}}
        run = run_scenario(scenario_from_dict(d), designs)
        return run.result.completed, run.result.fall_reason

    r = largest_survived(survives, high=high, resolution=resolution, scan_step=scan_step)
    r["scenario"] = scenario.name
    return r


def speed_recovery_scenarios(
    controller_types=("hinf_output_feedback", "pd_luenberger", "hzd"),
    *,
    push: float = 10.0,
    slope_deg: float = 5.0,
    steps: int = 10,
    variant: str = "robust",
) -> list[Scenario]:
    """Scenarios ``recovery_push_<type>`` (a forward push of ``push`` N s at mid-step 1) and ``recovery_slope_<type>``
    (one step ``slope_deg`` up).

    Parameters
    ----------
    controller_types : sequence of str
        The controllers.
    push : float
        The push's impulse (N s).
    slope_deg : float
        The slope of the one step up (deg).
    steps : int
        Steps of each run.
    variant : {"robust", "paper"}
        The controllers' configuration (``-<variant>`` ends the names of the paper's).

    Returns
    -------
    list of Scenario
        Two per controller type, the push first.
    """
    out = []
    for t in controller_types:
        ctrl = {"type": t, "variant": variant}
        out.append(
            scenario_from_dict(
                {
                    "name": f"recovery_push_{t}" + ("" if variant == "robust" else f"-{variant}"),
                    "title": f"speed recovery after a {push:g} N s push, {t}",
                    "steps": steps,
                    "controller": ctrl,
                    "disturbances": {"push": [push, 0.0]},
                }
            )
        )
        out.append(
            scenario_from_dict(
                {
                    "name": f"recovery_slope_{t}" + ("" if variant == "robust" else f"-{variant}"),
                    "title": f"speed recovery after one {slope_deg:g} degree up-slope step, {t}",
                    "steps": steps,
                    "controller": ctrl,
                    "terrain": {"slopes_deg": [slope_deg]},
                }
            )
        )
    return out


def gain_profile(design) -> dict:
    """The transverse state-feedback gain K = B2^T P along the period: max |K| on eta, eta', I at each grid time.

    ``design`` is a :class:`~hinfwalk.control.state_feedback.StateFeedbackDesign`.
    Returns ``t`` (s), ``s`` (t / T), ``eta``, ``deta``, ``I`` (arrays) and the
    summary ratios of the eta gain near the impact (s = 0.9, 0.98) to mid-step.

    Parameters
    ----------
    design : StateFeedbackDesign
        The transverse design (RABBIT's x_perp layout: I, eta (4), eta' (4)).

    Returns
    -------
    dict
    """
    K = np.asarray(design.gain)
    t = np.asarray(design.gain_t)
    s = (t - t[0]) / (t[-1] - t[0])
    eta = np.abs(K[:, :, 1:5]).max(axis=(1, 2))
    deta = np.abs(K[:, :, 5:9]).max(axis=(1, 2))
    kI = np.abs(K[:, :, 0]).max(axis=1)
    # the last grid point is the periodic wrap (P(T) taken at 0+): leave it out of the ratios
    inner = slice(0, len(t) - 1)
    mid = float(np.interp(0.5, s[inner], eta[inner]))
    return {
        "t": t,
        "s": s,
        "eta": eta,
        "deta": deta,
        "I": kI,
        "eta_mid": mid,
        "eta_ratio_0.9": float(np.interp(0.9, s[inner], eta[inner]) / mid),
        "eta_ratio_0.98": float(np.interp(0.98, s[inner], eta[inner]) / mid),
        "eta_max_ratio": float(eta[inner].max() / mid),
        "I_mid": float(np.interp(0.5, s[inner], kI[inner])),
        "jump": getattr(design, "jump", "impact"),
    }


def contact_torque_activity(res: SimResult) -> dict | None:
    """How often and how much the contact-aware torque acted in a run (None if the controller has none).

    Parameters
    ----------
    res : SimResult
        The run (its ``torque_correction`` diagnostic).

    Returns
    -------
    dict or None
        ``samples``, ``samples_acted``, ``fraction_acted``, ``max_correction`` and
        ``mean_correction_when_acting`` (N m).
    """
    names = list(res.meta.get("diagnostic_names", []))
    if "torque_correction" not in names or len(res.t) == 0:
        return None
    c = res.diagnostics[:, names.index("torque_correction")]
    c = c[np.isfinite(c)]
    acted = c > 1e-9
    return {
        "samples": int(len(c)),
        "samples_acted": int(acted.sum()),
        "fraction_acted": float(acted.mean()) if len(c) else 0.0,
        "max_correction": float(c.max()) if len(c) else 0.0,
        "mean_correction_when_acting": float(c[acted].mean()) if acted.any() else 0.0,
    }
