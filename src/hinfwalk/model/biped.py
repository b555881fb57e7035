"""A planar biped (torso, two identical legs, point feet): compiled CasADi functions behind a NumPy interface.

:class:`PlanarBiped` is built from a robot description
(:mod:`hinfwalk.model.description`; ``load("rabbit")``, ``load(path)``) or,
for RABBIT's topology, from :class:`~hinfwalk.model.BipedParameters`.

Every stage after the model uses two faces of :class:`PlanarBiped`:

* NumPy methods (``D``, ``H``, ``impact`` ...) that check their inputs and
  accept either one state or a batch (a leading axis of length N);
* the CasADi functions in :attr:`PlanarBiped.casadi`, callable with symbolic
  arguments, so that later stages build exact Jacobians and compiled
  simulators from the very same expressions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .._casadi import FastFunction, dense_function, spd_solve
from .._validation import as_array
from .description import (
    RobotDescription,
    description_from_parameters,
    list_robots,
    load_description,
    parameters_from_description,
)
from .interface import HybridBipedModel
from .parameters import BipedParameters, rabbit_parameters
from .symbolic import SymbolicBiped, derive
from .topology import Topology, compile_topology

__all__ = ["PlanarBiped", "ImpactResult", "CasadiBiped", "rabbit", "load", "list_robots"]


@dataclass(frozen=True)
class ImpactResult:
    """Outcome of the rigid impact map (SPEC section 2).

    Attributes
    ----------
    q, dq : ndarray (n,)
        Post-impact coordinates and velocities, already relabeled (the old
        swing leg is the new stance leg).
    impulse : ndarray (2,)
        Ground impulse (N s) on the new stance foot, (F_x, F_y).
    lift_velocity : ndarray (2,)
        Velocity (m/s) of the new swing foot (the old stance foot) just after
        the impact; lift-off needs a vertical component >= 0.
    """

    q: np.ndarray
    dq: np.ndarray
    impulse: np.ndarray
    lift_velocity: np.ndarray

    def admissible(self, mu: float) -> bool:
        """True if F_y > 0, |F_x| <= mu F_y and the new swing foot lifts off.

        Parameters
        ----------
        mu : float
            The ground's friction coefficient.

        Returns
        -------
        bool
        """
        fx, fy = self.impulse
        return bool(fy > 0 and abs(fx) <= mu * fy and self.lift_velocity[1] >= 0)


@dataclass(frozen=True)
class CasadiBiped:
    """CasADi functions of the biped (symbolic-callable); n coordinates, n_u torques, n_e = n + 2.

    Attributes
    ----------
    D : Function (q) -> (n, n)
    C : Function (q, dq) -> (n, n)
    G : Function (q) -> (n,)
    H : Function (q, dq) -> (n,)
    forward_dynamics : Function (q, dq, torque(n_u), w(n)) -> ddq (n,)
        ddq = D^-1 (B torque + w - H).
    points : Function (q) -> (2, n_points), columns in ``model.point_names`` order.
    point_velocities : Function (q, dq) -> (2, n_points)
    swing_foot : Function (q) -> (2,)
    impact : Function (q, dq) -> (q+, dq+, impulse(2), lift_velocity(2))
    ground_reaction : Function (q, dq, ddq, w_ext_e(n_e)) -> (2,)
        Stance-foot force; ``w_ext_e`` is an external generalized force in
        the extended coordinates (its last two entries act on the stance foot).
    hip_jacobian_e : Function (q) -> (2, n_e)
        Jacobian of the hip position in extended coordinates (external forces).
    energy : Function (q, dq) -> (kinetic, potential)
    extended_inertia : Function (q) -> (n_e, n_e)
        D_e in q_e = (q, x_st, y_st).
    swing_foot_jacobian_e : Function (q) -> (2, n_e)
        E, the swing foot's Jacobian in extended coordinates.
    """

    D: ca.Function
    C: ca.Function
    G: ca.Function
    H: ca.Function
    forward_dynamics: ca.Function
    points: ca.Function
    point_velocities: ca.Function
    swing_foot: ca.Function
    impact: ca.Function
    ground_reaction: ca.Function
    hip_jacobian_e: ca.Function
    energy: ca.Function
    extended_inertia: ca.Function
    swing_foot_jacobian_e: ca.Function


def _build_casadi(sym: SymbolicBiped, topo: Topology) -> CasadiBiped:
    q, dq, ddq = sym.q, sym.dq, sym.ddq
    n, n_u = topo.n, topo.n_u
    tau = ca.SX.sym("torque", n_u)
    w = ca.SX.sym("w", n)
    B = ca.DM(topo.B)

    ddq_expr = spd_solve(sym.D, B @ tau + w - sym.H)
    pts = ca.horzcat(*[sym.points[k] for k in topo.point_names])
    vel = ca.jtimes(pts, q, dq)

    # Impact (Westervelt et al. 2007): [De -E^T; E 0][dqe+; F] = [De dqe-; 0],
    # solved by the Schur complement, then relabeled.
    E = sym.jacobians_e["swing_foot"]
    De = sym.De
    dqe_minus = ca.vertcat(dq, ca.SX.zeros(2))
    DinvEt = spd_solve(De, E.T)
    lam = E @ DinvEt
    impulse = -ca.solve(lam, E @ dqe_minus)
    dqe_plus = dqe_minus + DinvEt @ impulse
    R = ca.DM(topo.relabel)
    q_plus = R @ q
    dq_plus = R @ dqe_plus[:n]
    lift = dqe_plus[n : n + 2]

    w_ext_e = ca.SX.sym("w_ext_e", n + 2)
    ddqe = ca.vertcat(ddq, ca.SX.zeros(2))
    grf = (De @ ddqe + sym.He)[n : n + 2] - w_ext_e[n : n + 2]

    return CasadiBiped(
        D=dense_function("D", [q], [sym.D], ["q"], ["D"]),
        C=dense_function("C", [q, dq], [sym.C], ["q", "dq"], ["C"]),
        G=dense_function("G", [q], [sym.G], ["q"], ["G"]),
        H=dense_function("H", [q, dq], [sym.H], ["q", "dq"], ["H"]),
        forward_dynamics=dense_function(
            "forward_dynamics", [q, dq, tau, w], [ddq_expr], ["q", "dq", "torque", "w"], ["ddq"]
        ),
        points=dense_function("points", [q], [pts], ["q"], ["points"]),
        point_velocities=dense_function("point_velocities", [q, dq], [vel], ["q", "dq"], ["velocities"]),
        swing_foot=dense_function("swing_foot", [q], [sym.points["swing_foot"]], ["q"], ["position"]),
        impact=dense_function(
            "impact",
            [q, dq],
            [q_plus, dq_plus, impulse, lift],
            ["q", "dq"],
            ["q_plus", "dq_plus", "impulse", "lift_velocity"],
        ),
        ground_reaction=dense_function(
            "ground_reaction", [q, dq, ddq, w_ext_e], [grf], ["q", "dq", "ddq", "w_ext_e"], ["force"]
        ),
        hip_jacobian_e=dense_function("hip_jacobian_e", [q], [sym.jacobians_e["hip"]], ["q"], ["J"]),
        energy=dense_function("energy", [q, dq], [sym.kinetic, sym.potential], ["q", "dq"], ["kinetic", "potential"]),
        extended_inertia=dense_function("extended_inertia", [q], [De], ["q"], ["De"]),
        swing_foot_jacobian_e=dense_function("swing_foot_jacobian_e", [q], [E], ["q"], ["E"]),
    )


#: Version of what :func:`_stored_functions` keeps (a change starts new names).
MODEL_STORE_FORMAT = 1
# the parts of the package the model's functions depend on
_MODEL_SOURCES = ("model", "_casadi.py", "_io.py", "_store.py")


def _stored_functions(model: "PlanarBiped", desc: RobotDescription, topo: Topology, trig: str) -> CasadiBiped:
    """The model's CasADi functions from the store (``<cache>/models``), or derived and stored.

    Named by a digest of the whole description, ``trig``, the model stage's sources and the library versions
    (the rules of :mod:`hinfwalk._store`). A stored function serializes to the same bytes as the derived one, so
    the graphs built from it (the simulator's chunk) are the same and find the same compiled library.
    """
    from .._store import digest, library_versions, load_or_compute, source_digest, store_dir, store_enabled

    def compute() -> CasadiBiped:
        model._sym = derive(desc, trig=trig)
        return _build_casadi(model._sym, topo)

    if not store_enabled():
        return compute()
    name = digest([MODEL_STORE_FORMAT, desc.to_dict(), trig, library_versions(), source_digest(_MODEL_SOURCES)])
    return load_or_compute(store_dir("models") / f"model-{name}.pkl", compute)


class PlanarBiped(HybridBipedModel):
    """Planar biped with a torso, two identical legs and point feet, from a robot description.

    Swing phase: ``D(q) ddq + C(q, dq) dq + G(q) = B torque + w_c`` (1), (58);
    impact: rigid, passive, inelastic, no slip, with relabeling (SPEC section 2).

    Parameters
    ----------
    source : RobotDescription, BipedParameters, str or Path, optional
        The robot: a description, RABBIT's topology with the numbers of a
        ``BipedParameters``, a shipped robot's name (:func:`list_robots`) or the
        path of a ``.toml`` / ``.urdf`` description. Default RABBIT.
    trig : {"products", "differences"}
        How the trigonometric terms are evaluated (:func:`hinfwalk.model.symbolic.derive`):
        ``"products"`` (default, fewer trigonometric calls) or ``"differences"``
        (term for term the expressions of hinfwalk before robot descriptions).

    Attributes
    ----------
    description : RobotDescription
        The robot (with its rotor-inertia switch).
    topology : Topology
        The description compiled into the stance-leg labels.
    name, n, n_u, B, phase_row, relabel, torque_relabel, actuated, unactuated, n_e,
    point_names, fall_points, coordinate_labels, torque_labels, leg_length, total_mass,
    gravity, friction_coefficient, torque_limit, scuffing, strike_min_x
        See :class:`~hinfwalk.model.interface.HybridBipedModel`.
    casadi : CasadiBiped
        The same expressions as CasADi functions.
    sym : SymbolicBiped
        The symbolic derivation (derived on first use).

    Notes
    -----
    The symbolic derivation and its CasADi functions (0.13 s for RABBIT) are kept
    between processes (:func:`_stored_functions`: ``<compile cache>/models``, the
    rules of :mod:`hinfwalk._store`); the functions are then evaluated by the
    CasADi virtual machine, or by compiled C code in the simulator's hot loop.
    """

    #: Built in the constructor from the description, parameters, topology and ``trig`` (or caches of those):
    #: not part of :func:`hinfwalk._fingerprint.state_digest` (the simulator's compiled-chunk key).
    __fingerprint_derived__ = ("_sym", "casadi", "_fast", "_mapped")

    def __init__(self, source: RobotDescription | BipedParameters | str | None = None, *, trig: str = "products"):
        if source is None:
            source = rabbit_parameters()
        if isinstance(source, BipedParameters):
            self._params = source
            desc = description_from_parameters(source)
        elif isinstance(source, (RobotDescription, str)) or hasattr(source, "__fspath__"):
            desc = load_description(source)
            self._params = parameters_from_description(desc)
        else:
            raise TypeError(
                f"source must be a RobotDescription, BipedParameters, robot name or path; got {type(source).__name__}"
            )
        self.description = desc
        self.topology = topo = compile_topology(desc)
        self.name = desc.name
        self.n = topo.n
        self.n_u = topo.n_u
        self.point_names = topo.point_names
        self.fall_points = topo.fall_points
        self.coordinate_labels = topo.coordinate_labels
        self.torque_labels = topo.torque_labels
        self.trig = trig
        self._sym: SymbolicBiped | None = None
        self.casadi = _stored_functions(self, desc, topo, trig)
        self._fast: dict[str, FastFunction] = {}
        self._mapped: dict[tuple[str, int], ca.Function] = {}

    def __repr__(self) -> str:
        return f"PlanarBiped({self.name!r}, n={self.n}, n_u={self.n_u}, digest={self.digest[:12]})"

    @property
    def sym(self) -> SymbolicBiped:
        """The symbolic derivation (:func:`hinfwalk.model.symbolic.derive`), derived on first use."""
        if self._sym is None:
            self._sym = derive(self.description, trig=self.trig)
        return self._sym

    # -- constants -----------------------------------------------------------------
    @property
    def n_actuated(self) -> int:
        """Deprecated name of :attr:`n_u`."""
        return self.n_u

    @property
    def params(self) -> BipedParameters:
        """RABBIT-topology parameters (only for a five-link model of RABBIT's topology)."""
        if self._params is None:
            raise AttributeError(
                f"params: robot {self.name!r} does not have RABBIT's topology (BipedParameters); read "
                "model.description instead"
            )
        return self._params

    @property
    def digest(self) -> str:
        """SHA-256 of the description (title and source excluded)."""
        return self.description.digest()

    @property
    def B(self) -> np.ndarray:
        """Input matrix B (n, n_u): the actuated coordinates' unit columns (RABBIT: [0; I4])."""
        return self.topology.B.copy()

    @property
    def relabel(self) -> np.ndarray:
        """Relabeling matrix R (n, n), q+ = R q- (RABBIT: SPEC section 1's R)."""
        return self.topology.relabel.copy()

    @property
    def torque_relabel(self) -> np.ndarray:
        """Held torques after an impact in the new labels (n_u, n_u): the legs' joints swapped."""
        return self.topology.torque_relabel.copy()

    @property
    def phase_row(self) -> np.ndarray:
        """theta = phase_row @ q (RABBIT: q1 + q2/2, the angle of the stance foot-hip line)."""
        return self.topology.phase_row.copy()

    @property
    def leg_length(self) -> float:
        """Hip height above the stance foot with the stance leg's joints at zero (m)."""
        return self.topology.leg_length

    @property
    def angle_map(self) -> np.ndarray:
        """T (n, n): the absolute link angles a = T q, in the order of :attr:`link_names`.

        Leg links are measured towards the hip (foot -> hip), torso links
        away from it (SPEC section 1's conventions for RABBIT).
        """
        return self.topology.T.copy()

    @property
    def link_names(self) -> tuple:
        """The links in stance-leg labels: the stance leg foot -> hip, the torso, the swing leg hip -> foot."""
        return tuple(self.topology.link_names)

    @property
    def limbs(self) -> dict:
        """Polylines of named points to draw the robot: ``stance`` (stance foot -> hip), ``swing`` (hip -> swing foot),
        ``torso`` (hip -> the points on non-leg links).

        From the description: the points of each leg in their chain order, the others on the torso.
        """
        names = list(self.point_names)
        i = names.index("hip")
        leg_links = set(self.description.legs.left) | set(self.description.legs.right)
        body = {pt.name for pt in self.description.points if pt.link not in leg_links} - {"hip"}
        rest = names[i + 1 :]
        return {
            "stance": tuple(names[: i + 1]),
            "swing": ("hip",) + tuple(n for n in rest if n not in body),
            "torso": ("hip",) + tuple(n for n in rest if n in body),
        }

    @property
    def skeleton(self) -> list:
        """Polylines to draw the robot: the legs (stance foot -> hip -> swing foot), then the torso."""
        lb = self.limbs
        return [lb["stance"] + lb["swing"][1:], lb["torso"]]

    @property
    def leg_lengths(self) -> tuple:
        """Lengths (m) of a leg's segments, foot first (RABBIT: tibia, femur = 0.4, 0.4)."""
        by_name = {link.name: link.length for link in self.description.links}
        return tuple(float(by_name[name]) for name in reversed(self.description.legs.left))

    @property
    def gravity(self) -> float:
        """m/s^2."""
        return self.description.gravity

    @property
    def friction_coefficient(self) -> float:
        """Ground Coulomb coefficient for the friction-cone checks."""
        return self.description.contact.friction_coefficient

    @property
    def torque_limit(self) -> float | None:
        """The motors' torque limit (N m) from the description, or None."""
        return self.description.actuators.torque_limit

    @property
    def scuffing(self) -> str:
        """ "fall" (a swing-foot strike behind ``strike_min_x`` is a fall) or "ignored"
        (it passes through the ground).
        """
        return self.description.contact.scuffing

    @property
    def strike_min_x(self) -> float:
        """m: a swing-foot strike counts as the impact only ahead of this distance from the stance foot."""
        return self.description.contact.strike_min_x

    @cached_property
    def total_mass(self) -> float:
        """kg."""
        return self.description.total_mass

    # -- evaluation helpers --------------------------------------------------------------
    def _call(self, name: str, args: list[tuple[object, str, int]]):
        """Evaluate CasADi function ``name`` on one state or a batch of states."""
        arrays = [as_array(v, label, (n,), allow_batch=True) for v, label, n in args]
        if all(a.ndim == 1 for a in arrays):
            fast = self._fast.get(name)
            if fast is None:
                fast = self._fast[name] = FastFunction(getattr(self.casadi, name))
            return fast(*arrays)
        batch = {a.shape[0] for a in arrays if a.ndim == 2}
        if len(batch) > 1:
            raise ValueError(f"batched arguments of {name} must share the batch size; got {sorted(batch)}")
        fn = getattr(self.casadi, name)
        if not batch:
            fast = self._fast.get(name)
            if fast is None:
                fast = self._fast[name] = FastFunction(fn)
            return fast(*arrays)
        (N,) = batch
        key = (name, N)
        mapped = self._mapped.get(key)
        if mapped is None:
            mapped = self._mapped[key] = fn.map(N)
        cols = [np.tile(a[:, None], (1, N)) if a.ndim == 1 else a.T for a in arrays]
        outs = mapped(*cols)
        if not isinstance(outs, (list, tuple)):
            outs = [outs]
        res = []
        for i, o in enumerate(outs):
            o = np.asarray(o)
            r, c = fn.size1_out(i), fn.size2_out(i)
            if c == 1:
                res.append(o.T.reshape(N, r) if r > 1 else o.reshape(N))
            else:
                res.append(o.reshape(r, N, c).transpose(1, 0, 2))
        return res[0] if len(res) == 1 else tuple(res)

    # -- dynamics ----------------------------------------------------------------------
    def D(self, q) -> np.ndarray:
        """Inertia matrix D(q), (n, n) (or (N, n, n) for a batch), kg m^2.

        Parameters
        ----------
        q : (n,) or (N, n) array
            Configuration (rad), or a batch of them.

        Returns
        -------
        (n, n) or (N, n, n) array
        """
        return self._call("D", [(q, "q", self.n)])

    def C(self, q, dq) -> np.ndarray:
        """Coriolis matrix C(q, dq), (n, n), from the Christoffel symbols of D.

        Parameters
        ----------
        q, dq : (n,) or (N, n) array
            Configuration (rad) and velocity (rad/s), or batches of them.

        Returns
        -------
        (n, n) or (N, n, n) array
        """
        n = self.n
        return self._call("C", [(q, "q", n), (dq, "dq", n)])

    def G(self, q) -> np.ndarray:
        """Gravity vector G(q) = dV/dq, (n,), N m.

        Parameters
        ----------
        q : (n,) or (N, n) array
            Configuration (rad), or a batch of them.

        Returns
        -------
        (n,) or (N, n) array
        """
        return self._call("G", [(q, "q", self.n)])

    def H(self, q, dq) -> np.ndarray:
        r"""Bias H(q, dq) = C(q, dq) dq + G(q), (n,), N m.

        The swing phase (1), (58) in these terms, with the torque Gamma and the disturbance w_c:

        .. math::

            D(q)\ddot q + H(q, \dot q) = B\Gamma + w_c, \qquad H = C(q, \dot q)\dot q + G(q).

        Parameters
        ----------
        q, dq : (n,) or (N, n) array
            Configuration (rad) and velocity (rad/s), or batches of them.

        Returns
        -------
        (n,) or (N, n) array
        """
        n = self.n
        return self._call("H", [(q, "q", n), (dq, "dq", n)])

    def forward_dynamics(self, q, dq, torque=None, w=None) -> np.ndarray:
        """Accelerations ddq = D^-1 (B torque + w - H), (n,), rad/s^2.

        Parameters
        ----------
        q, dq : array_like (n,)
        torque : array_like (n_u,), optional
            Joint torques on the actuated coordinates (N m); zero by default.
        w : array_like (n,), optional
            Generalized disturbance w_c of (1); zero by default.
        """
        n, nu = self.n, self.n_u
        torque = np.zeros(nu) if torque is None else torque
        w = np.zeros(n) if w is None else w
        return self._call("forward_dynamics", [(q, "q", n), (dq, "dq", n), (torque, "torque", nu), (w, "w", n)])

    # -- kinematics --------------------------------------------------------------------
    def points(self, q) -> dict[str, np.ndarray]:
        """Named points (m), stance foot at the origin.

        Parameters
        ----------
        q : (n,) or (N, n) array
            Configuration (rad), or a batch of them.

        Returns
        -------
        dict
            One (2,) array (or (N, 2) for a batch) per name of
            :attr:`point_names` (RABBIT: ``stance_foot``, ``stance_knee``,
            ``hip``, ``torso_top``, ``swing_knee``, ``swing_foot``).
        """
        pts = self._call("points", [(q, "q", self.n)])
        if pts.ndim == 2:
            return {name: pts[:, i].copy() for i, name in enumerate(self.point_names)}
        return {name: pts[:, :, i].copy() for i, name in enumerate(self.point_names)}

    def point_velocities(self, q, dq) -> dict[str, np.ndarray]:
        """Velocities (m/s) of the named points, same keys as :meth:`points`.

        Parameters
        ----------
        q, dq : (n,) or (N, n) array
            Configuration (rad) and velocity (rad/s), or batches of them.

        Returns
        -------
        dict
            One (2,) array (or (N, 2)) per point name.
        """
        n = self.n
        vel = self._call("point_velocities", [(q, "q", n), (dq, "dq", n)])
        if vel.ndim == 2:
            return {name: vel[:, i].copy() for i, name in enumerate(self.point_names)}
        return {name: vel[:, :, i].copy() for i, name in enumerate(self.point_names)}

    def swing_foot_height(self, q) -> float | np.ndarray:
        """Height F(q) (m) of the swing foot above the stance foot's level.

        Parameters
        ----------
        q : (n,) or (N, n) array
            Configuration (rad), or a batch of them.

        Returns
        -------
        float or (N,) array
        """
        pos = self._call("swing_foot", [(q, "q", self.n)])
        return float(pos[1]) if pos.ndim == 1 else pos[:, 1]

    def energy(self, q, dq) -> float | np.ndarray:
        """Total mechanical energy (J): kinetic (rotors included) plus potential.

        Parameters
        ----------
        q, dq : (n,) or (N, n) array
            Configuration (rad) and velocity (rad/s), or batches of them.

        Returns
        -------
        float or (N,) array
        """
        n = self.n
        kin, pot = self._call("energy", [(q, "q", n), (dq, "dq", n)])
        return kin + pot

    def kinetic_energy(self, q, dq) -> float | np.ndarray:
        """Kinetic energy 0.5 dq^T D(q) dq (J).

        Parameters
        ----------
        q, dq : (n,) or (N, n) array
            Configuration (rad) and velocity (rad/s), or batches of them.

        Returns
        -------
        float or (N,) array
        """
        n = self.n
        return self._call("energy", [(q, "q", n), (dq, "dq", n)])[0]

    def potential_energy(self, q) -> float | np.ndarray:
        """Potential energy (J), zero at the stance foot's level.

        Parameters
        ----------
        q : (n,) or (N, n) array
            Configuration (rad), or a batch of them.

        Returns
        -------
        float or (N,) array
        """
        n = self.n
        q = as_array(q, "q", (n,), allow_batch=True)
        return self._call("energy", [(q, "q", n), (np.zeros_like(q), "dq", n)])[1]

    # -- impact and contact ----------------------------------------------------------------
    def impact(self, q, dq) -> ImpactResult:
        """Rigid impact of the swing foot with relabeling (SPEC section 2).

        Parameters
        ----------
        q, dq : array_like (n,)
            Pre-impact state (the swing foot on the ground).

        Returns
        -------
        ImpactResult
            Relabeled post-impact state, ground impulse and lift-off velocity.
        """
        n = self.n
        qp, dqp, imp, lift = self._call("impact", [(q, "q", n), (dq, "dq", n)])
        return ImpactResult(q=qp, dq=dqp, impulse=imp, lift_velocity=lift)

    def ground_reaction(self, q, dq, ddq, w_ext_e=None) -> np.ndarray:
        """Ground force (F_x, F_y) (N) on the stance foot during the swing phase.

        Parameters
        ----------
        q, dq, ddq : array_like (n,)
            State and accelerations (the stance foot pinned).
        w_ext_e : array_like (n + 2,), optional
            External generalized force in the extended coordinates
            (q, x_st, y_st), e.g. ``J_hip_e^T f`` for a force ``f`` at the hip.
        """
        n = self.n
        w_ext_e = np.zeros(n + 2) if w_ext_e is None else w_ext_e
        return self._call("ground_reaction", [(q, "q", n), (dq, "dq", n), (ddq, "ddq", n), (w_ext_e, "w_ext_e", n + 2)])

    def extended_inertia(self, q) -> np.ndarray:
        """Extended inertia matrix D_e(q) (n + 2, n + 2) in q_e = (q, x_st, y_st).

        Parameters
        ----------
        q : (n,) or (N, n) array
            Configuration (rad), or a batch of them.

        Returns
        -------
        (n + 2, n + 2) or (N, n + 2, n + 2) array
        """
        return self._call("extended_inertia", [(q, "q", self.n)])

    def swing_foot_jacobian_e(self, q) -> np.ndarray:
        """Jacobian E (2, n + 2) of the swing foot position in extended coordinates.

        Parameters
        ----------
        q : (n,) or (N, n) array
            Configuration (rad), or a batch of them.

        Returns
        -------
        (2, n + 2) or (N, 2, n + 2) array
        """
        return self._call("swing_foot_jacobian_e", [(q, "q", self.n)])

    def info(self) -> dict:
        """Parameter table with derived quantities (total mass, leg length)."""
        if self._params is not None:
            d = self._params.as_dict()
            d["total_mass"] = self._params.total_mass
            d["leg_length"] = self._params.leg_length
            d["reflected_rotor_inertia"] = self._params.reflected_rotor_inertia
            return d
        d = {"name": self.name, "title": self.description.title, "n": self.n, "n_u": self.n_u}
        d["links"] = [lk.model_dump(mode="json", exclude={"joint"}) for lk in self.description.links]
        d["total_mass"] = self.total_mass
        d["leg_length"] = self.leg_length
        d["gravity"] = self.gravity
        d["friction_coefficient"] = self.friction_coefficient
        d["torque_limit"] = self.torque_limit
        return d


def rabbit(rotor_inertia: bool = True) -> PlanarBiped:
    """The RABBIT biped of SPEC section 2 (Chevallereau et al. 2003).

    Parameters
    ----------
    rotor_inertia : bool
        Add the reflected rotor inertia (0.83 kg m^2) to each actuated joint.
    """
    return PlanarBiped(rabbit_parameters(rotor_inertia=rotor_inertia))


_LOADED: dict[str, PlanarBiped] = {}


def load(source: str | RobotDescription = "rabbit", *, rotor_inertia: bool | None = None) -> PlanarBiped:
    """The model of a robot: a shipped name (:func:`list_robots`), a ``.toml``/``.urdf`` path or a description.

    Parameters
    ----------
    source : str, Path or RobotDescription
    rotor_inertia : bool, optional
        Override the description's rotor-inertia switch.

    Returns
    -------
    PlanarBiped
        Cached per description (models are immutable).

    Raises
    ------
    DescriptionError
        If the description is invalid (the message names the field).
    """
    desc = load_description(source)
    if rotor_inertia is not None:
        desc = desc.with_rotor_inertia(rotor_inertia)
    # the whole description (not only its digest): title, source, gait targets and disturbance
    # defaults are not dynamics but a caller reads them from model.description
    key = json.dumps(desc.to_dict(), sort_keys=True)
    m = _LOADED.get(key)
    if m is None:
        m = _LOADED[key] = PlanarBiped(desc)
    return m
