"""Hybrid simulator of a biped under sampled-data control.

How one run proceeds
--------------------
* The controller runs at t_k = k h (``sample_time`` h, 1 ms by default) and
  its torque is held constant until the next sample (zero-order hold). It
  sees only what its sensor gives it, and learns of an impact only at the
  first sample after it (the contact flag).
* Between samples the swing phase is integrated with Dormand-Prince 5(4)
  substeps of at most ``max_substep`` (1 ms). The embedded error estimate,
  scaled by ``atol + rtol |x|`` (both 1e-9 by default), must stay <= 1: a
  sample that fails is integrated again with 2, 4, ... times more substeps.
* The impact is located inside the sample where the swing foot's ground
  clearance changes sign (ahead of the model's ``strike_min_x``), by a
  safeguarded Newton iteration on the integrated flow, to ``event_tol``
  (1e-11 s by default; the iteration is compiled with the chunk, the Python
  loop taking over where it needs more evaluations or a refined flow); the
  impact map is applied there and the rest of the sample is integrated with
  the held torque (relabeled by the model's ``torque_relabel``: the motors
  keep pushing the same physical joints).
* Falls end the run with a reason instead of an exception: hip below a bound,
  one of the model's ``fall_points`` (RABBIT: the knees and the top of the
  torso) touching the ground, the stance-foot force pulling (F_y <= 0) or
  leaving the friction cone, the swing foot striking the ground at or behind
  ``strike_min_x`` (for a model with ``scuffing = "fall"``; with
  ``"ignored"`` the swing foot passes through the ground there, as the
  straight-legged walkers of the literature do), an impact impulse outside
  the friction cone or without lift-off, a step that never ends.

Every size (n coordinates, n_u torques, the fall points) and every convention
(phase row, torque relabeling) is read from the model
(:class:`hinfwalk.model.HybridBipedModel`).

Speed
-----
When the controller and the sensor provide CasADi forms, one whole sample
(sensor, controller and observer update, plant integration, event and fall
quantities) is one CasADi function; ``chunk`` samples are chained with
``mapaccum`` and compiled to C once (cached on disk), so Python runs once
per ``chunk`` samples, not once per integration step. A Python controller
(``update`` only) is called once per sample instead.

Magnitudes are run-time parameters: the compiled code takes the
disturbance's and the sensor's magnitudes (a force in N, a noise level, a
bias) as an input vector, so :meth:`Simulator.run` accepts another
disturbance or sensor of the same structure (same types and settings,
other magnitudes) without generating code again. :meth:`Simulator.run_batch`
advances many runs (initial states, magnitudes, seeds) in lockstep, one
compiled call per chunk for all of them (CasADi ``map``), so the Python cost
per sample is shared.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict, dataclass
from typing import Callable

import casadi as ca
import numpy as np

from .._casadi import FastFunction, compile_functions, load_compiled
from .._validation import as_vector, check_positive
from ..control.base import Controller
from ..model.interface import HybridBipedModel
from .disturbances import Disturbance, NoDisturbance
from .integrators import dopri5_step, integrate_fixed
from .loop import Engine, ImpactLog, SectionLog
from .loop import estimate_keyword as _estimate
from .result import SimResult
from .sensors import JointSensor, Sensor
from .terrain import FlatGround, Terrain

__all__ = ["SimOptions", "Simulator", "simulate", "integrate_swing", "offset_expr_at"]


#: Longest sample (in plant substeps) compiled to C; longer ones run in CasADi's VM.
COMPILE_MAX_SUBSTEPS = 10
#: Flow evaluations of the compiled event locator after the first (over the whole interval): the Python loop
#: needs one to two Newton updates and a last evaluation at the converged time for RABBIT's impacts and section
#: crossings (160 of 160 in 10-step walks of every controller); beyond, the Python loop takes over.
LOCATE_EVALUATIONS = 4

#: Version of :meth:`Simulator._chunk_key`'s scheme (a change of what it covers starts new keys).
_CHUNK_KEY_VERSION = "simulator-chunk-2"  # 2: the event library holds the compiled locators


@dataclass(frozen=True)
class SimOptions:
    """Numerical settings of the simulator.

    Attributes
    ----------
    rtol, atol : float
        Tolerances of the Dormand-Prince error estimate on x = (q, dq).
    max_substep : float
        Longest plant integration substep (s).
    max_refine : int
        A sample failing the tolerance is redone with up to 2**max_refine times more substeps.
    event_tol : float
        Tolerance (s) on the impact time.
    chunk : int
        Samples per compiled call.
    hip_min : float or None
        Fall if the hip drops below this height (m); default half the model's leg length.
    max_step_time : float
        Fall if a step lasts longer than this (s).
    check_friction : bool
        Fall if the stance force leaves the friction cone.
    compile : bool
        Generate and compile C code for the sample function (else the CasADi VM).
        Samples of more than ``COMPILE_MAX_SUBSTEPS`` (10) plant substeps
        always run in the VM (their C code would take minutes to compile).
    section : float or None
        Record the exact crossings of the Poincaré section theta = ``section``
        (decreasing theta), located like impacts; None to skip.
    contact : {"unilateral", "pinned"}
        ``"unilateral"`` (default): the stance foot only pushes and only
        within the friction cone; a pulling or slipping stance foot and an
        impact impulse outside the cone (or without lift-off) end the run as
        a fall. ``"pinned"``: the idealization most simulation papers make,
        a stance foot that never leaves the ground; the forces are still
        computed and logged and every violation is counted in
        ``meta["contact_violations"]``, but none is a fall.
    friction_coefficient : float or None
        Ground friction coefficient mu of the checks; None: the model's.
    """

    rtol: float = 1e-9
    atol: float = 1e-9
    max_substep: float = 1e-3
    max_refine: int = 8
    event_tol: float = 1e-11
    chunk: int = 64
    hip_min: float | None = None
    max_step_time: float = 2.0
    check_friction: bool = True
    compile: bool = True
    section: float | None = math.pi / 2
    contact: str = "unilateral"
    friction_coefficient: float | None = None

    def __post_init__(self):
        if self.contact not in ("unilateral", "pinned"):
            raise ValueError(f"options.contact must be 'unilateral' or 'pinned'; got {self.contact!r}")
        if self.friction_coefficient is not None:
            mu = self.friction_coefficient
            if not (isinstance(mu, (int, float)) and math.isfinite(mu) and 0 < mu <= 10):
                raise ValueError(f"options.friction_coefficient must be in (0, 10]; got {mu!r}")
        check_positive(self.rtol, "options.rtol")
        check_positive(self.atol, "options.atol")
        check_positive(self.max_substep, "options.max_substep")
        check_positive(self.event_tol, "options.event_tol")
        check_positive(self.max_step_time, "options.max_step_time")
        if int(self.chunk) != self.chunk or not 1 <= self.chunk <= 100000:
            raise ValueError(f"options.chunk must be an integer in [1, 100000]; got {self.chunk!r}")
        if int(self.max_refine) != self.max_refine or not 0 <= self.max_refine <= 16:
            raise ValueError(f"options.max_refine must be an integer in [0, 16]; got {self.max_refine!r}")
        if self.hip_min is not None:
            check_positive(self.hip_min, "options.hip_min", strict=False)


@dataclass(frozen=True)
class _Layout:
    """Where each quantity sits in the packed sample state ``acc`` and in a sample's outputs.

    acc = [t | x (2n) | torque held (n_u) | controller state (n_z) | sensor state (n_s)];
    out = [torque (n_u) | ground force (2) | error estimate (1) | quantities (n_q) | y (n_y) | diagnostics (n_d)
           | attention (1)],
    quantities = [swing-foot clearance, swing-foot x, hip height, clearance of each fall point, theta].
    """

    n: int
    n_u: int
    n_z: int
    n_s: int
    n_y: int
    n_d: int
    n_fall: int

    @property
    def x(self) -> slice:
        return slice(1, 1 + 2 * self.n)

    @property
    def tau(self) -> slice:
        return slice(1 + 2 * self.n, 1 + 2 * self.n + self.n_u)

    @property
    def z(self) -> slice:
        a = 1 + 2 * self.n + self.n_u
        return slice(a, a + self.n_z)

    @property
    def s(self) -> slice:
        a = 1 + 2 * self.n + self.n_u + self.n_z
        return slice(a, a + self.n_s)

    @property
    def n_acc(self) -> int:
        return 1 + 2 * self.n + self.n_u + self.n_z + self.n_s

    # outputs
    @property
    def out_tau(self) -> slice:
        return slice(0, self.n_u)

    @property
    def out_grf(self) -> slice:
        return slice(self.n_u, self.n_u + 2)

    @property
    def out_err(self) -> int:
        return self.n_u + 2

    @property
    def n_q(self) -> int:
        return 4 + self.n_fall

    @property
    def out_quant(self) -> slice:
        return slice(self.n_u + 3, self.n_u + 3 + self.n_q)

    @property
    def out_y(self) -> slice:
        a = self.n_u + 3 + self.n_q
        return slice(a, a + self.n_y)

    @property
    def out_diag(self) -> slice:
        a = self.n_u + 3 + self.n_q + self.n_y
        return slice(a, a + self.n_d)

    @property
    def out_attention(self) -> int:
        """1 if the sample may need Python (a conservative superset of the tests of ``Simulator._accept``), else 0."""
        return self.n_u + 3 + self.n_q + self.n_y + self.n_d

    @property
    def n_out(self) -> int:
        return self.n_u + 3 + self.n_q + self.n_y + self.n_d + 1

    # indices inside the quantities
    CLEARANCE = 0
    SWING_X = 1
    HIP = 2
    FALL0 = 3

    @property
    def THETA(self) -> int:  # noqa: N802 (a constant of the layout)
        return 3 + self.n_fall


def offset_expr_at(disturbance: Disturbance, t, n: int):
    """The measurement offset at the symbol ``t`` (2n,): w_y(t) on the positions and its rate dw_y/dt.

    A sensor that also reports velocities adds the rate to them (velocities
    derived from disturbed encoder readings carry the disturbance's derivative).

    Parameters
    ----------
    disturbance : Disturbance
        The disturbance (its ``measurement_offset``).
    t : CasADi scalar or float
        Time (s); the rate is zero unless ``t`` is a symbol.
    n : int
        Number of generalized coordinates.

    Returns
    -------
    CasADi (2n,)
    """
    w = ca.densify(ca.reshape(disturbance.measurement_offset(t, n), n, 1))
    rate = ca.densify(ca.jacobian(w, t)) if isinstance(t, (ca.SX, ca.MX)) and t.is_symbolic() else ca.DM.zeros(n, 1)
    return ca.vertcat(w, rate)


def _fall_point_label(name: str) -> str:
    """``"stance_knee"`` -> ``"stance knee"``, ``"torso_top"`` -> ``"torso"``."""
    for suffix in ("_top", "_end", "_tip"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return name.replace("_", " ")


class Simulator(Engine):
    """A biped, a controller and their environment, built once and run many times.

    Parameters
    ----------
    model : HybridBipedModel
        The plant (any planar biped, e.g. :func:`hinfwalk.model.load`).
    controller : Controller
        The controller.
    sample_time : float
        Controller sample time h (s), in (0, 0.1]. In ``continuous`` mode it
        is only the interval at which the run is recorded.
    sensor : Sensor, optional
        Default: joint encoders giving q (and dq if the controller needs them).
    disturbance : Disturbance, optional
        External forces, measurement offsets, impact-map errors. Default none.
        Its magnitudes are run-time parameters (module docstring).
    terrain : Terrain, optional
        Slope per step. Default flat ground.
    options : SimOptions, optional
        Numerical settings.
    mode : {"sampled", "continuous"}
        ``"sampled"`` (default): zero-order hold at ``sample_time``, the
        controller learns of an impact at its next sample. ``"continuous"``:
        the controller's continuous-time form (``casadi_continuous``) is
        evaluated inside the integrator and its state is reset (``casadi_jump``)
        at the impact instant: the idealized closed loop of the theory, used
        for Poincaré-map certificates. Needs a noise-free, stateless sensor.

    Notes
    -----
    :meth:`run` and :meth:`run_batch` are the shared loop of
    :class:`~hinfwalk.sim.loop.Engine`; this engine advances a run by a chunk
    of ``options.chunk`` samples per compiled call (all the runs of a batch in
    one call). Its per-run options of :meth:`run`: ``stop_after_sections``
    (end the run, as completed, at this many crossings of the Poincaré section
    ``options.section``: Poincaré maps), ``disturbance`` and ``sensor`` (one of
    the simulator's structure with other magnitudes, see :meth:`accepts`: no
    code is generated again).
    """

    engine_name = "rigid"
    lockstep = True

    def __init__(
        self,
        model: HybridBipedModel,
        controller: Controller,
        *,
        sample_time: float = 1e-3,
        sensor: Sensor | None = None,
        disturbance: Disturbance | None = None,
        terrain: Terrain | None = None,
        options: SimOptions | None = None,
        mode: str = "sampled",
    ):
        if not isinstance(model, HybridBipedModel):
            raise TypeError(
                "model must be a hinfwalk.model.HybridBipedModel (e.g. "
                f"hinfwalk.model.load('rabbit')), got {type(model).__name__}"
            )
        if not isinstance(controller, Controller):
            raise TypeError(f"controller must be a hinfwalk.control.Controller, got {type(controller).__name__}")
        h = check_positive(sample_time, "sample_time")
        if h > 0.1:
            raise ValueError(f"sample_time must be in (0, 0.1] s; got {sample_time!r}")
        if mode not in ("sampled", "continuous"):
            raise ValueError(f"mode must be 'sampled' or 'continuous'; got {mode!r}")
        if sensor is not None and not isinstance(sensor, Sensor):
            raise TypeError(f"sensor must be a hinfwalk.sim.Sensor or None, got {type(sensor).__name__}")
        if disturbance is not None and not isinstance(disturbance, Disturbance):
            raise TypeError(f"disturbance must be a hinfwalk.sim.Disturbance or None, got {type(disturbance).__name__}")
        if terrain is not None and not isinstance(terrain, Terrain):
            raise TypeError(f"terrain must be a hinfwalk.sim.Terrain or None, got {type(terrain).__name__}")
        self.model = model
        self.controller = controller.bind(model)
        self.h = h
        self.mode = mode
        self.sensor = (sensor if sensor is not None else JointSensor(velocities=controller.measures_velocities)).bind(
            model
        )
        if self.sensor.measures_velocities != controller.measures_velocities:
            raise ValueError(
                f"sensor gives {'q, dq' if self.sensor.measures_velocities else 'q only'} but controller "
                f"{controller.name!r} expects {'q, dq' if controller.measures_velocities else 'q only'}"
            )
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self.terrain = terrain if terrain is not None else FlatGround()
        self.options = options if options is not None else SimOptions()
        check = getattr(self.sensor, "check_sample_time", None)
        if check is not None:
            check(h)
        self.n = int(model.n)
        self.n_u = int(model.n_u)
        self.phase_row = np.asarray(model.phase_row, dtype=float)
        self.torque_relabel = np.asarray(model.torque_relabel, dtype=float)
        self.fall_points = tuple(model.fall_points)
        self.scuffing = str(getattr(model, "scuffing", "fall"))
        self.strike_min_x = float(getattr(model, "strike_min_x", 0.0))
        self.hip_min = self.options.hip_min if self.options.hip_min is not None else 0.5 * float(model.leg_length)
        self.mu = float(
            self.options.friction_coefficient
            if self.options.friction_coefficient is not None
            else model.friction_coefficient
        )
        self.pinned = self.options.contact == "pinned"
        limits = getattr(controller, "contact", None)
        if limits is not None and hasattr(limits, "check_ground"):
            limits.check_ground(self.mu)
        self.n_sub = max(1, math.ceil(h / self.options.max_substep - 1e-12))
        self.n_z = int(controller.n_state)
        self.n_s = int(self.sensor.n_state)
        self.n_noise = int(self.sensor.n_noise)
        self.continuous = mode == "continuous"
        self.diagnostic_names = tuple(controller.diagnostic_names) if not self.continuous else ()
        self.n_diag = len(self.diagnostic_names)
        if self.continuous:
            if self.n_noise or self.n_s:
                raise ValueError("mode='continuous' needs a noise-free sensor without internal state")
            if controller.casadi_continuous() is None:
                raise ValueError(f"controller {controller.name!r} has no continuous-time form (casadi_continuous)")
        self.layout = _Layout(
            self.n, self.n_u, self.n_z, self.n_s, int(self.sensor.n_y), self.n_diag, len(self.fall_points)
        )
        self.n_acc = self.layout.n_acc
        self.n_X = 2 * self.n + (self.n_z if self.continuous else 0)  # integrated state
        self.n_p_dist = int(self.disturbance.n_parameters)
        self.n_p = self.n_p_dist + int(self.sensor.n_parameters)
        self._structure = self._structure_of(self.disturbance, self.sensor)
        self._plant_cache: dict[int, FastFunction] = {}
        self._batch_cache: dict[int, FastFunction] = {}
        self._build()

    # -- run-time parameters ---------------------------------------------------------------
    def _structure_of(self, disturbance: Disturbance, sensor: Sensor) -> tuple:
        return (disturbance.structure(), sensor.structure(shared_disturbance=disturbance))

    def _parameters(self, disturbance: Disturbance, sensor: Sensor) -> np.ndarray:
        return np.concatenate([disturbance.parameter_values(), sensor.parameter_values()]).astype(float)

    def _candidate(self, disturbance, sensor) -> tuple[Disturbance, Sensor]:
        d = self.disturbance if disturbance is None else disturbance
        s = self.sensor if sensor is None else sensor
        if not isinstance(d, Disturbance):
            raise TypeError(f"disturbance must be a hinfwalk.sim.Disturbance, got {type(d).__name__}")
        if not isinstance(s, Sensor):
            raise TypeError(f"sensor must be a hinfwalk.sim.Sensor, got {type(s).__name__}")
        if disturbance is not None and sensor is None and getattr(s, "disturbance", None) is self.disturbance:
            s = copy.copy(s)  # the sensor's model of the accelerations follows the run's disturbance
            s.disturbance = d
        return d, s

    def accepts(self, disturbance: Disturbance | None = None, sensor: Sensor | None = None) -> bool:
        """True if this simulator can run ``disturbance``/``sensor`` without new code (same structure,
        other magnitudes).

        Parameters
        ----------
        disturbance : Disturbance, optional
            A candidate disturbance; None: the simulator's own.
        sensor : Sensor, optional
            A candidate sensor; None: the simulator's own.

        Returns
        -------
        bool
        """
        d, s = self._candidate(disturbance, sensor)
        return s.measures_velocities == self.sensor.measures_velocities and self._structure_of(d, s) == self._structure

    def _resolve(self, disturbance, sensor) -> tuple[Disturbance, Sensor]:
        """The disturbance and sensor of one run (the built ones unless replaced), checked against the code."""
        d, s = self._candidate(disturbance, sensor)
        if (d is not self.disturbance or s is not self.sensor) and not self.accepts(d, s):
            raise ValueError(
                "this Simulator was built for another disturbance/sensor structure: "
                "only magnitudes may change between runs "
                f"(built: {self._structure}; given: {self._structure_of(d, s)}); build a new Simulator"
            )
        s.bind(self.model)
        return d, s

    # -- symbolic pieces ------------------------------------------------------------------
    def _symbolic_parts(self, p):
        """The disturbance and the sensor with their magnitudes replaced by the symbols ``p``."""
        dist = self.disturbance.symbolic(p[: self.n_p_dist])
        sensor = self.sensor.symbolic(p[self.n_p_dist :])
        if getattr(sensor, "disturbance", None) is self.disturbance:
            sensor.disturbance = dist
        return dist, sensor

    def _rhs(self, dist, sensor):
        """Right-hand side ``f(t, X, tau)`` of the integrated state."""
        m, n = self.model, self.n

        def plant(t, x, tau):
            q, dq = x[:n], x[n:]
            w_e = dist.generalized_force(m, t, q, dq)
            ddq = m.casadi.forward_dynamics(q, dq, tau, w_e[:n])
            return ca.vertcat(dq, ddq)

        if not self.continuous:
            return plant
        ctrl = self.controller.casadi_continuous()

        def closed_loop(t, X, tau_unused):
            x, z = X[: 2 * n], X[2 * n :]
            tau, dz = ctrl(t, self._measure(sensor, dist, t, x), z)
            return ca.vertcat(plant(t, x, tau), dz)

        return closed_loop

    def _measure(self, sensor, dist, t, x):
        """Continuous mode: what the (stateless, noise-free) sensor gives at (t, x)."""
        y, _ = sensor.expressions(
            self.model, t, x, ca.SX.zeros(self.n_u), ca.SX.zeros(0), ca.SX.zeros(0), 0, offset_expr_at(dist, t, self.n)
        )
        return y

    def _torque_expr(self, sensor, dist, t, X):
        """Continuous mode: the torque the controller applies at (t, X)."""
        n = self.n
        tau, _ = self.controller.casadi_continuous()(t, self._measure(sensor, dist, t, X[: 2 * n]), X[2 * n :])
        return tau

    def _aux_expr(self, dist, t, x, tau, alpha):
        """Ground reaction at (t, x) with torque tau, and the fall and event quantities at x (see :class:`_Layout`)."""
        m, n = self.model, self.n
        q, dq = x[:n], x[n:]
        w_e = dist.generalized_force(m, t, q, dq)
        ddq = m.casadi.forward_dynamics(q, dq, tau, w_e[:n])
        grf = m.casadi.ground_reaction(q, dq, ddq, w_e)
        pts = m.casadi.points(q)
        names = list(m.point_names)
        ahead, behind = ca.tan(alpha[0]), ca.tan(alpha[1])

        def clearance(name):
            # ground: the line of slope alpha_k ahead of the stance foot, of slope alpha_{k-1} behind it
            p = pts[:, names.index(name)]
            return p[1] - ahead * ca.fmax(p[0], 0) - behind * ca.fmin(p[0], 0)

        quantities = ca.vertcat(
            clearance("swing_foot"),
            pts[0, names.index("swing_foot")],
            pts[1, names.index("hip")],
            *[clearance(name) for name in self.fall_points],
            ca.mtimes(ca.DM(self.phase_row).T, q),
        )
        return grf, quantities

    def _chunk_key(self) -> str | None:
        """A digest of everything the compiled chunk and event functions are generated from, or None.

        The simulator's whole state before :meth:`_build` (model, bound controller with its design
        tables, sensor, disturbance, options, sample time, mode, the sizes derived from them; not the
        terrain, whose slopes are inputs of the chunk), its class, hinfwalk's sources and the versions
        of CasADi, NumPy and Python (:func:`hinfwalk._fingerprint.state_digest`): equal keys build equal
        CasADi graphs, so a warm process loads the library the graph's serialization names without
        building the graph. None (build the graph) for a part the digest does not know, e.g. a
        controller or sensor class defined outside hinfwalk.
        """
        import sys

        from .._fingerprint import state_digest
        from .._store import source_digest

        state = {k: v for k, v in vars(self).items() if k != "terrain"}
        versions = (ca.__version__, np.__version__, sys.version)
        return state_digest(_CHUNK_KEY_VERSION, source_digest(["."]), versions, type(self), state)

    def _build(self):
        opts, lay, n = self.options, self.layout, self.n
        # a sample of more than COMPILE_MAX_SUBSTEPS substeps runs in CasADi's VM (see below)
        may_compile = bool(opts.compile) and self.n_sub <= COMPILE_MAX_SUBSTEPS
        key = self._chunk_key() if may_compile else None
        stored = load_compiled(key) if key is not None else None
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", 2 * n)
        tau = ca.SX.sym("tau", self.n_u)
        hh = ca.SX.sym("h")
        alpha = ca.SX.sym("alpha", 2)  # virtual slopes (ahead, behind) of the stance foot
        p = ca.SX.sym("p", self.n_p)
        dist, sensor = self._symbolic_parts(p)

        if stored is not None:  # built before from the same state: the compiled chunk and events, no graph
            self._build_python_side(dist, sensor, t, x, p)
            self._build_sample_reset()
            chunk, *events = stored
            self._set_event_functions(events, compiled=True)
            self.compiled = True
            self._chunk_fn = chunk
            self._chunk = FastFunction(chunk)
            self._n_out = lay.n_out
            return
        f = self._rhs(dist, sensor)
        grf, quant = self._aux_expr(dist, t, x, tau, alpha)
        aux = ca.Function("aux", [t, x, tau, alpha, p], [grf, quant])
        # time derivatives of the swing-foot clearance and of theta, for event location
        names = list(self.model.point_names)
        v_sw = self.model.casadi.point_velocities(x[:n], x[n:])[:, names.index("swing_foot")]
        x_sw = self.model.casadi.points(x[:n])[0, names.index("swing_foot")]
        slope = ca.if_else(x_sw > 0, ca.tan(alpha[0]), ca.tan(alpha[1]))
        theta_rate = ca.mtimes(ca.DM(self.phase_row).T, x[n:])
        rates = ca.Function("rates", [x, alpha], [ca.vertcat(v_sw[1] - slope * v_sw[0], theta_rate)])
        swing_foot = ca.Function(
            "swing_foot_position", [x], [self.model.casadi.points(x[:n])[:, names.index("swing_foot")]]
        )
        # the event functions (impact and section location, refined samples) are compiled with the chunk
        plant = self._plant_function(self.n_sub)
        events = [aux, rates, swing_foot, plant]
        if not self.continuous and self.n_sub == 1:
            events += [self._locate_function(aux, rates, plant, which) for which in (_Layout.CLEARANCE, lay.THETA)]
        self._set_event_functions(events)
        self._build_python_side(dist, sensor, t, x, p)
        ctrl_fn = None if self.continuous else self.controller.casadi_update()
        self._build_sample_reset()
        if ctrl_fn is not None:
            n_y = ctrl_fn.size1_in(2)
            if n_y != self.sensor.n_y:
                raise ValueError(
                    f"controller {self.controller.name!r} takes y of length {n_y}, sensor gives {self.sensor.n_y}"
                )

        self._chunk = None
        self._chunk_fn = None
        if ctrl_fn is None and not self.continuous:
            return
        acc = ca.SX.sym("acc", self.n_acc)
        noise = ca.SX.sym("noise", self.n_noise)
        flag = ca.SX.sym("flag")
        ts, xs, taup = acc[0], acc[lay.x], acc[lay.tau]
        z, s = acc[lay.z], acc[lay.s]
        offset = offset_expr_at(dist, ts, n)
        if self.continuous:
            Xs = ca.vertcat(xs, z)
            tau_k = self._torque_expr(sensor, dist, ts, Xs)
            X_next, err = self._integrate(f, ts, Xs, tau_k, hh, p)
            x_next, z_next, s_next = X_next[: 2 * n], X_next[2 * n :], s
            tau_end = self._torque_expr(sensor, dist, ts + hh, X_next)
            y, _ = sensor.expressions(self.model, ts, xs, taup, s, noise, flag, offset)
            diag = ca.SX.zeros(0)
        else:
            y, s_next = sensor.expressions(self.model, ts, xs, taup, s, noise, flag, offset)
            ctrl_out = ctrl_fn(ts, hh, y, flag, z)
            tau_k, z_next = ctrl_out[0], ctrl_out[1]
            diag = ctrl_out[2] if self.n_diag else ca.SX.zeros(0)
            x_next, err = self._integrate(f, ts, xs, tau_k, hh, p)
            tau_end = tau_k
        grf_k, _ = self._aux_expr(dist, ts, xs, tau_k, alpha)
        _, quant_end = self._aux_expr(dist, ts + hh, x_next, tau_end, alpha)
        acc_next = ca.vertcat(ts + hh, x_next, tau_k, z_next, s_next)
        attention = self._attention_expr(xs, grf_k, err, quant_end)
        out = ca.vertcat(tau_k, grf_k, err, quant_end, y, diag, attention)
        both = ca.cse(ca.vertcat(acc_next, out))  # merge repeated subexpressions (D, H, ... of one state)
        acc_next, out = both[: self.n_acc], both[self.n_acc :]
        sample = ca.Function("sample", [acc, noise, flag, alpha, hh, p], [acc_next, out])
        N = int(opts.chunk)
        chained = sample.mapaccum("chain", N)
        # one column per chunk for what is constant within it: the first sample's impact flag,
        # the slopes, h and the magnitudes (an impact ends the accepted part of a chunk)
        A, W = ca.MX.sym("acc", self.n_acc), ca.MX.sym("noise", self.n_noise, N)
        F, AL, H, P = ca.MX.sym("flag"), ca.MX.sym("alpha", 2), ca.MX.sym("h"), ca.MX.sym("p", self.n_p)
        flags = ca.horzcat(F, ca.MX.zeros(1, N - 1)) if N > 1 else F
        res = chained(A, W, flags, ca.repmat(AL, 1, N), ca.repmat(H, 1, N), ca.repmat(P, 1, N))
        chunk = ca.Function("chunk", [A, W, F, AL, H, P], res)
        # a sample's substeps are inlined in the generated C (CasADi's SX graphs have no loops): past
        # COMPILE_MAX_SUBSTEPS the C file grows to tens of MB and takes minutes to compile, for no gain
        # at such long samples (as many substeps per simulated second as at 1 ms): CasADi's VM runs them
        self.compiled = may_compile
        if self.compiled:
            chunk, *events = compile_functions([chunk, *events], alias=key)
            self._set_event_functions(events, compiled=chunk.class_name() == "External")
        self._chunk_fn = chunk
        self._chunk = FastFunction(chunk)
        self._n_out = lay.n_out

    def _build_python_side(self, dist, sensor, t, x, p) -> None:
        """What Python evaluates besides the chunk: the measurement offset, the sensor, the controller's
        (in continuous mode) closed-loop torque and the controller's jump."""
        n = self.n
        self._offset = FastFunction(ca.Function("offset", [t, p], [offset_expr_at(dist, t, n)]))
        sens_in = (
            t,
            x,
            ca.SX.sym("torque_prev", self.n_u),
            ca.SX.sym("s", self.n_s),
            ca.SX.sym("noise", self.n_noise),
            ca.SX.sym("impact"),
            ca.SX.sym("offset", 2 * n),
        )
        y_s, s_next_s = sensor.expressions(self.model, *sens_in)
        self._sensor = FastFunction(ca.Function("sensor", [*sens_in, p], [ca.densify(y_s), ca.densify(s_next_s)]))
        if self.continuous:
            X = ca.SX.sym("X", self.n_X)
            self._torque = FastFunction(ca.Function("torque_cl", [t, X, p], [self._torque_expr(sensor, dist, t, X)]))
            jump = self.controller.casadi_jump()
            self._jump = FastFunction(jump) if jump is not None else None
            self._jump_takes_y = jump is not None and jump.n_in() == 2

    def _build_sample_reset(self) -> None:
        reset = None if self.continuous else self.controller.casadi_sample_reset()
        self._sample_reset = FastFunction(reset) if reset is not None else None

    def _attention_expr(self, x_start, grf, err, quant_end):
        """1 if a sample may need Python, else 0: a superset of the tests of :meth:`_accept`.

        Each test of :meth:`_accept` (a tolerance failure, a swing foot below the ground, the hip
        too low, a fall point below the ground, a pulling or slipping stance foot, a section
        crossing) with a margin of 1e-9 towards flagging, so that a quiet chunk (no flag, the
        time limits checked in Python) is one the exact tests would have accepted whole; a
        flagged chunk takes the exact tests. The time limits depend on the run (its t_max, the
        start of its step) and are checked per chunk in Python.
        """
        lay, eps, n = self.layout, 1e-9, self.n
        tests = [err > 1.0 - eps, quant_end[_Layout.CLEARANCE] < eps, quant_end[_Layout.HIP] < self.hip_min + eps]
        if self.fall_points:
            tests += [quant_end[_Layout.FALL0 + i] < eps for i in range(len(self.fall_points))]
        if not self.pinned:
            tests.append(grf[1] <= eps)
            if self.options.check_friction:
                tests.append(ca.fabs(grf[0]) > self.mu * grf[1] - eps)
        section = self.options.section
        if section is not None:
            theta_start = ca.mtimes(ca.DM(self.phase_row).T, x_start[:n])
            tests.append(ca.logic_and(theta_start > section - eps, quant_end[lay.THETA] <= section + eps))
        flag = tests[0]
        for test in tests[1:]:
            flag = ca.logic_or(flag, test)
        return ca.if_else(flag, 1.0, 0.0)

    def _integrate(self, f, t, X, tau, h, p, n_sub: int | None = None):
        """The sample's ``n_sub`` Dormand-Prince substeps (a ``mapaccum`` of one substep beyond 2).

        Called with SX symbols the map is inlined, so the generated code still
        grows with ``n_sub`` (about 65 kB of C per substep): samples longer than
        :data:`COMPILE_MAX_SUBSTEPS` substeps run in CasADi's VM instead.
        """
        opts = self.options
        n_sub = self.n_sub if n_sub is None else int(n_sub)
        if n_sub <= 2:
            return integrate_fixed(lambda tt, XX: f(tt, XX, tau), t, X, h, n_sub, rtol=opts.rtol, atol=opts.atol)
        return self._chain_substeps(self._substep_function(f, p, X.numel()), t, X, tau, h, p, n_sub)

    @staticmethod
    def _chain_substeps(step: ca.Function, t, X, tau, h, p, n_sub: int):
        """``n_sub`` equal substeps of ``step`` over ``[t, t + h]`` (a ``mapaccum``), with the largest error
        estimate: ``(X_next, err)``. On SX symbols the substeps are inlined, on MX ones ``step`` is called."""
        dt = h / n_sub
        params = ca.horzcat(*[ca.vertcat(t + i * dt, tau, dt, p) for i in range(n_sub)])
        out = step.mapaccum("dopri5_substeps", n_sub)(ca.vertcat(X, 0), params)[:, -1]
        nX = X.numel()
        return out[:nX], out[nX]

    def _substep_function(self, f, p, nX: int) -> ca.Function:
        """One Dormand-Prince substep ``([X; e], [t; tau; dt; p]) -> [X_next; max(e, err)]`` of the flow ``f``."""
        opts = self.options
        Xs, ts, taus, dts, es = (
            ca.SX.sym("X", nX),
            ca.SX.sym("t"),
            ca.SX.sym("tau", self.n_u),
            ca.SX.sym("dt"),
            ca.SX.sym("e"),
        )
        X1, e1 = dopri5_step(lambda tt, XX: f(tt, XX, taus), ts, Xs, dts, rtol=opts.rtol, atol=opts.atol)
        # the run-time magnitudes p are free symbols of f: pass them to the substep as parameters
        return ca.Function(
            "dopri5_substep", [ca.vertcat(Xs, es), ca.vertcat(ts, taus, dts, p)], [ca.vertcat(X1, ca.fmax(es, e1))]
        )

    def _set_event_functions(self, fns, compiled: bool = False) -> None:
        aux, rates, swing_foot, plant, *locators = fns
        self._aux, self._rates, self._swing_foot = FastFunction(aux), FastFunction(rates), FastFunction(swing_foot)
        self._plant_cache[self.n_sub] = FastFunction(plant)
        # compiled only: in CasADi's VM the fixed iterations cost more than the Python loop's calls
        self._locators = (
            {which: FastFunction(fn) for which, fn in zip((_Layout.CLEARANCE, self.layout.THETA), locators)}
            if compiled
            else {}
        )

    def _locate_function(self, aux: ca.Function, rates: ca.Function, plant: ca.Function, which: int) -> ca.Function:
        """:meth:`_locate`'s safeguarded Newton iteration as one function (sampled mode, one substep per sample).

        ``(t, X, tau, h, alpha, level, p) -> (t_cross, X_cross, ok)``: the same operations on the same
        compiled flow, quantities and rates as the Python loop (called, not inlined), for
        :data:`LOCATE_EVALUATIONS` evaluations of the flow after the first one over the whole interval;
        ``ok = 0`` when the Python loop would have gone further (not converged by then) or would have refined
        a flow (an error estimate above 1), and the caller then runs the Python loop. Branches are CasADi
        ``if_else`` selections, so the results are bitwise the Python loop's.
        """
        t, h, level = ca.MX.sym("t"), ca.MX.sym("h"), ca.MX.sym("level")
        X, tau = ca.MX.sym("X", 2 * self.n), ca.MX.sym("tau", self.n_u)
        alpha, p = ca.MX.sym("alpha", 2), ca.MX.sym("p", self.n_p)
        rate_index = 0 if which == _Layout.CLEARANCE else 1
        tol = float(self.options.event_tol)
        no, yes = ca.logic_not, ca.logic_and

        def quantity(tt, XX):
            return aux(tt, XX, tau, alpha, p)[1][which] - level

        g0 = quantity(t, X)
        X1, err1 = plant(t, X, tau, h, p)
        g1 = quantity(t + h, X1)
        refine = no(err1 <= 1.0)
        early = g0 * g1 > 0  # no sign change: the crossing was at the very start
        lo, hi, glo = ca.MX(0.0), h, g0
        dt = h * g0 / (g0 - g1)  # secant start
        Xd = X
        active, final = no(early), ca.MX(0.0)
        for _ in range(LOCATE_EVALUATIONS):
            X_flow, err = plant(t, X, tau, dt, p)
            after = dt > 0.0
            Xn = ca.if_else(after, X_flow, X)  # (the Python loop integrates only over dt > 0)
            gd = quantity(t + dt, Xn)
            refine = ca.logic_or(refine, yes(yes(active, after), no(err <= 1.0)))
            Xd = ca.if_else(active, Xn, Xd)
            going = yes(yes(active, no(final)), gd != 0.0)  # an update of the bracket and of dt
            same = (gd < 0.0) == (glo < 0.0)
            lo, glo, hi = (
                ca.if_else(yes(going, same), dt, lo),
                ca.if_else(yes(going, same), gd, glo),
                ca.if_else(yes(going, no(same)), dt, hi),
            )
            rate = rates(Xn, alpha)[rate_index]
            step = ca.if_else(rate != 0.0, gd / rate, np.inf)
            new = dt - step
            new = ca.if_else(yes(lo < new, new < hi), new, 0.5 * (lo + hi))
            converged = ca.logic_or(ca.fabs(new - dt) <= tol, hi - lo <= tol)
            dt = ca.if_else(going, new, dt)
            active, final = going, yes(going, converged)  # converged: one more evaluation, at the new dt
        ok = yes(no(refine), no(active))
        t_cross = ca.if_else(early, t, t + dt)
        X_cross = ca.if_else(early, X, Xd)
        name = "locate_clearance" if which == _Layout.CLEARANCE else "locate_theta"
        return ca.Function(name, [t, X, tau, h, alpha, level, p], [t_cross, X_cross, ok])

    def _plant_function(self, n_sub: int, inline: bool = True) -> ca.Function:
        """``(t, X, tau, h, p) -> (X_next, err)`` with ``n_sub`` substeps.

        ``inline=False`` (beyond two substeps): an MX function that calls one
        substep's SX function ``n_sub`` times instead of inlining them all,
        the same operations on the same numbers (the inlined graph of 256
        substeps of output feedback's continuous loop took 3 s to build, the
        call graph takes milliseconds).
        """
        p = ca.SX.sym("p", self.n_p)
        dist, sensor = self._symbolic_parts(p)
        f = self._rhs(dist, sensor)
        if not inline and n_sub > 2:
            step = self._substep_function(f, p, self.n_X)
            t, X, tau, hh, P = (
                ca.MX.sym(k, m) for k, m in (("t", 1), ("X", self.n_X), ("tau", self.n_u), ("h", 1), ("p", self.n_p))
            )
            X_next, err = self._chain_substeps(step, t, X, tau, hh, P, n_sub)
            return ca.Function(f"plant{n_sub}", [t, X, tau, hh, P], [X_next, err])
        t = ca.SX.sym("t")
        X = ca.SX.sym("X", self.n_X)
        tau = ca.SX.sym("tau", self.n_u)
        hh = ca.SX.sym("h")
        X_next, err = self._integrate(f, t, X, tau, hh, p, n_sub)  # the same substeps as the chunk's
        return ca.Function(f"plant{n_sub}", [t, X, tau, hh, p], [X_next, err])

    def _plant(self, n_sub: int) -> FastFunction:
        """``_plant_function(n_sub)`` for NumPy (the sample's own substep count is compiled with the chunk)."""
        fast = self._plant_cache.get(n_sub)
        if fast is None:
            fast = self._plant_cache[n_sub] = FastFunction(self._plant_function(n_sub, inline=False))
        return fast

    def _flow(self, t: float, X: np.ndarray, tau: np.ndarray, h: float, p: np.ndarray) -> tuple[np.ndarray, int]:
        """Integrate over ``[t, t + h]`` meeting the tolerance; returns (X_next, substeps used)."""
        k = max(1, math.ceil(h / self.options.max_substep - 1e-12))
        for _ in range(self.options.max_refine + 1):
            X_next, err = self._plant(k)(t, X, tau, h, p)
            if err <= 1.0:
                return X_next, k
            k *= 2
        return X_next, -k  # negative: tolerance not met even at the finest level

    def _quantities(self, t, X, tau_held, alpha, p) -> np.ndarray:
        return self._aux(t, X[: 2 * self.n], self._tau_at(t, X, tau_held, p), alpha, p)[1]

    def _locate(self, t, X, tau, h, alpha, which: int, level: float, p) -> tuple[float, np.ndarray]:
        """First time in (t, t + h] where quantity ``which`` crosses ``level``, to ``event_tol``.

        Safeguarded Newton on the integrated flow (the time derivative of the
        swing-foot clearance or of theta is known from the state), falling back
        to bisection whenever a Newton step leaves the bracket: three to four
        flow evaluations instead of Brent's ten to fifteen.
        """
        locator = self._locators.get(which)
        if locator is not None:
            t_cross, X_cross, ok = locator(t, X, tau, h, alpha, level, p)
            if ok:
                return t_cross, X_cross
        rate_index = 0 if which == _Layout.CLEARANCE else 1

        def g(dt):
            Xd = X if dt <= 0.0 else self._flow(t, X, tau, dt, p)[0]
            return self._quantities(t + dt, Xd, tau, alpha, p)[which] - level, Xd

        g0, _ = g(0.0)
        g1, X1 = g(h)
        if g0 * g1 > 0:  # no sign change: the crossing was at the very start
            return t, X.copy()
        lo, hi, glo = 0.0, h, g0
        dt = h * g0 / (g0 - g1)  # secant start
        Xd = X
        for _ in range(60):
            gd, Xd = g(dt)
            if gd == 0.0:
                break
            if (gd < 0) == (glo < 0):
                lo, glo = dt, gd
            else:
                hi = dt
            rate = float(self._rates(Xd[: 2 * self.n], alpha)[rate_index])
            step = gd / rate if rate != 0.0 else np.inf
            new = dt - step
            if not (lo < new < hi):
                new = 0.5 * (lo + hi)
            if abs(new - dt) <= self.options.event_tol or hi - lo <= self.options.event_tol:
                dt = new
                gd, Xd = g(dt)
                break
            dt = new
        return t + dt, Xd

    def _tau_at(self, t, X, tau_held, p):
        return self._torque(t, X, p) if self.continuous else tau_held

    def _theta(self, x) -> float:
        return float(np.dot(self.phase_row, x[: self.n]))

    # -- one run ---------------------------------------------------------------------
    def _check_batch(self) -> None:
        if self._chunk is None:
            raise ValueError(
                "run_batch needs a controller with a CasADi form (casadi_update); call run() for each initial state"
            )

    def _advance(self, runs: list, batch: bool) -> None:
        """One chunk of samples for each run: compiled (one call for all the runs of a batch) or a Python sample."""
        N = int(self.options.chunk)
        if not batch:
            (run,) = runs
            quiet = self._quiet_chunks()
            if quiet is not None:
                self._advance_in_c(run, quiet)
                return
            if self._chunk is not None:
                acc0, noise, flag = self._chunk_inputs(run)
                acc_out, outs = self._chunk(acc0, noise, flag, run.alpha, self.h, run.p)
                self._accept([run], acc0[:, None], acc_out.reshape(self.n_acc, 1, N), outs.reshape(self._n_out, 1, N))
            else:
                acc0, acc_out, outs = self._python_sample(run)
                self._accept([run], acc0[:, None], acc_out[:, None, :], outs[:, None, :])
            return
        k = len(runs)
        inputs = [self._chunk_inputs(r) for r in runs]
        A = np.stack([a for a, _, _ in inputs], axis=1)
        W = np.concatenate([w for _, w, _ in inputs], axis=1) if self.n_noise else np.zeros((0, N * k))
        F = np.array([f for _, _, f in inputs], dtype=float)
        AL = np.stack([r.alpha for r in runs], axis=1)
        P = np.stack([r.p for r in runs], axis=1) if self.n_p else np.zeros((0, k))
        # the finished runs' slots are dropped: a map over the active runs only
        acc_out, outs = self._batch_chunk(k)(A, W, F, AL, np.full(k, self.h), P)
        # column i N + j of the mapped outputs is sample j of active run i
        acc_out = np.asarray(acc_out).reshape(self.n_acc, k, N)
        outs = np.asarray(outs).reshape(self._n_out, k, N)
        self._accept(runs, A, acc_out, outs)

    def _quiet_chunks(self):
        """The C loop of this simulator's compiled chunk (:class:`~hinfwalk.sim._quiet_chunks.QuietChunks`), or
        None (no compiled chunk, no compiler, pinned contact or the continuous mode: the Python loop).

        Built on first use for the chunk in place (an attribute set after :meth:`_build`, so not part of
        the chunk's key).
        """
        chunk = self._chunk
        cached = getattr(self, "_c_chunks", None)
        if cached is not None and cached[0] is chunk:
            return cached[1]
        quiet = None
        if chunk is not None and not self.pinned and not self.continuous and bool(self.options.compile):
            from ._quiet_chunks import QuietChunks

            quiet = QuietChunks.build(self)
        self._c_chunks = (chunk, quiet)
        return quiet

    def _advance_in_c(self, run, quiet) -> None:
        """Chunks of one run in C until one needs attention, which :meth:`_accept` then handles: the same
        chunk calls with the same inputs as the Python loop's (bitwise the same run)."""
        N = int(self.options.chunk)
        acc0 = self._chunk_state(run)
        M = quiet.MAX_CHUNKS
        noise = None
        if self.n_noise:
            # the noise of M chunks drawn as M chunk draws would (one sequential stream), rewound below to
            # what the chunks used
            state = run.rng.bit_generator.state
            noise = np.ascontiguousarray(run.rng.standard_normal((M, self.n_noise, N)).transpose(0, 2, 1))
        k, attention, acc, out = quiet.run(
            acc0, run.flag, run.alpha, self.h, run.p, run.t_max, run.t_step_start, noise, M
        )
        if self.n_noise and k < M:
            run.rng.bit_generator.state = state
            run.rng.standard_normal((k, self.n_noise, N))
        done = (k - attention) * N  # samples of the quiet chunks
        if done:
            acc_start = np.concatenate([acc0[:, None], acc[:, : done - 1]], axis=1)[:, None, :]
            self._take_samples(run, 0, done, acc_start, acc[:, None, :done], out[:, None, :done].copy())
        if attention:
            a0 = acc0 if not done else acc[:, done - 1].copy()
            self._accept([run], a0[:, None], acc[:, None, done:].copy(), out[:, None, done:].copy())

    def _batch_chunk(self, B: int) -> FastFunction:
        fast = self._batch_cache.get(B)
        if fast is None:
            fast = self._batch_cache[B] = FastFunction(self._chunk_fn.map(B))
        return fast

    # -- the pieces of a run -----------------------------------------------------------------
    def _start(
        self,
        q0,
        dq0,
        *,
        steps,
        t_max,
        seed,
        z0,
        stop_after_sections=None,
        disturbance=None,
        sensor=None,
        estimate=None,
        terrain=None,
    ) -> "_Run":
        n = self.n
        q0 = as_vector(q0, "q0", n)
        dq0 = as_vector(dq0, "dq0", n)
        if int(steps) != steps or steps < 0:
            raise ValueError(f"steps must be a non-negative integer; got {steps!r}")
        if stop_after_sections is not None and (
            int(stop_after_sections) != stop_after_sections or stop_after_sections < 1
        ):
            raise ValueError(f"stop_after_sections must be a positive integer or None; got {stop_after_sections!r}")
        if int(seed) != seed:
            raise ValueError(f"seed must be an integer; got {seed!r}")
        dist, sens = self._resolve(disturbance, sensor)
        r = _Run()
        r.wall0 = time.perf_counter()
        r.steps = int(steps)
        r.t_max = float(2.0 * r.steps + 2.0 if t_max is None else check_positive(t_max, "t_max"))
        r.stop = stop_after_sections
        r.rng = np.random.default_rng(int(seed))
        r.disturbance, r.sensor = dist, sens
        r.p = self._parameters(dist, sens)
        r.x = np.concatenate([q0, dq0])
        r.s = np.asarray(sens.initial_state(self.model, q0, dq0), dtype=float).reshape(self.n_s)
        r.taup = np.zeros(self.n_u)
        if z0 is None:
            y0, _ = self._sensor(0.0, r.x, r.taup, r.s, np.zeros(self.n_noise), 0.0, self._offset(0.0, r.p), r.p)
            r.z = np.asarray(
                self.controller.initial_state(0.0, np.atleast_1d(y0), **_estimate(estimate)), dtype=float
            ).reshape(self.n_z)
        else:
            r.z = as_vector(z0, "z0", self.n_z)
        r.t = 0.0
        r.step = 0
        r.t_step_start = 0.0
        r.flag = 0.0
        if terrain is not None and not isinstance(terrain, Terrain):
            raise TypeError(f"terrain must be a Terrain, got {type(terrain).__name__}")
        r.terrain = terrain if terrain is not None else self.terrain  # read at run time only (slopes are inputs)
        r.alpha = np.array([r.terrain.slope(0), 0.0])
        r.foot = np.zeros(2)
        r.clearance = (
            0.0  # swing-foot clearance at the current state (ignored scuffing: strikes are downward crossings)
        )
        if self.scuffing == "ignored":
            r.clearance = float(self._quantities(0.0, self._X(r), r.taup, r.alpha, r.p)[_Layout.CLEARANCE])
        r.log = _Log(self.layout)
        r.violations = {"stance_pull": 0, "stance_slip": 0, "impact_impulse": 0, "impact_lift_off": 0}
        r.impacts = ImpactLog(n)
        r.sections = SectionLog(2 * n, self.n_z)
        r.n_refined = 0
        r.n_tol_fail = 0
        r.status, r.reason = None, None
        if r.steps == 0:
            r.status = "completed"
        return r

    def _X(self, r) -> np.ndarray:
        return np.concatenate([r.x, r.z]) if self.continuous else r.x

    def _chunk_state(self, r) -> np.ndarray:
        """Packed state (n_acc,) at the next chunk's start of run ``r`` (the controller's impact reset applied)."""
        if r.flag and self._sample_reset is not None:
            r.z = np.asarray(self._sample_reset(r.z), dtype=float).reshape(self.n_z)
        return np.concatenate([[r.t], r.x, r.taup, r.z, r.s])

    def _chunk_inputs(self, r):
        """Packed state, noise and impact flag of the next chunk of run ``r``."""
        acc0 = self._chunk_state(r)
        N = int(self.options.chunk)
        noise = r.rng.standard_normal((self.n_noise, N)) if self.n_noise else np.zeros((0, N))
        return acc0, noise, r.flag

    def _python_sample(self, r):
        """One sample of a Python controller (``update``), in the chunk's output layout."""
        lay, h = self.layout, self.h
        noise = r.rng.standard_normal(self.n_noise) if self.n_noise else np.zeros(0)
        y, s_next = self._sensor(r.t, r.x, r.taup, r.s, noise, r.flag, self._offset(r.t, r.p), r.p)
        tau_k, z_next = self.controller.update(r.t, h, np.atleast_1d(y), bool(r.flag), r.z)
        tau_k = as_vector(tau_k, "controller torque", self.n_u)
        z_next = np.asarray(z_next, dtype=float).reshape(self.n_z)
        grf_k, _ = self._aux(r.t, r.x, tau_k, r.alpha, r.p)
        x_next, err = self._plant(self.n_sub)(r.t, r.x, tau_k, h, r.p)
        _, quant_end = self._aux(r.t + h, x_next, tau_k, r.alpha, r.p)
        acc0 = np.concatenate([[r.t], r.x, r.taup, r.z, r.s])
        acc_out = np.concatenate([[r.t + h], x_next, tau_k, z_next, np.atleast_1d(s_next)])[:, None]
        outs = np.concatenate([tau_k, grf_k, [err], quant_end, np.atleast_1d(y), np.full(lay.n_d, np.nan), [1.0]])[
            :, None
        ]  # attention 1: a Python controller's sample takes the exact tests
        return acc0, acc_out, outs

    def _accept(self, runs: list, acc0: np.ndarray, acc_out: np.ndarray, outs: np.ndarray) -> None:
        """Accept each run's computed samples up to the first that needs attention, and handle that one.

        ``acc0`` (n_acc, B) are the runs' packed states at the chunk's start,
        ``acc_out`` (n_acc, B, N) and ``outs`` (n_out, B, N) the chunk's
        results. The time limits are tested for every run at once, the exact
        tests of the other faults and events only at the samples the compiled
        sample flagged (its attention output, a superset of them); only the
        handling of a special sample is per run.
        """
        lay, h = self.layout, self.h
        B, N = acc_out.shape[1], acc_out.shape[2]
        acc_start = np.concatenate([acc0[:, :, None], acc_out[:, :, :-1]], axis=2)
        if not self.pinned and self._quiet(runs, acc_start, outs):
            # no sample needs attention (the compiled sample's flag and the runs' time limits): accept all
            for i, r in enumerate(runs):
                self._take_samples(r, i, N, acc_start, acc_out, outs)
            return
        t_start = acc_start[0]
        t_max = np.array([r.t_max for r in runs])[:, None]
        t_step = np.array([r.t_step_start for r in runs])[:, None]
        timeout = (t_start + h > t_max + 1e-12) | (t_start + h - t_step > self.options.max_step_time)
        n_ok = np.where(timeout.any(axis=1), timeout.argmax(axis=1), N)
        crossings = [()] * B
        attention = outs[lay.out_attention] != 0.0
        busy = np.flatnonzero(attention.any(axis=1))
        # theta at each run's chunk start, computed as the vectorized tests did (the same rounding)
        theta0 = self.phase_row @ acc0[lay.x][: self.n] if len(busy) and self.options.section is not None else None
        for i in busy:
            n_ok[i], crossings[i] = self._first_special(runs[i], int(i), attention[i], int(n_ok[i]), theta0, outs)
        if self.pinned:
            self._count_stance_violations(runs, outs, n_ok)
        section = self.options.section
        theta_end = outs[lay.out_quant.start + lay.THETA]
        for i, r in enumerate(runs):
            k = int(n_ok[i])
            if crossings[i]:
                # Section crossings inside accepted samples are located afterwards, from
                # the sample's start (the chunk need not be cut for them).
                for j in crossings[i]:
                    Xj = (
                        np.concatenate([acc_start[lay.x, i, j], acc_start[lay.z, i, j]])
                        if self.continuous
                        else acc_start[lay.x, i, j]
                    )
                    self._maybe_section(
                        r, acc_start[0, i, j], Xj, outs[lay.out_tau, i, j], h, section, th1=theta_end[i, j]
                    )
                    if r.stop is not None and len(r.sections.rows) >= r.stop:
                        r.log.add_block(acc_start[:, i, : j + 1], outs[:, i, : j + 1], r.step, r.foot)
                        r.t = r.sections.rows[-1][0]
                        r.status = "completed"
                        break
                if r.status is not None:
                    continue
            if k:
                self._take_samples(r, i, k, acc_start, acc_out, outs)
            if k < N:
                o = outs[:, i, k]
                self._special_sample(
                    r,
                    o[lay.out_tau].copy(),
                    o[lay.out_grf].copy(),
                    acc_out[lay.z, i, k].copy(),
                    acc_out[lay.s, i, k].copy(),
                    o[lay.out_y],
                    o[lay.out_diag],
                )

    def _first_special(self, r, i: int, attention: np.ndarray, n_time: int, theta0, outs) -> tuple[int, list]:
        """The first special sample of run ``r`` (column ``i``) before ``n_time`` (its first sample past a time
        limit), and its section crossings before that sample (sample indices); ``theta0`` (B,): theta at the
        runs' chunk starts (None without a section).

        Only the samples the compiled sample flagged can be special for another reason than the time limits or
        cross the section (the flag is a superset of these tests, :meth:`_attention_expr`), so only they are
        tested (together, as vectors). With pinned contact a pulling or slipping stance foot is not special (it is
        counted, :meth:`_count_stance_violations`).
        """
        lay, opts = self.layout, self.options
        q0 = lay.out_quant.start
        g_fx, g_fy = lay.out_grf.start, lay.out_grf.start + 1
        flagged = np.flatnonzero(attention[:n_time])
        if not len(flagged):
            return n_time, []
        # the tests of every flagged sample at once (comparisons and one product, as sample by sample)
        o = outs[:, i, :]
        clear_end = o[q0 + _Layout.CLEARANCE, flagged]
        if self.scuffing != "ignored":
            strike = clear_end < 0.0
        else:
            clear_start = np.where(flagged == 0, r.clearance, o[q0 + _Layout.CLEARANCE, flagged - 1])
            strike = (clear_end < 0.0) & (clear_start >= 0.0) & (o[q0 + _Layout.SWING_X, flagged] > self.strike_min_x)
        fault = (o[lay.out_err, flagged] > 1.0) | strike | (o[q0 + _Layout.HIP, flagged] < self.hip_min)
        if self.fall_points:
            fault |= np.min(o[q0 + _Layout.FALL0 : q0 + lay.THETA][:, flagged], axis=0) < 0.0
        if not self.pinned:
            fy = o[g_fy, flagged]
            fault |= fy <= 0.0
            if opts.check_friction:
                fault |= np.abs(o[g_fx, flagged]) > self.mu * fy
        first = int(fault.argmax()) if fault.any() else len(flagged)
        crossings = []
        if opts.section is not None and first:
            before = flagged[:first]
            theta = o[q0 + lay.THETA]
            theta_start = np.where(before == 0, theta0[i] if theta0 is not None else np.nan, theta[before - 1])
            crossed = (theta_start > opts.section) & (theta[before] <= opts.section)
            crossings = [int(j) for j in before[crossed]]
        return (int(flagged[first]) if first < len(flagged) else n_time), crossings

    def _count_stance_violations(self, runs, outs, n_ok) -> None:
        """Pinned contact: count each run's pulling and slipping stance-foot samples up to its first special
        sample included (they are never a fall)."""
        grf, N = outs[self.layout.out_grf], outs.shape[2]
        pull = grf[1] <= 0.0
        slip = np.abs(grf[0]) > self.mu * grf[1] if self.options.check_friction else np.zeros(pull.shape, dtype=bool)
        upto = np.arange(N)[None, :] < np.minimum(n_ok + 1, N)[:, None]
        n_pull = np.count_nonzero(pull & upto, axis=1)
        n_slip = np.count_nonzero(slip & ~pull & upto, axis=1)
        for i, r in enumerate(runs):
            r.violations["stance_pull"] += int(n_pull[i])
            r.violations["stance_slip"] += int(n_slip[i])

    def _take_samples(self, r, i: int, k: int, acc_start, acc_out, outs) -> None:
        """Log the first ``k`` samples of run ``r`` (column ``i`` of the chunk) and move the run to the end of them."""
        lay = self.layout
        r.log.add_block(acc_start[:, i, :k], outs[:, i, :k], r.step, r.foot)
        last = acc_out[:, i, k - 1]
        r.t, r.x, r.taup = float(last[0]), last[lay.x].copy(), last[lay.tau].copy()
        r.z, r.s = last[lay.z].copy(), last[lay.s].copy()
        r.clearance = float(outs[lay.out_quant.start + _Layout.CLEARANCE, i, k - 1])
        r.flag = 0.0

    def _quiet(self, runs, acc_start, outs) -> bool:
        """Whether every sample of every run can be accepted without the exact tests of :meth:`_accept`."""
        if outs[self.layout.out_attention].any():
            return False
        t_last = acc_start[0, :, -1]  # the start of each run's last sample (times grow within a chunk)
        h, eps = self.h, 1e-9
        for i, r in enumerate(runs):
            if (
                t_last[i] + h > r.t_max + 1e-12 - eps
                or t_last[i] + h - r.t_step_start > self.options.max_step_time - eps
            ):
                return False
        return True

    def _special_sample(self, r, tau_k, grf_k, z_next, s_next, y_k, d_k) -> None:
        """Sample by sample in Python: faults at its start, an accurate (refined) integration, an impact inside it,
        falls at its end.
        """
        lay, h, opts = self.layout, self.h, self.options
        t, p = r.t, r.p
        r.log.add(t, r.x, r.z, tau_k, grf_k, r.step, r.foot, y_k, d_k)
        X = self._X(r)

        # Faults visible at the start of the sample.
        if not self.pinned:  # (pinned: force violations were counted with the chunk)
            if grf_k[1] <= 0.0:
                return self._fall(r, f"stance foot lifted off (F_y = {grf_k[1]:.3g} N <= 0) at t = {t:.4f} s")
            if opts.check_friction and abs(grf_k[0]) > self.mu * grf_k[1]:
                return self._fall(
                    r,
                    "stance foot slipped (|F_x/F_y| = "
                    f"{abs(grf_k[0]) / grf_k[1]:.3f} > mu = {self.mu}) at t = {t:.4f} s",
                )
        if t + h > r.t_max + 1e-12:
            r.status = "t_max"
            return
        if t + h - r.t_step_start > opts.max_step_time:
            return self._fall(r, f"step {r.step} never ended (longer than {opts.max_step_time} s)")

        # Integrate the sample accurately (refining if the tolerance failed).
        X_next, nsub = self._flow(t, X, tau_k, h, p)
        if nsub != self.n_sub:
            r.n_refined += 1
        if nsub < 0:
            r.n_tol_fail += 1
        quant = self._quantities(t + h, X_next, tau_k, r.alpha, p)
        t_seg, X_seg = t, X  # start of the remaining smooth segment of this sample
        strike = quant[0] < 0.0 and (
            self.scuffing != "ignored" or (r.clearance >= 0.0 and quant[_Layout.SWING_X] > self.strike_min_x)
        )
        if strike:
            out = self._impact(r, t, X, tau_k, grf_k, s_next)
            if out is None:  # the run ended at the impact
                return
            X_next, quant, tau_k, s_next, t_seg, X_seg = out
            r.flag = 1.0
        else:
            r.flag = 0.0
        if opts.section is not None:
            self._maybe_section(r, t_seg, X_seg, tau_k, t + h - t_seg, opts.section)
            if r.stop is not None and len(r.sections.rows) >= r.stop:
                r.t = r.sections.rows[-1][0]
                r.status = "completed"
                return
        # Falls visible at the end of the sample.
        if quant[0] < 0.0 and (self.scuffing != "ignored" or (strike and quant[_Layout.SWING_X] > self.strike_min_x)):
            return self._fall(r, f"swing foot did not lift off after the impact at t = {r.t_step_start:.4f} s")
        if quant[_Layout.HIP] < self.hip_min:
            return self._fall(r, f"hip below {self.hip_min:.3f} m (at {quant[_Layout.HIP]:.3f} m) at t = {t + h:.4f} s")
        if self.fall_points:
            low = int(np.argmin(quant[_Layout.FALL0 : lay.THETA]))
            if quant[_Layout.FALL0 + low] < 0.0:
                return self._fall(
                    r, f"{_fall_point_label(self.fall_points[low])} touched the ground at t = {t + h:.4f} s"
                )
        r.t, r.taup, r.s = t + h, tau_k, s_next
        r.clearance = float(quant[0])
        if self.continuous:
            r.x, r.z = X_next[: 2 * self.n], X_next[2 * self.n :]
        else:
            r.x, r.z = X_next, z_next

    def _impact(self, r, t, X, tau_k, grf_k, s_next):
        """Locate the impact inside the sample from (t, X), apply it and integrate the rest of the sample.

        Returns ``(X_next, quantities, torque held, s_next, t_impact, X_plus)``,
        or None if the run ended at the impact (a fall, the last step, the
        requested section crossing).
        """
        n, h, p, model = self.n, self.h, r.p, self.model
        t_hit, X_minus = self._locate(t, X, tau_k, h, r.alpha, _Layout.CLEARANCE, 0.0, p)
        x_minus = X_minus[: 2 * n]
        if self.options.section is not None:
            self._maybe_section(r, t, X, tau_k, t_hit - t, self.options.section)
            if r.stop is not None and len(r.sections.rows) >= r.stop:
                r.t = r.sections.rows[-1][0]
                r.status = "completed"
                return None
        z_now = X_minus[2 * n :] if self.continuous else r.z
        q_m, dq_m = x_minus[:n], x_minus[n:]
        swing_foot = np.asarray(self._swing_foot(x_minus), dtype=float)
        if swing_foot[0] <= self.strike_min_x:
            # (with scuffing = "ignored" a strike there is not detected as one)
            r.log.add(t_hit, x_minus, z_now, tau_k, grf_k, r.step, r.foot)
            return self._fall(r, f"swing foot struck the ground behind the stance foot at t = {t_hit:.4f} s")
        imp = model.impact(q_m, dq_m)
        fn, ft = float(imp.impulse[1]), float(imp.impulse[0])  # footholds are level patches
        check_lift = self.scuffing != "ignored"  # a foot allowed through the ground need not lift off
        if self.pinned:
            r.violations["impact_impulse"] += int(fn <= 0 or abs(ft) > self.mu * fn)
            r.violations["impact_lift_off"] += int(check_lift and imp.lift_velocity[1] < -1e-9)
        elif fn <= 0 or abs(ft) > self.mu * fn:
            r.log.add(t_hit, x_minus, z_now, tau_k, grf_k, r.step, r.foot)
            return self._fall(
                r,
                "impact impulse outside the friction cone (F_t/F_n = "
                f"{ft / max(fn, 1e-300):.3f}, F_n = {fn:.3g}) at t = {t_hit:.4f} s",
            )
        elif check_lift and imp.lift_velocity[1] < -1e-9:
            r.log.add(t_hit, x_minus, z_now, tau_k, grf_k, r.step, r.foot)
            return self._fall(
                r,
                "new swing foot does not lift off (vertical velocity "
                f"{imp.lift_velocity[1]:.3g} m/s) at t = {t_hit:.4f} s",
            )
        q_p, dq_p = r.disturbance.impact(r.step, imp.q, imp.dq)
        r.impacts.add(t_hit, q_m, dq_m, q_p, dq_p, imp.impulse, r.alpha[0])
        x_plus = np.concatenate([q_p, dq_p])
        if self.n_s:
            s_next = np.asarray(
                r.sensor.on_impact(model, s_next, x_minus, x_plus, dt_after=t + h - t_hit), dtype=float
            ).reshape(self.n_s)
        r.foot = r.foot + swing_foot
        r.step += 1
        r.t_step_start = t_hit
        r.alpha = np.array([r.terrain.slope(r.step), r.terrain.slope(r.step - 1)])
        if self.continuous:
            z_minus = X_minus[2 * n :]
            if self._jump is None:
                z_plus = z_minus
            elif self._jump_takes_y:
                y_plus, _ = self._sensor(
                    t_hit, x_plus, tau_k, s_next, np.zeros(self.n_noise), 1.0, self._offset(t_hit, p), p
                )
                z_plus = np.asarray(self._jump(z_minus, np.atleast_1d(y_plus)), dtype=float).reshape(self.n_z)
            else:
                z_plus = np.asarray(self._jump(z_minus), dtype=float).reshape(self.n_z)
            X_plus = np.concatenate([x_plus, z_plus])
            tau_held = tau_k
        else:
            X_plus = x_plus
            tau_held = self.torque_relabel @ tau_k
        if r.step >= r.steps:
            r.log.add(
                t_hit,
                x_plus,
                X_plus[2 * n :] if self.continuous else r.z,
                self._tau_at(t_hit, X_plus, tau_held, p),
                grf_k,
                r.step,
                r.foot,
            )
            r.t = t_hit
            r.status = "completed"
            return None
        X_next, nsub = self._flow(t_hit, X_plus, tau_held, t + h - t_hit, p)
        if nsub < 0:
            r.n_tol_fail += 1
        quant = self._quantities(t + h, X_next, tau_held, r.alpha, p)
        return X_next, quant, tau_held, s_next, t_hit, X_plus

    def _fall(self, r, reason: str) -> None:
        """End run ``r`` as a fall at its last logged sample."""
        r.status, r.reason = "fall", reason
        r.t = r.log.t[-1]

    def _maybe_section(self, r, t0, X0, tau, dt, section, th1=None):
        """Record a crossing of theta = section (decreasing) in [t0, t0 + dt], if any (``th1``: theta at the end,
        if known).
        """
        if dt <= 0:
            return
        th0 = self._theta(X0)
        if th1 is None:
            X1 = self._flow(t0, X0, tau, dt, r.p)[0]
            th1 = self._theta(X1)
        if th0 > section >= th1:
            tc, Xc = self._locate(t0, X0, tau, dt, r.alpha, self.layout.THETA, section, r.p)
            r.sections.add(tc, Xc[: 2 * self.n], Xc[2 * self.n :] if self.continuous else None, r.step)

    def _finish(self, r, wall: float) -> SimResult:
        arrays = r.log.arrays()
        meta = {
            "mode": self.mode,
            **self.common_meta(r, wall),
            "options": asdict(self.options),
            "contact": self.options.contact,
            "scuffing": self.scuffing,
            "contact_violations": dict(r.violations),
            "plant_substeps_per_sample": self.n_sub,
            "compiled": bool(getattr(self, "compiled", False)),
            "refined_samples": r.n_refined,
            "tolerance_failures": r.n_tol_fail,
            "compiled_chunks": self._chunk is not None,
        }
        return SimResult(
            **arrays,
            **r.impacts.arrays(),
            **r.sections.arrays(),
            status=r.status,
            fall_reason=r.reason,
            end_time=float(r.t),
            meta=meta,
        )


class _Run:
    """The state of one run in progress and its logs (see :meth:`Simulator._start`)."""

    __slots__ = (
        "wall0", "steps", "t_max", "stop", "rng", "disturbance", "sensor", "p", "x", "s", "taup", "z", "t", "step",
        "t_step_start", "flag", "alpha", "foot", "clearance", "log", "violations", "impacts", "sections", "terrain",
        "n_refined", "n_tol_fail", "status", "reason",
    )  # fmt: skip


class _Log:
    """Sample log kept as blocks (packed states and sample outputs, one block per chunk), unpacked at the end."""

    def __init__(self, layout: _Layout):
        self.lay = layout
        self.blocks: list[tuple] = []
        self.t: list[float] = []  # last time of each block (cheap access to the latest time)

    def add_block(self, acc, out, step, foot):
        """Rows from packed states ``acc`` (n_acc, k) and the samples' outputs ``out`` (n_out, k)
        (see :class:`_Layout`).

        Kept as given, not copied: every caller passes (views of) arrays made for this chunk that
        nothing writes to afterwards; :meth:`arrays` concatenates them once at the end (copying each
        block here cost 5 % of a batched run; a chunk cut by an event keeps its whole array alive until
        the run ends, at most the samples the chunk computed).
        """
        if acc.shape[1] == 0:
            return
        self.blocks.append((acc, out, int(step), (float(foot[0]), float(foot[1]))))
        self.t.append(float(acc[0, -1]))

    def add(self, t, x, z, tau, grf, step, foot, y=None, d=None):
        """One row: state x (2n,), controller state z (n_z,), torque, force, and optionally y and d
        (NaN if not given).
        """
        lay = self.lay
        acc = np.zeros((lay.n_acc, 1))
        acc[0, 0] = t
        acc[lay.x, 0] = x
        acc[lay.z, 0] = np.asarray(z, dtype=float).reshape(lay.n_z)
        out = np.full((lay.n_out, 1), np.nan)
        out[lay.out_tau, 0] = tau
        out[lay.out_grf, 0] = grf
        if y is not None:
            out[lay.out_y, 0] = np.asarray(y, dtype=float).reshape(lay.n_y)
        if d is not None:
            out[lay.out_diag, 0] = np.asarray(d, dtype=float).reshape(lay.n_d)
        self.add_block(acc, out, step, foot)

    def arrays(self) -> dict:
        lay = self.lay
        if self.blocks:
            acc = np.concatenate([b[0] for b in self.blocks], axis=1)
            out = np.concatenate([b[1] for b in self.blocks], axis=1)
            rows = [b[0].shape[1] for b in self.blocks]
            step = np.repeat(np.array([b[2] for b in self.blocks], dtype=int), rows)
            foot = np.repeat(np.array([b[3] for b in self.blocks], dtype=float).reshape(-1, 2), rows, axis=0)
        else:
            acc, out = np.zeros((lay.n_acc, 0)), np.zeros((lay.n_out, 0))
            step, foot = np.zeros(0, dtype=int), np.zeros((0, 2))
        x = acc[lay.x].T
        return {
            "t": acc[0].copy(),
            "q": x[:, : lay.n].copy(),
            "dq": x[:, lay.n :].copy(),
            "torque": out[lay.out_tau].T.copy(),
            "grf": out[lay.out_grf].T.copy(),
            "step": step,
            "stance_foot": foot,
            "controller_state": acc[lay.z].T.copy(),
            "measurement": out[lay.out_y].T.copy(),
            "diagnostics": out[lay.out_diag].T.copy(),
        }


def simulate(
    model: HybridBipedModel,
    controller: Controller,
    q0,
    dq0,
    *,
    steps: int = 10,
    t_max: float | None = None,
    sample_time: float = 1e-3,
    sensor: Sensor | None = None,
    disturbance: Disturbance | None = None,
    terrain: Terrain | None = None,
    options: SimOptions | None = None,
    seed: int = 0,
    z0=None,
    progress: Callable[[float, int], None] | None = None,
    mode: str = "sampled",
) -> SimResult:
    """Simulate the hybrid closed loop (see :class:`Simulator` and the module docstring).

    ``Simulator(model, controller, ...).run(q0, dq0, ...)`` in one call.

    Parameters
    ----------
    model, controller, sample_time, sensor, disturbance, terrain, options, mode
        As for :class:`Simulator`.
    q0, dq0, steps, t_max, seed, z0, progress
        As for :meth:`Simulator.run`.

    Returns
    -------
    SimResult
        Sampled trajectory, impacts and how the run ended.
    """
    sim = Simulator(
        model,
        controller,
        sample_time=sample_time,
        sensor=sensor,
        disturbance=disturbance,
        terrain=terrain,
        options=options,
        mode=mode,
    )
    return sim.run(q0, dq0, steps=steps, t_max=t_max, seed=seed, z0=z0, progress=progress)


def integrate_swing(
    model: HybridBipedModel,
    q0,
    dq0,
    duration: float,
    *,
    torque=None,
    h: float = 1e-3,
    rtol: float = 1e-10,
    atol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the swing-phase dynamics alone (no events), with error control.

    Parameters
    ----------
    model : HybridBipedModel
    q0, dq0 : array_like (n,)
    duration : float
        Length of the interval (s).
    torque : array_like (n_u,), optional
        Constant torque (N m); zero (passive) by default.
    h : float
        Output interval (s); each interval is refined until the Dormand-Prince
        error estimate meets ``rtol``/``atol``.
    rtol, atol : float
        Relative and absolute tolerances of the error control.

    Returns
    -------
    t : ndarray (M,)
    x : ndarray (M, 2n)
        States (q, dq) at the output times.
    """
    n = model.n
    q0 = as_vector(q0, "q0", n)
    dq0 = as_vector(dq0, "dq0", n)
    duration = check_positive(duration, "duration")
    tau = np.zeros(model.n_u) if torque is None else as_vector(torque, "torque", model.n_u)
    sim = _PlantOnly(model, rtol=rtol, atol=atol, max_substep=h)
    k = max(1, int(round(duration / h)))
    ts = np.linspace(0.0, duration, k + 1)
    xs = np.zeros((k + 1, 2 * n))
    xs[0] = np.concatenate([q0, dq0])
    for i in range(k):
        xs[i + 1], nsub = sim._flow(ts[i], xs[i], tau, ts[i + 1] - ts[i], np.zeros(0))
        if nsub < 0:
            raise RuntimeError(f"integrate_swing: tolerance {rtol} not met at t = {ts[i]:.4f} s")
    return ts, xs


class _PlantOnly(Simulator):
    """Just the plant's flow (for :func:`integrate_swing`)."""

    def __init__(self, model, *, rtol, atol, max_substep):
        self.model = model
        self.n = int(model.n)
        self.n_u = int(model.n_u)
        self.continuous = False
        self.n_X = 2 * self.n
        self.disturbance = NoDisturbance()
        self.n_p, self.n_p_dist = 0, 0
        self.options = SimOptions(rtol=rtol, atol=atol, max_substep=max_substep, max_refine=12, compile=False)
        self._plant_cache = {}

    def _symbolic_parts(self, p):
        return self.disturbance, None
