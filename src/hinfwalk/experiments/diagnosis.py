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
* the run's end (status, steps, fall reason)

(:func:`hinfwalk.sim.metrics.estimation_record` of each run).
:func:`hinfwalk.report.diagnosis_figures.figure_estimation` draws the q1'
estimation error per step for each controller and disturbance, and the
predicted and real friction ratios over the run of the hip-force case.
"""

from __future__ import annotations

from ..sim.metrics import estimation_record
from .schema import Scenario, scenario_from_dict

__all__ = ["DIAGNOSIS_CASES", "diagnosis_scenarios", "estimation_table"]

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
        ``case``, ``label``, ``controller``, ``variant`` and the
        :func:`~hinfwalk.sim.metrics.estimation_record` of the run.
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
