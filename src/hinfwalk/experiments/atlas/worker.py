"""What a worker runs (a process of the local pool, or a Dask worker): cases (validated scenario dictionaries) ->
outcome dictionaries.

Per-worker reuse
----------------
* Syntheses: one :class:`~hinfwalk.control.synthesis.Syntheses` per gait,
  kept at module level for the life of the worker process, so a design is
  synthesized (1-3 s) once per worker, not once per task. A synthesis that
  fails is remembered too (its error is returned at once for the next cases).
* Compiled simulator code: ``hinfwalk._casadi.compile_functions`` caches the
  shared libraries on disk by a hash of their C source (``$HINFWALK_CACHE``
  or ``~/.cache/hinfwalk``), so every worker of a machine (and every rerun)
  shares them; point ``HINFWALK_CACHE`` at a shared folder to share them
  across machines. Today the disturbance magnitudes are constants of that
  code, so each new magnitude of a "compiled" family compiles once.

Groups of cases: one simulator, one batch
-----------------------------------------
:func:`evaluate_cases` runs several cases in one task (the driver sends the
coarse scan of a (design, family), its probes, or the points of a basin
together). Each case is built as the runner builds it (``runner.build``),
with one controller per controller spec kept per worker (the controller's
construction, 0.1 s for the H-infinity output feedback, is paid once; the
initial observer estimate a case asks for is recorded and passed as its
initial controller state). Its simulator comes from a per-worker cache
(:data:`MAX_SIMULATORS` most recently used) and is reused whenever
:meth:`hinfwalk.sim.Simulator.accepts` the case's disturbance and sensor
(same structure, other magnitudes: no code generated again); cases that
differ only in those magnitudes, in the initial state or the noise seed are
advanced together in one ``Simulator.run_batch`` call (bit for bit the
single runs), each with its own terrain (the slopes are run-time inputs of
the compiled sample, never compiled in): the slope families batch like the
others. Anything else (the plant, the sample time, the ground's mu, the
contact model, the controller) is part of the cache key: a new simulator.

Engine
------
``payload["engine"] == "vm"`` runs the case in CasADi's virtual machine
(``HINFWALK_NO_COMPILE`` set for the task; the same numbers as the compiled
code, 2-3x slower to simulate but nothing to compile). The plan chooses it
for the families whose magnitude is a constant of the generated code today
(:meth:`hinfwalk.experiments.atlas.plan.Plan.engine`), where compiling a new
library for each magnitude would cost 10-40x the run itself.

Timing
------
Each outcome carries ``task_time`` (the whole task), ``synthesis_time``,
``compile_time`` (time inside ``compile_functions``: C generation, hashing and,
on a cache miss, the C compiler; measured by wrapping the simulator's
reference to it for the duration of the task) and ``sim_time`` (the
simulation loop, ``SimResult.meta["wall_time"]``). The rest of ``task_time``
is building the controller and the symbolic sample function, and metrics.
In a task of several cases, ``task_time``, ``synthesis_time``,
``compile_time`` and ``cpu_time`` are the task's totals divided equally
among its cases (their sums over the rows stay the sweep's totals);
``sim_time`` is the run's own (its share of a batch's wall time); ``batch``
is the number of runs advanced together with it, ``task_runs`` the number of
cases of its task, ``simulator_reused`` whether its simulator existed before.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
import time
import traceback
import weakref
from collections import OrderedDict

import numpy as np

from ..._io import reraise_interrupt
from ..tasks import code_digest

__all__ = ["evaluate_case", "evaluate_cases", "code_version", "warm_up", "MAX_SIMULATORS", "TASK_MODULES"]

#: Simulators kept per worker process (least recently used dropped first).
MAX_SIMULATORS = 6

_CACHES: dict = {}
_SIMULATORS: OrderedDict = OrderedDict()
_CONTROLLERS: OrderedDict = OrderedDict()
_INITIAL_Z: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_FAILED: dict[str, str] = {}
_TIMER = threading.local()
_WRAP_LOCK = threading.Lock()

#: The module that defines the atlas's tasks: with the simulation stack, what a case's outcome depends on
#: (:func:`hinfwalk.experiments.tasks.code_digest`; the rest of ``experiments/atlas/`` builds the case's scenario,
#: which is in its digest itself).
TASK_MODULES = ("experiments/atlas/worker.py",)


def code_version() -> str:
    """The code digest of a case's outcome: :func:`hinfwalk.experiments.tasks.code_digest` of :data:`TASK_MODULES`.

    Returns
    -------
    str
        16 hex digits (the sources of the simulation stack and of this module, and the library versions).
    """
    return code_digest(*TASK_MODULES)


def warm_up(gait: str) -> float:
    """Import the simulation stack and load the gait on this worker (run on every worker at the start of a sweep);
    seconds.

    Parameters
    ----------
    gait : str
        The sweep's gait (a shipped gait's name or a gait file).

    Returns
    -------
    float
        The time it took (s).
    """
    t = time.perf_counter()
    _designs(gait)
    _install_compile_timer()
    return time.perf_counter() - t


def _install_compile_timer() -> bool:
    """Wrap ``hinfwalk.sim.simulator.compile_functions`` once per process to time it (same behaviour)."""
    import hinfwalk.sim.simulator as simmod

    with _WRAP_LOCK:
        fn = getattr(simmod, "compile_functions", None)
        if fn is None:
            return False
        if getattr(fn, "_atlas_timed", False):
            return True

        def timed(*args, _inner=fn, **kwargs):
            t = time.perf_counter()
            try:
                return _inner(*args, **kwargs)
            finally:
                _TIMER.compile = getattr(_TIMER, "compile", 0.0) + time.perf_counter() - t

        timed._atlas_timed = True
        simmod.compile_functions = timed
        return True


@contextlib.contextmanager
def _engine(engine: str):
    """``"vm"``: run the simulator in CasADi's virtual machine for this task (``HINFWALK_NO_COMPILE``; same numbers)."""
    if engine != "vm":
        yield
        return
    old = os.environ.get("HINFWALK_NO_COMPILE")
    os.environ["HINFWALK_NO_COMPILE"] = "1"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("HINFWALK_NO_COMPILE", None)
        else:
            os.environ["HINFWALK_NO_COMPILE"] = old


def _designs(gait: str):
    from ...control.synthesis import Syntheses
    from ..runner import load_gait

    if gait not in _CACHES:
        _CACHES[gait] = Syntheses(load_gait(gait))
    return _CACHES[gait]


def _synthesize(scenario, designs) -> float:
    """Synthesize (or fetch) the design the controller needs; returns the time it took (s)."""
    spec = scenario.controller
    key = f"{scenario.gait}|{spec.model_dump_json()}"
    if key in _FAILED:
        raise RuntimeError(_FAILED[key])
    t = time.perf_counter()
    try:
        designs.design(spec)
    except Exception as exc:  # remembered: the next cases of this design fail at once
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        _FAILED[key] = f"synthesis failed: {type(exc).__name__}: {exc}"
        raise RuntimeError(_FAILED[key]) from None
    return time.perf_counter() - t


def _cpu_seconds() -> tuple[float, float]:
    """CPU time (s) of this process, and of its finished children (the C compiler)."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime


def evaluate_case(payload: dict) -> dict:
    """Run one case; never raises (an exception becomes ``status = "error"``).

    Parameters
    ----------
    payload : dict
        ``{"digest": str, "scenario": dict}``: the validated scenario (model dump).

    Returns
    -------
    dict
        ``digest``, ``survived`` (N steps completed), ``status`` ("completed",
        "fall", "t_max" or "error"), ``steps``, ``fall_reason``,
        ``max_poincare_deviation`` and ``final_poincare_deviation`` (rad/s),
        ``time_10_steps`` and ``end_time`` (simulated s), ``min_normal_force`` (N),
        ``max_friction_ratio``, ``max_torque`` (N m), ``task_time``,
        ``synthesis_time``, ``compile_time``, ``sim_time`` (wall s), ``cpu_time``
        (CPU s of the worker and of the compiler it ran: independent of the
        machine's other load), ``compiled`` (the C compiler ran: new code),
        ``worker``, ``engine``, ``code_version``.
    """
    t0 = time.perf_counter()
    c0 = _cpu_seconds()
    _TIMER.compile = 0.0
    timed = _install_compile_timer()
    out = {
        "digest": payload.get("digest"),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "code_version": code_version(),
        "engine": payload.get("engine", "c"),
    }
    synth = 0.0
    try:
        from ..runner import run_scenario
        from ..schema import scenario_from_dict

        sc = scenario_from_dict(payload["scenario"], source="atlas case")
        designs = _designs(sc.gait)
        synth = _synthesize(sc, designs)
        with _engine(out["engine"]):
            run = run_scenario(sc, designs)
        out.update(_outcome(sc, run.result, run.metrics))
    except Exception as exc:
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        out.update(_error(exc))
    out["synthesis_time"] = synth
    out["compile_time"] = float(_TIMER.compile) if timed else None
    out["task_time"] = time.perf_counter() - t0
    c1 = _cpu_seconds()
    out["cpu_time"] = (c1[0] - c0[0]) + (c1[1] - c0[1])
    out["compiled"] = c1[1] - c0[1] > 0.01  # the C compiler ran: a cache miss of compile_functions
    out.update(batch=1, task_runs=1, simulator_reused=False)
    return out


def _outcome(sc, res, m: dict) -> dict:
    """The outcome fields of a finished run (``m``: its ``run_metrics``)."""
    return dict(
        survived=res.status == "completed" and res.steps >= sc.steps,
        status=res.status,
        steps=int(res.steps),
        fall_reason=res.fall_reason
        if res.status != "t_max"
        else (res.fall_reason or f"time limit reached after {res.steps} steps"),
        max_poincare_deviation=m["max_poincare_deviation"],
        final_poincare_deviation=m["final_poincare_deviation"],
        time_10_steps=m["time_10_steps"],
        end_time=float(res.end_time),
        min_normal_force=_finite(m["min_normal_force"]),
        max_friction_ratio=_finite(m["max_friction_ratio"]),
        max_torque=m["max_torque"],
        sim_time=float(res.meta.get("wall_time", float("nan"))),
    )


def _error(exc: Exception) -> dict:
    return dict(
        survived=False,
        status="error",
        steps=0,
        fall_reason=f"error: {type(exc).__name__}: {exc}"[:500],
        max_poincare_deviation=None,
        final_poincare_deviation=None,
        time_10_steps=None,
        end_time=0.0,
        min_normal_force=None,
        max_friction_ratio=None,
        max_torque=None,
        sim_time=0.0,
        traceback=traceback.format_exc()[-2000:],
    )


# ---- several cases in one task ------------------------------------------------------------------------


def _shared_controllers(requests: list):
    """A controller builder for ``runner.build``: one controller per (gait, controller spec) per worker, built once.

    Answers from :data:`_CONTROLLERS` (built by the runner's ``build_controller``
    on a miss) and records the ``initial_estimate`` each call asks for in
    ``requests`` (a case's initial observer state, passed to the simulator as
    its ``z0``).
    """
    from ...control.registry import build_controller

    def shared(gait, config, designs, initial_estimate=None):
        key = (id(gait), type(config).__name__, config.model_dump_json())
        ctrl = _CONTROLLERS.get(key)
        if ctrl is None:
            ctrl = _CONTROLLERS[key] = build_controller(gait, config, designs, initial_estimate=initial_estimate)
            while len(_CONTROLLERS) > 4 * MAX_SIMULATORS:
                _CONTROLLERS.popitem(last=False)
        _CONTROLLERS.move_to_end(key)
        requests.append(None if initial_estimate is None else np.asarray(initial_estimate, dtype=float))
        return ctrl

    return shared


def _initial_z(ctrl, estimate):
    """The controller state a controller built with ``initial_estimate = estimate`` starts from, or None (the simulator
    computes it).

    Only an observer-based controller's initial state depends on the
    estimate (``ObserverBasedController.initial_state``: the estimate, a zero
    phase clock and the blend state of the estimate; the first measurement
    is not used): it is computed here, once per controller and estimate (the
    blend state costs about 3 ms), and passed as the run's ``z0``. The
    controllers the registry builds for the other types ignore
    the estimate (None: their initial state comes from the first measurement).
    """
    from ...control.observer import ObserverBasedController

    if estimate is None or not isinstance(ctrl, ObserverBasedController):
        return None
    if type(ctrl).initial_state is not ObserverBasedController.initial_state:  # pragma: no cover - a new subclass
        raise TypeError(
            f"{type(ctrl).__name__} overrides initial_state: its initial state cannot be derived from the estimate here"
        )
    estimate = np.asarray(estimate, dtype=float).reshape(ctrl.initial_estimate.shape)
    known = _INITIAL_Z.setdefault(ctrl, {})  # keyed by the controller object itself (weakly): never by a reusable id
    z = known.get(estimate.tobytes())
    if z is None:
        z = known[estimate.tobytes()] = np.asarray(ctrl.initial_state(0.0, None, estimate=estimate), dtype=float)
        if len(known) > 256:
            known.pop(next(iter(known)))
    return z.copy()


#: Scenario keys a cached simulator does not depend on: descriptive keys, the run's length and seed, the two
#: initial-condition keys a run takes (q0, dq0 and the observer's estimate), the disturbance and the sensor
#: (checked by ``Simulator.accepts``: same structure, other magnitudes) and the slopes (set before the run).
_PER_RUN = {
    "name": None,
    "title": None,
    "description": None,
    "paper": None,
    "claim": None,
    "steps": None,
    "seed": None,
    "disturbances": None,
    "sensor": None,
    "initial": ("deviation", "velocity_estimate_error"),
    "terrain": ("slopes_deg", "repeat"),
}


def _simulator_key(sc, engine: str, options) -> str:
    """Everything of a case a simulator is built from, but for its controller object, disturbance, sensor and terrain
    (:data:`_PER_RUN`).

    Any other scenario key (present or added to the schema later) is part of the key: a new simulator.
    """
    from dataclasses import asdict

    dump = sc.model_dump(mode="json")
    kept = {}
    for k, v in dump.items():
        drop = _PER_RUN.get(k, ())
        if drop is None:
            continue
        kept[k] = {kk: vv for kk, vv in v.items() if kk not in drop} if drop and isinstance(v, dict) else v
    return json.dumps([engine, kept, asdict(options)], sort_keys=True, default=str)


def _simulator(sc, engine: str, ctrl, sensor, dist, terrain, designs):
    """A cached simulator that accepts this case's disturbance and sensor, or a new one; (simulator, reused)."""
    from ...sim import NoDisturbance, Simulator
    from ..runner import plant_model, scenario_options

    options = scenario_options(sc)
    key = _simulator_key(sc, engine, options)
    d = dist if dist is not None else NoDisturbance()
    for k, sim in reversed(_SIMULATORS.items()):
        if (
            k[0] == key
            and sim.controller is ctrl
            and sim.sensor.measures_velocities == sensor.measures_velocities
            and sim.accepts(disturbance=d, sensor=sensor)
        ):
            _SIMULATORS.move_to_end(k)
            return sim, True
    with _engine(engine):
        sim = Simulator(
            plant_model(sc, designs.gait),
            ctrl,
            sample_time=sc.sample_time,
            sensor=sensor,
            disturbance=dist,
            terrain=terrain,
            options=options,
            mode=sc.mode,
        )
    _SIMULATORS[(key, id(sim))] = sim
    while len(_SIMULATORS) > MAX_SIMULATORS:
        _SIMULATORS.popitem(last=False)
    return sim, False


def evaluate_cases(payload: dict) -> list[dict]:
    """Run several cases in one task (module docstring); never raises.

    Parameters
    ----------
    payload : dict
        ``{"cases": [{"digest": str, "scenario": dict}, ...], "engine": "c" or "vm"}``.

    Returns
    -------
    list of dict
        One outcome per case, in order, with the fields of
        :func:`evaluate_case` (times shared as the module docstring says)
        and ``batch``, ``task_runs``, ``simulator_reused``.
    """
    t0 = time.perf_counter()
    c0 = _cpu_seconds()
    _TIMER.compile = 0.0
    timed = _install_compile_timer()
    engine = payload.get("engine", "c")
    items = payload["cases"]
    n = len(items)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    outs = [
        {
            "digest": it.get("digest"),
            "worker": worker,
            "code_version": code_version(),
            "engine": engine,
            "batch": 1,
            "task_runs": n,
            "simulator_reused": False,
        }
        for it in items
    ]
    synth = 0.0
    from ...sim.metrics import run_metrics
    from ..runner import build, run_scenario
    from ..schema import scenario_from_dict

    groups: dict = {}  # (simulator id, steps) -> [(index, scenario, case parts)]
    sims: dict = {}
    for i, it in enumerate(items):
        try:
            sc = scenario_from_dict(it["scenario"], source="atlas case")
            designs = _designs(sc.gait)
            ts = time.perf_counter()
            _synthesize(sc, designs)
            synth += time.perf_counter() - ts
            if sc.engine != "rigid":  # another simulator (MuJoCo): the runner's path, one case at a time
                with _engine(engine):
                    run = run_scenario(sc, designs)
                outs[i].update(_outcome(sc, run.result, run.metrics))
                continue
            requests: list = []
            ctrl, sensor, dist, terrain, q0, dq0 = build(sc, designs, controller_builder=_shared_controllers(requests))
            z0 = _initial_z(ctrl, requests[-1] if requests else None)
            sim, reused = _simulator(sc, engine, ctrl, sensor, dist, terrain, designs)
            outs[i]["simulator_reused"] = reused or id(sim) in sims
            sims[id(sim)] = sim
            groups.setdefault((id(sim), sc.steps), []).append((i, sc, (sensor, dist, terrain, q0, dq0, z0)))
        except Exception as exc:
            reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
            outs[i].update(_error(exc))

    for (sid, steps), members in groups.items():
        sim = sims[sid]
        t_max = 3.0 * steps + 2.0  # as run_scenario
        results = None
        if len(members) > 1:
            try:
                results = _run_batch(sim, members, steps, t_max)
            except (
                Exception
            ) as exc:  # a batch that cannot run (it should not happen): each case on its own, errors per case
                reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
                results = None
        for k, (i, sc, parts) in enumerate(members):
            try:
                res = results[k] if results is not None else _run_one(sim, sc, parts, steps, t_max)
                outs[i].update(_outcome(sc, res, run_metrics(res, _designs(sc.gait).gait)))
                outs[i]["batch"] = len(members) if results is not None else 1
            except Exception as exc:
                reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
                outs[i].update(_error(exc))

    c1 = _cpu_seconds()
    wall = time.perf_counter() - t0
    compiled = c1[1] - c0[1] > 0.01
    share = dict(
        task_time=wall / n,
        synthesis_time=synth / n,
        compile_time=(float(_TIMER.compile) / n) if timed else None,
        cpu_time=((c1[0] - c0[0]) + (c1[1] - c0[1])) / n,
        compiled=compiled,
    )
    for o in outs:
        o.update(share)
    return outs


def _run_one(sim, sc, parts, steps, t_max):
    sensor, dist, terrain, q0, dq0, z0 = parts
    from ...sim import NoDisturbance

    return sim.run(
        q0,
        dq0,
        steps=steps,
        seed=sc.seed,
        t_max=t_max,
        z0=z0,
        disturbance=dist if dist is not None else NoDisturbance(),
        sensor=sensor,
        terrain=terrain,  # a run-time input (the slopes enter the compiled sample as numbers)
    )


def _run_batch(sim, members, steps, t_max):
    from ...sim import NoDisturbance

    parts = [p for _, _, p in members]
    z0s = [p[5] for p in parts]
    z0 = None if any(z is None for z in z0s) else np.array(z0s)  # all None (not an observer) or all given
    return sim.run_batch(
        np.array([p[3] for p in parts]),
        np.array([p[4] for p in parts]),
        steps=steps,
        t_max=t_max,
        seeds=[sc.seed for _, sc, _ in members],
        z0=z0,
        disturbances=[p[1] if p[1] is not None else NoDisturbance() for p in parts],
        sensors=[p[0] for p in parts],
        terrains=[p[2] for p in parts],  # each run its own slopes: the slope families batch too
    )


def _finite(v):
    import math

    return float(v) if v is not None and math.isfinite(v) else None
