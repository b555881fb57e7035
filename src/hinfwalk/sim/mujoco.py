"""MuJoCo (soft contact) as an independent engine for the closed-loop walk.

The rigid-contact simulator (:mod:`hinfwalk.sim.simulator`) integrates the
project's own model: a pinned stance foot, instantaneous rigid impacts. This
module runs the same sampled-data loop on MuJoCo, whose contacts are soft
(a spring-damper-like constraint of time constant ``timeconst`` and damping
ratio ``dampratio``, MuJoCo's ``solref``), whose feet may slip, bounce or
leave the ground, and whose impacts last a few milliseconds. Where the two
agree, the rigid idealization is validated; where they do not, MuJoCo's
contact forces, slip and time airborne say why.

The MJCF (:func:`make_mjcf`, :func:`build_model`)
-------------------------------------------------
Generated from a robot description (a :class:`~hinfwalk.model.PlanarBiped`,
its :class:`~hinfwalk.model.RobotDescription`, or RABBIT's
:class:`~hinfwalk.model.BipedParameters`). MuJoCo's x-z plane is the
project's x-y plane (y up becomes z up); gravity is ``(0, 0, -g)``. The tree
is the description's, rooted at the torso, independent of which leg is on
the ground; for RABBIT::

    torso (root: slide rootx, slide rootz, hinge rooty)
      femur0 (hinge hip0) -- tibia0 (hinge knee0) -- foot0 (sphere)
      femur1 (hinge hip1) -- tibia1 (hinge knee1) -- foot1 (sphere)

Leg links and joints are named by their role and leg (leg 0 = the
description's left leg, MuJoCo's first stance leg): ``femur0``, ``knee1``,
``leg0`` (three-link); other links keep their names. Every hinge turns about
(0, -1, 0), so a positive angle is counter-clockwise in the project's plane;
a joint of axis sign s and angle phi has the hinge angle h = s phi (RABBIT:
-q), and ``rooty`` is the torso's angle minus pi/2. With leg s the stance
leg and w the other, RABBIT's map reads:

=========  ==========================  ==========================
qpos       meaning                     project coordinates
=========  ==========================  ==========================
rootx/z    torso origin (the hip) (m)  stance foot + hip(q)
rooty      torso pitch phi (rad)       a_T - pi/2 = q1 + q2 + q3 - pi/2
hip_s      a_f,s - a_T                 -q3
knee_s     a_t,s - a_f,s               -q2
hip_w      a_f,w - a_T                 -q4
knee_w     a_t,w - a_f,w               -q5
=========  ==========================  ==========================

in general q = A_s qpos[2:] + b_s (a constant matrix per stance leg), so
the actuated coordinates map one to one (sign s) and the reflected rotor
inertia is MuJoCo's ``armature`` on the hinges. Links are capsules (for
contact with the ground and for pictures; their masses and inertias are
given explicitly, not computed from the geoms), feet are spheres of radius
``foot_radius`` whose centres are the project's point feet: the ground under
a foot is ``foot_radius`` below the foothold. Motors act on the actuated
hinges (gear 1); they have a control range only when a torque limit is given.
With ``scuffing = "ignored"`` (straight legs) the legs' last links do not
collide with the ground and the swing foot's patch is moved away while the
foot is at or behind ``strike_min_x`` (or more than 1 mm below the ground).

The ground
----------
Each foot touches only its own level *patch* (a box): frozen under the foot
while it is on the ground, and, while the foot swings, moved along under it
at the height of the virtual-slope polyline (SPEC section 3 item 7; the
rigid simulator's terrain): the swing foot of step k lands on the line of
slope alpha_k through the stance foot, on a level foothold, exactly as in
the rigid simulator. On flat ground the patches are at height 0 throughout
(a flat floor). The links (torso, femurs, tibias) collide with two long
boxes along the polyline through the stance foot (slope alpha_k ahead,
alpha_{k-1} behind); any such contact is a fall.

The loop (:class:`MuJoCoSimulator`)
-----------------------------------
The same sampled-data loop as the rigid simulator: at t_k = k h the sensor
reads the project state (q, dq) of the current stance leg (mapped from
MuJoCo's qpos, qvel), the controller's compiled update is called once, and
its torque is held over the sample while MuJoCo steps ``h / timestep``
times. Ground forces come from MuJoCo contact sensors (net force on each
foot). A touchdown is the first MuJoCo step at which the swing foot's normal
force exceeds ``touchdown_force`` after that foot has been off the ground:
the stance labels switch there (the motors keep pushing the same physical
joints, which is the rigid simulator's torque relabeling), and the
controller sees the contact flag, and its impact reset is applied, at the
first sample after it. The soft impact is over when the old stance foot is
off the ground and ``5 timeconst`` have passed; impact-map disturbances
(``ImpactPerturbation``: the post-impact velocities scaled by 1 + 5 %) are
applied to the project state at that instant, the soft counterpart of
changing the rigid impact map's output.

Samples in which nothing can happen (the swing foot well above the ground,
no impact under way, no Poincaré crossing, no velocity-dependent force) are
stepped by one MuJoCo call; the others MuJoCo step by MuJoCo step, with the
events (touchdown, lift-off, section crossing by linear interpolation
between MuJoCo steps) located to one MuJoCo step. A foot is off the ground
once its normal force has been zero for ``off_time`` (1 ms): a stiff soft
contact chatters at the micrometre level, which is not a lift-off.

The quiet samples (about 98 % of a walk's) run in C, one after the other
with no Python between MuJoCo's steps (:mod:`hinfwalk.sim._mujoco_quiet`:
the state map, the compiled sensor and controller through their C entry
points, the motor commands, ``mj_step``, the contact states and the fall
tests, with the same floating-point operations as the Python loop, so a run
is bitwise the same); Python takes the other samples. A 10-step walk runs
about 3x faster (RTF 18-20 against 6-7; 0.75 of its bare ``mj_step`` calls
against 0.26, ``bench/bench_floor.py``; sensor noise is drawn ahead as the
Python samples draw it). Runs with a force or a measurement offset, a
Python-only controller, or without a C compiler or MuJoCo's headers keep
the Python loop.

What the rigid model cannot show is recorded in ``SimResult.meta``: stance
slip (the displacement of the stance foot's material contact point,
``Δx_centre + r Δa_tibia``, i.e. rolling of the sphere removed), time
airborne (both feet off the ground), double-support durations, penetration
and peak normal force. Falls: the hip less than ``hip_min`` above the
stance foothold, a link (torso, femur, tibia) touching the ground, the
stance foot slipping more than ``max_slip``, the swing foot landing at or
behind ``strike_min_x`` from the stance foot (``scuffing = "fall"``; with
"ignored" such a touch is no impact, and the swing foot inside the ground
ahead of it is a fall), the old stance foot never lifting off, a step that
never ends, or MuJoCo becoming unstable.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace

import casadi as ca
import mujoco
import numpy as np

from .._casadi import FastFunction, compile_function
from .._validation import as_vector, check_positive
from ..control.base import Controller
from ..model.biped import PlanarBiped
from ..model.description import RobotDescription
from ..model.parameters import BipedParameters
from ._mujoco_quiet import HW_CHECK, HW_PYTHON, HW_UNSTABLE, QuietLoop
from .disturbances import CompositeDisturbance, Disturbance, NoDisturbance
from .loop import Engine
from .loop import estimate_keyword as _estimate
from .result import SimResult
from .sensors import JointSensor, Sensor
from .simulator import offset_expr_at
from .terrain import FlatGround, Terrain

__all__ = [
    "ContactSettings",
    "MuJoCoOptions",
    "MuJoCoSimulator",
    "make_mjcf",
    "build_model",
    "qpos_from_project",
    "project_from_qpos",
    "qpos_jacobian",
    "JOINT_NAMES",
]


#: MuJoCo's joints in qpos order (one degree of freedom each).
JOINT_NAMES = ("rootx", "rootz", "rooty", "hip0", "knee0", "hip1", "knee1")

_INTEGRATORS = ("Euler", "implicit", "implicitfast", "RK4")
_CONES = ("pyramidal", "elliptic")


def _check_number(
    value, name: str, low: float, high: float, *, low_open: bool = False, high_open: bool = False
) -> float:
    """``value`` as a finite float in the given range, or a ValueError naming ``name`` and the range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number; got {value!r}") from None
    lo_ok = v > low if low_open else v >= low
    hi_ok = v < high if high_open else v <= high
    if not (math.isfinite(v) and lo_ok and hi_ok):
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise ValueError(f"{name} must be in {lb}{low:g}, {high:g}{hb}; got {value!r}")
    return v


@dataclass(frozen=True)
class ContactSettings:
    """MuJoCo's contact model and time step (validated on construction).

    Attributes
    ----------
    timeconst : float
        Time constant (s) of the soft contact (MuJoCo ``solref[0]``), in
        [2 timestep, 0.1]. Default 4e-4 s, two MuJoCo steps (the stiffest
        contact MuJoCo integrates stably at this step): an impact then lasts
        about 2 ms, the feet sink 0.2 mm into the ground at impacts and slide
        0.04 mm while the impact stops their 2.2 m/s forward velocity, and
        every controller walks within 0.6 % of the rigid simulator's period
        (see :mod:`hinfwalk.experiments.validate`). Softer contact widens the
        gap (0.6 ms: up to 2 % for the velocity-feedback controllers with
        the contact-aware torque, which react to the mid-impact velocities
        at the first sample after a touchdown; 5 ms: 4 %). MuJoCo's own
        default, 0.02 s, lets the stance foot slip out of its cone at the
        first impact. Smaller is stiffer, closer to the rigid model.
    dampratio : float
        Damping ratio of the contact (``solref[1]``), in (0, 10]. Default 2
        (overdamped): with 1 (critical, MuJoCo's default) a foot landing at
        1 m/s rebounds, and both feet are off the ground for ~15 ms after each
        impact, which a rigid, inelastic impact does not do.
    friction : float
        Coulomb friction coefficient foot-ground, in (0, 10]. Default 0.6
        (SPEC section 2, the rigid simulator's friction cone).
    timestep : float
        MuJoCo time step (s), in (0, 2e-4]. Default 2e-4 s; the controller's
        sample time must be an integer multiple of it.
    foot_radius : float
        Radius (m) of the spherical feet, in (0, 0.05]. Default 1e-4 m: a
        sphere rolls, so its contact point moves forward by ``foot_radius``
        times the tibia's rotation (0.6 rad per step), which the project's
        point foot does not; with a 2 mm radius this alone lengthens the step
        by 0.26 % and changes the joint trajectories by 2e-3 rad within a
        step. The contact stiffness does not depend on the radius.
    impratio : float
        MuJoCo's ratio of frictional to normal constraint impedance, in
        [1, 1000]. Default 10 (with the elliptic cone): friction harder than
        the normal direction, 10 % less slip at impacts than with 1.
    cone : {"elliptic", "pyramidal"}
        Friction cone model. Default "elliptic" (the pyramidal cone makes the
        feet chatter off the ground at this stiffness).
    integrator : {"implicitfast", "Euler", "implicit", "RK4"}
        MuJoCo's integrator. Default "implicitfast" (identical to "Euler"
        here: the model has no joint damping).
    solimp : tuple of 3 floats
        MuJoCo ``solimp`` (d0, dwidth, width): impedance from d0 at zero
        penetration to dwidth at ``width`` (m). Default (0.9, 0.95, 0.001),
        MuJoCo's default.
    noslip_iterations : int
        MuJoCo's noslip post-processing iterations, in [0, 1000]. Default 0
        (it does not change the slip at impacts here: that slip is the soft
        velocity constraint stopping the foot over ~timeconst, not creep).
    """

    timeconst: float = 4e-4
    dampratio: float = 2.0
    friction: float = 0.6
    timestep: float = 2e-4
    foot_radius: float = 1e-4
    impratio: float = 10.0
    cone: str = "elliptic"
    integrator: str = "implicitfast"
    solimp: tuple[float, float, float] = (0.9, 0.95, 0.001)
    noslip_iterations: int = 0

    def __post_init__(self):
        ts = _check_number(self.timestep, "contact.timestep", 0.0, 2e-4, low_open=True)
        tc = _check_number(self.timeconst, "contact.timeconst", 0.0, 0.1, low_open=True)
        if tc < 2 * ts * (1 - 1e-12):
            raise ValueError(
                f"contact.timeconst must be in [2 * timestep = {2 * ts:g}, "
                "0.1] s (MuJoCo needs at least two steps per contact "
                f"time constant); got {self.timeconst!r}"
            )
        _check_number(self.dampratio, "contact.dampratio", 0.0, 10.0, low_open=True)
        _check_number(self.friction, "contact.friction", 0.0, 10.0, low_open=True)
        _check_number(self.foot_radius, "contact.foot_radius", 0.0, 0.05, low_open=True)
        _check_number(self.impratio, "contact.impratio", 1.0, 1000.0)
        if (
            isinstance(self.noslip_iterations, bool)
            or int(self.noslip_iterations) != self.noslip_iterations
            or not 0 <= self.noslip_iterations <= 1000
        ):
            raise ValueError(
                f"contact.noslip_iterations must be an integer in [0, 1000]; got {self.noslip_iterations!r}"
            )
        if self.cone not in _CONES:
            raise ValueError(f"contact.cone must be one of {list(_CONES)}; got {self.cone!r}")
        if self.integrator not in _INTEGRATORS:
            raise ValueError(f"contact.integrator must be one of {list(_INTEGRATORS)}; got {self.integrator!r}")
        try:
            si = tuple(float(v) for v in self.solimp)
        except (TypeError, ValueError):
            raise ValueError(f"contact.solimp must be 3 numbers (d0, dwidth, width); got {self.solimp!r}") from None
        if len(si) != 3:
            raise ValueError(f"contact.solimp must be 3 numbers (d0, dwidth, width); got {self.solimp!r}")
        _check_number(si[0], "contact.solimp[0] (d0)", 0.0, 1.0, low_open=True, high_open=True)
        _check_number(si[1], "contact.solimp[1] (dwidth)", 0.0, 1.0, low_open=True, high_open=True)
        _check_number(si[2], "contact.solimp[2] (width, m)", 0.0, 1.0, low_open=True)
        object.__setattr__(self, "solimp", si)

    def as_dict(self) -> dict:
        """Plain dictionary of the settings."""
        d = asdict(self)
        d["solimp"] = list(self.solimp)
        return d


@dataclass(frozen=True)
class MuJoCoOptions:
    """Event and fall detection of :class:`MuJoCoSimulator` (validated on construction).

    Attributes
    ----------
    touchdown_force : float
        Normal force (N) on the swing foot above which it has touched down,
        in (0, 1000]. Default 1 N.
    max_slip : float
        Fall if the stance foot's contact point slips farther than this (m)
        from where it touched down, in (0, 1]. Default 0.02 m.
    hip_min : float or None
        Fall if the hip is less than this (m) above the stance foothold;
        default half the leg length (the rigid simulator's bound).
    max_step_time : float
        Fall if a step lasts longer than this (s), > 0. Default 2 s.
    max_double_support : float
        Fall ("new swing foot does not lift off") if the old stance foot is
        still on the ground this long (s) after a touchdown, > 0. Default 0.1 s.
    off_time : float
        A foot has left the ground once its normal force has been zero for
        this long (s), in (0, 0.05]: a stiff soft contact chatters (the foot
        leaves the ground by micrometres for a MuJoCo step or two), which is
        not a lift-off. Default 1 ms. The time of the lift-off is that of the
        first zero-force step.
    section : float or None
        Record crossings of the Poincaré section theta = ``section``
        (decreasing theta), interpolated between MuJoCo steps; None to skip.
    compile : bool
        Compile the controller and sensor functions to C (else CasADi's VM).
    """

    touchdown_force: float = 1.0
    max_slip: float = 0.02
    hip_min: float | None = None
    max_step_time: float = 2.0
    max_double_support: float = 0.1
    off_time: float = 1e-3
    section: float | None = math.pi / 2
    compile: bool = True

    def __post_init__(self):
        _check_number(self.touchdown_force, "options.touchdown_force", 0.0, 1000.0, low_open=True)
        _check_number(self.max_slip, "options.max_slip", 0.0, 1.0, low_open=True)
        if self.hip_min is not None:
            _check_number(self.hip_min, "options.hip_min", 0.0, 10.0)
        check_positive(self.max_step_time, "options.max_step_time")
        check_positive(self.max_double_support, "options.max_double_support")
        _check_number(self.off_time, "options.off_time", 0.0, 0.05, low_open=True)
        if self.section is not None:
            _check_number(self.section, "options.section", -math.pi, 2 * math.pi)


# ----------------------------------------------------------------------------------------------
# MJCF
# ----------------------------------------------------------------------------------------------
_ROOT_RADIUS, _LINK_RADIUS, _LAST_RADIUS = 0.04, 0.025, 0.02  # capsules: torso, leg/other links, the legs' last links
# the last leg link's capsule stops this far (m) above the foot centre (the foot sphere is the only contact there)
_TIBIA_GAP = 0.06
_PATCH_HALF = (0.06, 0.2, 0.05)  # foothold patch half-sizes (m): x, y, z
_SEGMENT_HALF = (3.0, 0.3, 0.5)  # polyline segment boxes (links only)
_HIDDEN = -50.0  # m: a patch moved this far down no longer touches its foot (scuffing "ignored")
_BURIED = 1e-3  # m: a swing foot this far below the ground ahead of strike_min_x is inside it (scuffing "ignored")


class _Layout:
    """The MJCF tree of a description and the maps between MuJoCo's (qpos, qvel) and the project state.

    MuJoCo's body frame of link l is the link's description frame rotated by
    -delta_l (delta_torso = pi/2, delta_child = delta_parent + joint.angle),
    so that at zero joint angles every body frame is aligned with the
    torso's and, for RABBIT, the tree is today's (the torso along +z, the
    legs along -z). A hinge turns about (0, -1, 0) (counter-clockwise in the
    project's plane) by h = sign(axis) * phi; ``rooty`` is the torso's
    description angle minus pi/2.
    """

    def __init__(self, model):
        if isinstance(model, BipedParameters):
            model = PlanarBiped(model)
        elif isinstance(model, RobotDescription):
            model = PlanarBiped(model)
        if not isinstance(model, PlanarBiped):
            raise TypeError(
                f"params must be a PlanarBiped, RobotDescription or BipedParameters, got {type(model).__name__}"
            )
        d, topo = model.description, model.topology
        self.model, self.description, self.topology = model, d, topo
        n = topo.n
        self.n, self.n_u, self.nv = n, topo.n_u, n + 2
        root = next(lk for lk in d.links if lk.parent is None)
        self.root = root.name
        legs = (list(d.legs.left), list(d.legs.right))
        self.legs = legs
        self._name_bodies(d, legs)
        self._tree_order(d, legs)
        self._coordinate_maps(d, topo, legs)
        self._foot_chains(d, topo, legs, root)
        self._motors(model, d, topo, legs)

    def _name_bodies(self, d, legs) -> None:
        """MuJoCo names: leg links and joints by role and leg index (femur0, knee1), others by name."""
        from ..model.topology import leg_point_role

        side_of = {name: (i, side) for i, side in enumerate(("left", "right")) for name in legs[i]}
        # MuJoCo names: leg links and joints by role and leg index (femur0, knee1), other links by name
        self.body_name, self.joint_name = {}, {}
        for lk in d.links:
            if lk.name in side_of:
                i, side = side_of[lk.name]
                self.body_name[lk.name] = f"{leg_point_role(lk.name, side)}{i}"
                self.joint_name[lk.joint.name] = f"{leg_point_role(lk.joint.name, side)}{i}"
            else:
                self.body_name[lk.name] = lk.name
                if lk.joint is not None:
                    self.joint_name[lk.joint.name] = lk.joint.name

    def _tree_order(self, d, legs) -> None:
        """The bodies depth first (leg 0, leg 1, the other branches): the qpos order of the hinges."""
        from ..model.topology import exact_unit

        # tree order (depth first: leg 0, leg 1, then the other branches) = qpos order of the hinges
        children = {lk.name: [c.name for c in d.links if c.parent == lk.name] for lk in d.links}
        first = [legs[0][0], legs[1][0]]
        order: list[str] = []

        def visit(name):
            order.append(name)
            kids = children[name]
            if name == self.root:
                kids = first + [c for c in kids if c not in first]
            for c in kids:
                visit(c)

        visit(self.root)
        self.order = order
        self.delta = {self.root: math.pi / 2}
        for name in order[1:]:
            lk = d.link(name)
            self.delta[name] = self.delta[lk.parent] + lk.joint.angle
        self.unit = {name: exact_unit(a) for name, a in self.delta.items()}
        self.qidx = {d.link(name).joint.name: 3 + i for i, name in enumerate(order[1:])}  # qpos index of each joint
        self.jsign = {lk.joint.name: lk.joint.sign for lk in d.links if lk.joint is not None}
        self.joint_names = ("rootx", "rootz", "rooty") + tuple(
            self.joint_name[d.link(nm).joint.name] for nm in order[1:]
        )

    def _coordinate_maps(self, d, topo, legs) -> None:
        """The affine maps between MuJoCo's qpos and the model's coordinates, for each stance leg."""
        n = topo.n
        # the model's coordinates for each MuJoCo stance leg
        jm = {}
        for a, b in zip(*legs):
            jm[d.link(a).joint.name], jm[d.link(b).joint.name] = d.link(b).joint.name, d.link(a).joint.name
        kT = topo.link_names.index(self.root)
        self.kT = kT
        cT = math.atan2(topo.units[kT].imag, topo.units[kT].real)
        self.rooty0 = cT - math.pi / 2  # rooty = a_T + c_T - pi/2
        self.coord_joint = []  # [stance][k-1] -> description joint of coordinate k
        for s in (0, 1):
            names = list(topo.coordinate_joints)
            self.coord_joint.append([jm.get(j, j) if s == 1 else j for j in names])
        # q = A qpos[2:] + b (and dq = A qvel[2:]): q_k = sign * h; q_0 = a_T - T[kT, 1:] @ q[1:]
        self.A, self.b = [], []
        for s in (0, 1):
            A = np.zeros((n, n))
            for k in range(1, n):
                j = self.coord_joint[s][k - 1]
                A[k, self.qidx[j] - 2] = self.jsign[j]
            A[0, 0] = 1.0
            A[0] -= topo.T[kT, 1:] @ A[1:]
            b = np.zeros(n)
            b[0] = -self.rooty0
            self.A.append(A)
            self.b.append(b)
        self.A_inv = [np.linalg.inv(A) for A in self.A]
        # the same map in plain Python: q_k = sign * qpos[idx] (k >= 1), q_0 = rooty - rooty0 - sum_k T[kT, k] q_k
        self.fast = []
        for s in (0, 1):
            rows = []
            for k in range(1, n):
                j = self.coord_joint[s][k - 1]
                rows.append((self.qidx[j], float(self.jsign[j]), float(topo.T[kT, k])))
            self.fast.append(rows)
        self.phase = [topo.phase_row @ A for A in self.A]
        self.phase0 = [float(topo.phase_row @ b) for b in self.b]

    def _foot_chains(self, d, topo, legs, root) -> None:
        """The root's weights, each leg's chain from the root and the hip's position."""
        kT = self.kT
        # the torso's origin (MuJoCo's root) relative to the stance foot: sum_j w_j e^{i a_j}
        self.w_root = topo.rows[f"o{kT}"].copy()
        self.T = topo.T
        # each leg's chain from the root for the foot state: (qpos index, joint angle, joint origin in the parent's
        # frame)
        foot = complex(*d.legs.foot)
        self.foot = foot
        self.chains = []
        for leg in legs:
            steps = []
            for name in leg:
                lk = d.link(name)
                o = lk.joint.origin if lk.joint.origin is not None else (d.link(lk.parent).length, 0.0)
                steps.append((self.qidx[lk.joint.name], lk.joint.angle, float(o[0]), float(o[1])))
            self.chains.append(steps)
        # the hip relative to the root, in the torso's description frame (the legs' attachment by default)
        self.hip_local = complex(
            *next(
                (p.position for p in d.points if p.name == "hip"), d.link(legs[0][0]).joint.origin or (root.length, 0.0)
            )
        )

    def _motors(self, model, d, topo, legs) -> None:
        """Motors, armatures and the link geoms whose ground contact is a fall."""
        order, n = self.order, topo.n
        # motors: one per actuated joint in qpos order; command = sign * tau[torque index of its coordinate]
        self.motors = [d.link(nm).joint.name for nm in order[1:] if d.link(nm).joint.actuated]
        act = [k for k in range(1, n) if topo.B[k].any()]
        col = {k: c for c, k in enumerate(act)}
        self.ctrl_index, self.ctrl_sign = [], []
        for s in (0, 1):
            coord_of = {j: k + 1 for k, j in enumerate(self.coord_joint[s])}
            self.ctrl_index.append(np.array([col[coord_of[j]] for j in self.motors], dtype=int))
            self.ctrl_sign.append(np.array([float(self.jsign[j]) for j in self.motors]))
        cj = list(
            topo.coordinate_joints
        )  # every joint is a coordinate (the left leg's as stance, the right's as swing)
        self.armature = {
            lk.joint.name: float(topo.rotor[1 + cj.index(lk.joint.name)]) for lk in d.links if lk.joint is not None
        }
        self.scuffing, self.strike_min_x = model.scuffing, model.strike_min_x
        # link geoms: touching the ground is a fall (the legs' last links excepted when scuffing is ignored)
        self.last_links = {legs[0][-1], legs[1][-1]}
        self.link_geoms = tuple(
            self.body_name[nm] for nm in order if not (self.scuffing == "ignored" and nm in self.last_links)
        )

    # -- state maps ---------------------------------------------------------------------------
    def root_rel(self, q):
        """Root (torso origin) relative to the stance foot (2,) and its Jacobian (2, n)."""
        a = self.T @ q
        e = np.exp(1j * a)
        z = self.w_root * e
        p = complex(z.sum())
        dz = (1j * z) @ self.T
        return np.array([p.real, p.imag]), np.vstack([dz.real, dz.imag])

    def qpos_jacobian(self, q, s):
        n = self.n
        _, J = self.root_rel(q)
        T = np.zeros((n + 2, n + 2))
        T[0, :n], T[0, n] = J[0], 1.0
        T[1, :n], T[1, n + 1] = J[1], 1.0
        T[2:, :n] = self.A_inv[s]
        return T

    def from_project(self, q, dq, s, foot, foot_v):
        root, _ = self.root_rel(q)
        qpos = np.zeros(self.nv)
        qpos[0:2] = foot + root
        qpos[2:] = self.A_inv[s] @ (q - self.b[s])
        qvel = self.qpos_jacobian(q, s) @ np.concatenate([dq, foot_v])
        return qpos, qvel

    def project(self, qpos, qvel, s):
        A = self.A[s]
        q = A @ qpos[2:] + self.b[s]
        dq = A @ qvel[2:]
        fx, fy, vx, vy = self.foot_state(qpos, qvel, s)  # the stance foot down the torso-rooted chain
        return q, dq, np.array([fx, fy]), np.array([vx, vy])

    def project_x(self, qpos, qvel, s):
        """Fast form of :meth:`project`: x = (q, dq) (2 n,) and the stance foot centre (x, y)."""
        P, V = qpos.tolist(), qvel.tolist()
        q, dq = [0.0], [0.0]
        a0, da0 = P[2] - self.rooty0, V[2]
        for idx, sign, t in self.fast[s]:
            qk, dqk = sign * P[idx], sign * V[idx]
            q.append(qk)
            dq.append(dqk)
            a0 -= t * qk
            da0 -= t * dqk
        q[0], dq[0] = a0, da0
        fx, fy, _, _ = self._foot(P, V, s)
        return np.array(q + dq), (fx, fy)

    def theta(self, qpos, s) -> float:
        return float(self.phase[s] @ qpos[2:]) + self.phase0[s]

    def foot_state(self, qpos, qvel, leg):
        """Centre (x, y) (m) and velocity (m/s) of foot ``leg`` from qpos, qvel (project plane)."""
        return self._foot(qpos.tolist(), qvel.tolist(), leg)

    def _foot(self, P, V, leg):
        b = P[2] + math.pi / 2
        w = V[2]
        px, py, vx, vy = P[0], P[1], V[0], V[1]
        for idx, ang, ox, oy in self.chains[leg]:
            c, sn = math.cos(b), math.sin(b)
            rx, ry = c * ox - sn * oy, sn * ox + c * oy
            px, py, vx, vy = px + rx, py + ry, vx - w * ry, vy + w * rx
            b += ang + P[idx]
            w += V[idx]
        c, sn = math.cos(b), math.sin(b)
        fx, fy = self.foot.real, self.foot.imag
        rx, ry = c * fx - sn * fy, sn * fx + c * fy
        return (px + rx, py + ry, vx - w * ry, vy + w * rx)

    def hip_height(self, qpos) -> float:
        b = qpos[2] + math.pi / 2
        return float(qpos[1] + math.sin(b) * self.hip_local.real + math.cos(b) * self.hip_local.imag)


_LAYOUTS: dict[str, _Layout] = {}


def _layout(model) -> _Layout:
    """The (cached) layout of a PlanarBiped, RobotDescription or BipedParameters."""
    if isinstance(model, _Layout):
        return model
    if isinstance(model, PlanarBiped):
        key = model.digest
    elif isinstance(model, RobotDescription):
        key = model.digest()
    elif isinstance(model, BipedParameters):
        from ..model.description import description_from_parameters

        key = description_from_parameters(model).digest()
    else:
        raise TypeError(
            f"params must be a PlanarBiped, RobotDescription or BipedParameters, got {type(model).__name__}"
        )
    lay = _LAYOUTS.get(key)
    if lay is None:
        lay = _LAYOUTS[key] = _Layout(model)
    return lay


def make_mjcf(params, contact: ContactSettings | None = None, *, torque_limit: float | None = None) -> str:
    """The MJCF of the biped (see the module docstring for the tree and the coordinates).

    Parameters
    ----------
    params : PlanarBiped, RobotDescription or BipedParameters
        The robot: links (masses kg, lengths m, inertias kg m^2, CoMs), joints,
        rotor inertias (MuJoCo's ``armature``), gravity.
    contact : ContactSettings, optional
        Contact model and time step; default :class:`ContactSettings()`.
    torque_limit : float, optional
        Control range (N m) of every motor, > 0; None (default) for no limit.

    Returns
    -------
    str
        The MJCF document.
    """
    lay = _layout(params)
    d = lay.description
    c = contact if contact is not None else ContactSettings()
    if not isinstance(c, ContactSettings):
        raise TypeError(f"contact must be a ContactSettings, got {type(c).__name__}")
    if torque_limit is not None:
        torque_limit = _check_number(torque_limit, "torque_limit", 0.0, 1e4, low_open=True)
    r = c.foot_radius
    f = lambda x: repr(float(x))  # noqa: E731  (exact decimal round trip)
    solref = f"{f(c.timeconst)} {f(c.dampratio)}"
    solimp = " ".join(f(v) for v in c.solimp)

    def vec(name, z: complex) -> str:
        v = lay.unit[name] * z  # description frame -> MuJoCo body frame (project plane x, y = MuJoCo x, z)
        return f"{f(v.real)} 0 {f(v.imag)}"

    def inertial(name, lk):
        # planar: only the inertia about y matters; x and z equal to keep MuJoCo's triangle inequality
        i = max(float(lk.inertia), 1e-12)  # a point mass (zero inertia): MuJoCo needs a positive one
        return f'<inertial pos="{vec(name, complex(*lk.com))}" mass="{f(lk.mass)}" diaginertia="{f(i)} {f(i)} {f(i)}"/>'

    lim = f' ctrllimited="true" ctrlrange="{f(-torque_limit)} {f(torque_limit)}"' if torque_limit is not None else ""

    def body(name, indent):
        lk = d.link(name)
        pad = " " * indent
        bname = lay.body_name[name]
        last = name in lay.last_links
        leg = 0 if name in lay.legs[0] else 1
        if lk.parent is None:
            head = (
                f'{pad}<body name="{bname}" pos="0 0 0">\n'
                f'{pad}  <joint name="rootx" type="slide" axis="1 0 0"/>\n'
                f'{pad}  <joint name="rootz" type="slide" axis="0 0 1"/>\n'
                f'{pad}  <joint name="rooty" type="hinge" axis="0 -1 0"/>\n'
            )
            radius = _ROOT_RADIUS
        else:
            par = lk.parent
            o = lk.joint.origin if lk.joint.origin is not None else (d.link(par).length, 0.0)
            jn = lay.joint_name[lk.joint.name]
            head = (
                f'{pad}<body name="{bname}" pos="{vec(par, complex(*o))}">\n'
                f'{pad}  <joint name="{jn}" type="hinge" axis="0 -1 0" armature="{f(lay.armature[lk.joint.name])}"/>\n'
            )
            radius = _LAST_RADIUS if last else _LINK_RADIUS
        end = complex(lk.length, 0.0)
        if last:
            foot = lay.foot
            end = foot * max(1.0 - _TIBIA_GAP / abs(foot), 0.5)
        ground = ' contype="0"' if (last and lay.scuffing == "ignored") else ""
        out = head + f"{pad}  {inertial(name, lk)}\n"
        out += f'{pad}  <geom name="{bname}" class="link" fromto="0 0 0 {vec(name, end)}" size="{radius}"{ground}/>\n'
        if last:
            out += (
                f'{pad}  <geom name="foot{leg}" class="foot" type="sphere" '
                f'pos="{vec(name, lay.foot)}" size="{f(r)}" contype="{1 << (2 * leg)}"/>\n'
            )
        kids = [c.name for c in d.links if c.parent == name]
        if lk.parent is None:
            first = [lay.legs[0][0], lay.legs[1][0]]
            kids = first + [k for k in kids if k not in first]
        for k in kids:
            out += body(k, indent + 2)
        return out + f"{pad}</body>\n"

    px, py, pz = _PATCH_HALF
    sx, sy, sz = _SEGMENT_HALF
    motors = "\n".join(
        f'    <motor name="{lay.joint_name[j]}" joint="{lay.joint_name[j]}" gear="1"{lim}/>' for j in lay.motors
    )
    links = "\n".join(f'    <contact name="touch_{g}" geom1="{g}" data="found" num="1"/>' for g in lay.link_geoms)
    tree = body(lay.root, 4).rstrip("\n")
    return f"""<mujoco model="hinfwalk_{d.name}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{f(c.timestep)}" gravity="0 0 {f(-d.gravity)}" integrator="{c.integrator}" cone="{c.cone}" \
impratio="{f(c.impratio)}" noslip_iterations="{int(c.noslip_iterations)}"/>
  <size memory="4M"/>
  <default>
    <geom solref="{solref}" solimp="{solimp}" friction="{f(c.friction)} 0 0" condim="3" rgba="0.6 0.6 0.7 1"/>
    <default class="link"><geom type="capsule" contype="2" conaffinity="0"/></default>
    <default class="foot"><geom conaffinity="0" rgba="0.8 0.3 0.3 1"/></default>
    <default class="ground"><geom type="box" contype="0" rgba="0.4 0.5 0.4 1"/></default>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <body name="patch0" mocap="true" pos="0 0 {f(-r - pz)}">\
<geom name="patch0" class="ground" size="{px} {py} {pz}" conaffinity="3"/></body>
    <body name="patch1" mocap="true" pos="0 0 {f(-r - pz)}">\
<geom name="patch1" class="ground" size="{px} {py} {pz}" conaffinity="6"/></body>
    <body name="ground_ahead" mocap="true" pos="{sx} 0 {f(-r - sz)}">\
<geom name="ground_ahead" class="ground" size="{sx} {sy} {sz}" conaffinity="2" rgba="0.5 0.5 0.5 0.3"/></body>
    <body name="ground_behind" mocap="true" pos="{-sx} 0 {f(-r - sz)}">\
<geom name="ground_behind" class="ground" size="{sx} {sy} {sz}" conaffinity="2" rgba="0.5 0.5 0.5 0.3"/></body>
{tree}
  </worldbody>
  <actuator>
{motors}
  </actuator>
  <sensor>
    <contact name="contact0" geom1="foot0" data="force" reduce="netforce" num="1"/>
    <contact name="contact1" geom1="foot1" data="force" reduce="netforce" num="1"/>
{links}
  </sensor>
</mujoco>
"""


def build_model(
    params, contact: ContactSettings | None = None, *, torque_limit: float | None = None
) -> tuple[str, mujoco.MjModel]:
    """The MJCF (:func:`make_mjcf`) and its compiled ``mujoco.MjModel``.

    Parameters
    ----------
    params, contact, torque_limit
        As for :func:`make_mjcf`.

    Returns
    -------
    xml : str
    model : mujoco.MjModel
    """
    xml = make_mjcf(params, contact, torque_limit=torque_limit)
    return xml, mujoco.MjModel.from_xml_string(xml)


# ----------------------------------------------------------------------------------------------
# The state map: MuJoCo (qpos, qvel) <-> project (q, dq) and stance foot, for a stance leg
# ----------------------------------------------------------------------------------------------
def _check_stance(stance) -> int:
    if stance not in (0, 1) or isinstance(stance, bool):
        raise ValueError(f"stance must be 0 or 1 (the index of the leg on the ground); got {stance!r}")
    return int(stance)


def qpos_jacobian(params, q, stance: int) -> np.ndarray:
    """T = d qpos / d q_e (n + 2, n + 2) at q (q_e = (q, x_st, y_st)); qvel = T dq_e.

    Parameters
    ----------
    params : PlanarBiped, RobotDescription or BipedParameters
    q : array_like (n,)
        Project coordinates (rad) of stance leg ``stance``.
    stance : {0, 1}
        MuJoCo's index of the stance leg.
    """
    lay = _layout(params)
    q = as_vector(q, "q", lay.n)
    return lay.qpos_jacobian(q, _check_stance(stance))


def qpos_from_project(
    params, q, dq, stance: int, foot=(0.0, 0.0), foot_velocity=(0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's (qpos, qvel) (n + 2,), (n + 2,) of a project state.

    Parameters
    ----------
    params : PlanarBiped, RobotDescription or BipedParameters
    q, dq : array_like (n,)
        Project coordinates (rad) and velocities (rad/s) of stance leg ``stance``.
    stance : {0, 1}
        Which MuJoCo leg is the stance leg.
    foot, foot_velocity : array_like (2,)
        Stance-foot (sphere centre) position (m) and velocity (m/s) in the
        project's plane (x forward, y up = MuJoCo's z).
    """
    lay = _layout(params)
    q = as_vector(q, "q", lay.n)
    dq = as_vector(dq, "dq", lay.n)
    foot = as_vector(foot, "foot", 2)
    foot_velocity = as_vector(foot_velocity, "foot_velocity", 2)
    s = _check_stance(stance)
    return lay.from_project(q, dq, s, foot, foot_velocity)


def project_from_qpos(params, qpos, qvel, stance: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Project coordinates of stance leg ``stance`` from MuJoCo's state (inverse of :func:`qpos_from_project`).

    Parameters
    ----------
    params : PlanarBiped, RobotDescription or BipedParameters
        The robot (as for :func:`make_mjcf`).
    qpos, qvel : (nv,) array_like
        MuJoCo's positions and velocities.
    stance : {0, 1}
        The MuJoCo leg on the ground.

    Returns
    -------
    q, dq : ndarray (n,)
        Coordinates (rad) and velocities (rad/s), stance-labeled (SPEC section 1).
    foot, foot_velocity : ndarray (2,)
        Stance-foot centre position (m) and velocity (m/s), x forward, y up.
    """
    lay = _layout(params)
    qpos = as_vector(qpos, "qpos", lay.nv)
    qvel = as_vector(qvel, "qvel", lay.nv)
    s = _check_stance(stance)
    return lay.project(qpos, qvel, s)


# ----------------------------------------------------------------------------------------------
# The simulator
# ----------------------------------------------------------------------------------------------
def _offset_expr(disturbance: Disturbance, t, n: int):
    """The measurement offset and its rate (2 n,) at the symbol ``t`` (the rigid simulator's helper, sized for n)."""
    return offset_expr_at(disturbance, t, n)


def _parts(disturbance: Disturbance) -> list[Disturbance]:
    if isinstance(disturbance, CompositeDisturbance):
        out = []
        for p in disturbance.parts:
            out.extend(_parts(p))
        return out
    return [disturbance]


def _quat_pitch(alpha: float) -> np.ndarray:
    """Quaternion of a rotation by ``alpha`` (rad) about (0, -1, 0): local x rises with slope alpha."""
    return np.array([math.cos(alpha / 2), 0.0, -math.sin(alpha / 2), 0.0])


class MuJoCoSimulator(Engine):
    """The sampled-data closed loop on MuJoCo (soft contact); same interface and result as
    :class:`~hinfwalk.sim.Simulator`.

    Parameters
    ----------
    model : PlanarBiped
        The project's model: its parameters generate the MJCF, its kinematics
        serve the sensor and the controller (as on the rigid simulator).
    controller : Controller
        Any controller; its compiled ``casadi_update`` is called once per
        sample (``update`` for a Python-only controller).
    sample_time : float
        Controller sample time h (s), in (0, 0.1], an integer multiple of
        ``contact.timestep``.
    sensor : Sensor, optional
        Default: joint encoders giving q (and dq if the controller needs them).
        Sensors are used unchanged (see Notes for the IMU).
    disturbance : Disturbance, optional
        Mapped onto MuJoCo: generalized forces (hip force, joint friction,
        random forces) as ``qfrc_applied = T^-T w_e`` (T = d qpos / d q_e;
        a hip force becomes exactly (f_x, f_y) on the root slides), evaluated
        at every MuJoCo step if they depend on the velocities (friction) or
        near contact events, else once per sample; measurement offsets
        unchanged; impact changes (``ImpactPerturbation``) applied to the
        project state when the soft impact is over.
    terrain : Terrain, optional
        Virtual slopes per step, as level footholds on the polyline (module
        docstring). Default flat ground.
    contact : ContactSettings, optional
        MuJoCo's contact model and time step.
    options : MuJoCoOptions, optional
        Touchdown and fall detection.
    torque_limit : float, optional
        Control range (N m) of the motors in the MJCF; None for none (the
        controller's own saturation, if any, still applies).
    timestep : float, optional
        Shorthand for ``contact.timestep`` (s): overrides it if given.

    Notes
    -----
    * Project state at a sample: (q, dq) of the current stance leg from
      :func:`project_from_qpos`; during the few milliseconds of double
      support after a touchdown they are already in the new stance labels
      (the new stance foot is not yet at rest).
    * ``impact_q_minus``/``impact_dq_minus`` are the state at the touchdown
      step (old labels); ``impact_q_plus``/``impact_dq_plus`` the state (new
      labels) at the end of the soft impact (the old stance foot off the
      ground and ``5 timeconst`` after the touchdown); ``impact_impulse`` the
      integral (N s) of the new stance foot's ground force from the
      touchdown to then (its weight-bearing part, about m g 5 timeconst,
      included). ``meta["double_support_ms"]``: touchdown to the old stance
      foot's lift-off.
    * ``grf`` at a sample is MuJoCo's force (F_x, F_y) on the stance foot
      over the first MuJoCo step of the sample (torque tau_k applied).
    * IMU sensors: the sensor's own formula computes the hip acceleration
      from the rigid model at MuJoCo's state (it cannot read MuJoCo's
      accelerations through the sensor interface); at the first sample after
      a touchdown its ``on_impact`` gets the touchdown state and the current
      state. This is approximate during the soft impact.
    * :meth:`run` and :meth:`run_batch` are the shared loop of
      :class:`~hinfwalk.sim.loop.Engine` (same arguments and result as the
      rigid engine's; a batch runs one run after the other, each bit for bit
      its single run). A run of ``steps`` touchdowns goes on until the old
      stance foot has left the ground after the last one (the end of that
      soft impact), so that the last impact is recorded whole; ``progress``
      is called every 100 samples. MuJoCo's diagnostics are in ``meta``
      (``stance_slip_mm``, ``airborne_ms``, ``double_support_ms``,
      ``max_penetration_mm``, ``peak_normal_force``, ``contact`` ...).
    """

    engine_name = "mujoco"
    lockstep = False  # the runs of a batch share the MuJoCo data: one after the other

    def __init__(
        self,
        model: PlanarBiped,
        controller: Controller,
        *,
        sample_time: float = 1e-3,
        sensor: Sensor | None = None,
        disturbance: Disturbance | None = None,
        terrain: Terrain | None = None,
        contact: ContactSettings | None = None,
        options: MuJoCoOptions | None = None,
        torque_limit: float | None = None,
        timestep: float | None = None,
    ):
        if not isinstance(model, PlanarBiped):
            raise TypeError(f"model must be a PlanarBiped, got {type(model).__name__}")
        if not isinstance(controller, Controller):
            raise TypeError(f"controller must be a hinfwalk.control.Controller, got {type(controller).__name__}")
        h = check_positive(sample_time, "sample_time")
        if h > 0.1:
            raise ValueError(f"sample_time must be in (0, 0.1] s; got {sample_time!r}")
        contact = contact if contact is not None else ContactSettings()
        if not isinstance(contact, ContactSettings):
            raise TypeError(f"contact must be a ContactSettings, got {type(contact).__name__}")
        if timestep is not None:
            contact = replace(contact, timestep=timestep)
        self.contact = contact
        self.options = options if options is not None else MuJoCoOptions()
        if not isinstance(self.options, MuJoCoOptions):
            raise TypeError(f"options must be a MuJoCoOptions, got {type(self.options).__name__}")
        n_sub = h / contact.timestep
        if abs(n_sub - round(n_sub)) > 1e-9 * max(1.0, n_sub) or round(n_sub) < 1:
            raise ValueError(
                f"sample_time = {h!r} s must be an integer multiple of contact.timestep = {contact.timestep!r} s"
            )
        self.n_sub = int(round(n_sub))
        self.model = model
        self.params = getattr(model, "_params", None)  # BipedParameters of a RABBIT-topology model, else None
        self.layout = _layout(model)
        self.controller = controller.bind(model)
        self.h = h
        self.sensor = (sensor if sensor is not None else JointSensor(velocities=controller.measures_velocities)).bind(
            model
        )
        if self.sensor.measures_velocities != controller.measures_velocities:
            raise ValueError(
                f"sensor gives {'q, dq' if self.sensor.measures_velocities else 'q only'} but controller "
                f"{controller.name!r} expects {'q, dq' if controller.measures_velocities else 'q only'}"
            )
        check = getattr(self.sensor, "check_sample_time", None)
        if check is not None:
            check(h)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        if not isinstance(self.disturbance, Disturbance):
            raise TypeError(f"disturbance must be a Disturbance, got {type(self.disturbance).__name__}")
        self.terrain = terrain if terrain is not None else FlatGround()
        self.torque_limit = torque_limit
        self.hip_min = self.options.hip_min if self.options.hip_min is not None else 0.5 * model.leg_length
        self.mu = contact.friction
        self.xml, self.mj = build_model(model, contact, torque_limit=torque_limit)
        self.data = mujoco.MjData(self.mj)
        mj = self.mj
        self._geom = {
            name: mj.geom(name).id for name in ("patch0", "patch1", "ground_ahead", "ground_behind", "foot0", "foot1")
        }
        self._mocap = {
            name: int(mj.body(name).mocapid[0]) for name in ("patch0", "patch1", "ground_ahead", "ground_behind")
        }
        self.n_z = int(controller.n_state)
        self.n_s = int(self.sensor.n_state)
        self.n_noise = int(self.sensor.n_noise)
        self.diagnostic_names = tuple(getattr(controller, "diagnostic_names", ()) or ())
        self.n_diag = len(self.diagnostic_names)
        self._build()

    # -- compiled pieces ----------------------------------------------------------------
    def _build(self):
        m = self.model
        compile_ = self.options.compile
        t = ca.SX.sym("t")
        offset = _offset_expr(self.disturbance, t, m.n)
        self._offset_zero = bool(ca.SX(offset).is_zero())
        self._zero_offset = np.zeros(2 * m.n)  # the measurement offset w_y and its rate, when there is none
        self._phase_row = m.phase_row  # (a property of the model that copies)
        self._zero_torque = np.zeros(m.n_u)
        self._offset = FastFunction(ca.Function("offset", [t], [offset]))
        sensor_fn = self.sensor.casadi_function(m)
        self._sensor = FastFunction(compile_function(sensor_fn) if compile_ else sensor_fn)
        ctrl_fn = self.controller.casadi_update()
        if ctrl_fn is not None:
            n_y = ctrl_fn.size1_in(2)
            if n_y != self.sensor.n_y:
                raise ValueError(
                    f"controller {self.controller.name!r} takes y of length {n_y}, sensor gives {self.sensor.n_y}"
                )
            self._ctrl = FastFunction(compile_function(ctrl_fn) if compile_ else ctrl_fn)
        else:
            self._ctrl = None
        reset = self.controller.casadi_sample_reset()
        self._reset = FastFunction(reset) if reset is not None else None
        self._reset_takes_y = reset is not None and reset.n_in() == 2
        # generalized disturbance force in extended coordinates, (t, q, dq) -> w_e (n + 2,)
        q, dq = ca.SX.sym("q", m.n), ca.SX.sym("dq", m.n)
        w = ca.densify(ca.reshape(self.disturbance.generalized_force(m, t, q, dq), m.n + 2, 1))
        self._has_force = not bool(ca.SX(w).is_zero())
        self._force = FastFunction(ca.Function("w_e", [t, q, dq], [w])) if self._has_force else None
        # a force that depends on the velocities (joint friction) is evaluated at every MuJoCo step;
        # one of (t, q) only (a hip force) once per sample away from contact events
        self._force_per_step = self._has_force and bool(ca.depends_on(w, dq))
        self._impact_parts = [p for p in _parts(self.disturbance) if type(p).impact is not Disturbance.impact]
        # the quiet samples in C when the compiled pieces allow it (hinfwalk.sim._mujoco_quiet), else None
        self._quiet = QuietLoop.build(self, (_PATCH_HALF[2], _HIDDEN, _BURIED)) if compile_ else None

    # -- terrain ----------------------------------------------------------------------------
    def _ground_height(self, x: float) -> float:
        """Height (m, project y) of the virtual-slope polyline through the stance foothold at x."""
        xf, yf, tan_ahead, tan_behind = self._ground
        return yf + (tan_ahead if x >= xf else tan_behind) * (x - xf)

    def _set_ground(self, foothold: np.ndarray, alpha: np.ndarray) -> None:
        """The stance foothold (x, y) (m) and the virtual slopes (ahead, behind) (rad); the same as Python
        floats with the slopes' tangents for :meth:`_ground_height` (called twice per sample)."""
        self._foothold, self._alpha = foothold, alpha
        self._ground = (float(foothold[0]), float(foothold[1]), math.tan(alpha[0]), math.tan(alpha[1]))

    def _place_patch(self, leg: int, x: float, y: float):
        """Level patch under foot ``leg``: its top ``foot_radius`` below the foothold (x, y)."""
        self.data.mocap_pos[self._mocap[f"patch{leg}"]] = (x, 0.0, y - self.contact.foot_radius - _PATCH_HALF[2])

    def _place_segments(self):
        """The links' ground: two long boxes along the polyline through the stance foothold."""
        xf, yf = self._foothold
        r = self.contact.foot_radius
        L, _, H = _SEGMENT_HALF
        for name, alpha, sign in (("ground_ahead", self._alpha[0], 1.0), ("ground_behind", self._alpha[1], -1.0)):
            i = self._mocap[name]
            c, s = math.cos(alpha), math.sin(alpha)
            # box centre: along the line by +-L, then H below its top surface (normal (-s, c))
            self.data.mocap_pos[i] = (xf + sign * L * c + H * s, 0.0, yf - r + sign * L * s - H * c)
            self.data.mocap_quat[i] = _quat_pitch(alpha)

    # -- helpers -----------------------------------------------------------------------------
    def _ctrl_vector(self, tau: np.ndarray, stance: int) -> np.ndarray:
        """Motor commands (MuJoCo's motor order; RABBIT: hip0, knee0, hip1, knee1) of project torques for a stance leg.

        A hinge turns by h = sign(axis) phi, so the generalized force on it is sign(axis) times the joint torque.
        """
        lay = self.layout
        return lay.ctrl_sign[stance] * tau[lay.ctrl_index[stance]]

    def _foot_forces(self) -> np.ndarray:
        """Ground forces on the feet at the last MuJoCo step, (2, 2): per MuJoCo leg (tangential, normal) (N)."""
        s = self.data.sensordata[:6].tolist()  # the feet's contact sensors (MuJoCo x, y, z each), negated below
        return np.array([[-s[0], -s[2]], [-s[3], -s[5]]])

    def _link_contact(self) -> str | None:
        """Name of a link (torso, femur, tibia ...) touching the ground at the last MuJoCo step, or None."""
        geoms = self.layout.link_geoms
        found = self.data.sensordata[6 : 6 + len(geoms)].tolist()
        for name, touching in zip(geoms, found):
            if touching:
                return name
        return None

    def _follow(self, leg: int, fw, x_stance: float):
        """The swing foot's patch follows it at the polyline's height; with scuffing "ignored" it is hidden
        while the foot is at or behind ``strike_min_x`` from the stance foot, or more than 1 mm below the ground."""
        y = self._ground_height(fw[0])
        lay = self.layout
        if lay.scuffing == "ignored" and (fw[0] - x_stance <= lay.strike_min_x or fw[1] < y - _BURIED):
            self._place_patch(leg, fw[0], y + _HIDDEN)
        else:
            self._place_patch(leg, fw[0], y)

    def _apply_force(self, t: float, q: np.ndarray, dq: np.ndarray, stance: int):
        if not self._has_force:
            return
        w = self._force(t, q, dq)
        T = self.layout.qpos_jacobian(q, stance)
        self.data.qfrc_applied[:] = np.linalg.solve(T.T, w)

    # -- one run ---------------------------------------------------------------------------
    # -- one run: the shared loop's three methods (hinfwalk.sim.loop) ------------------------
    def _start(
        self, q0, dq0, *, steps: int, t_max: float | None, seed: int, z0, estimate=None, terrain=None
    ) -> "_MuJoCoRun":
        """A run from ``(q0, dq0)``: stance foot at the origin, MuJoCo leg 0 on the ground."""
        n = self.model.n
        q0 = as_vector(q0, "q0", n)
        dq0 = as_vector(dq0, "dq0", n)
        if int(steps) != steps or steps < 0:
            raise ValueError(f"steps must be a non-negative integer; got {steps!r}")
        r = _MuJoCoRun()
        r.steps = int(steps)
        r.t_max = float(2.0 * r.steps + 2.0 if t_max is None else check_positive(t_max, "t_max"))
        r.wall0 = time.perf_counter()
        r.rng = np.random.default_rng(seed)
        if terrain is not None and not isinstance(terrain, Terrain):
            raise TypeError(f"terrain must be a Terrain, got {type(terrain).__name__}")
        r.terrain = terrain if terrain is not None else self.terrain
        mj, d, p = self.mj, self.data, self.layout
        mujoco.mj_resetData(mj, d)
        r.stance = 0
        self._set_ground(np.zeros(2), np.array([r.terrain.slope(0), 0.0]))
        qpos, qvel = qpos_from_project(p, q0, dq0, r.stance)
        d.qpos[:], d.qvel[:] = qpos, qvel
        self._place_segments()
        self._place_patch(0, 0.0, 0.0)
        sw0 = p.foot_state(qpos, qvel, 1)
        self._follow(1, sw0, 0.0)
        mujoco.mj_forward(mj, d)

        x = np.concatenate([q0, dq0])
        r.s = np.asarray(self.sensor.initial_state(self.model, q0, dq0), dtype=float).reshape(self.n_s)
        r.taup = np.zeros(self.model.n_u)
        if z0 is None:
            y0, _ = self._sensor(0.0, x, r.taup, r.s, np.zeros(self.n_noise), 0.0, self._offset(0.0))
            r.z = np.asarray(
                self.controller.initial_state(0.0, np.atleast_1d(y0), **_estimate(estimate)), dtype=float
            ).reshape(self.n_z)
        else:
            r.z = as_vector(z0, "z0", self.n_z)
        r.log = {k: [] for k in ("t", "x", "tau", "grf", "step", "foot", "z", "y", "d")}
        r.imp = {k: [] for k in ("t", "qm", "dqm", "qp", "dqp", "impulse", "slope")}
        r.sec = {"t": [], "x": [], "step": []}
        r.diag = {
            "slip": [],
            "ds_ms": [],
            "td_force": [],
            "airborne": 0.0,
            "airborne_events": 0,
            "pen": 0.0,
            "fn": 0.0,
            "fine": 0,
            "unloaded": 0,
            "readings": 0,
        }
        r.status, r.reason = None, None
        r.t, r.k, r.step, r.t_step_start, r.flag = 0.0, 0, 0, 0.0, 0.0
        # A foot is "on the ground" from its first positive normal force until its force has been
        # zero for options.off_time (micrometre chatter of a stiff contact is not a lift-off).
        r.on = [True, True]  # the initial swing foot is on the ground (post-impact state)
        r.zero_since = [None, None]  # time since which a foot's normal force has been zero
        r.both_zero_since = None
        r.armed = [False, False]  # a foot may touch down once it has been off the ground
        r.double_support = True  # until the old stance foot (here: the initial swing foot) is off
        r.ds_start, r.ds_impulse, r.ds_index, r.ds_lift = 0.0, np.zeros(2), None, None
        r.touch_state = None  # (t, x) of the touchdown the next sample learns of
        r.slip_ref = (0.0, float(q0[0]))  # stance-foot centre x and tibia angle when it touched down
        r.slip_max = 0.0
        r.done = False  # the requested touchdowns happened: end with that soft impact
        r.proj = None  # the project state of the current MuJoCo state, if known
        if r.steps == 0:
            r.status = "completed"
        return r

    def _advance(self, runs: list, batch: bool) -> None:
        """Up to 100 samples of each run (one after the other: the runs share the MuJoCo data).

        Quiet samples run in C (:class:`~hinfwalk.sim._mujoco_quiet.QuietLoop`, bitwise the same numbers),
        the others in :meth:`_sample`.
        """
        quiet = self._quiet
        for r in runs:
            left = 100
            while left > 0 and r.status is None:
                if quiet is not None and quiet.ready(r):
                    done, why = quiet.run(r, left)
                    left -= done
                    if why == HW_UNSTABLE:
                        _unstable(r, r.t)
                    elif why == HW_CHECK:
                        self._check_falls(r)
                    if why != HW_PYTHON or left <= 0:
                        continue
                self._sample(r)
                left -= 1

    def _sample(self, r: "_MuJoCoRun") -> None:
        """One controller sample at t_k: measure, update the controller, then the MuJoCo steps of the sample."""
        d, p, n, nz = self.data, self.layout, self.model.n, self.n_z
        if r.proj is None:
            r.proj = p.project_x(d.qpos, d.qvel, r.stance)
        x = r.proj[0]
        q, dq = x[:n], x[n:]
        r.proj = None
        if r.flag and r.touch_state is not None and self.n_s:
            t_td, x_td = r.touch_state
            r.s = np.asarray(
                self.sensor.on_impact(self.model, r.s, x_td, x, dt_after=min(max(r.t - t_td, 0.0), self.h)),
                dtype=float,
            ).reshape(self.n_s)
        noise = r.rng.standard_normal(self.n_noise) if self.n_noise else np.zeros(0)
        offset = self._zero_offset if self._offset_zero else self._offset(r.t)
        y, s_next = self._sensor(r.t, x, r.taup, r.s, noise, r.flag, offset)
        y = np.atleast_1d(np.asarray(y, dtype=float))
        if r.flag and self._reset is not None:
            r.z = np.asarray(self._reset(r.z, y) if self._reset_takes_y else self._reset(r.z), dtype=float).reshape(nz)
        if self._ctrl is not None:
            out = self._ctrl(r.t, self.h, y, r.flag, r.z)
            tau, z_next = out[0], out[1]
            diag_k = np.asarray(out[2], dtype=float).reshape(self.n_diag) if self.n_diag else np.zeros(0)
        else:
            tau, z_next = self.controller.update(r.t, self.h, y, bool(r.flag), r.z)[:2]
            diag_k = np.full(self.n_diag, np.nan)
        tau = np.asarray(tau, dtype=float).reshape(self.model.n_u)
        z_next = np.asarray(z_next, dtype=float).reshape(nz)
        log = r.log
        log["t"].append(r.t)
        log["x"].append(x)
        log["tau"].append(tau)
        log["step"].append(r.step)
        log["foot"].append(self._foothold.copy())
        log["z"].append(r.z.copy())
        log["y"].append(y.copy())
        log["d"].append(diag_k)
        if math.isnan(float(tau @ self._zero_torque)):  # 0 * (inf or nan) is nan: a non-finite entry
            log["grf"].append(np.full(2, np.nan))
            r.status, r.reason = "fall", f"controller returned a non-finite torque at t = {r.t:.4f} s"
            return
        d.ctrl[:] = self._ctrl_vector(tau, r.stance)
        if self._has_force:
            self._apply_force(r.t, q, dq, r.stance)
        r.flag = 0.0
        r.touch_state = None
        r.touched = False
        if self._needs_fine_steps(r, q, dq):
            r.diag["fine"] += 1
            j = self._fine_steps(r)
        else:
            j = self._fast_steps(r)
        if len(log["grf"]) < len(log["t"]):
            log["grf"].append(np.full(2, np.nan))
        if r.status is not None:
            return
        r.t = r.t + (j + 1) * self.contact.timestep
        r.k += 1
        if r.touched:
            r.flag = 1.0
            r.taup = self.model.torque_relabel @ tau  # the held torque in the new labels
        else:
            r.taup = tau
        r.s = np.asarray(s_next, dtype=float).reshape(self.n_s)
        r.z = z_next
        if r.done and not r.double_support:
            r.status = "completed"
            return
        self._check_falls(r)

    def _needs_fine_steps(self, r: "_MuJoCoRun", q, dq) -> bool:
        """Whether something may happen inside the sample (then MuJoCo step by MuJoCo step).

        A touchdown (swing foot near the ground), a soft impact, a section crossing, a
        velocity-dependent force, a foot off the ground (time airborne); else one MuJoCo call
        for the whole sample.
        """
        d, p, h = self.data, self.layout, self.h
        w = 1 - r.stance
        fw = p.foot_state(d.qpos, d.qvel, w)
        clearance = fw[1] - self._ground_height(fw[0])
        if not r.on[w]:
            self._follow(w, fw, p.foot_state(d.qpos, d.qvel, r.stance)[0] if p.scuffing == "ignored" else 0.0)
        theta, dtheta = float(self._phase_row @ q), float(self._phase_row @ dq)
        section = self.options.section
        return bool(
            r.double_support
            or self._force_per_step
            or not r.on[r.stance]
            or clearance < 1e-3 + 2.0 * h * max(0.0, -fw[3]) + 0.5 * 9.81 * h * h * 4
            or (section is not None and 0.0 <= theta - section <= 2.0 * h * abs(dtheta) + 1e-6)
        )

    def _fast_steps(self, r: "_MuJoCoRun") -> int:
        """Fast path: one MuJoCo step (the forces at t_k), then the rest of the sample in one call; its last index."""
        mj, d, nsub, dt = self.mj, self.data, self.n_sub, self.contact.timestep
        mujoco.mj_step(mj, d)
        F = self._foot_forces()
        r.log["grf"].append(F[r.stance].copy())
        fn0 = float(F[r.stance, 1])
        if nsub > 1:
            mujoco.mj_step(mj, d, nsub - 1)
        F1 = self._foot_forces()
        if d.warning[_BAD_QACC].number > 0 or not math.isfinite(sum(d.qpos.tolist())):
            _unstable(r, r.t)
            return nsub - 1
        diag = r.diag
        diag["fn"] = max(diag["fn"], fn0, float(F1[0, 1]), float(F1[1, 1]))
        diag["readings"] += 2
        diag["unloaded"] += int(fn0 <= 0.0) + int(F1[r.stance, 1] <= 0.0)
        self._contact_update(r, F, r.t)
        self._contact_update(r, F1, r.t + (nsub - 1) * dt)
        return nsub - 1

    def _fine_steps(self, r: "_MuJoCoRun") -> int:
        """Fine path: the sample MuJoCo step by MuJoCo step, with its events; the index of the last step taken."""
        mj, d, p, dt = self.mj, self.data, self.layout, self.contact.timestep
        j = 0
        for j in range(self.n_sub):
            tj = r.t + j * dt
            if j and self._has_force:
                qj, dqj = p.project(d.qpos, d.qvel, r.stance)[:2]
                self._apply_force(tj, qj, dqj, r.stance)
            w = 1 - r.stance
            if j and not r.on[w]:
                # the swing foot's patch follows it at the polyline's height while it is off the ground
                fwj = p.foot_state(d.qpos, d.qvel, w)
                self._follow(w, fwj, p.foot_state(d.qpos, d.qvel, r.stance)[0] if p.scuffing == "ignored" else 0.0)
            pre_pos, pre_vel = d.qpos.copy(), d.qvel.copy()
            mujoco.mj_step(mj, d)
            if d.warning[_BAD_QACC].number > 0 or not np.all(np.isfinite(d.qpos)):
                _unstable(r, tj)
                break
            # ground forces (F_x, F_y) (N) on foot 0 and foot 1 at t_j (the state before this step)
            F = self._foot_forces()
            fn = F[:, 1]
            if j == 0:
                r.log["grf"].append(F[r.stance].copy())
            r.diag["fn"] = max(r.diag["fn"], float(fn.max()))
            self._contact_update(r, F, tj)
            fs = p.foot_state(pre_pos, pre_vel, r.stance)
            r.diag["pen"] = max(r.diag["pen"], float(self._foothold[1] - fs[1]))
            if not r.double_support:
                r.diag["readings"] += 1
                r.diag["unloaded"] += int(fn[r.stance] <= 0.0)
            if r.double_support:
                if self._soft_impact_step(r, F, tj):
                    break
            elif self.options.section is not None:
                self._section_crossing(r, pre_pos, pre_vel, tj)
            # touchdown: the swing foot, off the ground since its last stance, pushes on the ground
            w = 1 - r.stance
            if not r.double_support and not r.on[w]:
                r.armed[w] = True
            if r.done or not r.armed[w] or fn[w] <= self.options.touchdown_force:
                continue
            if self._touchdown(r, F, fs, pre_pos, pre_vel, tj):
                break
        return j

    def _contact_update(self, r: "_MuJoCoRun", F, tj: float) -> None:
        """Per MuJoCo step: the feet's on/off states and time airborne from the normal forces at t_j."""
        fn = F[:, 1]
        off_time = self.options.off_time - 1e-12
        for i in (0, 1):
            if fn[i] > 0.0:
                r.zero_since[i] = None
                r.on[i] = True
            else:
                if r.zero_since[i] is None:
                    r.zero_since[i] = tj
                if r.on[i] and tj + self.contact.timestep - r.zero_since[i] >= off_time:
                    r.on[i] = False
        if fn[0] <= 0.0 and fn[1] <= 0.0:
            if r.both_zero_since is None:
                r.both_zero_since = tj
        elif r.both_zero_since is not None:
            if tj - r.both_zero_since >= off_time:
                r.diag["airborne"] += tj - r.both_zero_since
                r.diag["airborne_events"] += 1
            r.both_zero_since = None

    def _soft_impact_step(self, r: "_MuJoCoRun", F, tj: float) -> bool:
        """Double support after a touchdown: the end of the soft impact (post-impact state, impact-map
        disturbances) or a fall; True if the sample's MuJoCo steps stop here."""
        d, p, dt = self.data, self.layout, self.contact.timestep
        old = 1 - r.stance
        if r.ds_index is not None:
            r.ds_impulse = r.ds_impulse + F[r.stance] * dt
        if r.ds_lift is None and not r.on[old]:
            r.ds_lift = r.zero_since[old]  # the old stance foot has left the ground
        window = max(5.0 * self.contact.timeconst, self.options.off_time)  # length (s) of a soft impact
        if r.ds_lift is not None and (r.ds_index is None or tj + dt - r.ds_start >= window - 1e-12):
            # the soft impact is over: the old stance foot is off, the impact window has passed
            r.double_support = False
            r.armed[old] = True
            if r.ds_index is not None:
                qp, dqp, fpos, fvel = p.project(d.qpos, d.qvel, r.stance)
                for part in self._impact_parts:  # impact-map disturbances act here
                    qp, dqp = (np.asarray(v, dtype=float) for v in part.impact(r.step, qp, dqp))
                    d.qpos[:], d.qvel[:] = qpos_from_project(p, qp, dqp, r.stance, fpos, fvel)
                r.imp["qp"][r.ds_index], r.imp["dqp"][r.ds_index] = qp, dqp
                r.imp["impulse"][r.ds_index] = r.ds_impulse
                r.diag["ds_ms"].append(1e3 * max(r.ds_lift - r.ds_start, 0.0))
            return r.done
        if r.ds_lift is None and tj + dt - r.ds_start > self.options.max_double_support:
            r.status, r.reason = (
                "fall",
                f"new swing foot does not lift off ({1e3 * self.options.max_double_support:.0f} ms after the "
                f"touchdown at t = {r.ds_start:.4f} s)",
            )
            return True
        return False

    def _section_crossing(self, r: "_MuJoCoRun", pre_pos, pre_vel, tj: float) -> None:
        """Poincaré section theta = q1 + q2/2 = a_T + hip_s + knee_s/2, between MuJoCo steps (linear interpolation)."""
        d, p, section, dt = self.data, self.layout, self.options.section, self.contact.timestep
        th0 = p.theta(pre_pos, r.stance)
        th1 = p.theta(d.qpos, r.stance)
        if th0 > section >= th1:
            lam = (th0 - section) / (th0 - th1)
            qa, dqa = p.project(pre_pos, pre_vel, r.stance)[:2]
            qb, dqb = p.project(d.qpos, d.qvel, r.stance)[:2]
            r.sec["t"].append(tj + lam * dt)
            r.sec["x"].append(np.concatenate([qa + lam * (qb - qa), dqa + lam * (dqb - dqa)]))
            r.sec["step"].append(r.step)

    def _touchdown(self, r: "_MuJoCoRun", F, fs, pre_pos, pre_vel, tj: float) -> bool:
        """The swing foot pushes on the ground: an impact (new stance leg, soft impact begins), a passing
        scuff, or a fall (a strike behind the stance foot); True if the run falls."""
        p, dt = self.layout, self.contact.timestep
        w = 1 - r.stance
        fn = F[:, 1]
        qm, dqm, _, _ = p.project(pre_pos, pre_vel, r.stance)
        fwj = p.foot_state(pre_pos, pre_vel, w)
        if fwj[0] - fs[0] <= p.strike_min_x:
            if p.scuffing == "ignored":
                return False  # not an impact: the swing foot passes (its patch is hidden there)
            r.status, r.reason = "fall", f"swing foot struck the ground behind the stance foot at t = {tj:.4f} s"
            return True
        imp = r.imp
        r.diag["td_force"].append(float(fn[w]))
        r.diag["slip"].append(r.slip_max)
        imp["t"].append(tj)
        imp["qm"].append(qm)
        imp["dqm"].append(dqm)
        imp["qp"].append(self.model.relabel @ qm)  # replaced at the end of the soft impact
        imp["dqp"].append(self.model.relabel @ dqm)
        imp["impulse"].append(np.zeros(2))
        imp["slope"].append(float(self._alpha[0]))
        r.stance, r.armed[w] = w, False
        r.step += 1
        r.t_step_start = tj
        self._set_ground(
            np.array([fwj[0], self._ground_height(fwj[0])]),
            np.array([r.terrain.slope(r.step), r.terrain.slope(r.step - 1)]),
        )
        self._place_segments()
        r.slip_ref = (fwj[0], float(imp["qp"][-1][0]))
        r.slip_max = 0.0
        r.double_support = True
        r.ds_start, r.ds_impulse, r.ds_index, r.ds_lift = tj, F[w] * dt, len(imp["t"]) - 1, None
        r.touch_state = (tj, np.concatenate([qm, dqm]))
        r.touched = True
        r.done = r.step >= r.steps
        return False

    def _check_falls(self, r: "_MuJoCoRun") -> None:
        """Falls visible at the end of the sample, the time limit and the longest step."""
        d, p, opts, t, h = self.data, self.layout, self.options, r.t, self.h
        r.proj = p.project_x(d.qpos, d.qvel, r.stance)
        qe, fe = r.proj[0], r.proj[1]
        radius = self.contact.foot_radius
        r.slip_max = max(r.slip_max, abs(float((fe[0] - r.slip_ref[0]) + radius * (qe[0] - r.slip_ref[1]))))
        r.diag["pen"] = max(r.diag["pen"], float(self._foothold[1] - fe[1]))
        hip_h = p.hip_height(d.qpos) - self._foothold[1]
        link = self._link_contact()
        buried = None
        if p.scuffing == "ignored" and not r.double_support and not r.on[1 - r.stance]:
            fw = p.foot_state(d.qpos, d.qvel, 1 - r.stance)
            if fw[0] - fe[0] > p.strike_min_x and fw[1] < self._ground_height(fw[0]) - _BURIED:
                buried = fw
        if r.slip_max > opts.max_slip:
            r.status, r.reason = (
                "fall",
                f"stance foot slipped {1e3 * r.slip_max:.1f} mm (> {1e3 * opts.max_slip:.1f} mm) at t = {t:.4f} s",
            )
        elif hip_h < self.hip_min:
            r.status, r.reason = "fall", f"hip below {self.hip_min:.3f} m (at {hip_h:.3f} m) at t = {t:.4f} s"
        elif link is not None:
            r.status, r.reason = "fall", f"{link} touched the ground at t = {t:.4f} s"
        elif buried is not None:
            r.status, r.reason = (
                "fall",
                f"swing foot inside the ground ahead of strike_min_x = {p.strike_min_x:g} m (scuffing is ignored "
                f"only behind it) at t = {t:.4f} s",
            )
        elif t + h > r.t_max + 1e-12:
            r.status, r.reason = "t_max", None
        elif t + h - r.t_step_start > opts.max_step_time:
            r.status, r.reason = "fall", f"step {r.step} never ended (longer than {opts.max_step_time} s)"

    def _finish(self, r: "_MuJoCoRun", wall: float) -> SimResult:
        """The result of a finished run: the logs as arrays, MuJoCo's contact diagnostics in ``meta``."""
        log, imp, sec, diag = r.log, r.imp, r.sec, r.diag
        diag["slip"].append(r.slip_max)
        end_time = float(r.t if r.status != "fall" else log["t"][-1])
        slips = diag["slip"]
        n = len(log["t"])
        nq, nu = self.model.n, self.model.n_u
        X = np.array(log["x"], dtype=float).reshape(n, 2 * nq)
        K = len(imp["t"])
        P = len(sec["t"])
        meta = {
            "mode": "sampled",
            **self.common_meta(r, wall),
            "options": asdict(self.options),
            "contact": self.contact.as_dict(),
            "mujoco_steps_per_sample": self.n_sub,
            "mujoco_version": mujoco.__version__,
            "torque_limit": self.torque_limit,
            "compiled_chunks": False,
            "stance_slip_mm": 1e3 * float(max(slips)),
            "stance_slip_per_step_mm": [1e3 * v for v in slips],
            "airborne_ms": 1e3 * diag["airborne"],
            "airborne_events": diag["airborne_events"],
            "stance_unloaded_fraction": diag["unloaded"] / max(diag["readings"], 1),
            "double_support_ms": diag["ds_ms"],
            "touchdown_force": diag["td_force"],
            "max_penetration_mm": 1e3 * diag["pen"],
            "peak_normal_force": diag["fn"],
            "fine_samples": diag["fine"],
            "samples": n,
        }
        return SimResult(
            t=_rows(log["t"], (n,)),
            q=X[:, :nq].copy(),
            dq=X[:, nq:].copy(),
            torque=_rows(log["tau"], (n, nu)),
            grf=_rows(log["grf"], (n, 2)),
            step=np.array(log["step"], dtype=int).reshape(n),
            stance_foot=_rows(log["foot"], (n, 2)),
            controller_state=_rows(log["z"], (n, self.n_z)),
            measurement=_rows(log["y"], (n, self.sensor.n_y)),
            diagnostics=_rows(log["d"], (n, self.n_diag)),
            impact_t=_rows(imp["t"], (K,)),
            impact_q_minus=_rows(imp["qm"], (K, nq)),
            impact_dq_minus=_rows(imp["dqm"], (K, nq)),
            impact_q_plus=_rows(imp["qp"], (K, nq)),
            impact_dq_plus=_rows(imp["dqp"], (K, nq)),
            impact_impulse=_rows(imp["impulse"], (K, 2)),
            impact_slope=_rows(imp["slope"], (K,)),
            section_t=_rows(sec["t"], (P,)),
            section_x=_rows(sec["x"], (P, 2 * nq)),
            section_z=np.zeros((P, 0)),
            section_step=np.array(sec["step"], dtype=int).reshape(P),
            status=r.status,
            fall_reason=r.reason,
            end_time=end_time,
            meta=meta,
        )


def _unstable(r: "_MuJoCoRun", t: float) -> None:
    """End run ``r`` as a fall: MuJoCo's step went unstable at ``t`` (s)."""
    r.status = "fall"
    r.reason = f"MuJoCo became unstable (bad acceleration; contact too stiff for the time step?) at t = {t:.4f} s"


def _rows(values, shape) -> np.ndarray:
    return np.array(values, dtype=float).reshape(shape)


_BAD_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


class _MuJoCoRun:
    """The state of one MuJoCo run in progress (see :meth:`MuJoCoSimulator._start`): the loop's
    :class:`~hinfwalk.sim.loop.RunState` plus the feet's contact states and the soft impact in progress."""

    __slots__ = (
        "steps", "t_max", "wall0", "rng", "stance", "s", "taup", "z", "log", "imp", "sec", "diag", "status", "reason",
        "t", "k", "step", "t_step_start", "flag", "on", "zero_since", "both_zero_since", "armed", "double_support",
        "ds_start", "ds_impulse", "ds_index", "ds_lift", "touch_state", "slip_ref", "slip_max", "done", "proj",
        "touched", "terrain",
    )  # fmt: skip
