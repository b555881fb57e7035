"""HZD baseline: input-output linearization of eta = q_a - phi_a(theta) plus PD (Westervelt et al. 2003).

With h(q) = q_a - phi_a(c q), c = [1, 1/2, 0, 0, 0], J = dh/dq = [0 I4] - phi_a'(theta) c:

    eta'' = J D^-1 (B Gamma - H) - phi_a''(theta) theta'^2.

The decoupling matrix A = J D^-1 B (4x4) is invertible near the orbit, and

    Gamma = A^-1 (v + J D^-1 H + phi_a'' theta'^2)

gives eta'' = v exactly (:func:`hinfwalk.gait.outputs.io_linearization`);
here v = -Kp eta - Kd eta'.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..gait.gait import Gait
from ..gait.outputs import io_linearization, outputs
from ..model.biped import PlanarBiped
from .base import Controller

__all__ = ["HZDController"]


class HZDController(Controller):
    """Input-output linearization of the virtual constraints plus PD on eta.

    Parameters
    ----------
    model : PlanarBiped
    gait : Gait
    kp, kd : float or array (4,)
        PD gains on eta (1/s^2 and 1/s). The defaults place both poles of
        each channel at -20 rad/s (critically damped).
    torque_limit : float or None
        Saturation (N m) of each joint torque; None for none.
    """

    name = "hzd"
    measures_velocities = True

    def __init__(self, model: PlanarBiped, gait: Gait, kp=400.0, kd=40.0, torque_limit: float | None = None):
        self.model = model
        self.gait = gait
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (4,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, dtype=float), (4,)).copy()
        if np.any(self.kp <= 0) or np.any(self.kd <= 0):
            raise ValueError(f"kp and kd must be > 0; got kp={kp!r}, kd={kd!r}")
        self.torque_limit = torque_limit
        self._fn = None

    def law(self, q, dq):
        """Symbolic torque and outputs for state (q, dq)."""
        o = outputs(self.gait, q, dq)
        v = -ca.DM(self.kp) * o["eta"] - ca.DM(self.kd) * o["deta"]
        tau, o = io_linearization(self.model, self.gait, q, dq, v)
        if self.torque_limit is not None:
            tau = ca.fmin(ca.fmax(tau, -self.torque_limit), self.torque_limit)
        return tau, o

    def casadi_update(self) -> ca.Function:
        if self._fn is None:
            t, h, impact = ca.SX.sym("t"), ca.SX.sym("h"), ca.SX.sym("impact")
            y = ca.SX.sym("y", 10)
            z = ca.SX.sym("z", 0)
            tau, _ = self.law(y[:5], y[5:])
            self._fn = ca.Function("hzd_update", [t, h, y, impact, z], [tau, z], ["t", "h", "y", "impact", "z"], ["torque", "z_next"])
        return self._fn

    def casadi_continuous(self) -> ca.Function:
        """Continuous-time form ``(t, y, z) -> (torque, dz/dt)``."""
        t = ca.SX.sym("t")
        y = ca.SX.sym("y", 10)
        z = ca.SX.sym("z", 0)
        tau, _ = self.law(y[:5], y[5:])
        return ca.Function("hzd_continuous", [t, y, z], [tau, z], ["t", "y", "z"], ["torque", "dz"])
