"""Symbolic (CasADi SX) derivation of a planar biped from its description.

Conventions (SPEC section 1): x forward, y up, stance foot at the origin,
angles counter-clockwise from +x. :func:`~hinfwalk.model.topology.compile_topology`
gives the absolute link angles a = T q and every centre of mass and named
point as p0 + sum_j w_j e(a_j) with constant complex coefficients w_j
(e(a) = (cos a, sin a)). Then, with M = sum_i m_i w_i w_i^H (constant, n x n),

    kinetic energy = 0.5 sum_jk Re(M_jk e^{i(a_j - a_k)}) da_j da_k (+ inertias, rotors),

so that D = T^T [A_jk cos(a_j - a_k) + B_jk sin(a_j - a_k)] T + rotor diagonal
and H = T^T (S da^2 + g(a)) with A = Re M + diag(I), B = -Im M and
S_jk = A_jk sin(a_j - a_k) - B_jk cos(a_j - a_k): compact expressions, cheap to
evaluate (for RABBIT every w is real, B = 0, and the expressions are today's
production ones term for term). C comes from the Christoffel symbols of D.

The extended model (q, x_st, y_st) (the stance foot free in the plane) gives
D_e and H_e for the impact map and the ground reactions: from the Jacobians
of the CoMs and of the link angles, as before.

:func:`derive_reference` is an independent derivation for the tests: the
torso-rooted tree's homogeneous transforms (rotation matrices, no complex
coefficients, no angle matrix), D = sum m Jv^T Jv + I Jw^T Jw, Christoffel
symbols, G = dV/dq.

RABBIT's constants ``RELABEL``, ``INPUT_MATRIX``, ``POINT_NAMES``,
``ANGLE_MAP`` stay here for backward compatibility; every stage reads a
model's own (``model.relabel``, ``model.B`` ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = [
    "SymbolicBiped",
    "derive",
    "derive_reference",
    "RELABEL",
    "INPUT_MATRIX",
    "POINT_NAMES",
    "ANGLE_MAP",
    "absolute_angles",
]

from .parameters import ANGLE_MAP, INPUT_MATRIX, POINT_NAMES, RELABEL  # noqa: E402,F401  (RABBIT's constants, for compatibility)


@dataclass(frozen=True)
class SymbolicBiped:
    """Symbols and expressions of the biped (CasADi SX).

    Attributes
    ----------
    q, dq, ddq : SX (n,)
        Generalized coordinates, velocities, accelerations.
    p0, dp0 : SX (2,)
        Stance-foot position and velocity (extended coordinates only).
    D, C : SX (n, n)
        Inertia and Coriolis matrices of the pinned model.
    G, H : SX (n,)
        Gravity vector and H = C dq + G.
    De : SX (n + 2, n + 2)
        Extended inertia matrix in q_e = (q, x_st, y_st).
    He : SX (n + 2,)
        Extended C_e dq_e + G_e evaluated at dp0 = 0 (stance foot at rest).
    points : dict of SX (2,)
        Named points (stance foot at the origin), in the model's point order.
    coms : dict of SX (2,)
        Centres of mass by link label (``stance_tibia``, ``torso`` ...).
    kinetic, potential : SX scalar
        Energies of the pinned model (p0 = 0).
    jacobians_e : dict of SX (2, n + 2)
        Jacobians of the points with respect to q_e.
    angles : list of SX
        Absolute link angles a (model link order).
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
    angles: list | None = None


def _unit(a):
    return ca.vertcat(ca.cos(a), ca.sin(a))


def _perp(a):
    return ca.vertcat(-ca.sin(a), ca.cos(a))


def _term(w: complex, a):
    if w.imag == 0.0:
        return w.real * _unit(a)
    if w.real == 0.0:
        return w.imag * _perp(a)
    return w.real * _unit(a) + w.imag * _perp(a)


def absolute_angles(q):
    """RABBIT's absolute link angles (stance tibia, stance femur, torso, swing femur, swing tibia).

    SPEC section 1: a_t,st = q1, a_f,st = q1 + q2, a_T = a_f,st + q3, a_f,sw = a_T - q4, a_t,sw = a_f,sw - q5.

    Parameters
    ----------
    q : sequence of 5 (numbers or CasADi expressions)
        RABBIT's coordinates (rad).

    Returns
    -------
    tuple of 5
        The absolute angles (rad), of the type of ``q``'s entries.
    """
    a_tst = q[0]
    a_fst = q[0] + q[1]
    a_T = a_fst + q[2]
    a_fsw = a_T - q[3]
    a_tsw = a_fsw - q[4]
    return a_tst, a_fst, a_T, a_fsw, a_tsw


def _topology(source):
    from .description import RobotDescription, description_from_parameters, load_description
    from .parameters import BipedParameters
    from .topology import Topology, compile_topology

    if isinstance(source, Topology):
        return source
    if isinstance(source, BipedParameters):
        return compile_topology(description_from_parameters(source))
    if not isinstance(source, RobotDescription):
        source = load_description(source)
    return compile_topology(source)


def _gravity(source) -> float:
    from .parameters import BipedParameters

    if isinstance(source, BipedParameters):
        return source.gravity
    g = getattr(source, "gravity", None)
    if g is None:
        raise TypeError("derive needs a RobotDescription or BipedParameters (the topology has no gravity)")
    return float(g)


def _chain_angles(topo, q):
    a = [q[0]]
    for k in range(1, topo.n):
        a.append(a[topo.parent[k]] + q[k] if topo.sign[k] > 0 else a[topo.parent[k]] - q[k])
    return a


def _positions(topo, angles, p0):
    """Origins, CoMs and named points as SX, built along the chains (p0 the stance foot)."""
    cache: dict = {}

    def build(key: str, term):
        if key in cache:
            return cache[key]
        base = p0 if term.base is None else build(term.base, topo.origins[term.base])
        expr = base if term.w == 0 else base + _term(term.w, angles[term.link])
        cache[key] = expr
        return expr

    points = {name: build("p:" + name, t) for name, t in topo.points.items()}
    coms = {label: build("com:" + label, t) for label, t in topo.coms.items()}
    return points, coms


#: How :func:`derive` evaluates the trigonometric terms (see its docstring).
TRIG_FORMS = ("products", "differences")


def derive(source, gravity: float | None = None, *, trig: str = "products") -> SymbolicBiped:
    """Derive the biped's dynamics symbolically (the production formulation).

    Parameters
    ----------
    source : RobotDescription, BipedParameters, str or Path
        The robot (a shipped name or a description file is loaded).
    gravity : float, optional
        m/s^2; default the description's.
    trig : {"products", "differences"}
        ``"products"`` (default): the sine and cosine of each absolute link
        angle are evaluated once and cos(a_j - a_k), sin(a_j - a_k) are
        formed from them by the addition formulas (2n trigonometric calls
        per state instead of n(n - 1) + n + ...: RABBIT's forward dynamics
        goes from 37 to 10, and trigonometric calls are most of its cost).
        ``"differences"``: cos(a_j - a_k) directly, term for term the
        expressions of hinfwalk before robot descriptions (the two agree
        to rounding, ~1e-15 relative).

    Returns
    -------
    SymbolicBiped
        Expressions in terms of the SX symbols it carries (sizes n, n + 2).
    """
    if trig not in TRIG_FORMS:
        raise ValueError(f"trig must be one of {TRIG_FORMS}; got {trig!r}")
    from .description import RobotDescription, load_description
    from .parameters import BipedParameters

    if not isinstance(source, (BipedParameters, RobotDescription)):
        source = load_description(source)
    topo = _topology(source)
    g0 = _gravity(source) if gravity is None else float(gravity)
    n = topo.n
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    ddq = ca.SX.sym("ddq", n)
    p0 = ca.SX.sym("p0", 2)
    dp0 = ca.SX.sym("dp0", 2)
    qe = ca.vertcat(q, p0)

    T = ca.DM(topo.T)
    angles = _chain_angles(topo, q)
    a = T @ q if trig == "differences" else ca.vertcat(*angles)
    da = T @ dq
    if trig == "products":  # one sine and one cosine per link angle (shared with the points' expressions)
        cos_a = [ca.cos(a[j]) for j in range(n)]
        sin_a = [ca.sin(a[j]) for j in range(n)]

        def cos_diff(j, k):
            return cos_a[j] * cos_a[k] + sin_a[j] * sin_a[k]

        def sin_diff(j, k):
            return sin_a[j] * cos_a[k] - cos_a[j] * sin_a[k]

        def cos_of(j):
            return cos_a[j]

        def sin_of(j):
            return sin_a[j]
    else:

        def cos_diff(j, k):
            return ca.cos(a[j] - a[k])

        def sin_diff(j, k):
            return ca.sin(a[j] - a[k])

        def cos_of(j):
            return ca.cos(a[j])

        def sin_of(j):
            return ca.sin(a[j])

    masses, inertias = topo.masses, topo.inertias
    K = np.array([topo.rows[label] for label in topo.link_labels])  # CoM coefficients (n links x n angles)
    real = not np.any(K.imag)
    if real:
        c = np.ascontiguousarray(K.real)
        Mconst = (c.T * masses) @ c + np.diag(inertias)
        Bconst = np.zeros((n, n))
    else:
        Mc_ = (K.T * masses) @ K.conj()
        Mconst = Mc_.real + np.diag(inertias)
        Bconst = -Mc_.imag
    Mc = ca.SX.zeros(n, n)
    S = ca.SX.zeros(n, n)
    for j in range(n):
        for k in range(n):
            A, Bjk = Mconst[j, k], Bconst[j, k]
            if A == 0.0 and Bjk == 0.0:
                continue
            if j == k:
                Mc[j, k] = A * 1.0
                continue
            if Bjk == 0.0:
                Mc[j, k] = A * cos_diff(j, k)
                S[j, k] = A * sin_diff(j, k)
            else:
                Mc[j, k] = A * cos_diff(j, k) + Bjk * sin_diff(j, k)
                S[j, k] = A * sin_diff(j, k) - Bjk * cos_diff(j, k)
    g_terms = []
    for j in range(n):  # dV/da_j = g sum_i m_i (Re w_ij cos a_j - Im w_ij sin a_j)
        mu_re = float(masses @ c[:, j]) if real else float(masses @ np.ascontiguousarray(K.real)[:, j])
        mu_im = 0.0 if real else float(masses @ np.ascontiguousarray(K.imag)[:, j])
        if mu_im == 0.0:
            g_terms.append(g0 * mu_re * cos_of(j))
        else:
            g_terms.append(g0 * mu_re * cos_of(j) - g0 * mu_im * sin_of(j))
    g_a = ca.vertcat(*g_terms)
    D = T.T @ Mc @ T + ca.diag(ca.DM(topo.rotor.tolist()))
    G = T.T @ g_a
    H = T.T @ (S @ (da**2)) + G

    C = _christoffel(D, q, dq)

    pts, coms = _positions(topo, angles, p0)
    Je = {k: ca.jacobian(v, qe) for k, v in pts.items()}
    De, He = _extended(topo, g0, q, dq, p0, coms, angles)

    zero2 = ca.DM.zeros(2)
    potential = sum(
        masses[i] * g0 * ca.substitute(coms[label][1], p0, zero2) for i, label in enumerate(topo.link_labels)
    )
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
        angles=angles,
    )


def _christoffel(D, q, dq):
    n = D.shape[0]
    dD = [ca.jacobian(D[:, j], q) for j in range(n)]  # dD[j][k, i] = dD_kj / dq_i
    C = ca.SX.zeros(n, n)
    for k in range(n):
        for j in range(n):
            cc = 0
            for i in range(n):
                cc += 0.5 * (dD[j][k, i] + dD[i][k, j] - dD[j][i, k]) * dq[i]
            C[k, j] = cc
    return C


def _extended(topo, g0, q, dq, p0, coms, angles):
    """Extended inertia D_e and bias H_e (stance foot at rest) in q_e = (q, p0)."""
    n = topo.n
    qe = ca.vertcat(q, p0)
    De = ca.SX.zeros(n + 2, n + 2)
    potential = 0
    for label, ang, m, inertia in zip(topo.link_labels, angles, topo.masses, topo.inertias):
        pos = coms[label]
        Jv = ca.jacobian(pos, qe)
        Jw = ca.jacobian(ang, qe)
        De += m * (Jv.T @ Jv) + inertia * (Jw.T @ Jw)
        potential += m * g0 * pos[1]
    for i in range(1, n):
        if topo.B[i].any():
            De[i, i] += topo.rotor[i]
    dqe_rest = ca.vertcat(dq, ca.SX.zeros(2))
    kin_e = 0.5 * dqe_rest.T @ De @ dqe_rest
    He = ca.jtimes(De @ dqe_rest, q, dq) - ca.gradient(kin_e, qe) + ca.gradient(potential, qe)
    return De, He


# ----------------------------------------------------------------------------------------------
# Independent derivation (tests): homogeneous transforms of the torso-rooted tree
# ----------------------------------------------------------------------------------------------
def _rot(angle):
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def _hom(R, t):
    return ca.vertcat(ca.horzcat(R, t), ca.DM([[0, 0, 1]]))


def derive_reference(source) -> SymbolicBiped:
    """Independent derivation for validation (slower; shares no formula with :func:`derive`).

    The description's tree is walked from the torso with 3x3 homogeneous
    transforms H_child = H_parent Trans(origin) Rot(angle + sign phi); the
    torso's world pose is fixed by the stance foot (at p0) and q1 (the angle
    of the foot -> joint direction of the stance foot's link). Then
    D = sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i (+ rotors), C from the
    Christoffel symbols of D, G = dV/dq, H = C dq + G, D_e likewise in q_e.

    Parameters
    ----------
    source : RobotDescription, BipedParameters, str or Path
    """
    from .description import RobotDescription, description_from_parameters, load_description
    from .parameters import BipedParameters
    from .topology import compile_topology

    if isinstance(source, BipedParameters):
        desc = description_from_parameters(source)
    elif isinstance(source, RobotDescription):
        desc = source
    else:
        desc = load_description(source)
    topo = compile_topology(desc)
    n = topo.n
    g0 = desc.gravity
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    ddq = ca.SX.sym("ddq", n)
    p0 = ca.SX.sym("p0", 2)
    dp0 = ca.SX.sym("dp0", 2)
    qe = ca.vertcat(q, p0)

    # physical joint angles phi (left = stance leg, right = swing leg) from the coordinates
    phi = {jn: q[k + 1] for k, jn in enumerate(topo.coordinate_joints)}
    root = next(lk for lk in desc.links if lk.parent is None)
    # relative frames in the torso frame: angle (SX) and origin (SX 2-vector), via homogeneous transforms
    Hrel = {root.name: ca.SX.eye(3)}
    ang_rel = {root.name: ca.SX(0)}
    todo = [root.name]
    while todo:
        par = todo.pop(0)
        for lk in desc.links:
            if lk.parent != par:
                continue
            j = lk.joint
            o = j.origin if j.origin is not None else (desc.link(par).length, 0.0)
            rel = j.angle + j.sign * phi[j.name]
            Hrel[lk.name] = Hrel[par] @ _hom(ca.SX.eye(2), ca.DM(list(o))) @ _hom(_rot(rel), ca.DM.zeros(2))
            ang_rel[lk.name] = ang_rel[par] + rel
            todo.append(lk.name)
    foot_link = desc.legs.left[-1]
    f = np.array(desc.legs.foot, dtype=float)
    foot_t = (Hrel[foot_link] @ ca.DM([f[0], f[1], 1.0]))[:2]
    # q1 = world angle of (link origin - foot) = torso angle + ang_rel(foot link) + angle of (-f) in the link frame
    phi_T = q[0] - float(np.arctan2(-f[1], -f[0])) - ang_rel[foot_link]
    RT = _rot(phi_T)
    pT = p0 - RT @ foot_t

    def world(link: str, r):
        loc = (Hrel[link] @ ca.DM([float(r[0]), float(r[1]), 1.0]))[:2]
        return pT + RT @ loc

    De = ca.SX.zeros(n + 2, n + 2)
    potential = 0
    coms = {}
    for label, name in zip(topo.link_labels, topo.link_names):
        lk = desc.link(name)
        pos = world(name, lk.com)
        coms[label] = pos
        Jv = ca.jacobian(pos, qe)
        Jw = ca.jacobian(phi_T + ang_rel[name], qe)
        De += lk.mass * (Jv.T @ Jv) + lk.inertia * (Jw.T @ Jw)
        potential += lk.mass * g0 * pos[1]
    for i in range(1, n):
        De[i, i] += float(topo.rotor[i])
    # named points
    pts = {}
    sides = {"stance_": desc.legs.left, "swing_": desc.legs.right}
    for name in topo.point_names:
        if name in ("stance_foot", "swing_foot"):
            chain = sides[name.split("_")[0] + "_"]
            pts[name] = world(chain[-1], f)
            continue
        spec = None
        for pt in desc.points:
            if pt.name == name or name in ("stance_" + pt.name, "swing_" + pt.name):
                spec = pt
                break
        if spec is None:  # the automatic hip: the left leg's attachment on the torso
            first = desc.link(desc.legs.left[0])
            o = first.joint.origin if first.joint.origin is not None else (root.length, 0.0)
            pts[name] = world(root.name, o)
            continue
        link = spec.link
        for prefix, chain in sides.items():
            if name.startswith(prefix) and link in desc.legs.left + desc.legs.right:
                depth = (desc.legs.left + desc.legs.right).index(link) % len(chain)
                link = chain[depth]
        pts[name] = world(link, spec.position)
    zero2 = ca.DM.zeros(2)
    D = ca.substitute(De[:n, :n], p0, zero2)
    C = _christoffel(D, q, dq)
    pot0 = ca.substitute(potential, p0, zero2)
    G = ca.gradient(pot0, q)
    dqe_rest = ca.vertcat(dq, ca.SX.zeros(2))
    kin_e = 0.5 * dqe_rest.T @ De @ dqe_rest
    He = ca.jtimes(De @ dqe_rest, q, dq) - ca.gradient(kin_e, qe) + ca.gradient(potential, qe)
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
        potential=pot0,
        jacobians_e={k: ca.jacobian(v, qe) for k, v in pts.items()},
    )
