"""``hinfwalk reproduce``: the syntheses, every scenario of section 5.4 in both configurations and both contact models,
robustness measurements, figures, summary and report.

Everything is written under one folder (``out/paper`` by default):

* ``runs/<scenario>[-paper][-pinned].npz|json|metrics.json``: each run,
  written atomically. Every shipped scenario runs four times: in the robust
  default configuration (``variant = "robust"``, the scenario's own name)
  and in the paper's exact configuration (``-paper``), each with the
  realistic unilateral contact and with the pinned stance foot of most
  simulation papers (``-pinned``); plus the speed-recovery runs;
* ``cache/<kind>/<key>.json``: certificates, largest slopes and sine
  amplitudes, gamma searches, keyed by a digest of their settings and of the
  code (:class:`~hinfwalk.experiments.tasks.ResultCache`,
  :func:`~hinfwalk.experiments.tasks.code_digest`);
  ``cache/synthesis/``: the synthesis summary, keyed by a digest of the gait,
  the designs' settings, the library versions and the source of the stages
  that compute them (the designs themselves are in the one synthesis cache,
  :class:`~hinfwalk.control.synthesis.Syntheses`, and its persistent store);
  ``cache/figures/<key>.json``: the
  digest of each figure's inputs (the runs' files, the designs, the plotting
  code), so that an unchanged figure is not drawn again;
* a second invocation reuses every run, measurement, synthesis and figure
  whose inputs are unchanged (resume; a task's inputs include the sources
  and library versions that compute it, so a resume after a change of code
  recomputes): a complete resumed reproduction only
  reads the runs and writes summary.json and report.md; ``force=True``
  recomputes every run, measurement and figure (designs come from the
  design store, bit for bit the synthesized ones; ``HINFWALK_DESIGN_CACHE=0``
  synthesizes them again);
* ``fig03_riccati_eigenvalues.png`` ... ``fig19_cumulative_tracking_error.png``,
  ``fig_speed_recovery.png``, ``fig_gains_near_impact.png``;
* ``undisturbed.gif``, ``persistent_hinf.gif``;
* ``../validation/``: the MuJoCo validation (``validation.json``, ``validation.md``, figures);
* ``summary.json`` (machine-readable) and ``report.md`` (the paper's claims
  beside what hinfwalk measured, for both configurations, figures inline).

Runs and measurements are tasks of the task runner (:mod:`hinfwalk.experiments.tasks`):
by default the stdlib process pool (``workers`` processes; ``workers=1`` runs
them in this process), or Dask with ``scheduler=`` (an address, or ``"local"``
for an embedded cluster); they start in the order of the plan. On the pool the
syntheses are computed once in the parent and handed to each worker once (as
it is forked); a Dask worker takes them from its own design store. A worker
exits when the parent dies, even by SIGKILL, and ignores SIGINT: on Ctrl-C the
parent stops the workers and re-raises ``KeyboardInterrupt`` (whatever
finished is saved; rerun to resume). On a cluster of several machines ``out``
must be a folder every worker sees at the same path (the runs are written by
the workers).

Progress
--------
``progress`` receives ``(stage, done, total)`` and, if it accepts a fourth
positional argument, a :class:`ProgressEvent` with the details (see there):
one ``"start"`` event per stage (``done`` counts the units reused from a
previous invocation), one ``"item"`` event per unit computed (a design, a
scenario run or measurement, a figure), one ``"end"`` event per stage, with
``done == total``, when the stage is over. The stages, in order:
:data:`STAGES`; each is reported even when everything in it is reused
(``start`` with ``done == total`` then ``end``, both ``cached``).
:meth:`ProgressEvent.line` formats an event as one plain-text line.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import os
import sys
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write_json, atomic_write_text, reraise_interrupt, to_jsonable
from ..control.config import DEFAULT_SIGMA_Y, ControllerConfig, controller_config, retype_table
from ..control.output_feedback import gamma_min_output_feedback, pd_luenberger_gains
from ..control.registry import build_controller
from ..control.state_feedback import gamma_min_state_feedback
from ..control.synthesis import Syntheses
from ..sim import SimOptions, Simulator
from ..sim.poincare import poincare_jacobian
from .diagnosis import DIAGNOSIS_CASES, diagnosis_scenarios, estimation_table
from .robustness import (
    contact_torque_activity,
    gain_profile,
    max_measurement_sine,
    max_slope,
    recovery_steps,
    speed_per_step,
    speed_recovery_scenarios,
)
from .runner import ScenarioRun, load_gait, run_scenario, scenario_gait
from .schema import Scenario, list_scenarios, scenario_from_dict
from .tasks import (
    Executor,
    ExecutorError,
    InlineExecutor,
    LocalPool,
    ResultCache,
    check_workers,
    code_digest,
    open_executor,
)

__all__ = ["reproduce", "max_slope", "variant_scenario", "ProgressEvent", "STAGES", "SUMMARY_NAMES", "CONTROLLER_TYPES"]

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

CONTROLLER_TYPES = ("hinf_output_feedback", "hinf_state_feedback", "pd_luenberger", "hzd")
#: The controllers compared on slopes and sine amplitudes (and their keys in summary.json).
COMPARED = ("hinf_output_feedback", "hzd", "pd_luenberger")
VARIANTS_RUN = ("robust", "paper")
CONTACTS_RUN = ("unilateral", "pinned")
#: The gait of the syntheses, the certificates and the figures (scenarios of other robots get their own designs).
GAIT = "rabbit"
#: The stages reported to ``progress``, in order.
STAGES = ("synthesis", "runs and measurements", "figures")


@dataclass(frozen=True)
class ProgressEvent:
    """What :func:`reproduce` reports to its ``progress`` callback.

    Attributes
    ----------
    stage : str
        One of :data:`STAGES`.
    done, total : int
        Units of the stage finished (computed or reused) and in all.
    event : {"start", "item", "end"}
        ``"start"``: the stage begins (``done`` = units reused from a previous
        invocation, ``detail`` says how many); ``"item"``: one unit was computed;
        ``"end"``: the stage is over (``done == total``, ``elapsed`` is its duration).
    item : str or None
        The unit of an ``"item"`` event: a design (``"paper"``, ``"robust"``,
        ``"paper, IMU sigma_y"``, ...), a task key (a scenario run's name such as
        ``"undisturbed-paper-pinned"``, ``"slope/robust/hzd/down"``,
        ``"cert/paper/hzd"``, ...), a figure or animation file's stem.
    kind : str or None
        ``"design"``, a task kind (``"scenario"``, ``"max_slope"``, ``"sine"``,
        ``"certificate"``, ``"validation"``, ``"gamma_min_of"``, ``"gamma_min_sf"``),
        ``"figure"`` or ``"animation"``.
    cached : bool
        The stage (``"start"``/``"end"``) was entirely reused.
    elapsed : float
        Seconds since the stage started.
    detail : str
        One line on the unit (a run: ``"completed 18 steps"`` or ``"FELL after 3
        steps: <reason>"``; a slope search: the largest slope; a figure: its
        file), or on the stage.
    """

    stage: str
    done: int
    total: int
    event: str
    item: str | None = None
    kind: str | None = None
    cached: bool = False
    elapsed: float = 0.0
    detail: str = ""

    def line(self) -> str:
        """One plain-text line (for a log or a terminal that is not a TTY)."""
        head = f"[{self.stage} {self.done}/{self.total}, {self.elapsed:.0f} s]"
        if self.event == "item":
            return f"{head} {self.item}" + (f": {self.detail}" if self.detail else "")
        word = "started" if self.event == "start" else "done"
        return f"{head} {word}" + (f" ({self.detail})" if self.detail else "")


def _takes_event(callback) -> bool:
    """Whether ``callback`` accepts a fourth positional argument (the :class:`ProgressEvent`)."""
    try:
        params = list(inspect.signature(callback).parameters.values())
    except (TypeError, ValueError):
        return False
    if any(p.kind is p.VAR_POSITIONAL for p in params):
        return True
    return sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params) >= 4


class _Progress:
    """Turns the stages of :func:`reproduce` into calls of the user's callback (see the module docstring)."""

    def __init__(self, callback):
        self.callback = callback
        self.with_event = callback is not None and _takes_event(callback)
        self.t0: dict[str, float] = {}

    def _emit(self, stage, done, total, event, **kw):
        if self.callback is None:
            return
        if self.with_event:
            ev = ProgressEvent(
                stage,
                int(done),
                int(total),
                event,
                elapsed=time.perf_counter() - self.t0.get(stage, time.perf_counter()),
                **kw,
            )
            self.callback(stage, int(done), int(total), ev)
        else:
            self.callback(stage, int(done), int(total))

    def start(self, stage: str, total: int, done: int = 0, detail: str = "") -> None:
        self.t0[stage] = time.perf_counter()
        self._emit(stage, done, total, "start", detail=detail, cached=total > 0 and done == total)

    def item(self, stage: str, done: int, total: int, item: str, kind: str | None = None, detail: str = "") -> None:
        self._emit(stage, done, total, "item", item=item, kind=kind, detail=detail)

    def end(self, stage: str, total: int, detail: str = "", cached: bool = False) -> None:
        self._emit(stage, total, total, "end", detail=detail, cached=cached)


def variant_scenario(sc: Scenario, variant: str = "robust", contact: str = "unilateral") -> Scenario:
    """A copy of ``sc`` in another configuration and contact model, named ``<name>[-paper][-pinned]``.

    The paper copy takes every field a variant governs from the paper's
    (:meth:`~hinfwalk.control.config.ControllerConfig.with_variant`: a scenario's own
    ``sigma_c = 100`` for the robust design is dropped); the others (``sigma_y``,
    ``observer_substeps``, ``eps``, ...) are kept.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    variant : {"robust", "paper"}
        The configuration of the copy.
    contact : {"unilateral", "pinned"}
        The contact model of the copy.

    Returns
    -------
    Scenario
    """
    d = sc.model_dump()
    d["name"] = (
        sc.name + ("" if variant == "robust" else f"-{variant}") + ("" if contact == "unilateral" else f"-{contact}")
    )
    if variant != sc.controller.variant:
        d["controller"] = sc.controller.with_variant(variant, sc.robot_description()).model_dump()
    d["contact"] = contact
    return scenario_from_dict(d, d["name"])


# -- the workers ---------------------------------------------------------------------------------------
_WORKER_DESIGNS: Syntheses | None = None
_OTHER_DESIGNS: dict[str, Syntheses] = {}  # designs of the scenarios of other robots, per gait (one set per process)


def _init_worker(designs: Syntheses | None) -> None:
    """A pool worker's initializer: keep the parent's designs (inherited as the worker is forked)."""
    global _WORKER_DESIGNS
    _WORKER_DESIGNS = designs


def _worker_designs() -> Syntheses:
    """The designs of a worker: the parent's (process pool), else this process's own from the design store (Dask)."""
    global _WORKER_DESIGNS
    if _WORKER_DESIGNS is None:
        _WORKER_DESIGNS = Syntheses(load_gait(GAIT))
    return _WORKER_DESIGNS


def _designs_for(sc: Scenario, designs: Syntheses) -> Syntheses:
    """``designs`` for a scenario of the reproduction's gait; a (per-process) design cache of the scenario's own gait
    otherwise.
    """
    if sc.gait == GAIT:
        return designs
    if sc.gait not in _OTHER_DESIGNS:
        _OTHER_DESIGNS[sc.gait] = Syntheses(scenario_gait(sc))
    return _OTHER_DESIGNS[sc.gait]


def _config(designs: Syntheses, ctype: str, variant: str, **overrides) -> ControllerConfig:
    return controller_config(ctype, designs.gait, variant, **overrides)


def _controller(designs: Syntheses, ctype: str, variant: str, **overrides):
    return build_controller(designs.gait, _config(designs, ctype, variant, **overrides), designs)


def _task(kind: str, payload: dict, folder: str, designs: Syntheses | None = None):
    """One unit of work; returns a JSON-able result (scenario runs are also saved under ``folder``)."""
    designs = designs if designs is not None else _worker_designs()
    gait = designs.gait
    if kind == "scenario":
        sc = Scenario.model_validate(payload)
        run = run_scenario(sc, _designs_for(sc, designs))
        run.controller = None
        run.save(folder)
        return run.metrics
    if kind == "max_slope":
        ctrl = _controller(designs, payload["controller"], payload["variant"])
        return max_slope(
            ctrl, gait, direction=payload["direction"], tol_deg=payload["tol_deg"], scan_deg=payload["scan_deg"]
        )
    if kind == "sine":
        return max_measurement_sine(
            Scenario.model_validate(payload["scenario"]),
            designs,
            high=payload["high"],
            resolution=payload["resolution"],
            scan_step=payload["scan"],
        )
    if kind == "certificate":
        # without the contact-aware torque and the torque limit: both are inactive in a neighbourhood of
        # the orbit (nominal F_y >= 153 N > F_min, |F_x/F_y| <= 0.40 < mu_c, |tau| <= 36 N m), so the
        # Jacobian is the same, and the continuous closed loop compiles 30x faster without the QP
        ctrl = _controller(designs, payload["controller"], payload["variant"], contact_aware=False, torque_limit=False)
        z_star = _nominal_controller_state(ctrl, gait)
        opts = (
            SimOptions(max_substep=2.5e-4)
            if payload["controller"] in ("hinf_output_feedback", "pd_luenberger")
            else SimOptions()
        )
        cert = poincare_jacobian(Simulator(gait.model, ctrl, mode="continuous", options=opts), gait, z_star=z_star)
        return cert.summary()
    if kind == "validation":
        from .validate import validate

        v = validate(Path(folder).parent / "validation", steps=payload["steps"], designs=designs)
        return {
            "acceptance": v["acceptance"],
            "disagreements": v["disagreements"],
            "real_time_factor": v["real_time_factor"],
            "section_markdown": v["section_markdown"],
            "files": {k: str(Path(f).name) for k, f in v["files"].items()},
            "wall_time": v["wall_time"],
        }
    if kind == "l2_gain":
        from ..sim.l2gain import closed_loop_gains, design_l2_gain

        # as for the certificates: the contact-aware torque and the torque limit are inactive near the orbit
        ctrl = _controller(designs, payload["controller"], payload["variant"], contact_aware=False, torque_limit=False)
        out = closed_loop_gains(ctrl, gait, steps=payload["steps"])
        if payload["controller"] == "hinf_output_feedback":
            d = designs.output_feedback(_config(designs, "hinf_output_feedback", payload["variant"]))
            out["design"] = design_l2_gain(d, gait, steps=3)
        return out
    if kind == "gamma_min_of":
        r = gamma_min_output_feedback(
            gait.model, gait, rho3=payload["rho3"], sigma_y=payload["sigma_y"], jump=payload.get("jump", "impact")
        )
        return {
            "gamma_min": r.gamma_min,
            "gamma_infeasible": r.gamma_infeasible,
            "rtol": r.rtol,
            "trials": len(r.history),
        }
    if kind == "gamma_min_sf":
        r, _ = gamma_min_state_feedback(
            gait.model,
            gait,
            rho=tuple(payload["rho"]),
            eps=payload["eps"],
            form=payload["form"],
            jump=payload.get("jump", "impact"),
        )
        return {"gamma_min": r.gamma_min, "gamma_infeasible": r.gamma_infeasible}
    raise ValueError(f"unknown task kind {kind!r}")


#: Whether a task's simulators are compiled to C (:func:`hinfwalk._casadi.compile_mode`) unless
#: ``HINFWALK_COMPILE`` is set by the user. Compiling pays only for a simulator run many times: the
#: sums of the task times of one cold reproduction on 2 cores, compiled (-O1) against CasADi's VM
#: (bitwise the same results): certificates 71 s against 24 s, scenario runs 109 s against 48 s,
#: sine searches 28 s against 14 s, but slope searches 19 s against 25 s. The validation stays
#: compiled (70 s against 37 s): it reports the simulators' real-time factors. "cached": a library
#: already in the compile cache is used, nothing is compiled.
TASK_COMPILE = {
    "scenario": "cached",
    "certificate": "cached",
    "sine": "cached",
    "gamma_min_of": "cached",
    "gamma_min_sf": "cached",
    "max_slope": "always",
    "validation": "always",
    "l2_gain": "cached",
}


def _timed_task(kind: str, payload: dict, folder: str, designs: Syntheses | None = None):
    """``(_task(...), seconds)``, compiled as :data:`TASK_COMPILE` says; the compile log
    (``$HINFWALK_COMPILE_LOG``) names the task.
    """
    t = time.perf_counter()
    env = {"HINFWALK_COMPILE_CONTEXT": f"{kind}:{_task_name(kind, payload)}"}
    if "HINFWALK_COMPILE" not in os.environ:
        env["HINFWALK_COMPILE"] = TASK_COMPILE.get(kind, "always")
    os.environ.update(env)
    try:
        return _task(kind, payload, folder, designs), time.perf_counter() - t
    finally:
        for k in env:
            os.environ.pop(k, None)


def _task_name(kind: str, payload: dict) -> str:
    if kind == "scenario":
        return str(payload.get("name"))
    if kind == "sine":
        return str(payload["scenario"].get("name"))
    return "/".join(str(payload[k]) for k in ("controller", "variant", "direction", "form", "rho3") if k in payload)


def _nominal_controller_state(ctrl, gait, section: float = np.pi / 2) -> np.ndarray:
    """The controller's state on the orbit at the Poincaré section (for the certificates): its own ``nominal_state``."""
    z = np.asarray(ctrl.nominal_state(section), dtype=float)
    if z.shape != (int(ctrl.n_state),):
        raise ValueError(f"nominal state of {ctrl.name!r} has {z.size} entries, the controller {int(ctrl.n_state)}")
    return z


#: The module that defines reproduce's tasks (:func:`_task`): with the simulation stack, what a task's result
#: depends on besides its payload (:func:`hinfwalk.experiments.tasks.code_digest`).
TASK_MODULES = ("experiments/reproduce.py",)


def _task_code() -> str:
    """Digest of the sources and library versions a task's result depends on (once per process)."""
    return code_digest(*TASK_MODULES)


def _task_detail(kind: str, result) -> str:
    """One line on a finished task (for :class:`ProgressEvent`)."""
    try:
        if kind == "scenario":
            if result["completed"]:
                dev = result.get("max_poincare_deviation")
                return f"completed {result['steps']} steps" + (
                    f", max |dtheta| {dev:.3g} rad/s" if dev is not None else ""
                )
            return f"FELL after {result['steps']} steps: {(result.get('fall_reason') or '').split(' at t =')[0]}"
        if kind == "max_slope":
            return f"largest slope survived {result.get('max_deg')} deg"
        if kind == "sine":
            return f"largest sine amplitude survived {result.get('max')} rad"
        if kind == "certificate":
            return f"Poincare-map spectral radius {result['spectral_radius']:.4f}"
        if kind in ("gamma_min_of", "gamma_min_sf"):
            return f"gamma_min {result['gamma_min']:.4g}"
        if kind == "validation":
            return f"MuJoCo validation in {result.get('wall_time', float('nan')):.0f} s"
        if kind == "l2_gain":
            g = result["gains"]["speed"]["hip_force_x"]["gain"]
            return f"L2 gain hip force -> speed {g:.3g} (rad/s)/N"
    except (KeyError, TypeError, ValueError):
        pass
    return ""


def _run_tasks(
    tasks: list[tuple[str, str, dict]],
    get_designs,
    folder: Path,
    cache: ResultCache,
    n_workers: int,
    progress: _Progress,
    stage: str,
    executor: Executor | None = None,
) -> tuple[dict, dict]:
    """Run ``(key, kind, payload)`` tasks, reusing the saved runs and cached results.

    ``get_designs(needed)`` is called once, before the stage starts, with
    ``needed`` true if a task is left to compute: it then returns the designs
    (otherwise it may return None). The tasks start in their order (on Dask too: decreasing
    priorities). A task that raises does not stop the others (their results
    are kept); the first failure is raised at the end. KeyboardInterrupt (or
    any other BaseException) in the parent stops the workers at once.

    The tasks run on ``executor`` if given (left open), else on ``n_workers``
    processes of the stdlib pool (1: in this process).

    Returns
    -------
    results : dict
        ``{key: result}`` (a scenario's metrics).
    loaded : dict
        ``{key: ScenarioRun}`` of the scenario runs reused from ``folder``.
    """
    results, loaded, todo = {}, {}, []
    for key, kind, payload in tasks:
        if kind == "scenario":
            saved = None if cache.force else ScenarioRun.load(folder, Scenario.model_validate(payload))
            if saved is not None:
                loaded[key] = saved
                results[key] = saved.metrics
                continue
        else:
            hit = cache.get(kind, payload)
            if hit is not None:
                results[key] = hit
                continue
        todo.append((key, kind, payload))
    total = len(tasks)
    done = len(results)
    designs = get_designs(bool(todo))  # before this stage starts: the synthesis stage comes first
    progress.start(stage, total, done, detail=f"{done} of {total} reused, {len(todo)} to compute")
    failures = []
    if todo:
        own = executor is None
        with _local_executor(n_workers, designs, len(todo)) if own else nullcontext(executor) as executor:
            inline = (designs,) if isinstance(executor, InlineExecutor) else ()  # a worker has its own
            for i, (key, kind, payload) in enumerate(todo):
                executor.submit(_timed_task, kind, payload, str(folder), *inline, key=key, priority=len(todo) - i)
            what = {key: (kind, payload) for key, kind, payload in todo}
            for h in executor.as_completed():
                key = h.key
                kind, payload = what[key]
                exc = h.error()
                if exc is not None:  # the others go on; raised at the end
                    reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
                    failures.append((key, exc))
                    progress.item(stage, done, total, key, kind, f"FAILED: {type(exc).__name__}: {exc}")
                    continue
                result, seconds = h.result()
                results[key] = result
                if kind != "scenario":
                    cache.put(kind, payload, result)
                done += 1
                progress.item(stage, done, total, key, kind, f"{_task_detail(kind, result)} ({seconds:.1f} s)".lstrip())
    if failures:
        names = "; ".join(f"{k}: {type(e).__name__}: {e}" for k, e in failures)
        raise RuntimeError(
            f"{len(failures)} of {total} tasks of {stage!r} failed ({names}); the others are saved, rerun to resume"
        ) from failures[0][1]
    progress.end(stage, total, detail=f"{len(todo)} computed, {total - len(todo)} reused", cached=not todo)
    return results, loaded


def _local_executor(n_workers: int, designs: Syntheses | None, n_tasks: int) -> Executor:
    """This process (1 worker) or the process pool, the designs handed to each worker as it starts (forked)."""
    if n_workers == 1:
        return InlineExecutor()
    return LocalPool(min(n_workers, n_tasks), initializer=_init_worker, initargs=(designs,))


def _dask_executor(scheduler: str | None, workers: int | None) -> Executor | None:
    """The Dask executor of ``scheduler`` (or ``$DASK_SCHEDULER_ADDRESS``), its workers checked to run this code;
    None for the process pool. Its workers read the designs from their own design store.
    """
    if scheduler is None and not os.environ.get("DASK_SCHEDULER_ADDRESS"):
        return None
    executor = open_executor(scheduler, workers)
    try:
        check_workers(executor, TASK_MODULES)
    except BaseException:
        executor.close()
        raise
    return executor


# -- what the syntheses and figures depend on --------------------------------------------------------------
# (reproduce.py itself is in both: it holds the summary's formulas and the figures' titles and arguments)
_SYNTHESIS_SOURCES = (
    "model",
    "gait",
    "transverse",
    "riccati",
    "control",
    "_casadi.py",
    "experiments/runner.py",
    "experiments/schema.py",
    "experiments/robustness.py",
    "experiments/reproduce.py",
)
_FIGURE_SOURCES = (
    "report/figures.py",
    "report/animate.py",
    "report/diagnosis_figures.py",
    "sim/metrics.py",
    "experiments/robustness.py",
    "gait/plots.py",
    "sim/result.py",
    "experiments/reproduce.py",
)


def source_digest(parts) -> str:
    """sha256 (16 hex digits) of the hinfwalk source files under ``parts`` (subpackages or files of the package)."""
    from ..control.design_store import package_source_digest

    return package_source_digest(parts)[:16]


def _versions() -> dict:
    import casadi
    import scipy

    return {
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,
        "python": sys.version.split()[0],
    }


def _json_digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


IMU_SIGMA = (0.15, 1e-3, 1e-3, 1e-3, 1e-3)


def _design_specs(gait) -> list[tuple[str, ControllerConfig, str]]:
    """The syntheses of the parent: (label, configuration, "of" or "sf")."""
    of = lambda v, **kw: controller_config("hinf_output_feedback", gait, v, **kw)  # noqa: E731
    out = [(v, of(v), "of") for v in VARIANTS_RUN]
    out += [(f"{v}, IMU sigma_y", of(v, sigma_y=IMU_SIGMA), "of") for v in VARIANTS_RUN]
    out.append(
        (
            "paper, blended jump (gain profile)",
            controller_config("hinf_state_feedback", gait, "paper", jump="blended"),
            "sf",
        )
    )
    return out


class _Syntheses:
    """The synthesis stage of the parent: its designs from the one synthesis cache, with progress.

    The designs themselves are kept by :class:`~hinfwalk.control.synthesis.Syntheses`
    (the persistent design store); this stage only reports them and caches the
    synthesis summary under ``cache/synthesis``. A complete resumed
    reproduction never needs the designs: the tasks are cached, the synthesis
    summary is cached and the figures are up to date.
    """

    def __init__(self, gait, folder: Path, force: bool, progress: _Progress):
        self.gait = gait
        self.folder = folder
        self.force = force
        self.progress = progress
        self.specs = _design_specs(gait)
        self.digest = _json_digest(
            {
                "gait": gait.to_dict(),
                "specs": [(lab, s.to_table(), k) for lab, s, k in self.specs],
                "versions": _versions(),
                "source": source_digest(_SYNTHESIS_SOURCES),
            }
        )
        self._designs: Syntheses | None = None
        self.seconds = 0.0
        self.reported = False

    @property
    def summary_path(self) -> Path:
        return self.folder / f"summary-{self.digest}.json"

    def cached_summary(self) -> dict | None:
        if self.force:
            return None
        try:
            return json.loads(self.summary_path.read_text())["summary"]
        except (OSError, ValueError, KeyError):
            return None

    def get(self) -> Syntheses:
        """The designs (read from the design store, or synthesized now)."""
        if self._designs is not None:
            return self._designs
        stage, total = "synthesis", len(self.specs)
        t = time.perf_counter()
        designs = Syntheses(self.gait)
        self.progress.start(stage, total, 0, detail=f"{total} designs (synthesized, or read from the design store)")
        for k, (label, spec, which) in enumerate(self.specs):
            (designs.output_feedback if which == "of" else designs.state_feedback)(spec)
            self.progress.item(stage, k + 1, total, label, "design")
        self.progress.end(stage, total, detail=f"{total} designs ready")
        for old in self.folder.glob("designs-*.pkl"):  # the per-run pickles of earlier versions (~90 MB each)
            old.unlink(missing_ok=True)
        self.reported = True
        self.seconds = time.perf_counter() - t
        self._designs = designs
        return designs

    def report_reused(self) -> None:
        """The synthesis stage when nothing needed the designs (so that the stage reaches its end all the same)."""
        if not self.reported:
            total = len(self.specs)
            self.progress.start("synthesis", total, total, detail="synthesis summary reused; designs not needed")
            self.progress.end("synthesis", total, detail="reused", cached=True)
            self.reported = True

    def summary(self) -> dict:
        """The summary's synthesis figures (cached as JSON under the same digest)."""
        hit = self.cached_summary()
        if hit is not None:
            return hit
        designs = self.get()
        specs = {v: _config(designs, "hinf_output_feedback", v) for v in VARIANTS_RUN}
        of = {v: designs.output_feedback(specs[v]) for v in VARIANTS_RUN}
        sf = {v: designs.state_feedback(specs[v]) for v in VARIANTS_RUN}
        profiles = {
            "paper": gain_profile(sf["paper"]),
            "robust": gain_profile(sf["robust"]),
            "paper_design_blended_jump": gain_profile(
                designs.state_feedback(_config(designs, "hinf_state_feedback", "paper", jump="blended"))
            ),
        }
        out = {
            "riccati": {
                "state_feedback": {
                    **_riccati_summary(sf["paper"].riccati),
                    "distinct_eigenvalues_mid_period": _distinct_count(
                        np.linalg.eigvalsh(sf["paper"].riccati.P_at(0.5 * sf["paper"].riccati.period))
                    ),
                },
                "state_feedback_robust": _riccati_summary(sf["robust"].riccati),
                "output_feedback_P": _riccati_summary(of["paper"].P),
                "output_feedback_Z": _riccati_summary(of["paper"].Z),
                "output_feedback_robust_P": _riccati_summary(of["robust"].P),
                "output_feedback_robust_Z": _riccati_summary(of["robust"].Z),
            },
            "conditions": of["paper"].conditions,
            "robust_conditions": of["robust"].conditions,
            "pd_gains": {k: np.asarray(v).tolist() for k, v in pd_luenberger_gains(of["paper"]).items()},
            "gain_profiles": {
                k: {kk: vv for kk, vv in p.items() if not isinstance(vv, np.ndarray)} for k, p in profiles.items()
            },
        }
        out = json.loads(json.dumps(to_jsonable(out)))
        atomic_write_json(self.summary_path, {"digest": self.digest, "summary": out})
        return out


class _Figures:
    """Figures and animations drawn only when the digest of their inputs changed (``cache/figures/<key>.json``)."""

    def __init__(self, out: Path, folder: Path, force: bool, progress: _Progress, total: int):
        self.out = out
        self.folder = folder
        self.force = force
        self.progress = progress
        self.total = total
        self.base = 0  # figures found up to date (counted as done when the stage starts)
        self.drawn = 0
        self.code = source_digest(_FIGURE_SOURCES)
        self.files: dict[str, str] = {}

    def digest(self, key: str, inputs) -> str:
        return _json_digest([key, self.code, inputs])

    def fresh(self, key: str, inputs, suffix: str = ".png") -> bool:
        """Whether ``<key><suffix>`` exists and was drawn from these inputs."""
        if self.force:
            return False
        try:
            rec = json.loads((self.folder / f"{key}.json").read_text())
        except (OSError, ValueError):
            return False
        return (
            rec.get("digest") == self.digest(key, inputs)
            and rec.get("file") == f"{key}{suffix}"
            and (self.out / rec["file"]).is_file()
        )

    def save(self, key: str, inputs, draw, suffix: str = ".png", kind: str = "figure") -> None:
        """Draw ``draw(path)`` into ``<out>/<key><suffix>`` unless it is fresh; a failure is recorded, not raised."""
        path = self.out / f"{key}{suffix}"
        if self.fresh(key, inputs, suffix):
            self.files[key] = path.name
            return
        try:
            draw(path)
            self.files[key] = path.name
            atomic_write_json(
                self.folder / f"{key}.json", {"digest": self.digest(key, inputs), "file": path.name, "inputs": inputs}
            )
            detail = path.name
        except Exception as exc:  # a figure must not sink the reproduction; the report says so
            reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
            self.files[key] = f"FAILED: {type(exc).__name__}: {exc}"
            detail = self.files[key]
        self.drawn += 1
        self.progress.item("figures", min(self.total, self.base + self.drawn), self.total, key, kind, detail)


def _run_inputs(run: ScenarioRun | None, folder: Path) -> list | None:
    """What a figure takes from a run: its scenario digest and its saved file's size and time."""
    if run is None:
        return None
    try:
        st = (folder / f"{run.scenario.name}.npz").stat()
        stamp = [st.st_size, st.st_mtime_ns]
    except OSError:
        stamp = None
    return [run.scenario.name, run.scenario.digest(), stamp]


def reproduce(
    out: str | Path = "out/paper",
    *,
    force: bool = False,
    workers: int | None = None,
    animations: bool = True,
    validation: bool = True,
    progress=None,
    scheduler: str | None = None,
) -> dict:
    """Run the whole reproduction (see the module docstring); returns the summary dictionary.

    Parameters
    ----------
    out : path
        Output folder.
    force : bool
        Recompute runs, measurements, syntheses and figures even if saved ones with the same inputs exist.
    workers : int, optional
        Processes of the local pool or Dask cluster (default: the CPU count, at most 2, for the pool;
        1 runs the tasks in this process).
    animations : bool
        Write the GIFs.
    validation : bool
        Also run the MuJoCo validation (:func:`hinfwalk.experiments.validate.validate`,
        into ``<out>/validation``) and put its summary into report.md.
    progress : callable, optional
        ``progress(stage, done, total)`` or ``progress(stage, done, total, event)``
        with a :class:`ProgressEvent` (the module docstring gives the protocol).
    scheduler : str, optional
        Run the tasks on Dask: a scheduler's address (default ``$DASK_SCHEDULER_ADDRESS``), or ``"local"``
        for an embedded ``LocalCluster``; neither: the stdlib process pool
        (:func:`hinfwalk.experiments.tasks.open_executor`).

    Returns
    -------
    dict
        The summary (also written as ``summary.json``).

    Raises
    ------
    hinfwalk.experiments.tasks.ExecutorError
        ``workers`` is invalid, or the scheduler cannot be reached, has no workers or runs other code
        (before any work).
    """
    t0 = time.perf_counter()
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise ExecutorError(f"workers: must be an integer >= 1; got {workers!r}")
    remote = _dask_executor(scheduler, workers)  # before any work: an unreachable scheduler is an error now
    try:
        n_workers = workers if workers is not None else max(1, min(2, os.cpu_count() or 1))
        return _reproduce(Path(out), force, n_workers, remote, animations, validation, _Progress(progress), t0)
    finally:
        if remote is not None:
            remote.close()


def _reproduce(out: Path, force, n_workers, executor, animations, validation, prog, t0) -> dict:
    """The body of :func:`reproduce` (``executor``: Dask's, or None for the local pool)."""
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    cache = ResultCache(out / "cache", _task_code(), force=force)
    timings = {}

    # ---- synthesis (parent; only if something needs it) --------------------------------------------
    gait = load_gait(GAIT)
    synth = _Syntheses(gait, out / "cache" / "synthesis", force, prog)
    specs = {v: controller_config("hinf_output_feedback", gait, v) for v in VARIANTS_RUN}

    # ---- every task: runs, robustness measurements, certificates, gamma searches --------------
    # The pool takes them in this order: the longest first (validation, then the certificates, whose
    # continuous closed loops are the largest C files), so that nothing long is left for the end; the
    # pinned-contact runs after all the unilateral ones (they share the compiled code: by then it is
    # in the compile cache instead of being compiled by one worker while the other waits for it); the
    # gamma searches (no C) last, to fill the gaps.
    plan = _plan_tasks(specs, validation)
    tasks = plan.tasks

    # the figures that need the designs themselves: drawn again only if their inputs changed
    fig_dir = out / "cache" / "figures"
    figs = _Figures(out, fig_dir, force, prog, total=0)
    design_figures = {
        "fig03_riccati_eigenvalues": synth.digest,
        "fig03b_riccati_eigenvalues_robust": synth.digest,
        "fig_gains_near_impact": synth.digest,
    }
    if synth.cached_summary() is None or not all(figs.fresh(k, v) for k, v in design_figures.items()):
        synth.get()  # the synthesis stage before the runs, as the user expects it
    synthesis_summary = synth.summary()

    t, s0 = time.perf_counter(), synth.seconds
    results, loaded = _run_tasks(
        tasks,
        lambda needed: synth.get() if needed else synth.report_reused(),
        runs_dir,
        cache,
        n_workers,
        prog,
        "runs and measurements",
        executor,
    )
    timings["runs_and_measurements"] = (
        time.perf_counter() - t - (synth.seconds - s0)
    )  # without a synthesis the tasks asked for
    timings["synthesis"] = synth.seconds  # 0 when the designs were not needed (everything they feed was cached)
    t = time.perf_counter()
    runs = _load_runs(tasks, loaded, runs_dir)
    timings["loading_runs"] = time.perf_counter() - t

    # ---- figures and animations -------------------------------------------------------------------
    figure_files, gifs = _draw_figures(gait, synth, plan, runs, runs_dir, figs, prog, animations, timings)

    # ---- summary and report ---------------------------------------------------------------------
    t = time.perf_counter()
    summary = _summary(gait, plan, runs, results, synthesis_summary, specs, figure_files, gifs, timings)
    summary["acceptance"] = acceptance(summary)
    from ..report.paper import write_report

    timings["summary"] = time.perf_counter() - t
    summary["total_time"] = time.perf_counter() - t0
    atomic_write_json(out / "summary.json", summary)
    atomic_write_text(out / "report.md", write_report(summary, runs))
    return summary


@dataclass(frozen=True)
class _TaskPlan:
    """Every task of a reproduction in the pool's order, and the scenario lists the summary reads."""

    tasks: list
    scenarios: list
    recovery: list
    bias_runs: list
    diag_runs: list
    part_runs: dict


def _plan_tasks(specs: dict, validation: bool) -> _TaskPlan:
    """The tasks: runs, robustness measurements, certificates, gamma searches.

    The pool takes them in this order: the longest first (validation, then the certificates, whose
    continuous closed loops are the largest C files), so that nothing long is left for the end; the
    pinned-contact runs after all the unilateral ones (they share the compiled code: by then it is
    in the compile cache instead of being compiled by one worker while the other waits for it); the
    gamma searches (no C) last, to fill the gaps.
    """
    paper_spec, robust_spec = specs["paper"], specs["robust"]
    scenarios = list_scenarios()
    recovery = speed_recovery_scenarios()
    bias_runs = bias_scenarios()
    first, runs_u, measurements, runs_p, gammas = [], [], [], [], []
    if validation:
        first.append(("validation", "validation", {"steps": 20, "version": 1}))
    for v in VARIANTS_RUN:
        for ctype in ("hinf_output_feedback", "hinf_state_feedback", "hzd"):
            first.append(
                (
                    f"cert/{v}/{ctype}",
                    "certificate",
                    {"controller": ctype, "variant": v, "design": _design_key(specs[v])},
                )
            )
    for c in CONTACTS_RUN:
        for sc in scenarios:
            for v in VARIANTS_RUN:
                vs = variant_scenario(sc, v, c)
                (runs_u if c == "unilateral" else runs_p).append((vs.name, "scenario", vs.model_dump()))
    for sc in (*recovery, *bias_runs):
        runs_u.append((sc.name, "scenario", sc.model_dump()))
    for v in VARIANTS_RUN:
        for ctype in COMPARED:
            for label, sign in (("up", 1.0), ("down", -1.0)):
                measurements.append(
                    (
                        f"slope/{v}/{ctype}/{label}",
                        "max_slope",
                        {"controller": ctype, "variant": v, "direction": sign, "tol_deg": 0.25, "scan_deg": 1.0},
                    )
                )
        base = variant_scenario(next(s for s in scenarios if s.name == "persistent_hinf"), v)
        for ctype in CONTROLLER_TYPES:  # the persistent disturbances of 5.4.6, the sine amplitude searched
            d = base.model_dump()
            d["name"] = f"sine_{ctype}_{v}"
            d["controller"] = retype_table(d["controller"], ctype)
            if ctype in ("hzd", "hinf_state_feedback"):
                d["initial"]["velocity_estimate_error"] = (
                    0.0  # no observer: velocities measured (with the disturbance's rate)
                )
            measurements.append(
                (
                    f"sine/{v}/{ctype}",
                    "sine",
                    {"scenario": scenario_from_dict(d).model_dump(), "high": 0.1, "resolution": 0.0025, "scan": 0.01},
                )
            )
    diag_runs = diagnosis_scenarios()
    part_runs = persistent_parts(next(s for s in scenarios if s.name == "persistent_hinf"))
    for sc in (*diag_runs, *part_runs.values()):
        runs_u.append((sc.name, "scenario", sc.model_dump()))
    for v in VARIANTS_RUN:
        for ctype in CONTROLLER_TYPES:
            measurements.append(
                (
                    f"l2/{v}/{ctype}",
                    "l2_gain",
                    {"controller": ctype, "variant": v, "steps": 10, "design": _design_key(specs[v]), "version": 1},
                )
            )
    for form in ("exact", "printed"):
        gammas.append(
            (f"gamma_sf/{form}", "gamma_min_sf", {"rho": list(paper_spec.rho), "eps": paper_spec.eps, "form": form})
        )
    gammas.append(
        (
            "gamma_sf/robust",
            "gamma_min_sf",
            {"rho": list(robust_spec.rho), "eps": robust_spec.eps, "form": "exact", "jump": robust_spec.jump},
        )
    )
    for rho3 in (10.0, 100.0, 1000.0):
        gammas.append((f"gamma_of/{rho3:g}", "gamma_min_of", {"rho3": rho3, "sigma_y": 1.0}))
    gammas.append(
        (
            "gamma_of/robust",
            "gamma_min_of",
            {"rho3": robust_spec.rho3, "sigma_y": list(robust_spec.sigma_y), "jump": robust_spec.jump},
        )
    )
    tasks: list[tuple[str, str, dict]] = [*first, *runs_u, *measurements, *runs_p, *gammas]

    return _TaskPlan(tasks, scenarios, recovery, bias_runs, diag_runs, part_runs)


def _load_runs(tasks: list, loaded: dict, runs_dir: Path) -> dict:
    """The scenario runs of the tasks, as computed now or loaded from ``runs_dir``."""
    runs = {}
    for key, kind, payload in tasks:
        if kind != "scenario":
            continue
        r = loaded.get(key) or ScenarioRun.load(runs_dir, Scenario.model_validate(payload))
        if r is not None and not r.result.completed:
            # a run that fell has no final deviation (runs saved before this definition still carry one)
            r.metrics["final_poincare_deviation"] = None
        runs[key] = r

    return runs


def _draw_figures(
    gait, synth, plan: _TaskPlan, runs: dict, runs_dir: Path, figs, prog, animations: bool, timings: dict
):
    """Figures and animations whose inputs changed; returns (figure files, GIF files) by name."""
    scenarios, recovery, diag_runs = plan.scenarios, plan.recovery, plan.diag_runs
    t = time.perf_counter()
    main_runs = {sc.name: runs[sc.name] for sc in scenarios if runs.get(sc.name) is not None}
    paper_runs = {sc.name: runs[f"{sc.name}-paper"] for sc in scenarios if runs.get(f"{sc.name}-paper") is not None}
    diag = {sc.name: runs[sc.name] for sc in diag_runs if runs.get(sc.name) is not None}
    jobs = _figure_jobs(
        gait, synth, main_runs, paper_runs, {sc.name: runs.get(sc.name) for sc in recovery}, runs_dir, diag
    )
    gif_names = [n for n in ("undisturbed", "persistent_hinf") if n in main_runs] if animations else []
    figs.total = len(jobs) + len(gif_names)
    gif_inputs = {n: [_run_inputs(main_runs[n], runs_dir), main_runs[n].scenario.title] for n in gif_names}
    stale = sum(not figs.fresh(key, inputs) for key, inputs, _ in jobs) + sum(
        not figs.fresh(n, gif_inputs[n], ".gif") for n in gif_names
    )
    figs.base = figs.total - stale
    prog.start("figures", figs.total, figs.base, detail=f"{figs.base} of {figs.total} up to date")
    for key, inputs, draw in jobs:
        figs.save(key, inputs, draw)
    figure_files = {k: figs.files[k] for k, _, _ in jobs}
    timings["figures"] = time.perf_counter() - t
    gifs = {}
    if gif_names:
        from ..report.animate import animate

        t = time.perf_counter()
        for name in gif_names:
            run = main_runs[name]
            figs.save(
                name,
                gif_inputs[name],
                lambda path, run=run: animate(run.result, gait.model, path, title=run.scenario.title),
                suffix=".gif",
                kind="animation",
            )
            gifs[name] = figs.files[name]
        timings["animations"] = time.perf_counter() - t
    prog.end(
        "figures",
        figs.total,
        detail=f"{figs.drawn} drawn, {figs.total - figs.drawn} up to date",
        cached=figs.drawn == 0,
    )

    return figure_files, gifs


def _summary(
    gait, plan: _TaskPlan, runs: dict, results: dict, synthesis_summary: dict, specs: dict, figure_files, gifs, timings
):
    """summary.json (without the acceptance table and the total time)."""
    scenarios, bias_runs = plan.scenarios, plan.bias_runs
    diag_runs, part_runs = plan.diag_runs, plan.part_runs
    paper_spec, robust_spec = specs["paper"], specs["robust"]

    def records(variant: str, contact: str) -> dict:
        recs = {}
        for sc in scenarios:
            name = variant_scenario(sc, variant, contact).name
            if runs.get(name) is None:
                continue
            rec = dict(runs[name].metrics)
            rec["spectral_radius"] = (
                results[f"cert/{variant}/hinf_output_feedback"]["spectral_radius"] if sc.name == "undisturbed" else None
            )
            if contact == "pinned":
                rec["contact_violations"] = runs[name].result.meta.get("contact_violations")
            act = contact_torque_activity(runs[name].result)
            if act is not None:
                rec["contact_torque"] = act
            recs[sc.name] = rec
        return recs

    def slopes(variant: str) -> dict:
        return {c: {lab: results[f"slope/{variant}/{c}/{lab}"] for lab in ("up", "down")} for c in COMPARED}

    scen = {**records("robust", "unilateral"), "max_slope": slopes("robust")}
    scen_paper = {**records("paper", "unilateral"), "max_slope": slopes("paper")}
    nominal_speed = float(gait.speed)
    recov = {}
    for kind in ("push", "slope"):
        recov[kind] = {}
        for ctype in COMPARED:
            r = runs.get(f"recovery_{kind}_{ctype}")
            if r is None:
                continue
            v = speed_per_step(r.result)
            recov[kind][ctype] = {
                "completed": r.result.completed,
                "steps": r.result.steps,
                "speed_per_step": v.tolist(),
                "recovery_steps": recovery_steps(v, nominal_speed, after=1) if len(v) > 1 else None,
            }
    sines = {v: {c: results[f"sine/{v}/{c}"] for c in CONTROLLER_TYPES} for v in VARIANTS_RUN}
    biases = {}
    for sc in bias_runs:
        r = runs.get(sc.name)
        if r is None:
            continue
        v = speed_per_step(r.result)
        biases.setdefault(sc.controller.type, {})[f"{sc.disturbances.measurement_bias:g}"] = {
            "completed": r.result.completed,
            "steps": r.result.steps,
            "fall_reason": r.result.fall_reason,
            "speed": float(np.mean(v[-5:])) if len(v) >= 5 else None,
        }
    diag_table = estimation_table({sc.name: runs.get(sc.name) for sc in diag_runs if runs.get(sc.name) is not None})
    parts = {}
    for label, sc in part_runs.items():
        r = runs.get(sc.name)
        if r is not None:
            parts[label] = {
                "completed": r.result.completed,
                "steps": r.result.steps,
                "fall_reason": r.result.fall_reason,
            }
    l2 = {v: {c: results.get(f"l2/{v}/{c}") for c in CONTROLLER_TYPES} for v in VARIANTS_RUN}
    summary = {
        "gait": {
            "period": gait.period,
            "step_length": gait.step_length,
            "speed": gait.speed,
            "cost": gait.cost,
            "delta2_psi": gait.meta.get("delta2_psi"),
            "margins": gait.meta.get("margins"),
        },
        "gamma_min": results["gamma_sf/exact"]["gamma_min"],
        "gamma_min_printed": results["gamma_sf/printed"]["gamma_min"],
        "gamma_min_with_C3": max(results["gamma_sf/exact"]["gamma_min"], math.sqrt(2.0)),
        "gamma_min_output_feedback": {
            "sigma_y": 1.0,
            "paper": 9800.0,
            "by_rho3": {
                k.split("/")[1]: results[k]["gamma_min"] for k in ("gamma_of/10", "gamma_of/100", "gamma_of/1000")
            },
        },
        "gamma": paper_spec.gamma,
        "eps": paper_spec.eps,
        "rho": list(paper_spec.rho),
        "rho3": paper_spec.rho3,
        "sigma_y": DEFAULT_SIGMA_Y,
        "robust_design": {
            **_design_summary(robust_spec, controller_config("hinf_state_feedback", gait, "robust")),
            "gamma_min_state_feedback": results["gamma_sf/robust"]["gamma_min"],
            "gamma_min_output_feedback": results["gamma_of/robust"]["gamma_min"],
            "conditions": synthesis_summary["robust_conditions"],
        },
        "riccati": synthesis_summary["riccati"],
        "conditions": synthesis_summary["conditions"],
        "pd_gains": synthesis_summary["pd_gains"],
        "certificates": {
            c: results[f"cert/robust/{c}"] for c in ("hinf_output_feedback", "hinf_state_feedback", "hzd")
        },
        "certificates_paper": {
            c: results[f"cert/paper/{c}"] for c in ("hinf_output_feedback", "hinf_state_feedback", "hzd")
        },
        "scenarios": scen,
        "scenarios_paper": scen_paper,
        "contact_pinned": {"robust": records("robust", "pinned"), "paper": records("paper", "pinned")},
        "validation": results.get("validation"),
        "measurement_sine": sines,
        "measurement_bias": biases,
        "estimation_diagnosis": diag_table,
        "persistent_parts": parts,
        "l2_gains": l2,
        "speed_recovery": {"nominal_speed": nominal_speed, **recov},
        "gain_profiles": synthesis_summary["gain_profiles"],
        "figures": figure_files,
        "animations": gifs,
        "timings": timings,
    }
    return summary


def persistent_parts(base: Scenario) -> dict[str, Scenario]:
    """Section 5.4.6's disturbance set taken apart (robust H-inf output feedback): which part cannot be rejected from
    positions.

    The scenario with the measurement sine on q1 only and on the joints only, and with each of the
    other disturbances removed in turn (``part_<label>``, 10 steps like the scenario).
    """
    parts = {
        "sine on q1 only": {"measurement_joints": [0]},
        "sine on the joints (q2...) only": {"measurement_joints": list(range(1, base.robot_description().n))},
        "no hip force": {"hip_force": [0.0, 0.0]},
        "no impact-map error": {"impact_perturbation": 0.0},
        "no measurement sine": {"measurement_amplitude": 0.0},
    }
    out = {}
    for label, change in parts.items():
        d = base.model_dump()
        d["name"] = "part_" + "".join(ch if ch.isalnum() else "_" for ch in label).strip("_")
        d["title"] = f"{base.title}: {label}"
        d["disturbances"].update(change)
        out[label] = scenario_from_dict(d, d["name"])
    return out


BIASES = (-0.03, -0.02, -0.01, 0.0, 0.01, 0.02, 0.03)


def bias_scenarios(biases=BIASES, controller_types=("hinf_output_feedback", "hinf_state_feedback")) -> list[Scenario]:
    """20 steps with a constant bias (rad) on every measured joint:
    how the walk a controller enforces moves with a sensor offset.
    """
    out = []
    for t in controller_types:
        for b in biases:
            tag = f"{b:+.3f}".replace("+", "p").replace("-", "m").replace(".", "_")
            out.append(
                scenario_from_dict(
                    {
                        "name": f"bias_{t}_{tag}",
                        "title": f"constant bias {b:g} rad on every measured joint, {t}",
                        "steps": 20,
                        "controller": {"type": t},
                        "disturbances": {"measurement_bias": b},
                    }
                )
            )
    return out


def _design_key(config: ControllerConfig) -> dict:
    return config.to_table()


#: The fields of summary.json's ``robust_design``, in their order.
_DESIGN_FIELDS = (
    "variant",
    "gamma",
    "eps",
    "rho",
    "rho3",
    "sigma_y",
    "sigma_c",
    "jump",
    "terminal",
    "blend",
    "contact_aware",
    "mu_c",
    "f_min",
    "torque_limit",
    "blend_from",
    "initial_positions",
    "disturbance_observer",
    "channels",
)


def _design_summary(output_feedback: ControllerConfig, state_feedback: ControllerConfig) -> dict:
    """The robust design as summary.json states it: the output feedback's fields and the full-state controllers'
    ``blend_from``.
    """
    values = {**output_feedback.model_dump(), "blend_from": state_feedback.blend_from}
    return {k: (list(values[k]) if isinstance(values[k], tuple) else values[k]) for k in _DESIGN_FIELDS}


def acceptance(summary: dict) -> dict:
    """The robust-walking checks, each with its measured figures (what report.md states)."""
    sc = summary["scenarios"]
    out = {}
    alt = sc.get("slope_alternating_5")
    if alt is not None:
        out["slope_alternating_5"] = {
            "ok": bool(alt["completed"] and alt["steps"] >= 12),
            "steps": alt["steps"],
            "max_poincare_deviation": alt["max_poincare_deviation"],
        }
    ms = sc["max_slope"]
    h = ms["hinf_output_feedback"]
    down, up = h["down"].get("max_deg"), h["up"].get("max_deg")
    others = [ms[c]["down"].get("max_deg") or 0.0 for c in ("pd_luenberger", "hzd")]
    out["max_slope"] = {
        "ok": bool(down is not None and up is not None and down >= 6.0 and up >= 10.0 and down > max(others)),
        "down_deg": down,
        "up_deg": up,
        "pd_down_deg": ms["pd_luenberger"]["down"].get("max_deg"),
        "hzd_down_deg": ms["hzd"]["down"].get("max_deg"),
    }
    ph, pp = sc.get("persistent_hinf"), sc.get("persistent_pd")
    if ph is not None and pp is not None:
        nominal = 10 * summary["gait"]["period"]
        both = (
            ph["completed"] and pp["completed"] and ph["time_10_steps"] is not None and pp["time_10_steps"] is not None
        )
        closer = both and abs(ph["time_10_steps"] - nominal) < abs(pp["time_10_steps"] - nominal)
        cte = (
            both
            and len(ph["cumulative_tracking_error"]) >= 3
            and ph["cumulative_tracking_error"][2] < pp["cumulative_tracking_error"][2]
        )
        sines = summary.get("measurement_sine", {}).get("robust", {})
        largest = {c: (r.get("max") if r else None) for c, r in sines.items()}
        out["persistent_hinf"] = {
            "ok": bool(both and closer and cte and ph["steps"] >= 10),
            "hinf": {
                "completed": ph["completed"],
                "steps": ph["steps"],
                "fall_reason": ph["fall_reason"],
                "time_10_steps": ph["time_10_steps"],
            },
            "pd": {
                "completed": pp["completed"],
                "steps": pp["steps"],
                "fall_reason": pp["fall_reason"],
                "time_10_steps": pp["time_10_steps"],
            },
            "largest_sine_survived_rad": largest,
            # the same sensors (joint positions only): H-inf output feedback against PD + Luenberger
            "hinf_survives_more_than_pd": bool(
                largest and (largest.get("hinf_output_feedback") or 0.0) > (largest.get("pd_luenberger") or 0.0)
            ),
            "hinf_survives_at_least_pd": bool(
                largest and (largest.get("hinf_output_feedback") or 0.0) >= (largest.get("pd_luenberger") or 0.0)
            ),
            # any sensors: the largest amplitude is an H-infinity design's (state feedback measures velocities too)
            "an_hinf_design_survives_the_largest": bool(
                largest
                and max((largest.get(c) or 0.0) for c in ("hinf_output_feedback", "hinf_state_feedback"))
                >= max((largest.get(c) or 0.0) for c in ("pd_luenberger", "hzd"))
            ),
        }
    return out


def _distinct_count(eigs, rtol: float = 0.02) -> int:
    from ..report.paper import distinct_count

    return distinct_count(eigs, rtol)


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


def _figure_jobs(
    gait, synth: _Syntheses, runs: dict, paper_runs: dict, recovery: dict, runs_dir: Path, diagnosis: dict | None = None
) -> list:
    """``(key, inputs, draw)`` of every figure: ``draw(path)`` writes ``<key>.png``; ``inputs``
    (JSON) is what its digest covers.
    """
    plan = _FigurePlan(gait, synth, runs, runs_dir)
    _riccati_jobs(plan)
    _undisturbed_jobs(plan, paper_runs)
    _imu_jobs(plan)
    _slope_jobs(plan, paper_runs)
    _phase_plane_jobs(plan)
    _persistent_jobs(plan)
    _hinf_vs_pd_jobs(plan)
    _speed_recovery_job(plan, recovery)
    _gain_profile_job(plan)
    _diagnosis_job(plan, diagnosis)
    return plan.jobs


def _lazy(f):
    """Mark ``f`` as a lazy argument of :meth:`_FigurePlan.job`: called when the figure is drawn, not before."""
    f._lazy = True
    return f


class _FigurePlan:
    """The figure jobs being planned, in order, and what they are drawn from."""

    def __init__(self, gait, synth: _Syntheses, runs: dict, runs_dir: Path):
        self.gait = gait
        self.synth = synth
        self.runs = runs
        self.runs_dir = runs_dir
        self.jobs = []

    def job(self, key, inputs, fn, *args, **kw) -> None:
        """Add the job ``key``: ``draw(path)`` calls ``fn(*args, path=path, **kw)``, lazy arguments evaluated then."""
        self.jobs.append(
            (
                key,
                inputs,
                lambda path: fn(
                    *(a() if callable(a) and getattr(a, "_lazy", False) else a for a in args), path=path, **kw
                ),
            )
        )

    def res(self, name, which=None):
        """The result of run ``name`` of ``which`` (default: the robust runs), or None."""
        which = self.runs if which is None else which
        return which[name].result if name in which else None

    def ins(self, *pairs) -> list:
        """The digest inputs of the runs ``(name, which)``."""
        return [_run_inputs(which.get(name), self.runs_dir) for name, which in pairs]

    def state_feedback(self, variant: str):
        """The H-inf state feedback of the ``variant`` design (from the synthesis stage)."""
        return self.synth.get().state_feedback(controller_config("hinf_output_feedback", self.gait, variant))


def _riccati_jobs(plan: _FigurePlan) -> None:
    """Fig. 3: the eigenvalues of P(t), paper and robust designs."""
    from ..report import figures as F

    paper_ric = _lazy(lambda: plan.state_feedback("paper").riccati)
    robust_ric = _lazy(lambda: plan.state_feedback("robust").riccati)
    plan.job(
        "fig03_riccati_eigenvalues",
        plan.synth.digest,
        F.riccati_eigenvalues,
        paper_ric,
        steps=2,
        title="Fig. 3: eigenvalues of P(t) over two steps (paper design)",
    )
    plan.job(
        "fig03b_riccati_eigenvalues_robust",
        plan.synth.digest,
        F.riccati_eigenvalues,
        robust_ric,
        steps=2,
        title="Fig. 3, robust design (blended jump): eigenvalues of P(t) over two steps",
    )


def _undisturbed_jobs(plan: _FigurePlan, paper_runs: dict) -> None:
    """Figs. 4–6: the undisturbed walk from 5 % off the orbit."""
    from ..report import figures as F

    if plan.res("undisturbed") is None:
        return
    plan.job(
        "fig04_phase_plane_undisturbed",
        plan.ins(("undisturbed", plan.runs)),
        F.phase_plane,
        [("H-inf output feedback", plan.res("undisturbed"))],
        plan.gait,
        title="Fig. 4: undisturbed, 5 % off the orbit, 18 steps",
    )
    pair = [("H-inf output feedback", plan.res("undisturbed"))] + (
        [("paper configuration", plan.res("undisturbed", paper_runs))]
        if plan.res("undisturbed", paper_runs) is not None
        else []
    )
    plan.job(
        "fig05_poincare_undisturbed",
        plan.ins(("undisturbed", plan.runs), ("undisturbed", paper_runs)),
        F.poincare_map,
        pair,
        plan.gait,
        title="Fig. 5: Poincaré map at theta = pi/2, undisturbed",
    )
    plan.job(
        "fig06_joints_undisturbed",
        plan.ins(("undisturbed", plan.runs)),
        F.joint_positions,
        plan.res("undisturbed"),
        plan.gait,
        steps=4,
        title="Fig. 6: joint positions, first four steps",
    )


def _imu_jobs(plan: _FigurePlan) -> None:
    """Figs. 8–10: q1 from an IMU with 1 % and 10 % noise."""
    from ..report import figures as F

    if plan.res("imu_1pct") is None:
        return
    plan.job(
        "fig08_phase_plane_imu_1pct",
        plan.ins(("imu_1pct", plan.runs)),
        F.phase_plane,
        [("IMU 1 %", plan.res("imu_1pct"))],
        plan.gait,
        title="Fig. 8: q1 from an IMU, 1 % noise, 8 steps",
    )
    r = plan.res("imu_10pct")
    if r is not None:
        plan.job(
            "fig09_q1_estimate_imu_10pct",
            plan.ins(("imu_10pct", plan.runs)),
            F.q1_estimate,
            r,
            r.measurement[:, 0],
            step=1,
            title="Fig. 9: q1 measured (IMU, 10 %), estimated and true, one step",
        )
        plan.job(
            "fig10_poincare_imu",
            plan.ins(("imu_1pct", plan.runs), ("imu_10pct", plan.runs)),
            F.poincare_map,
            [("IMU 1 %", plan.res("imu_1pct")), ("IMU 10 %", r)],
            plan.gait,
            title="Fig. 10: Poincaré map with IMU noise",
        )


def _slope_jobs(plan: _FigurePlan, paper_runs: dict) -> None:
    """Fig. 12: Poincaré maps on the virtual slopes, robust default and paper configuration."""
    from ..report import figures as F

    labels = (
        ("5 deg once", "slope_5"),
        ("-2 then 10 deg", "slope_m2_10"),
        ("alternating -5/5 deg", "slope_alternating_5"),
    )
    slope_runs = [(lbl, plan.res(n)) for lbl, n in labels if plan.res(n) is not None]
    if slope_runs:
        plan.job(
            "fig12_poincare_slopes",
            plan.ins(*[(n, plan.runs) for _, n in labels]),
            F.poincare_map,
            slope_runs,
            plan.gait,
            title="Fig. 12: Poincaré maps on virtual slopes, 12 steps (robust default)",
        )
    slope_paper = [(lbl, plan.res(n, paper_runs)) for lbl, n in labels if plan.res(n, paper_runs) is not None]
    if slope_paper:
        plan.job(
            "fig12b_poincare_slopes_paper",
            plan.ins(*[(n, paper_runs) for _, n in labels]),
            F.poincare_map,
            slope_paper,
            plan.gait,
            title="Fig. 12, paper configuration: Poincaré maps on virtual slopes",
        )


def _phase_plane_jobs(plan: _FigurePlan) -> None:
    """Figs. 13–15: Coulomb friction, sample times 1 ms and 10 ms."""
    from ..report import figures as F

    if plan.res("friction") is not None:
        plan.job(
            "fig13_phase_plane_friction",
            plan.ins(("friction", plan.runs)),
            F.phase_plane,
            [("Coulomb friction", plan.res("friction"))],
            plan.gait,
            title="Fig. 13: Coulomb friction on the actuated joints",
        )
    if plan.res("sample_1ms") is not None:
        plan.job(
            "fig14_phase_plane_1ms",
            plan.ins(("sample_1ms", plan.runs)),
            F.phase_plane,
            [("1 ms", plan.res("sample_1ms"))],
            plan.gait,
            title="Fig. 14: controller sample time 1 ms",
        )
    if plan.res("sample_10ms") is not None:
        plan.job(
            "fig15_phase_plane_10ms",
            plan.ins(("sample_10ms", plan.runs)),
            F.phase_plane,
            [("10 ms", plan.res("sample_10ms"))],
            plan.gait,
            title="Fig. 15: controller sample time 10 ms",
        )


def _persistent_jobs(plan: _FigurePlan) -> None:
    """Figs. 16–17: the H-inf output feedback under the persistent disturbances."""
    from ..report import figures as F

    if plan.res("persistent_hinf") is None:
        return
    plan.job(
        "fig16_phase_plane_persistent",
        plan.ins(("persistent_hinf", plan.runs)),
        F.phase_plane,
        [("H-inf, persistent disturbances", plan.res("persistent_hinf"))],
        plan.gait,
        title="Fig. 16: persistent disturbances",
    )
    plan.job(
        "fig17_estimation_error_persistent",
        plan.ins(("persistent_hinf", plan.runs)),
        F.estimation_error,
        plan.res("persistent_hinf"),
        which="velocity",
        title="Fig. 17: velocity estimation errors, persistent disturbances",
    )


def _hinf_vs_pd_jobs(plan: _FigurePlan) -> None:
    """Figs. 18–19 and their variant: H-inf against PD under the persistent disturbances."""
    from ..report import figures as F

    names = (("H-inf", "persistent_hinf"), ("PD + Luenberger", "persistent_pd"))
    pair = [(lbl, plan.res(n)) for lbl, n in names if plan.res(n) is not None]
    if pair:
        plan.job(
            "fig18_poincare_hinf_vs_pd",
            plan.ins(*[(n, plan.runs) for _, n in names]),
            F.poincare_map,
            pair,
            plan.gait,
            title="Fig. 18: Poincaré maps, H-inf vs PD, persistent disturbances",
        )
        plan.job(
            "fig19_cumulative_tracking_error",
            plan.ins(*[(n, plan.runs) for _, n in names]),
            F.cumulative_tracking_error,
            pair,
            plan.gait,
            title="Fig. 19: cumulative tracking error, H-inf vs PD",
        )
    names = (("H-inf", "persistent_hinf_partial"), ("PD + Luenberger", "persistent_pd_partial"))
    extra = [(lbl, plan.res(n)) for lbl, n in names if plan.res(n) is not None]
    if len(extra) == 2:
        plan.job(
            "fig18b_poincare_hinf_vs_pd_partial",
            plan.ins(*[(n, plan.runs) for _, n in names]),
            F.poincare_map,
            extra,
            plan.gait,
            title="Fig. 18 variant (5 N at the hip, 5 % velocity-estimate error): H-inf vs PD",
        )
        plan.job(
            "fig19b_cumulative_tracking_error_partial",
            plan.ins(*[(n, plan.runs) for _, n in names]),
            F.cumulative_tracking_error,
            extra,
            plan.gait,
            title="Fig. 19 variant (5 N at the hip, 5 % velocity-estimate error): H-inf vs PD",
        )


def _speed_recovery_job(plan: _FigurePlan, recovery: dict) -> None:
    """The speed recovery after a push and after a slope, per controller."""
    from ..report import figures as F

    labels = {"hinf_output_feedback": "H-inf output feedback", "pd_luenberger": "PD + Luenberger", "hzd": "HZD"}
    panels, used = [], []
    for kind, ptitle in (("push", "after a 10 N s push at mid-step 1"), ("slope", "after one 5° up-slope step")):
        keys = [f"recovery_{kind}_{c}" for c in labels]
        rr = [(labels[c], recovery[k].result) for c, k in zip(labels, keys) if recovery.get(k) is not None]
        used += [(k, recovery) for k in keys]
        if rr:
            panels.append((ptitle, rr))
    if panels:
        plan.job(
            "fig_speed_recovery",
            plan.ins(*used),
            F.speed_recovery,
            panels,
            float(plan.gait.speed),
            title="Speed recovery (robust default configuration of each controller)",
        )


def _gain_profile_job(plan: _FigurePlan) -> None:
    """The gains near the impact, paper and robust designs."""
    from ..report import figures as F
    from .robustness import gain_profile as _profile

    profiles = _lazy(
        lambda: [
            ("paper design (jump F)", _profile(plan.state_feedback("paper"))),
            ("robust design (jump Pi F)", _profile(plan.state_feedback("robust"))),
        ]
    )
    plan.job("fig_gains_near_impact", plan.synth.digest, F.gain_profiles, profiles)


def _diagnosis_job(plan: _FigurePlan, diagnosis: dict | None) -> None:
    """The estimation diagnosis: one figure from all the diagnosis runs."""
    from ..report.diagnosis_figures import figure_estimation

    if diagnosis:
        names = sorted(diagnosis)
        plan.job(
            "fig_estimation_diagnosis",
            plan.ins(*[(n, diagnosis) for n in names]),
            figure_estimation,
            {n: diagnosis[n].result for n in names},
            cases={case: label for case, (label, _) in DIAGNOSIS_CASES.items()},
        )
