"""``run_atlas`` and ``show_atlas``: the public entry points of the robustness atlas."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..._io import atomic_write_json, atomic_write_text, pid_alive, reraise_interrupt
from ..tasks import ExecutorError, check_workers, open_executor
from .execute import AtlasError, Driver, make_reporter, timing_summary
from .families import FAMILIES
from .plan import make_plan
from .spec import AtlasSpec, load_spec, slug
from .store import BASIN_SCHEMA, MAX_SCHEMA, RunStore, read_table, write_table
from .worker import TASK_MODULES, code_version, warm_up

__all__ = ["run_atlas", "show_atlas", "AtlasResult"]


@dataclass
class AtlasResult:
    """What :func:`run_atlas` did.

    Attributes
    ----------
    out : Path
        The output folder.
    max_magnitude : list of dict
        One row per (design, family) (the columns of ``max_magnitude.parquet``).
    basins : list of dict
        One row per basin point and design.
    executed : int
        Runs simulated by this invocation.
    reused_rows : int
        Rows satisfied by earlier runs (resume, or cases with identical scenarios).
    wall_time : float
        Seconds of the sweep (cluster start to the last result).
    timing : dict
        Runs/s, real-time factor, compile vs simulation time (see ``atlas.json``).
    files : dict
        Written files by role.
    """

    out: Path
    max_magnitude: list[dict]
    basins: list[dict]
    executed: int
    reused_rows: int
    wall_time: float
    timing: dict
    files: dict = field(default_factory=dict)


class _Lock:
    """``OUT/.atlas.lock`` with this process's pid: one sweep per output folder at a time
    (a stale lock is taken over).
    """

    def __init__(self, folder: Path):
        self.path = folder / ".atlas.lock"

    def __enter__(self):
        if self.path.exists():
            try:
                pid = int(self.path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and pid != os.getpid() and pid_alive(pid):
                raise AtlasError(f"out: another atlas sweep (pid {pid}) is writing to {self.path.parent}")
        atomic_write_text(self.path, f"{os.getpid()}\n")
        return self

    def __exit__(self, *exc):
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def _check_out(out: Path) -> None:
    """AtlasError (naming ``out``) if the output folder cannot be created or written."""
    if out.is_symlink() and not out.exists():
        raise AtlasError(
            f"out: {out} is a symbolic link to {os.readlink(out)!r}, which does not exist; remove the link or give "
            "another folder"
        )
    if out.exists() and not out.is_dir():
        raise AtlasError(f"out: {out} is a file, not a folder")
    p = out.absolute()
    while not p.exists():
        if p.is_symlink():
            raise AtlasError(f"out: {p} is a symbolic link to {os.readlink(p)!r}, which does not exist")
        p = p.parent
    if not p.is_dir():
        raise AtlasError(f"out: {p} is a file, not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise AtlasError(f"out: {p} is not writable")


def run_atlas(
    spec: str | os.PathLike | AtlasSpec,
    out: str | os.PathLike,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress="auto",
    figures: bool = True,
    connect_timeout: float = 10.0,
) -> AtlasResult:
    """Run a robustness atlas (on the local process pool, or on Dask) and write its Parquet files, figures and
    ``atlas.md``.

    Parameters
    ----------
    spec : str, path or AtlasSpec
        A shipped spec name (``"paper"``, ``"smoke"``), a TOML file, or a spec object.
    out : path
        Output folder. Rerunning into the same folder resumes: finished cases are not run again.
    scheduler : str, optional
        Address of an existing Dask scheduler (default ``$DASK_SCHEDULER_ADDRESS``), or ``"local"`` for
        an embedded Dask ``LocalCluster``; if neither, the stdlib process pool
        (:func:`hinfwalk.experiments.tasks.open_executor`).
    workers : int, optional
        Worker processes of the local pool or cluster (default: the CPU count).
    progress : {"auto", "bar", "lines", "none"} or callable
        A bar over cases on a terminal, a plain line per finished (design, family)
        otherwise; a callable receives event dictionaries.
    figures : bool
        Write the figures and ``atlas.md``.
    connect_timeout : float
        Seconds to reach an existing scheduler (s).

    Returns
    -------
    AtlasResult

    Raises
    ------
    AtlasSpecError
        The spec is invalid (the message names the field); nothing has run.
    AtlasError
        The scheduler cannot be reached, has no workers, or the output folder is busy; nothing has run.
    """
    spec = spec if isinstance(spec, AtlasSpec) else load_spec(spec)
    plan = make_plan(spec, code_version())  # every scenario validated before any work
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise AtlasError(f"workers: must be an integer >= 1; got {workers!r}")
    out = Path(out)
    _check_out(out)  # before the cluster starts: a file, a dangling link or a read-only folder is found now
    reporter = make_reporter(progress)
    t0 = time.perf_counter()
    try:
        executor = open_executor(scheduler, workers, timeout=connect_timeout)
    except ExecutorError as exc:
        raise AtlasError(str(exc)) from None
    with executor:  # on any exception (Ctrl-C included) the workers stop at once
        try:
            check_workers(executor, TASK_MODULES)  # every worker runs this code (a Dask cluster may not)
        except ExecutorError as exc:
            raise AtlasError(str(exc)) from None
        desc = executor.description
        out.mkdir(parents=True, exist_ok=True)
        with _Lock(out):
            store = RunStore(out)
            store.load()
            n_workers = executor.n_workers
            executor.run_on_workers(warm_up, spec.gait)  # imports and the gait on every worker, before the first task
            driver = Driver(plan, store, executor, reporter)
            try:
                earlier = len(store.by_digest)
                driver.run(
                    f"{spec.name}, {desc}"
                    + (f"; resuming: {earlier} runs already in {out} are reused" if earlier else "")
                )
            finally:
                reporter.close()
            wall = time.perf_counter() - t0
            store.compact()
    return _finish(plan, out, driver, wall, desc, n_workers, figures)


def _finish(plan, out: Path, driver: Driver, wall: float, desc: str, n_workers: int, figures: bool) -> AtlasResult:
    spec = plan.spec
    max_rows = [{"spec": spec.name, **s.result()} for s in plan.searches]
    basin_rows = []
    axes = {b.name: b for b in spec.basins}
    for c in plan.basins:
        o = driver.results.get(c.digest, {})
        b = axes[c.family]
        basin_rows.append(
            {
                "spec": spec.name,
                "basin": c.family,
                "design": c.design,
                "x_key": b.x.key,
                "y_key": b.y.key,
                "x": _num(c.x),
                "y": _num(c.y),
                "steps": o.get("steps"),
                "steps_required": c.scenario["steps"],
                "survived": bool(o.get("survived")),
                "status": o.get("status"),
                "fall_reason": o.get("fall_reason"),
                "max_poincare_deviation": o.get("max_poincare_deviation"),
            }
        )
    files = {"runs": str(out / "runs")}
    files["max_magnitude"] = str(write_table(out / "max_magnitude.parquet", max_rows, MAX_SCHEMA))
    files["basins"] = str(write_table(out / "basins.parquet", basin_rows, BASIN_SCHEMA))
    timing = timing_summary(driver.executed, wall, n_workers)
    n_rows = driver.n_rows
    info = {
        "spec": json.loads(spec.model_dump_json()),
        "load_average_at_start": driver.load_at_start,
        "code_version": plan.code_version,
        "cluster": desc,
        "wall_time": wall,
        "rows": n_rows,
        "executed": len(driver.executed),
        "reused_rows": n_rows - len(driver.executed),
        "timing": timing,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    # every invocation into this folder, and the timing of the last one that ran something (a resume that
    # finds every case done keeps the report of the sweep that ran them)
    previous = {}
    if (out / "atlas.json").exists():
        try:
            previous = json.loads((out / "atlas.json").read_text())
        except (OSError, ValueError):
            previous = {}
    entry = {
        "finished": info["finished"],
        "cluster": desc,
        "wall_time": wall,
        "executed": len(driver.executed),
        "code_version": plan.code_version,
        "workers": n_workers,
        "runs_per_second": timing["runs_per_second"],
        "real_time_factor": timing["real_time_factor"],
    }
    info["history"] = (previous.get("history") or [])[-49:] + [entry]
    if timing["runs"]:
        info["last_sweep"] = {
            "finished": info["finished"],
            "cluster": desc,
            "wall_time": wall,
            "load_average_at_start": driver.load_at_start,
            "timing": timing,
        }
    elif previous.get("last_sweep"):
        info["last_sweep"] = previous["last_sweep"]
    figs = _figures(plan, out, max_rows, basin_rows) if figures else {}
    info["figures"] = figs
    files["atlas.json"] = str(atomic_write_json(out / "atlas.json", info))
    if figures:
        from ...report.atlas import atlas_markdown

        text = atlas_markdown(info, max_rows, basin_rows, figs, families=FAMILIES)
        files["atlas.md"] = str(atomic_write_text(out / "atlas.md", text))
    return AtlasResult(
        out, max_rows, basin_rows, len(driver.executed), n_rows - len(driver.executed), wall, timing, files
    )


def _load(v) -> str:
    return f"{v[0]:.1f}" if v else "-"


def _num(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def _figures(plan, out: Path, max_rows: list[dict], basin_rows: list[dict]) -> dict[str, str]:
    from ...report import atlas_figures as F

    folder = out / "figures"
    files: dict[str, str] = {}

    def save(key, fn, *a, **kw):
        name = f"figures/{slug(key)}.png"
        try:
            fn(*a, path=out / name, **kw)
            files[key] = name
        except Exception as exc:  # a figure must not sink the sweep; atlas.json says so
            reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
            files[key] = f"FAILED: {type(exc).__name__}: {exc}"

    folder.mkdir(parents=True, exist_ok=True)
    by_family: dict[str, list[dict]] = {}
    for r in max_rows:
        if r["grid"] is None:
            by_family.setdefault(r["family"], []).append(r)
    for fam, rows in by_family.items():
        save(f"family_{fam}", F.family_chart, rows)
    if len(by_family) > 1:
        save("overview", F.overview_chart, by_family)
    for g in plan.spec.grids:
        for fam in g.families:
            rows = [r for r in max_rows if r["grid"] == g.name and r["family"] == fam]
            if rows:
                base = plan.designs[g.design].label
                save(
                    f"grid_{g.name}_{fam}",
                    F.grid_heatmap,
                    rows,
                    list(g.x.values),
                    list(g.y.values),
                    g.x.title,
                    g.y.title,
                    f"{base}: {fam} survived over {g.x.title} x {g.y.title}",
                )
    for b in plan.spec.basins:
        pts: dict[str, list[dict]] = {}
        for r in basin_rows:
            if r["basin"] == b.name:
                pts.setdefault(r["design"], []).append({"x": r["x"], "y": r["y"], "steps": r["steps"] or 0})
        if pts:
            xs = [_num(v) for v in b.x.values]
            ys = [_num(v) for v in b.y.values]
            save(
                f"basin_{b.name}",
                F.basin_image,
                pts,
                xs,
                ys,
                b.x.title,
                b.y.title,
                b.steps or plan.spec.steps,
                f"basin {b.name}: steps survived over {b.x.title} x {b.y.title}",
            )
    return files


def show_atlas(out: str | os.PathLike, as_json: bool = False, *, console=None) -> list[dict]:
    """Print the summary of an atlas folder (a table, or JSON) and return its max_magnitude rows.

    Parameters
    ----------
    out : path
        An atlas output folder (with ``max_magnitude.parquet``).
    as_json : bool
        Print JSON (the rows of max_magnitude.parquet, and atlas.json's timing) instead of a table.
    console : rich.console.Console, optional
        Where to print (default: standard output).

    Raises
    ------
    AtlasError
        ``out`` is not an atlas folder.
    """
    from rich.console import Console

    out = Path(out)
    path = out / "max_magnitude.parquet"
    if not path.exists():
        hint = " (a sweep was interrupted: rerun it to finish)" if (out / "runs").is_dir() else ""
        raise AtlasError(f"out: {out} has no max_magnitude.parquet; not a finished atlas folder{hint}")
    rows = read_table(path)
    info = json.loads((out / "atlas.json").read_text()) if (out / "atlas.json").exists() else {}
    console = console or Console()  # a pipe or a file: $COLUMNS, else 80 columns, as on a terminal
    if as_json:
        last = info.get("last_sweep") or {}
        payload = {
            "spec": info.get("spec", {}).get("name"),
            "timing": last.get("timing"),
            "wall_time": last.get("wall_time"),
            "workers": (last.get("timing") or {}).get("workers"),
            "max_magnitude": rows,
        }
        console.print_json(json.dumps(payload, default=str))
        return rows
    from ...report.atlas import plain_lines, rich_table

    name = info.get("spec", {}).get("name", out.name)
    title = f"robustness atlas {name}: magnitude survived per (design, family)"
    if console.width >= 150:  # robot-independent: a terminal width (columns)
        console.print(rich_table(rows, title=title, width=console.width, families=FAMILIES))
    else:  # names never cut, nothing dropped without saying so
        for line in plain_lines(rows, title, width=console.width, families=FAMILIES):
            console.print(line, highlight=False, markup=False, soft_wrap=True)
    last = info.get("last_sweep") or {}
    t = last.get("timing")
    if t and t.get("runs"):
        import textwrap

        text = (
            f"{t['runs']} runs in {last['wall_time']:.1f} s on {t['workers']} worker{'s' if t['workers'] != 1 else ''} "
            f"({t['runs_per_second']:.2f} runs/s, real-time factor {t['real_time_factor']:.1f}); per run "
            f"{t['task_time_mean']:.2f} s of task time: compile {t['compile_time_mean']:.2f} s, simulate "
            f"{t['sim_time_mean']:.3f} s."
        )
        if t.get("tasks") is not None:
            cpu = t.get("cpu_bound_runs_per_second")
            text += (
                f" {t['tasks']} tasks, {t['batched_runs']} runs in batches, "
                f"{100 * (t['simulator_reuse_fraction'] or 0):.0f} % on a reused simulator; "
                + (
                    f"CPU-bound {cpu:.2f} runs/s, real-time factor {t['cpu_bound_real_time_factor']:.1f} on "
                    f"{t['workers']} idle cores; "
                    if cpu
                    else ""
                )
                + f"load average {_load(last.get('load_average_at_start'))} at the start, "
                f"{_load(t.get('load_average'))} at the end."
            )
        for line in textwrap.wrap(text, width=min(console.width, 100)):
            console.print(line, highlight=False, markup=False)
    return rows
