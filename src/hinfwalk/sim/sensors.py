"""Sensors: what the controller sees of the plant at each sample.

A sensor is a CasADi function ``(t, x, torque_prev, s, noise, impact, offset)
-> (y, s_next)`` of the plant state ``x = (q, dq)``, the torque held during
the last sample, its own internal state ``s`` (e.g. an IMU's integrators),
a vector of standard-normal draws ``noise`` (one column per sample, drawn by
the simulator from its seeded generator), the contact flag and a
deterministic measurement disturbance ``offset`` (10,): w_y of (8) on the
joint positions, and its rate dw_y/dt (which a velocity measurement derived
from the encoders carries).

Sensors here: :class:`JointSensor` (encoders, optionally velocities) and
:class:`IMUSensor` (encoders on q2..q5, q1 reconstructed from a hip
accelerometer, paper section 5.4.2).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import casadi as ca
import numpy as np

from .._validation import as_vector, check_positive
from .magnitudes import Magnitudes

__all__ = ["Sensor", "JointSensor", "IMUSensor", "STANDARD_GRAVITY"]

#: g used to express an accelerometer's range in m/s^2 (the paper's "+/- 2 g").
STANDARD_GRAVITY = 9.81


class Sensor(Magnitudes, ABC):
    """Base class of sensors (see the module docstring).

    Attributes
    ----------
    n_y : int
        Length of the measurement.
    n_state : int
        Length of the sensor's internal state.
    n_noise : int
        Standard-normal draws consumed per sample.
    measures_velocities : bool
        True if ``y`` holds joint velocities after the positions.
    """

    n_y: int
    n_state: int = 0
    n_noise: int = 0
    measures_velocities: bool = True
    #: name of the CasADi function (and of its generated C code)
    function_name: str = "sensor"

    def bind(self, model) -> "Sensor":
        """Take the model's sizes (the simulator calls this); returns self.

        Parameters
        ----------
        model : HybridBipedModel
            The plant.

        Returns
        -------
        Sensor
        """
        self.model = model
        return self

    @abstractmethod
    def expressions(self, model, t, x, torque_prev, s, noise, impact, offset) -> tuple:
        """``(y, s_next)`` as CasADi expressions of the sensor's inputs (module docstring).

        The simulator calls this with symbols, and with a copy of the sensor
        whose magnitudes are symbols too (:meth:`symbolic`), to build its
        compiled sample.

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        t : CasADi scalar
            Sample time (s).
        x : CasADi (2n,)
            Plant state (q, dq).
        torque_prev : CasADi (n_u,)
            Torque held during the last sample (N m).
        s : CasADi (n_state,)
            The sensor's state.
        noise : CasADi (n_noise,)
            Standard-normal draws of this sample.
        impact : CasADi scalar
            Contact flag (1 at the first sample after an impact).
        offset : CasADi (2n,)
            Deterministic measurement disturbance w_y and its rate dw_y/dt.

        Returns
        -------
        y : CasADi (n_y,)
            The measurement.
        s_next : CasADi (n_state,)
            The sensor's state at the next sample.
        """

    def casadi_function(self, model) -> ca.Function:
        """``(t, x, torque_prev, s, noise, impact, offset) -> (y, s_next)`` with the sensor's magnitudes as numbers.

        Parameters
        ----------
        model : HybridBipedModel
            The plant (the sensor is bound to it).

        Returns
        -------
        casadi.Function
        """
        self.bind(model)
        inputs = _inputs(model, self.n_state, self.n_noise)
        y, s_next = self.expressions(model, *inputs)
        return _sensor_function(self.function_name, inputs, y, s_next)

    def structure(self, shared_disturbance=None) -> tuple:
        """What a compiled simulator depends on: the type and every attribute that is not a magnitude.

        A sensor holding the simulator's own disturbance (``shared_disturbance``,
        e.g. the IMU's model of the accelerations) depends only on its
        structure; any other disturbance it holds is compiled in, values and all.

        Parameters
        ----------
        shared_disturbance : Disturbance, optional
            The simulator's disturbance.

        Returns
        -------
        tuple
        """
        items = self._structure_items(skip=("model", "disturbance"))
        dist = getattr(self, "disturbance", None)
        if dist is None:
            d = None
        elif dist is shared_disturbance:
            d = ("shared", dist.structure())
        else:
            d = (dist.structure(), tuple(dist.parameter_values().tolist()))
        return (type(self).__name__, tuple(items), d)

    def initial_state(self, model, q0: np.ndarray, dq0: np.ndarray) -> np.ndarray:
        """Sensor state at t = 0 (default: zeros).

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        q0, dq0 : (n,) array
            The plant's initial state (rad, rad/s).

        Returns
        -------
        (n_state,) array
        """
        return np.zeros(self.n_state)

    def on_impact(
        self, model, s: np.ndarray, x_minus: np.ndarray, x_plus: np.ndarray, dt_after: float | None = None
    ) -> np.ndarray:
        """Sensor state just after an impact (called by the simulator at the impact instant).

        ``x_minus``/``x_plus`` are the plant states (q, dq) just before and just
        after the impact (post-impact relabeled). A sensor that integrates
        accelerations uses this to account for the impulsive velocity change,
        which sampled accelerations cannot see. Default: unchanged.

        ``s`` is the sensor state the sensor function produced at the last
        sample before the impact, i.e. the state for the next sample time
        t_k + h > t_impact. ``dt_after`` (s), if the caller knows it, is
        t_k + h - t_impact, which lets a sensor bring ``s`` back to the
        impact instant before changing it (optional; None if unknown).

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        s : (n_state,) array
            The sensor state (above).
        x_minus, x_plus : (2n,) array
            Plant states just before and just after the impact.
        dt_after : float, optional
            Time (s) from the impact to the next sample.

        Returns
        -------
        (n_state,) array
        """
        return s


def _inputs(model, n_s: int, n_noise: int):
    return (
        ca.SX.sym("t"),
        ca.SX.sym("x", 2 * model.n),
        ca.SX.sym("torque_prev", model.n_u),
        ca.SX.sym("s", n_s),
        ca.SX.sym("noise", n_noise),
        ca.SX.sym("impact"),
        ca.SX.sym("offset", 2 * model.n),
    )


def _sensor_function(name: str, inputs, y, s_next) -> ca.Function:
    """The sensor interface's CasADi signature (see the module docstring)."""
    return ca.Function(
        name, list(inputs), [y, s_next], ["t", "x", "torque_prev", "s", "noise", "impact", "offset"], ["y", "s_next"]
    )


class JointSensor(Sensor):
    """Joint encoders: ``y = q + w_y + noise`` and, optionally, ``dq + dw_y/dt (+ noise)``.

    Parameters
    ----------
    velocities : bool
        Also measure joint velocities (``y = (q, dq)``, 10 entries).
    position_noise : float
        Standard deviation (rad) of white noise on each position.
    velocity_noise : float
        Standard deviation (rad/s) of white noise on each velocity.
    model : HybridBipedModel, optional
        The plant (its size); default: given later by :meth:`bind`.
    """

    parameter_fields = ("position_noise", "velocity_noise")
    function_name = "joint_sensor"

    def __init__(self, velocities: bool = True, position_noise: float = 0.0, velocity_noise: float = 0.0, model=None):
        self.measures_velocities = bool(velocities)
        self.position_noise = check_positive(position_noise, "position_noise", strict=False)
        self.velocity_noise = check_positive(velocity_noise, "velocity_noise", strict=False)
        self.noisy = bool(self.position_noise > 0 or self.velocity_noise > 0)
        self.model = model

    @property
    def n_y(self) -> int:
        """n, or 2n with velocities."""
        n = self._n()
        return 2 * n if self.measures_velocities else n

    @property
    def n_noise(self) -> int:
        """One draw per measured entry if there is noise, else 0."""
        return self.n_y if self.noisy else 0

    def _n(self) -> int:
        if getattr(self, "model", None) is None:
            raise ValueError(
                "JointSensor does not know its robot yet: pass model= or call bind(model) (a Simulator does) first"
            )
        return self.model.n

    def expressions(self, model, t, x, tau, s, noise, impact, offset) -> tuple:
        """``y = q + w_y (+ noise)`` and, with velocities, ``dq + dw_y/dt (+ noise)``; no sensor state.

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        t : CasADi scalar
            Sample time (s).
        x : CasADi (2n,)
            Plant state (q, dq).
        tau : CasADi (n_u,)
            Torque held during the last sample (N m).
        s : CasADi (n_state,)
            The sensor's state.
        noise : CasADi (n_noise,)
            Standard-normal draws of this sample.
        impact : CasADi scalar
            Contact flag (1 at the first sample after an impact).
        offset : CasADi (2n,)
            Deterministic measurement disturbance w_y and its rate dw_y/dt.

        Returns
        -------
        y : CasADi (n_y,)
            The measurement.
        s_next : CasADi (n_state,)
            The sensor's state at the next sample.
        """
        self.bind(model)
        n = model.n
        q, dq = x[:n], x[n:]
        yq = q + offset[:n]
        if self.n_noise:
            yq = yq + self.position_noise * noise[:n]
        if self.measures_velocities:
            # velocities from disturbed encoders carry the disturbance's rate
            ydq = dq + offset[n:] + (self.velocity_noise * noise[n : 2 * n] if self.n_noise else 0)
            y = ca.vertcat(yq, ydq)
        else:
            y = yq
        return y, s


def _numeric(expr) -> np.ndarray:
    """A constant CasADi (or NumPy) expression as a flat float array."""
    if isinstance(expr, (ca.SX, ca.MX)):
        expr = ca.evalf(expr)
    return np.asarray(ca.DM(expr) if not isinstance(expr, np.ndarray) else expr, dtype=float).ravel()


def _hip_index(model) -> int:
    return list(model.point_names).index("hip")


def unactuated_from_hip(model, p, q):
    """The unactuated angle that puts the hip at ``p`` (relative to the stance foot), given the actuated joints of
    ``q``.

    q_u is the absolute angle of the stance foot's link: changing it rotates
    the whole robot about the stance foot, so q_u = atan2(p) - atan2(hip(q
    with q_u = 0)). (RABBIT: q1 = atan2(p) - q2 / 2, the hip on the bisector
    of the knee angle.) CasADi in, CasADi out.
    """
    u = model.unactuated
    q0 = ca.vertcat(*[0 if i == u else q[i] for i in range(model.n)])
    h0 = model.casadi.points(q0)[:, _hip_index(model)]
    return ca.atan2(p[1], p[0]) - ca.atan2(h0[1], h0[0])


def _hip_kinematics(model) -> ca.Function:
    """``(q, dq, ddq) -> (p, v, a)``: hip position (m), velocity (m/s), acceleration (m/s^2),
    stance foot at the origin.
    """
    n = model.n
    q, dq, ddq = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("ddq", n)
    p = model.casadi.points(q)[:, _hip_index(model)]
    J = ca.jacobian(p, q)
    v = ca.mtimes(J, dq)
    a = ca.mtimes(J, ddq) + ca.mtimes(ca.jacobian(v, q), dq)
    return ca.Function("hip_kinematics", [q, dq, ddq], [p, v, a], ["q", "dq", "ddq"], ["p", "v", "a"])


class IMUSensor(Sensor):
    r"""Encoders on q2..q5 and q1 reconstructed from a hip accelerometer (paper section 5.4.2).

    RABBIT has no sensor of its absolute orientation q1. The paper's IMU at
    the hip measures the hip's acceleration (a_x, a_y), with 1 % precision
    over a +/- 2 g range; it is integrated twice into the hip's position
    relative to the stance foot, from which q1 follows by the leg geometry.
    For position-only controllers: ``y`` (n,) = (q1_hat, q2, ..., qn) + offset.

    At each controller sample t_k (state x_k, torque tau_{k-1} held since the
    previous sample), with the sensor state s_k = (p_k, v_k) (hip position
    and velocity relative to the current stance foot, m and m/s):

    1. true hip acceleration a_k = J_hip(q) ddq + dJ_hip(q, dq) dq, with
       ddq = forward_dynamics(q, dq, tau_{k-1}, w_c) (the left limit at t_k;
       w_c is that of ``disturbance``, zero if None);
    2. measured acceleration a~_k = a_k + sigma n_k, n_k ~ N(0, I_2) i.i.d.
       per sample, sigma = precision * range_g * 9.81 m/s^2;
    3. theta_hat = atan2(p_y, p_x) (angle of the stance foot -> hip line) and
       q1_hat = theta_hat - q2 / 2 (tibia and femur of equal length: the hip
       lies on the bisector of the knee angle, SPEC (59));
    4. if ``q1_noise`` > 0, white noise on q1_hat of standard deviation
       q1_noise |q1_hat| (``noise_mode="relative"``: the paper's 1 % and 10 %
       white noise) or q1_noise rad (``"absolute"``);
    5. the double integrator, one sample forward:

       * ``integrator="leapfrog"`` (default, second order for a smooth
         acceleration): v_{k+1/2} = v_{k-1/2} + h a~_k,
         p_{k+1} = p_k + h v_{k+1/2}; the velocity entries of the state are
         then the velocity at the half sample, v_{k-1/2};
       * ``integrator="hold"`` (first order): the acceleration held over the
         sample, p_{k+1} = p_k + h v_k + h^2/2 a~_k, v_{k+1} = v_k + h a~_k
         (the exact discretization of a double integrator with a zero-order
         hold on its input).

    Parameters
    ----------
    precision : float
        Accelerometer precision as a fraction of its range, in [0, 1]
        (0.01: 1 %). 0 gives a noise-free accelerometer.
    range_g : float
        Accelerometer range in g (> 0, at most 100): +/- ``range_g`` g.
    q1_noise : float
        Extra white noise on the reconstructed q1, >= 0 (relative: a
        fraction in [0, 1]; absolute: rad). 0 for none.
    noise_mode : {"relative", "absolute"}
        How ``q1_noise`` is read (see step 4).
    sample_time : float
        h (s), in (0, 0.1]; MUST equal the simulator's sample time: the
        sensor function has no h input and integrates over ``sample_time``
        per call. :meth:`check_sample_time` verifies it.
    disturbance : Disturbance, optional
        The disturbance acting on the plant, if its generalized force
        (friction, a hip force) should be felt by the accelerometer, as it
        physically is. Pass the same object as to the simulator. Default
        None: the accelerometer sees the undisturbed dynamics.
    integrator : {"leapfrog", "hold"}
        Discretization of the double integrator (see step 5).

    Attributes
    ----------
    accel_std : float
        sigma (m/s^2), per sample.
    sample_time : float
        h (s) the sensor integrates over.
    n_y = 5, n_state = 4, n_noise = 2 (+1 if ``q1_noise`` > 0), measures_velocities = False.

    Notes
    -----
    Modelling choices:

    * The accelerometer is taken to give the hip's linear acceleration in the
      ground frame, gravity removed (the orientation of a torso-fixed sensor
      depends on q1 itself; the paper does not model this). The range only
      sets the noise level: saturation at +/- ``range_g`` g is not modelled.
    * Noise is discrete white noise with ``accel_std`` per sample, so its
      effect on the integrated position depends on h (a random walk in the
      velocity, an integrated random walk in the position: after N samples
      the position error has standard deviation ~ sigma h^2 N^{3/2} / sqrt(3)).
    * Discretization error (noise-free accelerometer). The measured
      acceleration is the left limit at t_k (torque tau_{k-1}); the plant
      accelerates with tau_k from t_k on, which the sensor cannot know when it
      samples. Both integrators are therefore O(h); the leapfrog's error is
      the torque-change term alone, the hold's adds the rectangle-rule error
      (h/2) (a(t) - a(0)) on the velocity, which the position integrates
      into a drift growing with time. Measured over 0.3 s of a one-leg
      stance with q1 swinging through 0.36 rad (h = 1 ms, position PD):
      max |q1_hat - q1| = 1.3e-5 rad (leapfrog) and 2.4e-4 rad (hold),
      both halving with h.
    * Only the angle of p is used; its length (nominally 2 l cos(q2/2))
      is not, so a radial drift does not affect q1_hat.
    * ``offset`` (w_y) is added to the measurement vector y; q1_hat uses the
      encoder value of q2 before the offset.
    * At an impact (see :meth:`on_impact`) the origin moves to the new stance
      foot and the impulsive velocity change, which a physical accelerometer
      integrates but 1 ms samples of finite accelerations cannot see, is added.
    """

    measures_velocities = False
    n_state = 4
    parameter_fields = ("accel_std", "q1_noise")
    derived_fields = ("precision", "range_g")
    function_name = "imu_sensor"

    def __init__(
        self,
        precision: float = 0.01,
        range_g: float = 2.0,
        q1_noise: float = 0.0,
        noise_mode: str = "relative",
        sample_time: float = 1e-3,
        disturbance=None,
        integrator: str = "leapfrog",
    ):
        self.precision = check_positive(precision, "precision", strict=False)
        if self.precision > 1:
            raise ValueError(f"precision must be in [0, 1] (a fraction of the range); got {precision!r}")
        self.range_g = check_positive(range_g, "range_g")
        if self.range_g > 100:
            raise ValueError(f"range_g must be in (0, 100] (g); got {range_g!r}")
        if noise_mode not in ("relative", "absolute"):
            raise ValueError(f"noise_mode must be 'relative' or 'absolute'; got {noise_mode!r}")
        self.noise_mode = noise_mode
        self.q1_noise = check_positive(q1_noise, "q1_noise", strict=False)
        if noise_mode == "relative" and self.q1_noise > 1:
            raise ValueError(
                f"q1_noise must be in [0, 1] (a fraction of |q1|) with noise_mode='relative'; got {q1_noise!r}"
            )
        h = check_positive(sample_time, "sample_time")
        if h > 0.1:
            raise ValueError(f"sample_time must be in (0, 0.1] s; got {sample_time!r}")
        self.sample_time = h
        if disturbance is not None:
            from .disturbances import Disturbance

            if not isinstance(disturbance, Disturbance):
                raise TypeError(f"disturbance must be a Disturbance or None, got {type(disturbance).__name__}")
        self.disturbance = disturbance
        if integrator not in ("leapfrog", "hold"):
            raise ValueError(f"integrator must be 'leapfrog' or 'hold'; got {integrator!r}")
        self.integrator = integrator
        self.accel_std = self.precision * self.range_g * STANDARD_GRAVITY
        self.noisy_q1 = bool(self.q1_noise > 0)
        self.noisy_accel = bool(self.accel_std > 0)
        self.n_noise = 2 + (1 if self.noisy_q1 else 0)
        self.model = None
        self._kin: dict[int, tuple] = {}

    @property
    def n_y(self) -> int:
        """n: the positions, q1 from the IMU.

        Raises
        ------
        ValueError
            Before the sensor is bound to a model.
        """
        if self.model is None:
            raise ValueError("IMUSensor does not know its robot yet: call bind(model) (a Simulator does) first")
        return self.model.n

    # -- helpers ------------------------------------------------------------------------
    def check_sample_time(self, h: float) -> None:
        """Raise ValueError unless the simulator's sample time ``h`` (s) equals :attr:`sample_time`.

        Parameters
        ----------
        h : float
            The simulator's sample time (s).

        Raises
        ------
        ValueError
            If ``h`` is not positive or differs from :attr:`sample_time`.
        """
        h = check_positive(h, "h")
        if not math.isclose(h, self.sample_time, rel_tol=1e-9, abs_tol=0.0):
            raise ValueError(
                f"IMUSensor.sample_time = {self.sample_time!r} s must equal the simulator's sample time h = {h!r} s "
                "(the sensor integrates its accelerations over sample_time at each call); "
                f"build the sensor with IMUSensor(..., sample_time={h!r})"
            )

    def _kinematics(self, model):
        entry = self._kin.get(id(model))
        if entry is None or entry[0] is not model:
            entry = self._kin[id(model)] = (model, _hip_kinematics(model))
        return entry[1]

    def hip_state(self, model, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """True hip position (m) and velocity (m/s) relative to the stance foot, each (2,).

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        q, dq : (n,) array_like
            State (rad, rad/s).

        Returns
        -------
        p, v : (2,) array
        """
        q = as_vector(q, "q", model.n)
        dq = as_vector(dq, "dq", model.n)
        p, v, _ = self._kinematics(model)(q, dq, np.zeros(model.n))
        return np.asarray(p, dtype=float).ravel(), np.asarray(v, dtype=float).ravel()

    def estimate_unactuated(self, model, s, q) -> float:
        """The unactuated angle (rad) reconstructed from a sensor state ``s`` and the encoders of ``q``.

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        s : (4,) array_like
            Sensor state (the hip position first).
        q : (n,) array_like
            Configuration (the actuated entries are used).

        Returns
        -------
        float
        """
        s = np.asarray(s, dtype=float).ravel()
        key = ("qu", id(model))
        fn = self._kin.get(key)
        if fn is None:
            ps, qs = ca.SX.sym("p", 2), ca.SX.sym("q", model.n)
            fn = self._kin[key] = ca.Function("unactuated_from_hip", [ps, qs], [unactuated_from_hip(model, ps, qs)])
        return float(fn(s[:2], np.asarray(q, dtype=float)))

    # -- Sensor interface -----------------------------------------------------------------
    def initial_state(self, model, q0, dq0) -> np.ndarray:
        """Sensor state at t = 0 from the true initial state: s0 = (p (2), v (2)).

        p, v: the hip position (m) and velocity (m/s) relative to the stance
        foot at t = 0. With the leapfrog integrator the velocity entries are
        the half-sample velocity v_{-1/2} = v(0) - (h/2) a(0), a(0) the hip
        acceleration under zero torque (the simulator holds no torque before
        its first sample) and ``disturbance`` at t = 0.

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        q0, dq0 : (n,) array_like
            The plant's initial state (rad, rad/s).

        Returns
        -------
        (4,) array
        """
        n = model.n
        q0 = as_vector(q0, "q0", n)
        dq0 = as_vector(dq0, "dq0", n)
        p, v = self.hip_state(model, q0, dq0)
        if self.integrator == "leapfrog":
            w = np.zeros(n)
            if self.disturbance is not None:
                w = _numeric(self.disturbance.generalized_force(model, 0.0, ca.DM(q0), ca.DM(dq0)))[:n]
            ddq = np.asarray(model.forward_dynamics(q0, dq0, np.zeros(model.n_u), w), dtype=float).ravel()
            a = np.asarray(self._kinematics(model)(q0, dq0, ddq)[2], dtype=float).ravel()
            v = v - 0.5 * self.sample_time * a
        return np.concatenate([p, v])

    def expressions(self, model, t, x, tau, s, noise, impact, offset) -> tuple:
        """The measurement with q1 reconstructed from the hip and the integrators one sample forward (steps 1-5).

        Parameters
        ----------
        model : HybridBipedModel
            The plant.
        t : CasADi scalar
            Sample time (s).
        x : CasADi (2n,)
            Plant state (q, dq).
        tau : CasADi (n_u,)
            Torque held during the last sample (N m).
        s : CasADi (n_state,)
            The sensor's state.
        noise : CasADi (n_noise,)
            Standard-normal draws of this sample.
        impact : CasADi scalar
            Contact flag (1 at the first sample after an impact).
        offset : CasADi (2n,)
            Deterministic measurement disturbance w_y and its rate dw_y/dt.

        Returns
        -------
        y : CasADi (n_y,)
            The measurement.
        s_next : CasADi (n_state,)
            The sensor's state at the next sample.
        """
        self.bind(model)
        n, u = model.n, model.unactuated
        q, dq = x[:n], x[n:]
        if self.disturbance is not None:
            w = self.disturbance.generalized_force(model, t, q, dq)[:n]
        else:
            w = ca.SX.zeros(n)
        ddq = model.casadi.forward_dynamics(q, dq, tau, w)
        _, _, a = self._kinematics(model)(q, dq, ddq)
        a_meas = a + self.accel_std * noise[0:2] if self.noisy_accel else a
        p, v = s[0:2], s[2:4]
        qu_hat = unactuated_from_hip(model, p, q)
        if self.noisy_q1:
            std = self.q1_noise * ca.fabs(qu_hat) if self.noise_mode == "relative" else self.q1_noise
            qu_hat = qu_hat + std * noise[2]
        y = ca.vertcat(*[qu_hat if i == u else q[i] for i in range(n)]) + offset[:n]
        h = self.sample_time
        if self.integrator == "leapfrog":
            v_next = v + h * a_meas
            s_next = ca.vertcat(p + h * v_next, v_next)
        else:
            s_next = ca.vertcat(p + h * v + (0.5 * h * h) * a_meas, v + h * a_meas)
        return y, s_next

    def on_impact(self, model, s, x_minus, x_plus, dt_after: float | None = None) -> np.ndarray:
        """Move the sensor state to the new stance foot and add the impulsive velocity change.

        * Position: the new stance foot is the old swing foot. Its position
          relative to the old stance foot is estimated from the kinematics with
          the sensor's own q1 estimate, q1_est = atan2(p) - q2/2 with the
          encoders q2..q5 of ``x_minus`` (the true q1 is not available to the
          robot): p <- p - swing_foot(q1_est, q2, ..., q5).
        * Velocity: v <- v + (v_hip(x_plus) - v_hip(x_minus)), the true jump
          of the hip velocity (each relative to the foot on the ground, which
          is at rest, so it is the jump of the absolute velocity). With the
          leapfrog integrator v is a half-sample velocity; the jump is added
          to it all the same.

        Not corrected: over the part of the sample after the impact the
        integrator used the pre-impact acceleration (an O(h) velocity error
        dt_after * (a+ - a-), which the sensor cannot know without the new
        torque), and ``disturbance.impact`` changes are seen only through
        ``x_plus``.

        Parameters
        ----------
        model : PlanarBiped
        s : array_like (4,)
            Sensor state (p, v) for the first sample after the impact.
        x_minus, x_plus : array_like (2n,)
            Plant state just before and just after the impact (relabeled).
        dt_after : float, optional
            Time (s) from the impact to the sample ``s`` refers to, in
            [0, sample_time]. If given, ``p`` is first brought back to the
            impact instant (p - dt_after v), changed there, and carried
            forward with the post-impact velocity; without it the estimate
            at the next sample is combined with the encoders at the impact,
            an error of order dt_after * (hip speed) (below a millimetre at 1 ms).

        Returns
        -------
        ndarray (4,)
            The new sensor state.
        """
        n = model.n
        s = as_vector(s, "s", 4)
        x_minus = as_vector(x_minus, "x_minus", 2 * n)
        x_plus = as_vector(x_plus, "x_plus", 2 * n)
        delta = 0.0
        if dt_after is not None:
            delta = check_positive(dt_after, "dt_after", strict=False)
            if delta > self.sample_time * (1 + 1e-9):
                raise ValueError(f"dt_after must be in [0, sample_time = {self.sample_time}] s; got {dt_after!r}")
        p, v = s[:2].copy(), s[2:].copy()
        p_hit = p - delta * v
        q_m = x_minus[:n]
        q_est = q_m.copy()
        q_est[model.unactuated] = self.estimate_unactuated(model, p_hit, q_m)
        foot = np.asarray(model.casadi.swing_foot(q_est), dtype=float).ravel()
        _, v_minus = self.hip_state(model, q_m, x_minus[n:])
        _, v_plus = self.hip_state(model, x_plus[:n], x_plus[n:])
        v_new = v + (v_plus - v_minus)
        p_new = p_hit - foot + delta * v_new
        return np.concatenate([p_new, v_new])
