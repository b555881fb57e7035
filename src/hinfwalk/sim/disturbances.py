"""Disturbances: external forces on the swing phase, measurement offsets and impact-map errors.

A disturbance may act in three places (all optional):

* :meth:`Disturbance.generalized_force`: a CasADi expression of
  ``(t, q, dq)`` giving the generalized force in the extended coordinates
  ``q_e = (q, x_st, y_st)`` (n + 2,): its first n entries are w_c of (1), the
  last two act on the stance foot (they shift the ground reaction);
* :meth:`Disturbance.measurement_offset`: a deterministic w_y(t) (n,) added
  to the measured joint positions;
* :meth:`Disturbance.impact`: a change of the post-impact state (w_d of (2)).

Magnitudes are run-time parameters of a compiled simulator: a disturbance
names the attributes that are magnitudes (``parameter_fields``); the
simulator builds its code with symbols in their place
(:meth:`Disturbance.symbolic`) and passes the values at run time
(:meth:`Disturbance.parameter_values`), so runs that differ only in
magnitudes share one compiled function. Two disturbances with the same
:meth:`Disturbance.structure` are interchangeable in a built simulator.

The disturbances of the paper's section 5.4 (SPEC section 3 item 7):

* :class:`JointFriction`: Coulomb friction on the actuated joints, (87)-(88);
* :class:`HipForce`: a constant Cartesian force at the hip (5.4.6);
* :class:`HipPush`: a short push at the hip, of a given impulse (robustness maps);
* :class:`ImpactPerturbation`: the impact map off by a fraction (5.4.6);
* :class:`MeasurementSine`: w_y(t) = a sin(omega t) on the measured positions (5.4.6);
* :class:`MeasurementBias`: a constant offset on the measured positions (a sensor bias);
* :class:`RandomGeneralizedForce`: a smooth finite-energy w_c(t) (L2-gain checks);
* :class:`ChannelSignal`: a tabulated signal on one physical channel (:mod:`hinfwalk.model.channels`;
  the worst-case inputs of :mod:`hinfwalk.sim.l2gain`);
* :class:`CompositeDisturbance`: several of them at once.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from .._validation import check_positive, check_range
from .magnitudes import Magnitudes

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "CompositeDisturbance",
    "RandomGeneralizedForce",
    "ChannelSignal",
    "JointFriction",
    "HipForce",
    "HipPush",
    "ImpactPerturbation",
    "MeasurementSine",
    "MeasurementBias",
]


def _cas(v):
    """A magnitude as a CasADi value: NumPy arrays as DM, symbols unchanged."""
    return v if isinstance(v, (ca.SX, ca.MX)) else ca.DM(np.asarray(v, dtype=float))


def _planar_vector(value, name: str, what: str) -> np.ndarray:
    """``value`` as 2 finite floats; ValueError naming ``name`` and ``what`` (components and unit) otherwise."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be 2 numbers {what}; got {value!r}") from exc
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 2 finite numbers {what}; got {value!r}")
    return v


class Disturbance(Magnitudes):
    """No effect; subclasses override what they disturb.

    Attributes
    ----------
    parameter_fields : tuple of str
        The attributes that are magnitudes (NumPy arrays or floats): the
        run-time parameters of a compiled simulator (module docstring).
    """

    def generalized_force(self, model, t, q, dq):
        """Extended generalized force (n + 2,) as a CasADi expression (default: zero).

        Parameters
        ----------
        model : HybridBipedModel
            The plant (its sizes and kinematics).
        t : float or CasADi scalar
            Time (s).
        q, dq : CasADi (n,)
            State (rad, rad/s).

        Returns
        -------
        CasADi (n + 2,)
        """
        return ca.SX.zeros(model.n_e)

    def measurement_offset(self, t, n: int):
        """Deterministic offset (n,) on the measured positions, CasADi expression of t (default: zero).

        Parameters
        ----------
        t : float or CasADi scalar
            Time (s).
        n : int
            Number of measured positions.

        Returns
        -------
        CasADi (n,)
        """
        return ca.SX.zeros(n)

    def impact(self, step: int, q_plus: np.ndarray, dq_plus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Post-impact state after the disturbance (default: unchanged).

        Parameters
        ----------
        step : int
            Index of the impact (0 for the first).
        q_plus, dq_plus : (n,) array
            The post-impact state of the impact map (relabeled).

        Returns
        -------
        q_plus, dq_plus : (n,) array
        """
        return q_plus, dq_plus

    def structure(self) -> tuple:
        """What a compiled simulator depends on: the type and every attribute that is not a magnitude."""
        return (type(self).__name__, self._structure_items())


class NoDisturbance(Disturbance):
    """The undisturbed plant."""


class CompositeDisturbance(Disturbance):
    """Several disturbances at once: forces and offsets add, impact changes compose in order.

    Parameters
    ----------
    parts : sequence of Disturbance
        The disturbances; their magnitudes are concatenated in this order.

    Raises
    ------
    TypeError
        If a part is not a :class:`Disturbance`.
    """

    def __init__(self, parts: Sequence[Disturbance]):
        self.parts = list(parts)
        for i, p in enumerate(self.parts):
            if not isinstance(p, Disturbance):
                raise TypeError(f"parts[{i}] must be a Disturbance, got {type(p).__name__}")

    def generalized_force(self, model, t, q, dq):
        """The sum of the parts' extended generalized forces.

        Parameters
        ----------
        model : HybridBipedModel
            The plant (its sizes and kinematics).
        t : float or CasADi scalar
            Time (s).
        q, dq : CasADi (n,)
            State (rad, rad/s).

        Returns
        -------
        CasADi (n + 2,)
        """
        total = ca.SX.zeros(model.n_e)
        for p in self.parts:
            total = total + p.generalized_force(model, t, q, dq)
        return total

    def measurement_offset(self, t, n: int):
        """The sum of the parts' measurement offsets.

        Parameters
        ----------
        t : float or CasADi scalar
            Time (s).
        n : int
            Number of measured positions.

        Returns
        -------
        CasADi (n,)
        """
        total = ca.SX.zeros(n)
        for p in self.parts:
            total = total + p.measurement_offset(t, n)
        return total

    def parameter_values(self) -> np.ndarray:
        """The parts' magnitudes, concatenated in order."""
        vals = [p.parameter_values() for p in self.parts]
        return np.concatenate(vals) if vals else np.zeros(0)

    def symbolic(self, p) -> "Disturbance":
        """A composite of the parts' symbolic copies, each taking its slice of ``p``.

        Parameters
        ----------
        p : CasADi (n_parameters,)
            The magnitudes as symbols.

        Returns
        -------
        CompositeDisturbance
        """
        parts, off = [], 0
        for part in self.parts:
            k = part.n_parameters
            parts.append(part.symbolic(p[off : off + k]))
            off += k
        return CompositeDisturbance(parts)

    def structure(self) -> tuple:
        """The type and the parts' structures, in order."""
        return ("CompositeDisturbance", tuple(p.structure() for p in self.parts))

    def impact(self, step, q_plus, dq_plus):
        """The parts' impact changes applied in order.

        Parameters
        ----------
        step : int
            Index of the impact (0 for the first).
        q_plus, dq_plus : (n,) array
            The post-impact state of the impact map (relabeled).

        Returns
        -------
        q_plus, dq_plus : (n,) array
        """
        for p in self.parts:
            q_plus, dq_plus = p.impact(step, q_plus, dq_plus)
        return q_plus, dq_plus


class RandomGeneralizedForce(Disturbance):
    """A finite-energy random disturbance w_c(t) on the swing dynamics (for L2-gain checks).

    w_c,i(t) = window(t) sum_k a_ik sin(omega_ik t + phi_ik) for t < ``duration``, 0 after;
    window(t) = sin^2(pi t / duration) makes it smooth. Frequencies in [1, 20] rad/s.

    Parameters
    ----------
    amplitude : float
        Scale of each component (N m).
    duration : float
        Length (s) of the disturbed interval.
    seed : int
        Seed of the random coefficients.
    modes : int
        Sinusoids per component.
    n : int
        Number of generalized coordinates of the robot (5 for RABBIT).
    """

    parameter_fields = ("a", "omega", "phi")
    derived_fields = ("amplitude",)

    def __init__(self, amplitude: float, duration: float, seed: int = 0, modes: int = 4, n: int = 5):
        rng = np.random.default_rng(seed)
        self.amplitude = float(amplitude)
        self.duration = float(duration)
        self.n = int(n)
        self.a = rng.normal(size=(self.n, modes)) / np.sqrt(modes) * self.amplitude
        self.omega = rng.uniform(1.0, 20.0, size=(self.n, modes))
        self.phi = rng.uniform(0, 2 * np.pi, size=(self.n, modes))

    def signal(self, t):
        """w_c(t) (n,) as a CasADi expression (or NumPy for a float t).

        Parameters
        ----------
        t : float, array or CasADi scalar
            Time (s).

        Returns
        -------
        (n,) array or CasADi (n,)
        """
        lib = np if isinstance(t, (float, int, np.ndarray)) else ca
        win = lib.sin(np.pi * t / self.duration) ** 2
        rows = []
        for i in range(self.n):
            rows.append(
                sum(self.a[i, k] * lib.sin(self.omega[i, k] * t + self.phi[i, k]) for k in range(self.a.shape[1]))
            )
        w = ca.vertcat(*rows) if lib is ca else np.array(rows)
        active = (t < self.duration) if lib is np else ca.if_else(t < self.duration, 1, 0)
        return w * win * active

    def generalized_force(self, model, t, q, dq):
        """``(w_c(t), 0, 0)``: the signal on the n coordinates, nothing on the stance foot's two.

        Parameters
        ----------
        model : HybridBipedModel
            The plant (its sizes and kinematics).
        t : float or CasADi scalar
            Time (s).
        q, dq : CasADi (n,)
            State (rad, rad/s).

        Returns
        -------
        CasADi (n + 2,)
        """
        return ca.vertcat(self.signal(t), ca.SX.zeros(2))


class ChannelSignal(Disturbance):
    """A tabulated signal d(t) on one physical disturbance channel (a hip force in N, a torso moment in N m, ...).

    The extended generalized force is g_e(q) d(t), g_e the channel's column
    (:meth:`hinfwalk.model.channels.DisturbanceChannels.columns_e`), d linear
    between the samples and zero outside [t[0], t[-1]].

    Parameters
    ----------
    channel : str
        A channel name (:func:`hinfwalk.model.channels.channel_names`).
    t : array (K,)
        Increasing sample times (s), K >= 2.
    values : array (K,)
        The signal at those times (the channel's unit); a run-time magnitude.
    """

    parameter_fields = ("values",)

    def __init__(self, channel: str, t, values):
        t = np.asarray(t, dtype=float).ravel()
        v = np.asarray(values, dtype=float).ravel()
        if (
            t.size < 2
            or v.shape != t.shape
            or not np.all(np.isfinite(t))
            or not np.all(np.isfinite(v))
            or np.any(np.diff(t) <= 0)
        ):
            raise ValueError(
                f"ChannelSignal needs increasing finite times and as many finite values (K >= 2); got {t.size} times, "
                f"{v.size} values"
            )
        self.channel = str(channel)
        self.t = t
        self.values = v

    def signal(self, t):
        """d(t) as a CasADi expression.

        Parameters
        ----------
        t : CasADi scalar
            Time (s).

        Returns
        -------
        CasADi scalar
        """
        table = ca.interpolant(f"channel_signal_{len(self.t)}", "linear", [self.t.tolist()], 1)
        inside = ca.if_else(ca.logic_and(t >= self.t[0], t <= self.t[-1]), 1.0, 0.0)
        tt = ca.fmin(ca.fmax(t, self.t[0]), self.t[-1])
        return table(tt, _cas(self.values)) * inside

    def generalized_force(self, model, t, q, dq):
        """``g_e(q) d(t)``: the channel's extended column times the signal.

        Parameters
        ----------
        model : HybridBipedModel
            The plant (its sizes and kinematics).
        t : float or CasADi scalar
            Time (s).
        q, dq : CasADi (n,)
            State (rad, rad/s).

        Returns
        -------
        CasADi (n + 2,)
        """
        from ..model.channels import parse_channels

        col = parse_channels(model, [self.channel]).columns_e(model, q)
        tt = t if _is_symbolic(t) else ca.SX(float(t))
        return col * self.signal(tt)


def _is_symbolic(v) -> bool:
    return isinstance(v, (ca.SX, ca.MX))


class JointFriction(Disturbance):
    r"""Coulomb friction in the actuated joints (paper (87)-(88), section 5.4.4).

    The friction torque of joint i opposes its relative velocity:

    .. math:: w_{c,i} = -F^c_i \, \mathrm{sgn}_\varepsilon(\dot q_i),
              \qquad \mathrm{sgn}_\varepsilon(v) = \tanh(v / \varepsilon),

    with magnitudes F^c from the robot's description (``disturbances.joint_friction``;
    RABBIT's (88): 2.1 N m at the knees, 1.02 N m at the hips; q1, the
    unactuated foot-ground contact, has no joint friction). As the actuated
    coordinates are relative joint angles, a torque inside joint i is the
    generalized force on q_i alone, so only their entries of the extended
    force (n + 2,) are non-zero; the stance foot entries are zero (an
    internal torque does not change the ground reaction directly).

    Parameters
    ----------
    coefficients : sequence of n floats
        Friction magnitudes |F_i^c| (N m), one per coordinate, each >= 0; the
        unactuated coordinate's must be 0 (checked against the model).
        The sign is fixed by ``paper_sign``, not by these values.
    smoothing : float
        Velocity scale epsilon (rad/s) of the regularized sign, > 0. Default
        0.01 rad/s: the force is within 1 % of F^c for |dq_i| > 0.027 rad/s.
    paper_sign : bool
        False (default): dissipative friction, w_c = -F^c sgn(dq). True: the
        convention printed in the paper taken literally, w_c = +F^c sgn(dq)
        (see Notes), for comparison only.

    Notes
    -----
    *Sign.* The paper prints F_2^c = F_5^c = -2.1 and F_3^c = F_4^c = -1.02
    (88) and says that F_i = F_i^c sign(dq_i) is "subtracted from the right
    side of (58)". Taken literally, w_c = -F = +|F^c| sgn(dq): a torque along
    the motion, which injects energy (its power w_c . dq >= 0). Friction
    dissipates, so the default here is w_c = -|F^c| sgn(dq) (power <= 0);
    ``paper_sign=True`` reproduces the literal reading.

    *Regularization.* An exact sign is discontinuous at dq_i = 0: the
    error-controlled explicit integrator of the simulator would refine its
    substeps at every velocity reversal (and chatter while a joint sticks).
    tanh(dq / epsilon) is smooth; it differs from sign(dq) only for
    |dq| of the order of epsilon, and it does not model stiction (a joint at
    rest feels no friction).
    """

    parameter_fields = ("coefficients",)

    def __init__(self, coefficients, smoothing: float = 0.01, paper_sign: bool = False):
        try:
            c = np.asarray(coefficients, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"coefficients must be numbers (N m), one per coordinate; got {coefficients!r}") from exc
        if c.ndim != 1 or c.size < 2:
            raise ValueError(f"coefficients must be a vector, one per coordinate (N m); got shape {c.shape}")
        if not np.all(np.isfinite(c)) or np.any(c < 0):
            raise ValueError(
                "coefficients must be finite and >= 0 (magnitudes |F_i^c| in N m; "
                f"the sign is set by paper_sign); got {c.tolist()}"
            )
        if c[0] != 0.0:
            raise ValueError(f"coefficients[0] (q1, the unactuated foot contact, no joint) must be 0; got {c[0]!r}")
        self.coefficients = c
        self.smoothing = check_positive(smoothing, "smoothing")
        self.paper_sign = bool(paper_sign)
        self._sign = 1.0 if self.paper_sign else -1.0

    def torque(self, dq):
        """Friction generalized force w_c (n,) (N m) at joint velocities ``dq`` (rad/s).

        NumPy in, NumPy out; a CasADi expression for a CasADi ``dq``.

        Parameters
        ----------
        dq : (n,) array_like or CasADi (n,)
            Velocities (rad/s).

        Returns
        -------
        (n,) array or CasADi (n,)
        """
        if _is_symbolic(dq):
            return self._sign * _cas(self.coefficients) * ca.tanh(dq / self.smoothing)
        dq = np.asarray(dq, dtype=float)
        return self._sign * self.coefficients * np.tanh(dq / self.smoothing)

    def generalized_force(self, model, t, q, dq):
        """The friction torque :meth:`torque` on the n coordinates, zero on the stance foot's two.

        Parameters
        ----------
        model : HybridBipedModel
            The plant (its sizes and kinematics).
        t : float or CasADi scalar
            Time (s).
        q, dq : CasADi (n,)
            State (rad, rad/s).

        Returns
        -------
        CasADi (n + 2,)

        Raises
        ------
        ValueError
            If the coefficients are not one per coordinate of ``model``.
        """
        n_c = self.coefficients.shape[0] if isinstance(self.coefficients, np.ndarray) else self.coefficients.numel()
        if n_c != model.n:
            raise ValueError(
                f"JointFriction coefficients must have one entry per coordinate of the model ({model.n}); got {n_c}"
            )
        return ca.vertcat(self.torque(ca.SX(dq) if not _is_symbolic(dq) else dq), ca.SX.zeros(2))


class HipForce(Disturbance):
    """A constant Cartesian force at the hip during single support (paper section 5.4.6).

    The force ``f`` (N, world frame: x forward, y up) acts on the hip from
    ``t >= start`` on. Its generalized force in the extended coordinates
    ``q_e = (q, x_st, y_st)`` is ``J_hip_e(q)^T f`` (7,): the first five
    entries are w_c of (1), the last two (= f, since the hip moves one to one
    with the stance foot) enter the stance-foot balance, so the ground
    reaction computed by the model changes by ``-f`` at equal accelerations.
    The simulated walk is single support at all times (double support is
    instantaneous), so the force acts throughout, impacts excepted (a finite
    force does not change the impulsive impact map).

    Parameters
    ----------
    force : sequence of 2 floats
        (f_x, f_y) in N. Default (5, 0): 5 N pushing forward, as in the paper.
    start : float
        Time (s) from which the force acts, >= 0. Default 0 ("starting from
        the first step").
    """

    parameter_fields = ("force",)

    def __init__(self, force=(5.0, 0.0), start: float = 0.0):
        self.force = _planar_vector(force, "force", "(f_x, f_y) in N")
        self.start = check_positive(start, "start", strict=False)

    def generalized_force(self, model, t, q, dq):
        """``J_hip_e(q)^T f`` from ``t >= start`` on, zero before.

        Parameters
        ----------
        model : HybridBipedModel
            The plant (its sizes and kinematics).
        t : float or CasADi scalar
            Time (s).
        q, dq : CasADi (n,)
            State (rad, rad/s).

        Returns
        -------
        CasADi (n + 2,)
        """
        J = model.casadi.hip_jacobian_e(q)  # (2, n + 2)
        w = ca.mtimes(J.T, _cas(self.force))
        if _is_symbolic(t):
            return w * ca.if_else(t >= self.start, 1.0, 0.0)
        return w * (1.0 if float(t) >= self.start else 0.0)


class HipPush(Disturbance):
    """An impulsive push at the hip: a force ``impulse / duration`` during ``[start, start + duration)``.

    The push used for robustness maps ("how large a shove survives"): its
    size is the impulse (N s), delivered over a short interval so that the
    sampled-data controller sees it as it would see a real shove. The
    generalized force is ``J_hip_e(q)^T f`` as for :class:`HipForce`.

    Parameters
    ----------
    impulse : sequence of 2 floats
        (p_x, p_y) in N s (x forward, y up).
    start : float
        Time (s) the push begins, >= 0. Default 0.8438 s: the middle of the
        second step of the shipped gait (1.5 nominal periods).
    duration : float
        Length (s) of the push, > 0. Default 0.01 s.
    """

    parameter_fields = ("impulse",)

    def __init__(self, impulse=(10.0, 0.0), start: float = 0.84375, duration: float = 0.01):
        self.impulse = _planar_vector(impulse, "impulse", "(p_x, p_y) in N s")
        self.start = check_positive(start, "start", strict=False)
        self.duration = check_positive(duration, "duration")

    def generalized_force(self, model, t, q, dq):
        """``J_hip_e(q)^T impulse / duration`` during ``[start, start + duration)``, zero otherwise.

        Parameters
        ----------
        model : HybridBipedModel
            The plant (its sizes and kinematics).
        t : float or CasADi scalar
            Time (s).
        q, dq : CasADi (n,)
            State (rad, rad/s).

        Returns
        -------
        CasADi (n + 2,)
        """
        J = model.casadi.hip_jacobian_e(q)  # (2, n + 2)
        w = ca.mtimes(J.T, _cas(self.impulse) / self.duration)
        t1 = self.start + self.duration
        if _is_symbolic(t):
            return w * ca.if_else(ca.logic_and(t >= self.start, t < t1), 1.0, 0.0)
        return w * (1.0 if self.start <= float(t) < t1 else 0.0)


class ImpactPerturbation(Disturbance):
    """The impact map off by a fraction (paper section 5.4.6, "Delta modified by 5 %").

    Post-impact velocities are scaled: ``dq+ <- (1 + fraction) dq+``; the
    positions are left unchanged (the position part of Delta is the
    relabeling q+ = R q-, which must keep the new stance foot on the ground).
    Applied at every impact.

    Parameters
    ----------
    fraction : float
        Relative change, in [-0.5, 0.5]. Default 0.05 (5 % faster after each impact).
    """

    parameter_fields = ("fraction",)  # applied in Python at the impact; never compiled

    def __init__(self, fraction: float = 0.05):
        self.fraction = check_range(fraction, "fraction", -0.5, 0.5)

    def impact(self, step, q_plus, dq_plus):
        """``(q+, (1 + fraction) dq+)`` at every impact.

        Parameters
        ----------
        step : int
            Index of the impact (0 for the first).
        q_plus, dq_plus : (n,) array
            The post-impact state of the impact map (relabeled).

        Returns
        -------
        q_plus, dq_plus : (n,) array
        """
        return np.array(q_plus, dtype=float, copy=True), (1.0 + self.fraction) * np.asarray(dq_plus, dtype=float)


def _joints(joints) -> tuple:
    try:
        raw = list(joints)
        idx = [int(j) for j in raw]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"joints must be a sequence of non-negative integers (0 = q1); got {joints!r}") from exc
    if not idx or any(j != jj for j, jj in zip(idx, raw)) or any(j < 0 for j in idx) or len(set(idx)) != len(idx):
        raise ValueError(f"joints must be distinct non-negative integers (0 = q1), at least one; got {joints!r}")
    return tuple(idx)


def _mask(joints, n: int) -> np.ndarray:
    if max(joints) >= n:
        raise ValueError(f"joints must be indices of measured positions in [0, {n - 1}]; got {joints}")
    m = np.zeros(n)
    m[list(joints)] = 1.0
    return m


class MeasurementBias(Disturbance):
    """A constant measurement offset w_y = bias on the chosen measured positions (a sensor bias).

    Parameters
    ----------
    bias : float
        Offset (rad), finite.
    joints : sequence of int
        Indices (0 = q1) of the biased measurements; default the first five
        (all of RABBIT's); checked against the model's n when used.
    """

    parameter_fields = ("bias",)

    def __init__(self, bias: float = 0.01, joints=(0, 1, 2, 3, 4)):
        try:
            b = float(bias)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bias must be a finite number (rad); got {bias!r}") from exc
        if not np.isfinite(b):
            raise ValueError(f"bias must be a finite number (rad); got {bias!r}")
        self.bias = b
        self.joints = _joints(joints)

    def measurement_offset(self, t, n: int):
        """``bias`` on the chosen joints, zero on the others.

        Parameters
        ----------
        t : float or CasADi scalar
            Time (s).
        n : int
            Number of measured positions.

        Returns
        -------
        CasADi (n,)
        """
        tt = t if _is_symbolic(t) else ca.SX(float(t))
        return _cas(self.bias) * ca.DM(_mask(self.joints, n)) + 0 * tt


class MeasurementSine(Disturbance):
    """A sinusoidal measurement disturbance w_y(t) = amplitude sin(omega t) (paper section 5.4.6).

    Added to the measured positions of the chosen joints (the paper uses
    0.05 sin(2 t) rad on the measurements).

    Parameters
    ----------
    amplitude : float
        Amplitude (rad), finite. Default 0.05.
    omega : float
        Angular frequency (rad/s), finite and >= 0. Default 2.
    joints : sequence of int
        Indices (0 = q1) of the disturbed measurements; at least one, no
        repeats; checked against the model's n when used. Default the first
        five (all of RABBIT's).
    """

    parameter_fields = ("amplitude",)

    def __init__(self, amplitude: float = 0.05, omega: float = 2.0, joints=(0, 1, 2, 3, 4)):
        try:
            a = float(amplitude)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"amplitude must be a finite number (rad); got {amplitude!r}") from exc
        if not np.isfinite(a):
            raise ValueError(f"amplitude must be a finite number (rad); got {amplitude!r}")
        self.amplitude = a
        self.omega = check_positive(omega, "omega", strict=False)
        self.joints = _joints(joints)

    def signal(self, t, n: int = 5) -> np.ndarray:
        """w_y(t) (n,) in rad, NumPy (``t`` a float or an array of shape (N,) gives (N, n)).

        Parameters
        ----------
        t : float or (N,) array_like
            Time (s).
        n : int
            Number of measured positions.

        Returns
        -------
        (n,) or (N, n) array
        """
        t = np.asarray(t, dtype=float)
        return self.amplitude * np.sin(self.omega * t)[..., None] * _mask(self.joints, n)

    def measurement_offset(self, t, n: int):
        """``amplitude sin(omega t)`` on the chosen joints, zero on the others.

        Parameters
        ----------
        t : float or CasADi scalar
            Time (s).
        n : int
            Number of measured positions.

        Returns
        -------
        CasADi (n,)
        """
        if not _is_symbolic(t):
            t = ca.SX(float(t))
        return _cas(self.amplitude) * ca.DM(_mask(self.joints, n)) * ca.sin(self.omega * t)
