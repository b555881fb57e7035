"""Transverse coordinates x_perp = [I, eta, eta'] (37)-(48) of a gait's orbit.

eta = q_a - phi_a(theta) (63) (n_u entries), and I(theta, theta') = theta'^2 - theta'*(theta)^2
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
from ..gait.outputs import phase_of
from ..gait.zero_dynamics import surface_state

__all__ = ["TransverseCoordinates"]


class TransverseCoordinates:
    """x_perp of a gait, numerically (NumPy) and symbolically (CasADi).

    x_perp = [I, eta (n_u), eta' (n_u)] has 2 n_u + 1 = 2 n - 1 entries (9 for RABBIT).

    Parameters
    ----------
    gait : Gait
        The gait whose orbit the coordinates are transverse to.
    """

    def __init__(self, gait: Gait):
        self.gait = gait
        self.orbit = gait.orbit()
        self.model = gait.model
        self.n = self.model.n
        self.n_u = self.model.n_u
        self.size = 2 * self.n_u + 1

    # -- NumPy --------------------------------------------------------------------------
    def to_transverse(self, q, dq) -> np.ndarray:
        r"""x_perp (2n-1,) (or (N, 2n-1)) of states (q, dq) ((n,) or (N, n)).

        The transverse coordinates (48), with the outputs (63) and the speed error of SPEC section 3.3:

        .. math::

            x_\perp = [I, \eta^T, \dot\eta^T]^T, \quad \eta = q_a - \phi_a(\theta), \quad
            I = \dot\theta^2 - \dot\theta_\star(\theta)^2.

        Parameters
        ----------
        q, dq : (n,) or (N, n) array_like
            States (rad, rad/s).

        Returns
        -------
        (2n-1,) or (N, 2n-1) array
        """
        n = self.n
        q = as_array(q, "q", (n,), allow_batch=True)
        dq = as_array(dq, "dq", (n,), allow_batch=True)
        c = np.asarray(self.model.phase_row, dtype=float)
        act = self.model.actuated
        theta = q @ c
        dtheta = dq @ c
        g = self.gait
        eta = q[..., act] - g.phi(theta)
        dphi = g.dphi(theta)
        deta = dq[..., act] - dphi * np.asarray(dtheta)[..., None]
        I = dtheta**2 - 2 * self.orbit.zeta_at(theta)
        return np.concatenate([np.asarray(I)[..., None], eta, deta], axis=-1)

    def from_transverse(self, theta: float, x_perp) -> tuple[np.ndarray, np.ndarray]:
        """The state (q, dq) at phase ``theta`` with transverse coordinates ``x_perp`` (2n-1,).

        theta' is taken negative (walking forward): theta' = -sqrt(theta'*^2 + I).

        Parameters
        ----------
        theta : float
            Phase (rad).
        x_perp : (2n-1,) array_like
            Transverse coordinates.

        Returns
        -------
        q, dq : (n,) array

        Raises
        ------
        ValueError
            If I < -theta'*^2 (no real theta').
        """
        nu = self.n_u
        x = as_array(x_perp, "x_perp", (self.size,))
        g = self.gait
        I, eta, deta = x[0], x[1 : 1 + nu], x[1 + nu :]
        qa = g.phi(theta) + eta
        arg = 2 * float(self.orbit.zeta_at(theta)) + I
        if arg <= 0:
            raise ValueError(
                f"I = {I:.4g} is below -theta'*^2 = {-2 * float(self.orbit.zeta_at(theta)):.4g}: no such state"
            )
        dtheta = -np.sqrt(arg)
        dqa = g.dphi(theta) * dtheta + deta
        q, _, _ = surface_state(self.model, theta, qa)
        # velocities: the unactuated one from theta' = c dq
        dq, _, _ = surface_state(self.model, dtheta, dqa)
        return q, dq

    # -- CasADi -----------------------------------------------------------------------------
    def constraint_exprs(self, theta):
        """phi, phi', phi'' at the symbolic phase ``theta`` (n_u, each).

        Parameters
        ----------
        theta : CasADi scalar
            Phase (rad).

        Returns
        -------
        phi, dphi, ddphi : CasADi (n_u,)
        """
        g = self.gait
        span = g.theta_minus - g.theta_plus
        s = (theta - g.theta_plus) / span
        alpha = ca.DM(g.alpha)
        b, bs, bss = constraint_profile(alpha, s)
        return b, bs / span, bss / span**2

    def state_exprs(self, theta, zeta_star, x_perp):
        """(q, dq) as CasADi expressions of theta, the value zeta*(theta) and x_perp.

        Parameters
        ----------
        theta : CasADi scalar
            Phase (rad).
        zeta_star : CasADi scalar
            zeta*(theta) = theta'*^2 / 2.
        x_perp : CasADi (2n-1,)
            Transverse coordinates.

        Returns
        -------
        q, dq : CasADi (n,)
        """
        nu = self.n_u
        phi, dphi, _ = self.constraint_exprs(theta)
        I, eta, deta = x_perp[0], x_perp[1 : 1 + nu], x_perp[1 + nu : 1 + 2 * nu]
        qa = phi + eta
        q, _, _ = surface_state(self.model, theta, qa)
        dtheta = -ca.sqrt(2 * zeta_star + I)
        dqa = dphi * dtheta + deta
        dq, _, _ = surface_state(self.model, dtheta, dqa)
        return q, dq

    def transverse_exprs(self, q, dq, zeta_star_of_theta):
        """x_perp of symbolic (q, dq); ``zeta_star_of_theta`` maps a theta expression to zeta*(theta).

        Parameters
        ----------
        q, dq : CasADi (n,)
            State.
        zeta_star_of_theta : callable
            theta expression -> zeta*(theta) expression (an interpolant, or a local model).

        Returns
        -------
        CasADi (2n-1,)
        """
        theta = phase_of(self.model, q)
        dtheta = phase_of(self.model, dq)
        phi, dphi, _ = self.constraint_exprs(theta)
        act = [int(i) for i in self.model.actuated]
        eta = ca.vertcat(*[q[i] for i in act]) - phi
        deta = ca.vertcat(*[dq[i] for i in act]) - dphi * dtheta
        I = dtheta**2 - 2 * zeta_star_of_theta(theta)
        return ca.vertcat(I, eta, deta)
