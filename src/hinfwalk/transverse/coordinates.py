"""Transverse coordinates x_perp = [I, eta, eta'] (37)-(48) of a gait's orbit.

eta = q_a - phi_a(theta) (63), and I(theta, theta') = theta'^2 - theta'*(theta)^2
= 2 (zeta - zeta*(theta)) (SPEC section 3.3), so that dI/dtheta = -2 theta''*
and dI/dtheta' = 2 theta'* on the orbit, as in (56). On the orbit x_perp = 0.

The map (q, dq) -> x_perp is defined everywhere near the orbit; the inverse
needs the phase theta (a point of a section theta = const).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validation import as_array
from ..gait.bezier import constraint_profile
from ..gait.gait import Gait

__all__ = ["TransverseCoordinates", "PHASE"]

PHASE = np.array([1.0, 0.5, 0.0, 0.0, 0.0])


class TransverseCoordinates:
    """x_perp of a gait, numerically (NumPy) and symbolically (CasADi).

    Parameters
    ----------
    gait : Gait
        The gait whose orbit the coordinates are transverse to.
    """

    def __init__(self, gait: Gait):
        self.gait = gait
        self.orbit = gait.orbit()

    # -- NumPy --------------------------------------------------------------------------
    def to_transverse(self, q, dq) -> np.ndarray:
        """x_perp (9,) (or (N, 9)) of states (q, dq) ((5,) or (N, 5))."""
        q = as_array(q, "q", (5,), allow_batch=True)
        dq = as_array(dq, "dq", (5,), allow_batch=True)
        theta = q @ PHASE
        dtheta = dq @ PHASE
        g = self.gait
        eta = q[..., 1:] - g.phi(theta)
        dphi = g.dphi(theta)
        deta = dq[..., 1:] - dphi * np.asarray(dtheta)[..., None]
        I = dtheta**2 - 2 * self.orbit.zeta_at(theta)
        return np.concatenate([np.asarray(I)[..., None], eta, deta], axis=-1)

    def from_transverse(self, theta: float, x_perp) -> tuple[np.ndarray, np.ndarray]:
        """The state (q, dq) at phase ``theta`` with transverse coordinates ``x_perp`` (9,).

        theta' is taken negative (walking forward): theta' = -sqrt(theta'*^2 + I).
        """
        x = as_array(x_perp, "x_perp", (9,))
        g = self.gait
        I, eta, deta = x[0], x[1:5], x[5:9]
        qa = g.phi(theta) + eta
        q = np.concatenate([[theta - qa[0] / 2], qa])
        arg = 2 * float(self.orbit.zeta_at(theta)) + I
        if arg <= 0:
            raise ValueError(f"I = {I:.4g} is below -theta'*^2 = {-2 * float(self.orbit.zeta_at(theta)):.4g}: no such state")
        dtheta = -np.sqrt(arg)
        dqa = g.dphi(theta) * dtheta + deta
        dq = np.concatenate([[dtheta - dqa[0] / 2], dqa])
        return q, dq

    # -- CasADi -----------------------------------------------------------------------------
    def constraint_exprs(self, theta):
        """phi, phi', phi'' at the symbolic phase ``theta`` (4, each)."""
        g = self.gait
        span = g.theta_minus - g.theta_plus
        s = (theta - g.theta_plus) / span
        alpha = ca.DM(g.alpha)
        b, bs, bss = constraint_profile(alpha, s)
        return b, bs / span, bss / span**2

    def state_exprs(self, theta, zeta_star, x_perp):
        """(q, dq) as CasADi expressions of theta, the value zeta*(theta) and x_perp."""
        phi, dphi, _ = self.constraint_exprs(theta)
        I, eta, deta = x_perp[0], x_perp[1:5], x_perp[5:9]
        qa = phi + eta
        q = ca.vertcat(theta - qa[0] / 2, qa)
        dtheta = -ca.sqrt(2 * zeta_star + I)
        dqa = dphi * dtheta + deta
        dq = ca.vertcat(dtheta - dqa[0] / 2, dqa)
        return q, dq

    def transverse_exprs(self, q, dq, zeta_star_of_theta):
        """x_perp of symbolic (q, dq); ``zeta_star_of_theta`` maps a theta expression to zeta*(theta)."""
        theta = q[0] + q[1] / 2
        dtheta = dq[0] + dq[1] / 2
        phi, dphi, _ = self.constraint_exprs(theta)
        eta = q[1:5] - phi
        deta = dq[1:5] - dphi * dtheta
        I = dtheta**2 - 2 * zeta_star_of_theta(theta)
        return ca.vertcat(I, eta, deta)
