"""Transverse linearization along the nominal orbit (68)-(73) and the impact jump (51)-(54), (72).

Transverse dynamics
-------------------
With the control transformation (64) implemented as the exact input-output
linearization of eta (:func:`hinfwalk.gait.outputs.io_linearization`), the
state x_perp = [I, eta, eta'] obeys, between impacts,

    I'    = 2 theta' (theta'' - zeta*'(theta)),
    eta'  = eta',
    eta'' = v + J D^-1 w_c,

where theta'' = c D^-1 (B Gamma(v) - H + w_c) comes from the full model.
``form="exact"`` (default) takes A(t), B1(t), B2(t) as the exact Jacobians of
this right-hand side at x_perp = 0, v = 0, w_c = 0, theta = theta*(t), by
automatic differentiation: the I-row then couples to eta and eta' (the g_eta,
g_eta' terms of (45)), which (68) as printed drops. ``form="printed"`` is
(68)-(70) as printed, with theta' for the printed theta (SPEC section 5),
kept for comparison.

Controlled output (73): z = [v; rho0 I; rho1 eta; rho2 eta'] = C1 x_perp + D12 v,
C1 = [0_{n_u x m}; diag(rho0, rho1 I, rho2 I)], D12 = [I; 0_{m x n_u}] with
m = 2 n_u + 1 transverse states (RABBIT: n_u = 4, m = 9).

Impact jump
-----------
The composite map "pre-impact x_perp -> full state on the guard -> impact
map -> post-impact x_perp" has Jacobian F (m x m); :func:`impact_jump` gives it
either by automatic differentiation through a root finder for the guard
(``method="ad"``) or by the projection formula (52)-(54)
(``method="projection"``); the two agree to round-off (tests).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .._io import atomic_save_npz, atomic_write_json, result_stem
from .._validation import check_positive
from ..gait.gait import Gait
from ..gait.orbit import evaluate_points
from ..gait.outputs import io_linearization, phase_of
from ..model.interface import HybridBipedModel
from .coordinates import TransverseCoordinates

__all__ = [
    "TransverseLinearization",
    "linearize",
    "impact_jump",
    "blended_jump",
    "transverse_dynamics",
    "output_matrices",
]


@dataclass(frozen=True)
class TransverseLinearization:
    """The linear periodic system of the transverse dynamics, on a time grid.

    Attributes
    ----------
    t : ndarray (N,)
        Nominal time from 0 (just after an impact) to the period (just before the next).
    theta : ndarray (N,)
        Nominal phase theta*(t) at the grid times.
    A : ndarray (N, m, m)
        m = 2 n_u + 1 transverse states (9 for RABBIT).
    B1 : ndarray (N, m, n)
        Input matrix of the disturbance w_c of (1) (generalized forces, N m).
    B2 : ndarray (N, m, n_u)
        Input matrix of v (the desired eta'').
    C1 : ndarray (n_u + m, m)
    D12 : ndarray (n_u + m, n_u)
        The controlled output (73) (:func:`output_matrices`).
    F : ndarray (m, m)
        Impact jump x_perp+ = F x_perp- (51).
    period : float
    rho : tuple of float
        (rho0, rho1, rho2) of (73).
    form : str
        ``"exact"`` or ``"printed"``.
    meta : dict
    """

    t: np.ndarray
    theta: np.ndarray
    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D12: np.ndarray
    F: np.ndarray
    period: float
    rho: tuple
    form: str
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of transverse states m = 2 n_u + 1."""
        return int(self.A.shape[1])

    def sampled(self, name: str):
        """``(t, values)`` pair of a time-varying matrix, the sampled form the Riccati solver takes.

        Parameters
        ----------
        name : str
            ``"A"``, ``"B1"`` or ``"B2"``.

        Returns
        -------
        ((N,) array, (N, ...) array)
        """
        return self.t, getattr(self, name)

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` and ``<path>.json``.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        (Path, Path)
        """
        stem = result_stem(path)
        npz = atomic_save_npz(
            stem.with_suffix(".npz"),
            t=self.t,
            theta=self.theta,
            A=self.A,
            B1=self.B1,
            B2=self.B2,
            C1=self.C1,
            D12=self.D12,
            F=self.F,
        )
        js = atomic_write_json(
            stem.with_suffix(".json"),
            {"period": self.period, "rho": list(self.rho), "form": self.form, "meta": self.meta},
        )
        return npz, js

    @classmethod
    def load(cls, path: str | Path) -> "TransverseLinearization":
        """Read a linearization written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        TransverseLinearization
        """
        stem = result_stem(path)
        info = json.loads(stem.with_suffix(".json").read_text())
        with np.load(stem.with_suffix(".npz")) as d:
            arrays = {k: d[k] for k in ("t", "theta", "A", "B1", "B2", "C1", "D12", "F")}
        return cls(**arrays, period=info["period"], rho=tuple(info["rho"]), form=info["form"], meta=info["meta"])


def output_matrices(rho, n_u: int = 4) -> tuple[np.ndarray, np.ndarray]:
    r"""C1 (n_u + m, m) and D12 (n_u + m, n_u) of the controlled output (73), m = 2 n_u + 1.

    .. math::

        z = C_1 x_\perp + D_{12} v
          = \begin{bmatrix} v \\ \rho_0 I \\ \rho_1 \eta \\ \rho_2 \dot\eta \end{bmatrix}. \qquad (73)

    Parameters
    ----------
    rho : (float, float, float)
        (rho0, rho1, rho2).
    n_u : int
        Number of actuated joints.

    Returns
    -------
    C1, D12 : array
    """
    rho0, rho1, rho2 = rho
    m = 2 * n_u + 1
    C1 = np.zeros((n_u + m, m))
    C1[n_u:, :] = np.diag([rho0] + [rho1] * n_u + [rho2] * n_u)
    D12 = np.zeros((n_u + m, n_u))
    D12[:n_u, :] = np.eye(n_u)
    return C1, D12


def transverse_dynamics(model: HybridBipedModel, gait: Gait) -> ca.Function:
    r"""CasADi function ``(theta, zeta*, zeta*', x_perp, v, w) -> dx_perp/dt`` (exact, nonlinear).

    ``zeta*`` and ``zeta*'`` are the values of zeta*(theta) and d zeta*/d theta
    at ``theta`` (the Jacobians are taken at fixed theta, so only values are needed).

    The transverse dynamics (50) under the input-output linearization of (64), exactly:

    .. math::

        \dot x_\perp = f(x_\perp, t) + g_1(x_\perp, t)\, w + g_2(x_\perp, t)\, v, \qquad (50)

        \dot I = 2\dot\theta\big(\ddot\theta - \zeta_\star'(\theta)\big), \quad
        \frac{d\eta}{dt} = \dot\eta, \quad \ddot\eta = J \ddot q - \phi_a''(\theta)\,\dot\theta^2.

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    gait : Gait
        The orbit.

    Returns
    -------
    casadi.Function
    """
    tc = TransverseCoordinates(gait)
    nu, m = model.n_u, tc.size
    theta = ca.SX.sym("theta")
    zs = ca.SX.sym("zeta_star")
    dzs = ca.SX.sym("dzeta_star")
    x = ca.SX.sym("x_perp", m)
    v = ca.SX.sym("v", nu)
    w = ca.SX.sym("w", model.n)
    q, dq = tc.state_exprs(theta, zs, x)
    tau, o = io_linearization(model, gait, q, dq, v)
    ddq = model.casadi.forward_dynamics(q, dq, tau, w)
    dtheta = o["dtheta"]
    ddtheta = phase_of(model, ddq)
    dI = 2 * dtheta * (ddtheta - dzs)
    ddeta = o["J"] @ ddq - o["ddphi"] * dtheta**2
    rhs = ca.vertcat(dI, x[1 + nu : m], ddeta)
    return ca.Function(
        "transverse_dynamics",
        [theta, zs, dzs, x, v, w],
        [rhs],
        ["theta", "zeta_star", "dzeta_star", "x_perp", "v", "w"],
        ["dx_perp"],
    )


def _printed_matrices(model: HybridBipedModel, zd: dict, zeta: np.ndarray):
    """(68)-(70) as printed (theta' for the printed theta, SPEC section 5), on the whole grid at once.

    ``zd`` holds the zero-dynamics quantities at the grid phases
    (:func:`hinfwalk.gait.orbit.evaluate_points`): q, alpha_bar, beta_bar.
    D11, D12 are the unactuated row's blocks, K_perp = c_a / c_u the phase
    row's actuated part (RABBIT: [1/2, 0, 0, 0]).
    """
    N = len(zeta)
    nu, m = model.n_u, 2 * model.n_u + 1
    u, act = model.unactuated, model.actuated
    c = np.asarray(model.phase_row, dtype=float)
    D = model.D(zd["q"])  # (N, n, n)
    a_bar, b_bar = zd["alpha_bar"], zd["beta_bar"]
    dtheta = -np.sqrt(2 * zeta)
    D11, D12 = D[:, u, u], D[:, u][:, act]
    Daa = D[:, act][:, :, act]
    DT = Daa - np.einsum("ki,kj->kij", D[:, act, u], D12) / D11[:, None, None]
    A = np.zeros((N, m, m))
    A[:, 0, 0] = -2 * dtheta * b_bar / a_bar
    A[:, 1 : 1 + nu, 1 + nu : m] = np.eye(nu)
    B1 = np.zeros((N, m, model.n))
    B1[:, 0, u] = 2 * dtheta / a_bar
    B1_eta = np.zeros((N, nu, model.n))
    B1_eta[:, :, act] = np.linalg.inv(DT)
    B1[:, 1 + nu : m, :] = B1_eta
    B2 = np.zeros((N, m, nu))
    K_perp = c[act] / c[u]
    B2[:, 0, :] = (2 * dtheta / a_bar)[:, None] * (D11[:, None] * K_perp - D12)
    B2[:, 1 + nu : m, :] = np.eye(nu)
    return A, B1, B2


def linearize(
    model: HybridBipedModel,
    gait: Gait,
    rho=(1.0, 200.0, 10.0),
    n: int = 1000,
    *,
    form: str = "exact",
    jump_method: str = "ad",
) -> TransverseLinearization:
    """Transverse linearization of the closed loop (64) along the nominal orbit.

    Parameters
    ----------
    model : HybridBipedModel
    gait : Gait
    rho : (float, float, float)
        Output weights (rho0, rho1, rho2) of (73); §5.4 uses (1, 200, 10).
    n : int
        Number of grid times over the period (uniform in t, endpoints included).
    form : {"exact", "printed"}
        Exact Jacobians (default) or (68)-(70) as printed.
    jump_method : {"ad", "projection"}
        How the impact jump F is computed (see :func:`impact_jump`).

    Returns
    -------
    TransverseLinearization
    """
    if form not in ("exact", "printed"):
        raise ValueError(f"form must be 'exact' or 'printed'; got {form!r}")
    if int(n) != n or n < 10:
        raise ValueError(f"n must be an integer >= 10; got {n!r}")
    rho = tuple(check_positive(r, f"rho[{i}]") for i, r in enumerate(rho))
    if len(rho) != 3:
        raise ValueError(f"rho must have three entries (rho0, rho1, rho2); got {rho!r}")
    orb = gait.orbit()
    T = orb.period
    t = np.linspace(0.0, T, int(n))
    theta = orb.theta_at(t)
    zeta = orb.zeta_at(theta)
    # zeta*' exactly from the zero dynamics (32) at the grid phases
    zd = evaluate_points(model, gait.alpha, gait.theta_plus, gait.theta_minus, gait.s_of(theta))
    dzeta = -(2 * zd["beta_bar"] * zeta + zd["gamma_bar"]) / zd["alpha_bar"]
    nu, mt, nq = model.n_u, 2 * model.n_u + 1, model.n
    if form == "exact":
        f = transverse_dynamics(model, gait)
        th, zs, dzs = ca.SX.sym("theta"), ca.SX.sym("zs"), ca.SX.sym("dzs")
        x, v, w = ca.SX.sym("x", mt), ca.SX.sym("v", nu), ca.SX.sym("w", nq)
        rhs = f(th, zs, dzs, x, v, w)
        jac = ca.Function(
            "transverse_jacobians",
            [th, zs, dzs],
            [
                ca.substitute(J, ca.vertcat(x, v, w), ca.DM.zeros(mt + nu + nq))
                for J in (ca.jacobian(rhs, x), ca.jacobian(rhs, w), ca.jacobian(rhs, v), rhs)
            ],
        )
        Jm = jac.map(len(t))
        Aa, B1a, B2a, r0 = (np.array(o) for o in Jm(theta.reshape(1, -1), zeta.reshape(1, -1), dzeta.reshape(1, -1)))
        A = Aa.reshape(mt, len(t), mt).transpose(1, 0, 2)
        B1 = B1a.reshape(mt, len(t), nq).transpose(1, 0, 2)
        B2 = B2a.reshape(mt, len(t), nu).transpose(1, 0, 2)
        orbit_residual = float(np.abs(r0).max())  # the orbit is an equilibrium of the transverse dynamics
    else:
        A, B1, B2 = _printed_matrices(model, zd, zeta)
        orbit_residual = 0.0
    C1, D12 = output_matrices(rho, nu)
    F = impact_jump(model, gait, method=jump_method)
    return TransverseLinearization(
        t=t,
        theta=theta,
        A=A,
        B1=B1,
        B2=B2,
        C1=C1,
        D12=D12,
        F=F,
        period=T,
        rho=rho,
        form=form,
        meta={"n": int(n), "jump_method": jump_method, "orbit_residual": orbit_residual},
    )


def _zeta_local(orb, theta0: float):
    """zeta*(theta) near theta0 to second order, as a function of a CasADi expression.

    Only the first two Taylor terms matter for Jacobians at theta0; the second
    derivative comes from differentiating the zero dynamics numerically.
    """
    z0 = float(orb.zeta_at(theta0))
    z1 = float(orb.ddtheta_at(theta0))
    e = 1e-5
    z2 = float((orb.ddtheta_at(theta0 + e) - orb.ddtheta_at(theta0 - e)) / (2 * e))
    return lambda th: z0 + z1 * (th - theta0) + 0.5 * z2 * (th - theta0) ** 2


def impact_jump(model: HybridBipedModel, gait: Gait, method: str = "ad") -> np.ndarray:
    r"""Jacobian F (m x m, m = 2 n_u + 1) of the impact map in transverse coordinates (51)-(54), (72).

    .. math::

        x_\perp^+ = F x_\perp^-, \qquad F = P^+_{n(0)}\, d\mu(q, \dot q)\, P^-_{n(T_s)}. \qquad (72)

    Parameters
    ----------
    model : HybridBipedModel
        The robot (its impact map).
    gait : Gait
        The orbit.
    method : {"ad", "projection"}
        ``"ad"``: automatic differentiation of the composite map "x_perp- ->
        state on the guard (theta found by a Newton root finder) -> impact ->
        x_perp+". ``"projection"``: F = P+ dmu P- with the projections (53),
        (54), n(t) = [dq*; ddq*] the orbit's tangent and m the guard's normal.

    Returns
    -------
    (m, m) array

    Raises
    ------
    ValueError
        If ``method`` is neither ``"ad"`` nor ``"projection"``.
    """
    if method not in ("ad", "projection"):
        raise ValueError(f"method must be 'ad' or 'projection'; got {method!r}")
    orb = gait.orbit()
    tc = TransverseCoordinates(gait)
    th_m, th_p = gait.theta_minus, gait.theta_plus
    zeta_m = _zeta_local(orb, th_m)
    zeta_p = _zeta_local(orb, th_p)
    c = model.casadi
    mt = tc.size
    act = [int(i) for i in model.actuated]
    if method == "ad":
        x = ca.SX.sym("x_perp", mt)
        th = ca.SX.sym("theta")
        q, dq = tc.state_exprs(th, zeta_m(th), x)
        guard = c.swing_foot(q)[1]
        root = ca.rootfinder("guard", "newton", ca.Function("g", [th, x], [guard]), {"abstol": 1e-14})
        MX_x = ca.MX.sym("x_perp", mt)
        th_g = root(th_m, MX_x)
        q_fn = ca.Function("state", [th, x], [q, dq])
        qg, dqg = q_fn(th_g, MX_x)
        qp, dqp, _, _ = c.impact(qg, dqg)
        theta_p = phase_of(model, qp)
        dtheta_p = phase_of(model, dqp)
        _, dphi_p, _ = tc.constraint_exprs(theta_p)
        phi_p = tc.constraint_exprs(theta_p)[0]
        qp_a = ca.vertcat(*[qp[i] for i in act])
        dqp_a = ca.vertcat(*[dqp[i] for i in act])
        x_plus = ca.vertcat(dtheta_p**2 - 2 * zeta_p(theta_p), qp_a - phi_p, dqp_a - dphi_p * dtheta_p)
        J = ca.Function("F", [MX_x], [ca.jacobian(x_plus, MX_x)])
        return np.array(J(np.zeros(mt)))
    # projection formula (52)-(54)
    nq = model.n
    qs = ca.SX.sym("q", nq)
    dqs = ca.SX.sym("dq", nq)

    def L_c(zeta_fn, q0, dq0):
        xp = tc.transverse_exprs(qs, dqs, zeta_fn)
        return np.array(ca.Function("Lc", [qs, dqs], [ca.jacobian(xp, ca.vertcat(qs, dqs))])(q0, dq0))

    def tangent(theta0):
        """n = [dq*; ddq*] at theta0 on the orbit, exactly: ddq* = Phi' theta''* + Phi'' theta'*^2."""
        q0 = gait.q_star(theta0)
        d1, d2 = gait.dq_dtheta(theta0), gait.d2q_dtheta2(theta0)
        dth = float(orb.dtheta_at(theta0))
        ddth = float(orb.ddtheta_at(theta0))
        return q0, d1 * dth, np.concatenate([d1 * dth, d1 * ddth + d2 * dth**2])

    qm, dqm, n_T = tangent(th_m)
    qpl, dqpl, n_0 = tangent(th_p)
    Lc_T = L_c(zeta_m, qm, dqm)
    Lc_0 = L_c(zeta_p, qpl, dqpl)
    E = np.array(model.swing_foot_jacobian_e(qm))[1, :nq]
    m_vec = np.concatenate([E, np.zeros(nq)])  # normal of the guard F(q) = 0 in (q, dq) space
    P_minus = (np.eye(2 * nq) - np.outer(n_T, m_vec) / (n_T @ m_vec)) @ np.linalg.solve(
        np.vstack([Lc_T, n_T]), np.vstack([np.eye(mt), np.zeros((1, mt))])
    )
    P_plus = Lc_0 @ (np.eye(2 * nq) - np.outer(n_0, n_0) / (n_0 @ n_0))
    qi, dqi = ca.SX.sym("q", nq), ca.SX.sym("dq", nq)
    qo, dqo, _, _ = c.impact(qi, dqi)
    dmu = np.array(ca.Function("dmu", [qi, dqi], [ca.jacobian(ca.vertcat(qo, dqo), ca.vertcat(qi, dqi))])(qm, dqm))
    return P_plus @ dmu @ P_minus


def blended_jump(F: np.ndarray) -> np.ndarray:
    """Jump of the transverse linearization under an impact-aware reference: Pi F, Pi = diag(1, 0, ..., 0) (m x m).

    With the reference restarted at the post-impact output
    (:mod:`hinfwalk.gait.blend`) the regulated outputs eta~, eta~' are zero
    right after every impact; only I+ = F_I x_perp- (the speed) carries over.

    Parameters
    ----------
    F : ndarray (m, m)
        The impact jump of :func:`impact_jump`.

    Returns
    -------
    ndarray (m, m)
    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[0] != F.shape[1]:
        raise ValueError(f"F must be a square matrix; got shape {F.shape}")
    out = np.zeros_like(F)
    out[0] = F[0]
    return out
