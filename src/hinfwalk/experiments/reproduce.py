"""``hinfwalk reproduce``: the synthesis, every scenario of section 5.4, figures, animations, summary and report.

Everything is written under one folder (``out/paper`` by default):

* ``runs/<scenario>.npz|json|metrics.json``: each run, written atomically; a
  second invocation reuses every run whose scenario settings are unchanged
  (resume), ``force=True`` recomputes;
* ``fig03_riccati_eigenvalues.png`` ... ``fig19_cumulative_tracking_error.png``;
* ``undisturbed.gif``, ``persistent_hinf.gif``;
* ``summary.json`` (machine-readable) and ``report.md`` (the paper's claims
  beside what hinfwalk measured, figures inline).

Scenarios run in a process pool (stdlib, ``workers`` processes); the
syntheses are computed once in the parent and shipped to the workers.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from .._io import atomic_write_json, atomic_write_text
from ..control.hzd import HZDController
from ..control.output_feedback import HinfOutputFeedback, PDLuenberger, pd_luenberger_gains
from ..control.state_feedback import HinfStateFeedback, gamma_min_state_feedback
from ..sim import SimOptions, Simulator, SlopeSequence
from ..sim.poincare import poincare_jacobian
from .runner import DesignCache, ScenarioRun, load_gait, run_scenario
from .schema import ControllerSpec, Scenario, list_scenarios

__all__ = ["reproduce", "max_slope"]

SUMMARY_NAMES = (
    "undisturbed",
    "imu_1pct",
    "imu_10pct",
    "slope_5",
    "slope_m2_10",
    "slope_alternating_5",
    "friction",
    "sample_1ms",
    "sample_10ms",
    "persistent_hinf",
    "persistent_pd",
)


def _worker(args):
    scenario_dict, designs, folder = args
    sc = Scenario.model_validate(scenario_dict)
    run = run_scenario(sc, designs)
    run.controller = None
    run.save(folder)
    return sc.name, run.metrics


def max_slope(controller, gait, *, direction: float, steps: int = 8, tol_deg: float = 0.25, hi_deg: float = 30.0, options=None) -> dict:
    """Largest single-step virtual slope (degrees; on the first step, flat after) that ``controller`` survives.

    Bisection between 0 (survived) and ``hi_deg`` (expanded or capped); a run
    survives if it completes ``steps`` steps.
    """
    m = gait.model
    q0, dq0 = gait.initial_state()
    opts = options or SimOptions(max_step_time=3.0, section=None)
    cache: dict[float, bool] = {}

    def survives(a: float) -> bool:
        if a not in cache:
            sim = Simulator(m, controller, terrain=SlopeSequence([direction * a]), options=opts)
            cache[a] = sim.run(q0, dq0, steps=steps, t_max=3.0 * steps).completed
        return cache[a]

    lo, hi = 0.0, hi_deg
    if not survives(0.0):
        return {"max_deg": None, "evaluations": len(cache), "note": "falls on flat ground"}
    if survives(hi):
        return {"max_deg": hi, "evaluations": len(cache), "note": f"survives the cap {hi_deg} deg"}
    while hi - lo > tol_deg:
        mid = 0.5 * (lo + hi)
        if survives(mid):
            lo = mid
        else:
            hi = mid
    return {"max_deg": lo, "first_failure_deg": hi, "evaluations": len(cache), "tolerance_deg": tol_deg}


def reproduce(out: str | Path = "out/paper", *, force: bool = False, workers: int | None = None, animations: bool = True, progress=None) -> dict:
    """Run the whole reproduction (see the module docstring); returns the summary dictionary.

    Parameters
    ----------
    out : path
        Output folder.
    force : bool
        Recompute runs even if saved results with the same settings exist.
    workers : int, optional
        Processes for the scenarios (default: the CPU count, at most 2 per 2 cores).
    animations : bool
        Write the GIFs.
    progress : callable, optional
        ``progress(stage: str, done: int, total: int)``; the CLI shows it with Rich.
    """
    t0 = time.perf_counter()
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    report = progress or (lambda stage, done, total: None)
    timings = {}

    # ---- synthesis ------------------------------------------------------------------------------
    report("synthesis", 0, 5)
    gait = load_gait("rabbit")
    designs = DesignCache(gait)
    spec = ControllerSpec()
    t = time.perf_counter()
    sf = designs.sf(spec)
    report("synthesis", 1, 5)
    gm_exact, lin_exact = gamma_min_state_feedback(gait.model, gait, rho=spec.rho, eps=spec.eps, form="exact")
    report("synthesis", 2, 5)
    gm_printed, _ = gamma_min_state_feedback(gait.model, gait, rho=spec.rho, eps=spec.eps, form="printed")
    report("synthesis", 3, 5)
    of = designs.of(spec)
    imu_spec = ControllerSpec(sigma_y=(0.15, 1e-3, 1e-3, 1e-3, 1e-3))
    designs.of(imu_spec)
    report("synthesis", 4, 5)
    pd_gains = pd_luenberger_gains(of)
    timings["synthesis"] = time.perf_counter() - t

    # ---- scenarios --------------------------------------------------------------------------------
    scenarios = list_scenarios()
    runs: dict[str, ScenarioRun] = {}
    todo = []
    for sc in scenarios:
        saved = None if force else ScenarioRun.load(runs_dir, sc)
        if saved is not None:
            runs[sc.name] = saved
        else:
            todo.append(sc)
    t = time.perf_counter()
    n_workers = workers if workers is not None else max(1, min(2, os.cpu_count() or 1))
    done = len(runs)
    report("scenarios", done, len(scenarios))
    if todo:
        if n_workers > 1:
            with ProcessPoolExecutor(max_workers=n_workers) as pool:
                futs = [pool.submit(_worker, (sc.model_dump(), designs, runs_dir)) for sc in todo]
                for f in as_completed(futs):
                    f.result()
                    done += 1
                    report("scenarios", done, len(scenarios))
        else:
            for sc in todo:
                _worker((sc.model_dump(), designs, runs_dir))
                done += 1
                report("scenarios", done, len(scenarios))
        for sc in todo:
            runs[sc.name] = ScenarioRun.load(runs_dir, sc)
    timings["scenarios"] = time.perf_counter() - t

    # ---- certificates and robustness -----------------------------------------------------------
    t = time.perf_counter()
    report("certificates", 0, 2)
    hinf_of = HinfOutputFeedback(gait.model, gait, of)
    q_s, dq_s = gait.state_on_section()
    z_star = np.concatenate([q_s, dq_s, [float(gait.orbit().time_at(np.pi / 2))]])
    cert_of = poincare_jacobian(Simulator(gait.model, hinf_of, mode="continuous", options=SimOptions(max_substep=2.5e-4)), gait, z_star=z_star)
    report("certificates", 1, 2)
    cert_sf = poincare_jacobian(Simulator(gait.model, HinfStateFeedback(gait.model, gait, sf), mode="continuous"), gait)
    cert_hzd = poincare_jacobian(Simulator(gait.model, HZDController(gait.model, gait), mode="continuous"), gait)
    report("certificates", 2, 2)
    timings["certificates"] = time.perf_counter() - t

    t = time.perf_counter()
    slope_ctrls = {
        "hinf_output_feedback": hinf_of,
        "hzd": HZDController(gait.model, gait),
        "pd_luenberger": PDLuenberger(gait.model, gait, of, gains=pd_gains),
    }
    max_slopes = {}
    k = 0
    for name, ctrl in slope_ctrls.items():
        max_slopes[name] = {}
        for label, sign in (("up", 1.0), ("down", -1.0)):
            report("max slope", k, 2 * len(slope_ctrls))
            max_slopes[name][label] = max_slope(ctrl, gait, direction=sign)
            k += 1
    report("max slope", k, 2 * len(slope_ctrls))
    timings["max_slope"] = time.perf_counter() - t

    # ---- figures and animations ----------------------------------------------------------------------
    t = time.perf_counter()
    report("figures", 0, 1)
    figure_files = _figures(out, gait, sf, runs)
    timings["figures"] = time.perf_counter() - t
    gifs = {}
    if animations:
        from .animate import animate

        t = time.perf_counter()
        for name in ("undisturbed", "persistent_hinf"):
            if name in runs:
                gifs[name] = str(animate(runs[name].result, gait.model, out / f"{name}.gif", title=runs[name].scenario.title).name)
        timings["animations"] = time.perf_counter() - t
    report("figures", 1, 1)

    # ---- summary and report -------------------------------------------------------------------
    records = {}
    for name in SUMMARY_NAMES:
        if name in runs:
            rec = dict(runs[name].metrics)
            rec["spectral_radius"] = cert_of.spectral_radius if name == "undisturbed" else None
            records[name] = rec
    for name, r in runs.items():
        if name not in records:
            records[name] = dict(r.metrics)
    records["max_slope"] = max_slopes
    summary = {
        "gait": {
            "period": gait.period,
            "step_length": gait.step_length,
            "speed": gait.speed,
            "cost": gait.cost,
            "delta2_psi": gait.meta.get("delta2_psi"),
            "margins": gait.meta.get("margins"),
        },
        "gamma_min": gm_exact.gamma_min,
        "gamma_min_printed": gm_printed.gamma_min,
        "gamma_min_with_C3": max(gm_exact.gamma_min, math.sqrt(2.0)),
        "gamma": spec.gamma,
        "eps": spec.eps,
        "rho": list(spec.rho),
        "rho3": spec.rho3,
        "sigma_y": spec.sigma_y,
        "riccati": {
            "state_feedback": {
                **_riccati_summary(sf.riccati),
                "distinct_eigenvalues_mid_period": _distinct_count(np.linalg.eigvalsh(sf.riccati.P_at(0.5 * sf.riccati.period))),
            },
            "output_feedback_P": _riccati_summary(of.P),
            "output_feedback_Z": _riccati_summary(of.Z),
        },
        "conditions": of.conditions,
        "pd_gains": {k: np.asarray(v).tolist() for k, v in pd_gains.items()},
        "certificates": {
            "hinf_output_feedback": cert_of.summary(),
            "hinf_state_feedback": cert_sf.summary(),
            "hzd": cert_hzd.summary(),
        },
        "scenarios": records,
        "figures": figure_files,
        "animations": gifs,
        "timings": timings,
    }
    summary["total_time"] = time.perf_counter() - t0
    atomic_write_json(out / "summary.json", summary)
    from .report import write_report

    atomic_write_text(out / "report.md", write_report(summary, runs))
    return summary


def _distinct_count(eigs, rtol: float = 0.02) -> int:
    from .report import _distinct

    return _distinct(eigs, rtol)


def _riccati_summary(sol) -> dict:
    return {
        "min_eigenvalue": float(sol.eigenvalues.min()),
        "max_eigenvalue": float(sol.eigenvalues.max()),
        "spectral_radius": float(sol.spectral_radius),
        "jump_margin": float(sol.jump_margin),
        "residual": float(sol.residual),
        "periodicity_residual": float(sol.periodicity_residual),
        "iterations": int(sol.iterations),
    }


def _figures(out: Path, gait, sf, runs: dict) -> dict:
    from . import figures as F

    files = {}

    def save(key, fn, *a, **kw):
        path = out / f"{key}.png"
        try:
            fig = fn(*a, path=path, **kw)
            files[key] = path.name
            del fig
        except Exception as exc:  # a figure must not sink the reproduction; the report says so
            files[key] = f"FAILED: {type(exc).__name__}: {exc}"

    def res(name):
        return runs[name].result if name in runs else None

    save("fig03_riccati_eigenvalues", F.riccati_eigenvalues, sf.riccati, steps=2, title="Fig. 3: eigenvalues of P(t) over two steps")
    if res("undisturbed") is not None:
        save("fig04_phase_plane_undisturbed", F.phase_plane, [("H-inf output feedback", res("undisturbed"))], gait, title="Fig. 4: undisturbed, 5 % off the orbit, 18 steps")
        save("fig05_poincare_undisturbed", F.poincare_map, [("H-inf output feedback", res("undisturbed"))], gait, title="Fig. 5: Poincaré map at theta = pi/2, undisturbed")
        save("fig06_joints_undisturbed", F.joint_positions, res("undisturbed"), gait, steps=4, title="Fig. 6: joint positions, first four steps")
    if res("imu_1pct") is not None:
        save("fig08_phase_plane_imu_1pct", F.phase_plane, [("IMU 1 %", res("imu_1pct"))], gait, title="Fig. 8: q1 from an IMU, 1 % noise, 8 steps")
        r = res("imu_10pct")
        if r is not None:
            save("fig09_q1_estimate_imu_10pct", F.q1_estimate, r, r.measurement[:, 0], step=1, title="Fig. 9: q1 measured (IMU, 10 %), estimated and true, one step")
            save("fig10_poincare_imu", F.poincare_map, [("IMU 1 %", res("imu_1pct")), ("IMU 10 %", r)], gait, title="Fig. 10: Poincaré map with IMU noise")
    slope_runs = [(lbl, res(n)) for lbl, n in (("5 deg once", "slope_5"), ("-2 then 10 deg", "slope_m2_10"), ("alternating -5/5 deg", "slope_alternating_5")) if res(n) is not None]
    if slope_runs:
        save("fig12_poincare_slopes", F.poincare_map, slope_runs, gait, title="Fig. 12: Poincaré maps on virtual slopes, 12 steps")
    if res("friction") is not None:
        save("fig13_phase_plane_friction", F.phase_plane, [("Coulomb friction", res("friction"))], gait, title="Fig. 13: Coulomb friction on the actuated joints")
    if res("sample_1ms") is not None:
        save("fig14_phase_plane_1ms", F.phase_plane, [("1 ms", res("sample_1ms"))], gait, title="Fig. 14: controller sample time 1 ms")
    if res("sample_10ms") is not None:
        save("fig15_phase_plane_10ms", F.phase_plane, [("10 ms", res("sample_10ms"))], gait, title="Fig. 15: controller sample time 10 ms")
    if res("persistent_hinf") is not None:
        save("fig16_phase_plane_persistent", F.phase_plane, [("H-inf, persistent disturbances", res("persistent_hinf"))], gait, title="Fig. 16: persistent disturbances")
        save("fig17_estimation_error_persistent", F.estimation_error, res("persistent_hinf"), which="velocity", title="Fig. 17: velocity estimation errors, persistent disturbances")
    pair = [(lbl, res(n)) for lbl, n in (("H-inf", "persistent_hinf"), ("PD + Luenberger", "persistent_pd")) if res(n) is not None]
    if pair:
        save("fig18_poincare_hinf_vs_pd", F.poincare_map, pair, gait, title="Fig. 18: Poincaré maps, H-inf vs PD, persistent disturbances")
        save("fig19_cumulative_tracking_error", F.cumulative_tracking_error, pair, gait, title="Fig. 19: cumulative tracking error, H-inf vs PD")
    extra = [(lbl, res(n)) for lbl, n in (("H-inf", "persistent_hinf_partial"), ("PD + Luenberger", "persistent_pd_partial")) if res(n) is not None]
    if len(extra) == 2:
        save("fig18b_poincare_hinf_vs_pd_partial", F.poincare_map, extra, gait, title="Fig. 18 variant (5 N at the hip, 5 % velocity-estimate error): H-inf vs PD")
        save("fig19b_cumulative_tracking_error_partial", F.cumulative_tracking_error, extra, gait, title="Fig. 19 variant (5 N at the hip, 5 % velocity-estimate error): H-inf vs PD")
    return files

