"""State-feedback and filter Riccati equations of periodic H-infinity control.

Control equation (paper eq. (16)), backward, with the jump condition (23)::

    -dP/dt = P A + A^T P + C1^T C1 + P [gamma^-2 B1 B1^T - B2 B2^T] P + eps I,
    P(T-) = J^T P(0+) J + W,   W = eps I by default  (so P(T-) >= J^T P(0+) J).

Filter equation (paper eq. (17)), forward, coupled to P through
``A_eps = A + gamma^-2 B1 B1^T P(t)``::

    dZ/dt = A_eps Z + Z A_eps^T + B1 B1^T + Z [gamma^-2 P B2 B2^T P - C2^T C2] Z + eps I,
    Z(0+) = J Z(T-) J^T + W.

The filter jump follows from the Lyapunov function of (20), written with
``Z^-1``: ``Z^-1(T-) >= J^T Z^-1(0+) J``, i.e. ``Z(0+) >= J Z(T-) J^T``; the
paper's (24) prints it with ``Z`` in place of ``Z^-1``.

Both are solved by :func:`hinfwalk.riccati.solve_periodic_dre` (Newton on the
one-period fixed point, fourth-order Magnus / Moebius integration).
:func:`find_gamma_min` bisects on ``log gamma`` for the smallest attenuation
level with a bounded, positive definite, stabilizing periodic solution of (16).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hinfwalk._validation import check_positive

from ._coefficients import Coefficient, Combined, as_coefficient
from .periodic import solve_riccati_flow
from .solution import PeriodicRiccatiSolution, RiccatiError

__all__ = ["solve_periodic_riccati", "solve_periodic_filter_riccati", "find_gamma_min", "GammaSearch"]


def _T(X):
    return np.swapaxes(X, -1, -2)


class _HinfProblem:
    """Validated data of (16); coefficient evaluations are cached across values of gamma."""

    def __init__(self, A, B1, B2, C1, period, eps) -> None:
        self.period = check_positive(period, "period")
        self.eps = check_positive(eps, "eps", strict=False)
        self.A = as_coefficient(A, "A", (None, None), self.period)
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ValueError(f"A must be square, shape (n, n); got shape {self.A.shape}")
        self.n = n
        B1c = as_coefficient(B1, "B1", (n, None), self.period)
        B2c = as_coefficient(B2, "B2", (n, None), self.period)
        C1c = as_coefficient(C1, "C1", (None, n), self.period)
        eye, e = np.eye(n), self.eps
        self.Q = Combined(lambda c: _T(c) @ c + e * eye, [C1c], "Q", (n, n))
        self.BB1 = Combined(lambda b: b @ _T(b), [B1c], "B1 B1^T", (n, n))
        self.BB2 = Combined(lambda b: b @ _T(b), [B2c], "B2 B2^T", (n, n))

    def S(self, gamma: float) -> Coefficient:
        g2 = 1.0 / gamma**2
        return Combined(lambda b1, b2: g2 * b1 - b2, [self.BB1, self.BB2], "S", (self.n, self.n))

    def solve(
        self,
        gamma,
        jump,
        *,
        jump_weight=None,
        n_grid=2000,
        grid=None,
        method="magnus",
        tol=1e-11,
        max_iter=60,
        bound=1e12,
        ode_options=None,
    ) -> PeriodicRiccatiSolution:
        gamma = check_positive(gamma, "gamma")
        if jump_weight is None:
            jump_weight = self.eps * np.eye(self.n)
        return solve_riccati_flow(
            self.A,
            self.Q,
            self.S(gamma),
            self.period,
            jump,
            direction="backward",
            jump_weight=jump_weight,
            n_grid=n_grid,
            grid=grid,
            method=method,
            tol=tol,
            max_iter=max_iter,
            bound=bound,
            ode_options=ode_options,
            gamma=gamma,
            eps=self.eps,
            q_psd=True,
        )


def solve_periodic_riccati(A, B1, B2, C1, period, jump, gamma, eps, **kw) -> PeriodicRiccatiSolution:
    r"""Periodic solution of the H-infinity control Riccati equation (16) with jump (23).

    Backward in time, with the jump weight W (``eps I`` by default):

    .. math::

        -\dot P = P A + A^T P + C_1^T C_1 + P\big[\gamma^{-2} B_1 B_1^T - B_2 B_2^T\big] P + \varepsilon I,
        \qquad (16)

        P(T^-) = J^T P(0^+) J + W, \quad W \succeq 0 \ \ (\text{so that } x^T P(T^-) x \ge (Jx)^T P(0^+) (Jx)).
        \qquad (23)

    Parameters
    ----------
    A : array_like (n, n), callable t -> (n, n), or (t_samples (N,), values (N, n, n))
        State matrix of the (transverse) linearization, 1/s.
    B1 : same forms, shape (n, m_w)
        Disturbance input matrix.
    B2 : same forms, shape (n, m_u)
        Control input matrix.
    C1 : same forms, shape (p, n)
        Performance output matrix.
    period : float
        Period ``T`` (duration of one step) in seconds, > 0.
    jump : array_like, shape (n, n)
        Impact map ``x(0+) = J x(T-)`` (may be singular).
    gamma : float
        Attenuation level, > 0.
    eps : float
        Regularization ``eps >= 0`` (adds ``eps I`` to the constant term and is
        the default jump margin ``W = eps I``).
    **kw
        ``jump_weight`` (default ``eps * I``), ``n_grid`` (2000), ``grid``,
        ``method`` ("magnus" or "ode"), ``tol`` (1e-11), ``max_iter`` (60),
        ``bound`` (1e12), ``ode_options``; see :func:`solve_periodic_dre`.

    Returns
    -------
    PeriodicRiccatiSolution
        ``P(t)`` on the grid, with ``gamma`` and ``eps`` recorded.

    Raises
    ------
    ValueError
        On invalid inputs (the message names the argument).
    RiccatiError
        If there is no bounded, positive definite, stabilizing periodic solution
        for this ``gamma`` (finite escape, loss of definiteness, no convergence,
        or spectral radius of the closed-loop monodromy >= 1).
    """
    return _HinfProblem(A, B1, B2, C1, period, eps).solve(gamma, jump, **kw)


class _SolutionCoefficient(Coefficient):
    """P(t) of a solution on [0, T] without wrapping (T gives T-), optionally as the leading block of an
    (n, n) zero matrix.
    """

    def __init__(self, sol: PeriodicRiccatiSolution, n: int | None = None) -> None:
        super().__init__()
        self.sol = sol
        self.name = "P"
        self.k = sol.n
        n = sol.n if n is None else int(n)
        self.shape = (n, n)

    def _pad(self, P):
        if self.k == self.shape[0]:
            return P
        out = np.zeros(P.shape[:-2] + self.shape)
        out[..., : self.k, : self.k] = P
        return out

    def _eval(self, ts):
        return self._pad(self.sol.interpolate_window(ts))

    def eval1(self, t):
        return self._pad(self.sol.interpolate_window(float(t)))


def solve_periodic_filter_riccati(A, B1, B2, C2, P, period, jump, gamma, eps, **kw) -> PeriodicRiccatiSolution:
    r"""Periodic solution of the H-infinity filter Riccati equation (17) with jump (24).

    Forward in time:

    .. math::

        \dot Z = A_\varepsilon Z + Z A_\varepsilon^T + B_1 B_1^T
            + Z\big[\gamma^{-2} P B_2 B_2^T P - C_2^T C_2\big] Z + \varepsilon I, \quad
        A_\varepsilon = A + \gamma^{-2} B_1 B_1^T P(t), \qquad (17)

        Z(0^+) = J Z(T^-) J^T + W. \qquad (24)

    Parameters
    ----------
    A, B1, B2 : see :func:`solve_periodic_riccati`
    C2 : same forms, shape (q, n)
        Measured output matrix.
    P : PeriodicRiccatiSolution
        Solution of (16) for the same system, ``gamma`` and ``period``
        (evaluated by cubic Hermite interpolation between its grid points).
        It may be smaller (k x k, k < n) than the filter's state: it is then
        the cost of the leading k states, and the trailing n - k states (e.g.
        the disturbance states of a disturbance-estimating observer, which
        the control cannot move) carry no control cost (P is padded with zeros).
    period : float
        Period in seconds; must equal ``P.period``.
    jump : array_like, shape (n, n)
        Impact map ``J``.
    gamma : float
        Attenuation level (must equal ``P.gamma`` when that is set).
    eps : float
        Regularization ``eps >= 0``.
    **kw
        As for :func:`solve_periodic_riccati`; the default grid is ``P.t``.

    Returns
    -------
    PeriodicRiccatiSolution
        ``Z(t)`` with ``direction="forward"``.

    Raises
    ------
    ValueError
        On invalid inputs.
    RiccatiError
        If there is no bounded, positive definite, stabilizing periodic solution.
    """
    if not isinstance(P, PeriodicRiccatiSolution):
        raise ValueError(f"P must be a PeriodicRiccatiSolution of eq. (16); got {type(P).__name__}")
    if P.direction != "backward":
        raise ValueError("P must be a backward (control) solution, direction='backward'")
    period = check_positive(period, "period")
    if abs(period - P.period) > 1e-12 * period:
        raise ValueError(f"period must equal P.period = {P.period:g} s; got {period:g}")
    gamma = check_positive(gamma, "gamma")
    if P.gamma is not None and abs(gamma - P.gamma) > 1e-12 * gamma:
        raise ValueError(f"gamma must equal P.gamma = {P.gamma:g}; got {gamma:g}")
    eps = check_positive(eps, "eps", strict=False)
    A_c = as_coefficient(A, "A", (None, None), period)
    n = A_c.shape[0]
    if A_c.shape != (n, n) or n < P.n:
        raise ValueError(f"A must be square, shape (n, n) with n >= P.n = {P.n}; got shape {A_c.shape}")
    B1c = as_coefficient(B1, "B1", (n, None), period)
    B2c = as_coefficient(B2, "B2", (n, None), period)
    C2c = as_coefficient(C2, "C2", (None, n), period)
    Pc = _SolutionCoefficient(P, n)
    g2, eye = 1.0 / gamma**2, np.eye(n)
    A_eps = Combined(lambda a, b1, p: a + g2 * (b1 @ _T(b1)) @ p, [A_c, B1c, Pc], "A_eps", (n, n))
    Q = Combined(lambda b1: b1 @ _T(b1) + eps * eye, [B1c], "Q", (n, n))
    S = Combined(lambda p, b2, c2: g2 * (p @ b2 @ _T(b2) @ p) - _T(c2) @ c2, [Pc, B2c, C2c], "S", (n, n))
    if "grid" not in kw and "n_grid" not in kw:
        kw["grid"] = P.t
    if kw.get("jump_weight") is None:
        kw["jump_weight"] = eps * eye
    opts = dict(n_grid=2000, grid=None, method="magnus", tol=1e-11, max_iter=60, bound=1e12, ode_options=None)
    unknown = set(kw) - set(opts) - {"jump_weight"}
    if unknown:
        raise TypeError(f"unexpected keyword argument(s): {sorted(unknown)}")
    opts.update(kw)
    return solve_riccati_flow(A_eps, Q, S, period, jump, direction="forward", gamma=gamma, eps=eps, q_psd=True, **opts)


@dataclass(frozen=True, eq=False)
class GammaSearch:
    """Result of :func:`find_gamma_min`.

    Attributes
    ----------
    gamma_min : float
        Smallest ``gamma`` found with a valid periodic solution of (16).
    gamma_infeasible : float or None
        Largest ``gamma`` found without one (``gamma_infeasible < gamma_min``);
        None if every tried value down to the floor was feasible.
    rtol : float
        Requested relative resolution: ``gamma_min / gamma_infeasible <= 1 + rtol``
        on normal termination.
    history : list of (float, bool, str)
        Every tried ``(gamma, feasible, reason)``, in order; ``reason`` is
        ``"ok"`` or the :class:`RiccatiError` message.
    solution : PeriodicRiccatiSolution
        The solution at ``gamma_min``.
    converged : bool
        True if the bracket reached ``rtol`` (False if ``max_iter`` ran out or
        the floor was reached).
    """

    gamma_min: float
    gamma_infeasible: float | None
    rtol: float
    history: list = field(repr=False)
    solution: PeriodicRiccatiSolution = field(repr=False)
    converged: bool = True


def find_gamma_min(
    A,
    B1,
    B2,
    C1,
    period,
    jump,
    eps,
    *,
    gamma_low=None,
    gamma_high=None,
    rtol=1e-3,
    max_iter=60,
    progress: Callable[[float, bool], object] | None = None,
    gamma_floor=1e-9,
    gamma_ceiling=1e12,
    **kw,
) -> GammaSearch:
    """Smallest attenuation level ``gamma`` for which (16) has a valid periodic solution.

    Geometric bisection (on ``log gamma``) between a feasible and an infeasible
    value. ``gamma_high`` is multiplied by 10 until feasible (up to
    ``gamma_ceiling``); ``gamma_low`` is divided by 10 until infeasible (down to
    ``gamma_floor``). Coefficient evaluations are shared by all trials.

    Parameters
    ----------
    A, B1, B2, C1, period, jump, eps
        As for :func:`solve_periodic_riccati`.
    gamma_low, gamma_high : float, optional
        Initial bracket guesses (defaults ``gamma_high = 1`` or
        ``10 gamma_low``, ``gamma_low = gamma_high / 10``); they need not be
        correct.
    rtol : float
        Stop when ``gamma_high / gamma_low <= 1 + rtol``.
    max_iter : int
        Maximal number of bisection steps (after bracketing).
    progress : callable (gamma, ok) -> None, optional
        Called after every trial.
    gamma_floor, gamma_ceiling : float
        Limits of the bracket search.
    **kw
        Passed to :func:`solve_periodic_riccati` (``jump_weight``, ``n_grid``,
        ``grid``, ``method``, ``tol``, ``bound``, ``ode_options``); the Newton
        iteration limit keeps its default (``max_iter`` here is the bisection's).

    Returns
    -------
    GammaSearch

    Raises
    ------
    ValueError
        On invalid inputs.
    RiccatiError
        If no ``gamma <= gamma_ceiling`` is feasible (``gamma`` attribute =
        ``gamma_ceiling``, ``kind`` of the last failure).
    """
    rtol = check_positive(rtol, "rtol")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ValueError(f"max_iter must be an integer >= 0; got {max_iter!r}")
    gamma_floor = check_positive(gamma_floor, "gamma_floor")
    gamma_ceiling = check_positive(gamma_ceiling, "gamma_ceiling")
    prob = _HinfProblem(A, B1, B2, C1, period, eps)
    lo = None if gamma_low is None else check_positive(gamma_low, "gamma_low")
    if gamma_high is not None:
        hi = check_positive(gamma_high, "gamma_high")
    else:
        hi = 1.0 if lo is None else 10.0 * lo
    lo = hi / 10.0 if lo is None else lo
    if lo >= hi:
        raise ValueError(f"gamma_low must be < gamma_high; got {lo:g} >= {hi:g}")
    history: list[tuple[float, bool, str]] = []

    def trial(g):
        try:
            sol = prob.solve(g, jump, **kw)
            ok, reason, err = True, "ok", None
        except RiccatiError as exc:
            sol, ok, reason, err = None, False, str(exc), exc
        history.append((float(g), ok, reason))
        if progress is not None:
            progress(float(g), ok)
        return sol, err

    # feasible upper end
    best, err = trial(hi)
    infeasible = None
    while best is None:
        if hi >= gamma_ceiling:
            raise RiccatiError(
                err.kind, f"no feasible gamma up to {gamma_ceiling:g}; last: {err.detail}", time=err.time, gamma=hi
            )
        infeasible, hi = hi, min(hi * 10.0, gamma_ceiling)
        best, err = trial(hi)
    # infeasible lower end (unless the expansion already found one)
    floor_hit = False
    if infeasible is None:
        while True:
            sol, _ = trial(lo)
            if sol is None:
                infeasible = lo
                break
            best, hi = sol, lo
            if lo <= gamma_floor:
                floor_hit = True
                break
            lo = max(lo / 10.0, gamma_floor)
    steps = 0
    while infeasible is not None and hi / infeasible > 1.0 + rtol and steps < max_iter:
        mid = math.sqrt(hi * infeasible)
        sol, _ = trial(mid)
        if sol is None:
            infeasible = mid
        else:
            best, hi = sol, mid
        steps += 1
    converged = infeasible is not None and hi / infeasible <= 1.0 + rtol and not floor_hit
    return GammaSearch(
        gamma_min=float(hi),
        gamma_infeasible=None if infeasible is None else float(infeasible),
        rtol=rtol,
        history=history,
        solution=best,
        converged=converged,
    )
