"""The atlas's summary: the table of ``hinfwalk atlas show`` and ``atlas.md``.

Everything here reads the atlas's results (the rows of ``max_magnitude.parquet``
and ``basins.parquet``, the content of ``atlas.json``) and the families they
were measured for: ``families`` maps each family's name, in the order of the
report, to its description (an object with ``name``, ``label``, ``unit``,
``direction``, ``claim``, ``claim_source`` and ``compiled``: in practice
:data:`hinfwalk.experiments.atlas.families.FAMILIES`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["comparison_lines", "format_magnitude", "summary_rows", "rich_table", "plain_lines", "atlas_markdown"]


def _g(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{digits}g}"


def format_magnitude(r: dict) -> str:
    """``'>= 16 deg'``, ``'4.75 deg'``, ``'falls'``, ``'n/a'`` for one max_magnitude row.

    Parameters
    ----------
    r : dict
        A row of the ``max_magnitude`` table.

    Returns
    -------
    str
    """
    u = f" {r['unit']}" if r["unit"] else ""
    if r["evaluations"] == 0:
        return "n/a"
    if r["max_magnitude"] is None:
        return "falls"
    prefix = ">= " if r["capped"] and r["direction"] == "max" else ("<= " if r["capped"] else "")
    return f"{prefix}{r['max_magnitude']:g}{u}"


def _probes(r: dict) -> tuple[str, str]:
    ms = r.get("probe_magnitudes") or []
    devs = r.get("probe_max_poincare_deviation") or []
    t10 = r.get("probe_time_10_steps") or []
    if not ms:
        return "-", "-"
    d = ", ".join(f"{m:g}: {_g(v, 3)}" for m, v in zip(ms, devs))
    t = ", ".join(f"{m:g}: {_g(v, 3)}" for m, v in zip(ms, t10))
    return d, t


def _short_reason(text: str, n: int = 60) -> str:
    text = text.split(" at t = ")[0]
    return text if len(text) <= n else text[: n - 1] + "…"


def _claim(r: dict) -> str:
    if r["paper_claim"] is None:
        return "-"
    mark = {True: "yes", False: "NO", None: "-"}[r["claim_met"]]
    return f"{r['paper_claim']:g}: {mark}"


def summary_rows(rows: list[dict], *, families: Mapping[str, Any]) -> list[dict]:
    """Rows of the summary table (strings), main designs first, then grid points (each by family, in order).

    Parameters
    ----------
    rows : list of dict
        Rows of the ``max_magnitude`` table.
    families : mapping of str to Family
        The atlas's families by name, in report order (module docstring).

    Returns
    -------
    list of dict of str to str
    """
    out = []
    for r in sorted(
        rows,
        key=lambda r: (r["grid"] is not None, list(families).index(r["family"]) if r["family"] in families else 99),
    ):
        dev, t10 = _probes(r)
        out.append(
            {
                "design": r["design"],
                "family": r["family"],
                "survived": format_magnitude(r),
                "fails at": "-" if r["first_failure"] is None else f"{r['first_failure']:g}",
                "fall reason": _short_reason(r["fall_reason"] or r["note"] or ""),
                "survives again at": ", ".join(f"{m:g}" for m in (r.get("survived_beyond") or [])) or "-",
                "Poincare dev. (rad/s)": dev,
                "10 steps (s)": t10,
                "runs": str(r["evaluations"]),
                "paper": _claim(r),
            }
        )
    return out


_COMPACT = ("design", "family", "survived", "fails at", "fall reason", "paper")


def rich_table(
    rows: list[dict], title: str = "robustness atlas", width: int | None = None, *, families: Mapping[str, Any]
):
    """A Rich table of :func:`summary_rows`; on a console narrower than 150 columns, without the probe columns.

    Parameters
    ----------
    rows : list of dict
        Rows of the ``max_magnitude`` table.
    title : str
        The table's title.
    width : int, optional
        The console's width (columns); None: every column, nothing shortened.
    families : mapping of str to Family
        The atlas's families by name, in report order (module docstring).

    Returns
    -------
    rich.table.Table
    """
    from rich.table import Table
    from rich.text import Text

    table = Table(title=title)
    srows = summary_rows(rows, families=families)
    cols = list(srows[0]) if srows else ["design", "family", "survived"]
    compact = width is not None and width < 150  # robot-independent: a terminal width (columns)
    if compact:
        cols = [c for c in cols if c in _COMPACT and not (c == "paper" and width < 110)]
    room = None
    if compact:  # long design names shortened; the fall reason gets what is left
        for r in srows:
            if "[" in r["design"]:  # a grid point: its coordinates
                r["design"] = r["design"][r["design"].index("[") :]
            if len(r["design"]) > 24:
                r["design"] = r["design"][:23] + "…"
        widest = {c: max([len(c)] + [len(r[c]) for r in srows]) for c in cols}
        room = max(12, width - sum(widest[c] + 3 for c in cols if c != "fall reason") - 4)
    for c in cols:
        table.add_column(c, overflow="fold", no_wrap=compact, max_width=room if c == "fall reason" else None)
    for r in srows:
        table.add_row(
            *[Text(_short_reason(r[c], room) if (c == "fall reason" and room) else r[c]) for c in cols]
        )  # Text: "[...]" is not markup
    return table


def plain_lines(rows: list[dict], title: str, width: int = 80, *, families: Mapping[str, Any]) -> list[str]:
    """The summary for a narrow console: one line per (design, family) under its design, each at most ``width``
    characters.

    Design and family names are never cut (they are the keys a spec needs);
    the fall reason gets the room that is left. The probe columns of the wide
    table are named in a closing line, not dropped silently.

    Parameters
    ----------
    rows : list of dict
        Rows of the ``max_magnitude`` table.
    title : str
        The first line.
    width : int
        Largest line length (characters).
    families : mapping of str to Family
        The atlas's families by name, in report order (module docstring).

    Returns
    -------
    list of str
    """
    srows = summary_rows(rows, families=families)
    lines = [title[:width]]
    if not srows:
        return lines + ["(no rows)"]
    fw = max(len(r["family"]) for r in srows)
    sw = max(len(r["survived"]) for r in srows)
    by_design: dict[str, list[dict]] = {}
    for r in srows:
        by_design.setdefault(r["design"], []).append(r)
    for design, rs in by_design.items():
        lines.append(design)
        for r in rs:
            head = f"  {r['family']:<{fw}}  {r['survived']:>{sw}}"
            if r["fails at"] != "-":
                head += f"  fails at {r['fails at']}"
            if r["paper"] != "-":
                head += f"  (paper {r['paper']})"
            if r["survives again at"] != "-":
                head += f"  walks again at {r['survives again at']}"
            reason = r["fall reason"]
            room = width - len(head) - 2
            if reason and room >= 12:
                head += ": " + _short_reason(reason, room)
            elif reason:
                lines.append(head)
                head = "      " + _short_reason(reason, width - 6)
            lines.append(head)
    lines.append("survived: the largest magnitude below the first failure. Poincare deviations,")
    lines.append("10-step times and run counts: --json, or a console of 150 columns")
    return [ln if len(ln) <= width else ln[: width - 1] + "…" for ln in lines]


def _md_table(header: list[str], body: list[list[str]]) -> str:
    esc = [[c.replace("|", "\\|") for c in row] for row in body]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in esc]
    return "\n".join(lines)


def _better(fam, a: float | None, b: float | None) -> bool:
    """a survives more than b in family ``fam`` (larger magnitude, or smaller for a ``min`` family)."""
    if a is None:
        return False
    if b is None:
        return True
    return a < b if (fam is not None and fam.direction == "min") else a > b


def comparison_lines(
    rows: list[dict],
    position_only: str = "hinf_robust",
    state_feedback: str = "hinf_sf_robust",
    *,
    families: Mapping[str, Any],
) -> list[str]:
    """Per family: the design that survives most and by how much over the next; where the position-only design stands.

    ``position_only`` and ``state_feedback`` name the two designs compared
    with the same weights (the robust H-inf output feedback and the robust
    H-inf state feedback of the ``paper`` spec); the columns are left out if
    the spec has no such designs. A capped magnitude (the far end survives)
    is a lower bound, marked "≥".

    Parameters
    ----------
    rows : list of dict
        Rows of the ``max_magnitude`` table.
    position_only : str
        The design that measures joint positions only.
    state_feedback : str
        The design that measures velocities too.
    families : mapping of str to Family
        The atlas's families by name, in report order (module docstring).

    Returns
    -------
    list of str
        One Markdown table (empty if no family has two designs with a magnitude).
    """
    by = {}
    for r in rows:
        by.setdefault(r["family"], {})[r["design"]] = r
    body = []
    for f, cells in by.items():
        fam = families.get(f)
        vals = {
            d: (float(r["max_magnitude"]), bool(r.get("capped")))
            for d, r in cells.items()
            if r.get("max_magnitude") is not None and r["max_magnitude"] == r["max_magnitude"]
        }
        if len(vals) < 2:
            continue
        order = sorted(vals, key=lambda d: vals[d][0], reverse=not (fam is not None and fam.direction == "min"))
        best, second = order[0], order[1]
        unit = (fam.unit if fam else "") or ""
        tie = [d for d in order if vals[d][0] == vals[best][0]]
        lead = (
            "tie: " + ", ".join(tie)
            if len(tie) > 1
            else f"{best} by {_g(abs(vals[best][0] - vals[second][0]))} {unit} over {second}".rstrip()
        )
        row = [f, f"{'≥ ' if vals[best][1] else ''}{_g(vals[best][0])} {unit}".strip(), lead]
        compare = any(position_only in c and state_feedback in c for c in by.values())
        if compare:
            po = vals.get(position_only)
            sf = vals.get(state_feedback)
            rank = None if po is None else 1 + sum(_better(fam, vals[d][0], po[0]) for d in vals)  # ties share a rank
            row.append("-" if po is None else f"{'≥ ' if po[1] else ''}{_g(po[0])} (rank {rank} of {len(order)})")
            row.append("-" if sf is None else f"{'≥ ' if sf[1] else ''}{_g(sf[0])}")
            row.append(f"{100 * po[0] / sf[0]:.0f} %" if po is not None and sf is not None and sf[0] else "-")
        body.append(row)
    if not body:
        return []
    header = ["family", "most survived", "by how much"]
    if len(body[0]) > 3:
        header += [
            f"{position_only} (positions only)",
            f"{state_feedback} (velocities measured)",
            "positions / velocities",
        ]
    return [_md_table(header, body)]


def atlas_markdown(
    info: dict, max_rows: list[dict], basin_rows: list[dict], figures: dict[str, str], *, families: Mapping[str, Any]
) -> str:
    """The text of ``atlas.md``.

    Parameters
    ----------
    info : dict
        The content of ``atlas.json`` (spec, timing, counts).
    max_rows, basin_rows : list of dict
        The rows of max_magnitude.parquet and basins.parquet.
    figures : dict
        Figure key -> file name relative to the report.
    families : mapping of str to Family
        The atlas's families by name, in report order (module docstring).

    Returns
    -------
    str
    """
    last = info.get("last_sweep") or {
        "timing": info["timing"],
        "wall_time": info["wall_time"],
        "cluster": info["cluster"],
    }
    L = [
        *_atlas_intro_lines(info, last),
        "## Largest magnitude survived",
        "",
        *_atlas_survival_lines(max_rows, figures, families),
        *_atlas_grid_lines(max_rows, figures, families),
        *_atlas_basin_lines(basin_rows, figures),
        *_atlas_throughput_lines(last["timing"]),
        *_atlas_task_time_lines(last),
        *_atlas_closing_lines(info["spec"], families),
    ]
    return "\n".join(L)


def _atlas_intro_lines(info: dict, last: dict) -> list[str]:
    """The title, the spec's description, how the search works and what this sweep ran."""
    spec = info["spec"]
    t = last["timing"]
    L = [f"# Robustness atlas: {spec['name']}", ""]
    if spec.get("title"):
        L += [spec["title"], ""]
    if spec.get("description"):
        L += [spec["description"].strip(), ""]
    L += [
        f"A run **survives** if it completes {spec['steps']} steps without a fall (sample time, sensors and the fall "
        "checks of the",
        "scenario schema). Survival need not be monotone in the magnitude (a design can fall at one slope and walk a "
        "steeper one;",
        'see "survives again at" below), so for every (design, family) '
        "the search first runs a coarse scan of "
        "equally spaced magnitudes from the",
        "undisturbed end to the far end of the interval (`scan_points` of them, "
        "in one batch), then bisects, to the stated resolution,",
        "between the last scanned magnitude survived and the first that falls. The reported magnitude is the **first "
        "failure**'s",
        "survived neighbour: the largest magnitude below which "
        'every scanned magnitude survives; "fails at" is the '
        "first",
        "failing magnitude just beyond it, with its fall reason; "
        '"survives again at" lists the scanned magnitudes '
        "beyond the",
        "first failure that are survived (islands of failure narrower than the scan step can be missed). The Poincaré "
        "deviation",
        "(max |θ̇ − θ̇*| at θ = π/2 after the first step, rad/s) and the time of the tenth impact are given at",
        f"{', '.join(f'{f:g}' for f in spec['probe_fractions'])} of the survived range.",
        "",
        f"- code version `{info['code_version']}`, {info['cluster']}",
        f"- {info['rows']} rows; {info['executed']} runs executed by the last invocation, "
        f"{info['reused_rows']} rows from earlier runs (resume) or identical scenarios",
        f"- the sweep that ran the cases ({last.get('cluster', info['cluster'])}, "
        f"finished {last.get('finished', info['finished'])}): wall time {last['wall_time']:.1f} s"
        + (
            f", {t['runs']} runs, {t['runs_per_second']:.2f} runs/s, real-time factor {t['real_time_factor']:.1f} "
            "(simulated s per wall s)"
            if t["runs"] and t["runs_per_second"]
            else ""
        ),
        "",
    ]
    return L


def _atlas_family_table(main: list[dict], families: Mapping[str, Any]) -> str:
    """The largest magnitude survived: one row per family, one column per design."""
    designs = list(dict.fromkeys(r["design"] for r in main))
    fams = list(dict.fromkeys(r["family"] for r in main))
    cell = {(r["design"], r["family"]): r for r in main}
    body = []
    for f in fams:
        fam = families.get(f)
        row = [f"{f}" + (f" ({fam.unit})" if fam and fam.unit else "")]
        for d in designs:
            r = cell.get((d, f))
            text = "" if r is None else format_magnitude(r)
            if r is not None and r["unit"]:
                text = text.replace(f" {r['unit']}", "")
            row.append(text)
        claim = fam.claim if fam else None
        row.append("-" if claim is None else f"{claim:g} ({fam.claim_source})")
        body.append(row)
    return _md_table(["family"] + designs + ["paper (H∞ survives)"], body)


def _atlas_survival_lines(max_rows: list[dict], figures: dict[str, str], families: Mapping[str, Any]) -> list[str]:
    """The main designs: the family table, who survives most, the details and the family figures."""
    main = [r for r in max_rows if r["grid"] is None]
    fams = list(dict.fromkeys(r["family"] for r in main))
    if not main:
        return []
    L = [_atlas_family_table(main, families), ""]
    comparison = comparison_lines(main, families=families)
    if comparison:
        L += ["## Who survives most", "", *comparison, ""]
    L += ["Details (first failure, fall reason, probes):", ""]
    body = [[r[c] for c in r] for r in summary_rows(main, families=families)]
    L += [_md_table(list(summary_rows(main, families=families)[0]), body), ""]
    if "overview" in figures:
        L += [f"![overview]({figures['overview']})", ""]
    for f in fams:
        key = f"family_{f}"
        if key in figures:
            L += [
                f"### {f}",
                "",
                f"{families[f].label if f in families else f}.",
                "",
                f"![{f}]({figures[key]})",
                "",
            ]
    return L


def _atlas_grid_lines(max_rows: list[dict], figures: dict[str, str], families: Mapping[str, Any]) -> list[str]:
    """The design sweeps (grid points): their figures and their details."""
    grids = [r for r in max_rows if r["grid"] is not None]
    if not grids:
        return []
    L = ["## Design sweeps", ""]
    for key, name in figures.items():
        if key.startswith("grid_"):
            L += [f"![{key}]({name})", ""]
    body = [[r[c] for c in r] for r in summary_rows(grids, families=families)]
    L += [_md_table(list(summary_rows(grids, families=families)[0]), body), ""]
    return L


def _atlas_basin_lines(basin_rows: list[dict], figures: dict[str, str]) -> list[str]:
    """The basins: their figures and the points survived per (basin, design)."""
    if not basin_rows:
        return []
    L = [
        "## Basins",
        "",
        "Steps survived from a grid of initial conditions (the two scenario keys on the axes).",
        "",
    ]
    for key, name in figures.items():
        if key.startswith("basin_"):
            L += [f"![{key}]({name})", ""]
    by = {}
    for r in basin_rows:
        by.setdefault((r["basin"], r["design"]), []).append(r)
    body = [[b, d, f"{sum(1 for r in rs if r['survived'])}/{len(rs)}"] for (b, d), rs in by.items()]
    L += [_md_table(["basin", "design", "points survived"], body), ""]
    return L


def _atlas_throughput_lines(t: dict) -> list[str]:
    """The sweep's throughput (runs/s, real-time factor, batches, simulator reuse)."""
    L = ["## Throughput", ""]
    if t["runs"] and t.get("runs_per_second"):
        L += [
            f"{t['runs']} runs in {t['wall_time']:.1f} s of wall time on {t['workers']} "
            f"worker{'s' if t['workers'] != 1 else ''} (executor start included): **{t['runs_per_second']:.2f} "
            f"runs/s** ({t['runs_per_second_per_worker']:.2f} per worker), aggregate real-time factor "
            f"**{t['real_time_factor']:.1f}** ({t['simulated_time']:.0f} simulated s).",
        ]
        if t.get("cpu_bound_runs_per_second"):
            L += [
                "From the tasks' CPU time (independent of the machine's other load): "
                f"{t['cpu_bound_runs_per_second']:.2f} runs/s and a real-time factor of "
                f"{t['cpu_bound_real_time_factor']:.1f} on {t['workers']} idle core{'s' if t['workers'] != 1 else ''}.",
            ]
        if t.get("tasks") is not None:
            mb = f", {t['mean_batch']:.1f} runs per batch on average" if t.get("mean_batch") else ""
            L += [
                f"{t['tasks']} tasks; {t['batched_runs']} runs advanced in batches "
                "(one `run_batch` call for the cases of a scan, its probes or a basin "
                f"that differ only in run-time magnitudes or initial conditions{mb}); "
                f"{100 * (t['simulator_reuse_fraction'] or 0):.0f} % of the runs "
                "reused a simulator built earlier on their worker (no symbolic build, no code generation).",
            ]
        L += [
            "Scaling from 1 to n workers: run the same spec into two folders with `--workers 1` and `--workers n` and "
            "compare the",
            "runs/s (efficiency = runs/s on n / (n × runs/s on 1)); the machine's other load is in the load averages "
            "below.",
            "",
        ]
    return L


def _atlas_task_time_lines(last: dict) -> list[str]:
    """Where a task's time went (compilation, simulation, synthesis) and the CPU time."""
    t = last["timing"]
    L = ["## Time per task", ""]
    if t["runs"]:
        L += [
            f"{t['runs']} runs on {t['workers']} workers: task time mean {t['task_time_mean']:.2f} s (median "
            f"{t['task_time_median']:.2f} s), of which",
            "compile_functions (C generation and hashing, and the C compiler on a cache miss) "
            f"{t['compile_time_mean']:.2f} s ({100 * (t['compile_fraction'] or 0):.0f} %; "
            f"{t['tasks_with_compilation']} of {t.get('tasks', t['runs'])} tasks compiled new code),",
            f"simulation {t['sim_time_mean']:.3f} s ({100 * (t['sim_fraction'] or 0):.0f} %), "
            f"synthesis {t['synthesis_time_mean']:.2f} s;",
            "the rest (building the controller and the symbolic sample, metrics) "
            f"{(t['other_time_total'] / t['runs']):.2f} s.",
            f"Workers were busy {100 * (t['worker_busy_fraction'] or 0):.0f} % of the wall time.",
            "",
        ]
        if t.get("cpu_time_total"):
            load = t.get("load_average") or [None]
            L += [
                f"CPU time of the tasks (workers and the C compiler): {t['cpu_time_total']:.0f} s, i.e. "
                f"{t['cpu_bound_wall_time']:.0f} s of wall time on {t['workers']} idle cores; the machine's load "
                f"average was {_g((last.get('load_average_at_start') or [None])[0], 3)} at the start and "
                f"{_g(load[0], 3)} at the end (other processes share the cores).",
                "",
            ]
    else:
        L += ["Nothing was run in this invocation (every case was found in `runs/`).", ""]
    return L


def _atlas_closing_lines(spec: dict, families: Mapping[str, Any]) -> list[str]:
    """The families compiled into C, the engine, and how to read the data."""
    compiled = [f.name for f in families.values() if f.compiled]
    return [
        "Families whose magnitude is compiled into the simulator's C code (a new magnitude compiles new code): "
        + ", ".join(f"`{n}`" for n in compiled)
        + '. With `engine = "auto"` (the default) their runs use CasADi\'s virtual '
        "machine (the same numbers, no compilation), and so do designs with too few cases to pay for one; the other "
        "runs share their design's compiled code: disturbance and sensor magnitudes are run-time parameters of it (a "
        "(design, family)'s cases share one simulator and are advanced together), the slopes are one of its inputs "
        "(one simulator, run after run), the ground's mu is a setting of the event handling (a simulator per value, "
        f"the same code). This sweep: engine `{spec.get('engine', 'auto')}`.",
        "",
        "## Reading the data",
        "",
        "```python",
        "import pandas as pd                                  # or: import polars as pl",
        "runs = pd.read_parquet('runs')                      # pl.read_parquet('runs/*.parquet'); one row per run",
        "best = pd.read_parquet('max_magnitude.parquet')     # one row per (design, family)",
        "best.pivot(index='family', columns='design', values='max_magnitude')",
        "```",
        "",
    ]
