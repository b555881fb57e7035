"""Hybrid zero dynamics (32)-(36), (66)-(67), derived from the model.

On the zero-dynamics surface q_a = phi_a(theta), the unactuated coordinate
follows from theta = c q (c = ``model.phase_row``; RABBIT: q1 = theta -
phi_2(theta)/2, (59)), and the unactuated row u of (58) gives

    alpha_bar(theta) theta'' + beta_bar(theta) theta'^2 + gamma_bar(theta) = 0     (32)

with alpha_bar = D_u Phi', beta_bar = D_u Phi'' + [H_u(Phi, Phi') - G_u(Phi)],
gamma_bar = G_u(Phi) (SPEC section 5: the printed (66) has the sign of the
D_11 phi_2''/2 term wrong; here it comes straight from (58)).

With zeta = theta'^2 / 2, d zeta / d theta = theta'' = a(theta) zeta + b(theta),
a = -2 beta_bar / alpha_bar, b = -gamma_bar / alpha_bar: a linear ODE in theta,
integrated exactly in theta (no time stepping). Over a step from theta+ to
theta-, zeta(theta-) = Psi zeta+ + K; the impact gives zeta+ = delta^2 zeta-
with delta = theta'+ / theta'-; the restricted Poincare map's fixed point is
zeta- = K / (1 - delta^2 Psi), stable if delta^2 Psi < 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.interface import HybridBipedModel
from .bezier import constraint_profile

__all__ = ["ZeroDynamicsFunctions", "virtual_constraints", "surface_state", "hzd_first_columns"]


def surface_state(model: HybridBipedModel, theta, qa, dqa=None, ddqa=None):
    """The full configuration (and its theta-derivatives) on the surface q_a = phi_a(theta).

    The unactuated coordinate u solves theta = c q: q_u = (theta - c_a . q_a) / c_u,
    dq_u/dtheta = (1 - c_a . q_a') / c_u, d2q_u/dtheta2 = -c_a . q_a'' / c_u
    (c = ``model.phase_row``, a = ``model.actuated``). NumPy vectors (n_u,)
    or CasADi columns; returns the (n,) vectors in the same kind (None for
    a derivative that was not given).

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    theta : float or CasADi scalar
        Phase (rad).
    qa : (n_u,) array or CasADi column
        phi_a(theta) (rad).
    dqa, ddqa : (n_u,) array or CasADi column, optional
        Its first and second theta-derivatives.

    Returns
    -------
    q, dq_dtheta, d2q_dtheta2 : (n,) array or CasADi column, or None
    """
    c = np.asarray(model.phase_row, dtype=float)
    u, act = model.unactuated, [int(i) for i in model.actuated]
    cu, ca_ = float(c[u]), c[act]

    def dot(v):
        return sum(float(ca_[k]) * v[k] for k in range(len(act)) if ca_[k] != 0.0)

    def assemble(first, rest):
        if first is None:
            return None
        entries = [None] * model.n
        entries[u] = first
        for k, i in enumerate(act):
            entries[i] = rest[k]
        if isinstance(rest, np.ndarray):
            return np.array([float(e) for e in entries])
        return ca.vertcat(*entries)

    q = assemble((theta - dot(qa)) / cu if cu != 1.0 else theta - dot(qa), qa)
    dq = None if dqa is None else assemble((1 - dot(dqa)) / cu if cu != 1.0 else 1 - dot(dqa), dqa)
    ddq = None if ddqa is None else assemble(-dot(ddqa) / cu if cu != 1.0 else -dot(ddqa), ddqa)
    return q, dq, ddq


def virtual_constraints(model: HybridBipedModel, alpha, theta_plus, theta_minus, theta):
    """q = Phi(theta) and its first two theta-derivatives on the zero-dynamics surface.

    Parameters
    ----------
    model : HybridBipedModel
        Gives the phase row and the actuated coordinates.
    alpha : (n_u, M + 1) NumPy array or CasADi matrix
        Bézier coefficients of the actuated coordinates.
    theta_plus, theta_minus : scalars
        Phase at the start and at the end of the step.
    theta : scalar
        Phase variable (rad).

    Returns
    -------
    q, dq_dtheta, d2q_dtheta2 : (n,) vectors (CasADi column vectors for symbolic input)
    """
    span = theta_minus - theta_plus
    s = (theta - theta_plus) / span
    b, bs, bss = constraint_profile(alpha, s)
    return surface_state(model, theta, b, bs / span, bss / span**2)


def hzd_first_columns(model: HybridBipedModel, alpha_tail, theta_minus):
    """Complete the Bézier coefficients so that the zero dynamics are impact invariant.

    Given the last M - 1 columns (n_u x (M - 1)) and theta-, the pre-impact
    configuration q- = Phi(theta-) fixes the post-impact one q+ = R q-, hence
    theta+ and column 0 (= q+_a); the impact of the velocity Phi'(theta-)
    fixes the post-impact direction and hence column 1, so that a motion on
    the zero dynamics stays on it through the impact.

    Parameters
    ----------
    model : HybridBipedModel
        The robot (its relabeling and impact map).
    alpha_tail : (n_u, M - 1) array or CasADi matrix
        The last M - 1 columns.
    theta_minus : float or CasADi scalar
        Phase just before the impact (rad).

    Returns
    -------
    alpha : (n_u, M + 1) matrix, theta_plus : scalar, delta : scalar (theta'+ / theta'-)
    """
    symbolic = not isinstance(alpha_tail, np.ndarray)
    M = int(alpha_tail.shape[1]) + 1  # degree
    act = [int(i) for i in model.actuated]
    c = np.asarray(model.phase_row, dtype=float)
    a_prev, a_last = alpha_tail[:, M - 3], alpha_tail[:, M - 2]
    q_minus, _, _ = surface_state(model, theta_minus, a_last)
    R = ca.DM(model.relabel) if symbolic else model.relabel
    q_plus = R @ q_minus
    theta_plus = sum(float(c[i]) * q_plus[i] for i in range(model.n) if c[i] != 0.0)
    span = theta_minus - theta_plus
    dqa_minus = M * (a_last - a_prev) / span
    _, dq_minus, _ = surface_state(model, theta_minus, a_last, dqa_minus)
    if symbolic:
        _, dq_plus, _, _ = model.casadi.impact(q_minus, dq_minus)
    else:
        dq_plus = model.impact(q_minus, dq_minus).dq
    delta = sum(float(c[i]) * dq_plus[i] for i in range(model.n) if c[i] != 0.0)
    if symbolic:
        col0 = ca.vertcat(*[q_plus[i] for i in act])
        dq_plus_a = ca.vertcat(*[dq_plus[i] for i in act])
    else:
        col0 = np.asarray(q_plus)[act]
        dq_plus_a = np.asarray(dq_plus)[act]
    col1 = col0 + span / M * dq_plus_a / delta
    if symbolic:
        alpha = ca.horzcat(col0, col1, alpha_tail)
    else:
        n_u = len(act)
        alpha = np.hstack([np.reshape(col0, (n_u, 1)), np.reshape(col1, (n_u, 1)), alpha_tail])
    return alpha, theta_plus, delta


@dataclass(frozen=True)
class ZeroDynamicsFunctions:
    """CasADi functions of the zero dynamics of one model and Bézier degree (build once, reuse).

    ``point(alpha_flat(n_u (M+1)), theta_plus, theta_minus, s)`` returns, at the phase
    theta = theta+ + s (theta- - theta+):

    ``theta, q(n), dq_dtheta(n), d2q_dtheta2(n), alpha_bar, beta_bar, gamma_bar,
    torque_a(n_u), torque_b(n_u), torque_c(n_u), grf_a(2), grf_b(2), grf_c(2),
    swing_foot(2), swing_foot_velocity(2)``

    where the torque on the surface is ``torque_a theta'' + torque_b theta'^2
    + torque_c``, the stance ground force likewise, and the swing foot's
    velocity is ``swing_foot_velocity * theta'``. ``alpha_flat`` is the
    (n_u, M + 1) coefficient matrix in column-major order.

    Attributes
    ----------
    point : casadi.Function
        The function above.
    degree : int
        Degree M of the Bézier polynomials.
    """

    point: ca.Function
    degree: int = 5

    @classmethod
    def build(cls, model: HybridBipedModel, degree: int = 5) -> "ZeroDynamicsFunctions":
        r"""Derive :attr:`point` for ``model`` (row u: the unactuated coordinate, :math:`B^\perp` of (32)).

        The zero dynamics (32) with the coefficients (33)-(35) on the surface :math:`q = \Phi(\theta)`
        (:math:`C(\Phi, \Phi')\Phi'` is the velocity-quadratic part of H at unit theta'):

        .. math::

            \bar\alpha(\theta)\ddot\theta + \bar\beta(\theta)\dot\theta^2 + \bar\gamma(\theta) = 0,
            \quad \bar\alpha = B^\perp D(\Phi)\Phi', \quad
            \bar\beta = B^\perp [C(\Phi, \Phi')\Phi' + D(\Phi)\Phi''], \quad
            \bar\gamma = B^\perp G(\Phi).

        Parameters
        ----------
        model : HybridBipedModel
            The robot.
        degree : int
            Degree M of the Bézier polynomials.

        Returns
        -------
        ZeroDynamicsFunctions
        """
        n, n_u = model.n, model.n_u
        af = ca.SX.sym("alpha", n_u * (degree + 1))
        alpha = ca.reshape(af, n_u, degree + 1)
        thp = ca.SX.sym("theta_plus")
        thm = ca.SX.sym("theta_minus")
        s = ca.SX.sym("s")
        theta = thp + s * (thm - thp)
        q, dq, ddq = virtual_constraints(model, alpha, thp, thm, theta)
        c = model.casadi
        D = c.D(q)
        G = c.G(q)
        Hq = c.H(q, dq) - G  # velocity-quadratic part at unit theta'
        u = model.unactuated
        Bt = ca.DM(np.asarray(model.B, dtype=float).T)  # B is a selection of the actuated rows
        a_bar = D[u, :] @ dq
        b_bar = D[u, :] @ ddq + Hq[u]
        g_bar = G[u]
        tau_a = Bt @ (D @ dq)
        tau_b = Bt @ (D @ ddq + Hq)
        tau_c = Bt @ G
        zn = ca.SX.zeros(n)
        ze = ca.SX.zeros(model.n_e)
        grf_c = c.ground_reaction(q, zn, zn, ze)
        grf_a = c.ground_reaction(q, zn, dq, ze) - grf_c
        grf_b = c.ground_reaction(q, dq, ddq, ze) - grf_c
        foot = c.swing_foot(q)
        foot_v = c.swing_foot_jacobian_e(q)[:, :n] @ dq
        point = ca.Function(
            "zero_dynamics_point",
            [af, thp, thm, s],
            [theta, q, dq, ddq, a_bar, b_bar, g_bar, tau_a, tau_b, tau_c, grf_a, grf_b, grf_c, foot, foot_v],
            ["alpha", "theta_plus", "theta_minus", "s"],
            [
                "theta",
                "q",
                "dq_dtheta",
                "d2q_dtheta2",
                "alpha_bar",
                "beta_bar",
                "gamma_bar",
                "torque_a",
                "torque_b",
                "torque_c",
                "grf_a",
                "grf_b",
                "grf_c",
                "swing_foot",
                "swing_foot_velocity",
            ],
        )
        return cls(point=point, degree=degree)


def integrate_linear_zeta(span, a_nodes, b_nodes, a_mid, b_mid, h):
    """RK4 for dy/ds = span (a(s) y + b(s)) on a uniform s grid, for y = (Psi, K).

    Works for NumPy arrays and CasADi expressions. ``a_nodes``/``b_nodes`` are
    the coefficients at the N+1 nodes, ``a_mid``/``b_mid`` at the N midpoints.
    Returns the lists Psi_j, K_j at the nodes (Psi_0 = 1, K_0 = 0).
    """
    n = len(a_mid)
    Psi, K = [1.0], [0.0]
    p, k = 1.0, 0.0
    for j in range(n):
        a0, am, a1 = span * a_nodes[j], span * a_mid[j], span * a_nodes[j + 1]
        b0, bm, b1 = span * b_nodes[j], span * b_mid[j], span * b_nodes[j + 1]
        # Psi' = a Psi ; K' = a K + b
        kp1 = a0 * p
        kk1 = a0 * k + b0
        kp2 = am * (p + h / 2 * kp1)
        kk2 = am * (k + h / 2 * kk1) + bm
        kp3 = am * (p + h / 2 * kp2)
        kk3 = am * (k + h / 2 * kk2) + bm
        kp4 = a1 * (p + h * kp3)
        kk4 = a1 * (k + h * kk3) + b1
        p = p + h / 6 * (kp1 + 2 * kp2 + 2 * kp3 + kp4)
        k = k + h / 6 * (kk1 + 2 * kk2 + 2 * kk3 + kk4)
        Psi.append(p)
        K.append(k)
    return Psi, K
