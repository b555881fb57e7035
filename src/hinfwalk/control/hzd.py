"""HZD baseline: input-output linearization of eta = q_a - phi_a(theta) plus PD (Westervelt et al. 2003).

With h(q) = q_a - phi_a(c q), c = ``model.phase_row``, J = dh/dq = S_a - phi_a'(theta) c:

    eta'' = J D^-1 (B Gamma - H) - phi_a''(theta) theta'^2.

The decoupling matrix A = J D^-1 B (n_u x n_u) is invertible near the orbit, and

    Gamma = A^-1 (v + J D^-1 H + phi_a'' theta'^2)

gives eta'' = v exactly (:func:`hinfwalk.gait.outputs.io_linearization`);
here v = -Kp eta - Kd eta'.

Options shared with the other controllers: an impact-aware reference
(``blend``: :mod:`hinfwalk.gait.blend`; the blend state is then the
controller's state, set from the measurement at the first sample after each
impact) and a contact-aware torque (``contact``: :mod:`hinfwalk.control.contact`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..gait.blend import ImpactBlend
from ..gait.gait import Gait
from ..gait.outputs import io_linearization, outputs
from ..model.interface import HybridBipedModel
from .contact import CONTACT_DIAGNOSTICS, ContactLimits
from .reference import FullStateController

__all__ = ["HZDController"]


class HZDController(FullStateController):
    """Input-output linearization of the virtual constraints plus PD on eta.

    Parameters
    ----------
    model : HybridBipedModel
    gait : Gait
    kp, kd : float or array (n_u,)
        PD gains on eta (1/s^2 and 1/s). The defaults place both poles of
        each channel at -20 rad/s (critically damped).
    torque_limit : float or None
        Saturation (N m) of each joint torque; None for none.
    blend : float or None
        Impact-aware reference: the share of the step over which the
        post-impact output is blended into the virtual constraint; None for
        the plain virtual constraint.
    contact : ContactLimits or None
        Contact-aware torque (QP on the stance force); None for none.
    blend_from : {"measurement", "prediction"}
        Where the blend restarts at an impact (:mod:`hinfwalk.control.reference`).
    """

    name = "hzd"
    function_prefix = "hzd"

    #: The CasADi functions built from the state (a cache): not fingerprinted (the simulator's chunk key).
    __fingerprint_derived__ = ("_fns",)

    def __init__(
        self,
        model: HybridBipedModel,
        gait: Gait,
        kp=400.0,
        kd=40.0,
        torque_limit: float | None = None,
        *,
        blend: float | None = None,
        contact: ContactLimits | None = None,
        blend_from: str = "measurement",
    ):
        self.model = model
        self.gait = gait
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (model.n_u,)).copy()
        self.kd = np.broadcast_to(np.asarray(kd, dtype=float), (model.n_u,)).copy()
        if np.any(self.kp <= 0) or np.any(self.kd <= 0):
            raise ValueError(f"kp and kd must be > 0; got kp={kp!r}, kd={kd!r}")
        self.torque_limit = torque_limit
        self.blend = ImpactBlend(gait, blend) if blend is not None else None
        self.contact = contact
        self.blend_from = self._check_blend_from(blend_from)
        self.n_state = self._n_blend + self._n_memory
        self.diagnostic_names = CONTACT_DIAGNOSTICS if contact is not None else ()
        self._fns = {}

    def law(self, q, dq, offset=None):
        r"""Symbolic torque command (before the contact-aware QP or saturation) and outputs for state (q, dq).

        The PD law on the outputs through the exact input-output linearization (the exact form of (64), with
        :math:`J = \partial\eta/\partial q`), which makes :math:`\ddot\eta = v`:

        .. math::

            v = -K_p \eta - K_d \dot\eta, \qquad
            \Gamma = (J D^{-1} B)^{-1} \big(v + J D^{-1} H + \phi_a''(\theta)\,\dot\theta^2\big).

        Parameters
        ----------
        q, dq : CasADi (n,)
            The measured state (rad, rad/s).
        offset : (c, c', c''), optional
            Correction of the virtual constraint by the impact-aware reference
            (:func:`hinfwalk.gait.outputs.outputs`); None: the plain virtual constraint.

        Returns
        -------
        tau : CasADi (n_u,)
            The command (N m); :meth:`~hinfwalk.control.base.Controller.shape` makes it the applied torque.
        outputs : dict
            The outputs and their derivatives (:func:`hinfwalk.gait.outputs.io_linearization`).
        """
        o = outputs(self.gait, q, dq, offset)
        v = -ca.DM(self.kp) * o["eta"] - ca.DM(self.kd) * o["deta"]
        return io_linearization(self.model, self.gait, q, dq, v, offset=offset)
