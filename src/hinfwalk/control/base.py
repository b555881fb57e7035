"""The sampled-data controller interface, and the simplest controllers.

A controller runs at sample instants t_k = k h. At each sample it receives
the sensor's measurement ``y`` and a contact flag (1 if the swing foot struck
the ground since the previous sample, 0 otherwise: the foot-contact switch),
updates its internal state ``z`` and returns the joint torques (n_u,), held
constant until the next sample (zero-order hold).

A controller gives this update in one or both of two forms:

* :meth:`Controller.casadi_update`, a CasADi function
  ``(t, h, y, impact, z) -> (torque, z_next)`` (or ``(torque, z_next,
  diagnostics)`` when :attr:`Controller.diagnostic_names` is not empty:
  per-sample figures the simulator logs, such as how much the contact-aware
  torque changed the command); the simulator then compiles a
  whole sample (sensor, controller, plant integration, event and fall checks)
  into one C function and runs many samples per Python call;
* :meth:`Controller.update`, plain Python with NumPy arrays (any user code);
  the simulator then calls it once per sample.

For the idealized closed loop of the theory (``mode="continuous"`` in the
simulator: feedback evaluated continuously, impact known at once), a
controller also gives :meth:`Controller.casadi_continuous`
``(t, y, z) -> (torque, dz/dt)`` and :meth:`Controller.casadi_jump`
``z -> z+`` or ``(z, y+) -> z+`` (``y+``: the measurement just after the
impact, for controllers that reset a reference from it).
"""

from __future__ import annotations

from abc import ABC

import casadi as ca
import numpy as np

from .._validation import as_vector
from .contact import ContactLimits, shape_torque

__all__ = ["Controller", "ZeroTorque", "ConstantTorque", "JointPD", "check_controller_class"]


def check_controller_class(cls: type) -> type:
    """Raise if ``cls`` does not implement the controller interface (a sample update in either form).

    Called for every subclass of :class:`Controller` when it is defined
    (unless it is declared ``abstract=True``) and by
    :func:`~hinfwalk.control.registry.register_controller`.

    Parameters
    ----------
    cls : type
        The class to check.

    Returns
    -------
    type
        ``cls``.

    Raises
    ------
    TypeError
        If ``cls`` is not a :class:`Controller`, or overrides neither
        :meth:`Controller.casadi_update` nor :meth:`Controller.update`.
    """
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise TypeError(f"a controller class must subclass hinfwalk.control.Controller; got {cls!r}")
    if cls.casadi_update is Controller.casadi_update and cls.update is Controller.update:
        raise TypeError(
            f"controller class {cls.__name__} implements neither casadi_update() (a CasADi function of one sample) nor "
            "update() (plain Python): a controller must give its sample update in one of the two forms"
        )
    return cls


class Controller(ABC):  # noqa: B024 (the update is required by __init_subclass__: one of two methods, not abstract)
    """Base class of sampled-data controllers (see the module docstring).

    What a subclass must do: give the sample update as :meth:`casadi_update`
    (compiled with the simulator's sample) or as :meth:`update` (plain
    Python), and set :attr:`n_state`, :attr:`measures_velocities`,
    :attr:`name`. A class that defines neither update is refused when it is
    defined (``class Mine(Controller)`` raises TypeError), unless it declares
    itself an intermediate base: ``class Base(Controller, abstract=True)``.
    A controller is a design: it holds no run-time data (the initial estimate
    of an observer is an argument of :meth:`initial_state`, given by the run).

    Attributes
    ----------
    n_state : int
        Dimension of the internal state ``z`` (0 for a static feedback).
    measures_velocities : bool
        True if the controller needs joint velocities in its measurement
        (``y = (q, dq)``, 2n entries); false if it uses joint positions only
        (``y = q``, n entries).
    name : str
        Short label used in results and figures.
    diagnostic_names : tuple of str
        Names of the per-sample diagnostics :meth:`casadi_update` returns as
        a third output (empty: none).
    contact : ContactLimits or None
        Limits of the contact-aware torque :meth:`shape` applies (None: no QP).
    torque_limit : float or None
        Motor limit (N m) :meth:`shape` applies (None: none).
    """

    n_state: int = 0
    measures_velocities: bool = True
    name: str = "controller"
    diagnostic_names: tuple = ()
    contact: ContactLimits | None = None
    torque_limit: float | None = None

    def __init_subclass__(cls, abstract: bool = False, **kwargs):
        super().__init_subclass__(**kwargs)
        if not abstract:
            check_controller_class(cls)

    def bind(self, model) -> "Controller":
        """Make the controller ready for ``model`` (the simulator calls this; default: nothing to do).

        Parameters
        ----------
        model : HybridBipedModel
            The robot the controller will run on.

        Returns
        -------
        Controller
            The controller itself.
        """
        return self

    def shape(self, q, dq, tau_cmd, w_e=None):
        """The applied torque from the law's command: the one place every controller shapes its torque.

        The contact-aware QP with :attr:`contact` (its box the smaller of
        ``contact.torque_max`` and :attr:`torque_limit`), else saturation at
        :attr:`torque_limit`, else the command as it is
        (:func:`~hinfwalk.control.contact.shape_torque`).

        Parameters
        ----------
        q, dq : CasADi (n,)
            The state the controller acts on (measured or estimated; rad, rad/s).
        tau_cmd : CasADi (n_u,)
            The law's command (N m).
        w_e : CasADi (n,), optional
            An estimated external generalized force (N m) the QP's ground-force prediction includes.

        Returns
        -------
        tau : CasADi (n_u,)
            The applied torque (N m).
        diagnostics : CasADi
            The QP's diagnostics (``CONTACT_DIAGNOSTICS``; empty without :attr:`contact`).
        """
        return shape_torque(self.model, q, dq, tau_cmd, contact=self.contact, torque_limit=self.torque_limit, w_e=w_e)

    @property
    def state_labels(self) -> tuple:
        """Names of the entries of the internal state z (n_state of them)."""
        return tuple(f"z{i}" for i in range(int(self.n_state)))

    def nominal_state(self, theta: float) -> np.ndarray:
        """The internal state on the nominal orbit at phase ``theta`` (default: zeros).

        Parameters
        ----------
        theta : float
            Phase (rad).

        Returns
        -------
        (n_state,) array
        """
        return np.zeros(int(self.n_state))

    def initial_state(self, t0: float, y0: np.ndarray, estimate: np.ndarray | None = None) -> np.ndarray:
        """Internal state at the first sample, from the first measurement.

        Parameters
        ----------
        t0 : float
            Time of the first sample (s).
        y0 : array (n_y,)
            The first measurement.
        estimate : array (2n,), optional
            An observer-based controller's initial state estimate (rad, rad/s) for this run
            (default: the one it was built with, the nominal post-impact state); the other
            controllers ignore it.

        Returns
        -------
        array (n_state,)
        """
        return np.zeros(self.n_state)

    def casadi_update(self) -> ca.Function | None:
        """CasADi function ``(t, h, y, impact, z) -> (torque(n_u), z_next)``, or None."""
        return None

    def casadi_continuous(self) -> ca.Function | None:
        """Continuous-time form ``(t, y, z) -> (torque(n_u), dz/dt)`` for ``mode="continuous"``, or None."""
        return None

    def casadi_sample_reset(self) -> ca.Function | None:
        """Optional ``z -> z+`` that the simulator applies at the first sample after an impact.

        A controller whose internal state must be reset when it learns of an
        impact (an observer's estimate, through the impact map) can give the
        reset here instead of inside :meth:`casadi_update`: the simulator then
        evaluates it only at that sample, not at every sample of a compiled
        chunk. :meth:`casadi_update` still receives the contact flag (= 1) but
        must not reset again.
        """
        return None

    def casadi_jump(self) -> ca.Function | None:
        """Reset ``z -> z+`` (or ``(z, y+) -> z+``) applied at the impact instant in ``mode="continuous"`` (None:
        unchanged).
        """
        return None

    def update(self, t: float, h: float, y: np.ndarray, impact: bool, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sample: returns ``(torque (n_u,), z_next (n_state,))``.

        The default evaluates :meth:`casadi_update`; pure-Python controllers override this.

        Parameters
        ----------
        t : float
            Sample time (s).
        h : float
            Sample period (s).
        y : array
            Measurement: ``(q, dq)`` (2n entries, rad and rad/s) if :attr:`measures_velocities`, else ``q``.
        impact : bool
            True at the first sample after a swing-foot strike (the contact switch).
        z : (n_state,) array
            Internal state at this sample.

        Returns
        -------
        torque : (n_u,) array
            Joint torques (N m), held until the next sample.
        z_next : (n_state,) array
            Internal state at the next sample.

        Raises
        ------
        NotImplementedError
            If the class defines neither this method nor :meth:`casadi_update`.
        """
        fn = self.casadi_update()
        if fn is None:
            raise NotImplementedError(f"{type(self).__name__} defines neither update() nor casadi_update()")
        out = fn(t, h, y, float(impact), z)
        return np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()

    def on_sample_log(self, z: np.ndarray) -> np.ndarray:
        """What the simulator records of the internal state (default: all of it).

        Parameters
        ----------
        z : (n_state,) array
            Internal state at a sample.

        Returns
        -------
        array
        """
        return z


def _sym_inputs(n_y: int, n_z: int):
    t = ca.SX.sym("t")
    h = ca.SX.sym("h")
    y = ca.SX.sym("y", n_y)
    impact = ca.SX.sym("impact")
    z = ca.SX.sym("z", n_z)
    return t, h, y, impact, z


class _ModelFree(Controller, abstract=True):
    """A static controller that needs only the model's sizes: given at construction or by :meth:`bind`."""

    def __init__(self, model=None):
        self.model = model

    def bind(self, model) -> "Controller":
        """Take the sizes from ``model`` (the simulator calls this); returns self."""
        if self.model is None:
            self.model = model
        return self

    def _sizes(self):
        if self.model is None:
            raise ValueError(
                f"controller {self.name!r} does not know its robot yet: pass model= or "
                "call bind(model) (a Simulator does) before asking for its CasADi form"
            )
        return self.model.n, self.model.n_u

    def casadi_continuous(self) -> ca.Function:
        return _continuous_from_update(self)


class ZeroTorque(_ModelFree):
    """No actuation at all (a passive robot).

    Parameters
    ----------
    model : HybridBipedModel, optional
        The robot (its sizes); default: given later by :meth:`bind`.
    """

    name = "zero"

    def casadi_update(self) -> ca.Function:
        """The sample update ``(t, h, y, impact, z) -> (torque = 0 (n_u,), z)``.

        Returns
        -------
        casadi.Function

        Raises
        ------
        ValueError
            If the controller does not know its robot yet (no ``model``, not bound).
        """
        n, nu = self._sizes()
        t, h, y, impact, z = _sym_inputs(2 * n, 0)
        return ca.Function(
            "zero_torque",
            [t, h, y, impact, z],
            [ca.DM.zeros(nu), z],
            ["t", "h", "y", "impact", "z"],
            ["torque", "z_next"],
        )


class ConstantTorque(_ModelFree):
    """A constant torque vector (N m, one per actuated joint), e.g. for testing the zero-order hold.

    Parameters
    ----------
    torque : (n_u,) array_like
        The torque (N m), one entry per actuated joint.
    model : HybridBipedModel, optional
        The robot (its sizes); default: given later by :meth:`bind`.
    """

    name = "constant"

    def __init__(self, torque, model=None):
        super().__init__(model)
        self.torque = as_vector(torque, "torque", len(np.atleast_1d(torque)))

    def casadi_update(self) -> ca.Function:
        """The sample update ``(t, h, y, impact, z) -> (torque, z)`` with the constant torque.

        Returns
        -------
        casadi.Function

        Raises
        ------
        ValueError
            If the controller does not know its robot yet, or ``torque`` has not one entry per actuated joint.
        """
        n, nu = self._sizes()
        if len(self.torque) != nu:
            raise ValueError(f"torque must have one entry per actuated joint ({nu}); got {len(self.torque)}")
        t, h, y, impact, z = _sym_inputs(2 * n, 0)
        tau = ca.DM(self.torque)
        return ca.Function(
            "constant_torque", [t, h, y, impact, z], [tau, z], ["t", "h", "y", "impact", "z"], ["torque", "z_next"]
        )


def _continuous_from_update(ctrl: Controller) -> ca.Function:
    """Continuous form of a static (stateless) CasADi controller."""
    fn = ctrl.casadi_update()
    t, y, z = ca.SX.sym("t"), ca.SX.sym("y", fn.size1_in(2)), ca.SX.sym("z", 0)
    tau, _ = fn(t, 0.0, y, 0.0, z)
    return ca.Function(f"{fn.name()}_continuous", [t, y, z], [tau, z], ["t", "y", "z"], ["torque", "dz"])


class JointPD(_ModelFree):
    """Independent PD loops holding the actuated joints at a set point.

    ``torque = Kp (q_a,ref - q_a) - Kd dq_a`` with scalar or (n_u,) gains.
    Used for the standing demo; it does not walk.

    Parameters
    ----------
    q_ref : (n_u,) array_like
        Set point of the actuated joints (rad).
    kp : float or (n_u,) array_like
        Proportional gain (N m/rad).
    kd : float or (n_u,) array_like
        Derivative gain (N m s/rad).
    model : HybridBipedModel, optional
        The robot (its sizes and actuated coordinates); default: given later by :meth:`bind`.
    """

    name = "joint_pd"

    def __init__(self, q_ref, kp=200.0, kd=20.0, model=None):
        super().__init__(model)
        self.q_ref = as_vector(q_ref, "q_ref", len(np.atleast_1d(q_ref)))
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), self.q_ref.shape).copy()
        self.kd = np.broadcast_to(np.asarray(kd, dtype=float), self.q_ref.shape).copy()

    def casadi_update(self) -> ca.Function:
        """The sample update ``(t, h, y, impact, z) -> (torque, z)`` of the PD loops (``y = (q, dq)``).

        Returns
        -------
        casadi.Function

        Raises
        ------
        ValueError
            If the controller does not know its robot yet, or ``q_ref`` has not one entry per actuated joint.
        """
        n, nu = self._sizes()
        if len(self.q_ref) != nu:
            raise ValueError(f"q_ref must have one entry per actuated joint ({nu}); got {len(self.q_ref)}")
        t, h, y, impact, z = _sym_inputs(2 * n, 0)
        act = [int(i) for i in self.model.actuated]
        qa = ca.vertcat(*[y[i] for i in act])
        dqa = ca.vertcat(*[y[n + i] for i in act])
        tau = ca.DM(self.kp) * (ca.DM(self.q_ref) - qa) - ca.DM(self.kd) * dqa
        return ca.Function(
            "joint_pd", [t, h, y, impact, z], [tau, z], ["t", "h", "y", "impact", "z"], ["torque", "z_next"]
        )
