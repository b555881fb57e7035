"""Riccati flow maps over one period, in the backward form.

Every equation is first brought to the *backward* form

    -dP/dt = A(t)^T P + P A(t) + Q(t) + P S(t) P,     t in [0, T],

with the terminal value ``P(T) = X`` given; the flow map is ``X -> P(0)``.
Two implementations are provided.

``MagnusFlow`` (method ``"magnus"``)
    ``P = Y X^-1`` where ``d/dt [X; Y] = H(t) [X; Y]`` with the Hamiltonian
    matrix ``H = [[A, S], [-Q, -A^T]]`` (then ``dP/dt = -Q - A^T P - P A - P S P``).
    On each grid interval ``[t_k, t_k+1]`` (length ``h``) the transition matrix of
    ``H`` is approximated by the fourth-order Magnus step with the two Gauss points
    ``t_k + (1/2 -+ sqrt(3)/6) h``::

        Omega_k = h/2 (H1 + H2) + sqrt(3) h^2 / 12 [H2, H1],
        Phi(t_k+1, t_k) ~ expm(Omega_k),

    all intervals exponentiated at once. The backward propagator
    ``Psi_k = expm(-Omega_k)`` maps ``[X; Y](t_k+1)`` to ``[X; Y](t_k)``; with
    ``X(t_k+1) = I`` the interval's Moebius map is
    ``P_k = (Psi21 + Psi22 P_k+1) (Psi11 + Psi12 P_k+1)^-1``.
    Because ``Psi_k`` is symplectic the same map can be written in the
    *scattering* (Redheffer) form

        P_k = alpha + beta^T P_k+1 (I - gamma P_k+1)^-1 beta,
        alpha = Psi21 Psi11^-1,  beta = Psi11^-1,  gamma = -Psi11^-1 Psi12,

    where ``alpha`` is the solution from the terminal value 0, ``beta`` its
    closed-loop transition matrix and ``gamma`` is symmetric. Two consecutive
    maps compose in closed form (the star product used by doubling algorithms)::

        K = I - gamma1 alpha2,
        beta  = beta2 K^-1 beta1,
        gamma = gamma2 + beta2 K^-1 gamma1 beta2^T,
        alpha = alpha1 + beta1^T alpha2 K^-1 beta1,

    which involves only bounded quantities (no exponentially growing
    Hamiltonian blocks). The per-interval maps are composed pairwise in a
    binary tree (log2 N batched levels), giving the whole-period map in a
    handful of vectorized operations; the values on the grid are recovered by a
    top-down sweep through the same tree. The closed-loop transition matrix over
    an interval is ``(I - gamma X)^-1 beta``, the transition matrix of
    ``A_cl = A + S P`` (the ``X`` block of the Hamiltonian flow). A solution
    passes through infinity inside an interval exactly when
    ``det(I - gamma X)`` changes sign, which is how finite escape is detected.

``OdeFlow`` (method ``"ode"``)
    :func:`scipy.integrate.solve_ivp` (DOP853, rtol 1e-12 by default) on the
    upper triangle of ``P`` together with ``Theta(t) = Psi_cl(T, t)``,
    ``dTheta/dt = -Theta A_cl(t)``. It is an independent check of the Magnus
    integrator, not meant to be fast.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "EscapeError",
    "MagnusFlow",
    "OdeFlow",
    "compose",
    "expm_batched",
    "first_escape",
    "gauss_points",
    "lft_apply",
    "sym",
]

_C1 = 0.5 - math.sqrt(3.0) / 6.0
_C2 = 0.5 + math.sqrt(3.0) / 6.0


class EscapeError(Exception):
    """Internal: the flow from the given terminal value escapes (time in the backward-form clock)."""

    def __init__(self, time: float | None, detail: str) -> None:
        super().__init__(detail)
        self.time = time
        self.detail = detail


def sym(X: np.ndarray) -> np.ndarray:
    """Symmetric part of (a stack of) square matrices."""
    return 0.5 * (X + np.swapaxes(X, -1, -2))


def _T(X: np.ndarray) -> np.ndarray:
    return np.swapaxes(X, -1, -2)


def gauss_points(tt: np.ndarray) -> np.ndarray:
    """Two Gauss-Legendre points per grid interval, shape ``(len(tt) - 1, 2)``."""
    h = np.diff(tt)
    return np.stack([tt[:-1] + _C1 * h, tt[:-1] + _C2 * h], axis=1)


_EXPM_THETA = 0.5  # matrices are scaled by 2^-s to 1-norm <= theta before the Taylor series
_EXPM_TOL = 2.0**-54


def _taylor_degree(theta: float) -> int:
    """Smallest degree m with theta^(m+1) / (m+1)! * e^theta <= 2^-54 (remainder bound)."""
    m = 1
    while theta ** (m + 1) / math.factorial(m + 1) * math.exp(theta) > _EXPM_TOL and m < 30:
        m += 1
    return m


def expm_batched(X: np.ndarray) -> np.ndarray:
    """Matrix exponential of a stack ``(L, m, m)`` of matrices, vectorized.

    Scaling and squaring with a Taylor polynomial evaluated by the
    Paterson-Stockmeyer scheme. Each matrix gets its own scaling ``2^-s`` so that
    its 1-norm is at most 0.5; the degree is the smallest for which the Taylor
    remainder bound is below 2^-54 for the largest scaled norm (degree <= 14).
    For the short Magnus steps used here (``h ||H|| << 1``) this needs no
    squarings and about five batched matrix products, much cheaper than
    calling :func:`scipy.linalg.expm` matrix by matrix.
    """
    X = np.asarray(X, dtype=float)
    L, m, _ = X.shape
    norms = np.abs(X).sum(axis=-2).max(axis=-1)
    if not np.all(np.isfinite(norms)):
        return np.full_like(X, np.nan)
    with np.errstate(divide="ignore"):
        s = np.where(norms > _EXPM_THETA, np.ceil(np.log2(norms / _EXPM_THETA)), 0.0).astype(int)
    s = np.maximum(s, 0)
    Xs = X * np.ldexp(1.0, -s)[:, None, None]
    theta = float(np.max(norms * np.ldexp(1.0, -s))) if L else 0.0
    deg = _taylor_degree(max(theta, 1e-300))
    c = [1.0 / math.factorial(k) for k in range(deg + 1)]
    p = max(1, math.isqrt(deg + 1))
    if p * p < deg + 1:
        p += 1
    pw = [None, Xs]
    for _ in range(2, p + 1):
        pw.append(pw[-1] @ Xs)
    q = deg // p + 1

    diag = np.arange(m) * (m + 1)

    def block(j):
        B = np.zeros_like(Xs)
        for i in range(1, p):
            k = j * p + i
            if k <= deg:
                B += c[k] * pw[i]
        B.reshape(L, m * m)[:, diag] += c[j * p]
        return B

    E = block(q - 1)
    for j in range(q - 2, -1, -1):
        E = block(j) + E @ pw[p]
    smax = int(s.max()) if L else 0
    for k in range(smax):
        idx = np.flatnonzero(s > k)
        E[idx] = E[idx] @ E[idx]
    return E


def _hamiltonian(A, S, Q):
    """Stack of ``[[A, S], [-Q, -A^T]]``."""
    L, n, _ = A.shape
    H = np.empty((L, 2 * n, 2 * n))
    H[:, :n, :n] = A
    H[:, :n, n:] = S
    H[:, n:, :n] = -Q
    H[:, n:, n:] = -_T(A)
    return H


_COND_EIGH = 1e4  # above this (estimated) condition number X^-1 is formed by eigh


def _inverse_pd(X):
    """Inverse of (a stack of) symmetric positive definite matrices, or None if not PD.

    LU-based after a Cholesky test; for ill-conditioned matrices (``||X|| ||X^-1|| > 1e4``) the
    inverse is formed from the eigendecomposition instead, which keeps every
    eigen-component accurate relative to itself (the Cholesky inverse only
    guarantees ``eps cond(X) ||X^-1||`` in norm, which would swamp the tiny
    eigenvalues of ``X^-1`` that matter in the information form).
    """
    try:
        np.linalg.cholesky(X)  # positive definiteness test
        Xi = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        return None
    kappa = np.linalg.norm(X, axis=(-2, -1)) * np.linalg.norm(Xi, axis=(-2, -1))
    bad = kappa > _COND_EIGH
    if np.any(bad):
        if X.ndim == 2:
            lam, V = np.linalg.eigh(X)
            if lam[0] <= 0:
                return None
            return sym((V / lam) @ V.T)
        lam, V = np.linalg.eigh(X[bad])
        if np.any(lam[:, 0] <= 0):
            return None
        Xi[bad] = (V / lam[:, None, :]) @ _T(V)
    return sym(Xi)


def _apply(a, b, g, X):
    """Scattering map ``X -> a + b^T X (I - g X)^-1 b`` (batched); returns (P, Psi_cl, sign det K).

    If every ``X`` is positive definite the equivalent information form
    ``a + b^T (X^-1 - g)^-1 b``, ``Psi_cl = X^-1 (X^-1 - g)^-1 b``, is used: when
    ``X`` is large (close to the optimal gamma) it avoids the cancellation in
    ``X (I - g X)^-1`` and keeps the result accurate relative to ``||P||``.
    (``det(I - g X) = det(X) det(X^-1 - g)`` has the sign of ``det(X^-1 - g)``.)
    """
    n = X.shape[-1]
    Xi = _inverse_pd(X)
    if Xi is not None:
        M = sym(Xi - g)
        Z = np.linalg.solve(M, b)
        P = sym(a + _T(b) @ Z)
        sign, _ = np.linalg.slogdet(M)
        return P, Xi @ Z, sign
    K = np.eye(n) - g @ X
    Y = np.linalg.solve(K, b)
    P = sym(a + _T(b) @ X @ Y)
    sign, _ = np.linalg.slogdet(K)
    return P, Y, sign


def _compose(a1, b1, g1, a2, b2, g2):
    """Star product: map of [t_a, t_c] from the maps of [t_a, t_b] (1) and [t_b, t_c] (2)."""
    n = a1.shape[-1]
    K = np.eye(n) - g1 @ a2
    Y = np.linalg.solve(K, np.concatenate([b1, g1], axis=-1))
    Y1, Y2 = Y[..., :n], Y[..., n:]
    beta = b2 @ Y1
    gam = sym(g2 + b2 @ Y2 @ _T(b2))
    alpha = sym(a1 + _T(b1) @ a2 @ Y1)
    sign, _ = np.linalg.slogdet(K)
    return alpha, beta, gam, sign


def _fmt(x: float) -> str:
    return f"{x:.3g}".replace("e+", "e")


class MagnusFlow:
    """Fourth-order Magnus / Moebius flow of the backward-form DRE on a fixed grid.

    Parameters
    ----------
    tt : ndarray, shape (N,)
        Grid in seconds, strictly increasing from 0 to T.
    A_g, Q_g, S_g : ndarray, shape (N - 1, 2, n, n)
        ``A``, ``Q`` and ``S`` at the two Gauss points of each interval
        (``Q`` and ``S`` symmetric).
    bound : float
        Norm above which the solution counts as escaped.
    q_psd : bool
        True if ``Q(t) >= 0`` at every Gauss point (enables the comparison
        argument that turns an escape from ``P = 0`` into certain infeasibility).
    """

    def __init__(self, tt, A_g, Q_g, S_g, bound: float, q_psd: bool) -> None:
        self.tt = tt
        self.bound = float(bound)
        L, _, n, _ = A_g.shape
        self.n = n
        self.L = L
        self.q_psd = bool(q_psd)
        h = np.diff(tt)[:, None, None]
        H1 = _hamiltonian(A_g[:, 0], S_g[:, 0], Q_g[:, 0])
        H2 = _hamiltonian(A_g[:, 1], S_g[:, 1], Q_g[:, 1])
        comm = H2 @ H1
        comm -= H1 @ H2
        omega = H1
        omega += H2
        omega *= -0.5 * h
        omega -= (math.sqrt(3.0) / 12.0) * h**2 * comm  # omega = -Omega_k (backward propagator)
        with np.errstate(all="ignore"):
            Psi = expm_batched(omega)
            if not np.all(np.isfinite(Psi)):
                bad = int(np.argmax(~np.all(np.isfinite(Psi), axis=(1, 2))))
                raise EscapeError(float(tt[bad]), "overflow in the interval exponentials (step too stiff)")
            try:
                beta = np.linalg.inv(Psi[:, :n, :n])
            except np.linalg.LinAlgError:
                raise EscapeError(None, "singular interval propagator") from None
        alpha = sym(Psi[:, n:, :n] @ beta)
        gam = sym(-beta @ Psi[:, :n, n:])
        self.leaves = (alpha, beta, gam)
        self.certain_escape: EscapeError | None = None
        self._build_tree()

    # ------------------------------------------------------------------ tree
    def _build_tree(self) -> None:
        levels, failed = build_levels(self.leaves, self.L)
        self.tree_ok = failed is None
        self.levels = levels if failed is None else None
        self.levels_partial = levels
        if failed is not None:
            self._tree_failure(*failed)

    def _tree_failure(self, k0: int, k1: int) -> None:
        """A solution from P = 0 escapes on the leaves [k0, k1).

        If ``Q >= 0`` everywhere, every solution that is positive semidefinite at
        ``t_k1`` is bounded below by that solution (comparison theorem), so no
        valid periodic solution exists: remember the escape. Otherwise the flow
        falls back to the sequential sweep over the intervals (slower, exact).
        """
        if not self.q_psd:
            return
        # the failing composite = left child (2i) after right child (2i+1) one level down;
        # the solution from 0 at the composite's right end reaches the left child with alpha_right
        lev = len(self.levels_partial) - 1
        i = k0 >> (lev + 1)
        a, b, g = self.levels_partial[lev]
        k = self._descend(lev, 2 * i, a[2 * i + 1], self.levels_partial)
        if k is None:  # not located (e.g. two crossings in one node): stay exact, sequential sweeps
            return
        t = 0.5 * (self.tt[k] + self.tt[k + 1])
        self.certain_escape = EscapeError(
            float(t),
            f"||P|| -> inf; the solution from P = 0 at t = {self.tt[k1]:.4g} s escapes, "
            "so does every positive semidefinite one",
        )

    def _descend(self, lev: int, idx: int, X, levels) -> int | None:
        """Leaf where the flow through tree node ``(lev, idx)`` from terminal ``X`` escapes (latest one)."""
        with np.errstate(all="ignore"):
            while lev > 0:
                a, b, g = levels[lev - 1]
                r = 2 * idx + 1
                P, esc = self._try(a[r], b[r], g[r], X)
                if esc:
                    lev, idx = lev - 1, r
                    continue
                lev, idx, X = lev - 1, 2 * idx, P
            a, b, g = levels[0]
            if idx >= self.L:
                return None
            _, esc = self._try(a[idx], b[idx], g[idx], X)
        return idx if esc else None

    def _try(self, a, b, g, X):
        try:
            P, _, sign = _apply(a, b, g, X)
        except np.linalg.LinAlgError:
            return None, True
        if sign <= 0 or not np.all(np.isfinite(P)):
            return None, True
        return P, False

    # ----------------------------------------------------------------- flows
    def period_map(self):
        """Scattering form ``(alpha, beta, gamma)`` of the whole-period map, or None.

        Raises
        ------
        EscapeError
            If no positive semidefinite solution can exist (see ``_tree_failure``).
        """
        if self.certain_escape is not None:
            raise self.certain_escape
        if not self.tree_ok:
            return None
        a, b, g = self.levels[-1]
        return a[0], b[0], g[0]

    def apply(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flow ``P(T) = X -> P(0)``; returns ``(P(0), Psi_cl(T, 0))``.

        Raises
        ------
        EscapeError
            If the solution escapes (passes through infinity or exceeds ``bound``).
        """
        pm = self.period_map()
        if pm is None:
            return self._sequential(X)
        try:
            return lft_apply(pm, X, self.bound)
        except EscapeError:
            raise self.locate(X) from None

    def _sequential(self, X, *, record: bool = False, start: int | None = None, stop: int = 0):
        """Interval by interval from ``P(t_start) = X`` down to ``t_stop`` (default: the whole period)."""
        a, b, g = self.leaves
        n = self.n
        start = self.L if start is None else start
        Psi = np.eye(n)
        out = np.empty((self.L + 1, n, n)) if record else None
        if record:
            out[-1] = X
        with np.errstate(all="ignore"):
            for k in range(start - 1, stop - 1, -1):
                try:
                    P, Y, sign = _apply(a[k], b[k], g[k], X)
                except np.linalg.LinAlgError:
                    raise EscapeError(float(0.5 * (self.tt[k] + self.tt[k + 1])), "||P|| -> inf") from None
                if sign <= 0:
                    raise EscapeError(float(0.5 * (self.tt[k] + self.tt[k + 1])), "||P|| -> inf")
                if not np.all(np.isfinite(P)) or np.linalg.norm(P) > self.bound:
                    raise EscapeError(float(self.tt[k]), f"||P|| > {_fmt(self.bound)}")
                Psi = Psi @ Y
                X = P
                if record:
                    out[k] = P
        return (X, Psi) if not record else out

    def grid(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Solution on the grid from ``P(T) = X``.

        Returns
        -------
        P : ndarray, shape (N, n, n)
        escaped : ndarray of bool, shape (N - 1,)
            True for intervals in which the solution passes through infinity.
        """
        if not self.tree_ok:
            if self.certain_escape is not None:
                raise self.certain_escape
            return self._sequential(X, record=True), np.zeros(self.L, bool)
        return down_sweep(self.levels, self.leaves, self.L, X)

    def locate(self, X) -> EscapeError:
        """Find where the flow from ``X`` escapes (for the error message)."""
        try:
            Pg, escaped = self.grid(X)
        except EscapeError as exc:
            return exc
        exc = first_escape(self.tt, Pg, escaped, self.bound)
        return exc if exc is not None else EscapeError(None, "||P|| -> inf")


def build_levels(leaves, L):
    """Binary tree of star products over the ``L`` interval maps (padded with identities).

    Returns ``(levels, failed)``: ``levels[k]`` holds the maps of blocks of
    ``2^k`` intervals; ``failed`` is None, or the leaf range ``(k0, k1)`` of the
    last composite whose solution from 0 escapes (then the tree is incomplete).
    """
    a, b, g = leaves
    n = a.shape[-1]
    npad = 1 << max(0, (L - 1).bit_length())
    if npad > L:
        pad = npad - L
        a = np.concatenate([a, np.zeros((pad, n, n))])
        b = np.concatenate([b, np.broadcast_to(np.eye(n), (pad, n, n))])
        g = np.concatenate([g, np.zeros((pad, n, n))])
    levels = [(a, b, g)]
    with np.errstate(all="ignore"):
        while levels[-1][0].shape[0] > 1:
            a, b, g = levels[-1]
            try:
                na, nb, ng, sign = _compose(a[0::2], b[0::2], g[0::2], a[1::2], b[1::2], g[1::2])
                bad = ~(sign > 0) | ~np.all(np.isfinite(na) & np.isfinite(nb) & np.isfinite(ng), axis=(1, 2))
            except np.linalg.LinAlgError:
                bad = np.ones(a.shape[0] // 2, bool)
            if np.any(bad):
                width = 1 << len(levels)  # leaves per composite at the new level
                i = int(np.flatnonzero(bad)[-1])
                return levels, (i * width, min((i + 1) * width, L))
            levels.append((na, nb, ng))
    return levels, None


def down_sweep(levels, leaves, L, X):
    """Values at all grid points from the terminal value ``X`` (top-down through the tree).

    Returns ``(P (L + 1, n, n), escaped (L,))``; ``escaped[k]`` is True if the
    solution passes through infinity inside interval ``k``.
    """
    n = X.shape[-1]
    R = X[None]
    with np.errstate(all="ignore"):
        for k in range(len(levels) - 1, 0, -1):
            a, b, g = levels[k - 1]
            try:
                mid, _, _ = _apply(a[1::2], b[1::2], g[1::2], R)
            except np.linalg.LinAlgError:
                mid = np.full_like(R, np.nan)
            newR = np.empty((2 * R.shape[0], n, n))
            newR[0::2] = mid
            newR[1::2] = R
            R = newR
        a, b, g = leaves
        try:
            left, _, sign = _apply(a, b, g, R[:L])
        except np.linalg.LinAlgError:
            left, sign = np.full_like(R[:L], np.nan), np.zeros(L)
    P = np.empty((L + 1, n, n))
    P[0] = left[0]
    P[1:] = R[:L]
    P[-1] = X
    return P, ~(sign > 0)


def lft_apply(pm, X, bound):
    """Apply a scattering map ``(a, b, g)``: ``X -> a + b^T X (I - g X)^-1 b``.

    Returns ``(P, Psi)`` with ``Psi = (I - g X)^-1 b`` (closed-loop transition).

    Raises
    ------
    EscapeError
        (time None) if the map passes through infinity (``det(I - g X) <= 0``),
        or the result is not finite or exceeds ``bound``.
    """
    a, b, g = pm
    with np.errstate(all="ignore"):
        try:
            P, Y, sign = _apply(a, b, g, X)
        except np.linalg.LinAlgError:
            raise EscapeError(None, "||P|| -> inf") from None
        if sign <= 0 or not (np.all(np.isfinite(P)) and np.all(np.isfinite(Y))):
            raise EscapeError(None, "||P|| -> inf")
        if np.linalg.norm(P) > bound:
            raise EscapeError(None, f"||P|| > {_fmt(bound)}")
    return P, Y


def compose(m1, m2):
    """Star product of scattering maps: the map of ``m1`` (earlier interval) after ``m2`` (later).

    Returns the composed ``(a, b, g)`` and ``ok`` (False if ``det(I - g1 a2) <= 0``:
    the solution from 0 through ``m2`` escapes in ``m1``).
    """
    with np.errstate(all="ignore"):
        try:
            a, b, g, sign = _compose(*m1, *m2)
        except np.linalg.LinAlgError:
            return None, False
        ok = bool(np.all(sign > 0) and np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(np.isfinite(g)))
    return (a, b, g), ok


def first_escape(tt, Pg, escaped, bound) -> EscapeError | None:
    """First escape met by the backward integration (largest time), or None.

    Parameters
    ----------
    tt : ndarray (N,)
        Grid (backward-form clock).
    Pg : ndarray (N, n, n)
        Grid values.
    escaped : ndarray of bool (N - 1,)
        Intervals in which the solution passes through infinity.
    bound : float
        Norm bound.
    """
    norms = np.linalg.norm(Pg, axis=(-2, -1))
    bad_node = np.flatnonzero(~np.isfinite(norms) | (norms > bound))
    bad_int = np.flatnonzero(escaped)
    if not (bad_node.size or bad_int.size):
        return None
    t_node = tt[bad_node[-1]] if bad_node.size else -np.inf
    t_int = 0.5 * (tt[bad_int[-1]] + tt[bad_int[-1] + 1]) if bad_int.size else -np.inf
    if t_int >= t_node:
        return EscapeError(float(t_int), "||P|| -> inf")
    return EscapeError(float(t_node), f"||P|| > {_fmt(bound)}")


class OdeFlow:
    """Reference flow of the backward-form DRE with :func:`scipy.integrate.solve_ivp`.

    The whole-period map is obtained in scattering form by integrating, for
    the left end ``s`` running from ``T`` down to 0 (``alpha(T) = 0``,
    ``beta(T) = I``, ``gamma(T) = 0``)::

        -d alpha/ds = A^T alpha + alpha A + Q + alpha S alpha,
        -d beta/ds  = beta (A + S alpha),
        -d gamma/ds = beta S beta^T,

    (the infinitesimal version of the star product); the grid values are
    obtained by integrating the DRE itself from the fixed point.

    Parameters
    ----------
    tt : ndarray, shape (N,)
        Grid in seconds (output times).
    A, Q, S : Coefficient
        Backward-form coefficients (``Q`` and ``S`` symmetric).
    bound : float
        Norm of ``P`` above which the integration stops with an escape.
    options : dict, optional
        Passed to ``solve_ivp`` (defaults ``method="DOP853", rtol=1e-12``,
        ``atol=1e-12 * max(1, max|P(T)|)``).
    q_psd : bool
        True if ``Q(t) >= 0``: an escape of the solution from 0 then proves that no
        positive semidefinite solution exists.
    """

    def __init__(self, tt, A, Q, S, bound: float, options: dict | None = None, q_psd: bool = False) -> None:
        self.tt = tt
        self.q_psd = bool(q_psd)
        self.A, self.Q, self.S = A, Q, S
        self.n = A.shape[0]
        self.bound = float(bound)
        self.options = dict(options or {})
        self.iu = np.triu_indices(self.n)
        self.m = len(self.iu[0])
        self._pm = False  # not computed yet

    def _unvech(self, v):
        n = self.n
        P = np.zeros((n, n))
        P[self.iu] = v
        return P + np.triu(P, 1).T

    def _coeffs(self, t):
        return self.A.eval1(t), self.Q.eval1(t), self.S.eval1(t)

    def _rhs(self, t, y):
        n, m = self.n, self.m
        P = self._unvech(y[:m])
        Th = y[m:].reshape(n, n)
        A, Q, S = self._coeffs(t)
        SP = S @ P
        AP = A.T @ P
        dP = -(AP + AP.T + Q + P @ SP)
        dTh = -Th @ (A + SP)
        return np.concatenate([dP[self.iu], dTh.ravel()])

    def _rhs_scattering(self, s, y):
        n, m = self.n, self.m
        a = self._unvech(y[:m])
        b = y[m : m + n * n].reshape(n, n)
        A, Q, S = self._coeffs(s)
        Aa = A.T @ a
        da = -(Aa + Aa.T + Q + a @ S @ a)
        db = -b @ (A + S @ a)
        dg = -b @ S @ b.T
        return np.concatenate([da[self.iu], db.ravel(), dg[self.iu]])

    def _integrate(self, fun, y0, scale, t_eval=None):
        T = float(self.tt[-1])
        bound, m = self.bound, self.m

        def escape(t, y):
            return bound - np.max(np.abs(y[:m]))

        escape.terminal = True
        opts = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-12 * max(1.0, scale)}
        opts.update(self.options)
        with np.errstate(all="ignore"):
            from scipy.integrate import solve_ivp  # lazy: the reference flow only

            sol = solve_ivp(fun, (T, 0.0), y0, t_eval=t_eval, events=escape, **opts)
        if sol.status == 1:
            raise EscapeError(float(sol.t_events[0][0]), f"||P|| > {_fmt(bound)}")
        if sol.status != 0 or not np.all(np.isfinite(sol.y)):
            raise EscapeError(float(sol.t[-1]), f"integration failed: {sol.message}")
        return sol

    def _solve(self, X, t_eval=None):
        y0 = np.concatenate([sym(X)[self.iu], np.eye(self.n).ravel()])
        return self._integrate(self._rhs, y0, float(np.max(np.abs(X))), t_eval)

    def period_map(self):
        """Scattering form ``(alpha, beta, gamma)`` of the period map, or None if the
        solution from 0 escapes within the period (EscapeError if moreover ``Q >= 0``)."""
        if self._pm is False:
            n, m = self.n, self.m
            y0 = np.concatenate([np.zeros(m), np.eye(n).ravel(), np.zeros(m)])
            try:
                y = self._integrate(self._rhs_scattering, y0, 1.0).y[:, -1]
                self._pm = (self._unvech(y[:m]), y[m : m + n * n].reshape(n, n), self._unvech(y[m + n * n :]))
            except EscapeError as exc:
                self._pm = None
                if self.q_psd:
                    self._pm = EscapeError(
                        exc.time,
                        f"{exc.detail}; the solution from P = 0 at t = "
                        f"{self.tt[-1]:.4g} s escapes, so does every positive semidefinite one",
                    )
        if isinstance(self._pm, EscapeError):
            raise self._pm
        return self._pm

    def apply(self, X):
        """Flow ``P(T) = X -> P(0)``; returns ``(P(0), Psi_cl(T, 0))``."""
        pm = self.period_map()
        if pm is not None:
            try:
                return lft_apply(pm, X, self.bound)
            except EscapeError:
                raise self.locate(X) from None
        sol = self._solve(X)
        y = sol.y[:, -1]
        return self._unvech(y[: self.m]), y[self.m :].reshape(self.n, self.n)

    def locate(self, X) -> EscapeError:
        """Where the flow from ``X`` escapes (for the error message)."""
        try:
            self._solve(X)
        except EscapeError as exc:
            return exc
        return EscapeError(None, "||P|| -> inf")

    def grid(self, X):
        """Solution on the grid from ``P(T) = X``; returns ``(P (N, n, n), escaped (N - 1,))``."""
        sol = self._solve(X, t_eval=self.tt[::-1])
        P = np.stack([self._unvech(sol.y[: self.m, i]) for i in range(sol.y.shape[1])])[::-1]
        P[-1] = sym(X)
        return P, np.zeros(len(self.tt) - 1, bool)
