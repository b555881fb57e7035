"""Outputs of the virtual constraints and their exact input-output linearization.

With h(q) = q_a - phi_a(c q), c = ``model.phase_row`` (RABBIT: [1, 1/2, 0, 0, 0]),
J = dh/dq = S_a - phi_a'(theta) c (S_a selects the actuated coordinates):

    eta'' = J D^-1 (B Gamma + w - H) - phi_a''(theta) theta'^2.

The decoupling matrix A = J D^-1 B (n_u x n_u) is invertible near the orbit, and

    Gamma = A^-1 (v + J D^-1 H + phi_a'' theta'^2)

gives eta'' = v + J D^-1 w exactly: the exact form of the control
transformation (64). Used by the HZD baseline and the H-infinity controllers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._casadi import spd_solve
from ..model.interface import HybridBipedModel
from .bezier import constraint_profile
from .gait import Gait

__all__ = ["outputs", "io_linearization", "phase_of"]


def phase_of(model: HybridBipedModel, v):
    r"""theta = c v (or theta' = c dv) as a CasADi expression, with c = ``model.phase_row``.

    For RABBIT this is the phase (59), the angle of the stance foot -> hip line:

    .. math::

        \theta = c\, q = q_1 + 0.5\, q_2. \qquad (59)

    Parameters
    ----------
    model : HybridBipedModel
        The robot (its ``phase_row``).
    v : CasADi (n,)
        Configuration q (or velocity dq).

    Returns
    -------
    CasADi scalar
    """
    c = np.asarray(model.phase_row, dtype=float)
    return sum(float(c[i]) * v[i] for i in range(model.n) if c[i] != 0.0)


def outputs(gait: Gait, q, dq, offset=None):
    """eta, eta', theta, theta' and the constraint derivatives as CasADi expressions.

    Parameters
    ----------
    gait : Gait
    q, dq : CasADi (n,)
    offset : (c, c', c'') of CasADi (n_u,), optional
        A correction added to the virtual constraint, phi_a + c (the
        impact-aware reference of :mod:`hinfwalk.gait.blend`); ``eta`` is
        then measured from the corrected reference.

    Returns
    -------
    dict with ``eta`` (n_u), ``deta`` (n_u), ``theta``, ``dtheta``, ``phi``, ``dphi``, ``ddphi`` (n_u) and
    ``J`` (n_u x n).
    """
    m = gait.model
    theta = phase_of(m, q)
    dtheta = phase_of(m, dq)
    span = gait.theta_minus - gait.theta_plus
    s = (theta - gait.theta_plus) / span
    alpha = ca.DM(gait.alpha)
    b, bs, bss = constraint_profile(alpha, s)
    phi = b
    dphi = bs / span
    ddphi = bss / span**2
    if offset is not None:
        phi, dphi, ddphi = phi + offset[0], dphi + offset[1], ddphi + offset[2]
    act = [int(i) for i in m.actuated]
    qa = ca.vertcat(*[q[i] for i in act])
    eta = qa - phi
    S = np.zeros((m.n_u, m.n))
    S[np.arange(m.n_u), act] = 1.0
    J = ca.DM(S) - dphi @ ca.DM(np.asarray(m.phase_row, dtype=float)).T
    deta = J @ dq
    return {
        "eta": eta,
        "deta": deta,
        "theta": theta,
        "dtheta": dtheta,
        "phi": phi,
        "dphi": dphi,
        "ddphi": ddphi,
        "J": J,
    }


def io_linearization(model: HybridBipedModel, gait: Gait, q, dq, v, w_assumed=None, offset=None):
    """Torque that makes eta'' = v exactly (the exact form of (64)), as a CasADi expression.

    Parameters
    ----------
    model : HybridBipedModel
    gait : Gait
    q, dq : CasADi (n,)
        State used by the controller (measured or estimated).
    v : CasADi (n_u,)
        Desired eta''.
    w_assumed : CasADi (n,), optional
        A known generalized disturbance to compensate (default none).
    offset : (c, c', c''), optional
        Correction of the virtual constraint (see :func:`outputs`).
    """
    o = outputs(gait, q, dq, offset)
    D = model.casadi.D(q)
    H = model.casadi.H(q, dq)
    if w_assumed is not None:
        H = H - w_assumed
    B = ca.DM(np.asarray(model.B, dtype=float))
    J = o["J"]
    n_u = model.n_u
    # J D^-1 [B, H] with one factorization
    X = spd_solve(D, ca.horzcat(B, H))
    A = J @ X[:, :n_u]
    rhs = v + J @ X[:, n_u] + o["ddphi"] * o["dtheta"] ** 2
    return ca.solve(A, rhs), o
