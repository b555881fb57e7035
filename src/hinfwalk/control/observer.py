"""Observer-based controllers, composed: a gain schedule, an observer with its impact reset, and a law.

An :class:`ObserverBasedController` measures joint positions only (y = q + w_y)
and keeps the estimate x^ = (q^, dq^) (2n) of the plant's state, the time since
the last detected impact and, with an impact-aware reference, the blend state.
At each sample it

With a disturbance model (:mod:`hinfwalk.control.disturbance_observer`) it
also keeps the estimate d^ (k) of a persistent disturbance on named physical
channels, which enters the observer's model, the law's input-output
linearization and the contact-aware torque's force prediction.

1. looks up its gains in a :class:`GainSchedule` (tables over the estimated
   phase theta^ or over the time since the impact, or constants);
2. computes the nominal state x*(s) at the same reference index (the orbit's
   state, or the blended reference's);
3. asks its **law** for the torque command and the observer's worst-case
   term, from x^, x* and the gains (the H-infinity law of Theorem 4, or the
   PD law of (89)-(92); :mod:`hinfwalk.control.output_feedback`);
4. shapes the torque (contact-aware QP, or saturation);
5. integrates the observer over the sample (RK4, y, torque and gains held):

       dx^/dt = F(x^, Gamma, G(q^) d^) + L_x (y - q^) + worst,
       dd^/dt = -d^ / tau_d + L_d (y - q^),

and, at the first sample after an impact, resets x^ through the model's impact
map (x^+ = mu(x^-), (84)), maps d^ through the disturbance model's impact map
and restarts the blend from x^+.

So PD + Luenberger is the same observer as the H-infinity output feedback with
a constant schedule and another law.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Callable

import casadi as ca
import numpy as np

from ..gait.blend import ImpactBlend
from ..gait.gait import Gait
from ..gait.outputs import phase_of
from ..model.interface import HybridBipedModel
from ..transverse.coordinates import TransverseCoordinates
from .base import Controller
from .contact import CONTACT_DIAGNOSTICS, ContactLimits
from .disturbance_observer import DisturbanceModel
from .tables import grid_table, phase_table

__all__ = ["GainSchedule", "ConstantSchedule", "TableSchedule", "ObserverBasedController", "REFERENCES"]

#: How an observer-based controller takes its nominal state (:class:`ObserverBasedController`).
REFERENCES = ("phase", "time", "surface", "surface_floor")

#: Spread (rad) of the initial position estimate against which ``initial_positions = "measured"`` weighs the first
#: measurement (see :class:`ObserverBasedController`).
INITIAL_POSITION_STD = 0.05


class GainSchedule(ABC):
    """Named gain matrices as CasADi expressions of the estimate x^ and the time since the impact."""

    #: ``"phase"``, ``"time"`` or ``"constant"``
    kind: str = "constant"

    @abstractmethod
    def lookup(self, model: HybridBipedModel, xh, tau_since) -> dict:
        """The gains at the estimate ``xh`` and the time ``tau_since`` since the impact.

        Parameters
        ----------
        model : HybridBipedModel
            The controller's model (its phase).
        xh : CasADi (2n,)
            The estimate (q^, dq^).
        tau_since : CasADi scalar
            Time (s) since the last detected impact.

        Returns
        -------
        dict of str to CasADi matrix
        """


class ConstantSchedule(GainSchedule):
    """Constant gains (a dict name -> 2-D array).

    Parameters
    ----------
    gains : dict of str to array_like
        Name -> matrix; a 1-D array becomes a column.
    """

    kind = "constant"

    def __init__(self, gains: dict):
        self.gains = {
            k: np.atleast_2d(np.asarray(v, dtype=float))
            if np.ndim(v) != 1
            else np.asarray(v, dtype=float).reshape(-1, 1)
            for k, v in gains.items()
        }

    def lookup(self, model, xh, tau_since) -> dict:
        """The constant gains, whatever the estimate (see :meth:`GainSchedule.lookup`).

        Parameters
        ----------
        model : HybridBipedModel
            Unused.
        xh : CasADi (2n,)
            Unused.
        tau_since : CasADi scalar
            Unused.

        Returns
        -------
        dict of str to casadi.DM
        """
        return {k: ca.DM(v) for k, v in self.gains.items()}


class TableSchedule(GainSchedule):
    """Gains tabulated at the nominal times ``t`` (one interpolation table for all of them).

    ``kind = "phase"``: looked up at the estimated phase theta^ (the table is
    over theta*(t)); ``kind = "time"``: at the time since the detected impact.

    Parameters
    ----------
    gait : Gait
        The orbit (its period and phase theta*(t)).
    t : (N,) array
        Nominal times (s) of the table's rows, in [0, T].
    tables : dict of str to (N, r, c) array
        Name -> the gain matrix at each time.
    kind : {"phase", "time"}
        How the table is indexed.
    name : str
        Name of the CasADi interpolant.

    Raises
    ------
    ValueError
        If ``kind`` is neither ``"phase"`` nor ``"time"``.
    """

    #: The interpolant, built from ``_source``: not fingerprinted (the simulator's chunk key).
    __fingerprint_derived__ = ("table",)

    def __init__(self, gait: Gait, t: np.ndarray, tables: dict, kind: str = "phase", name: str = "gains"):
        if kind not in ("phase", "time"):
            raise ValueError(f"reference must be 'phase' or 'time'; got {kind!r}")
        self.kind = kind
        self._source = (gait, t, tables, name)  # what the table is built from (references, no copies)
        self.period = float(gait.orbit().period)
        self.layout = []
        cols = []
        off = 0
        for key, vals in tables.items():
            vals = np.asarray(vals, dtype=float)
            r, c = vals.shape[1:]
            self.layout.append((key, off, r, c))
            cols.append(vals.transpose(0, 2, 1).reshape(len(t), r * c))  # column-major per matrix
            off += r * c
        flat = np.hstack(cols)[:, :, None]
        self.table = phase_table(gait.orbit(), t, flat, name) if kind == "phase" else grid_table(t, flat, name)

    def lookup(self, model, xh, tau_since) -> dict:
        """The gains interpolated at the estimated phase (``kind = "phase"``) or at ``tau_since`` in [0, T].

        Parameters
        ----------
        model : HybridBipedModel
            The controller's model (its phase of q^).
        xh : CasADi (2n,)
            The estimate (q^, dq^).
        tau_since : CasADi scalar
            Time (s) since the last detected impact.

        Returns
        -------
        dict of str to CasADi matrix
        """
        if self.kind == "phase":
            vec = self.table(phase_of(model, xh[: model.n]))  # phase_table clamps theta to the step
        else:
            vec = self.table(ca.fmin(ca.fmax(tau_since, 0), self.period))
        return {key: ca.reshape(vec[off : off + r * c], r, c) for key, off, r, c in self.layout}


#: law(xh, gains, offset, x_star, w_hat) -> (torque command (n_u), worst-case term (n)): an object that holds
#: what it needs (e.g. :class:`~hinfwalk.control.output_feedback.HinfLaw`); w_hat: the estimated generalized
#: disturbance force (n) or None
Law = Callable


class ObserverBasedController(Controller):
    r"""An observer, a gain schedule and a law (module docstring).

    Parameters
    ----------
    model, gait
        The plant's model and the orbit.
    schedule : GainSchedule
        Must provide ``"L"`` (2n + k x n), the observer gain applied to y - q^.
    law : callable
        ``law(xh, gains, offset, x_star, w_hat) -> (tau_cmd, worst)`` (:data:`Law`).
    reference : {"phase", "time", "surface", "surface_floor"}
        How the nominal state x* is taken (the schedule says how the gains
        are indexed):

        * ``"phase"``: the orbit's state at the estimated phase theta^;
        * ``"time"``: the orbit's state at the time since the impact;
        * ``"surface"``: the point of the zero-dynamics surface at the
          estimated phase *and phase velocity*, (q*(theta^), q*'(theta^) theta'^):
          xi then holds only the deviation from the virtual constraints and
          the speed is left to the transverse law's I-feedback;
        * ``"surface_floor"`` (the robust default): the same point, but at the
          orbit's phase velocity where the estimate is slower
          (zeta = max(zeta*(theta^), theta'^2 / 2)).

        Why. With ``"phase"`` a change of speed leaves xi with the velocity
        error q*'(theta) (theta' - theta'*), which u = -g2^T P xi, designed on
        the time-indexed error system, drives back as a second, strong speed
        loop. Against a robot that is too slow it is what keeps it from
        stalling (RABBIT landing from a 6 degree step down: theta' falls from
        -1.0 to 0 before mid-stance with ``"surface"`` and the robot falls
        back; ``"phase"`` and ``"surface_floor"`` walk on), but against a
        persistent push forward there is no orbit at the nominal speed to
        return to (+25 % impact-map error: the contact-aware torque's
        correction grows from 30 to 260 N m over 9 steps under ``"phase"``
        and the walk falls; ``"surface"`` and ``"surface_floor"`` converge to
        a faster orbit). So the floor lets u bring a slow robot up to the
        orbit's speed and never brake a fast one (the transverse law's
        I-feedback, designed for it, regulates the speed from above).
        On the orbit both arguments of the max are equal; a linearization
        there takes the mean of the two branches (CasADi's derivative of fmax).
    initial_estimate : array (2n,), optional
        The observer's initial (q^, dq^); default the orbit's start-of-step state.
    observer_substeps : int
        RK4 substeps per sample.
    initial_positions : {"nominal", "measured"}
        Where the estimate's positions start: those of ``initial_estimate``
        (the paper's section 5.4.1: the reference motion's initial condition),
        or the first measurement's (the robust default: the positions are
        measured, only the velocities are unknown). With a disturbance
        estimate this matters: started 7.5 % off, the initial position error
        is read as a 250 N hip force within 10 ms and the contact-aware torque
        acts on it (the stance foot slips at 0.08 s); from the measured
        positions the same start walks. Implemented inside the compiled
        update (a last state, 0 until the first sample), so that a state
        computed without the first measurement (a batch, the atlas) gives the
        same run. The first measurement is trusted as much as the
        design's measurement scale allows: the estimate's positions become
        the minimum-variance combination of the initial estimate (spread
        :data:`INITIAL_POSITION_STD`) and the measurement (spread
        ``measurement_std``),

        .. math::

            \hat q_i \leftarrow \hat q_i + \frac{s_0^2}{s_0^2 + \sigma_{y,i}^2}\,(y_i - \hat q_i),

        i.e. all but 0.04 % of the way to an encoder reading (sigma_y = 1e-3
        rad) and a tenth of the way to the hip IMU's q1 (sigma_y = 0.15 rad:
        taken whole, one sample of 25 % IMU noise put q1^ 0.4 rad off and the
        first impact left the friction cone).
    measurement_std : array (n,), optional
        The design's measurement scale sigma_y (rad) per measured position;
        default 0 (the measurement taken whole).
    torque_limit, blend, contact
        As for every controller (:mod:`hinfwalk.control.contact`, :mod:`hinfwalk.gait.blend`).
    disturbance : DisturbanceModel, optional
        Estimate a persistent disturbance on these channels (k states).
    name : str
    """

    measures_velocities = False

    #: A disturbance the controller is told about (:meth:`with_known_force`); None: none (a class default, so
    #: that a controller without one keeps the instance state, and the chunk key, it had before the option).
    known_force = None

    #: Built from the gait's orbit (or caches of functions of the state): not fingerprinted (the simulator's
    #: chunk key).
    __fingerprint_derived__ = ("_zeta", "_fns")

    def __init__(
        self,
        model: HybridBipedModel,
        gait: Gait,
        schedule: GainSchedule,
        law: Law,
        *,
        reference: str = "phase",
        initial_estimate=None,
        observer_substeps: int = 1,
        initial_positions: str = "nominal",
        measurement_std=None,
        torque_limit: float | None = None,
        blend: float | None = None,
        contact: ContactLimits | None = None,
        disturbance: DisturbanceModel | None = None,
        name: str = "observer_controller",
    ):
        if reference not in REFERENCES:
            raise ValueError(f"reference must be one of {', '.join(REFERENCES)}; got {reference!r}")
        if int(observer_substeps) != observer_substeps or observer_substeps < 1:
            raise ValueError(f"observer_substeps must be a positive integer; got {observer_substeps!r}")
        self.model = model
        self.gait = gait
        self.schedule = schedule
        self.law = law
        self.reference = reference
        self.observer_substeps = int(observer_substeps)
        if initial_positions not in ("nominal", "measured"):
            raise ValueError(f"initial_positions must be 'nominal' or 'measured'; got {initial_positions!r}")
        self.initial_positions = initial_positions
        sig = (
            np.zeros(model.n)
            if measurement_std is None
            else np.broadcast_to(np.asarray(measurement_std, dtype=float), (model.n,))
        )
        if not np.all(np.isfinite(sig)) or np.any(sig < 0):
            raise ValueError(
                f"measurement_std must be >= 0 and finite, one value per measured position; got {measurement_std!r}"
            )
        self._first_gain = INITIAL_POSITION_STD**2 / (
            INITIAL_POSITION_STD**2 + sig**2
        )  # weight of the first measurement
        self.torque_limit = torque_limit
        self.blend = ImpactBlend(gait, blend) if blend is not None else None
        self.contact = contact
        self.name = name
        n = model.n
        self._nx = 2 * n
        self.disturbance = disturbance
        self._nd = 0 if disturbance is None else disturbance.size
        if disturbance is not None:
            self._channels = disturbance.channel_set(model)  # force channels (None if only the impact map)
            self._nf = 0 if self._channels is None else self._channels.size
            self._disturbance_jump = disturbance.impact_map(model)
        self._nb = self.blend.n_state if self.blend is not None else 0
        self._started = initial_positions == "measured"  # a last state: 0 until the first sample has read the positions
        self.n_state = 2 * n + self._nd + 1 + self._nb + int(self._started)
        self.diagnostic_names = CONTACT_DIAGNOSTICS if contact is not None else ()
        orb = gait.orbit()
        self._orbit = orb
        self._zeta = orb.casadi_zeta()
        self._tc = TransverseCoordinates(gait)
        if initial_estimate is None:
            q0, dq0 = gait.initial_state()
            initial_estimate = np.concatenate([q0, dq0])
        self.initial_estimate = np.asarray(initial_estimate, dtype=float).reshape(2 * n)
        self._fns = {}

    def with_known_force(self, disturbance, after: float = 0.0) -> ObserverBasedController:
        r"""A copy of this controller that is told the external force ``disturbance`` from time ``after`` on.

        What a force sensor with a latency would give (or an oracle, to measure what knowing a disturbance is
        worth): from the first sample at or after ``after`` the disturbance's generalized force at the
        estimate, :math:`w_k = G_e(\hat q)^T f(t)` held over the sample like the torque, is added to the
        disturbance estimate's force in the observer's model, in the law and in the contact-aware torque's
        ground-force prediction. The disturbance estimate (if any) then estimates what is left.

        Parameters
        ----------
        disturbance : object with ``generalized_force(model, t, q, dq)``
            The force, e.g. :class:`hinfwalk.sim.HipPush` or :class:`hinfwalk.sim.HipForce`: its extended
            generalized force (n + 2,) at time t (CasADi-symbolic t, q, dq), zero where it does not act.
        after : float
            Time (s, >= 0) from which the controller knows the force: samples before it see none.

        Returns
        -------
        ObserverBasedController
            A new controller (this one is unchanged); its compiled functions are built afresh.
        """
        if not callable(getattr(disturbance, "generalized_force", None)):
            raise ValueError(
                "known force: disturbance must have generalized_force(model, t, q, dq) (e.g. HipPush, HipForce); "
                f"got {type(disturbance).__name__}"
            )
        after = float(after)
        if not (np.isfinite(after) and after >= 0.0):
            raise ValueError(f"known force: after must be a finite time >= 0 (s); got {after!r}")
        out = copy.copy(self)
        out.known_force = (disturbance, after)
        out._fns = {}
        return out

    def _known_generalized_force(self, t, xh):
        """The known force's extended generalized force (n + 2,) at the sample time t and the estimate, or None."""
        if self.known_force is None:
            return None
        disturbance, after = self.known_force
        n = self.model.n
        w_e = ca.vec(disturbance.generalized_force(self.model, t, xh[:n], xh[n : 2 * n]))
        return w_e * ca.if_else(t >= after, 1.0, 0.0)

    # -- the state ---------------------------------------------------------------------
    @property
    def state_labels(self) -> tuple:
        """Names of the entries of the controller state z."""
        n = self.model.n
        labels = [f"q{i + 1}^" for i in range(n)] + [f"dq{i + 1}^" for i in range(n)]
        if self.disturbance is not None:
            if self._channels is not None:
                labels += [f"{nm}^ ({u})" for nm, u in zip(self._channels.names, self._channels.units)]
            if self.disturbance.estimates_impact:
                labels.append("impact_map^ (fraction)")
        labels += ["time since the impact"]
        if self.blend is not None:
            labels += list(self.blend.state_labels)
        if self._started:
            labels.append("started (the first sample's positions read)")
        return tuple(labels)

    def nominal_state(self, theta: float) -> np.ndarray:
        """The controller state z on the orbit at phase ``theta``: x^ = x*(theta), t*(theta), no blend correction.

        Parameters
        ----------
        theta : float
            Phase (rad).

        Returns
        -------
        (n_state,) array
        """
        q, dq = self.gait.state_on_section(theta)
        z = [q, dq, np.zeros(self._nd), [float(self._orbit.time_at(theta))]]
        if self.blend is not None:
            z.append(self.blend.nominal_state())
        if self._started:
            z.append([1.0])
        return np.concatenate(z)

    def initial_state(self, t0, y0, estimate=None):
        """The estimate (this run's ``estimate``, else the controller's ``initial_estimate``), a zero
        disturbance estimate, a zero phase clock and the blend state of the estimate (y0 is not used:
        the measured start, if any, happens in the first sampled update).

        Parameters
        ----------
        t0 : float
            Time of the first sample (s).
        y0 : array (n_y,) or None
            The first measurement (not used).
        estimate : array (2n,), optional
            The initial state estimate (rad, rad/s).

        Returns
        -------
        array (n_state,)
        """
        n = self.model.n
        xhat = self.initial_estimate if estimate is None else np.asarray(estimate, dtype=float).reshape(2 * n)
        z = [xhat, np.zeros(self._nd), [0.0]]
        if self.blend is not None:
            z.append(self.blend.state_numeric(xhat[:n], xhat[n:]))
        if self._started:
            z.append([0.0])  # the first sampled update takes the positions from the measurement (casadi_update)
        return np.concatenate(z)

    def _split(self, z):
        """(x^ (2n), d^ (k) or None, time since the impact, blend state or None) of the controller state."""
        nx, nd = self._nx, self._nd
        dh = z[nx : nx + nd] if nd else None
        return z[:nx], dh, z[nx + nd], (z[nx + nd + 1 : nx + nd + 1 + self._nb] if self.blend is not None else None)

    def _disturbance_forces(self, q, dh):
        """(generalized force G(q^) d^ (n), extended force G_e(q^) d^ (n + 2)), or (None, None)."""
        if dh is None or not self._nf:
            return None, None
        we = self._channels.columns_e(self.model, q) @ dh[: self._nf]
        return we[: self.model.n], we

    def _blend_state(self, xh):
        n = self.model.n
        q, dq = xh[:n], xh[n:]
        phi, dphi, _ = self._tc.constraint_exprs(phase_of(self.model, q))
        return self.blend.state_from(q, dq, phi, dphi)

    # -- one sample ------------------------------------------------------------------
    def _theta_of_time(self):
        if "theta_of_time" not in self._fns:
            orb = self._orbit
            interp = ca.interpolant("theta_star", "bspline", [orb.time[orb.step].copy()], orb.theta[orb.step].copy())
            s = ca.SX.sym("s")
            self._fns["theta_of_time"] = ca.Function("theta_of_time", [s], [interp(s)])
        return self._fns["theta_of_time"]

    def _x_star(self, xh, tau_since, offset):
        """Nominal state at the reference index; with an impact-aware reference, the blended reference's."""
        n = self.model.n
        if self.reference != "time":
            th = ca.fmin(ca.fmax(phase_of(self.model, xh[:n]), self.gait.theta_minus), self.gait.theta_plus)
        else:
            th = self._theta_of_time()(ca.fmin(ca.fmax(tau_since, 0), self._orbit.period))
        zeta = self._zeta(th)
        if self.reference in ("surface", "surface_floor"):
            # the point of the zero-dynamics surface at the estimated phase velocity (zeta = theta'^2 / 2),
            # for "surface_floor" never slower than the orbit at theta^
            zeta_hat = 0.5 * phase_of(self.model, xh[n:]) ** 2
            zeta = zeta_hat if self.reference == "surface" else ca.fmax(zeta, zeta_hat)
        if offset is None:
            x_perp = ca.DM.zeros(self._tc.size)
        else:
            x_perp = ca.vertcat(0, offset[0], offset[1] * -ca.sqrt(2 * zeta))
        q, dq = self._tc.state_exprs(th, zeta, x_perp)
        return ca.vertcat(q, dq)

    def _gains(self, xh, tau_since, dh):
        """The schedule's gains at the estimate (a subclass may schedule them on the disturbance estimate ``dh``)."""
        return self.schedule.lookup(self.model, xh, tau_since)

    def _torque(self, xh, tau_since, b=None, dh=None, known=None):
        """Shaped torque, observer gain L, worst-case term and diagnostics at the estimate (``known``: the known
        force's extended generalized force, added to the estimate's)."""
        n = self.model.n
        q, dq = xh[:n], xh[n:]
        offset = self.blend.offset(phase_of(self.model, q), b) if self.blend is not None else None
        gains = self._gains(xh, tau_since, dh)
        x_star = self._x_star(xh, tau_since, offset)
        w_hat, w_e = self._disturbance_forces(q, dh)
        if known is not None:
            w_hat = known[:n] if w_hat is None else w_hat + known[:n]
            w_e = known if w_e is None else w_e + known
        tau_cmd, worst = self.law(xh, gains, offset, x_star, w_hat)
        tau, diag = self.shape(q, dq, tau_cmd, w_e=w_e)
        return tau, gains["L"], worst, diag

    def _observer_rhs(self, xh, y, tau_applied, L, worst, known=None):
        """dx^/dt (and dd^/dt): the model driven by the applied torque (and d^), the output injection, the worst-case
        term.

        ``xh`` is (q^, dq^) or, with a disturbance model, (q^, dq^, d^). The
        gains (L) and the worst-case disturbance estimate are held over a
        sample like the torque and the measurement (and ``known``, the known
        force's extended generalized force, if any).
        """
        n = self.model.n
        q, dq = xh[:n], xh[n : 2 * n]
        if not self._nd:
            w = ca.DM.zeros(n) if known is None else known[:n]
            ddq = self.model.casadi.forward_dynamics(q, dq, tau_applied, w)
            return ca.vertcat(dq, ddq + worst) + L @ (y - q)
        dh = xh[2 * n :]
        w_hat, _ = self._disturbance_forces(q, dh)
        if known is not None:
            w_hat = known[:n] if w_hat is None else w_hat + known[:n]
        ddq = self.model.casadi.forward_dynamics(q, dq, tau_applied, ca.DM.zeros(n) if w_hat is None else w_hat)
        tc = self.disturbance.time_constant
        nf = self._nf
        dd = ca.vertcat(
            -dh[:nf] / tc if (np.isfinite(tc) and nf) else ca.DM.zeros(nf), ca.DM.zeros(self._nd - nf)
        )  # kappa: no flow
        return ca.vertcat(dq, ddq + worst, dd) + L @ (y - q)

    def _rk4(self, x, y, tau, L, worst, dt, known=None):
        """One RK4 step of the observer with y, the torque, the gains (and the known force) held."""
        k1 = self._observer_rhs(x, y, tau, L, worst, known)
        k2 = self._observer_rhs(x + dt / 2 * k1, y, tau, L, worst, known)
        k3 = self._observer_rhs(x + dt / 2 * k2, y, tau, L, worst, known)
        k4 = self._observer_rhs(x + dt * k3, y, tau, L, worst, known)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    # -- CasADi forms ----------------------------------------------------------------------
    def casadi_sample_reset(self) -> ca.Function:
        """xi+ = Delta(xi-) (84): x^+ = mu(x^-), the time since the impact restarts, the blend restarts."""
        return self.casadi_jump()

    def casadi_update(self) -> ca.Function:
        """The sample update ``(t, h, y, impact, z) -> (torque, z_next[, diagnostics])``, ``y = q`` (n).

        The law at the estimate, then the observer integrated over the sample (RK4, ``observer_substeps``
        steps; module docstring). The impact reset is :meth:`casadi_sample_reset`, not done here.

        Returns
        -------
        casadi.Function
        """
        if "update" in self._fns:
            return self._fns["update"]
        n, nu = self.model.n, self.model.n_u
        t, h, impact = ca.SX.sym("t"), ca.SX.sym("h"), ca.SX.sym("impact")
        y = ca.SX.sym("y", n)
        z = ca.SX.sym("z", self.n_state)
        xh, dh, tau_since, b = self._split(z)  # the reset at impacts is casadi_sample_reset
        if self._started:
            # initial_positions = "measured": at the first sample the estimate's positions are the measured ones
            # (the blend restarts from them); the velocities (and d^) are the initial estimate's
            first = z[-1] < 0.5
            g = self._first_gain
            q_first = y if np.all(g == 1.0) else xh[:n] + ca.DM(g) * (y - xh[:n])
            xh = ca.if_else(first, ca.vertcat(q_first, xh[n:]), xh)
            if b is not None:
                b = ca.if_else(first, self._blend_state(xh), b)
        known = self._known_generalized_force(t, xh)
        tau, L, worst, diag = self._torque(xh, tau_since, b, dh, known)
        xa = xh if dh is None else ca.vertcat(xh, dh)  # the integrated estimate
        k = self.observer_substeps
        if k == 1:
            x = self._rk4(xa, y, tau, L, worst, h, known)
        elif known is not None:
            x = xa  # (an informed observer: substeps unrolled, for an experiment rather than for speed)
            for _ in range(k):
                x = self._rk4(x, y, tau, L, worst, h / k, known)
        else:
            # RK4 substeps as a loop in the generated code (not unrolled: compile time)
            nx = self._nx + self._nd
            xs, ys, ts, Ls, ws, dts = (
                ca.SX.sym(nm, *shape)
                for nm, shape in (
                    ("x", (nx, 1)),
                    ("y", (n, 1)),
                    ("tau", (nu, 1)),
                    ("L", (nx, n)),
                    ("w", (n, 1)),
                    ("dt", (1, 1)),
                )
            )
            step = ca.Function(
                "observer_rk4", [xs, ca.vertcat(ys, ts, ca.vec(Ls), ws, dts)], [self._rk4(xs, ys, ts, Ls, ws, dts)]
            )
            params = ca.vertcat(y, tau, ca.vec(L), worst, h / k)
            x = step.mapaccum("observer_substeps", k)(xa, ca.repmat(params, 1, k))[:, -1]
        nd = len(self.diagnostic_names)
        parts = (
            [tau, x, tau_since + h]
            + ([b] if b is not None else [])
            + ([ca.DM.ones(1)] if self._started else [])
            + ([diag] if nd else [])
        )
        outs = ca.cse(ca.vertcat(*parts))
        n_out = [outs[:nu], outs[nu : nu + self.n_state]] + ([outs[nu + self.n_state :]] if nd else [])
        names = ["torque", "z_next"] + (["diagnostics"] if nd else [])
        fn = ca.Function(f"{self.name}_update", [t, h, y, impact, z], n_out, ["t", "h", "y", "impact", "z"], names)
        self._fns["update"] = fn
        return fn

    def casadi_continuous(self) -> ca.Function:
        """Continuous-time form ``(t, y, z) -> (torque, dz/dt)``: the law and the observer's right-hand side.

        Returns
        -------
        casadi.Function
        """
        if "continuous" in self._fns:
            return self._fns["continuous"]
        t = ca.SX.sym("t")
        y = ca.SX.sym("y", self.model.n)
        z = ca.SX.sym("z", self.n_state)
        xh, dh, tau_since, b = self._split(z)
        known = self._known_generalized_force(t, xh)
        tau, L, worst, _ = self._torque(xh, tau_since, b, dh, known)
        xa = xh if dh is None else ca.vertcat(xh, dh)
        dz = ca.vertcat(
            self._observer_rhs(xa, y, tau, L, worst, known), 1, ca.DM.zeros(self.n_state - self._nx - self._nd - 1)
        )
        fn = ca.Function(f"{self.name}_continuous", [t, y, z], [tau, dz], ["t", "y", "z"], ["torque", "dz"])
        self._fns["continuous"] = fn
        return fn

    def casadi_jump(self) -> ca.Function:
        """The impact reset ``z -> z+``: x^+ = mu(x^-) (84), d^ through its impact map, the blend restarted.

        Returns
        -------
        casadi.Function
        """
        if "jump" not in self._fns:
            n = self.model.n
            z = ca.SX.sym("z", self.n_state)
            qp, dqp, _, _ = self.model.casadi.impact(z[:n], z[n : 2 * n])
            if self._nd and self.disturbance.estimates_impact:
                dqp = dqp * (1 + z[2 * n + self._nd - 1])  # the learned restitution error
            xp = ca.vertcat(qp, dqp)
            parts = [xp]
            if self._nd:
                parts.append(ca.DM(self._disturbance_jump) @ z[2 * n : 2 * n + self._nd])
            parts += (
                [0] + ([self._blend_state(xp)] if self.blend is not None else []) + ([z[-1]] if self._started else [])
            )
            self._fns["jump"] = ca.Function(f"{self.name}_jump", [z], [ca.vertcat(*parts)])
        return self._fns["jump"]

    def estimate_error(self, q, dq, z) -> np.ndarray:
        """Estimation error x^ - x (N, 2n) for logged states and controller states.

        Parameters
        ----------
        q, dq : (N, n) array
            Logged plant state (rad, rad/s).
        z : (N, n_state) array
            Logged controller states.

        Returns
        -------
        (N, 2n) array
        """
        return np.asarray(z)[:, : self._nx] - np.hstack([q, dq])

    def disturbance_estimate(self, z) -> np.ndarray:
        """The disturbance estimate d^ (N, k) in the channels' physical units from logged controller states
        ((N, 0) without a disturbance model).

        Parameters
        ----------
        z : (N, n_state) array
            Logged controller states.

        Returns
        -------
        (N, k) array
        """
        return np.asarray(z)[:, self._nx : self._nx + self._nd]
