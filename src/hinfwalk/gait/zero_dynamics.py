"""Hybrid zero dynamics (32)-(36), (66)-(67), derived from the model.

On the zero-dynamics surface q_a = phi_a(theta), q1 = theta - phi_2(theta)/2
(so that theta = q1 + q2/2, (59)), the unactuated first row of (58) gives

    alpha_bar(theta) theta'' + beta_bar(theta) theta'^2 + gamma_bar(theta) = 0     (32)

with alpha_bar = D_1 Phi', beta_bar = D_1 Phi'' + [H_1(Phi, Phi') - G_1(Phi)],
gamma_bar = G_1(Phi) (SPEC section 5: the printed (66) has the sign of the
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

from ..model.biped import PlanarBiped
from ..model.symbolic import RELABEL
from .bezier import constraint_profile

__all__ = ["ZeroDynamicsFunctions", "virtual_constraints", "hzd_first_columns", "PHASE"]

#: theta = PHASE @ q
PHASE = np.array([1.0, 0.5, 0.0, 0.0, 0.0])


def virtual_constraints(alpha, theta_plus, theta_minus, theta):
    """q = Phi(theta) and its first two theta-derivatives on the zero-dynamics surface.

    Parameters
    ----------
    alpha : (4, 6) NumPy array or CasADi matrix
        Bézier coefficients of q2..q5.
    theta_plus, theta_minus : scalars
        Phase at the start and at the end of the step.
    theta : scalar
        Phase variable (rad).

    Returns
    -------
    q, dq_dtheta, d2q_dtheta2 : (5,) vectors (CasADi column vectors for symbolic input)
    """
    span = theta_minus - theta_plus
    s = (theta - theta_plus) / span
    b, bs, bss = constraint_profile(alpha, s)
    qa = b
    dqa = bs / span
    ddqa = bss / span**2
    if isinstance(qa, np.ndarray):
        q = np.concatenate([[theta - qa[0] / 2], qa])
        dq = np.concatenate([[1 - dqa[0] / 2], dqa])
        ddq = np.concatenate([[-ddqa[0] / 2], ddqa])
        return q, dq, ddq
    q = ca.vertcat(theta - qa[0] / 2, qa)
    dq = ca.vertcat(1 - dqa[0] / 2, dqa)
    ddq = ca.vertcat(-ddqa[0] / 2, ddqa)
    return q, dq, ddq


def hzd_first_columns(model: PlanarBiped, alpha_tail, theta_minus):
    """Complete the Bézier coefficients so that the zero dynamics are impact invariant.

    Given the last four columns (4x4) and theta-, the pre-impact configuration
    q- = Phi(theta-) fixes the post-impact one q+ = R q-, hence theta+ and
    column 0 (= q+_a); the impact of the velocity Phi'(theta-) fixes the
    post-impact direction and hence column 1, so that a motion on the zero
    dynamics stays on it through the impact.

    Returns
    -------
    alpha : (4, 6) matrix, theta_plus : scalar, delta : scalar (theta'+ / theta'-)
    """
    symbolic = not isinstance(alpha_tail, np.ndarray)
    cat = ca.horzcat if symbolic else np.hstack
    a4, a5 = alpha_tail[:, 2], alpha_tail[:, 3]
    if symbolic:
        q_minus = ca.vertcat(theta_minus - a5[0] / 2, a5)
    else:
        q_minus = np.concatenate([[theta_minus - a5[0] / 2], a5])
    R = ca.DM(RELABEL) if symbolic else RELABEL
    q_plus = R @ q_minus
    theta_plus = q_plus[0] + q_plus[1] / 2
    span = theta_minus - theta_plus
    dqa_minus = 5 * (a5 - a4) / span
    if symbolic:
        dq_minus = ca.vertcat(1 - dqa_minus[0] / 2, dqa_minus)
        _, dq_plus, _, _ = model.casadi.impact(q_minus, dq_minus)
    else:
        dq_minus = np.concatenate([[1 - dqa_minus[0] / 2], dqa_minus])
        dq_plus = model.impact(q_minus, dq_minus).dq
    delta = dq_plus[0] + dq_plus[1] / 2
    col0 = q_plus[1:5]
    col1 = col0 + span / 5 * dq_plus[1:5] / delta
    if symbolic:
        alpha = ca.horzcat(col0, col1, alpha_tail)
    else:
        alpha = cat([np.reshape(col0, (4, 1)), np.reshape(col1, (4, 1)), alpha_tail])
    return alpha, theta_plus, delta


@dataclass(frozen=True)
class ZeroDynamicsFunctions:
    """CasADi functions of the zero dynamics of one model (build once, reuse).

    ``point(alpha_flat(24), theta_plus, theta_minus, s)`` returns, at the phase
    theta = theta+ + s (theta- - theta+):

    ``theta, q(5), dq_dtheta(5), d2q_dtheta2(5), alpha_bar, beta_bar, gamma_bar,
    torque_a(4), torque_b(4), torque_c(4), grf_a(2), grf_b(2), grf_c(2),
    swing_foot(2), swing_foot_velocity(2)``

    where the torque on the surface is ``torque_a theta'' + torque_b theta'^2
    + torque_c``, the stance ground force likewise, and the swing foot's
    velocity is ``swing_foot_velocity * theta'``. ``alpha_flat`` is the (4, 6)
    coefficient matrix in column-major order.
    """

    point: ca.Function

    @classmethod
    def build(cls, model: PlanarBiped) -> "ZeroDynamicsFunctions":
        af = ca.SX.sym("alpha", 24)
        alpha = ca.reshape(af, 4, 6)
        thp = ca.SX.sym("theta_plus")
        thm = ca.SX.sym("theta_minus")
        s = ca.SX.sym("s")
        theta = thp + s * (thm - thp)
        q, dq, ddq = virtual_constraints(alpha, thp, thm, theta)
        c = model.casadi
        D = c.D(q)
        G = c.G(q)
        Hq = c.H(q, dq) - G  # velocity-quadratic part at unit theta'
        a_bar = D[0, :] @ dq
        b_bar = D[0, :] @ ddq + Hq[0]
        g_bar = G[0]
        tau_a = D[1:, :] @ dq
        tau_b = D[1:, :] @ ddq + Hq[1:]
        tau_c = G[1:]
        z5 = ca.SX.zeros(5)
        z7 = ca.SX.zeros(7)
        grf_c = c.ground_reaction(q, z5, z5, z7)
        grf_a = c.ground_reaction(q, z5, dq, z7) - grf_c
        grf_b = c.ground_reaction(q, dq, ddq, z7) - grf_c
        foot = c.swing_foot(q)
        foot_v = c.swing_foot_jacobian_e(q)[:, :5] @ dq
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
        return cls(point=point)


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
