"""General periodic differential Riccati equation with an impact jump.

Problem
-------
``direction="backward"`` (the control equation, paper eq. (16))::

    -dP/dt = A(t)^T P + P A(t) + Q(t) + P S(t) P,   t in (0, T),
    P(T-)  = J^T P(0+) J + W.

``direction="forward"`` (the filter equation, paper eq. (17))::

    dP/dt = A(t) P + P A(t)^T + Q(t) + P S(t) P,    t in (0, T),
    P(0+) = J P(T-) J^T + W.

``Q``, ``S`` are symmetric, ``S`` may be indefinite (H-infinity). The jump
conditions are the equality versions (with margin ``W >= 0``) of the
inequalities (23) ``P(T-) >= J^T P(0+) J`` and, for the filter,
``Z(0+) >= J Z(T-) J^T``. The latter is the form that follows from the
Lyapunov function of the paper's (20), which is written with ``Z^-1``; (24) as
printed uses ``Z`` directly, but inverting ``Z^-1(T-) >= J^T Z^-1(0+) J`` gives
``Z(0+) >= J Z(T-) J^T``.

Method
------
The forward equation is mapped onto the backward one by the time reversal
``tau = T - t``: ``Zhat(tau) = Z(T - tau)`` satisfies the backward equation with
``A -> A(T - tau)^T``, ``Q -> Q(T - tau)``, ``S -> S(T - tau)``; since
``Zhat(T-) = Z(0+)`` and ``Zhat(0+) = Z(T-)`` the jump becomes
``Zhat(T-) = Jhat^T Zhat(0+) Jhat + W`` with ``Jhat = J^T``. Only the backward
case is solved.

Let ``Phi`` be the flow map of one period, ``P(T-) = X -> P(0+) = Phi(X)``
(see :mod:`hinfwalk.riccati._flows` for the fourth-order Magnus / Moebius
integration, or ``method="ode"`` for :func:`scipy.integrate.solve_ivp`). The
periodic solution is the fixed point ``X = J^T Phi(X) J + W``. Its
derivative is ``dPhi[X] = Psi^T X Psi`` with ``Psi`` the transition matrix from
0 to T of the closed loop ``A_cl = A + S P`` (the linearized DRE is
``-dX/dt = X A_cl + A_cl^T X``), so one Newton step for
``G(X) = X - J^T Phi(X) J - W`` solves the Stein equation

    D - M^T D M = -G(X),    M = Psi J,

(:func:`scipy.linalg.solve_discrete_lyapunov`).

How the fixed point is actually computed. The one-period map is available in
closed *scattering* form ``Phi(X) = a + b^T X (I - g X)^-1 b`` (the Magnus tree
root, or for ``method="ode"`` the integrated scattering equations), and so is
``T(X) = J^T Phi(X) J + W`` (parameters ``J^T a J + W, b J, g``). Value
iteration ``X_k+1 = T(X_k)`` started from ``X_0 = W`` is monotone from below
when ``Q >= 0`` (it is the finite-horizon game over ``k`` periods, increasing
to the minimal, stabilizing periodic solution), but it converges only
linearly (rate ``rho(M)^2``). It is therefore run by *doubling*: composing the
map with itself (star product) gives ``T^2, T^4, ..., T^(2^k)`` and
``T^(2^k)(X_0)`` converges quadratically, without ever forming exponentially
growing matrices (a structure-preserving doubling algorithm for the periodic
problem). Newton's method with the Stein equation above (with a backtracking
line search on ``||G||``) is used when doubling is unavailable or stagnates
above ``tol``, and after a general-``Q`` fallback to plain value iterations.
The first experiments used value iterations + Newton only, as often
described; close to the optimal gamma Newton then converged to
non-stabilizing, indefinite fixed points, which doubling avoids. If the result
is not valid (e.g. ``X = 0`` is itself a fixed point when ``Q = 0`` and
``W = 0``) the iteration is restarted once from ``X = W + c I``. With
``Q >= 0`` an escape of the iterates proves that no positive semidefinite
periodic solution exists (comparison theorem), and the error says in which
period of the value iteration and at what time the escape happens.

A solution is returned only if it is bounded (``||P|| <= bound``, no passage
through infinity), positive definite at every grid point, stabilizing (the
spectral radius of ``M`` is below 1) and periodic on the grid to 1e-6
(relative; very close to the optimal gamma the closed loop ``A + S P`` has
huge gains, the grid values are then dominated by rounding and the solution
is refused as ill-conditioned). Otherwise :class:`RiccatiError` is raised.
"""

from __future__ import annotations

import warnings

import numpy as np

from hinfwalk._validation import as_array, check_positive

from ._coefficients import Coefficient, Reversed, as_coefficient
from ._flows import EscapeError, MagnusFlow, OdeFlow, compose, first_escape, gauss_points, lft_apply, sym
from .solution import PeriodicRiccatiSolution, RiccatiError

__all__ = ["solve_periodic_dre"]

_VI_MAX = 10  # plain value iterations before Newton (when doubling is not available)
_VI_TOL = 1e-2  # ... or until the relative change is below this
_DOUBLING_MAX = 60  # at most 2^60 periods of value iteration
_DOUBLING_TOL = 1e-13
_DOUBLING_ACCEPT = 1e-8  # a doubling that stagnated below this is kept if Newton cannot improve it
_PERIODICITY_GUARD = 1e-6  # a grid solution less periodic than this is refused (ill-conditioning)
_NOISE_STEP = 1e-6  # Newton step (relative) accepted as converged when it no longer decreases ||G|| (rounding level)
_METHODS = ("magnus", "ode")
_DIRECTIONS = ("backward", "forward")


def solve_periodic_dre(
    A,
    Q,
    S,
    period: float,
    jump,
    *,
    direction: str = "backward",
    jump_weight=None,
    n_grid: int = 2000,
    grid=None,
    method: str = "magnus",
    tol: float = 1e-11,
    max_iter: int = 60,
    bound: float = 1e12,
    ode_options: dict | None = None,
) -> PeriodicRiccatiSolution:
    """Periodic solution of a differential Riccati equation with an impact jump.

    Backward (``direction="backward"``)::

        -dP/dt = A^T P + P A + Q + P S P,   P(T-) = J^T P(0+) J + W;

    forward (``direction="forward"``)::

        dP/dt = A P + P A^T + Q + P S P,    P(0+) = J P(T-) J^T + W.

    Parameters
    ----------
    A : array_like (n, n), callable or (t_samples (N,), values (N, n, n))
        State matrix (1/s), constant, a function of ``t`` in seconds, or samples
        interpolated with a cubic spline.
    Q : same forms, shape (n, n)
        Symmetric constant term.
    S : same forms, shape (n, n)
        Symmetric (possibly indefinite) quadratic-term weight.
    period : float
        Period ``T`` in seconds (> 0).
    jump : array_like, shape (n, n)
        Impact matrix ``J``, ``x(0+) = J x(T-)``; may be singular.
    direction : {"backward", "forward"}
        Which of the two forms above.
    jump_weight : array_like (n, n) or float, optional
        ``W``, symmetric positive semidefinite (a scalar ``w`` means ``w I``).
        Default 0.
    n_grid : int
        Number of grid points (>= 5) of the uniform grid on ``[0, T]``.
    grid : array_like, shape (N,), optional
        Explicit grid (strictly increasing, from 0 to ``period``); overrides ``n_grid``.
    method : {"magnus", "ode"}
        ``"magnus"``: fourth-order Magnus / Moebius integration on the grid
        (fast, the default); ``"ode"``: :func:`scipy.integrate.solve_ivp`
        (DOP853, rtol 1e-12), a slow independent reference.
    tol : float
        Convergence tolerance on the relative Newton step.
    max_iter : int
        Maximal number of Newton iterations.
    bound : float
        ``||P||_F`` above which the solution counts as escaped.
    ode_options : dict, optional
        Extra keyword arguments for ``solve_ivp`` (``method="ode"`` only).

    Returns
    -------
    PeriodicRiccatiSolution
        With ``gamma`` and ``eps`` set to None.

    Raises
    ------
    ValueError
        On invalid inputs (the message names the argument and expected shape).
    RiccatiError
        If no bounded, positive definite, stabilizing periodic solution is found.
    """
    period = check_positive(period, "period")
    A_c = as_coefficient(A, "A", (None, None), period)
    n = A_c.shape[0]
    if A_c.shape != (n, n):
        raise ValueError(f"A must be square, shape (n, n); got shape {A_c.shape}")
    Q_c = as_coefficient(Q, "Q", (n, n), period)
    S_c = as_coefficient(S, "S", (n, n), period)
    return solve_riccati_flow(
        A_c,
        Q_c,
        S_c,
        period,
        jump,
        direction=direction,
        jump_weight=jump_weight,
        n_grid=n_grid,
        grid=grid,
        method=method,
        tol=tol,
        max_iter=max_iter,
        bound=bound,
        ode_options=ode_options,
        gamma=None,
        eps=None,
    )


# --------------------------------------------------------------------------- helpers
def _parse_options(period, n, jump, direction, jump_weight, n_grid, grid, method, tol, max_iter, bound):
    if direction not in _DIRECTIONS:
        raise ValueError(f"direction must be one of {_DIRECTIONS}; got {direction!r}")
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}; got {method!r}")
    J = as_array(jump, "jump", (n, n))
    if jump_weight is None:
        W = np.zeros((n, n))
    elif np.ndim(jump_weight) == 0:
        W = check_positive(jump_weight, "jump_weight", strict=False) * np.eye(n)
    else:
        W = as_array(jump_weight, "jump_weight", (n, n))
        if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(W).max())):
            raise ValueError("jump_weight must be symmetric")
        W = sym(W)
        if np.linalg.eigvalsh(W)[0] < -1e-12 * max(1.0, np.abs(W).max()):
            raise ValueError("jump_weight must be positive semidefinite")
    if grid is None:
        if isinstance(n_grid, bool) or not isinstance(n_grid, (int, np.integer)) or n_grid < 5:
            raise ValueError(f"n_grid must be an integer >= 5; got {n_grid!r}")
        tt = np.linspace(0.0, period, int(n_grid))
    else:
        tt = np.array(as_array(grid, "grid", (None,)))
        if tt.size < 5:
            raise ValueError(f"grid must have at least 5 points; got {tt.size}")
        if np.any(np.diff(tt) <= 0):
            raise ValueError("grid must be strictly increasing")
        if abs(tt[0]) > 1e-12 * period or abs(tt[-1] - period) > 1e-12 * period:
            raise ValueError(f"grid must run from 0 to period = {period:g} s; got [{tt[0]:g}, {tt[-1]:g}]")
        tt[0], tt[-1] = 0.0, period
    tol = check_positive(tol, "tol")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1; got {max_iter!r}")
    bound = check_positive(bound, "bound")
    return J, W, tt, tol, int(max_iter), bound


def _symmetric_values(values: np.ndarray, name: str) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(values)))) if values.size else 1.0
    asym = float(np.max(np.abs(values - np.swapaxes(values, -1, -2)))) if values.size else 0.0
    if asym > 1e-10 * scale:
        raise ValueError(f"{name} must be symmetric; max |{name} - {name}^T| = {asym:.3g}")
    return sym(values)


def fd_derivative(t: np.ndarray, P: np.ndarray, points: int = 9) -> np.ndarray:
    """Finite-difference ``dP/dt`` of order ``points - 1`` on a (non-uniform) grid.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Strictly increasing times (s), N >= 5.
    P : ndarray, shape (N, ...)
        Samples.
    points : int
        Stencil width (default 9 points: eighth order; at most N).

    Returns
    -------
    ndarray, shape (N, ...)
        Centered stencils in the interior, one-sided at the two ends (the
        weights come from the Vandermonde system on locally scaled abscissae).
    """
    N = t.size
    m = min(points, N)
    start = np.clip(np.arange(N) - m // 2, 0, N - m)
    idx = start[:, None] + np.arange(m)
    h = t[idx[:, -1]] - t[idx[:, 0]]
    x = (t[idx] - t[:, None]) / h[:, None]
    V = x[:, None, :] ** np.arange(m)[None, :, None]
    rhs = np.zeros((N, m))
    rhs[:, 1] = 1.0
    w = np.linalg.solve(V, rhs[..., None])[..., 0] / h[:, None]
    return np.einsum("nk,nk...->n...", w, P[idx])


def _locate_vi(flow, chain, X, periods, start, locate=True):
    """Locate the escape of value iteration: ``chain[j]`` is ``T^(2^j)`` and ``chain[-1]``
    escapes from ``X`` (reached after ``periods`` periods). Binary descent to the period
    in which it happens, then the time within that period (skipped if not ``locate``)."""
    if not locate:
        return EscapeError(None, "||P|| -> inf in the value iteration")
    for j in range(len(chain) - 2, -1, -1):
        try:
            X, _ = lft_apply(chain[j], X, flow.bound)
            periods += 1 << j
        except EscapeError:
            pass
    exc = flow.locate(X)
    if periods:
        return EscapeError(
            exc.time, f"{exc.detail}; in period {periods + 1} of the value iteration backward from P(T-) = {start}"
        )
    return exc


def _doubling(pm, J, W, X0, bound, flow, monotone, start, tol, locate=True):
    """Value iteration ``X -> T(X) = J^T Phi(X) J + W`` accelerated by doubling.

    ``T`` is a scattering map ``(J^T a J + W, b J, g)``; composing it with itself
    gives ``T^2, T^4, ...`` (star product), so ``T^(2^k)(X0)`` converges
    quadratically (error ~ rho(M)^(2^k)) to the fixed point attracting ``X0``.

    Returns ``(X, doublings, change)`` (``change`` = last relative change), or
    ``(None, doublings, inf)`` if it cannot be used (then plain value
    iteration and Newton take over). Raises EscapeError if the value iteration
    escapes and ``monotone`` (``Q >= 0``, ``X0 >= 0``: every positive
    semidefinite periodic solution would bound the iterates from above, so none
    exists).
    """
    a, b, g = pm
    D = (sym(J.T @ a @ J) + W, b @ J, g)
    chain = [D]
    try:
        V, _ = lft_apply(D, X0, bound)
    except EscapeError:
        if monotone:
            raise _locate_vi(flow, chain, X0, 0, start, locate) from None
        return None, 0, np.inf
    tiny = np.finfo(float).tiny
    prev = change = np.inf
    k = 0
    for k in range(1, _DOUBLING_MAX + 1):
        D2, ok = compose(D, D)
        if ok and np.linalg.norm(D2[0]) > bound:
            ok = False
        if not ok:  # from 0, T^(2^k) escapes
            if monotone:
                raise _locate_vi(flow, chain, D[0], 1 << (k - 1), "0", locate) from None
            return None, k, np.inf
        try:
            V2, _ = lft_apply(D2, X0, bound)
        except EscapeError:
            if monotone:
                raise _locate_vi(flow, chain, V, 1 << (k - 1), start, locate) from None
            return None, k, np.inf
        chain.append(D2)
        change = np.linalg.norm(V2 - V) / max(np.linalg.norm(V2), tiny)
        D, V = D2, V2
        if change <= min(tol, _DOUBLING_TOL) or (change < 1e-8 and change >= prev):
            break
        prev = change
    return V, k, change


def _fixed_point(flow, J, W, P, tol, max_iter, monotone, start, locate=True):
    """Solve ``X = J^T Phi(X) J + W``; returns ``(X, Psi_cl, iterations)``.

    Doubling (quadratically convergent value iteration) when the period map is
    available in scattering form; if it is not, or did not reach ``tol``, plain
    value iterations followed by damped Newton. Raises EscapeError or
    RiccatiError("no_convergence").
    """
    JT = J.T

    def T_map(X):
        P0, Psi = flow.apply(X)
        return sym(JT @ P0 @ J) + W, Psi

    tiny = np.finfo(float).tiny
    iters = 0
    pm = flow.period_map()
    X = None
    dbl_change = np.inf
    if pm is not None:
        X, iters, dbl_change = _doubling(pm, J, W, P, flow.bound, flow, monotone, start, tol, locate)
        if X is not None and dbl_change <= tol:
            _, Psi = T_map(X)
            return X, Psi, iters
    if X is not None:
        P = X
    else:
        for _ in range(_VI_MAX):
            Xn, Psi = T_map(P)
            iters += 1
            change = np.linalg.norm(Xn - P) / max(np.linalg.norm(Xn), tiny)
            P = Xn
            if change < _VI_TOL:
                break
    TP, Psi = T_map(P)
    G = P - TP
    gn = np.linalg.norm(G)
    step = np.inf
    for _ in range(max_iter):
        pn = max(np.linalg.norm(P), tiny)
        M = Psi @ J
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                from scipy.linalg import solve_discrete_lyapunov  # lazy: scipy.linalg costs ~0.3 s to import

                D = sym(solve_discrete_lyapunov(M.T, -G))
        except (np.linalg.LinAlgError, ValueError):
            raise RiccatiError("no_convergence", "singular Stein equation in the Newton step") from None
        if not np.all(np.isfinite(D)):
            raise RiccatiError("no_convergence", "non-finite Newton step")
        step = np.linalg.norm(D) / pn
        if step <= tol:
            P = P + D
            iters += 1
            TP, Psi = T_map(P)
            return P, Psi, iters
        tau, accepted = 1.0, False
        while tau >= 2.0**-30:
            Pc = P + tau * D
            try:
                TPc, Psic = T_map(Pc)
                Gc = Pc - TPc
                gc = np.linalg.norm(Gc)
                accepted = bool(np.isfinite(gc) and gc <= (1.0 - 1e-4 * tau) * gn)
            except EscapeError:
                accepted = False
            if accepted:
                break
            tau *= 0.5
        if not accepted:
            if step <= _NOISE_STEP or dbl_change <= _DOUBLING_ACCEPT:
                # ||G|| is at the rounding level (the map is ill-conditioned near the optimal
                # gamma): further steps cannot decrease it; the doubling result stands.
                return P, Psi, iters
            raise RiccatiError("no_convergence", f"line search failed (relative Newton step {step:.2e})")
        P, G, gn, Psi = Pc, Gc, gc, Psic
        iters += 1
        if tau * step <= tol:
            return P, Psi, iters
    raise RiccatiError("no_convergence", f"{max_iter} Newton iterations, last relative step {step:.2e}")


def solve_riccati_flow(
    A_c: Coefficient,
    Q_c: Coefficient,
    S_c: Coefficient,
    period,
    jump,
    *,
    direction,
    jump_weight,
    n_grid,
    grid,
    method,
    tol,
    max_iter,
    bound,
    ode_options,
    gamma,
    eps,
    q_psd=None,
):
    """Solve the periodic DRE given validated coefficients (in the direction's own clock).

    ``q_psd``: True if ``Q(t) >= 0`` is known (then escapes from 0 prove infeasibility);
    None to check on the evaluation points.
    """
    n = A_c.shape[0]
    J, W, tt, tol, max_iter, bound = _parse_options(
        period, n, jump, direction, jump_weight, n_grid, grid, method, tol, max_iter, bound
    )
    forward = direction == "forward"
    T = period
    if forward:  # time reversal tau = T - t onto the backward form, J -> J^T
        Ab, Qb, Sb, Jb = Reversed(A_c, T, transpose=True), Reversed(Q_c, T), Reversed(S_c, T), J.T
        tb = T - tt[::-1]
        tb[0], tb[-1] = 0.0, T
    else:
        Ab, Qb, Sb, Jb, tb = A_c, Q_c, S_c, J, tt

    def to_t(tau):  # backward-form clock -> the equation's clock
        if tau is None:
            return None
        return float(T - tau) if forward else float(tau)

    def fail(kind, detail, tau=None):
        return RiccatiError(kind, detail, time=to_t(tau), gamma=gamma)

    # ---- build the flow map
    if method == "magnus":
        g = gauss_points(tb)
        A_g = Ab.eval(g)
        Q_g = _symmetric_values(Qb.eval(g), "Q")
        S_g = _symmetric_values(Sb.eval(g), "S")
        q_psd = _psd(Q_c, Q_g) if q_psd is None else q_psd
        try:
            flow = MagnusFlow(tb, A_g, Q_g, S_g, bound, q_psd)
        except EscapeError as exc:
            raise fail("finite_escape", exc.detail, exc.time) from None
    else:
        Qn = _symmetric_values(Qb.eval(tb), "Q")
        _symmetric_values(Sb.eval(tb), "S")
        q_psd = _psd(Q_c, Qn) if q_psd is None else q_psd
        flow = OdeFlow(tb, Ab, _SymView(Qb), _SymView(Sb), bound, ode_options, q_psd)

    # ---- fixed point (with one restart from a larger initial value)
    q_scale = float(np.max(np.linalg.norm(Qb.eval(tb), axis=(-2, -1)))) * T
    c = max(1.0, float(np.linalg.norm(W)), q_scale)
    w_name = "W" if np.any(W) else "0"
    starts = [(W, w_name), (W + c * np.eye(n), f"{w_name} + {c:.3g} I")]
    errors = []
    found = False
    for attempt, (X0, start) in enumerate(starts):
        try:
            X, Psi, iters = _fixed_point(flow, Jb, W, X0, tol, max_iter, q_psd, start, locate=attempt == 0)
            Pg = _validate(flow, X, Psi, Jb, W, tb, bound, fail)
        except EscapeError as exc:
            errors.append(fail("finite_escape", exc.detail, exc.time))
            if q_psd and attempt == 0:
                # Q >= 0: the value iteration from W stays below every periodic solution
                # (which is >= W), so its escape proves that none exists.
                break
            continue
        except RiccatiError as exc:
            errors.append(exc if exc.gamma == gamma else fail(exc.kind, exc.detail))
            continue
        found = True
        break
    if not found:
        raise errors[0]

    M = Psi @ Jb
    rho = float(np.max(np.abs(np.linalg.eigvals(M))))

    # ---- back to the equation's own clock
    if forward:
        Pt = Pg[::-1].copy()
        mono = M.T
    else:
        Pt = Pg
        mono = M
    An = A_c.eval(tt)
    Qn = sym(np.asarray(Q_c.eval(tt)))
    Sn = sym(np.asarray(S_c.eval(tt)))
    AP = An @ Pt if forward else np.swapaxes(An, -1, -2) @ Pt
    rhs = AP + np.swapaxes(AP, -1, -2) + Qn + Pt @ Sn @ Pt
    dPdt = rhs if forward else -rhs
    fd = fd_derivative(tt, Pt)
    res = np.linalg.norm(fd - dPdt, axis=(-2, -1)) / np.maximum(1.0, np.linalg.norm(dPdt, axis=(-2, -1)))
    if forward:
        gap = Pt[0] - J @ Pt[-1] @ J.T
        ref = Pt[0]
    else:
        gap = Pt[-1] - J.T @ Pt[0] @ J
        ref = Pt[-1]
    per_res = float(np.linalg.norm(gap - W) / max(np.linalg.norm(ref), np.finfo(float).tiny))
    margin = float(np.linalg.eigvalsh(sym(gap))[0])
    return PeriodicRiccatiSolution(
        t=tt,
        P=Pt,
        dPdt=dPdt,
        period=T,
        jump=J,
        jump_weight=W,
        direction=direction,
        method=method,
        gamma=gamma,
        eps=eps,
        iterations=int(iters),
        converged=True,
        residual=float(np.max(res)),
        periodicity_residual=per_res,
        jump_margin=margin,
        spectral_radius=rho,
        monodromy=mono,
    )


def _validate(flow, X, Psi, Jb, W, tb, bound, fail):
    """Grid values from the fixed point, checked for escape, definiteness and stability."""
    Pg, escaped = flow.grid(X)
    esc = first_escape(tb, Pg, escaped, bound)
    if esc is not None:
        raise esc
    try:
        np.linalg.cholesky(Pg)
        pd = True
    except np.linalg.LinAlgError:
        pd = False
    if not pd:
        lam = np.linalg.eigvalsh(Pg)[:, 0]
        bad = np.flatnonzero(lam <= 0)
        if bad.size:
            k = bad[-1]
            raise fail("not_positive_definite", f"min eigenvalue {lam[k]:.3g}", tb[k])
    rho = float(np.max(np.abs(np.linalg.eigvals(Psi @ Jb))))
    if not rho < 1.0:
        raise fail("not_stabilizing", f"spectral radius of the closed-loop monodromy {rho:.6g} >= 1")

    def periodicity(Pg):
        return np.linalg.norm(Pg[-1] - Jb.T @ Pg[0] @ Jb - W) / max(np.linalg.norm(Pg[-1]), np.finfo(float).tiny)

    per = periodicity(Pg)
    if not per <= _PERIODICITY_GUARD:
        raise fail(
            "no_convergence",
            f"the grid solution is periodic only to {per:.2e} (relative); "
            "the problem is too ill-conditioned (gamma too close to its optimum?)",
        )
    return Pg


def _psd(Q_c: Coefficient, values: np.ndarray) -> bool:
    """``Q >= 0`` at the evaluation points (up to rounding)."""
    vals = np.asarray(Q_c.eval1(0.0))[None] if Q_c.constant else values.reshape((-1,) + values.shape[-2:])
    scale = max(1.0, float(np.max(np.abs(vals))))
    return bool(np.linalg.eigvalsh(sym(vals)).min() >= -1e-12 * scale)


class _SymView(Coefficient):
    """Symmetrized view of a coefficient (for the ODE right-hand side)."""

    def __init__(self, parent: Coefficient) -> None:
        super().__init__()
        self.parent = parent
        self.name = parent.name
        self.shape = parent.shape
        self.constant = parent.constant

    def _eval(self, ts):
        return sym(np.asarray(self.parent.eval(ts)))

    def eval1(self, t):
        return sym(np.asarray(self.parent.eval1(t)))
