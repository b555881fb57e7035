"""Closed-loop simulation of a hybrid or smooth system with event handling.

The plant is integrated by the classical fourth-order Runge-Kutta method with a
fixed step ``dt``. A guard crossing (in the guard's direction, where the guard
is enabled) inside a step is located by Newton's method on the length of a
partial Runge-Kutta step from the step's start, safeguarded by bisection,
until :math:`|g| \\le 10^{-12}` (so the impact time is that of the discrete
flow to round-off); the reset is applied there, the controller's ``jump`` too,
and the integration goes on from the impact.

Two modes: ``sample_time=None`` evaluates the controller at every Runge-Kutta
stage and integrates its internal state with the plant (the idealized
continuous closed loop, used by the certificates); a ``sample_time`` holds the
input over each sample (zero-order hold), the measurement being taken at the
start of the sample, and integrates the controller's internal state with the
held input and measurement (a sampled-data controller).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validation import check_positive
from .control import OrbitalController
from .system import HybridSystem

__all__ = ["Trajectory", "simulate"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated closed-loop motion.

    Attributes
    ----------
    t : ndarray (M,)
        Times (s) at the end of every integration step (and at events).
    x : ndarray (M, N)
    u : ndarray (M, m)
        Input applied over the step that ends at ``t`` (the last one at events).
    z : ndarray (M, n_z)
        Controller state.
    impacts : list of dict
        ``{"t", "x_minus", "x_plus", "z_plus"}`` per impact.
    crossings : list of dict
        ``{"t", "x", "z"}`` per crossing of the recording section (``section=``).
    status : str
        ``"completed"``, ``"failed"`` (``failure`` said so) or ``"diverged"``.
    reason : str
    meta : dict
        ``dt``, ``sample_time`` and the controller's name.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    z: np.ndarray
    impacts: list
    crossings: list
    status: str
    reason: str = ""
    meta: dict = field(default_factory=dict)


def _rk4(fun, t, y, h):
    k1 = fun(t, y)
    k2 = fun(t + 0.5 * h, y + 0.5 * h * k1)
    k3 = fun(t + 0.5 * h, y + 0.5 * h * k2)
    k4 = fun(t + h, y + h * k3)
    return y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def _locate(fun, t, y, h, gfun, n):
    """Length d in (0, h] of the partial RK4 step at which g = 0 (Newton, bisection safeguard)."""
    lo, hi = 0.0, h
    g_lo = gfun(y[:n])[0]
    d = h * 0.5
    yd = y
    for _ in range(60):
        yd = _rk4(fun, t, y, d)
        g, gx = gfun(yd[:n])
        if abs(g) <= 1e-12:
            break
        if (g > 0) == (g_lo > 0):
            lo, g_lo = d, g
        else:
            hi = d
        slope = float(gx @ fun(t + d, yd)[:n])
        dn = d - g / slope if slope != 0 else 0.5 * (lo + hi)
        d = dn if lo < dn < hi else 0.5 * (lo + hi)
        if hi - lo < 1e-15 * max(1.0, h):
            break
    return d, yd


def _guard_crossing(system, f_step, t, y, y_new, h, n, t_last_event, min_step_time):
    """``("impact", d, y(t + d))`` if the guard is crossed in its direction within the step (and enabled), else None."""
    guard = system.guard
    g0, _ = guard(y[:n])
    g1, _ = guard(y_new[:n])
    dirn = system.guard_direction
    if (dirn > 0 and g0 < 0 <= g1) or (dirn < 0 and g0 > 0 >= g1):
        d, yd = _locate(f_step, t, y, h, guard, n)
        if system.enabled(yd[:n]) and t + d - t_last_event > min_step_time:
            return ("impact", d, yd)
    return None


def _section_crossing(sec, f_step, t, y, y_new, h, n, crossing_after):
    """The record of a section crossing (negative to positive) within the step, or None."""
    s0, s1 = sec(y[:n])[0], sec(y_new[:n])[0]
    if s0 < 0 <= s1 and t + h > crossing_after:
        d, yd = _locate(f_step, t, y, h, sec, n)
        return {"t": t + d, "x": yd[:n].copy(), "z": yd[n:].copy()}
    return None


def simulate(
    system: HybridSystem,
    x0,
    *,
    controller: OrbitalController | None = None,
    t_final: float = 10.0,
    impacts: int | None = None,
    crossings: int | None = None,
    section=None,
    dt: float = 1e-3,
    sample_time: float | None = None,
    z0=None,
    disturbance=None,
    measurement_noise=None,
    failure=None,
    bound: float = 1e6,
    min_step_time: float = 1e-6,
    crossing_after: float = 0.0,
) -> Trajectory:
    """Simulate from ``x0`` until ``t_final``, a number of impacts or of section crossings.

    Parameters
    ----------
    system : HybridSystem
    x0 : array_like (N,)
    controller : OrbitalController, optional
        None: ``u = 0``.
    t_final : float
        End time (s).
    impacts : int, optional
        Stop after this many impacts.
    crossings : int, optional
        Stop after this many crossings of ``section``.
    section : (x_s, normal), optional
        A hyperplane whose crossings (``normal . (x - x_s)`` from negative to positive) are recorded.
    dt : float
        Runge-Kutta step (s).
    sample_time : float, optional
        Sampled-data controller (a multiple of ``dt``); None: continuous.
    z0 : array_like, optional
        Controller state at the start (default ``controller.initial_state(x0)``).
    disturbance : callable t -> ndarray (p,), optional
        ``w(t)``.
    measurement_noise : callable t -> ndarray, optional
        Added to the measurement (the output or the state).
    failure : callable x -> str or None, optional
        A reason string ends the run as ``"failed"`` (a fall).
    bound : float
        A state beyond this norm ends the run as ``"diverged"``.
    min_step_time : float
        Guard crossings within this time after an impact (or the start) are ignored.
    crossing_after : float
        Section crossings before this time are not recorded (s).

    Returns
    -------
    Trajectory
    """
    n = system.n_x
    x = np.asarray(x0, dtype=float).reshape(n).copy()
    dt = check_positive(dt, "dt")
    check_positive(t_final, "t_final")
    ctrl = controller
    nz = ctrl.n_z if ctrl is not None else 0
    z = (
        (ctrl.initial_state(x) if z0 is None else np.asarray(z0, float).reshape(nz))
        if ctrl is not None
        else np.zeros(0)
    )
    m = system.n_u
    zero_w = np.zeros(system.n_w)
    wf = (lambda t: zero_w) if disturbance is None else disturbance
    if sample_time is not None:
        sample_time = check_positive(sample_time, "sample_time")
        substeps = max(1, int(round(sample_time / dt)))
        if abs(substeps * dt - sample_time) > 1e-9 * sample_time:
            raise ValueError(f"sample_time ({sample_time:g} s) must be a multiple of dt ({dt:g} s)")
    flow = system.fast["flow"]

    def measure(t, xx):
        y = xx if (ctrl is None or ctrl.measures == "state") else system.output(xx)[0]
        return y if measurement_noise is None else y + measurement_noise(t)

    if sample_time is None:

        def fun(t, y):
            xx, zz = y[:n], y[n:]
            if ctrl is None:
                return flow(xx, np.zeros(m), wf(t))
            meas = measure(t, xx)
            uu = ctrl.control(t, zz, meas)
            return np.concatenate([flow(xx, uu, wf(t)), ctrl.derivative(t, zz, meas, uu)])

    held = {"u": np.zeros(m), "y": None}

    def fun_held(t, y):
        xx, zz = y[:n], y[n:]
        dx = flow(xx, held["u"], wf(t))
        if nz:
            return np.concatenate([dx, ctrl.derivative(t, zz, held["y"], held["u"])])
        return dx

    f_step = fun if sample_time is None else fun_held
    guard = system.guard if system.hybrid else None
    sec = None
    if section is not None:
        xs, ns = np.asarray(section[0], float), np.asarray(section[1], float)
        sec = lambda xx: (float(ns @ (xx - xs)), ns)  # noqa: E731
    T, X, U, Z = [0.0], [x.copy()], [np.zeros(m)], [z.copy()]
    imp, crs = [], []
    t, y = 0.0, np.concatenate([x, z])
    t_last_event = 0.0
    status, reason = "completed", ""
    k = 0
    n_steps = int(np.ceil(t_final / dt - 1e-9))
    while k < n_steps and t < t_final - 1e-12:
        if sample_time is not None and k % substeps == 0:
            held["y"] = measure(t, y[:n])
            held["u"] = ctrl.control(t, y[n:], held["y"]) if ctrl is not None else np.zeros(m)
        h = min(dt, t_final - t)
        y_new = _rk4(f_step, t, y, h)
        u_now = (
            held["u"]
            if sample_time is not None
            else (ctrl.control(t, y[n:], measure(t, y[:n])) if ctrl is not None else np.zeros(m))
        )
        event = None
        if guard is not None and t + h - t_last_event > min_step_time:
            event = _guard_crossing(system, f_step, t, y, y_new, h, n, t_last_event, min_step_time)
        if sec is not None and event is None:
            crossing = _section_crossing(sec, f_step, t, y, y_new, h, n, crossing_after)
            if crossing is not None:
                crs.append(crossing)
        if event is not None:
            _, d, yd = event
            t = t + d
            xm = yd[:n].copy()
            xp = system.reset(xm)[0]
            zp = ctrl.jump(yd[n:]) if ctrl is not None else yd[n:]
            imp.append({"t": t, "x_minus": xm, "x_plus": xp.copy(), "z_plus": np.asarray(zp, float).copy()})
            y = np.concatenate([xp, zp])
            t_last_event = t
            # a partial step: the sample clock keeps its grid
            T.append(t), X.append(xp.copy()), U.append(np.asarray(u_now, float)), Z.append(np.asarray(zp, float).copy())
            if impacts is not None and len(imp) >= impacts:
                break
            # finish the interrupted step so the step grid (and sample grid) stays aligned
            rest = h - d
            if rest > 1e-14:
                y = _rk4(f_step, t, y, rest)
                t += rest
            k += 1
        else:
            y = y_new
            t += h
            k += 1
        T.append(t), X.append(y[:n].copy()), U.append(np.asarray(u_now, float)), Z.append(y[n:].copy())
        if crossings is not None and len(crs) >= crossings:
            break
        if not np.all(np.isfinite(y)) or np.linalg.norm(y[:n]) > bound:
            status, reason = "diverged", f"|x| > {bound:g} at t = {t:.4g} s"
            break
        if failure is not None:
            why = failure(y[:n])
            if why:
                status, reason = "failed", f"{why} at t = {t:.4g} s"
                break
    return Trajectory(
        t=np.array(T),
        x=np.array(X),
        u=np.array(U).reshape(len(T), m),
        z=np.array(Z).reshape(len(T), nz),
        impacts=imp,
        crossings=crs,
        status=status,
        reason=reason,
        meta={"dt": dt, "sample_time": sample_time, "controller": getattr(ctrl, "name", None)},
    )
