"""Accurate integration of the flow up to the next impact, with the variational equation.

The flow is integrated by :func:`scipy.integrate.solve_ivp` (``DOP853``, tight
tolerances). The first guard crossing in the guard's direction where the guard
is enabled ends the segment; its time is first bracketed by the integrator's
event detection on the dense output and then refined by Newton's method on the
flow itself, re-integrating from the start of the step that contains it,

.. math::

    t_{k+1} = t_k - \\frac{g(x(t_k))}{\\nabla g(x(t_k))^T f(x(t_k))},

until the correction is below 1e-14 of the time scale (the impact time is then
as accurate as the integration). With ``variational=True`` the transition
matrix :math:`\\Phi(t) = \\partial x(t)/\\partial x(t_0)` is integrated along,
:math:`\\dot\\Phi = f_x \\Phi`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .system import HybridSystem

__all__ = ["FlowSegment", "Guard", "integrate_segment", "system_guard", "saltation"]


@dataclass(frozen=True)
class Guard:
    """What ends a segment: ``g(x)`` with its gradient, a crossing direction and where it is enabled.

    Attributes
    ----------
    value : callable x -> (float, ndarray (N,))
        ``g(x)`` and ``dg/dx``.
    direction : int
        +1 (``g`` increasing through zero) or -1.
    enabled : callable x -> bool
        Whether a crossing at ``x`` counts.
    """

    value: object
    direction: int
    enabled: object = field(default=lambda x: True)


def system_guard(system: HybridSystem) -> Guard:
    """The impact guard of a hybrid system as a :class:`Guard`.

    Parameters
    ----------
    system : HybridSystem
        The system (its ``guard``, ``guard_direction`` and ``enabled``).

    Returns
    -------
    Guard
    """
    return Guard(value=system.guard, direction=system.guard_direction, enabled=system.enabled)


@dataclass(frozen=True, eq=False)
class FlowSegment:
    """The flow from ``t0`` to an impact (or to the end of the time span).

    Attributes
    ----------
    t0, t_end : float
        Start and end times (s).
    x0, x_end : ndarray (N,)
        States at ``t0`` and ``t_end`` (just before the impact when ``event``).
    event : bool
        True if the segment ends at a guard crossing.
    transition : ndarray (N, N) or None
        :math:`\\Phi(t_{end}, t_0)` when integrated with ``variational=True``.
    pieces : list of (t_lo, t_hi, callable)
        Dense output: each callable maps times in ``[t_lo, t_hi]`` to states (N, k).
    """

    t0: float
    t_end: float
    x0: np.ndarray
    x_end: np.ndarray
    event: bool
    transition: np.ndarray | None
    pieces: list = field(repr=False)

    def state(self, t) -> np.ndarray:
        """Dense states at times ``t`` (array (k,)) inside the segment: shape (k, N).

        Parameters
        ----------
        t : float or (k,) array_like
            Times (s) in ``[t0, t_end]``.

        Returns
        -------
        (k, N) array

        Raises
        ------
        ValueError
            If a time is outside the segment.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = self.x0.size
        out = np.empty((t.size, n))
        for i, ti in enumerate(t):
            for lo, hi, fn in self.pieces:
                if lo - 1e-12 <= ti <= hi + 1e-12:
                    out[i] = fn(min(max(ti, lo), hi))[:n]
                    break
            else:
                raise ValueError(f"t = {ti:.6g} s is outside the segment [{self.t0:.6g}, {self.t_end:.6g}] s")
        return out


def saltation(
    reset_jacobian: np.ndarray, f_minus: np.ndarray, f_plus: np.ndarray | None, guard_gradient: np.ndarray
) -> np.ndarray:
    """Jacobian of "flow to the guard, then reset" at a transversal crossing (the saltation matrix).

    .. math::

        S = \\Delta_x \\left(I - \\frac{f^- \\nabla g^T}{\\nabla g^T f^-}\\right)

    maps a perturbation of the pre-impact state (at the nominal impact time) to
    the perturbation of the post-impact state *on the post-impact section*
    reached at the perturbed impact time, projected along ``f_plus`` when it is
    given (``None`` keeps the time shift in the state).

    Parameters
    ----------
    reset_jacobian : ndarray (N, N)
    f_minus : ndarray (N,)
        Flow just before the impact.
    f_plus : ndarray (N,) or None
        Unused by the formula (the shift along the post-impact flow is part of the state); kept for symmetry.
    guard_gradient : ndarray (N,)

    Returns
    -------
    ndarray (N, N)
    """
    gf = float(guard_gradient @ f_minus)
    if abs(gf) < 1e-300:
        raise ValueError("the orbit grazes the guard (grad g . f = 0): no saltation matrix")
    return reset_jacobian @ (np.eye(f_minus.size) - np.outer(f_minus, guard_gradient) / gf)


def integrate_segment(
    system: HybridSystem,
    x0,
    t_span,
    *,
    u=None,
    w=None,
    guard: Guard | None = None,
    variational: bool = False,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    max_step: float = np.inf,
    ignore_before: float | None = None,
) -> FlowSegment:
    """Integrate from ``x0`` until the first enabled guard crossing or the end of ``t_span``.

    Parameters
    ----------
    system : HybridSystem
    x0 : array_like (N,)
    t_span : (float, float)
        Start time and the latest end time (s).
    u, w : callable t -> ndarray, optional
        Input and disturbance along time (zero if omitted).
    guard : Guard, optional
        What ends the segment (for a hybrid system pass :func:`system_guard`); none: integrate to ``t_span[1]``.
    variational : bool
        Also integrate the transition matrix.
    rtol, atol : float
        Tolerances of ``DOP853``.
    max_step : float
        Largest step (s).
    ignore_before : float, optional
        Crossings within this time after ``t_span[0]`` are ignored (default 1e-9 of the span): a segment that
        starts on the guard (a foot just lifted) does not end at once.

    Returns
    -------
    FlowSegment
    """
    n = system.n_x
    x0 = np.asarray(x0, dtype=float).reshape(n)
    t0, t1 = float(t_span[0]), float(t_span[1])
    if not t1 > t0:
        raise ValueError(f"t_span must be increasing; got {t_span!r}")
    zero_u, zero_w = np.zeros(system.n_u), np.zeros(system.n_w)
    uf = (lambda t: zero_u) if u is None else u
    wf = (lambda t: zero_w) if w is None else w
    if variational:
        fv = system.fast_variational

        def rhs(t, y):
            return fv(y[:n], y[n:], uf(t), wf(t))

        y0 = np.concatenate([x0, np.eye(n).ravel(order="F")])
    else:
        ff = system.fast["flow"]

        def rhs(t, y):
            return ff(y, uf(t), wf(t))

        y0 = x0.copy()
    skip = 1e-9 * (t1 - t0) if ignore_before is None else float(ignore_before)
    opts = dict(method="DOP853", rtol=rtol, atol=atol, max_step=max_step)
    pieces = []
    events = None
    if guard is not None:

        def ev(t, y):
            return guard.value(y[:n])[0]

        ev.terminal = True
        ev.direction = guard.direction
        events = [ev]
    t_cur, y = t0, y0
    while True:
        sol = solve_ivp(rhs, (t_cur, t1), y, events=events, dense_output=True, **opts)
        if sol.status == -1:
            raise RuntimeError(f"integration of {system.name!r} failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        if sol.status == 1 and len(sol.t_events[0]):
            te = float(sol.t_events[0][0])
            ts = float(sol.t[-2]) if sol.t.size >= 2 and sol.t[-2] < te else t_cur
            ys = sol.sol(ts) if ts > t_cur else y
            te, ye = _refine(rhs, guard, ts, np.asarray(ys), te, n, opts)
            pieces.append((t_cur, te, sol.sol))
            if te - t0 <= skip or not guard.enabled(ye[:n]):
                # not an impact (too early, or the guard is off there): step past the root and go on
                nudge = max(skip, 1e-9 * max(1.0, abs(te)), 1e-6 * (t1 - t0))
                tn = min(te + nudge, t1)
                r = solve_ivp(rhs, (te, tn), ye, dense_output=True, **opts)
                # the dense output must cover the nudge too (grid points can fall inside it)
                pieces.append((te, tn, r.sol))
                t_cur, y = tn, r.y[:, -1]
                if tn >= t1:
                    break
                continue
            return FlowSegment(
                t0=t0,
                t_end=te,
                x0=x0,
                x_end=ye[:n].copy(),
                event=True,
                transition=ye[n:].reshape(n, n, order="F").copy() if variational else None,
                pieces=pieces,
            )
        pieces.append((t_cur, float(sol.t[-1]), sol.sol))
        y = sol.y[:, -1]
        t_cur = float(sol.t[-1])
        break
    return FlowSegment(
        t0=t0,
        t_end=t_cur,
        x0=x0,
        x_end=np.asarray(y[:n]).copy(),
        event=False,
        transition=np.asarray(y[n:]).reshape(n, n, order="F").copy() if variational else None,
        pieces=pieces,
    )


def _refine(rhs, guard: Guard, ts: float, ys: np.ndarray, te: float, n: int, opts: dict):
    """Newton on g(x(t)) = 0, re-integrating from the step start (ts, ys)."""
    tk = te
    yk = ys
    for _ in range(8):
        if tk > ts:
            r = solve_ivp(rhs, (ts, tk), ys, **opts)
            yk = r.y[:, -1]
        else:
            yk = ys
        g, gx = guard.value(yk[:n])
        gdot = float(gx @ rhs(tk, yk)[:n])
        if gdot == 0.0:
            break
        dt = -g / gdot
        tk = tk + dt
        if abs(dt) <= 1e-14 * max(1.0, abs(tk)):
            r = solve_ivp(rhs, (ts, tk), ys, **opts) if tk > ts else None
            yk = r.y[:, -1] if r is not None else ys
            break
    return tk, np.asarray(yk)
