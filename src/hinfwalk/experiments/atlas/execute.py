"""Running a plan on an executor (:mod:`hinfwalk.experiments.tasks`): the stdlib process pool by default, Dask on
request.

The driver (this process) holds the search state machines
(:class:`~hinfwalk.experiments.atlas.plan.Search`). What a search asks for at
once (the coarse scan of a (design, family), its probes) and the points of a
basin of one design go to the workers together, as tasks of at most the
spec's ``batch_size`` cases (:func:`hinfwalk.experiments.atlas.worker.evaluate_cases`,
which shares one simulator among them and advances those that differ only
in run-time magnitudes or initial conditions in one ``run_batch`` call); a
bisection step is a task of one case. When a task's results arrive they are
written to one Parquet partition at once (its rows), then the searches that
wait for them ask for their next magnitudes. The driver talks to the
executor contract only (submit with a priority and a preferred worker,
completed handles): it does not know whether a process pool or a Dask
cluster runs the tasks.

Executors (:func:`hinfwalk.experiments.tasks.open_executor`)
-------------------------------------------------------------
* Default: the stdlib process pool (:class:`~hinfwalk.experiments.tasks.LocalPool`),
  one worker process per core (``workers`` to choose); its workers exit when
  this process dies, also on ``kill -9``.
* ``scheduler="local"``: an embedded ``distributed.LocalCluster`` (single-threaded
  worker processes, glibc's memory trimming kept).
* ``scheduler="tcp://host:8786"`` (or ``$DASK_SCHEDULER_ADDRESS``): an existing
  cluster. Start it with::

      dask scheduler                                  # on one machine; prints tcp://HOST:8786
      dask worker tcp://HOST:8786 --nworkers 2 --nthreads 1   # on each machine (hinfwalk installed)

  Each machine compiles the simulator code into its own cache
  (``~/.cache/hinfwalk``) unless ``HINFWALK_CACHE`` points at a shared
  folder for the workers. Before any work the scheduler must answer within
  ``timeout`` seconds, have at least one worker, and every worker must run
  the same hinfwalk code as this process (same code version), else
  :class:`AtlasError`.

Design baselines go first: a design's other cases wait until its undisturbed
run is done, so that two workers do not synthesize and compile the same
design at the same moment. Then a design's tasks prefer the worker that ran
its last case (the executor's worker hint: on Dask ``workers=[that worker],
allow_other_workers=True``, work stealing still moves them to an idle worker;
the process pool gives each task to the next free worker), which holds its
synthesis, its controller and its simulators.
"""

from __future__ import annotations

import os
import sys
import time
import uuid
from collections import defaultdict, deque
from collections.abc import Callable

from ..._io import reraise_interrupt
from ..tasks import Executor, Handle
from .plan import Case, Plan, Search
from .store import RunStore, jsonable_value
from .worker import evaluate_cases

__all__ = ["AtlasError", "Driver", "make_reporter"]


class AtlasError(RuntimeError):
    """The sweep cannot run (scheduler unreachable, no workers, output folder busy, ...)."""


# ---- progress -----------------------------------------------------------------------------------------


class _Reporter:
    def start(self, desc: str, total: int): ...
    def update(self, done: int, total: int): ...
    def search_done(self, search: Search): ...
    def basin_done(self, basin: str, design: str, rows: list[dict]): ...
    def close(self): ...


class _Lines(_Reporter):
    """A plain line per finished (design, family) and basin (logs, pipes, CI)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout

    def _print(self, text: str):
        print(text, file=self.stream, flush=True)

    def start(self, desc, total):
        self._print(f"atlas: {desc}; up to {total} cases")

    def search_done(self, s):
        self._print(describe_search(s))

    def basin_done(self, basin, design, rows):
        ok = sum(1 for r in rows if r["survived"])
        self._print(f"basin {basin} x {design}: {ok}/{len(rows)} points survived")


class _Bar(_Reporter):
    """A Rich progress bar over cases, with the finished pairs printed above it."""

    def __init__(self):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.console = Console(stderr=True)
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=self.console,
            transient=False,
        )
        self.task = None

    def start(self, desc, total):
        self.progress.start()
        self.console.print(f"atlas: {desc}")
        self.task = self.progress.add_task("cases", total=total)

    def update(self, done, total):
        self.progress.update(self.task, completed=done, total=total)

    def search_done(self, s):
        self.progress.console.print(describe_search(s), markup=False, highlight=False)

    def basin_done(self, basin, design, rows):
        ok = sum(1 for r in rows if r["survived"])
        self.progress.console.print(
            f"basin {basin} x {design}: {ok}/{len(rows)} points survived", markup=False, highlight=False
        )

    def close(self):
        self.progress.stop()


class _Callback(_Reporter):
    def __init__(self, fn):
        self.fn = fn

    def start(self, desc, total):
        self.fn({"event": "start", "description": desc, "total": total})

    def update(self, done, total):
        self.fn({"event": "progress", "done": done, "total": total})

    def search_done(self, s):
        self.fn({"event": "search_done", **s.result()})

    def basin_done(self, basin, design, rows):
        self.fn(
            {
                "event": "basin_done",
                "basin": basin,
                "design": design,
                "points": len(rows),
                "survived": sum(1 for r in rows if r["survived"]),
            }
        )


def make_reporter(progress) -> _Reporter:
    """``"auto"`` (a bar on a terminal, lines otherwise), ``"bar"``, ``"lines"``, ``None``/``"none"``,
    or a callable(event dict).

    Parameters
    ----------
    progress : str, None, False or callable
        One of the above (``False`` is ``"none"``).

    Returns
    -------
    _Reporter
        The progress reporter of a sweep.

    Raises
    ------
    ValueError
        If ``progress`` is none of the above.
    """
    if callable(progress):
        return _Callback(progress)
    if progress in (None, False, "none"):
        return _Reporter()
    if progress == "auto":
        progress = "bar" if sys.stderr.isatty() else "lines"
    if progress == "bar":
        return _Bar()
    if progress == "lines":
        return _Lines()
    raise ValueError(f"progress must be 'auto', 'bar', 'lines', 'none' or a callable; got {progress!r}")


def describe_search(s: Search) -> str:
    r = s.result()
    u = f" {r['unit']}" if r["unit"] else ""
    head = f"{r['design']} x {r['family']}: "
    if s.skipped:
        return head + f"skipped ({s.note})"
    if r["max_magnitude"] is None:
        return head + f"falls at the safe end ({r['fall_reason']}); {r['evaluations']} runs"
    if r["capped"]:
        sign = ">=" if r["direction"] == "max" else "<="
        return (
            head + f"{sign} {r['max_magnitude']:g}{u} (the far end of the interval survives); {r['evaluations']} runs"
        )
    word = "largest" if r["direction"] == "max" else "smallest"
    again = (
        f" (survives again at {', '.join(f'{m:g}' for m in r['survived_beyond'])}{u})"
        if r.get("survived_beyond")
        else ""
    )
    return (
        head + f"{word} survived {r['max_magnitude']:g}{u}, "
        f"fails at {r['first_failure']:g}{u}{again}: {r['fall_reason']}; {r['evaluations']} runs"
    )


# ---- the driver -------------------------------------------------------------------------------------


class Driver:
    """Runs a plan's cases on an executor, feeding the searches and writing each result at once.

    Parameters
    ----------
    plan : Plan
        The sweep's plan.
    store : RunStore
        Loaded (resume) before the driver starts.
    executor : hinfwalk.experiments.tasks.Executor
        Where the tasks run (the executor contract only).
    reporter : _Reporter
        Progress.
    """

    def __init__(self, plan: Plan, store: RunStore, executor: Executor, reporter: _Reporter):
        self.plan, self.store, self.executor, self.rep = plan, store, executor, reporter
        self.load_at_start = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
        self.results: dict[str, dict] = {d: _outcome_of_row(r) for d, r in store.by_digest.items()}
        self.waiting: dict[str, list] = {}
        self.deferred: dict[str, list[list]] = defaultdict(
            list
        )  # design -> groups of (case, cb) waiting for its baseline
        self.ready_designs: set[str] = set()
        self.ready: deque = deque()
        self.alias_rows: list[dict] = []
        self.tasks: dict[str, list[str]] = {}  # task key -> digests of its cases
        self.batch_size = int(plan.spec.batch_size)
        self.home: dict[str, str] = {}  # design -> the worker that ran its last case
        self.executed: list[dict] = []
        self.n_rows = 0
        self.basin_rows: dict[tuple[str, str], list[dict]] = defaultdict(list)
        self.basin_expected: dict[tuple[str, str], int] = defaultdict(int)
        for c in plan.basins:
            self.basin_expected[(c.family, c.design)] += 1

    # -- requests ------------------------------------------------------------------------------
    def want(self, case: Case, cb: Callable[[Case, dict], None]) -> None:
        """Ask for one case (``cb(case, outcome)`` when its outcome is known).

        Parameters
        ----------
        case : Case
            The case to run (or to take from the store, or from a run of the same scenario).
        cb : callable
            ``cb(case, outcome)``, called once the outcome (a dict) is known.
        """
        self.want_many([(case, cb)])

    def want_many(self, items: list[tuple[Case, Callable[[Case, dict], None]]]) -> None:
        """Ask for several cases; those neither known nor in flight go to the workers together
        (tasks of <= batch_size cases).

        A case whose design's baseline has not finished yet is held until it has.

        Parameters
        ----------
        items : list of (Case, callable)
            The cases and their callbacks (as for :meth:`want`).
        """
        new: dict[str, list] = {}  # digest -> its requests, in order (the same scenario twice is one run)
        held: dict[str, list] = defaultdict(list)
        for case, cb in items:
            d = case.digest
            if d in self.results:
                self.ready.append((case, self.results[d], cb))
                if case.row_key not in self.store.row_keys:
                    self.alias_rows.append(self._row(case, self.results[d], reused=True))
            elif d in self.waiting:
                self.waiting[d].append((case, cb))
            elif case.kind != "baseline" and case.design not in self.ready_designs:
                held[case.design].append((case, cb))
            else:
                new.setdefault(d, []).append((case, cb))
        for design, group in held.items():
            self.deferred[design].append(group)
        by_engine: dict[tuple, list] = defaultdict(list)
        for requests in new.values():
            first = requests[0][0]
            by_engine[(self.plan.engine(first), first.kind)].append(requests)
        for (engine, kind), groups in by_engine.items():
            for k in range(0, len(groups), self.batch_size):
                self._submit(groups[k : k + self.batch_size], engine, kind)

    def _submit(self, groups: list[list], engine: str, kind: str) -> None:
        """One task for the cases of ``groups`` (one list of requests per distinct case)."""
        cases = [g[0][0] for g in groups]
        for g in groups:
            self.waiting[g[0][0].digest] = list(g)
        priority = {"baseline": 3, "search": 1, "probe": 1, "basin": 0}[kind]
        payload = {"engine": engine, "cases": [{"digest": c.digest, "scenario": c.scenario} for c in cases]}
        key = f"atlas-{cases[0].digest}-{len(cases)}-{uuid.uuid4().hex[:8]}"
        handle = self.executor.submit(
            evaluate_cases, payload, key=key, priority=priority, retries=1, worker=self.home.get(cases[0].design)
        )
        self.tasks[handle.key] = [c.digest for c in cases]

    def _baseline_done(self, case: Case, outcome: dict) -> None:
        self.ready_designs.add(case.design)
        for group in self.deferred.pop(case.design, []):
            self.want_many(group)

    def _advance(self, s: Search) -> None:
        items = [
            (self.plan.search_case(s, kind, m), lambda c, o, s=s, m=m: self._fed(s, m, o)) for kind, m in s.requests()
        ]
        if items:
            self.want_many(items)
        if s.done and not getattr(s, "_reported", False):
            s._reported = True
            self.rep.search_done(s)

    def _fed(self, s: Search, m: float, outcome: dict) -> None:
        s.feed(m, outcome)
        self._advance(s)

    def _basin(self, case: Case, outcome: dict) -> None:
        key = (case.family, case.design)
        self.basin_rows[key].append({**outcome, "x": case.x, "y": case.y})
        if len(self.basin_rows[key]) == self.basin_expected[key]:
            self.rep.basin_done(case.family, case.design, self.basin_rows[key])

    # -- rows ----------------------------------------------------------------------------------------
    def _row(self, case: Case, o: dict, *, reused: bool) -> dict:
        import json

        fam = case.family if case.kind in ("search", "probe") else None
        from .families import FAMILIES

        return {
            "row_key": case.row_key,
            "case_digest": case.digest,
            "spec": self.plan.spec.name,
            "kind": case.kind,
            "design": case.design,
            "family": case.family,
            "magnitude": case.magnitude,
            "unit": FAMILIES[fam].unit if fam else None,
            "x": jsonable_value(case.x),
            "y": jsonable_value(case.y),
            "survived": bool(o.get("survived")),
            "status": o.get("status"),
            "steps": o.get("steps"),
            "steps_required": case.scenario["steps"],
            "fall_reason": o.get("fall_reason"),
            "max_poincare_deviation": o.get("max_poincare_deviation"),
            "final_poincare_deviation": o.get("final_poincare_deviation"),
            "time_10_steps": o.get("time_10_steps"),
            "end_time": o.get("end_time"),
            "min_normal_force": o.get("min_normal_force"),
            "max_friction_ratio": o.get("max_friction_ratio"),
            "max_torque": o.get("max_torque"),
            "task_time": None if reused else o.get("task_time"),
            "synthesis_time": None if reused else o.get("synthesis_time"),
            "compile_time": None if reused else o.get("compile_time"),
            "sim_time": None if reused else o.get("sim_time"),
            "cpu_time": None if reused else o.get("cpu_time"),
            "compiled": None if reused else o.get("compiled"),
            "batch": None if reused else o.get("batch"),
            "task_runs": None if reused else o.get("task_runs"),
            "simulator_reused": None if reused else o.get("simulator_reused"),
            "worker": o.get("worker"),
            "engine": o.get("engine"),
            "code_version": o.get("code_version"),
            "reused": reused,
            "scenario": json.dumps(case.scenario, sort_keys=True),
        }

    # -- the loop ------------------------------------------------------------------------------------
    def _remaining_upper(self) -> int:
        pending = sum(len(v) for v in self.waiting.values()) + sum(len(g) for v in self.deferred.values() for g in v)
        return pending + sum(max(0, s.max_evaluations() - len(s.requested)) for s in self.plan.searches if not s.done)

    def _drain(self) -> None:
        while self.ready:
            case, outcome, cb = self.ready.popleft()
            self.n_rows += 1
            if case.kind == "baseline":
                self._baseline_done(case, outcome)
            cb(case, outcome)
        if self.alias_rows:
            self.store.append(self.alias_rows)
            self.alias_rows = []
        self.rep.update(self.n_rows, self.n_rows + self._remaining_upper())

    def _complete(self, handle: Handle) -> None:
        digests = self.tasks.pop(handle.key)
        try:
            outcomes = handle.result()
            if len(outcomes) != len(digests):
                raise RuntimeError(f"{len(outcomes)} outcomes for {len(digests)} cases")
        except Exception as exc:  # the task itself failed (a worker died twice, ...)
            reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
            reason = f"error: task failed: {type(exc).__name__}: {exc}"[:500]
            outcomes = [
                {"digest": d, "survived": False, "status": "error", "steps": 0, "fall_reason": reason} for d in digests
            ]
        rows, ready = [], []
        for d, outcome in zip(digests, outcomes):
            waiters = self.waiting.pop(d)
            if handle.worker:
                self.home[waiters[0][0].design] = handle.worker
            rows += [self._row(c, outcome, reused=i > 0) for i, (c, _) in enumerate(waiters)]
            self.results[d] = outcome
            self.executed.append(outcome)
            ready += [(c, outcome, cb) for c, cb in waiters]
        self.store.append(rows)  # one atomic partition per finished task
        self.ready.extend(ready)

    def run(self, desc: str) -> None:
        """Run every case of the plan (blocking).

        Parameters
        ----------
        desc : str
            What the progress reporter shows.
        """
        self.rep.start(desc, self.plan.n_cases_upper())
        for case in self.plan.baselines.values():
            self.want(case, lambda c, o: None)
        for s in self.plan.searches:
            self._advance(s)
        basins: dict[tuple[str, str], list] = defaultdict(list)
        for case in self.plan.basins:
            basins[(case.family, case.design)].append((case, self._basin))
        for group in basins.values():
            self.want_many(group)
        self._drain()
        for handle in self.executor.as_completed():  # tasks submitted on the way are included
            self._complete(handle)
            self._drain()
        for groups in list(self.deferred.values()):  # only if a baseline never finished (cannot happen)
            for group in groups:
                self.want_many(group)


def _outcome_of_row(r: dict) -> dict:
    keys = (
        "survived",
        "status",
        "steps",
        "fall_reason",
        "max_poincare_deviation",
        "final_poincare_deviation",
        "time_10_steps",
        "end_time",
        "min_normal_force",
        "max_friction_ratio",
        "max_torque",
        "worker",
        "engine",
        "code_version",
        "task_time",
        "synthesis_time",
        "compile_time",
        "sim_time",
        "cpu_time",
        "compiled",
        "batch",
        "task_runs",
        "simulator_reused",
    )
    return {k: r.get(k) for k in keys} | {"digest": r["case_digest"]}


def timing_summary(outcomes: list[dict], wall: float, n_workers: int) -> dict:
    """Aggregates of the runs executed in this sweep: runs/s, real-time factor, compile vs simulation per task,
    batching.

    ``runs_per_second`` and ``real_time_factor`` (simulated seconds per wall
    second) are the sweep's, executor start included; ``cpu_bound_*`` are
    what the tasks' CPU time gives on ``n_workers`` idle cores (the machine's
    other load excluded).
    """
    import statistics

    def col(k):
        return [float(o[k]) for o in outcomes if o.get(k) is not None]

    task, comp, sim, syn, simulated, cpu = (
        col("task_time"),
        col("compile_time"),
        col("sim_time"),
        col("synthesis_time"),
        col("end_time"),
        col("cpu_time"),
    )
    n = len(outcomes)
    tot = sum(task)
    share = [1.0 / o["task_runs"] if o.get("task_runs") else 1.0 for o in outcomes]  # each run's share of its task
    batched = [int(o["batch"]) for o in outcomes if (o.get("batch") or 1) > 1]
    out = {
        "runs": n,
        "wall_time": wall,
        "workers": n_workers,
        "runs_per_second": n / wall if wall > 0 else None,
        "runs_per_second_per_worker": n / wall / n_workers if wall > 0 and n_workers else None,
        "simulated_time": sum(simulated),
        "real_time_factor": sum(simulated) / wall if wall > 0 else None,
        "worker_busy_fraction": tot / (wall * n_workers) if wall > 0 and n_workers else None,
        "task_time_total": tot,
        "compile_time_total": sum(comp),
        "sim_time_total": sum(sim),
        "synthesis_time_total": sum(syn),
        "other_time_total": tot - sum(comp) - sum(sim) - sum(syn),
        "task_time_mean": tot / n if n else None,
        "task_time_median": statistics.median(task) if task else None,
        "compile_time_mean": sum(comp) / n if n else None,
        "sim_time_mean": sum(sim) / n if n else None,
        "synthesis_time_mean": sum(syn) / n if n else None,
        "compile_fraction": sum(comp) / tot if tot else None,
        "sim_fraction": sum(sim) / tot if tot else None,
        "tasks": round(sum(share)),
        "tasks_with_compilation": round(sum(w for w, o in zip(share, outcomes) if o.get("compiled"))),
        "batched_runs": len(batched),
        "mean_batch": sum(batched) / len(batched) if batched else None,
        "simulator_reuse_fraction": sum(1 for o in outcomes if o.get("simulator_reused")) / n if n else None,
        "errors": sum(1 for o in outcomes if o.get("status") == "error"),
        "cpu_time_total": sum(cpu),
        "cpu_time_mean": sum(cpu) / n if n else None,
        # what the sweep's tasks would take on n_workers idle cores (the machine's other load excluded)
        "cpu_bound_wall_time": sum(cpu) / n_workers if n_workers else None,
        "cpu_bound_runs_per_second": n * n_workers / sum(cpu) if cpu and sum(cpu) > 0 else None,
        "cpu_bound_real_time_factor": sum(simulated) * n_workers / sum(cpu) if cpu and sum(cpu) > 0 else None,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
    return out


def now() -> float:
    return time.perf_counter()
