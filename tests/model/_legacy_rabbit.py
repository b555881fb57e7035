"""FROZEN copy of the RABBIT-only derivation as it was before the model became generic (tests only).

Do not edit: tests/model/test_description.py checks that the generic model built from
``robots/rabbit.toml`` equals this one. Original docstring follows.

Symbolic (CasADi SX) derivation of the planar five-link biped.

Conventions (SPEC section 1): x forward, y up, stance foot at the origin,
angles counter-clockwise from +x. Link directions: tibia foot->knee, femur
knee->hip, torso hip->head. With a_t, a_f, a_T the absolute angles,

    q1 = a_t,st,  q2 = a_f,st - a_t,st,  q3 = a_T - a_f,st,
    q4 = a_T - a_f,sw,  q5 = a_f,sw - a_t,sw.

The Lagrangian is written in the extended coordinates q_e = (q, x_st, y_st)
(the stance foot free in the plane): D_e (7x7) serves the impact map and the
ground reactions; the pinned model (58) is its upper-left 5x5 block. C comes
from the Christoffel symbols of D, G from the potential energy.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hinfwalk.model.parameters import BipedParameters

__all__ = ["SymbolicBiped", "derive", "derive_reference", "RELABEL", "INPUT_MATRIX", "POINT_NAMES", "ANGLE_MAP"]

#: Impact relabeling q+ = R q- (SPEC section 1): the swing leg becomes the stance leg.
RELABEL = np.array(
    [
        [1, 1, 1, -1, -1],
        [0, 0, 0, 0, 1],
        [0, 0, 0, 1, 0],
        [0, 0, 1, 0, 0],
        [0, 1, 0, 0, 0],
    ],
    dtype=float,
)

#: B = [0; I4]: the four joints q2..q5 are actuated, q1 is not.
INPUT_MATRIX = np.vstack([np.zeros((1, 4)), np.eye(4)])

POINT_NAMES = ("stance_foot", "stance_knee", "hip", "torso_top", "swing_knee", "swing_foot")


@dataclass(frozen=True)
class SymbolicBiped:
    """Symbols and expressions of the biped (CasADi SX).

    Attributes
    ----------
    q, dq, ddq : SX (5,)
        Generalized coordinates, velocities, accelerations.
    p0, dp0 : SX (2,)
        Stance-foot position and velocity (extended coordinates only).
    D, C : SX (5, 5)
        Inertia and Coriolis matrices of the pinned model.
    G, H : SX (5,)
        Gravity vector and H = C dq + G.
    De : SX (7, 7)
        Extended inertia matrix in q_e = (q, x_st, y_st).
    He : SX (7,)
        Extended C_e dq_e + G_e evaluated at dp0 = 0 (stance foot at rest).
    points : dict of SX (2,)
        Joint points with the stance foot at ``p0``.
    coms : dict of SX (2,)
        Centres of mass of the five links.
    kinetic, potential : SX scalar
        Energies of the pinned model (p0 = 0).
    jacobians_e : dict of SX (2, 7)
        Jacobians of the points with respect to q_e (they do not depend on p0).
    """

    q: ca.SX
    dq: ca.SX
    ddq: ca.SX
    p0: ca.SX
    dp0: ca.SX
    D: ca.SX
    C: ca.SX
    G: ca.SX
    H: ca.SX
    De: ca.SX
    He: ca.SX
    points: dict
    coms: dict
    kinetic: ca.SX
    potential: ca.SX
    jacobians_e: dict


def _unit(a):
    return ca.vertcat(ca.cos(a), ca.sin(a))


def absolute_angles(q):
    """Absolute link angles (stance tibia, stance femur, torso, swing femur, swing tibia)."""
    a_tst = q[0]
    a_fst = q[0] + q[1]
    a_T = a_fst + q[2]
    a_fsw = a_T - q[3]
    a_tsw = a_fsw - q[4]
    return a_tst, a_fst, a_T, a_fsw, a_tsw


def _link_geometry(p: BipedParameters):
    """CoM of each link as sum_j c[i, j] e(a_j) from the stance foot (link order of ``absolute_angles``)."""
    lt, lf = p.tibia_length, p.femur_length
    c = np.zeros((5, 5))
    c[0, 0] = lt - p.tibia_com  # stance tibia
    c[1, 0], c[1, 1] = lt, lf - p.femur_com  # stance femur
    c[2, 0], c[2, 1], c[2, 2] = lt, lf, p.torso_com  # torso
    c[3, 0], c[3, 1], c[3, 3] = lt, lf, -p.femur_com  # swing femur
    c[4, 0], c[4, 1], c[4, 3], c[4, 4] = lt, lf, -lf, -p.tibia_com  # swing tibia
    masses = np.array([p.tibia_mass, p.femur_mass, p.torso_mass, p.femur_mass, p.tibia_mass])
    inertias = np.array([p.tibia_inertia, p.femur_inertia, p.torso_inertia, p.femur_inertia, p.tibia_inertia])
    return c, masses, inertias


#: Absolute angles a = ANGLE_MAP @ q (stance tibia, stance femur, torso, swing femur, swing tibia).
ANGLE_MAP = np.array(
    [
        [1, 0, 0, 0, 0],
        [1, 1, 0, 0, 0],
        [1, 1, 1, 0, 0],
        [1, 1, 1, -1, 0],
        [1, 1, 1, -1, -1],
    ],
    dtype=float,
)


def derive(params: BipedParameters) -> SymbolicBiped:
    """Derive the biped's dynamics symbolically (the production formulation).

    The kinetic energy of a planar chain in absolute angles a = T q is
    0.5 sum_jk M_jk cos(a_j - a_k) da_j da_k with constant M_jk, so that
    D = T^T [M_jk cos(a_j - a_k)] T and H = T^T (S(a) da^2 + g(a)) with
    S_jk = M_jk sin(a_j - a_k): compact expressions, cheap to evaluate.
    ``derive_reference`` is an independent derivation (Jacobians and
    Christoffel symbols) used by the tests.

    Parameters
    ----------
    params : BipedParameters
        Physical parameters.

    Returns
    -------
    SymbolicBiped
        Expressions in terms of the SX symbols it carries.
    """
    p = params
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    ddq = ca.SX.sym("ddq", 5)
    p0 = ca.SX.sym("p0", 2)
    dp0 = ca.SX.sym("dp0", 2)
    qe = ca.vertcat(q, p0)

    T = ca.DM(ANGLE_MAP)
    a = T @ q
    da = T @ dq
    c, masses, inertias = _link_geometry(p)
    Mconst = (c.T * masses) @ c + np.diag(inertias)
    Mc = ca.SX.zeros(5, 5)
    S = ca.SX.zeros(5, 5)
    for j in range(5):
        for k in range(5):
            if Mconst[j, k] == 0.0:
                continue
            Mc[j, k] = Mconst[j, k] * (ca.cos(a[j] - a[k]) if j != k else 1.0)
            if j != k:
                S[j, k] = Mconst[j, k] * ca.sin(a[j] - a[k])
    g_a = ca.vertcat(*[p.gravity * float(masses @ c[:, j]) * ca.cos(a[j]) for j in range(5)])
    rotor = p.reflected_rotor_inertia
    D = T.T @ Mc @ T + ca.diag(ca.DM([0.0, rotor, rotor, rotor, rotor]))
    G = T.T @ g_a
    H = T.T @ (S @ (da**2)) + G

    # Christoffel symbols: C_kj = sum_i 0.5 (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) dq_i
    C = _christoffel(D, q, dq)

    pts, coms = _points(p, q, p0)
    Je = {k: ca.jacobian(v, qe) for k, v in pts.items()}
    De, He = _extended(p, q, dq, p0, coms)

    zero2 = ca.DM.zeros(2)
    potential = sum(masses[i] * p.gravity * ca.substitute(coms[name][1], p0, zero2) for i, name in enumerate(_LINKS))
    return SymbolicBiped(
        q=q,
        dq=dq,
        ddq=ddq,
        p0=p0,
        dp0=dp0,
        D=D,
        C=C,
        G=G,
        H=H,
        De=De,
        He=He,
        points={k: ca.substitute(v, p0, zero2) for k, v in pts.items()},
        coms={k: ca.substitute(v, p0, zero2) for k, v in coms.items()},
        kinetic=0.5 * dq.T @ D @ dq,
        potential=potential,
        jacobians_e=Je,
    )


_LINKS = ("stance_tibia", "stance_femur", "torso", "swing_femur", "swing_tibia")


def _christoffel(D, q, dq):
    dD = [ca.jacobian(D[:, j], q) for j in range(5)]  # dD[j][k, i] = dD_kj / dq_i
    C = ca.SX.zeros(5, 5)
    for k in range(5):
        for j in range(5):
            cc = 0
            for i in range(5):
                cc += 0.5 * (dD[j][k, i] + dD[i][k, j] - dD[j][i, k]) * dq[i]
            C[k, j] = cc
    return C


def _points(p: BipedParameters, q, p0):
    a_tst, a_fst, a_T, a_fsw, a_tsw = absolute_angles(q)
    lt, lf, lT = p.tibia_length, p.femur_length, p.torso_length
    foot = p0
    knee = foot + lt * _unit(a_tst)
    hip = knee + lf * _unit(a_fst)
    head = hip + lT * _unit(a_T)
    knee_sw = hip - lf * _unit(a_fsw)
    foot_sw = knee_sw - lt * _unit(a_tsw)
    points = {
        "stance_foot": foot,
        "stance_knee": knee,
        "hip": hip,
        "torso_top": head,
        "swing_knee": knee_sw,
        "swing_foot": foot_sw,
    }
    # Tibia CoM is tibia_com from the knee, i.e. (lt - tibia_com) from the foot.
    coms = {
        "stance_tibia": foot + (lt - p.tibia_com) * _unit(a_tst),
        "stance_femur": hip - p.femur_com * _unit(a_fst),
        "torso": hip + p.torso_com * _unit(a_T),
        "swing_femur": hip - p.femur_com * _unit(a_fsw),
        "swing_tibia": knee_sw - p.tibia_com * _unit(a_tsw),
    }
    return points, coms


def _extended(p: BipedParameters, q, dq, p0, coms):
    """Extended inertia D_e (7x7) and bias H_e (stance foot at rest) in q_e = (q, p0)."""
    qe = ca.vertcat(q, p0)
    angles = absolute_angles(q)
    masses = [p.tibia_mass, p.femur_mass, p.torso_mass, p.femur_mass, p.tibia_mass]
    inertias = [p.tibia_inertia, p.femur_inertia, p.torso_inertia, p.femur_inertia, p.tibia_inertia]
    De = ca.SX.zeros(7, 7)
    potential = 0
    for name, ang, m, inertia in zip(_LINKS, angles, masses, inertias):
        pos = coms[name]
        Jv = ca.jacobian(pos, qe)
        Jw = ca.jacobian(ang, qe)
        De += m * (Jv.T @ Jv) + inertia * (Jw.T @ Jw)
        potential += m * p.gravity * pos[1]
    rotor = p.reflected_rotor_inertia
    for i in range(1, 5):
        De[i, i] += rotor
    # d/dt(De dqe) - dT/dqe + dV/dqe with dp0 = 0.
    dqe_rest = ca.vertcat(dq, ca.SX.zeros(2))
    kin_e = 0.5 * dqe_rest.T @ De @ dqe_rest
    He = ca.jtimes(De @ dqe_rest, q, dq) - ca.gradient(kin_e, qe) + ca.gradient(potential, qe)
    return De, He


def derive_reference(params: BipedParameters) -> SymbolicBiped:
    """Independent derivation for validation: Jacobians of the CoMs and Christoffel symbols.

    D = sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i (+ rotors), C from the
    Christoffel symbols of D, G = dV/dq; H = C dq + G. Slower to evaluate than
    :func:`derive`, and shares none of its formulas beyond the link geometry.
    """
    p = params
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    ddq = ca.SX.sym("ddq", 5)
    p0 = ca.SX.sym("p0", 2)
    dp0 = ca.SX.sym("dp0", 2)
    pts, coms = _points(p, q, p0)
    De, He = _extended(p, q, dq, p0, coms)
    zero2 = ca.DM.zeros(2)
    D = ca.substitute(De[:5, :5], p0, zero2)
    C = _christoffel(D, q, dq)
    masses = [p.tibia_mass, p.femur_mass, p.torso_mass, p.femur_mass, p.tibia_mass]
    potential = sum(m * p.gravity * ca.substitute(coms[name][1], p0, zero2) for name, m in zip(_LINKS, masses))
    G = ca.gradient(potential, q)
    qe = ca.vertcat(q, p0)
    return SymbolicBiped(
        q=q,
        dq=dq,
        ddq=ddq,
        p0=p0,
        dp0=dp0,
        D=D,
        C=C,
        G=G,
        H=C @ dq + G,
        De=De,
        He=He,
        points={k: ca.substitute(v, p0, zero2) for k, v in pts.items()},
        coms={k: ca.substitute(v, p0, zero2) for k, v in coms.items()},
        kinetic=0.5 * dq.T @ D @ dq,
        potential=potential,
        jacobians_e={k: ca.jacobian(v, qe) for k, v in pts.items()},
    )


# ---- frozen copy of biped.py::_build_casadi (returns a dict of functions) ----
from hinfwalk._casadi import dense_function, spd_solve  # noqa: E402


class _NS(dict):
    __getattr__ = dict.__getitem__


def CasadiBiped(**kw):  # noqa: N802
    return _NS(kw)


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


def legacy_functions(params):
    """CasADi functions of today's (pre-generic) RABBIT model for ``params``."""
    return _build_casadi(derive(params))
