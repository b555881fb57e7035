"""The impact-aware reference as it enters a full-state controller (HZD, H-inf state feedback).

Both controllers measure (q, dq), keep the blend of :class:`~hinfwalk.gait.blend.ImpactBlend`
as their internal state, restart it at each impact and shift their reference by its offset;
this mixin holds that once, and :class:`FullStateController` the sample update, continuous form and jump
they share (a subclass gives the law's command, :meth:`FullStateController.command`).

Where the blend restarts from (``blend_from``):

* ``"measurement"``: the first measurement after the impact (the state just
  after a rigid, instantaneous impact);
* ``"prediction"``: the measured positions with the velocities the model's
  impact map predicts from the last measurement *before* the impact. A real
  impact is soft: it lasts a few milliseconds (MuJoCo's contact: 2-10 ms at
  time constants of 0.4-2 ms), so the first sample after the touchdown can
  read velocities in the middle of it, and a reference restarted from them
  is wrong for the whole blend (half a step). The rigid impact map is a
  projection along the directions of the contact impulse (q'+ = q'- +
  D_e^-1 E^T lambda with E q'+ = 0), so it gives the post-impact velocity the
  soft impact converges to as long as the contact force is the force that
  acts during the impact; positions do not jump, so they are measured. The
  controller then keeps the last measurement (2n numbers) in its state.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..gait.outputs import outputs, phase_of
from .base import Controller

__all__ = ["FullStateBlend", "FullStateController", "BLEND_FROM"]

#: Where a full-state controller restarts its impact-aware reference (module docstring).
BLEND_FROM = ("measurement", "prediction")


class FullStateBlend:
    """Methods of a full-state controller whose state is its reference blend (``self.blend``, or None).

    Expects ``self.gait``, ``self.model``, ``self.blend`` (an
    :class:`~hinfwalk.gait.blend.ImpactBlend` or None) and ``self.blend_from``
    (:data:`BLEND_FROM`). The state is the blend (``blend.n_state``) followed,
    with ``blend_from = "prediction"``, by the last measurement (q, dq) (2n).
    """

    blend_from: str = "measurement"

    @staticmethod
    def _check_blend_from(blend_from: str) -> str:
        if blend_from not in BLEND_FROM:
            raise ValueError(f"blend_from must be one of {', '.join(BLEND_FROM)}; got {blend_from!r}")
        return blend_from

    @property
    def _n_blend(self) -> int:
        return self.blend.n_state if self.blend is not None else 0

    @property
    def _n_memory(self) -> int:
        """2n with a blend restarted from the prediction (the last measurement is kept), else 0."""
        return 2 * self.model.n if (self.blend is not None and self.blend_from == "prediction") else 0

    def _blend_state(self, q, dq):
        """The blend that restarts the reference at the output of (q, dq) (CasADi or NumPy)."""
        o = outputs(self.gait, q, dq)
        return self.blend.state_from(q, dq, o["phi"], o["dphi"])

    def _offset(self, q, b):
        """The reference's offset c(theta) under blend state ``b`` (None without a blend)."""
        return self.blend.offset(phase_of(self.model, q), b) if self.blend is not None else None

    def _sample_blend(self, y, z, impact):
        """(blend state for this sample, next controller state) of a sampled update (CasADi)."""
        if self.blend is None:
            return z, z
        n, nb = self.model.n, self._n_blend
        q, dq = y[:n], y[n : 2 * n]
        b_old = z[:nb]
        if self._n_memory:
            qm, dqm = z[nb : nb + n], z[nb + n : nb + 2 * n]
            _, dq_pred, _, _ = self.model.casadi.impact(
                qm, dqm
            )  # the rigid impact map from the last pre-impact measurement
            b = ca.if_else(impact > 0.5, self._blend_state(q, dq_pred), b_old)
            return b, ca.vertcat(b, y[: 2 * n])
        b = ca.if_else(impact > 0.5, self._blend_state(q, dq), b_old)
        return b, b

    def _jump_state(self, y):
        """The state just after an impact with the exact post-impact measurement ``y`` (continuous mode)."""
        n = self.model.n
        b = self._blend_state(y[:n], y[n : 2 * n])
        return ca.vertcat(b, y[: 2 * n]) if self._n_memory else b

    @property
    def state_labels(self) -> tuple:
        """Names of the entries of the state: the blend's, then ``q1 (last)`` ... ``dqn (last)`` if kept."""
        if self.blend is None:
            return ()
        labels = tuple(self.blend.state_labels)
        if self._n_memory:
            n = self.model.n
            labels += tuple(f"q{i + 1} (last)" for i in range(n)) + tuple(f"dq{i + 1} (last)" for i in range(n))
        return labels

    def nominal_state(self, theta: float) -> np.ndarray:
        """The controller state on the orbit: no blend correction (and the orbit's state as the last measurement).

        Parameters
        ----------
        theta : float
            Phase (rad).

        Returns
        -------
        (n_state,) array
        """
        if self.blend is None:
            return np.zeros(0)
        parts = [self.blend.nominal_state()]
        if self._n_memory:
            q, dq = self.gait.state_on_section(theta)
            parts += [q, dq]
        return np.concatenate(parts)

    def initial_state(self, t0, y0, estimate=None):
        """The blend state from the first measurement (and that measurement, if the reference remembers it).

        Parameters
        ----------
        t0 : float
            Time of the first sample (s).
        y0 : array (2n,)
            The first measurement (q, dq).
        estimate : array, optional
            Ignored (a full-state controller has no estimate).

        Returns
        -------
        array (n_state,)
        """
        if self.blend is None:
            return np.zeros(0)
        y0 = np.asarray(y0, dtype=float)
        n = self.model.n
        b = self.blend.state_numeric(y0[:n], y0[n : 2 * n])
        return np.concatenate([b, y0[: 2 * n]]) if self._n_memory else b


class FullStateController(FullStateBlend, Controller, abstract=True):
    """A controller of the measured state (q, dq) with the impact-aware reference: the template of HZD and Theorem 3.

    A subclass gives ``law(q, dq, offset=None)`` (its torque command before shaping first) and
    :attr:`function_prefix`; this class makes the sample update, the
    continuous form and the impact jump from it: the blend restarts at an
    impact (:meth:`FullStateBlend._sample_blend`), the command is evaluated
    at the reference's offset, and :meth:`Controller.shape` turns it into the
    applied torque (contact-aware QP or saturation), in that order, always.
    """

    measures_velocities = True
    #: Prefix of the CasADi functions' names (``<prefix>_update`` ...).
    function_prefix: str = "full_state"

    def command(self, q, dq, offset):
        """The law's torque command (N m, before shaping) at the state (q, dq) with the reference offset.

        The first output of the subclass's ``law(q, dq, offset=...)`` (HZD: the PD law through the
        input-output linearization; Theorem 3: Gamma*^s).

        Parameters
        ----------
        q, dq : CasADi (n,)
            The measured state (rad, rad/s).
        offset : (c, c', c'') or None
            The impact-aware correction of the reference; None: the plain virtual constraint.

        Returns
        -------
        CasADi (n_u,)
        """
        return self.law(q, dq, offset=offset)[0]

    def torque(self, q, dq, offset):
        """:meth:`command` shaped by :meth:`Controller.shape`.

        Parameters
        ----------
        q, dq : CasADi (n,)
            The measured state (rad, rad/s).
        offset : (c, c', c'') or None
            The impact-aware correction of the reference.

        Returns
        -------
        tau : CasADi (n_u,)
            The applied torque (N m).
        diagnostics : CasADi
            The contact-aware torque's diagnostics (empty without ``contact``).
        """
        return self.shape(q, dq, self.command(q, dq, offset))

    def casadi_update(self) -> ca.Function:
        """The sample update ``(t, h, y, impact, z) -> (torque, z_next[, diagnostics])``, ``y = (q, dq)``.

        At a sample with ``impact = 1`` the blend restarts (from the measurement or the impact map's prediction,
        ``blend_from``) before the law is evaluated; then the command is shaped.

        Returns
        -------
        casadi.Function
        """
        if "update" not in self._fns:
            n = self.model.n
            t, h, impact = ca.SX.sym("t"), ca.SX.sym("h"), ca.SX.sym("impact")
            y = ca.SX.sym("y", 2 * n)
            z = ca.SX.sym("z", self.n_state)
            q, dq = y[:n], y[n:]
            b, z_next = self._sample_blend(y, z, impact)
            tau, diag = self.torque(q, dq, self._offset(q, b))
            outs = [tau, z_next] + ([diag] if self.diagnostic_names else [])
            names = ["torque", "z_next"] + (["diagnostics"] if self.diagnostic_names else [])
            self._fns["update"] = ca.Function(
                f"{self.function_prefix}_update", [t, h, y, impact, z], outs, ["t", "h", "y", "impact", "z"], names
            )
        return self._fns["update"]

    def casadi_continuous(self) -> ca.Function:
        """Continuous-time form ``(t, y, z) -> (torque, dz/dt = 0)`` (the blend state is constant between impacts).

        Returns
        -------
        casadi.Function
        """
        if "continuous" not in self._fns:
            n = self.model.n
            t = ca.SX.sym("t")
            y = ca.SX.sym("y", 2 * n)
            z = ca.SX.sym("z", self.n_state)
            q, dq = y[:n], y[n:]
            tau, _ = self.torque(q, dq, self._offset(q, z[: self._n_blend]))
            self._fns["continuous"] = ca.Function(
                f"{self.function_prefix}_continuous",
                [t, y, z],
                [tau, ca.SX.zeros(self.n_state)],
                ["t", "y", "z"],
                ["torque", "dz"],
            )
        return self._fns["continuous"]

    def casadi_jump(self) -> ca.Function | None:
        """With a blend: ``(z, y+) -> z+``, the blend restarted from the post-impact state.

        Returns
        -------
        casadi.Function or None
            None without a blend.
        """
        if self.blend is None:
            return None
        if "jump" not in self._fns:
            n = self.model.n
            z = ca.SX.sym("z", self.n_state)
            y = ca.SX.sym("y", 2 * n)
            self._fns["jump"] = ca.Function(f"{self.function_prefix}_jump", [z, y], [self._jump_state(y)])
        return self._fns["jump"]
