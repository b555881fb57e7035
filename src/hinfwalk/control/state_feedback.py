"""H-infinity state feedback for orbital stabilization (Theorem 3).

Gamma is the control transformation (64), implemented as the exact
input-output linearization of eta (so eta'' = v to round-off), with

    v = -B2(s(theta))^T P(s(theta)) x_perp                                   (57)

where P is the periodic solution of the Riccati equation (16) with the
impact condition (23) on the transverse linearization, and s(theta) is the
nominal time at which theta*(t) = theta (the phase index of Theorem 3).

Indexing by phase rather than by time since the impact keeps the gain
synchronized with the robot's actual progress along the step: a disturbance
that speeds the robot up moves s(theta) forward with it, and after an impact
the gain is at once the post-impact gain because theta is back near theta+.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..gait.gait import Gait
from ..gait.outputs import io_linearization, outputs
from ..model.biped import PlanarBiped
from ..riccati import PeriodicRiccatiSolution, find_gamma_min, solve_periodic_riccati
from ..transverse import TransverseLinearization, linearize
from .base import Controller

__all__ = ["HinfStateFeedback", "StateFeedbackDesign", "design_state_feedback", "phase_table"]


def grid_table(grid: np.ndarray, values: np.ndarray, name: str) -> ca.Function:
    """CasADi function x -> values(x) (a matrix) by linear interpolation on an increasing grid.

    ``values`` is (N,), (N, r) or (N, r, c) at the N grid points; x is clamped
    to the grid's range. A uniform grid is looked up in O(1).
    """
    grid = np.asarray(grid, dtype=float)
    vals = np.asarray(values, dtype=float)
    r, c = (vals.shape[1:] + (1, 1))[:2]
    # per grid point, the matrix in column-major order (CasADi's), grid points outermost
    flat = vals.reshape(len(grid), r, c).transpose(0, 2, 1).ravel()
    uniform = bool(np.allclose(np.diff(grid), grid[1] - grid[0], rtol=1e-9, atol=0))
    interp = ca.interpolant(name, "linear", [grid], flat, {"lookup_mode": ["linear"]} if uniform else {})
    x = ca.SX.sym("x")
    xc = ca.fmin(ca.fmax(x, float(grid[0])), float(grid[-1]))
    return ca.Function(name, [x], [ca.reshape(interp(xc), r, c)])


def phase_table(orbit, t: np.ndarray, values: np.ndarray, name: str) -> ca.Function:
    """CasADi function theta -> values(s(theta)) by linear interpolation in theta.

    ``values`` (N, ...) are given at the nominal times ``t``; theta is clamped
    to the step [theta-, theta+].
    """
    theta = orbit.theta_at(t)
    order = np.argsort(theta)
    return grid_table(theta[order], np.asarray(values, dtype=float)[order], name)


@dataclass(frozen=True)
class StateFeedbackDesign:
    """What the state-feedback synthesis produced.

    Attributes
    ----------
    linearization : TransverseLinearization
    riccati : PeriodicRiccatiSolution
        P(t) on the linearization's grid (or denser).
    gamma, eps : float
    gain_t : ndarray (N,)
        Grid times of the gain table.
    gain : ndarray (N, 4, 9)
        K(t) = B2(t)^T P(t): v = -K(s(theta)) x_perp.
    """

    linearization: TransverseLinearization
    riccati: PeriodicRiccatiSolution
    gamma: float
    eps: float
    gain_t: np.ndarray
    gain: np.ndarray
    meta: dict = field(default_factory=dict)


def design_state_feedback(
    model: PlanarBiped,
    gait: Gait,
    *,
    rho=(1.0, 200.0, 10.0),
    eps: float = 1e-3,
    gamma: float = 1e4,
    n: int = 1000,
    form: str = "exact",
    linearization: TransverseLinearization | None = None,
    **riccati_options,
) -> StateFeedbackDesign:
    """Solve (16) with (23) on the transverse linearization and tabulate K = B2^T P.

    Parameters
    ----------
    rho : (rho0, rho1, rho2)
        Output weights of (73).
    eps : float
        The epsilon of (16).
    gamma : float
        Attenuation level (must exceed gamma_min).
    n : int
        Grid points of the linearization.
    form : {"exact", "printed"}
        Transverse linearization variant (see :func:`hinfwalk.transverse.linearize`).
    riccati_options
        Passed to :func:`hinfwalk.riccati.solve_periodic_riccati`.
    """
    lin = linearization if linearization is not None else linearize(model, gait, rho, n, form=form)
    sol = solve_periodic_riccati(lin.sampled("A"), lin.sampled("B1"), lin.sampled("B2"), lin.C1, lin.period, lin.F, gamma, eps, **riccati_options)
    P = np.array([sol.P_at(tk) for tk in lin.t])
    gain = np.einsum("kji,kjl->kil", lin.B2, P)  # B2^T P, (N, 4, 9)
    return StateFeedbackDesign(linearization=lin, riccati=sol, gamma=float(gamma), eps=float(eps), gain_t=lin.t.copy(), gain=gain)


def gamma_min_state_feedback(model: PlanarBiped, gait: Gait, *, rho=(1.0, 200.0, 10.0), eps: float = 1e-3, n: int = 1000, form: str = "exact", rtol: float = 1e-3, **kw):
    """gamma_min of the state-feedback design by bisection (:func:`hinfwalk.riccati.find_gamma_min`)."""
    lin = linearize(model, gait, rho, n, form=form)
    return find_gamma_min(lin.sampled("A"), lin.sampled("B1"), lin.sampled("B2"), lin.C1, lin.period, lin.F, eps, rtol=rtol, **kw), lin


class HinfStateFeedback(Controller):
    """Theorem 3: Gamma from (64) (exact input-output linearization) with v = -B2^T P(s(theta)) x_perp.

    Parameters
    ----------
    model : PlanarBiped
    gait : Gait
    design : StateFeedbackDesign
        From :func:`design_state_feedback`.
    torque_limit : float or None
        Optional saturation (N m).
    """

    name = "hinf_state_feedback"
    measures_velocities = True

    def __init__(self, model: PlanarBiped, gait: Gait, design: StateFeedbackDesign, torque_limit: float | None = None):
        self.model = model
        self.gait = gait
        self.design = design
        self.torque_limit = torque_limit
        orbit = gait.orbit()
        self._gain_of_theta = phase_table(orbit, design.gain_t, design.gain, "hinf_gain")
        self._zeta_star = orbit.casadi_zeta()
        self._fn = None
        self._cont = None

    def law(self, q, dq, gain=None):
        """Symbolic torque for the state (q, dq); returns (torque, x_perp, v).

        ``gain`` (4x9 expression) replaces the phase-indexed table lookup when
        the caller has already looked it up (the output feedback does, together
        with its own gains, in one table).
        """
        theta = q[0] + q[1] / 2
        dtheta = dq[0] + dq[1] / 2
        o = outputs(self.gait, q, dq)
        I = dtheta**2 - 2 * self._zeta_star(theta)
        x_perp = ca.vertcat(I, o["eta"], o["deta"])
        K = self._gain_of_theta(theta) if gain is None else gain
        v = -K @ x_perp
        tau, _ = io_linearization(self.model, self.gait, q, dq, v)
        if self.torque_limit is not None:
            tau = ca.fmin(ca.fmax(tau, -self.torque_limit), self.torque_limit)
        return tau, x_perp, v

    def casadi_update(self) -> ca.Function:
        if self._fn is None:
            t, h, impact = ca.SX.sym("t"), ca.SX.sym("h"), ca.SX.sym("impact")
            y = ca.SX.sym("y", 10)
            z = ca.SX.sym("z", 0)
            tau, _, _ = self.law(y[:5], y[5:])
            self._fn = ca.Function("hinf_sf_update", [t, h, y, impact, z], [tau, z], ["t", "h", "y", "impact", "z"], ["torque", "z_next"])
        return self._fn

    def casadi_continuous(self) -> ca.Function:
        if self._cont is None:
            t = ca.SX.sym("t")
            y = ca.SX.sym("y", 10)
            z = ca.SX.sym("z", 0)
            tau, _, _ = self.law(y[:5], y[5:])
            self._cont = ca.Function("hinf_sf_continuous", [t, y, z], [tau, z], ["t", "y", "z"], ["torque", "dz"])
        return self._cont

    def transverse_state(self) -> ca.Function:
        """CasADi function (q, dq) -> (x_perp (9), v (4)), for logging and L2-gain checks."""
        q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
        _, x_perp, v = self.law(q, dq)
        return ca.Function("transverse_state", [q, dq], [x_perp, v])
