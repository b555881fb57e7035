"""LQR and H-infinity syntheses on the transverse linearization, state and output feedback.

All Riccati equations are solved by :mod:`hinfwalk.riccati` (periodic, with the
impact jump), on the linearization's grid.

LQR (``method="lqr"``): the periodic solution of

.. math::

    -\\dot P = A_\\perp^T P + P A_\\perp + Q - P B_\\perp R^{-1} B_\\perp^T P,
    \\qquad P(T^-) = F^T P(0^+) F + W,

and :math:`\\delta u = -K x_\\perp`, :math:`K = R^{-1} B_\\perp^T P`
(:func:`hinfwalk.riccati.solve_periodic_dre`).

H-infinity (``method="hinf"``): equation (16) of Montano et al. (2016) with the
jump (23), :math:`C_1 = Q^{1/2}`, :math:`B_2 = B_\\perp R^{-1/2}`,
:math:`B_1 = \\sigma_w B_{w\\perp}` (:func:`hinfwalk.riccati.solve_periodic_riccati`),
the same gain :math:`K = R^{-1} B_\\perp^T P`, and :math:`\\gamma_{min}` by
bisection (:func:`hinfwalk.riccati.find_gamma_min`).

Output feedback (:func:`design_output_feedback`, Theorems 1 and 4 of the
paper): the control equation on the transverse state as above, and the filter
equation (17) with the jump (24) on the *full-state* linearization
:math:`(A, B, B_w, H = \\partial h/\\partial x)` along the orbit, coupled to
the control solution lifted to the full state,
:math:`P_x(\\tau) = L_x^T P(\\tau) L_x` with
:math:`L_x = \\partial x_\\perp/\\partial x`
(:func:`hinfwalk.riccati.solve_periodic_filter_riccati`). The observer

.. math::

    \\dot{\\hat x} = f(\\hat x, u, \\hat w) + Z H^T \\sigma_y^{-2} (y - h(\\hat x)), \\qquad
    \\hat w = \\gamma^{-2} B_1^T P_x (\\hat x - x^*(\\hat\\tau))

is reset through the impact map at each impact (the filter's jump is
:math:`\\Delta_x`), and :math:`u = u^*(\\hat\\tau) - K(\\hat\\tau) \\hat x_\\perp`.
The full state is estimated (its phase too: positions see it), which is why
the filter is not restricted to the section.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg import sqrtm

from .._io import atomic_save_npz, atomic_write_json, result_stem
from .._validation import check_positive
from ..riccati import (
    GammaSearch,
    PeriodicRiccatiSolution,
    RiccatiError,
    find_gamma_min,
    solve_periodic_dre,
    solve_periodic_filter_riccati,
    solve_periodic_riccati,
)
from .system import HybridSystem
from .transverse import TransverseLinearization

__all__ = [
    "TransverseDesign",
    "OutputFeedbackDesign",
    "OutputFeedbackGammaSearch",
    "design_state_feedback",
    "design_lqr",
    "design_hinf",
    "gamma_min",
    "design_output_feedback",
    "gamma_min_output_feedback",
    "METHODS",
]

METHODS = ("lqr", "hinf")
_FORMAT = "hinfwalk.orbital.TransverseDesign/1"


def _weight(value, n: int, name: str) -> np.ndarray:
    """A symmetric positive definite weight: None -> I, scalar -> s I, vector -> diag, matrix."""
    if value is None:
        return np.eye(n)
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = float(check_positive(a, name)) * np.eye(n)
    elif a.ndim == 1:
        if a.size != n or np.any(a <= 0) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} as a vector must have {n} positive entries; got {value!r}")
        a = np.diag(a)
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a scalar, a vector of {n} or an ({n}, {n}) matrix; got shape {a.shape}")
    a = 0.5 * (a + a.T)
    if np.linalg.eigvalsh(a).min() <= 0:
        raise ValueError(f"{name} must be positive definite")
    return a


@dataclass(frozen=True, eq=False)
class TransverseDesign:
    """A transverse state-feedback design: :math:`u = u^*(\\tau) - K(\\tau) x_\\perp`.

    Attributes
    ----------
    linearization : TransverseLinearization
    riccati : PeriodicRiccatiSolution
        :math:`P(\\tau)` on the linearization's grid.
    gain : ndarray (K, m, N-1)
        :math:`K(\\tau) = R^{-1} B_\\perp^T P` on the grid.
    method : {"lqr", "hinf"}
    Q : ndarray (N-1, N-1)
    R : ndarray (m, m)
    gamma : float or None
        Attenuation level (H-infinity).
    sigma_w : float
        Scale of the disturbance in (16) (H-infinity).
    multipliers : ndarray complex (N-1,)
        Eigenvalues of the closed-loop transverse monodromy :math:`F \\Psi_{A-BK}(T)` (without disturbance).
    meta : dict
    """

    linearization: TransverseLinearization
    riccati: PeriodicRiccatiSolution
    gain: np.ndarray
    method: str
    Q: np.ndarray
    R: np.ndarray
    gamma: float | None
    sigma_w: float
    multipliers: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def spectral_radius(self) -> float:
        """Largest modulus of the closed-loop linear multipliers (< 1: exponentially stable)."""
        return float(np.abs(self.multipliers).max())

    def save(self, path) -> Path:
        """Write the design (linearization, Riccati solution, gains) under the stem ``path``;
        returns the ``.npz`` path.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        Path
        """
        stem = result_stem(path)
        self.linearization.save(stem.with_name(stem.name + "_linearization"))
        self.riccati.save(stem.with_name(stem.name + "_riccati"))
        npz = atomic_save_npz(
            stem.with_name(stem.name + ".npz"), gain=self.gain, Q=self.Q, R=self.R, multipliers=self.multipliers
        )
        atomic_write_json(
            stem.with_name(stem.name + ".json"),
            {"format": _FORMAT, "method": self.method, "gamma": self.gamma, "sigma_w": self.sigma_w, "meta": self.meta},
        )
        return npz

    @classmethod
    def load(cls, path) -> "TransverseDesign":
        """Read a design written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        TransverseDesign

        Raises
        ------
        ValueError
            If the files are not a saved design.
        """
        stem = result_stem(path)
        info = json.loads(stem.with_name(stem.name + ".json").read_text())
        if info.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a saved TransverseDesign (format {info.get('format')!r})")
        with np.load(stem.with_name(stem.name + ".npz")) as d:
            arrays = {k: d[k] for k in d.files}
        return cls(
            linearization=TransverseLinearization.load(stem.with_name(stem.name + "_linearization")),
            riccati=PeriodicRiccatiSolution.load(stem.with_name(stem.name + "_riccati")),
            method=info["method"],
            gamma=info["gamma"],
            sigma_w=info["sigma_w"],
            meta=info["meta"],
            **arrays,
        )


def _disturbance_input(lin: TransverseLinearization, sigma_w: float) -> np.ndarray:
    """B1 of (16): the model's disturbance input, or the control input (matched) when the system has none."""
    B1 = lin.Bw if lin.Bw.shape[2] else lin.B
    return sigma_w * B1


def _finish(lin, sol, Q, R, method, gamma, sigma_w, meta) -> TransverseDesign:
    P = (
        sol.P
        if sol.t.size == lin.t.size and np.allclose(sol.t, lin.t)
        else sol.P_at(np.clip(lin.t, 0, lin.period * (1 - 1e-15)))
    )
    Rinv = np.linalg.inv(R)
    gain = np.einsum("ij,kli,klm->kjm", Rinv, lin.B, P)
    mult = lin.multipliers(gain)
    return TransverseDesign(
        linearization=lin,
        riccati=sol,
        gain=gain,
        method=method,
        Q=Q,
        R=R,
        gamma=gamma,
        sigma_w=sigma_w,
        multipliers=mult,
        meta=meta,
    )


def design_lqr(
    lin: TransverseLinearization, *, Q=None, R=None, jump_weight=None, **riccati_options
) -> TransverseDesign:
    """Periodic LQR on the transverse linearization (see the module).

    Parameters
    ----------
    lin : TransverseLinearization
    Q : float, array (N-1,) or (N-1, N-1), optional
        State weight (default I).
    R : float, array (m,) or (m, m), optional
        Input weight (default I).
    jump_weight : float or array (N-1, N-1), optional
        ``W`` of the jump condition (default 0).
    **riccati_options
        Passed to :func:`hinfwalk.riccati.solve_periodic_dre` (``method``, ``tol``, ...).

    Returns
    -------
    TransverseDesign
    """
    m = lin.B.shape[2]
    if m == 0:
        raise ValueError("the system has no control input (u): nothing to design")
    Qm = _weight(Q, lin.n, "Q")
    Rm = _weight(R, m, "R")
    Rinv = np.linalg.inv(Rm)
    S = -np.einsum("kij,jl,kml->kim", lin.B, Rinv, lin.B)
    sol = solve_periodic_dre(
        lin.sampled("A"),
        Qm,
        (lin.t, S),
        lin.period,
        lin.F,
        direction="backward",
        jump_weight=jump_weight,
        grid=lin.t,
        **riccati_options,
    )
    return _finish(
        lin,
        sol,
        Qm,
        Rm,
        "lqr",
        None,
        1.0,
        {"jump_weight": None if jump_weight is None else np.asarray(jump_weight).tolist()},
    )


def _hinf_data(lin, Q, R, sigma_w):
    m = lin.B.shape[2]
    if m == 0:
        raise ValueError("the system has no control input (u): nothing to design")
    Qm, Rm = _weight(Q, lin.n, "Q"), _weight(R, m, "R")
    sigma_w = check_positive(sigma_w, "sigma_w")
    Rs = np.real(sqrtm(np.linalg.inv(Rm)))
    B2 = lin.B @ Rs
    C1 = np.real(sqrtm(Qm))
    return Qm, Rm, sigma_w, (lin.t, _disturbance_input(lin, sigma_w)), (lin.t, B2), C1


def design_hinf(
    lin: TransverseLinearization,
    gamma: float,
    *,
    Q=None,
    R=None,
    sigma_w: float = 1.0,
    eps: float = 1e-6,
    **riccati_options,
) -> TransverseDesign:
    """H-infinity state feedback on the transverse linearization (eq. (16) with (23)).

    Parameters
    ----------
    lin : TransverseLinearization
    gamma : float
        Attenuation level, > :func:`gamma_min`.
    Q, R : weights, optional
        As for :func:`design_lqr`.
    sigma_w : float
        Scale of the disturbance: :math:`B_1 = \\sigma_w B_{w\\perp}` (the control input when the system has no ``w``).
    eps : float
        The regularization of (16) (and the jump margin ``W = eps I``).
    **riccati_options
        Passed to :func:`hinfwalk.riccati.solve_periodic_riccati`.

    Returns
    -------
    TransverseDesign
    """
    Qm, Rm, sigma_w, B1, B2, C1 = _hinf_data(lin, Q, R, sigma_w)
    sol = solve_periodic_riccati(
        lin.sampled("A"), B1, B2, C1, lin.period, lin.F, gamma, eps, grid=lin.t, **riccati_options
    )
    return _finish(lin, sol, Qm, Rm, "hinf", float(gamma), sigma_w, {"eps": eps})


def gamma_min(
    lin: TransverseLinearization, *, Q=None, R=None, sigma_w: float = 1.0, eps: float = 1e-6, rtol: float = 1e-3, **kw
) -> GammaSearch:
    """Smallest attenuation level with a stabilizing periodic solution of (16)
    (:func:`hinfwalk.riccati.find_gamma_min`).

    Parameters
    ----------
    lin : TransverseLinearization
    Q, R, sigma_w, eps
        As for :func:`design_hinf`.
    rtol : float
        Relative resolution of the bisection.
    **kw
        Passed to :func:`hinfwalk.riccati.find_gamma_min`.

    Returns
    -------
    GammaSearch
    """
    _, _, _, B1, B2, C1 = _hinf_data(lin, Q, R, sigma_w)
    return find_gamma_min(lin.sampled("A"), B1, B2, C1, lin.period, lin.F, eps, rtol=rtol, grid=lin.t, **kw)


def design_state_feedback(
    lin: TransverseLinearization, *, method: str = "lqr", gamma: float | None = None, **kw
) -> TransverseDesign:
    """State feedback by ``method``: ``"lqr"`` (:func:`design_lqr`) or ``"hinf"`` (:func:`design_hinf`, needs
    ``gamma``).

    Parameters
    ----------
    lin : TransverseLinearization
    method : {"lqr", "hinf"}
    gamma : float, optional
        Required for ``"hinf"``.
    **kw
        Weights and solver options of the chosen method.

    Returns
    -------
    TransverseDesign
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}; got {method!r}")
    if method == "lqr":
        if gamma is not None:
            raise ValueError("gamma is an H-infinity parameter: use method='hinf'")
        return design_lqr(lin, **kw)
    if gamma is None:
        raise ValueError("method='hinf' needs gamma (see gamma_min)")
    return design_hinf(lin, gamma, **kw)


@dataclass(frozen=True, eq=False)
class OutputFeedbackDesign:
    """H-infinity output feedback: the transverse control design and the full-state filter.

    Attributes
    ----------
    state : TransverseDesign
        The control equation (16) on the transverse state (method ``"hinf"``).
    lifted : PeriodicRiccatiSolution
        :math:`P_x = L_x^T P L_x` on the full state (the coupling of (17)).
    filter : PeriodicRiccatiSolution
        :math:`Z(\\tau)` of (17) with (24).
    observer_gain : ndarray (K, N, p)
        :math:`Z H^T \\sigma_y^{-2}` on the grid.
    worst_case_gain : ndarray (K, q, N)
        :math:`\\gamma^{-2} B_1^T P_x` (``q`` disturbance channels; the estimate :math:`\\hat w` of (21)).
    disturbance : {"w", "u"}
        Where :math:`\\hat w` enters the observer model: the system's disturbance input, or the control input.
    sigma_y : ndarray (p,)
        Measurement-noise unit per output.
    output_jacobian : ndarray (K, p, N)
    conditions : dict
        ``C1`` (P > 0), ``C2`` (Z > 0), ``C4`` (jump margins of (23) and (24)).
    meta : dict
        ``eps`` and the filter's spectral radius.
    """

    state: TransverseDesign
    lifted: PeriodicRiccatiSolution
    filter: PeriodicRiccatiSolution
    observer_gain: np.ndarray
    worst_case_gain: np.ndarray
    disturbance: str
    sigma_y: np.ndarray
    output_jacobian: np.ndarray
    conditions: dict
    meta: dict = field(default_factory=dict)

    @property
    def gamma(self) -> float:
        """The attenuation level of both equations."""
        return float(self.state.gamma)


def _lift(design: TransverseDesign) -> PeriodicRiccatiSolution:
    """The control solution on the full state, P_x = L_x^T P L_x, as a solution object (for (17)'s coupling)."""
    lin = design.linearization
    P = design.riccati.P_at(np.clip(lin.t, 0.0, lin.period * (1 - 1e-15)))
    P[-1] = design.riccati.P[-1]
    Lx = lin.coordinate_jacobian
    Px = np.einsum("kia,kij,kjb->kab", Lx, P, Lx)
    Px = 0.5 * (Px + np.swapaxes(Px, 1, 2))
    dPx = CubicSpline(lin.t, Px, axis=0)(lin.t, 1)
    n = Px.shape[1]
    return PeriodicRiccatiSolution(
        t=lin.t,
        P=Px,
        dPdt=dPx,
        period=lin.period,
        jump=lin.reset_jacobian,
        jump_weight=np.zeros((n, n)),
        direction="backward",
        method=design.riccati.method,
        gamma=design.gamma,
        eps=design.riccati.eps,
        iterations=0,
        converged=True,
        residual=float("nan"),
        periodicity_residual=float("nan"),
        jump_margin=float("nan"),
        spectral_radius=design.riccati.spectral_radius,
        monodromy=np.eye(n),
    )


def design_output_feedback(
    system: HybridSystem, state: TransverseDesign, *, sigma_y=1e-3, eps: float | None = None, **riccati_options
) -> OutputFeedbackDesign:
    """H-infinity output feedback from ``y = h(x)`` (see the module).

    Parameters
    ----------
    system : HybridSystem
        With an output (``output=`` at construction).
    state : TransverseDesign
        An H-infinity state-feedback design (:func:`design_hinf`) of the same system; its ``gamma``,
        ``sigma_w`` and ``R`` are used in (17).
    sigma_y : float or array_like (p,)
        Measurement-noise unit: :math:`y = h(x) + \\mathrm{diag}(\\sigma_y) w_y` ((17) is solved with
        :math:`\\mathrm{diag}(\\sigma_y)^{-1} H`).
    eps : float, optional
        Regularization of (17) (default: that of the state design).
    **riccati_options
        Passed to :func:`hinfwalk.riccati.solve_periodic_filter_riccati`.

    Returns
    -------
    OutputFeedbackDesign

    Raises
    ------
    hinfwalk.riccati.RiccatiError
        If (17) has no stabilizing periodic solution at this gamma.
    """
    if state.method != "hinf":
        raise ValueError("design_output_feedback needs an H-infinity state design (method='hinf'), which fixes gamma")
    if system.n_y == 0:
        raise ValueError(f"system {system.name!r} has no output: give output= when building it")
    lin = state.linearization
    p = system.n_y
    sig = np.broadcast_to(np.asarray(sigma_y, dtype=float), (p,)).copy()
    if np.any(~np.isfinite(sig)) or np.any(sig <= 0):
        raise ValueError(f"sigma_y must be > 0 (a scalar or one value per output, {p}); got {sigma_y!r}")
    eps = float(state.riccati.eps if eps is None else check_positive(eps, "eps", strict=False))
    H = np.array([system.output(xk)[1] for xk in lin.x_star])
    lifted = _lift(state)
    if lin.Bw_full.shape[2]:
        B1x, disturbance = state.sigma_w * lin.Bw_full, "w"
    else:
        B1x, disturbance = state.sigma_w * lin.B_full, "u"
    Rs = np.real(sqrtm(np.linalg.inv(state.R)))
    B2x = lin.B_full @ Rs
    C2 = H / sig[None, :, None]
    J = lin.reset_jacobian
    Z = solve_periodic_filter_riccati(
        (lin.t, lin.A_full),
        (lin.t, B1x),
        (lin.t, B2x),
        (lin.t, C2),
        lifted,
        lin.period,
        J,
        state.gamma,
        eps,
        grid=lin.t,
        **riccati_options,
    )
    Zg = Z.P if Z.t.size == lin.t.size else Z.P_at(lin.t)
    Lgain = np.einsum("kij,klj->kil", Zg, H) / sig[None, None, :] ** 2
    worst = np.einsum("kji,kjl->kil", B1x, lifted.P) / state.gamma**2
    PT, P0 = state.riccati.P[-1], state.riccati.P[0]
    ZT, Z0 = Zg[-1], Zg[0]
    Zi_T, Zi_0 = np.linalg.inv(ZT), np.linalg.inv(Z0)
    c4v = float(np.linalg.eigvalsh(PT - lin.F.T @ P0 @ lin.F).min())
    M = Zi_T - J.T @ Zi_0 @ J
    c4w = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    conditions = {
        "C1": {
            "ok": bool(state.riccati.eigenvalues.min() > 0),
            "min_eigenvalue": float(state.riccati.eigenvalues.min()),
        },
        "C2": {"ok": bool(Z.eigenvalues.min() > 0), "min_eigenvalue": float(Z.eigenvalues.min())},
        "C4": {
            "ok": bool(c4v >= -1e-9 * max(1.0, np.abs(PT).max()) and c4w >= -1e-9 * max(1.0, np.abs(Zi_T).max())),
            "V_margin": c4v,
            "W_margin": c4w,
        },
    }
    return OutputFeedbackDesign(
        state=state,
        lifted=lifted,
        filter=Z,
        observer_gain=Lgain,
        worst_case_gain=worst,
        disturbance=disturbance,
        sigma_y=sig,
        output_jacobian=H,
        conditions=conditions,
        meta={"eps": eps, "filter_spectral_radius": Z.spectral_radius},
    )


@dataclass(frozen=True, eq=False)
class OutputFeedbackGammaSearch:
    """Result of :func:`gamma_min_output_feedback`.

    Attributes
    ----------
    gamma_min : float
        Smallest attenuation level found at which the control equation (16) and the filter
        equation (17) both have stabilizing periodic solutions and the conditions C1, C2, C4 hold.
    gamma_infeasible : float or None
        Largest level found without (``gamma_min / gamma_infeasible <= 1 + rtol`` when ``converged``);
        None if the state-feedback ``gamma_min`` itself is feasible and nothing below it was tried.
    state_gamma_min : float
        :func:`gamma_min` of (16) alone, a lower bound (the output feedback contains (16)).
    rtol : float
        Requested relative resolution.
    history : list of (float, bool, str)
        Every tried ``(gamma, feasible, reason)``, in order (the state search's trials not included).
    design : OutputFeedbackDesign
        The design at ``gamma_min``.
    converged : bool
        False if ``max_iter`` ran out before the bracket reached ``rtol``.
    """

    gamma_min: float
    gamma_infeasible: float | None
    state_gamma_min: float
    rtol: float
    history: list = field(repr=False)
    design: OutputFeedbackDesign = field(repr=False)
    converged: bool = True


def gamma_min_output_feedback(
    system: HybridSystem,
    lin: TransverseLinearization,
    *,
    Q=None,
    R=None,
    sigma_w: float = 1.0,
    sigma_y=1e-3,
    eps: float = 1e-6,
    rtol: float = 1e-2,
    max_iter: int = 60,
    gamma_ceiling: float = 1e12,
    **riccati_options,
) -> OutputFeedbackGammaSearch:
    """Smallest attenuation level of the H-infinity output feedback from ``y = h(x)`` (Theorems 1 and 4).

    Feasible at :math:`\\gamma` means: :func:`design_hinf` (equation (16) with the jump (23)) and
    :func:`design_output_feedback` (equation (17) with (24), coupled to (16)) both succeed and the
    conditions C1 (:math:`P > 0`), C2 (:math:`Z > 0`) and C4 (the jump margins) hold. The search
    starts from :func:`gamma_min` of (16) alone, a lower bound, doubles until feasible and then
    bisects on :math:`\\log\\gamma`,

    .. math::

        \\gamma_{min}^{of} = \\inf\\{\\gamma \\ge \\gamma_{min}^{s} :
        (16) \\text{ and } (17) \\text{ have stabilizing periodic solutions, C1, C2, C4}\\}.

    Parameters
    ----------
    system : HybridSystem
        With an output.
    lin : TransverseLinearization
        Of ``system``'s orbit.
    Q, R, sigma_w, eps
        As for :func:`design_hinf`.
    sigma_y : float or array_like (p,)
        As for :func:`design_output_feedback`.
    rtol : float
        Relative resolution of both bisections.
    max_iter : int
        Bisection steps at most (after bracketing).
    gamma_ceiling : float
        Largest level tried.
    **riccati_options
        Passed to both Riccati solvers (``grid``, ``tol``, ...).

    Returns
    -------
    OutputFeedbackGammaSearch

    Raises
    ------
    hinfwalk.riccati.RiccatiError
        If no level up to ``gamma_ceiling`` is feasible.
    """
    if system.n_y == 0:
        raise ValueError(f"system {system.name!r} has no output: give output= when building it")
    rtol = check_positive(rtol, "rtol")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ValueError(f"max_iter must be an integer >= 0; got {max_iter!r}")
    gamma_ceiling = check_positive(gamma_ceiling, "gamma_ceiling")
    state_search = gamma_min(lin, Q=Q, R=R, sigma_w=sigma_w, eps=eps, rtol=rtol, **riccati_options)
    history: list[tuple[float, bool, str]] = []

    def trial(g: float):
        try:
            state = design_hinf(lin, g, Q=Q, R=R, sigma_w=sigma_w, eps=eps, **riccati_options)
            of = design_output_feedback(system, state, sigma_y=sigma_y, eps=eps, **riccati_options)
        except RiccatiError as exc:
            history.append((float(g), False, str(exc)))
            return None
        bad = [k for k, v in of.conditions.items() if not v["ok"]]
        history.append((float(g), not bad, "ok" if not bad else f"fails {', '.join(bad)}"))
        return None if bad else of

    lo, hi = None, float(state_search.gamma_min)
    best = trial(hi)
    while best is None:
        if hi >= gamma_ceiling:
            raise RiccatiError(
                "no_convergence",
                f"no feasible gamma up to {gamma_ceiling:g} for the output feedback; last: {history[-1][2]}",
                gamma=hi,
            )
        lo, hi = hi, min(2.0 * hi, gamma_ceiling)
        best = trial(hi)
    if lo is None:
        # (16) alone is the bound and the output feedback already meets it
        return OutputFeedbackGammaSearch(
            gamma_min=hi,
            gamma_infeasible=state_search.gamma_infeasible,
            state_gamma_min=state_search.gamma_min,
            rtol=rtol,
            history=history,
            design=best,
            converged=state_search.converged,
        )
    converged = True
    for _ in range(int(max_iter)):
        if hi / lo <= 1.0 + rtol:
            break
        mid = float(np.sqrt(hi * lo))
        of = trial(mid)
        if of is None:
            lo = mid
        else:
            hi, best = mid, of
    else:
        converged = hi / lo <= 1.0 + rtol
    return OutputFeedbackGammaSearch(
        gamma_min=hi,
        gamma_infeasible=lo,
        state_gamma_min=state_search.gamma_min,
        rtol=rtol,
        history=history,
        design=best,
        converged=converged,
    )
