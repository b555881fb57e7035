"""Contact-aware torque: the nearest torque that keeps the stance foot on the ground.

At a (measured or estimated) state x the stance-foot force is affine in the
joint torque, F(tau) = a(x) + Lambda(x) tau (2 x n_u): the ground reaction of the
extended model (SPEC section 2) with q'' = D^-1 (B tau - H). The controller's
command tau_c is replaced by the solution of the small QP

    minimize    |tau - tau_c|^2                    (Euclidean, N^2 m^2)
    subject to  F_y(tau) >= F_min,                 (the foot presses on the ground)
                |F_x(tau)| <= mu_c F_y(tau),       (inside a friction cone narrower than the ground's)
                |tau_i| <= tau_max,                (actuator limits; optional)

so a command that would pull the foot off the ground or make it slip is
changed as little as possible, and a command that respects the limits is
left alone (tau = tau_c exactly).

How it is solved inside the compiled sample (no Python per sample): the
three force constraints are half-spaces r_j tau + d_j >= 0 in torque space;
the projection onto their intersection is the nearest primal-feasible point
among the projections onto the affine hulls of every face (the point itself,
three single faces, the two vertices of the force polygon), which is exact
for a convex set; since the rows are N Lambda (rank 2) this is computed in the
2-D force space with the metric (Lambda Lambda^T)^-1. The actuator box is handled by ``iterations`` Dykstra iterations
between that polyhedron and the box (Dykstra's algorithm converges to the
projection onto the intersection), ending with the box, so the limits hold
exactly. When the box is not active the first iteration is already the exact
solution; when it is, the default 4 iterations come within 2e-3 N m of an
SQP solution (SLSQP; 2 iterations: 0.6 N m, 6: 1e-4 N m) and leave the force
constraints violated by at most 0.04 N, well inside the margins.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .._casadi import spd_solve
from ..model.interface import HybridBipedModel

__all__ = ["ContactLimits", "contact_aware_torque", "shape_torque", "force_map", "CONTACT_DIAGNOSTICS"]

#: Diagnostics returned by :func:`contact_aware_torque`, in order.
CONTACT_DIAGNOSTICS = ("torque_correction", "predicted_fy", "predicted_friction_ratio")

_INF = 1e30


@dataclass(frozen=True)
class ContactLimits:
    """Limits of the contact-aware torque (module docstring).

    Attributes
    ----------
    mu_c : float
        Friction ratio the controller allows, |F_x| <= mu_c F_y; must be below
        the ground's coefficient (RABBIT's checks use 0.6). Default 0.45.
    f_min : float
        Smallest normal force (N) the controller allows, >= 0. Default 40 N
        (about 1/8 of RABBIT's weight).
    torque_max : float or None
        Actuator limit (N m) on each joint (RABBIT's motors: 150 N m);
        None (default): none.
    iterations : int
        Dykstra iterations between the force polyhedron and the actuator box (1 to 20).
    """

    mu_c: float = 0.45
    f_min: float = 40.0
    torque_max: float | None = None
    iterations: int = 4

    def __post_init__(self):
        if not (self.mu_c == self.mu_c) or not 0.0 < self.mu_c < 10.0:
            raise ValueError(
                f"contact mu_c must be in (0, 10) (and below the ground's friction coefficient); got {self.mu_c!r}"
            )
        if not (self.f_min == self.f_min) or not 0.0 <= self.f_min < 1e5:
            raise ValueError(f"contact f_min must be in [0, 1e5) N; got {self.f_min!r}")
        if self.torque_max is not None and (
            not (self.torque_max == self.torque_max) or not 0.0 < self.torque_max <= 1e5
        ):
            raise ValueError(f"contact torque_max must be in (0, 1e5] N m, or None; got {self.torque_max!r}")
        if int(self.iterations) != self.iterations or not 1 <= self.iterations <= 20:
            raise ValueError(f"contact iterations must be an integer in [1, 20]; got {self.iterations!r}")

    def check_ground(self, mu: float) -> None:
        """Raise if ``mu_c`` is not below the ground's friction coefficient ``mu``.

        Parameters
        ----------
        mu : float
            The ground's friction coefficient.

        Raises
        ------
        ValueError
            If ``mu_c >= mu``.
        """
        if self.mu_c >= mu:
            raise ValueError(f"contact mu_c = {self.mu_c} must be below the ground's friction coefficient mu = {mu}")


def force_map(model: HybridBipedModel, q, dq, w_e=None):
    """(a (2,), Lambda (2 x n_u)) with F(tau) = a + Lambda tau at the state (q, dq), as CasADi expressions.

    q'' = D^-1 (B tau - H + w) = X_B tau - X_H with [X_B, X_H] = D^-1 [B, H - w],
    the same factorization the input-output linearization uses (the generated
    code computes it once), and F is affine in q''. ``w_e`` (n + 2, optional) is
    an external extended generalized force (an estimated hip force, say: it
    changes the accelerations and, through its last two entries, the stance
    foot's balance); none by default.

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    q, dq : CasADi (n,)
        The state (rad, rad/s).
    w_e : CasADi (n + 2,), optional
        An external extended generalized force (N or N m per coordinate); None: none.

    Returns
    -------
    a : CasADi (2,)
        The stance-foot ground force (F_x, F_y) (N) with zero torque.
    Lambda : CasADi (2, n_u)
        Its sensitivity to the torque (N per N m).
    """
    nu = model.n_u
    D = model.casadi.D(q)
    H = model.casadi.H(q, dq)
    if w_e is not None:
        H = H - w_e[: model.n]
    X = spd_solve(D, ca.horzcat(ca.DM(np.asarray(model.B, dtype=float)), H))
    XB, XH = X[:, :nu], X[:, nu]
    zero_w = ca.DM.zeros(model.n_e) if w_e is None else w_e
    a = model.casadi.ground_reaction(q, dq, -XH, zero_w)
    F0 = model.casadi.ground_reaction(q, dq, ca.DM.zeros(model.n), zero_w)
    # ground_reaction is affine in q'': its linear part applied to each column of X_B
    Lam = ca.horzcat(*[model.casadi.ground_reaction(q, dq, XB[:, j], zero_w) - F0 for j in range(nu)])
    return a, Lam


def _project_polyhedron(p, R, d, triple: bool = True):
    """Euclidean projection of p (4,) onto {tau : R tau + d >= 0} (three half-spaces), exactly.

    The nearest primal-feasible point among the projections onto the affine
    hulls of the faces (none, one, two or three active constraints).
    """
    rows = [R[j, :].T for j in range(3)]
    cands = [(p, 1)]
    # single faces
    for j in range(3):
        r = rows[j]
        rr = ca.dot(r, r)
        viol = ca.dot(r, p) + d[j]
        cands.append((p - r * (viol / ca.fmax(rr, 1e-300)), rr > 1e-12))
    # pairs of faces
    for j, k in ((0, 1), (0, 2), (1, 2)):
        rj, rk = rows[j], rows[k]
        a11, a12, a22 = ca.dot(rj, rj), ca.dot(rj, rk), ca.dot(rk, rk)
        det = a11 * a22 - a12 * a12
        b1 = -(ca.dot(rj, p) + d[j])
        b2 = -(ca.dot(rk, p) + d[k])
        ok = det > 1e-9 * ca.fmax(a11 * a22, 1e-300)
        sdet = ca.if_else(ok, det, 1.0)
        l1 = (a22 * b1 - a12 * b2) / sdet
        l2 = (a11 * b2 - a12 * b1) / sdet
        cands.append((p + rj * l1 + rk * l2, ok))
    # all three (only when the rows are independent; never for a 2-D force with F_min > 0, whose
    # rows R = N Lambda have rank 2: the controller skips it)
    if triple:
        G = R @ R.T
        detG = ca.det(G)
        okG = detG > 1e-9 * ca.fmax(G[0, 0] * G[1, 1] * G[2, 2], 1e-300)
        lam3 = ca.solve(ca.if_else(okG, G, ca.DM.eye(3)), -(R @ p + d))
        cands.append((p + R.T @ lam3, okG))
    best, best_dist = p, ca.DM(_INF)
    scale = 1e-9 * (1.0 + ca.norm_inf(d))
    for c, valid in cands:
        g = R @ c + d
        feasible = ca.logic_and(valid, ca.mmin(g) >= -scale)
        dist = ca.sumsqr(c - p)
        take = ca.logic_and(feasible, dist < best_dist)
        best = ca.if_else(take, c, best)
        best_dist = ca.if_else(take, dist, best_dist)
    return best


def _force_space_projector(a, Lam, mu_c: float, f_min: float):
    """p -> Euclidean projection of p (4,) onto {tau : a + Lam tau in K}, K = {F_y >= f_min, |F_x| <= mu_c F_y}.

    The same projection as :func:`_project_polyhedron` with R = N Lam, done in
    the 2-D force space: moving tau by Lam^T G^-1 dF (G = Lam Lam^T) is the
    cheapest way to move the force by dF, with cost dF^T G^-1 dF, so the
    projection is the nearest point of the polygon K in that metric: F itself,
    the projection onto one of its three edges, or one of its two vertices
    (+-mu_c f_min, f_min), whichever is feasible and cheapest.
    """
    G = Lam @ Lam.T
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    ok = det > 1e-12 * ca.fmax(G[0, 0] * G[1, 1], 1e-300)
    sdet = ca.if_else(ok, det, 1.0)
    Ginv = ca.vertcat(ca.horzcat(G[1, 1], -G[0, 1]), ca.horzcat(-G[1, 0], G[0, 0])) / sdet
    normals = [ca.DM([0.0, 1.0]), ca.DM([-1.0, mu_c]), ca.DM([1.0, mu_c])]
    bounds = [f_min, 0.0, 0.0]
    vertices = [ca.DM([-mu_c * f_min, f_min]), ca.DM([mu_c * f_min, f_min])]
    nGn = [ca.dot(n, G @ n) for n in normals]

    def feasible(F):
        tol = 1e-9 * (1.0 + ca.norm_inf(F))
        return ca.logic_and(ca.logic_and(F[1] >= f_min - tol, mu_c * F[1] - F[0] >= -tol), mu_c * F[1] + F[0] >= -tol)

    def project(p):
        F = a + Lam @ p
        best, best_cost = p, ca.if_else(feasible(F), 0.0, _INF)
        for n, b, g in zip(normals, bounds, nGn):
            t = (b - ca.dot(n, F)) / ca.fmax(g, 1e-300)
            Fn = F + G @ n * t
            cost = t * t * g
            take = ca.logic_and(ca.logic_and(feasible(Fn), cost < best_cost), t > 0)
            best = ca.if_else(take, p + Lam.T @ n * t, best)
            best_cost = ca.if_else(take, cost, best_cost)
        for V in vertices:
            dF = V - F
            cost = ca.dot(dF, Ginv @ dF)
            take = cost < best_cost
            best = ca.if_else(take, p + Lam.T @ (Ginv @ dF), best)
            best_cost = ca.if_else(take, cost, best_cost)
        return ca.if_else(ok, best, p)

    return project


def contact_aware_torque(model: HybridBipedModel, q, dq, tau_cmd, limits: ContactLimits, w_e=None):
    """The torque of the QP in the module docstring, and its diagnostics, as CasADi expressions.

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    q, dq : CasADi (n,)
        The state the controller acts on (measured or estimated).
    tau_cmd : CasADi (n_u,)
        The controller's command (N m).
    limits : ContactLimits
        The friction ratio, normal force and torque limits.
    w_e : CasADi (n + 2,), optional
        An estimated external extended generalized force (:func:`force_map`).

    Returns
    -------
    tau : CasADi (n_u,)
        The torque to apply (N m).
    diagnostics : CasADi (3,)
        ``CONTACT_DIAGNOSTICS``: |tau - tau_cmd| (N m), the predicted F_y (N)
        and |F_x| / F_y at the state with the applied torque.
    """
    a, Lam = force_map(model, q, dq, w_e)
    project = _force_space_projector(a, Lam, float(limits.mu_c), float(limits.f_min))
    if limits.torque_max is None:
        tau = project(tau_cmd)
    else:
        tm = float(limits.torque_max)
        # Dykstra's alternating projections between the force polyhedron and the box (converges
        # to the projection onto the intersection), a fixed number of times, ending with the box
        x = tau_cmd
        p_inc = ca.DM.zeros(model.n_u)
        q_inc = ca.DM.zeros(model.n_u)
        for _ in range(int(limits.iterations)):
            y = project(x + p_inc)
            p_inc = x + p_inc - y
            x_new = ca.fmin(ca.fmax(y + q_inc, -tm), tm)
            q_inc = y + q_inc - x_new
            x = x_new
        tau = x
    F = a + Lam @ tau
    diag = ca.vertcat(ca.norm_2(tau - tau_cmd), F[1], ca.fabs(F[0]) / ca.fmax(F[1], 1e-9))
    return tau, diag


def shape_torque(
    model: HybridBipedModel,
    q,
    dq,
    tau_cmd,
    *,
    contact: ContactLimits | None = None,
    torque_limit: float | None = None,
    w_e=None,
):
    """The torque a controller applies after its law: contact-aware QP, or plain saturation, or as commanded.

    With ``contact`` the QP uses ``contact.torque_max``, or ``torque_limit``
    if that is set (the smaller of the two), and predicts the ground force
    with the estimated external force ``w_e`` if given. Returns ``(tau,
    diagnostics)``; the diagnostics (``CONTACT_DIAGNOSTICS``) are empty
    without ``contact``.

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    q, dq : CasADi (n,)
        The state the controller acts on (measured or estimated; rad, rad/s).
    tau_cmd : CasADi (n_u,)
        The law's command (N m).
    contact : ContactLimits, optional
        Limits of the contact-aware torque; None: no QP.
    torque_limit : float, optional
        Limit (N m) of each joint torque: the QP's box (the smaller of it and ``contact.torque_max``), or a plain
        saturation without ``contact``; None: none.
    w_e : CasADi (n + 2,), optional
        Estimated external extended generalized force for the force prediction (:func:`force_map`).

    Returns
    -------
    tau : CasADi (n_u,)
        The torque to apply (N m).
    diagnostics : CasADi (3,) or (0,)
        ``CONTACT_DIAGNOSTICS`` with ``contact`` (:func:`contact_aware_torque`), empty without.
    """
    if contact is not None:
        tmax = contact.torque_max
        if torque_limit is not None:
            tmax = torque_limit if tmax is None else min(tmax, torque_limit)
        if tmax != contact.torque_max:
            contact = ContactLimits(
                mu_c=contact.mu_c, f_min=contact.f_min, torque_max=tmax, iterations=contact.iterations
            )
        return contact_aware_torque(model, q, dq, tau_cmd, contact, w_e=w_e)
    if torque_limit is not None:
        tau_cmd = ca.fmin(ca.fmax(tau_cmd, -torque_limit), torque_limit)
    return tau_cmd, ca.SX.zeros(0)
