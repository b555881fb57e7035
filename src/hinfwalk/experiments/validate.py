"""Independent validation on MuJoCo (soft contact): the rigid simulator's walks, again on another engine.

:func:`validate` runs, on the rigid simulator and on MuJoCo
(:class:`hinfwalk.sim.mujoco.MuJoCoSimulator`) with the same controller
objects, sensors, disturbances and terrain:

1. every controller (HZD, H-infinity state feedback, H-infinity output
   feedback, PD + Luenberger) from the orbit and from 5 % off it;
2. the slope and persistent-disturbance scenarios (and joint friction);
3. a contact-stiffness study: one controller from the orbit at MuJoCo contact
   time constants from soft to stiff, showing how the gap to the rigid
   simulator closes as the contact stiffens;
4. a soft-impact study (``soft_impacts``): every controller in both
   configurations (paper, robust), from the orbit and from 5 % off, on MuJoCo
   at contact time constants 0.4, 1 and 2 ms with damping ratios 1 and 3
   (impacts of 2-10 ms, elastic at damping ratio 1): whether the robust
   defaults depend on an instantaneous impact;

and writes ``validation.json`` (``runs``: one record per engine and run),
``validation.md`` (side-by-side tables and the section text for report.md:
:func:`hinfwalk.report.validation.validation_markdown`),
``validation_rigid_vs_mujoco.png`` and ``contact_stiffness.png``
(:mod:`hinfwalk.report.validation_figures`).

Definitions (each record of ``runs``)
-------------------------------------
* ``period`` (s): mean duration of the last (up to) 5 steps;
  ``step_length`` (m): mean length of the last (up to) 5 steps;
* ``poincare_last`` (rad/s): theta' at the last crossing of the section
  theta = pi/2 (``poincare_deviation_last``: its distance to the orbit's);
* ``peak_torque`` (N m): max |torque| over the run;
* ``stance_slip_mm``: the largest slip of a stance foot's contact point
  (MuJoCo; 0 for the rigid simulator, whose stance foot is pinned);
* ``airborne_ms``: total time with no foot on the ground (MuJoCo; 0 rigid);
* ``real_time_factor``: simulated time / wall time of the run.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._io import atomic_write_json, atomic_write_text
from ..control.synthesis import Syntheses
from ..report.validation import validation_markdown
from ..report.validation_figures import comparison_figure, stiffness_figure
from ..sim.mujoco import ContactSettings
from ..sim.result import SimResult
from .runner import load_gait, run_scenario, run_scenario_mujoco
from .schema import Scenario, load_scenario, scenario_from_dict

__all__ = [
    "validate",
    "run_scenario_mujoco",
    "run_record",
    "CONTROLLERS",
    "SCENARIOS",
    "STIFFNESS_STUDY",
    "SOFT_IMPACTS",
]

#: The four controllers of the paper.
CONTROLLERS = ("hzd", "hinf_state_feedback", "hinf_output_feedback", "pd_luenberger")
#: Shipped scenarios run on both engines: the virtual slopes, joint friction and the persistent disturbances.
SCENARIOS = (
    "slope_5",
    "slope_m2_10",
    "slope_alternating_5",
    "friction",
    "persistent_hinf",
    "persistent_pd",
    "persistent_hinf_partial",
    "persistent_pd_partial",
)
#: Contact settings of the stiffness study, soft to stiff: (timeconst s, timestep s).
STIFFNESS_STUDY = ((5e-3, 2e-4), (2e-3, 2e-4), (1e-3, 2e-4), (6e-4, 2e-4), (4e-4, 2e-4), (2e-4, 1e-4))
#: Contact settings of the soft-impact study: (timeconst s, dampratio).
SOFT_IMPACTS = tuple((tc, dr) for tc in (4e-4, 1e-3, 2e-3) for dr in (1.0, 3.0))
#: Configurations of the soft-impact study.
SOFT_VARIANTS = ("paper", "robust")
_LAST = 5  # steps averaged for the period and the step length


# ----------------------------------------------------------------------------------------------
# One scenario on MuJoCo
# ----------------------------------------------------------------------------------------------
# ----------------------------------------------------------------------------------------------
# Records
# ----------------------------------------------------------------------------------------------
def _f(v):
    """A float for JSON (None for NaN or missing)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def run_record(result: SimResult, gait, *, engine: str, controller: str, **label) -> dict:
    """The ``validation.json`` record of one run (see the module docstring for the definitions).

    Parameters
    ----------
    result : SimResult
        A run of either engine.
    gait : Gait
        The gait (for the orbit's theta' on the section).
    engine : {"rigid", "mujoco"}
    controller : str
    **label
        ``start=...`` or ``scenario=...`` (and anything else to record).
    """
    dur = result.step_durations()
    lengths = result.step_lengths()
    period = float(np.mean(dur[-_LAST:])) if len(dur) else None
    step_length = float(np.mean(lengths[-_LAST:])) if len(lengths) else None
    _, xc, _ = result.poincare(math.pi / 2)
    n = result.n
    dtheta_sec = xc[:, n:] @ result.phase_row if len(xc) else np.zeros(0)  # theta' = phase_row . q' at the crossings
    p_last = float(dtheta_sec[-1]) if len(xc) else None
    p_ref = float(gait.orbit().dtheta_at(math.pi / 2))
    grf = result.grf
    ok = np.isfinite(grf).all(axis=1) if len(grf) else np.zeros(0, dtype=bool)
    ratio = np.abs(grf[ok, 0]) / np.maximum(grf[ok, 1], 1e-12) if ok.any() else np.array([np.nan])
    meta = result.meta
    wall = meta.get("wall_time")
    rec = {
        "controller": controller,
        **label,
        "engine": engine,
        "status": result.status,
        "steps": int(result.steps),
        "period": _f(period),
        "step_length": _f(step_length),
        "poincare_last": _f(p_last),
        "poincare_deviation_last": _f(abs(p_last - p_ref)) if p_last is not None else None,
        "peak_torque": _f(np.abs(result.torque).max()) if len(result.torque) else None,
        "stance_slip_mm": _f(meta.get("stance_slip_mm", 0.0)),
        "airborne_ms": _f(meta.get("airborne_ms", 0.0)),
        "fall_reason": result.fall_reason,
        "end_time": _f(result.end_time),
        "min_normal_force": _f(np.min(grf[ok, 1])) if ok.any() else None,
        "max_friction_ratio": _f(np.max(ratio)),
        "wall_time": _f(wall),
        "real_time_factor": _f(result.end_time / wall) if wall else None,
        "step_durations": [float(v) for v in dur],
        "step_lengths": [float(v) for v in lengths],
        "poincare": [float(v) for v in dtheta_sec],
    }
    if engine == "mujoco":
        rec["contact"] = meta.get("contact")
        rec["max_penetration_mm"] = _f(meta.get("max_penetration_mm"))
        rec["peak_normal_force"] = _f(meta.get("peak_normal_force"))
        rec["stance_slip_per_step_mm"] = [float(v) for v in meta.get("stance_slip_per_step_mm", [])]
        rec["double_support_ms"] = [float(v) for v in meta.get("double_support_ms", [])]
        rec["stance_unloaded_fraction"] = _f(meta.get("stance_unloaded_fraction"))
    return rec


def _pct(a, b):
    if a is None or b is None or b == 0:
        return None
    return 100.0 * (a / b - 1.0)


def _compare(rigid: dict, mj: dict) -> dict:
    key = {k: rigid[k] for k in ("controller", "start", "scenario") if k in rigid}
    agree = (rigid["status"] == "fall") == (mj["status"] == "fall")
    return {
        **key,
        "rigid_status": rigid["status"],
        "mujoco_status": mj["status"],
        "rigid_steps": rigid["steps"],
        "mujoco_steps": mj["steps"],
        "period_diff_pct": _f(_pct(mj["period"], rigid["period"])),
        "step_length_diff_pct": _f(_pct(mj["step_length"], rigid["step_length"])),
        "poincare_last_diff": _f(mj["poincare_last"] - rigid["poincare_last"])
        if mj["poincare_last"] is not None and rigid["poincare_last"] is not None
        else None,
        "outcome_agrees": bool(agree),
    }


def _explain(rigid: dict, mj: dict, r_res: SimResult, m_res: SimResult) -> str:
    """Why the engines disagree on the outcome: the fall reason and the contact evidence of both."""

    def forces(res: SimResult, t_end: float) -> str:
        g = res.grf
        sel = np.isfinite(g).all(axis=1) & (res.t <= t_end)
        if not sel.any():
            return "no force samples"
        ratio = np.abs(g[sel, 0]) / np.maximum(g[sel, 1], 1e-12)
        i = int(np.argmax(ratio))
        return f"min F_y {np.min(g[sel, 1]):.0f} N, max |F_x/F_y| {ratio[i]:.2f} (at t = {res.t[sel][i]:.3f} s)"

    fell, walked = (rigid, mj) if rigid["status"] == "fall" else (mj, rigid)
    f_res, w_res = (r_res, m_res) if fell is rigid else (m_res, r_res)
    t_fall = f_res.end_time
    lines = [
        f"{fell['engine']} falls after {fell['steps']} steps ({fell['fall_reason']}); "
        f"{walked['engine']} walks {walked['steps']} steps ({walked['status']}).",
        f"Contact up to t = {t_fall:.3f} s: rigid {forces(r_res, t_fall)}; MuJoCo {forces(m_res, t_fall)}, "
        f"stance slip {mj['stance_slip_mm']:.2f} mm, time airborne {mj['airborne_ms']:.1f} ms, "
        f"peak normal force {mj.get('peak_normal_force') or 0:.0f} N.",
    ]
    reason_r = rigid["fall_reason"] or ""
    if rigid["status"] == "fall" and ("friction" in reason_r or "slipped" in reason_r):
        lines.append(
            "The rigid simulator ends a run as soon as the required "
            "stance force leaves the friction cone; on MuJoCo the foot "
            "may then slide, and the walk goes on as long as the slip stays below the fall threshold."
        )
    if mj["status"] == "fall" and "slipped" in (mj["fall_reason"] or ""):
        lines.append(
            "On MuJoCo the stance foot slid: the soft contact's impact (finite duration, "
            "torques during it) asks for more friction than the rigid impulse."
        )
    return " ".join(lines)


# ----------------------------------------------------------------------------------------------
# The validation suite
# ----------------------------------------------------------------------------------------------
def _scenario(name: str, typ: str, steps: int, deviation: float, controller_options: dict | None = None) -> Scenario:
    data = {"name": name, "steps": int(steps), "controller": {**(controller_options or {}), "type": typ}}
    if deviation > 0:
        data["initial"] = {"deviation": float(deviation)}
    return scenario_from_dict(data, f"<validate {name}>")


def _rigid(scenario: Scenario, designs: Syntheses):
    return run_scenario(scenario, designs)


def validate(
    out_dir: str | Path,
    *,
    steps: int = 20,
    deviation: float = 0.05,
    controllers=CONTROLLERS,
    scenarios=SCENARIOS,
    contact: ContactSettings | None = None,
    stiffness=STIFFNESS_STUDY,
    stiffness_controller: str = "hinf_output_feedback",
    controller_options: dict | None = None,
    designs: Syntheses | None = None,
    gait: str = "rabbit",
    progress=None,
    soft_impacts=SOFT_IMPACTS,
    soft_variants=SOFT_VARIANTS,
) -> dict:
    """Run the validation suite (module docstring) and write its files into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Folder for ``validation.json``, ``validation.md``,
        ``validation_rigid_vs_mujoco.png`` and ``contact_stiffness.png``
        (created if needed; each file is written atomically).
    steps : int
        Steps of each controller run and of each stiffness-study run (>= 2).
    deviation : float
        Relative deviation of the "deviated" start, in (0, 0.3]. Default 0.05.
    controllers : sequence of str
        Controller types run from both starts.
    scenarios : sequence of str or Scenario
        Shipped scenario names (or Scenario objects) run on both engines, with
        their own steps.
    contact : ContactSettings, optional
        MuJoCo's contact model for the controller and scenario runs; default
        :class:`ContactSettings()` (the documented settings).
    stiffness : sequence of (timeconst, timestep)
        The stiffness study's contact settings (s); empty to skip it.
    stiffness_controller : str
        Controller of the stiffness study (from the orbit).
    controller_options : dict, optional
        Extra keys of the ``[controller]`` table of the controller and
        stiffness runs (e.g. ``{"variant": "paper"}``), validated by the
        scenario schema; the shipped scenarios keep their own.
    designs : Syntheses, optional
        Shared syntheses.
    gait : str
        Gait name or file.
    progress : callable, optional
        Called as ``progress(message)`` before each run.
    soft_impacts : sequence of (timeconst, dampratio)
        The soft-impact study's contacts (s, 1); empty to skip it.
    soft_variants : sequence of str
        Configurations of the soft-impact study.

    Returns
    -------
    dict
        The summary written to ``validation.json``: ``runs``, ``comparisons``,
        ``stiffness``, ``disagreements``, ``real_time_factor``, ``acceptance``,
        ``contact``, ``section_markdown`` (the text for report.md), ``files``.
    """
    _check_arguments(steps, deviation, controllers, stiffness, stiffness_controller)
    contact = contact if contact is not None else ContactSettings()
    stiff_settings = _stiffness_settings(contact, stiffness)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress if progress is not None else (lambda msg: None)
    designs = designs if designs is not None else Syntheses(load_gait(gait))
    wall0 = time.perf_counter()

    suite = _EngineRuns(designs, contact, say)
    for typ in controllers:
        for start, dev in (("orbit", 0.0), ("deviated", float(deviation))):
            suite.both({"start": start}, _scenario(f"validate_{typ}_{start}", typ, steps, dev, controller_options), typ)
    for sc in scenarios:
        scenario = sc if isinstance(sc, Scenario) else load_scenario(sc)
        suite.both({"scenario": scenario.name}, scenario, scenario.controller.type)
    stiff_rows = _stiffness_study(suite, stiff_settings, stiffness_controller, steps, controller_options)
    soft_settings = _soft_settings(contact, soft_impacts)
    soft_rows = _soft_impact_study(
        suite, soft_settings, controllers, soft_variants, steps, deviation, controller_options
    )

    runs, comparisons = suite.runs, suite.comparisons
    ctrl_cmp = [c for c in comparisons if "start" in c]
    summary = {
        "runs": runs,
        "comparisons": comparisons,
        "disagreements": suite.disagreements,
        "stiffness": stiff_rows,
        "stiffness_controller": stiffness_controller,
        "soft_impacts": soft_rows,
        "real_time_factor": _real_time_factors(runs),
        "acceptance": _acceptance(ctrl_cmp, stiff_rows, soft_rows, steps),
        "contact": contact.as_dict(),
        "controller_options": dict(controller_options or {}),
        "steps": int(steps),
        "deviation": float(deviation),
        "wall_time": time.perf_counter() - wall0,
    }
    files = {
        "json": str(out / "validation.json"),
        "markdown": str(out / "validation.md"),
        "figure": str(out / "validation_rigid_vs_mujoco.png"),
        "stiffness_figure": str(out / "contact_stiffness.png"),
    }
    summary["files"] = files
    comparison_figure(runs, ctrl_cmp, Path(files["figure"]))
    stiffness_figure(stiff_rows, stiffness_controller, Path(files["stiffness_figure"]))
    md_table, section = validation_markdown(summary, averaged_steps=_LAST, mujoco_version=_mujoco_version())
    summary["section_markdown"] = section
    atomic_write_text(files["markdown"], md_table + "\n" + section)
    atomic_write_json(files["json"], summary)
    return summary


def _check_arguments(steps, deviation, controllers, stiffness, stiffness_controller) -> None:
    """Raise a ValueError naming the first argument of :func:`validate` out of its range."""
    if int(steps) != steps or steps < 2:
        raise ValueError(f"steps must be an integer >= 2; got {steps!r}")
    if not (0.0 < float(deviation) <= 0.3):
        raise ValueError(f"deviation must be in (0, 0.3]; got {deviation!r}")
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ValueError(f"controllers must be among {list(CONTROLLERS)}; got {unknown}")
    if stiffness and stiffness_controller not in CONTROLLERS:
        raise ValueError(f"stiffness_controller must be one of {list(CONTROLLERS)}; got {stiffness_controller!r}")


def _stiffness_settings(contact: ContactSettings, stiffness) -> list[ContactSettings]:
    """The stiffness study's contacts: ``contact`` with each (timeconst, timestep) of ``stiffness``."""
    stiff_settings = []
    for i, item in enumerate(stiffness):
        try:
            tc, ts = (float(v) for v in item)
        except (TypeError, ValueError):
            raise ValueError(f"stiffness[{i}] must be a pair (timeconst, timestep) in s; got {item!r}") from None
        stiff_settings.append(replace(contact, timeconst=tc, timestep=ts))  # validated by ContactSettings
    return stiff_settings


def _soft_settings(contact: ContactSettings, soft_impacts) -> list[ContactSettings]:
    """The soft-impact study's contacts: ``contact`` with each (timeconst, dampratio) of ``soft_impacts``."""
    soft_settings = []
    for i, item in enumerate(soft_impacts):
        try:
            tc, dr = (float(v) for v in item)
        except (TypeError, ValueError):
            raise ValueError(f"soft_impacts[{i}] must be a pair (timeconst s, dampratio); got {item!r}") from None
        soft_settings.append(replace(contact, timeconst=tc, dampratio=dr))
    return soft_settings


class _EngineRuns:
    """Scenarios run on both engines: their records, comparisons, disagreements and results."""

    def __init__(self, designs: Syntheses, contact: ContactSettings, say):
        self.designs = designs
        self.contact = contact
        self.say = say
        self.runs, self.comparisons, self.disagreements = [], [], []
        self.results = {}  # (controller, label items) -> (rigid result, MuJoCo result)

    def both(self, label: dict, scenario: Scenario, typ: str) -> None:
        """Run ``scenario`` on the rigid simulator, then on MuJoCo, and record both."""
        designs, g = self.designs, self.designs.gait
        self.say(f"rigid {scenario.name}")
        r = _rigid(scenario, designs)
        self.say(f"mujoco {scenario.name}")
        m = run_scenario_mujoco(scenario, designs, self.contact)
        rr = run_record(r.result, g, engine="rigid", controller=typ, **label)
        mr = run_record(m.result, g, engine="mujoco", controller=typ, **label)
        self.runs.extend([rr, mr])
        self.comparisons.append(_compare(rr, mr))
        self.results[(typ, tuple(label.items()))] = (r.result, m.result)
        if not self.comparisons[-1]["outcome_agrees"]:
            self.disagreements.append(
                {
                    **label,
                    "controller": typ,
                    "rigid": rr["status"],
                    "mujoco": mr["status"],
                    "why": _explain(rr, mr, r.result, m.result),
                }
            )


def _stiffness_study(
    suite: _EngineRuns, stiff_settings: list, stiffness_controller: str, steps: int, controller_options: dict | None
) -> list[dict]:
    """One controller from the orbit on MuJoCo at each contact of the study, against its rigid run."""
    stiff_rows = []
    if not stiff_settings:
        return stiff_rows
    designs, g, say = suite.designs, suite.designs.gait, suite.say
    sc = _scenario(f"validate_{stiffness_controller}_orbit", stiffness_controller, steps, 0.0, controller_options)
    key = (stiffness_controller, (("start", "orbit"),))
    ref = suite.results[key][0] if key in suite.results else _rigid(sc, designs).result
    rref = run_record(ref, g, engine="rigid", controller=stiffness_controller, start="orbit")
    for cs in stiff_settings:
        say(f"stiffness timeconst={cs.timeconst:g} s timestep={cs.timestep:g} s")
        m = run_scenario_mujoco(sc, designs, cs).result
        mr = run_record(m, g, engine="mujoco", controller=stiffness_controller, start="orbit")
        stiff_rows.append(_stiffness_row(cs, mr, rref))
    return stiff_rows


def _stiffness_row(cs: ContactSettings, mr: dict, rref: dict) -> dict:
    """A row of the stiffness study: the MuJoCo run ``mr`` at contact ``cs`` against the rigid run ``rref``."""
    d_p = _pct(mr["period"], rref["period"])
    d_l = _pct(mr["step_length"], rref["step_length"])
    return {
        "timeconst": cs.timeconst,
        "dampratio": cs.dampratio,
        "timestep": cs.timestep,
        "status": mr["status"],
        "steps": mr["steps"],
        "period": mr["period"],
        "step_length": mr["step_length"],
        "period_diff_pct": _f(d_p),
        "step_length_diff_pct": _f(d_l),
        "poincare_last_diff": _f(mr["poincare_last"] - rref["poincare_last"])
        if mr["poincare_last"] is not None and rref["poincare_last"] is not None
        else None,
        "stance_slip_mm": mr["stance_slip_mm"],
        "max_penetration_mm": mr["max_penetration_mm"],
        "peak_normal_force": mr["peak_normal_force"],
        "airborne_ms": mr["airborne_ms"],
        "peak_torque": mr["peak_torque"],
        "real_time_factor": mr["real_time_factor"],
        "fall_reason": mr["fall_reason"],
    }


def _soft_impact_study(
    suite: _EngineRuns,
    soft_settings: list,
    controllers,
    soft_variants,
    steps: int,
    deviation: float,
    controller_options: dict | None,
) -> list[dict]:
    """Every controller, configuration and start on MuJoCo at each soft-impact contact, against its rigid run."""
    soft_rows = []
    if not soft_settings:
        return soft_rows
    designs, g, say = suite.designs, suite.designs.gait, suite.say
    for typ in controllers:
        for variant in soft_variants:
            for start, dev in (("orbit", 0.0), ("deviated", float(deviation))):
                sc = _scenario(
                    f"soft_{typ}_{variant}_{start}",
                    typ,
                    steps,
                    dev,
                    {**(controller_options or {}), "variant": variant},
                )
                key = (typ, (("start", start),))
                if variant == (controller_options or {}).get("variant", "robust") and key in suite.results:
                    ref = suite.results[key][0]
                else:
                    say(f"rigid {sc.name}")
                    ref = _rigid(sc, designs).result
                rref = run_record(ref, g, engine="rigid", controller=typ, start=start)
                for cs in soft_settings:
                    say(f"soft impact {sc.name} timeconst={cs.timeconst:g} s dampratio={cs.dampratio:g}")
                    m = run_scenario_mujoco(sc, designs, cs).result
                    mr = run_record(m, g, engine="mujoco", controller=typ, start=start)
                    soft_rows.append(_soft_row(typ, variant, start, cs, mr, rref))
    return soft_rows


def _soft_row(typ: str, variant: str, start: str, cs: ContactSettings, mr: dict, rref: dict) -> dict:
    """A row of the soft-impact study: the MuJoCo run ``mr`` at contact ``cs`` against the rigid run ``rref``."""
    return {
        "controller": typ,
        "variant": variant,
        "start": start,
        "timeconst": cs.timeconst,
        "dampratio": cs.dampratio,
        "status": mr["status"],
        "steps": mr["steps"],
        "fall_reason": mr["fall_reason"],
        "rigid_status": rref["status"],
        "rigid_steps": rref["steps"],
        "period_diff_pct": _f(_pct(mr["period"], rref["period"])),
        "stance_slip_mm": mr["stance_slip_mm"],
        "airborne_ms": mr["airborne_ms"],
        "peak_torque": mr["peak_torque"],
        "rigid_peak_torque": rref["peak_torque"],
    }


def _real_time_factors(runs: list[dict]) -> dict:
    """Median real-time factor of the controller runs per engine, and their ratio."""
    ctrl_runs = [r for r in runs if "start" in r]
    rtf = {}
    for eng in ("rigid", "mujoco"):
        vals = [r["real_time_factor"] for r in ctrl_runs if r["engine"] == eng and r["real_time_factor"]]
        rtf[eng] = float(np.median(vals)) if vals else None
    rtf["ratio_rigid_over_mujoco"] = rtf["rigid"] / rtf["mujoco"] if rtf["rigid"] and rtf["mujoco"] else None
    return rtf


def _acceptance(ctrl_cmp: list[dict], stiff_rows: list[dict], soft_rows: list[dict], steps: int) -> dict:
    """The acceptance figures: who walks on MuJoCo, the largest differences, whether the gap closes."""
    walked = [c for c in ctrl_cmp if c["mujoco_status"] == "completed" and c["mujoco_steps"] == steps]
    worst_p = max((abs(c["period_diff_pct"]) for c in ctrl_cmp if c["period_diff_pct"] is not None), default=None)
    worst_l = max(
        (abs(c["step_length_diff_pct"]) for c in ctrl_cmp if c["step_length_diff_pct"] is not None), default=None
    )
    closes = None
    if len(stiff_rows) >= 2:
        gaps = [max(abs(r["period_diff_pct"] or np.inf), abs(r["step_length_diff_pct"] or np.inf)) for r in stiff_rows]
        closes = bool(gaps[-1] < gaps[0])
    acceptance = {
        "all_walk": len(walked) == len(ctrl_cmp),
        "walked": f"{len(walked)} of {len(ctrl_cmp)} controller runs walk {steps} of {steps} steps on MuJoCo",
        "max_period_diff_pct": worst_p,
        "max_step_length_diff_pct": worst_l,
        "within_1pct": bool(worst_p is not None and worst_l is not None and worst_p <= 1.0 and worst_l <= 1.0),
        "gap_closes_with_stiffer_contact": closes,
    }
    if soft_rows:
        ok = [r for r in soft_rows if r["status"] == "completed" and r["steps"] == steps]
        acceptance["soft_impacts_all_walk"] = len(ok) == len(soft_rows)
        acceptance["soft_impacts_walked"] = (
            f"{len(ok)} of {len(soft_rows)} soft-impact runs walk {steps} of {steps} steps"
        )
    return acceptance


def _mujoco_version() -> str:
    import mujoco

    return mujoco.__version__
