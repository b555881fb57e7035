"""Disturbance families of the robustness atlas: a magnitude -> scenario overrides.

A family turns one non-negative **magnitude** (in the family's unit) into a
partial scenario dictionary that is deep-merged over a design (see
:func:`hinfwalk.experiments.atlas.plan.merge`). The direction of the
disturbance is part of the family (``slope_down`` and ``slope_up``,
``hip_force`` and ``hip_force_back``), so magnitudes are never negative.

Each family has a *safe* end of its search interval (the magnitude expected
to be survived: no disturbance, or the nominal value) and a *far* end:

* ``direction = "max"``: the atlas reports the largest magnitude survived,
  searching up from ``lo`` (safe) to ``hi`` (far);
* ``direction = "min"``: the smallest magnitude that is still survived,
  searching down from ``hi`` (safe) to ``lo`` (far) (e.g. the ground friction
  coefficient mu).

Adding a family is one entry of :data:`FAMILIES` (a name, a label, a unit,
the magnitude -> overrides function, a default interval and resolution).
Every key a family sets is validated by the scenario schema when the plan is
made, so a family whose key is missing fails before any work, naming it.

``compiled`` says whether the magnitude is a constant of the C code the
simulator generates (a new magnitude compiles new code, about 1-7 s: the
sample time, the plant mismatch) or a run-time value: disturbance and sensor
magnitudes are run-time parameters of the compiled sample
(:mod:`hinfwalk.sim.magnitudes`), slopes are one of its inputs, the
impact-map perturbation is applied in Python, the ground's mu is a setting
of the Python event handling. ``engine = "auto"`` runs the cases of a
compiled family in CasADi's virtual machine
(:meth:`hinfwalk.experiments.atlas.plan.Plan.engine`).

How the cases of one (design, family) are advanced is decided by the worker
from the simulator itself (:meth:`hinfwalk.sim.Simulator.accepts`), not from
this table: magnitudes that only change disturbance or sensor magnitudes, or
the initial condition, share one simulator and one ``run_batch`` call;
slopes share one simulator, run after run (the terrain is not a per-run
argument of ``run_batch``); the others get a simulator per magnitude
(:mod:`hinfwalk.experiments.atlas.worker`).

``design_overrides`` (optional) adds design-dependent keys to every
magnitude of a family: the IMU family sets the observer's measurement-noise
unit for q1 as the shipped IMU scenarios do, so that it measures the design
a user would build for an IMU.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

__all__ = ["Family", "FAMILIES", "family_names", "position_only_controller", "clean_magnitude", "IMU_SIGMA_Q1"]

#: Coulomb friction magnitudes (88) of the paper, N m (q1 has none); must match the schema's default.


def clean_magnitude(x: float) -> float:
    """Round away binary noise and turn -0.0 into 0.0 (scenario digests are taken of the JSON).

    Parameters
    ----------
    x : float
        A magnitude.

    Returns
    -------
    float
        ``x`` rounded to 12 decimals.
    """
    v = round(float(x), 12)
    return 0.0 if v == 0 else v


_clean = clean_magnitude


def position_only_controller(scenario: dict) -> str | None:
    """``None`` if the design measures joint positions only (an IMU for q1 can replace an encoder), else why not.

    An ``applies`` of :class:`Family` (the IMU families).

    Parameters
    ----------
    scenario : dict
        The design's scenario dump (its ``controller.type``).

    Returns
    -------
    str or None
    """
    ctype = scenario.get("controller", {}).get("type", "hinf_output_feedback")
    if ctype in ("hinf_output_feedback", "pd_luenberger"):
        return None
    return f"controller {ctype!r} needs measured velocities; the IMU gives positions only"


def _always(scenario: dict) -> str | None:
    return None


@dataclass(frozen=True)
class Family:
    """One disturbance family.

    Attributes
    ----------
    name : str
        Key in the atlas spec (``[families.<name>]``).
    label : str
        Human-readable description (figures, report).
    unit : str
        Unit of the magnitude ("deg", "N", "%", "rad", "x", "ms", "").
    overrides : callable
        ``overrides(magnitude) -> dict``: the partial scenario of that magnitude.
        The safe end of a family with no disturbance must give ``{}`` or the
        schema defaults, so that it shares the design's baseline run.
    lo, hi : float
        Default search interval (unit of the magnitude), ``0 <= lo < hi``.
    resolution : float
        Default bisection resolution (unit of the magnitude).
    domain : (float, float)
        Admissible magnitudes (the scenario schema's range in this unit).
    direction : {"max", "min"}
        Largest magnitude survived, or smallest (module docstring).
    claim : float or None
        What the paper reports its H-infinity output feedback survives (same
        unit), marked on the figures; None if the paper says nothing.
    claim_source : str
        Where in the paper.
    applies : callable
        ``applies(design_scenario_dict) -> None`` if the family can be applied
        to the design, else the reason it cannot (the pair is skipped).
    compiled : bool
        The magnitude is a constant of the simulator's C code (module docstring).
    limits : callable, optional
        ``limits(design_scenario_dict) -> (lo_min, hi_max, note)``: the
        design admits only part of the interval (e.g. a contact-aware
        controller needs the ground's mu above its own friction ratio); the
        search interval is clipped and the note is reported.
    design_overrides : callable, optional
        ``design_overrides(design_scenario_dict) -> dict``: a partial scenario that depends on the design, merged
        under the magnitude's (:meth:`scenario_overrides`).
    """

    name: str
    label: str
    unit: str
    overrides: Callable[[float], dict]
    lo: float
    hi: float
    resolution: float
    domain: tuple[float, float]
    direction: Literal["max", "min"] = "max"
    claim: float | None = None
    claim_source: str = ""
    applies: Callable[[dict], str | None] = field(default=_always)
    compiled: bool = True
    limits: Callable[[dict], tuple[float | None, float | None, str]] | None = None
    design_overrides: Callable[[dict], dict] | None = None

    def scenario_overrides(self, magnitude: float, design: dict) -> dict:
        """The partial scenario of ``magnitude`` for a design (``design``: its full scenario dump).

        Controller fields the design's controller type does not have (the
        observer substeps of the sample-time family, for a full-state
        controller) are left out: a controller configuration accepts only its
        own fields.

        Parameters
        ----------
        magnitude : float
            The family's magnitude (its unit).
        design : dict
            The design's full scenario dump.

        Returns
        -------
        dict
        """
        out = self.overrides(magnitude)
        if self.design_overrides is not None:
            out = merge(self.design_overrides(design), out)
        if "controller" in out and design.get("controller", {}).get("type"):
            from ...control.config import config_class

            fields = config_class(design["controller"]["type"]).model_fields
            kept = {k: v for k, v in out["controller"].items() if k in fields}
            out = {k: v for k, v in out.items() if k != "controller"} | ({"controller": kept} if kept else {})
        return out

    @property
    def safe(self) -> float:
        """The end of the default interval that is expected to be survived."""
        return self.lo if self.direction == "max" else self.hi


def merge(*dicts: dict) -> dict:
    """Deep merge of partial scenarios, later ones winning (tables merged, lists and values replaced)."""
    out: dict = {}
    for d in dicts:
        for k, v in d.items():
            if isinstance(v, dict) and isinstance(out.get(k), dict):
                out[k] = merge(out[k], v)
            else:
                out[k] = copy.deepcopy(v)
    return out


def _slope(sign: float) -> Callable[[float], dict]:
    return lambda a: {"terrain": {"slopes_deg": [_clean(sign * a)]}} if a else {}


def _hip(sign: float) -> Callable[[float], dict]:
    return lambda f: {"disturbances": {"hip_force": [_clean(sign * f), 0.0]}} if f else {}


def _friction(scale: float) -> dict:
    if not scale:
        return {}
    return {"disturbances": {"friction": True, "friction_scale": _clean(scale)}}  # x the robot's joint_friction (88)


def _sample_time(ms: float) -> dict:
    # The observer integrates over a sample with substeps of at most 2 ms. Scenario 09_sample_10ms uses
    # 1 ms (10 substeps); 2 ms gives the same run to 1e-3 rad/s on the Poincare section (5 vs 10
    # substeps at 10 ms: max deviation 0.03638 vs 0.03615 rad/s) and halves the compile time, which
    # grows faster than linearly with the substeps (the observer's RK4 is unrolled in the C code).
    # The schema's default is the same (one substep per 2 ms); the key is still set between 2 and 10 ms, where
    # the default was one substep until 2026-12, so that the cases keep their digests.
    out: dict = {"sample_time": _clean(ms / 1000.0)}
    if 2.0 < ms <= 10.0 + 1e-9:
        out["controller"] = {"observer_substeps": max(1, math.ceil(ms / 2.0 - 1e-9))}
    return out


def _push(sign: float) -> Callable[[float], dict]:
    return lambda p: {"disturbances": {"push": [_clean(sign * p), 0.0]}} if p else {}


def _plant(key: str, sign: float) -> Callable[[float], dict]:
    return lambda p: {"plant": {key: _clean(sign * p / 100.0)}} if p else {}


#: The observer's measurement-noise unit sigma_y for q1 measured through the hip IMU (rad): what the
#: shipped IMU scenarios (02_imu_1pct, 03_imu_10pct) set whatever the noise level (SPEC: q1 from the IMU
#: is trusted at its 10 % noise level, the encoders at the design's own sigma_y).
IMU_SIGMA_Q1 = 0.15
#: The IMU of the shipped scenarios and of section 5.4.2: 1 % precision over +/- 2 g.
_IMU = {"type": "imu", "precision": 0.01, "range_g": 2.0, "noise_mode": "relative"}


def _imu_observer(scenario: dict) -> dict:
    """sigma_y = (IMU_SIGMA_Q1, the design's sigma_y for q2..q5), as the shipped IMU scenarios set it."""
    s = scenario.get("controller", {}).get("sigma_y", 1e-3)
    s = [float(v) for v in s] if isinstance(s, (list, tuple)) else [float(s)] * 5
    return {"controller": {"sigma_y": [IMU_SIGMA_Q1, *s[1:]]}}


def _mu_limits(scenario: dict) -> tuple[float | None, float | None, str]:
    """A contact-aware controller allows |F_x| <= mu_c F_y: the ground's mu must stay above mu_c."""
    from ...control.config import ControllerConfig, resolve_table

    try:
        r = ControllerConfig.model_validate(
            resolve_table(scenario.get("controller", {}), scenario.get("robot", "rabbit"))
        )
    except ValueError:  # an invalid design: the scenario's validation reports it
        return None, None, ""
    if r.contact_aware:
        mu_c = float(r.mu_c)
        return (
            mu_c,
            None,
            f"searched above the design's mu_c = {mu_c:g} (its contact-aware torque needs the ground's mu > mu_c)",
        )
    return None, None, ""


_TABLE = [
    Family(
        "slope_down",
        "single-step virtual slope down (first step, flat after)",
        "deg",
        _slope(-1.0),
        lo=0.0,
        hi=16.0,
        resolution=0.25,
        domain=(0.0, 30.0),
        claim=2.0,
        claim_source="5.4.3, Fig. 12: -2 deg then 10 deg",
        compiled=False,
    ),
    Family(
        "slope_up",
        "single-step virtual slope up (first step, flat after)",
        "deg",
        _slope(1.0),
        lo=0.0,
        hi=16.0,
        resolution=0.25,
        domain=(0.0, 30.0),
        claim=5.0,
        claim_source="5.4.3, Fig. 12: 5 deg once",
        compiled=False,
    ),
    Family(
        "alternating_slope",
        "alternating virtual slopes -a, +a, -a, ...",
        "deg",
        lambda a: {"terrain": {"slopes_deg": [_clean(-a), _clean(a)], "repeat": True}} if a else {},
        lo=0.0,
        hi=12.0,
        resolution=0.25,
        domain=(0.0, 30.0),
        claim=5.0,
        claim_source="5.4.3, Fig. 12: alternating -5/5 deg",
        compiled=False,
    ),
    Family(
        "hip_force",
        "constant horizontal force at the hip, forward (+x), single support",
        "N",
        _hip(1.0),
        lo=0.0,
        hi=40.0,
        resolution=0.5,
        domain=(0.0, 1e6),
        claim=5.0,
        claim_source="5.4.6: 5 N (with the other persistent disturbances)",
        compiled=False,
    ),
    Family(
        "hip_force_back",
        "constant horizontal force at the hip, backward (-x), single support",
        "N",
        _hip(-1.0),
        lo=0.0,
        hi=40.0,
        resolution=0.5,
        domain=(0.0, 1e6),
        compiled=False,
    ),
    Family(
        "impact_map",
        "post-impact velocities scaled by (1 + p)",
        "%",
        lambda p: {"disturbances": {"impact_perturbation": _clean(p / 100.0)}} if p else {},
        lo=0.0,
        hi=50.0,
        resolution=0.5,
        domain=(0.0, 50.0),
        claim=5.0,
        claim_source="5.4.6: 5 % (with the other persistent disturbances)",
        compiled=False,
    ),
    Family(
        "impact_map_minus",
        "post-impact velocities scaled by (1 - p)",
        "%",
        lambda p: {"disturbances": {"impact_perturbation": _clean(-p / 100.0)}} if p else {},
        lo=0.0,
        hi=50.0,
        resolution=0.5,
        domain=(0.0, 50.0),
        compiled=False,
    ),
    Family(
        "measurement_sine",
        "w_y = A sin(2 t) on every measured joint position",
        "rad",
        lambda a: {"disturbances": {"measurement_amplitude": _clean(a)}} if a else {},
        lo=0.0,
        hi=0.2,
        resolution=0.0025,
        domain=(0.0, 1.0),
        claim=0.05,
        claim_source="5.4.6: 0.05 sin(2t) rad (with the other persistent disturbances)",
        compiled=False,
    ),
    Family(
        "imu_noise",
        "q1 from the hip IMU (1 % accelerometers, +/- 2 g), relative white noise on q1; "
        "observer sigma_y(q1) = 0.15 rad as in the IMU scenarios",
        "%",
        lambda p: {"sensor": {**_IMU, "q1_noise": _clean(p / 100.0)}},
        lo=0.0,
        hi=100.0,
        resolution=1.0,
        domain=(0.0, 100.0),
        claim=10.0,
        claim_source="5.4.2, Figs. 9-10: 10 %",
        applies=position_only_controller,
        compiled=False,
        design_overrides=_imu_observer,
    ),
    Family(
        "joint_friction_scale",
        "Coulomb friction (88) on the actuated joints, scaled",
        "x",
        _friction,
        lo=0.0,
        hi=10.0,
        resolution=0.1,
        domain=(0.0, 100.0),
        claim=1.0,
        claim_source="5.4.4, Fig. 13: the paper's coefficients",
        compiled=False,
    ),
    Family(
        "sample_time",
        "controller sample time (zero-order hold; observer substeps <= 2 ms)",
        "ms",
        _sample_time,
        lo=1.0,
        hi=16.0,
        resolution=1.0,
        domain=(0.1, 100.0),
        claim=10.0,
        claim_source="5.4.5, Fig. 15: 10 ms",
    ),
    Family(
        "push",
        "impulsive forward push at the hip, 10 ms in the middle of the second step",
        "N s",
        _push(1.0),
        lo=0.0,
        hi=16.0,
        resolution=0.25,
        domain=(0.0, 1e3),
        compiled=False,
    ),
    Family(
        "push_back",
        "impulsive backward push at the hip, 10 ms in the middle of the second step",
        "N s",
        _push(-1.0),
        lo=0.0,
        hi=16.0,
        resolution=0.25,
        domain=(0.0, 1e3),
        compiled=False,
    ),
    Family(
        "torso_mass",
        "model mismatch: the simulated torso is p % heavier than the controller's model",
        "%",
        _plant("torso_mass_error", 1.0),
        lo=0.0,
        hi=100.0,
        resolution=1.5625,
        domain=(0.0, 500.0),
    ),
    Family(
        "torso_mass_minus",
        "model mismatch: the simulated torso is p % lighter than the controller's model",
        "%",
        _plant("torso_mass_error", -1.0),
        lo=0.0,
        hi=80.0,
        resolution=1.25,
        domain=(0.0, 89.0),
    ),
    Family(
        "torso_inertia",
        "model mismatch: the simulated torso's inertia about its CoM is p % larger",
        "%",
        _plant("torso_inertia_error", 1.0),
        lo=0.0,
        hi=400.0,
        resolution=6.25,
        domain=(0.0, 1000.0),
    ),
    Family(
        "torso_inertia_minus",
        "model mismatch: the simulated torso's inertia about its CoM is p % smaller",
        "%",
        _plant("torso_inertia_error", -1.0),
        lo=0.0,
        hi=89.0,
        resolution=1.25,
        domain=(0.0, 89.0),
    ),
    Family(
        "link_length",
        "model mismatch: the simulated femurs and tibias are p % longer",
        "%",
        _plant("leg_length_error", 1.0),
        lo=0.0,
        hi=32.0,
        resolution=0.5,
        domain=(0.0, 50.0),
    ),
    Family(
        "link_length_minus",
        "model mismatch: the simulated femurs and tibias are p % shorter",
        "%",
        _plant("leg_length_error", -1.0),
        lo=0.0,
        hi=32.0,
        resolution=0.5,
        domain=(0.0, 50.0),
    ),
    Family(
        "mu",
        "smallest ground friction coefficient mu that still walks",
        "",
        lambda m: {"terrain": {"friction_coefficient": _clean(m)}},
        lo=0.05,
        hi=1.0,
        resolution=0.01,
        domain=(0.001, 10.0),
        direction="min",
        compiled=False,
        limits=_mu_limits,
    ),
]

#: Every family by name.
FAMILIES: dict[str, Family] = {f.name: f for f in _TABLE}


def family_names() -> list[str]:
    """Names of the registered families, in table order."""
    return list(FAMILIES)
