"""Figures of the atlas (matplotlib, Agg canvas, no pyplot; written atomically).

* :func:`family_chart`: per family, the magnitude each design survives (a dot
  at the largest magnitude survived, a bar to the first failure, an arrow if
  the far end of the interval is survived, a cross if even the safe end
  falls), and the paper's claim for its H-infinity controller as a dashed line;
* :func:`overview_chart`: the same for every family, one panel each;
* :func:`grid_heatmap`: a 2-D design sweep -> the survived magnitude of one family;
* :func:`basin_image`: a basin grid -> steps survived, one panel per design.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from .figures import save_figure

__all__ = ["family_chart", "overview_chart", "grid_heatmap", "basin_image"]


def _fig(w, h) -> Figure:
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _unit(u: str) -> str:
    return f" ({u})" if u else ""


def _draw_family(ax, rows: list[dict], show_claim: bool = True, compact: bool = False) -> None:
    rows = list(rows)
    ys = np.arange(len(rows))[::-1]
    hi = max((r["hi"] for r in rows), default=1.0)
    for y, r in zip(ys, rows):
        m, bad = r["max_magnitude"], r["first_failure"]
        if r["note"] and r["evaluations"] == 0:
            ax.text(r["lo"], y, "  n/a", va="center", fontsize=7, color="0.5")
            continue
        if m is None:
            ax.plot([r["lo"] if r["direction"] == "max" else r["hi"]], [y], "x", color="black", ms=8, mew=2)
            continue
        if bad is not None:
            ax.plot([m, bad], [y, y], "-", color="tab:red", lw=4, alpha=0.5, solid_capstyle="butt")
        marker = (">" if r["direction"] == "max" else "<") if r["capped"] else "o"
        ax.plot([m], [y], marker, color="tab:blue", ms=8)
        if not compact:
            label = f" {m:g}" + (" (cap)" if r["capped"] else "")
            ax.text(m, y + 0.22, label, fontsize=7, color="tab:blue", ha="center")
            if bad is not None and r["fall_reason"]:
                ax.text(
                    0.01,
                    y - 0.3,
                    f"fails at {bad:g}: {_short(r['fall_reason'], 70)}",
                    fontsize=6,
                    color="tab:red",
                    va="center",
                    transform=ax.get_yaxis_transform(),
                )
    claim = rows[0]["paper_claim"] if rows else None
    if show_claim and claim is not None:
        ax.axvline(claim, ls="--", color="tab:green", lw=1.2)
        ax.text(claim, len(rows) - 0.45, f" paper: {claim:g}", color="tab:green", fontsize=7, va="bottom")
    ax.set_yticks(ys)
    ax.set_yticklabels([r["design_label"] or r["design"] for r in rows], fontsize=7 if compact else 8)
    ax.set_ylim(-0.7, len(rows) - 0.2)
    ax.set_xlim(min(r["lo"] for r in rows) if rows else 0.0, hi * 1.02)
    ax.grid(axis="x", alpha=0.3)


def _short(reason: str, n: int = 48) -> str:
    s = reason.split(" at t = ")[0]
    return s if len(s) <= n else s[: n - 1] + "…"


def family_chart(rows: list[dict], path: str | Path | None = None) -> Figure:
    """Survived magnitude per design for one family (rows of max_magnitude with the same family).

    Parameters
    ----------
    rows : list of dict
        Rows of the ``max_magnitude`` table, one per design, all of one family.
    path : str or Path, optional
        Where to save the figure; None: not saved.

    Returns
    -------
    matplotlib.figure.Figure
    """
    r0 = rows[0]
    fig = _fig(7.5, max(2.2, 1.1 + 0.55 * len(rows)))
    ax = fig.add_subplot()
    _draw_family(ax, rows)
    word = "largest" if r0["direction"] == "max" else "smallest"
    ax.set_xlabel(f"{r0['family']}{_unit(r0['unit'])}")
    ax.set_title(
        f"{r0['family_label']}: {word} magnitude survived\n(dot: survived, red: "
        "up to the first failure, arrow: the far end survived, x: the safe end falls)",
        fontsize=9,
    )
    if path is not None:
        save_figure(fig, path)
    return fig


def overview_chart(by_family: dict[str, list[dict]], path: str | Path | None = None) -> Figure:
    """Every family's chart as one panel of a grid.

    Parameters
    ----------
    by_family : dict of str to list of dict
        Family -> its ``max_magnitude`` rows (as for :func:`family_chart`).
    path : str or Path, optional
        Where to save the figure; None: not saved.

    Returns
    -------
    matplotlib.figure.Figure
    """
    n = len(by_family)
    cols = 2 if n > 1 else 1
    nrows = math.ceil(n / cols)
    per = max((len(v) for v in by_family.values()), default=1)
    fig = _fig(11, max(2.0, nrows * (0.9 + 0.32 * per)))
    for i, (fam, rows) in enumerate(by_family.items()):
        ax = fig.add_subplot(nrows, cols, i + 1)
        _draw_family(ax, rows, compact=True)
        ax.set_title(f"{fam}{_unit(rows[0]['unit'])}", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
    fig.suptitle("Robustness atlas: magnitude survived per design (green: the paper's claim)", fontsize=10)
    if path is not None:
        save_figure(fig, path)
    return fig


def grid_heatmap(
    rows: list[dict],
    x_values: list,
    y_values: list,
    x_label: str,
    y_label: str,
    title: str,
    path: str | Path | None = None,
) -> Figure:
    """A 2-D design sweep: cell (y, x) = survived magnitude of one family ("falls": not even undisturbed; "no design":
    the synthesis failed).

    Parameters
    ----------
    rows : list of dict
        Rows of the ``max_magnitude`` table of the grid's designs (``grid_x``, ``grid_y`` as strings).
    x_values, y_values : list
        The grid's axis values.
    x_label, y_label : str
        Axis labels.
    title : str
        The figure's title.
    path : str or Path, optional
        Where to save the figure; None: not saved.

    Returns
    -------
    matplotlib.figure.Figure
    """
    xs = [str(v) for v in x_values]
    ys = [str(v) for v in y_values]
    Z = np.full((len(ys), len(xs)), np.nan)
    capped = np.zeros_like(Z, dtype=bool)
    no_design = np.zeros_like(Z, dtype=bool)
    again = np.zeros_like(Z, dtype=bool)
    for r in rows:
        if r["grid_x"] in xs and r["grid_y"] in ys:
            i, j = ys.index(r["grid_y"]), xs.index(r["grid_x"])
            if r["max_magnitude"] is not None:
                Z[i, j] = r["max_magnitude"]
                capped[i, j] = bool(r["capped"])
            no_design[i, j] = "synthesis failed" in (r["fall_reason"] or "")
            again[i, j] = bool(r.get("survived_beyond"))
    fig = _fig(max(5.0, 1.8 + 1.0 * len(xs)), 1.8 + 0.7 * len(ys))
    ax = fig.add_subplot()
    finite = Z[np.isfinite(Z)]
    norm = Normalize(vmin=float(finite.min()) if finite.size else 0.0, vmax=float(finite.max()) if finite.size else 1.0)
    im = ax.imshow(np.ma.masked_invalid(Z), origin="lower", cmap="viridis", norm=norm, aspect="auto")
    for i in range(len(ys)):
        for j in range(len(xs)):
            txt = (
                ("no design" if no_design[i, j] else "falls")
                if not np.isfinite(Z[i, j])
                else (f"≥{Z[i, j]:g}" if capped[i, j] else f"{Z[i, j]:g}")
            )
            txt += "*" if again[i, j] else ""
            v = Z[i, j]
            light = np.isfinite(v) and norm(v) < 0.5
            ax.text(j, i, txt, ha="center", va="center", fontsize=8, color="white" if light else "black")
    ax.set_xticks(range(len(xs)), [_num(v) for v in x_values])
    ax.set_yticks(range(len(ys)), [_num(v) for v in y_values])
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    unit = rows[0]["unit"] if rows else ""
    fig.colorbar(im, ax=ax, label=f"{rows[0]['family'] if rows else ''}{_unit(unit)}")
    if again.any():
        title += " (*: survives again beyond the first failure)"
    ax.set_title(textwrap.fill(title, 60), fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig


def _num(v) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def basin_image(
    points: dict[str, list[dict]],
    x_values: list,
    y_values: list,
    x_label: str,
    y_label: str,
    steps: int,
    title: str,
    path: str | Path | None = None,
) -> Figure:
    """Steps survived over a 2-D grid of initial conditions, one panel per design.

    ``points[design]`` holds dicts with ``x``, ``y`` (the axis values) and ``steps``.

    Parameters
    ----------
    points : dict of str to list of dict
        Design -> its basin points.
    x_values, y_values : list
        The grid's axis values (points off the grid are not drawn).
    x_label, y_label : str
        Axis labels.
    steps : int
        Steps of a run (the colour scale's top).
    title : str
        The figure's title.
    path : str or Path, optional
        Where to save the figure (:func:`hinfwalk.report.figures.save_figure`); None: not saved.

    Returns
    -------
    matplotlib.figure.Figure
    """
    n = len(points)
    fig = _fig(max(5.0, 0.8 + 2.6 * n), 1.8 + 0.32 * len(y_values))
    norm = Normalize(vmin=0, vmax=steps)
    im = None
    for k, (design, pts) in enumerate(points.items()):
        ax = fig.add_subplot(1, n, k + 1)
        Z = np.full((len(y_values), len(x_values)), np.nan)
        for p in pts:
            if p["x"] in x_values and p["y"] in y_values:
                Z[y_values.index(p["y"]), x_values.index(p["x"])] = min(p["steps"], steps)
        im = ax.imshow(Z, origin="lower", cmap="RdYlGn", norm=norm, aspect="auto")
        for i in range(len(y_values)):
            for j in range(len(x_values)):
                if np.isfinite(Z[i, j]):
                    ax.text(j, i, f"{int(Z[i, j])}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(x_values)), [_num(v) for v in x_values], fontsize=7, rotation=45)
        ax.set_yticks(range(len(y_values)), [_num(v) for v in y_values] if k == 0 else [""] * len(y_values), fontsize=7)
        ax.set_xlabel(x_label, fontsize=8)
        if k == 0:
            ax.set_ylabel(y_label, fontsize=8)
        ax.set_title(design, fontsize=8)
    if im is not None:
        fig.colorbar(im, ax=fig.axes, label=f"steps survived (of {steps})", shrink=0.9)
    fig.suptitle(textwrap.fill(title, 110), fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig
