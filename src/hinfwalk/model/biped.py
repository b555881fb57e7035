"""The planar five-link biped: compiled CasADi functions behind a NumPy interface.

Every stage after the model uses two faces of :class:`PlanarBiped`:

* NumPy methods (``D``, ``H``, ``impact`` ...) that check their inputs and
  accept either one state or a batch (a leading axis of length N);
* the CasADi functions in :attr:`PlanarBiped.casadi`, callable with symbolic
  arguments, so that later stages build exact Jacobians and compiled
  simulators from the very same expressions.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .._casadi import FastFunction, dense_function, spd_solve
from .._validation import as_array
from .parameters import BipedParameters, rabbit_parameters
from .symbolic import INPUT_MATRIX, POINT_NAMES, RELABEL, SymbolicBiped, derive

__all__ = ["PlanarBiped", "ImpactResult", "CasadiBiped", "rabbit"]


@dataclass(frozen=True)
class ImpactResult:
    """Outcome of the rigid impact map (SPEC section 2).

    Attributes
    ----------
    q, dq : ndarray (5,)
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
        """True if F_y > 0, |F_x| <= mu F_y and the new swing foot lifts off."""
        fx, fy = self.impulse
        return bool(fy > 0 and abs(fx) <= mu * fy and self.lift_velocity[1] >= 0)


@dataclass(frozen=True)
class CasadiBiped:
    """CasADi functions of the biped (symbolic-callable).

    Attributes
    ----------
    D : Function (q) -> (5, 5)
    C : Function (q, dq) -> (5, 5)
    G : Function (q) -> (5,)
    H : Function (q, dq) -> (5,)
    forward_dynamics : Function (q, dq, torque(4), w(5)) -> ddq (5,)
        ddq = D^-1 (B torque + w - H).
    points : Function (q) -> (2, 6), columns in ``POINT_NAMES`` order.
    point_velocities : Function (q, dq) -> (2, 6)
    swing_foot : Function (q) -> (2,)
    impact : Function (q, dq) -> (q+, dq+, impulse(2), lift_velocity(2))
    ground_reaction : Function (q, dq, ddq, w_ext_e(7)) -> (2,)
        Stance-foot force; ``w_ext_e`` is an external generalized force in
        the extended coordinates (its last two entries act on the stance foot).
    hip_jacobian_e : Function (q) -> (2, 7)
        Jacobian of the hip position in extended coordinates (external forces).
    energy : Function (q, dq) -> (kinetic, potential)
    extended_inertia : Function (q) -> (7, 7)
        D_e in q_e = (q, x_st, y_st).
    swing_foot_jacobian_e : Function (q) -> (2, 7)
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


def _build_casadi(sym: SymbolicBiped) -> CasadiBiped:
    q, dq, ddq = sym.q, sym.dq, sym.ddq
    tau = ca.SX.sym("torque", 4)
    w = ca.SX.sym("w", 5)
    B = ca.DM(INPUT_MATRIX)

    ddq_expr = spd_solve(sym.D, B @ tau + w - sym.H)
    pts = ca.horzcat(*[sym.points[k] for k in POINT_NAMES])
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
    R = ca.DM(RELABEL)
    q_plus = R @ q
    dq_plus = R @ dqe_plus[:5]
    lift = dqe_plus[5:7]

    w_ext_e = ca.SX.sym("w_ext_e", 7)
    ddqe = ca.vertcat(ddq, ca.SX.zeros(2))
    grf = (De @ ddqe + sym.He)[5:7] - w_ext_e[5:7]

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


class PlanarBiped:
    """Planar five-link biped with point feet (RABBIT's topology).

    Swing phase: ``D(q) ddq + C(q, dq) dq + G(q) = B torque + w_c`` (1), (58);
    impact: rigid, passive, inelastic, no slip, with relabeling (SPEC section 2).

    Parameters
    ----------
    params : BipedParameters
        Physical parameters (validated).

    Notes
    -----
    The symbolic derivation runs once per instance (well under a second); the
    CasADi functions are then evaluated by the CasADi virtual machine, or by
    compiled C code in the simulator's hot loop.
    """

    n = 5
    n_actuated = 4

    def __init__(self, params: BipedParameters | None = None):
        if params is None:
            params = rabbit_parameters()
        if not isinstance(params, BipedParameters):
            raise TypeError(f"params must be a BipedParameters, got {type(params).__name__}")
        self.params = params
        self.sym = derive(params)
        self.casadi = _build_casadi(self.sym)
        self._fast: dict[str, FastFunction] = {}
        self._mapped: dict[tuple[str, int], ca.Function] = {}

    # -- constants -----------------------------------------------------------------
    @property
    def B(self) -> np.ndarray:
        """Input matrix B = [0; I4] (5x4)."""
        return INPUT_MATRIX.copy()

    @property
    def relabel(self) -> np.ndarray:
        """Relabeling matrix R (5x5), q+ = R q-."""
        return RELABEL.copy()

    @cached_property
    def total_mass(self) -> float:
        return self.params.total_mass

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
        """Inertia matrix D(q), (5, 5) (or (N, 5, 5) for a batch), kg m^2."""
        return self._call("D", [(q, "q", 5)])

    def C(self, q, dq) -> np.ndarray:
        """Coriolis matrix C(q, dq), (5, 5), from the Christoffel symbols of D."""
        return self._call("C", [(q, "q", 5), (dq, "dq", 5)])

    def G(self, q) -> np.ndarray:
        """Gravity vector G(q) = dV/dq, (5,), N m."""
        return self._call("G", [(q, "q", 5)])

    def H(self, q, dq) -> np.ndarray:
        """Bias H(q, dq) = C(q, dq) dq + G(q), (5,), N m."""
        return self._call("H", [(q, "q", 5), (dq, "dq", 5)])

    def forward_dynamics(self, q, dq, torque=None, w=None) -> np.ndarray:
        """Accelerations ddq = D^-1 (B torque + w - H), (5,), rad/s^2.

        Parameters
        ----------
        q, dq : array_like (5,)
        torque : array_like (4,), optional
            Joint torques on q2..q5 (N m); zero by default.
        w : array_like (5,), optional
            Generalized disturbance w_c of (1); zero by default.
        """
        torque = np.zeros(4) if torque is None else torque
        w = np.zeros(5) if w is None else w
        return self._call("forward_dynamics", [(q, "q", 5), (dq, "dq", 5), (torque, "torque", 4), (w, "w", 5)])

    # -- kinematics --------------------------------------------------------------------
    def points(self, q) -> dict[str, np.ndarray]:
        """Joint points (m), stance foot at the origin.

        Returns
        -------
        dict
            ``stance_foot``, ``stance_knee``, ``hip``, ``torso_top``,
            ``swing_knee``, ``swing_foot``: each (2,) (or (N, 2) for a batch).
        """
        pts = self._call("points", [(q, "q", 5)])
        if pts.ndim == 2:
            return {name: pts[:, i].copy() for i, name in enumerate(POINT_NAMES)}
        return {name: pts[:, :, i].copy() for i, name in enumerate(POINT_NAMES)}

    def point_velocities(self, q, dq) -> dict[str, np.ndarray]:
        """Velocities (m/s) of the joint points, same keys as :meth:`points`."""
        vel = self._call("point_velocities", [(q, "q", 5), (dq, "dq", 5)])
        if vel.ndim == 2:
            return {name: vel[:, i].copy() for i, name in enumerate(POINT_NAMES)}
        return {name: vel[:, :, i].copy() for i, name in enumerate(POINT_NAMES)}

    def swing_foot_height(self, q) -> float | np.ndarray:
        """Height F(q) (m) of the swing foot above the stance foot's level."""
        pos = self._call("swing_foot", [(q, "q", 5)])
        return float(pos[1]) if pos.ndim == 1 else pos[:, 1]

    def energy(self, q, dq) -> float | np.ndarray:
        """Total mechanical energy (J): kinetic (rotors included) plus potential."""
        kin, pot = self._call("energy", [(q, "q", 5), (dq, "dq", 5)])
        return kin + pot

    def kinetic_energy(self, q, dq) -> float | np.ndarray:
        """Kinetic energy 0.5 dq^T D(q) dq (J)."""
        return self._call("energy", [(q, "q", 5), (dq, "dq", 5)])[0]

    def potential_energy(self, q) -> float | np.ndarray:
        """Potential energy (J), zero at the stance foot's level."""
        q = as_array(q, "q", (5,), allow_batch=True)
        return self._call("energy", [(q, "q", 5), (np.zeros_like(q), "dq", 5)])[1]

    # -- impact and contact ----------------------------------------------------------------
    def impact(self, q, dq) -> ImpactResult:
        """Rigid impact of the swing foot with relabeling (SPEC section 2).

        Parameters
        ----------
        q, dq : array_like (5,)
            Pre-impact state (the swing foot on the ground).

        Returns
        -------
        ImpactResult
            Relabeled post-impact state, ground impulse and lift-off velocity.
        """
        qp, dqp, imp, lift = self._call("impact", [(q, "q", 5), (dq, "dq", 5)])
        return ImpactResult(q=qp, dq=dqp, impulse=imp, lift_velocity=lift)

    def ground_reaction(self, q, dq, ddq, w_ext_e=None) -> np.ndarray:
        """Ground force (F_x, F_y) (N) on the stance foot during the swing phase.

        Parameters
        ----------
        q, dq, ddq : array_like (5,)
            State and accelerations (the stance foot pinned).
        w_ext_e : array_like (7,), optional
            External generalized force in the extended coordinates
            (q, x_st, y_st), e.g. ``J_hip_e^T f`` for a force ``f`` at the hip.
        """
        w_ext_e = np.zeros(7) if w_ext_e is None else w_ext_e
        return self._call(
            "ground_reaction", [(q, "q", 5), (dq, "dq", 5), (ddq, "ddq", 5), (w_ext_e, "w_ext_e", 7)]
        )

    def extended_inertia(self, q) -> np.ndarray:
        """Extended inertia matrix D_e(q) (7, 7) in q_e = (q, x_st, y_st)."""
        return self._call("extended_inertia", [(q, "q", 5)])

    def swing_foot_jacobian_e(self, q) -> np.ndarray:
        """Jacobian E (2, 7) of the swing foot position in extended coordinates."""
        return self._call("swing_foot_jacobian_e", [(q, "q", 5)])

    def info(self) -> dict:
        """Parameter table with derived quantities (total mass, leg length)."""
        d = self.params.as_dict()
        d["total_mass"] = self.params.total_mass
        d["leg_length"] = self.params.leg_length
        d["reflected_rotor_inertia"] = self.params.reflected_rotor_inertia
        return d


def rabbit(rotor_inertia: bool = True) -> PlanarBiped:
    """The RABBIT biped of SPEC section 2 (Chevallereau et al. 2003).

    Parameters
    ----------
    rotor_inertia : bool
        Add the reflected rotor inertia (0.83 kg m^2) to each actuated joint.
    """
    return PlanarBiped(rabbit_parameters(rotor_inertia=rotor_inertia))
