"""The figures of section 5.4 of Montano et al. (2016): phase planes, Poincaré maps, joints, Riccati eigenvalues,
estimation and tracking errors.

Every function builds a :class:`matplotlib.figure.Figure` on the Agg canvas
(no pyplot, no global state, nothing is shown), returns it and, if ``path``
is given, writes it as a PNG atomically (a temporary file in the same folder,
then :func:`os.replace`), so a reader never sees a half-written image.

Colours follow the paper: the nominal cycle / fixed point is blue, the runs
are red, black, magenta (then green, orange, ...) in the order given.

``runs`` arguments are lists of ``(label, SimResult)`` pairs; a single
:class:`~hinfwalk.sim.result.SimResult` is accepted too.

Tracking error (Fig. 19)
------------------------
The instantaneous tracking error is the Euclidean norm of the output of the
virtual constraints,

    e(t) = || q_a(t) - phi_a(theta(t)) ||_2      (rad),

with q_a = (q2, ..., q5) the actuated joints and theta = q1 + q2/2 (59) of the
logged plant state (true state, not an estimate). The cumulative tracking error
is its integral from the start of the run,

    E(t) = int_0^t e(s) ds                        (rad s),

computed with the trapezoid rule on the sample instants ``res.t`` and never
restarted at the impacts (the logged state after an impact is already in the
new stance-leg labels, so e(t) is evaluated with the labels of the step each
sample belongs to; the one trapezoid interval that straddles an impact mixes the
pre- and post-impact errors, an O(sample time) effect). The per-step values
(:func:`cumulative_tracking_error_per_step`) are E linearly interpolated at the
impact instants ``res.impact_t`` (E is continuous, so this is exact up to the
same O(sample time) effect).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from .._io import atomic_output
from ..gait.plots import draw_robot
from ..sim import metrics as _metrics
from ..sim.result import PHASE_WEIGHTS, SimResult

__all__ = [
    "RUN_COLORS",
    "NOMINAL_COLOR",
    "phase_plane",
    "poincare_map",
    "joint_positions",
    "riccati_eigenvalues",
    "estimation_error",
    "q1_estimate",
    "tracking_error",
    "cumulative_error",
    "cumulative_tracking_error",
    "cumulative_tracking_error_per_step",
    "stick_figures",
    "speed_recovery",
    "gain_profiles",
    "save_figure",
    "step_start_mask",
    "fall_label",
    "FALL_MARKER",
    "TRACKING_ERROR_FLOOR",
]

#: Colours of successive runs (the paper's red, black, magenta, then more).
RUN_COLORS = ("red", "black", "magenta", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:cyan")
#: Colour of the nominal cycle / fixed point.
NOMINAL_COLOR = "blue"
_DPI = 110
_JOINT_NAMES = ("q1 stance tibia", "q2 stance knee", "q3 stance hip", "q4 swing hip", "q5 swing knee")


# -- helpers -------------------------------------------------------------------------------
def _new_figure(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = _DPI) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (temporary file in the same folder, then ``os.replace``).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or path-like
        The PNG to write.
    dpi : int
        Resolution (dots per inch).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with atomic_output(path, suffix=".png.tmp") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return path


def _finish(fig: Figure, path) -> Figure:
    if path is not None:
        save_figure(fig, path)
    return fig


def _as_runs(runs) -> list[tuple[str, SimResult]]:
    if isinstance(runs, SimResult):
        return [("run", runs)]
    out = []
    for i, item in enumerate(runs):
        if isinstance(item, SimResult):
            out.append((f"run {i + 1}", item))
        else:
            label, res = item
            out.append((str(label), res))
    if not out:
        raise ValueError("no runs to plot")
    return out


def _color(i: int) -> str:
    return RUN_COLORS[i % len(RUN_COLORS)]


def step_start_mask(res: SimResult) -> np.ndarray:
    """Boolean (M,): True at the first sample of each step after an impact (where ``res.step`` changes).

    At those samples an observer's logged estimate is still in the previous
    step's leg labels (the controller applies the impact map to it only at that
    sample), so estimation errors there are meaningless.

    Parameters
    ----------
    res : SimResult
        The run.

    Returns
    -------
    (M,) bool array
    """
    m = np.zeros(len(res.t), dtype=bool)
    if len(res.step) > 1:
        m[1:] = res.step[1:] != res.step[:-1]
    return m


def _break_at_steps(res: SimResult, *arrays):
    """Insert a NaN row before the first sample of every step so that lines do not join across impacts."""
    idx = np.flatnonzero(step_start_mask(res))
    out = []
    for a in arrays:
        a = np.asarray(a, dtype=float)
        nan = np.full((len(idx),) + a.shape[1:], np.nan)
        out.append(np.insert(a, idx, nan, axis=0))
    return out


def _mark_impacts(ax, impact_t, t_max=None, label=True, **kw):
    style = dict(color="0.55", ls=":", lw=0.9)
    style.update(kw)
    first = True
    for ti in impact_t:
        if t_max is not None and ti > t_max + 1e-12:
            break
        ax.axvline(ti, label="impact" if (label and first) else None, **style)
        first = False


def _nominal_dtheta_on_section(gait, section: float) -> float:
    return float(gait.orbit().dtheta_at(section))


#: Marker of the end point of a run that fell (Figs. 4-19 and the speed recovery).
FALL_MARKER = dict(marker="X", ms=13, mew=1.5, mec="k", ls="none", zorder=6)


def fall_label(label: str, res: SimResult) -> str:
    """``label`` followed by ``FELL after k steps, t = ... s (reason)`` for a run that fell, else by its step count.

    k counts the impacts, as the report does; the reason is the simulator's,
    without its own ``at t = ...`` tail.

    Parameters
    ----------
    label : str
        The run's label.
    res : SimResult
        The run.

    Returns
    -------
    str
    """
    if res.completed:
        return f"{label} ({res.steps} steps)"
    reason = (res.fall_reason or "fall").split(" at t =")[0]
    return f"{label}: FELL after {res.steps} steps, t = {float(res.end_time):.2f} s ({reason})"


def _mark_fall(ax, res: SimResult, x, y, color, first: bool) -> bool:
    """An X at (x, y), the end point of a run that fell; labelled "fall (end of the run)" once per axes.

    Returns whether the label is still to be given (``first`` unless a marker was drawn).
    """
    if res.completed or x is None:
        return first
    ax.plot([x], [y], color=color, label="fall (end of the run)" if first else None, **FALL_MARKER)
    return False


# -- Figs. 4, 8, 13-16: phase plane ----------------------------------------------------------
def phase_plane(runs, gait, path=None, title: str | None = None, section: float = np.pi / 2) -> Figure:
    """Phase plane (theta, theta') of one or more runs against the nominal limit cycle (Figs. 4, 8, 13-16).

    Parameters
    ----------
    runs : list of (label, SimResult) or SimResult
        Runs, drawn in red, black, magenta, ...; the swing phases are solid,
        the impacts (exact pre- to post-impact states) thin dotted segments from
        theta- back to theta+. A run that fell says so in the legend
        (:func:`fall_label`) and ends with an X at its last state.
    gait : Gait
        Its orbit gives the nominal cycle (blue): theta and theta' = -sqrt(2 zeta)
        over the step, closed by its impact jump (dotted).
    path : str or Path, optional
        PNG written atomically.
    title : str, optional
    section : float
        Poincaré section theta = section (rad), drawn as a black dashed line.

    Returns
    -------
    matplotlib.figure.Figure
    """
    runs = _as_runs(runs)
    orb = gait.orbit()
    st = orb.step
    th_n = orb.theta[st]
    dth_n = -np.sqrt(2 * orb.zeta[st])
    fig = _new_figure((8.5, 6.0))
    ax = fig.add_subplot()
    unmarked = True
    for i, (label, res) in enumerate(runs):
        th, dth = _break_at_steps(res, res.theta, res.dtheta)
        ax.plot(th, dth, "-", color=_color(i), lw=1.0, alpha=0.85, label=fall_label(label, res))
        if len(res.t):
            unmarked = _mark_fall(ax, res, res.theta[-1], res.dtheta[-1], _color(i), unmarked)
        # the impacts, from the exact pre-/post-impact states
        if len(res.impact_t):
            seg_th = np.c_[
                res.impact_q_minus @ PHASE_WEIGHTS, res.impact_q_plus @ PHASE_WEIGHTS, np.full(res.steps, np.nan)
            ]
            seg_dth = np.c_[
                res.impact_dq_minus @ PHASE_WEIGHTS, res.impact_dq_plus @ PHASE_WEIGHTS, np.full(res.steps, np.nan)
            ]
            ax.plot(seg_th.ravel(), seg_dth.ravel(), ":", color=_color(i), lw=0.7, alpha=0.6)
    ax.plot(th_n, dth_n, "-", color=NOMINAL_COLOR, lw=2.2, label="nominal limit cycle")
    ax.plot([th_n[-1], th_n[0]], [dth_n[-1], dth_n[0]], ":", color=NOMINAL_COLOR, lw=1.2, label="impact jumps (dotted)")
    ax.axvline(section, color="k", ls="--", lw=1.2, label=f"Poincaré section θ = {section:.4f} rad")
    for i, (_, res) in enumerate(runs):
        ax.plot(
            res.theta[0],
            res.dtheta[0],
            "s",
            color="k",
            ms=8,
            mfc="k",
            label="initial point" if i == 0 else None,
            zorder=5,
        )
    ax.set_xlabel(r"$\theta = q_1 + q_2/2$ (rad)")
    ax.set_ylabel(r"$\dot\theta$ (rad/s)")
    ax.set_title(title or "Phase plane of θ: runs (red/black/magenta) vs nominal limit cycle (blue)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _finish(fig, path)


# -- Figs. 5, 10, 12, 18: Poincaré map --------------------------------------------------------
def poincare_map(runs, gait, path=None, title: str | None = None, section: float = np.pi / 2) -> Figure:
    """theta' at the crossings of theta = ``section`` vs step index (Figs. 5, 10, 12, 18).

    theta' at a crossing is ``phase_row @ dq`` of ``res.poincare(section)``;
    the step index is the step (0 before the first impact) during which the
    crossing happened. The nominal fixed point theta'*(section) is the
    horizontal blue line; each run's legend entry gives its largest deviation
    from it after the first impact
    (:func:`hinfwalk.sim.metrics.max_poincare_deviation`, the number of
    ``summary.json``; the crossing before the first impact is drawn but not
    counted). A run that fell says so in the legend and its last crossing is
    marked with an X.

    Parameters
    ----------
    runs : SimResult or sequence of SimResult or of (label, SimResult)
        The runs drawn.
    gait : Gait
        The gait (the nominal theta'*(section)).
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    title : str, optional
        The figure's title; default: a description of what it shows.
    section : float
        The Poincare section theta = section (rad).

    Returns
    -------
    matplotlib.figure.Figure
    """
    runs = _as_runs(runs)
    dth_star = _nominal_dtheta_on_section(gait, section)
    fig = _new_figure((8.5, 5.0))
    ax = fig.add_subplot()
    unmarked = True
    for i, (label, res) in enumerate(runs):
        _, xc, stp = res.poincare(section)
        dth = xc[:, res.n :] @ res.phase_row
        dev = _metrics.max_poincare_deviation(res, gait, section)
        txt = (
            f"max |Δθ̇| after the first impact = {dev:.3g} rad/s"
            if dev is not None
            else "no crossing after the first impact"
        )
        lab = f"{label}: {txt}" if res.completed else f"{fall_label(label, res)}; {txt}"
        ax.plot(stp, dth, "o-", color=_color(i), ms=5, lw=1.2, label=lab)
        if len(dth):
            unmarked = _mark_fall(ax, res, stp[-1], dth[-1], _color(i), unmarked)
    ax.axhline(dth_star, color=NOMINAL_COLOR, lw=2.0, label=f"nominal fixed point θ̇* = {dth_star:.4f} rad/s")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("step index (0 = before the first impact)")
    ax.set_ylabel(rf"$\dot\theta$ at $\theta$ = {section:.4f} rad (rad/s)")
    ax.set_title(title or f"Poincaré map at θ = {section:.4f} rad: θ̇ at each crossing vs the nominal fixed point")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _finish(fig, path)


# -- Fig. 6: joint positions -----------------------------------------------------------------
def joint_positions(res: SimResult, gait, path=None, steps: int = 4, title: str | None = None) -> Figure:
    """q1..q5 vs time over the first ``steps`` steps, with the references dashed (Fig. 6).

    The references are the virtual constraints phi_a(theta(t)) for q2..q5 and,
    for the unactuated q1, its value on the constraint surface
    theta - phi_2(theta)/2, all evaluated at the run's own theta(t). Lines are
    broken at the impacts (the joints are relabeled there); the impacts are
    the dotted vertical lines.

    Parameters
    ----------
    res : SimResult
        The run.
    gait : Gait
        The gait whose references are drawn.
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    steps : int
        Steps shown (from the start).
    title : str, optional
        The figure's title; default: a description of what it shows.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if len(res.impact_t) >= steps >= 1:
        t_end = float(res.impact_t[steps - 1])
    else:
        t_end = float(res.t[-1])
    ref = gait.q_star(res.theta)
    t, q, r = _break_at_steps(res, res.t, res.q, ref)
    keep = np.isnan(t) | (t <= t_end + 1e-12)
    # drop the NaN separators past the window too
    last = np.flatnonzero(~np.isnan(t) & keep)
    keep[last[-1] + 1 :] = False
    t, q, r = t[keep], q[keep], r[keep]
    n_steps = int(np.sum(res.impact_t <= t_end + 1e-12))
    fig = _new_figure((10.0, 10.5))
    axes = fig.subplots(5, 1, sharex=True)
    for j, ax in enumerate(axes):
        c = f"C{j}"
        ax.plot(t, q[:, j], "-", color=c, lw=1.6)
        ax.plot(t, r[:, j], "--", color="k", lw=1.0)
        _mark_impacts(ax, res.impact_t, t_max=t_end, label=False)
        name = _JOINT_NAMES[j].split(" ", 1)[1]
        ax.set_ylabel(f"q{j + 1}, {name}\n(rad)", fontsize=9)
        ax.grid(alpha=0.3)
    handles = [
        Line2D([], [], color="C0", lw=1.6, label="run (one colour per joint)"),
        Line2D(
            [],
            [],
            color="k",
            ls="--",
            lw=1.0,
            label=r"reference $\varphi_a(\theta(t))$; for q1: $\theta-\varphi_2(\theta)/2$",
        ),
        Line2D([], [], color="0.55", ls=":", lw=0.9, label="impact"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=9)
    axes[-1].set_xlabel("time t (s)")
    axes[-1].set_xlim(float(res.t[0]), t_end)
    fig.suptitle(title or f"Joint positions over the first {n_steps} steps (solid) and their references (dashed)")
    return _finish(fig, path)


# -- Fig. 3: Riccati eigenvalues ---------------------------------------------------------------
def riccati_eigenvalues(solution, path=None, steps: int = 2, title: str | None = None) -> Figure:
    """Eigenvalues of P(t) over ``steps`` periods on a log axis, with the jumps at the impacts (Fig. 3).

    The periodic solution on [0+, T-] is repeated ``steps`` times; at each
    impact t = kT the eigenvalues jump from those of P(T-) to those of P(0+)
    (drawn as the vertical segments); the impact instants are the dotted lines.
    Eigenvalues are sorted ascending at each instant (lambda_1 smallest).

    Parameters
    ----------
    solution : PeriodicRiccatiSolution
        The periodic solution (P of (16), or Z of (17)).
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    steps : int
        Periods shown.
    title : str, optional
        The figure's title; default: a description of what it shows.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ev = np.asarray(solution.eigenvalues)
    t = np.asarray(solution.t)
    T = float(solution.period)
    n = ev.shape[1]
    tt = np.concatenate([t + k * T for k in range(steps)])
    ee = np.concatenate([ev for _ in range(steps)])
    fig = _new_figure((9.0, 5.5))
    ax = fig.add_subplot()
    for i in range(n):
        ax.plot(tt, ee[:, i], "-", color=f"C{i % 10}", lw=1.4, label=rf"$\lambda_{{{i + 1}}}$")
    _mark_impacts(ax, [k * T for k in range(steps + 1)], color="k", ls=":", lw=1.0)
    ax.set_yscale("log")
    ax.set_xlim(0.0, steps * T)
    ax.set_xlabel("time t (s)")
    name = "P" if getattr(solution, "direction", "backward") == "backward" else "Z"
    ax.set_ylabel(f"eigenvalues of {name}(t) (mixed units of x⊥)")
    gam = getattr(solution, "gamma", None)
    gtxt = f", γ = {gam:.4g}" if gam is not None else ""
    ax.set_title(
        title
        or f"Eigenvalues of the periodic Riccati solution {name}(t) "
        f"({n}×{n}{gtxt}) over {steps} steps; jumps at impacts"
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=min(n + 1, 5), loc="best")
    return _finish(fig, path)


# -- Figs. 9, 17: estimation ---------------------------------------------------------------
def estimation_error(
    res: SimResult, error=None, path=None, which: str = "velocity", title: str | None = None
) -> Figure:
    """Estimation errors vs time (Fig. 17: velocity errors xi_2 = dq^ - dq, 5 components).

    The first sample of each step after an impact is masked out (the logged
    estimate is still in the previous step's labels there, see
    :func:`step_start_mask`). Lines are broken at the impacts (dotted lines).

    Parameters
    ----------
    res : SimResult
    error : ndarray (M, 10), optional
        Estimate minus true state (``controller.estimate_error(res.q, res.dq,
        res.controller_state)``); by default ``res.controller_state[:, :10] - (q, dq)``.
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    which : {"velocity", "position", "both"}
        xi_2 (rad/s), xi_1 (rad) or both panels.
    title : str, optional
        The figure's title; default: a description of what it shows.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If ``which`` is not one of the above, ``error`` has not the shape (M, 2n), or it is not given and the run
        has no observer state.
    """
    if which not in ("velocity", "position", "both"):
        raise ValueError(f"which must be 'velocity', 'position' or 'both'; got {which!r}")
    n = res.n
    if error is None:
        z = np.asarray(res.controller_state)
        if z.ndim != 2 or z.shape[1] < 2 * n:
            raise ValueError("the run has no observer state: pass the estimation error explicitly")
        error = z[:, : 2 * n] - np.hstack([res.q, res.dq])
    err = np.array(error, dtype=float)
    if err.shape != (len(res.t), 2 * n):
        raise ValueError(f"error must have shape ({len(res.t)}, {2 * n}); got {err.shape}")
    err[step_start_mask(res)] = np.nan
    t, err = _break_at_steps(res, res.t, err)
    panels = {
        "velocity": [("velocity", slice(n, 2 * n))],
        "position": [("position", slice(0, n))],
        "both": [("position", slice(0, n)), ("velocity", slice(n, 2 * n))],
    }[which]
    fig = _new_figure((10.0, 4.2 * len(panels) + 0.6))
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0])
    for ax, (kind, sl) in zip(axes, panels):
        unit = "rad/s" if kind == "velocity" else "rad"
        for j, col in enumerate(range(sl.start, sl.stop)):
            rms = np.sqrt(np.nanmean(err[:, col] ** 2))
            if kind == "velocity":
                lab = rf"$\xi_{{2,{j + 1}}} = \hat{{\dot q}}_{j + 1} - \dot q_{j + 1}$, RMS {rms:.3g} {unit}"
            else:
                lab = rf"$\xi_{{1,{j + 1}}} = \hat q_{j + 1} - q_{j + 1}$, RMS {rms:.3g} {unit}"
            ax.plot(t, err[:, col], "-", color=f"C{j}", lw=1.1, label=lab)
        _mark_impacts(ax, res.impact_t)
        ax.axhline(0.0, color="0.3", lw=0.6)
        ax.set_ylabel(f"{kind} estimation error ({unit})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", ncol=2)
    axes[-1].set_xlabel("time t (s)")
    default = {
        "velocity": "Velocity estimation errors ξ₂ = estimated − true joint velocities",
        "position": "Position estimation errors ξ₁ = estimated − true joint angles",
        "both": "Estimation errors ξ = estimated − true state",
    }[which]
    fig.suptitle(title or default + " (first sample after each impact masked)")
    return _finish(fig, path)


def q1_estimate(
    res: SimResult, measured_q1, path=None, step: int = 0, estimate=None, title: str | None = None
) -> Figure:
    """Measured, estimated and true q1 along one step (Fig. 9).

    Parameters
    ----------
    res : SimResult
        Run with an observer; the estimate of q1 is ``res.controller_state[:, 0]``
        unless ``estimate`` is given.
    measured_q1 : array_like (M,)
        The (noisy) measurement of q1 at each sample (e.g. from the IMU).
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    step : int
        Which step to show (0 = until the first impact). The first sample of a
        step after an impact is left out (the estimate is still in the previous
        step's labels there).
    estimate : array_like (M,), optional
        Estimated q1 at each sample.
    title : str, optional
        The figure's title; default: a description of what it shows.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If ``measured_q1`` has not one value per sample, there is no estimate, or the step has no sample.
    """
    meas = np.asarray(measured_q1, dtype=float).reshape(-1)
    if meas.shape != res.t.shape:
        raise ValueError(f"measured_q1 must have {len(res.t)} samples; got {meas.shape}")
    if estimate is None:
        z = np.asarray(res.controller_state)
        if z.ndim != 2 or z.shape[1] < 1:
            raise ValueError("the run has no observer state: pass the estimate explicitly")
        estimate = z[:, 0]
    est = np.asarray(estimate, dtype=float).reshape(-1)
    sel = (res.step == step) & ~step_start_mask(res)
    if not np.any(sel):
        raise ValueError(f"the run has no samples in step {step}")
    t, m, e, q = res.t[sel], meas[sel], est[sel], res.q[sel, 0]
    rms_m = np.sqrt(np.mean((m - q) ** 2))
    rms_e = np.sqrt(np.mean((e - q) ** 2))
    fig = _new_figure((9.0, 5.5))
    ax = fig.add_subplot()
    ax.plot(t, m, "-", color="0.6", lw=0.8, label=f"measured q1 (RMS error {rms_m:.3g} rad)")
    ax.plot(t, e, "-", color="red", lw=1.6, label=f"estimated q1 (RMS error {rms_e:.3g} rad)")
    ax.plot(t, q, "--", color="k", lw=1.4, label="true q1")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("q1, stance tibia angle (rad)")
    ax.set_title(title or f"Estimation of q1 by the observer along step {step}: measured vs estimated vs true")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="best")
    return _finish(fig, path)


# -- Fig. 19: tracking error --------------------------------------------------------------------
# e(t), E(t) and E at the impacts are defined once, in hinfwalk.sim.metrics
tracking_error = _metrics.tracking_error
cumulative_error = _metrics.cumulative_tracking_error
cumulative_tracking_error_per_step = _metrics.cumulative_tracking_error_per_step


#: Values of e(t) below this (rad) are numerically zero (the simulator's tolerances are 1e-9): they are
#: not allowed to set the lower limit of the log axis of Fig. 19.
TRACKING_ERROR_FLOOR = 1e-8


def _log_floor(values, floor: float) -> float:
    """The decade below the smallest value of ``values`` that exceeds ``floor`` (``floor`` if none does)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > floor)]
    return float(10.0 ** np.floor(np.log10(v.min()))) if len(v) else floor


def cumulative_tracking_error(
    runs, gait, path=None, title: str | None = None, floor: float = TRACKING_ERROR_FLOOR
) -> Figure:
    """Cumulative tracking error E(t) of several runs (Fig. 19), with e(t) above it.

    Bottom panel: E(t) = int_0^t ||q_a - phi_a(theta)||_2 dt (rad s), dots at
    the impacts (the values of :func:`cumulative_tracking_error_per_step`).
    Top panel: the instantaneous error e(t) (rad), log scale. Its lower limit
    is the decade below the smallest e(t) above ``floor``; smaller values (a
    run that starts on the orbit has e = 0 at first, or ~1e-15 from round-off)
    are drawn on the lower edge instead of stretching the axis down to 1e-15.
    A run that fell says so in the legend and ends with an X in both panels.

    Parameters
    ----------
    runs : list of (label, SimResult) or SimResult
    gait : Gait
    path : str or Path, optional
        PNG written atomically.
    title : str, optional
    floor : float
        e(t) (rad) at or below this is numerically zero (default
        :data:`TRACKING_ERROR_FLOOR` = 1e-8 rad).

    Returns
    -------
    matplotlib.figure.Figure
    """
    runs = _as_runs(runs)
    fig = _new_figure((10.0, 7.5))
    ax_e, ax_E = fig.subplots(2, 1, sharex=True, height_ratios=[1, 1.6])
    errors = [tracking_error(res, gait) for _, res in runs]
    bottom = min(_log_floor(e, floor) for e in errors)
    unmarked_e = unmarked_E = True
    for i, ((label, res), e) in enumerate(zip(runs, errors)):
        c = _color(i)
        E = cumulative_error(res, gait)
        per = cumulative_tracking_error_per_step(res, gait)
        t_b, e_b = _break_at_steps(res, res.t, e)
        ax_e.plot(t_b, np.maximum(e_b, bottom), "-", color=c, lw=0.9, label=fall_label(label, res))
        what = f"E = {E[-1]:.4g} rad s after {res.steps} steps ({res.t[-1]:.2f} s)" if len(E) else "no samples"
        ax_E.plot(
            res.t,
            E,
            "-",
            color=c,
            lw=1.6,
            label=f"{label}: {what}" if res.completed else f"{fall_label(label, res)}; {what}",
        )
        ax_E.plot(res.impact_t, per, "o", color=c, ms=4)
        if len(E):
            unmarked_e = _mark_fall(ax_e, res, res.t[-1], max(e[-1], bottom), c, unmarked_e)
            unmarked_E = _mark_fall(ax_E, res, res.t[-1], E[-1], c, unmarked_E)
    ax_e.set_yscale("log")
    ax_e.set_ylim(bottom=bottom)
    ax_e.set_ylabel(r"$e(t) = \|q_a - \varphi_a(\theta)\|_2$ (rad)")
    ax_e.grid(alpha=0.3, which="both")
    ax_e.legend(fontsize=8, loc="best")
    ax_e.set_title(f"instantaneous tracking error (values below {bottom:.0e} rad drawn on the lower edge)")
    ax_E.set_xlabel("time t (s)")
    ax_E.set_ylabel(r"$E(t) = \int_0^t e\,dt$ (rad s)")
    ax_E.grid(alpha=0.3)
    ax_E.legend(fontsize=8, loc="upper left")
    ax_E.set_title("cumulative tracking error (dots: values at the impacts)")
    fig.suptitle(title or "Cumulative tracking error of the virtual constraints")
    return _finish(fig, path)


# -- stick figures -------------------------------------------------------------------------------
def _footholds(res: SimResult, model) -> np.ndarray:
    """World positions of every foothold: the stance foot of each step, the last one included (K+1, 2)."""
    starts = np.flatnonzero(np.r_[True, step_start_mask(res)[1:]])
    return np.asarray(res.stance_foot)[starts]


def _ground_line(feet: np.ndarray, x_lo: float, x_hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear ground through the footholds (sorted in x), extended flat to [x_lo, x_hi]."""
    f = feet[np.argsort(feet[:, 0])]
    x = np.r_[min(x_lo, f[0, 0]), f[:, 0], max(x_hi, f[-1, 0])]
    y = np.r_[f[0, 1], f[:, 1], f[-1, 1]]
    return x, y


def stick_figures(res: SimResult, model, path=None, every: float = 0.1, title: str | None = None) -> Figure:
    """Snapshots of the walk in world coordinates every ``every`` seconds (stance foot from ``res.stance_foot``).

    Snapshots are coloured by time (colour bar); the ground is drawn through
    the footholds (triangles), so steps on virtual slopes show.

    Parameters
    ----------
    res : SimResult
        The run.
    model : HybridBipedModel
        The robot drawn (its points).
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    every : float
        Time between snapshots (s), > 0.
    title : str, optional
        The figure's title; default: a description of what it shows.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If ``every`` is not positive.
    """
    if every <= 0:
        raise ValueError("every must be positive")
    times = np.arange(res.t[0], res.t[-1] + 1e-12, every)
    idx = np.unique(np.clip(np.searchsorted(res.t, times - 1e-12), 0, len(res.t) - 1))
    pts = model.points(res.q[idx])
    origin = res.stance_foot[idx]
    xs = np.concatenate([pts[k][:, 0] + origin[:, 0] for k in pts])
    ys = np.concatenate([pts[k][:, 1] + origin[:, 1] for k in pts])
    feet = _footholds(res, model)
    xs, ys = np.r_[xs, feet[:, 0]], np.r_[ys, feet[:, 1]]
    x_lo, x_hi = float(xs.min()) - 0.1, float(xs.max()) + 0.1
    y_lo, y_hi = min(float(ys.min()), 0.0) - 0.08, float(ys.max()) + 0.08
    width = float(np.clip(2.6 * (x_hi - x_lo) + 2.0, 7.0, 28.0))
    height = float(np.clip((width - 2.0) * (y_hi - y_lo) / (x_hi - x_lo) + 1.3, 3.0, 9.0))
    fig = _new_figure((width, height))
    ax = fig.add_subplot()
    cmap = matplotlib.colormaps["viridis"]
    norm = Normalize(
        vmin=float(res.t[idx[0]]), vmax=float(res.t[idx[-1]]) if len(idx) > 1 else float(res.t[idx[0]]) + 1
    )
    for i in idx:
        draw_robot(ax, model, res.q[i], origin=res.stance_foot[i], color=cmap(norm(res.t[i])), alpha=0.8, lw=1.5)
    gx, gy = _ground_line(feet, x_lo, x_hi)
    ax.plot(gx, gy, "-", color="0.35", lw=1.5, label="ground")
    ax.plot(feet[:, 0], feet[:, 1], "^", color="0.2", ms=6, label="footholds")
    sm = ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="time t (s)", fraction=0.03, pad=0.01)
    ax.set_aspect("equal")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_xlabel("x, forward (m)")
    ax.set_ylabel("y, up (m)")
    dist = float(res.stance_foot[-1, 0] - res.stance_foot[0, 0])
    ax.set_title(
        title or f"Stick figures every {every:g} s: {res.steps} steps, {dist:.2f} m in {res.t[-1] - res.t[0]:.2f} s"
    )
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.2)
    return _finish(fig, path)


# -- robustness: speed recovery and the gains near the impact -----------------------------------
def speed_recovery(panels, nominal_speed: float, path=None, title: str | None = None) -> Figure:
    """Average speed per step after a disturbance, one panel per disturbance, one line per controller.

    A run that fell ends with an X at its last step (and says so in the legend).

    Parameters
    ----------
    panels : list of (panel title, list of (label, SimResult))
        E.g. ``[("push of 10 N s at mid-step 1", [("H-inf", res), ...]), ("one 5 degree up-slope step", [...])]``.
    nominal_speed : float
        The gait's speed (m/s), drawn as the blue line with a +-2 % band.
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    title : str, optional
        The figure's title; default: a description of what it shows.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from ..sim.metrics import recovery_steps, speed_per_step

    fig = _new_figure((6.0 * len(panels), 4.8))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (ptitle, runs) in zip(axes, panels):
        for i, (label, res) in enumerate(_as_runs(runs)):
            v = speed_per_step(res)
            k = np.arange(1, len(v) + 1)
            rec = recovery_steps(v, nominal_speed, after=1) if len(v) > 1 else None
            tag = f"{label}: back within 2 % after {rec} steps" if rec is not None else f"{label}: not back within 2 %"
            if not res.completed:
                tag = f"{label}: FELL after {res.steps} steps"
            ax.plot(k, v, "o-", color=_color(i), ms=4, lw=1.3, label=tag)
            if not res.completed and len(v):
                ax.plot([k[-1]], [v[-1]], color=_color(i), **FALL_MARKER)
        ax.axhline(nominal_speed, color=NOMINAL_COLOR, lw=2.0, label=f"nominal {nominal_speed:.3f} m/s")
        ax.axhspan(0.98 * nominal_speed, 1.02 * nominal_speed, color=NOMINAL_COLOR, alpha=0.1)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("step (1 = the step after the first impact)")
        ax.set_ylabel("average speed of the step (m/s)")
        ax.set_title(ptitle)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle(title or "How fast the walking speed returns after a disturbance")
    return _finish(fig, path)


def gain_profiles(profiles, path=None, title: str | None = None) -> Figure:
    """The eta gain and the I gain of transverse designs along the period (log scale).

    ``profiles`` is a list of ``(label, dict)`` from
    :func:`hinfwalk.experiments.robustness.gain_profile`.

    Parameters
    ----------
    profiles : list of (str, dict)
        The designs' labels and gain profiles.
    path : str or path-like, optional
        Where to save the figure as a PNG (:func:`save_figure`); None: not saved.
    title : str, optional
        The figure's title; default: a description of what it shows.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _new_figure((10.0, 6.5))
    ax_e, ax_i = fig.subplots(2, 1, sharex=True)
    for i, (label, p) in enumerate(profiles):
        inner = slice(0, len(p["s"]) - 1)
        ax_e.plot(
            p["s"][inner],
            p["eta"][inner],
            "-",
            color=_color(i),
            lw=1.5,
            label=f"{label}: max/mid {p['eta_max_ratio']:.2f}",
        )
        ax_i.plot(
            p["s"][inner],
            np.maximum(p["I"][inner], 1e-6),
            "-",
            color=_color(i),
            lw=1.5,
            label=f"{label}: mid-step {p['I_mid']:.3g}",
        )
    ax_e.set_yscale("log")
    ax_e.set_ylabel(r"max $|K_{\eta}|$ (1/s$^2$)")
    ax_e.grid(alpha=0.3, which="both")
    ax_e.legend(fontsize=8)
    ax_e.set_title("gain on η (the pre-impact rise comes from the jump condition)")
    ax_i.set_yscale("log")
    ax_i.set_ylabel(r"max $|K_I|$")
    ax_i.set_xlabel("s = t / T (0: just after the impact, 1: just before the next)")
    ax_i.grid(alpha=0.3, which="both")
    ax_i.legend(fontsize=8)
    ax_i.set_title("gain on I = θ̇² − θ̇*² (speed regulation)")
    fig.suptitle(title or "Transverse state-feedback gains K = B2ᵀP along the step")
    return _finish(fig, path)
