"""The biped pipeline as a client of the generic layer: a planar biped and its gait as a hybrid system.

The flow is the biped's swing dynamics under the control transformation (64),
implemented as the exact input-output linearization of the outputs
:math:`\\eta = q_a - \\phi_a(\\theta)` (:func:`hinfwalk.gait.outputs.io_linearization`):
the input is :math:`v = \\ddot\\eta`, the disturbance :math:`w_c` the generalized
forces of (1), exactly as in :func:`hinfwalk.transverse.linearize`. The guard is
the swing foot's height (crossed downward, enabled with the swing foot ahead of
the stance foot), the reset the impact map with the relabeling, the output the
joint positions. With ``v = 0`` the orbit is the gait's (its hybrid zero
dynamics); :func:`biped_phase` gives the sections :math:`\\theta(q) = c^T q`
of the biped's own transverse coordinates, and :func:`biped_coordinate_map` the
linear map :math:`L(\\tau)` from the generic transverse coordinates on those
sections to the biped's :math:`(I, \\eta, \\eta')`, so that (tested)

.. math::

    A_b = \\dot L L^{-1} + L A L^{-1}, \\quad B_b = L B, \\quad F_b = L(0) F L(T)^{-1}, \\quad
    P = L^T P_b L .
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..gait.gait import Gait
from ..gait.outputs import io_linearization
from ..transverse.coordinates import TransverseCoordinates
from .orbit import PeriodicOrbit, find_orbit
from .system import HybridSystem, hybrid_system
from .transverse import TransverseLinearization

__all__ = ["biped_system", "biped_orbit", "biped_phase", "biped_coordinate_map"]


def biped_system(gait: Gait) -> HybridSystem:
    """The biped of ``gait`` under its virtual-constraint control transformation, as a :class:`HybridSystem`.

    Parameters
    ----------
    gait : hinfwalk.gait.Gait

    Returns
    -------
    HybridSystem
        State :math:`(q, \\dot q)` (2n), input ``v`` (n_u), disturbance ``w`` (n), output ``q``.
    """
    model = gait.model
    n, nu = model.n, model.n_u
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    v, w = ca.SX.sym("v", nu), ca.SX.sym("w", n)
    tau, _ = io_linearization(model, gait, q, dq, v)
    ddq = model.casadi.forward_dynamics(q, dq, tau, w)
    foot = model.casadi.swing_foot(q)
    qp, dqp, _, _ = model.casadi.impact(q, dq)
    x = ca.vertcat(q, dq)
    return hybrid_system(
        x,
        ca.vertcat(dq, ddq),
        foot[1],
        ca.vertcat(qp, dqp),
        u=v,
        w=w,
        enabled=foot[0],
        output=q,
        guard_direction=-1,
        name=f"biped:{getattr(model, 'name', 'model')}",
        state_names=tuple(f"q{i + 1}" for i in range(n)) + tuple(f"dq{i + 1}" for i in range(n)),
    )


def biped_orbit(
    gait: Gait, system: HybridSystem | None = None, *, n_grid: int = 1000, tol: float = 1e-10
) -> PeriodicOrbit:
    """The gait's orbit found by shooting from the gait's post-impact state.

    Parameters
    ----------
    gait : hinfwalk.gait.Gait
    system : HybridSystem, optional
        :func:`biped_system` of the gait (built if omitted).
    n_grid : int
        Grid points (the biped pipeline's linearizations use 1000).
    tol : float
        Shooting tolerance.

    Returns
    -------
    PeriodicOrbit
    """
    system = biped_system(gait) if system is None else system
    q0, dq0 = gait.initial_state()
    return find_orbit(system, np.concatenate([q0, dq0]), n_grid=n_grid, tol=tol, t_max=4.0 * gait.orbit().period)


def biped_phase(gait: Gait) -> np.ndarray:
    """Weights ``c`` (2n,) of the biped's phase :math:`\\theta = c^T x` (its ``phase_row`` on the positions).

    Parameters
    ----------
    gait : Gait
        The gait (its model's ``phase_row``).

    Returns
    -------
    (2n,) array
    """
    c = np.asarray(gait.model.phase_row, dtype=float)
    return np.concatenate([c, np.zeros_like(c)])


def biped_coordinate_map(gait: Gait, lin: TransverseLinearization) -> np.ndarray:
    """:math:`L(\\tau) = \\partial x_{\\perp,b}/\\partial x \\; \\Pi(\\tau)^T` on the grid (K, 2n-1, 2n-1).

    ``x_perp_b = (I, eta, eta')`` are the biped's transverse coordinates
    (:class:`hinfwalk.transverse.TransverseCoordinates`); ``lin`` must be on the
    biped's phase sections (``section="phase"``, ``phase=biped_phase(gait)``) or orthogonal ones.

    Parameters
    ----------
    gait : Gait
        The biped's gait.
    lin : TransverseLinearization
        The generic transverse linearization of its orbit (K grid points, state of size 2n).

    Returns
    -------
    (K, 2n - 1, 2n - 1) array
    """
    model = gait.model
    n = model.n
    tc = TransverseCoordinates(gait)
    orb = gait.orbit()
    qs, dqs = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    th0, z0, z1 = ca.SX.sym("th0"), ca.SX.sym("z0"), ca.SX.sym("z1")
    xp = tc.transverse_exprs(qs, dqs, lambda th: z0 + z1 * (th - th0))
    jac = ca.Function("Lc", [qs, dqs, th0, z0, z1], [ca.jacobian(xp, ca.vertcat(qs, dqs))])
    c = np.asarray(model.phase_row, dtype=float)
    out = np.empty((lin.t.size, lin.n, lin.n))
    for k, xk in enumerate(lin.x_star):
        theta = float(c @ xk[:n])
        Lc = np.array(jac(xk[:n], xk[n:], theta, float(orb.zeta_at(theta)), float(orb.ddtheta_at(theta))))
        out[k] = Lc @ lin.frame[k].T
    return out
