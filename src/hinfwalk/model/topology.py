"""A description compiled into the model's stance-leg labels (numbers only, no CasADi).

:func:`compile_topology` re-roots the description's torso-rooted tree at the
stance (left) foot and returns everything the symbolic derivation and the
later stages need:

* the links in model order (stance foot link, the stance leg up, the torso,
  the swing leg down, other links) with labels ``stance_<role>``, ``torso``,
  ``swing_<role>``;
* the absolute angles a = T q (T an integer matrix): ``a_k = a_parent(k) +
  sign_k q_k`` along the re-rooted tree, a_k being link k's frame angle less a
  per-link constant (the constants are the same for a link of either leg, so
  the relabeling is linear, with no offsets);
* every joint origin, centre of mass and named point as p0 + sum_j w_j e(a_j)
  with complex coefficients w_j (e(a) = (cos a, sin a); an off-axis
  coefficient u + i v stands for u e(a) + v e_perp(a)), both as a coefficient
  row and as a chain of terms (base, link, w) that the derivation turns into
  CasADi expressions in the same order;
* B, the relabel matrix R = T^-1 P T (P swaps the legs' links), the torque
  relabeling (swapping the legs' joints), the phase row, the leg length.
"""

from __future__ import annotations

import cmath
import math
import re
from dataclasses import dataclass

import numpy as np

__all__ = ["Topology", "compile_topology", "exact_unit"]


def exact_unit(angle: float) -> complex:
    """e^{i angle}, exact for multiples of pi/2 (within 1e-12 rad).

    Parameters
    ----------
    angle : float
        (rad).

    Returns
    -------
    complex
    """
    k = round(angle / (math.pi / 2))
    if abs(angle - k * (math.pi / 2)) < 1e-12:
        return (1.0 + 0j, 1j, -1.0 + 0j, -1j)[k % 4]
    return complex(math.cos(angle), math.sin(angle))


def _direction(v: complex) -> complex:
    """Unit complex number along v, exact for axis-aligned v."""
    if v.imag == 0.0:
        return complex(math.copysign(1.0, v.real), 0.0)
    if v.real == 0.0:
        return complex(0.0, math.copysign(1.0, v.imag))
    return v / abs(v)


@dataclass(frozen=True)
class Term:
    """One step of a position chain: position = position(base) + w e(a_link) (base None: the stance foot p0)."""

    base: str | None
    link: int
    w: complex


@dataclass(frozen=True, eq=False)
class Topology:
    """The stance-labeled structure of a description (see the module docstring).

    Attributes
    ----------
    n, n_u : int
        Coordinates and actuated joints.
    link_names, link_labels : tuple of str
        Description names and model labels of the links in model order.
    parent, sign : ndarray (n,) of int
        a_k = a_parent[k] + sign[k] q_k (parent[0] = -1, a_0 = q_0).
    T : ndarray (n, n)
        a = T q.
    masses, inertias : ndarray (n,)
    rotor : ndarray (n,)
        Reflected rotor inertia (kg m^2) on the diagonal of D per coordinate.
    units : tuple of complex
        Unit complex numbers, one per link: a vector r of link k's description frame is ``r units[k] e(a_k)``
        in the plane (a_k the model's absolute angle of the link).
    origins, coms, points : dict of str -> Term
        Position chains (origins keyed ``o<k>``; CoMs by link label; points by name).
    rows : dict of str -> ndarray (n,) complex
        Coefficient rows of every chain key.
    point_names : tuple of str
    B : ndarray (n, n_u)
    relabel : ndarray (n, n)
    torque_relabel : ndarray (n_u, n_u)
    phase_row : ndarray (n,)
    coordinate_joints : tuple of str
        Description joint name of each coordinate k >= 1 (stance labels: left leg).
    coordinate_labels, torque_labels : tuple of str
    leg_length : float
        |hip - foot| at zero joint angles (m).
    fall_points : tuple of str
    mirror_link : tuple of int
        The model index of each link's counterpart on the other leg (itself for the torso links).
    mirror_coordinate : tuple of int
        The coordinate that names the same role after an impact (its joint is then the mirror joint).
    """

    n: int
    n_u: int
    link_names: tuple
    link_labels: tuple
    parent: np.ndarray
    sign: np.ndarray
    T: np.ndarray
    masses: np.ndarray
    inertias: np.ndarray
    rotor: np.ndarray
    units: tuple
    origins: dict
    coms: dict
    points: dict
    rows: dict
    point_names: tuple
    B: np.ndarray
    relabel: np.ndarray
    torque_relabel: np.ndarray
    phase_row: np.ndarray
    coordinate_joints: tuple
    coordinate_labels: tuple
    torque_labels: tuple
    leg_length: float
    fall_points: tuple
    mirror_link: tuple
    mirror_coordinate: tuple


def leg_point_role(name: str, side: str) -> str:
    """``left_tibia`` -> ``tibia`` (the leg key removed as an underscore-separated token)."""
    out = re.sub(rf"(^|_){side}(_|$)", lambda m: "_" if (m.group(1) and m.group(2)) else "", name).strip("_")
    return out or name


def compile_topology(d) -> Topology:
    """Compile a :class:`~hinfwalk.model.description.RobotDescription` (raises ValueError naming the field).

    Parameters
    ----------
    d : RobotDescription
        The validated description.

    Returns
    -------
    Topology

    Raises
    ------
    ValueError
        If the legs are not two identical chains from the torso, or another structural rule fails.
    """
    index = {lk.name: i for i, lk in enumerate(d.links)}
    root = next(lk for lk in d.links if lk.parent is None)
    left, right = list(d.legs.left), list(d.legs.right)
    leg_of = _check_leg_chains(d, index, root, left, right)
    _check_identical_legs(d, index, left, right)
    foot = _leg_foot(d)

    order, labels = _model_order(d, root, left, right, leg_of)
    n = len(order)
    pos = {name: k for k, name in enumerate(order)}
    L = len(left)
    parent, sign, joints, units, T = _reroot(d, order, pos, L, left, foot)

    chains = _Chains(n, foot, units)
    coms = _link_chains(d, chains, order, labels, parent, joints, L)
    leg_pts, body_pts = _sorted_points(d, index, root, left, leg_of, L, foot)
    points, names = _point_chains(chains, leg_pts, body_pts, pos, left, right)
    chains.key_rows_by_name()
    rows = chains.rows

    actuated, B, rotor = _inputs(d, joints, n)
    mirror_link, R, joint_name, mirror_coordinate, Tu = _relabeling(d, order, pos, left, right, joints, T, actuated)
    coordinate_labels, torque_labels = _coordinate_and_torque_labels(labels, joints, leg_of, L, actuated)

    hip_row = rows["hip"]
    leg_length = float(abs(hip_row.sum()))
    row = _phase_row(d, T, hip_row, L, coordinate_labels)
    fall = _fall_points(d, names)

    return Topology(
        n=n,
        n_u=len(actuated),
        link_names=tuple(order),
        link_labels=tuple(labels),
        parent=parent,
        sign=sign,
        T=T,
        masses=np.array([d.link(nm).mass for nm in order], dtype=float),
        inertias=np.array([d.link(nm).inertia for nm in order], dtype=float),
        rotor=rotor,
        units=tuple(units),
        origins={k: v for k, v in chains.terms.items() if k.startswith("o")},
        coms=coms,
        points=points,
        rows=rows,
        point_names=tuple(names),
        B=B,
        relabel=R,
        torque_relabel=Tu,
        phase_row=row,
        coordinate_joints=tuple(joint_name[1:]),
        coordinate_labels=coordinate_labels,
        torque_labels=torque_labels,
        leg_length=leg_length,
        fall_points=fall,
        mirror_link=tuple(mirror_link),
        mirror_coordinate=tuple(mirror_coordinate),
    )


# -- the legs: chains from the torso, identical ---------------------------------------------------
def _check_leg_chains(d, index: dict, root, left: list, right: list) -> dict:
    """Check that the legs are two disjoint chains of equal length from the torso; return name -> (side, depth)."""
    for side, chain in (("left", left), ("right", right)):
        for i, name in enumerate(chain):
            if name not in index:
                raise ValueError(f"legs.{side}[{i}]: unknown link {name!r} (links: {sorted(index)})")
            lk = d.links[index[name]]
            want = root.name if i == 0 else chain[i - 1]
            if lk.parent != want:
                what = f"a child of the torso {root.name!r}" if i == 0 else f"the child of {want!r}"
                raise ValueError(
                    f"legs.{side}[{i}]: {name!r} must be {what} (a leg is a chain from the hip to the foot); "
                    f"its parent is {lk.parent!r}"
                )
    if len(left) != len(right):
        raise ValueError(f"legs.right: the legs must be identical: {len(right)} links but legs.left has {len(left)}")
    both = set(left) & set(right)
    if both:
        raise ValueError(f"legs.right: links {sorted(both)} are in both legs")
    leg_of = {name: ("left", i) for i, name in enumerate(left)} | {name: ("right", i) for i, name in enumerate(right)}
    for i, lk in enumerate(d.links):
        if lk.name not in leg_of and lk.parent in leg_of:
            raise ValueError(
                f"links[{i}].parent: {lk.name!r} hangs from the leg link {lk.parent!r} but is not in legs (a leg is a "
                "chain of links)"
            )
    return leg_of


def _origin_of(d, lk) -> complex:
    """The origin of link ``lk``'s joint in its parent's frame (default: at the parent's length along its x)."""
    if lk.joint.origin is not None:
        return complex(*lk.joint.origin)
    return complex(d.link(lk.parent).length, 0.0)


def _check_identical_legs(d, index: dict, left: list, right: list) -> None:
    """Check that each left link and its right counterpart have the same numbers (ValueError naming the field)."""
    for a, b in zip(left, right):
        la, lb = d.link(a), d.link(b)
        ja, jb = la.joint, lb.joint
        pairs = [
            ("length", la.length, lb.length),
            ("mass", la.mass, lb.mass),
            ("com", tuple(la.com), tuple(lb.com)),
            ("inertia", la.inertia, lb.inertia),
            ("joint.origin", _origin_of(d, la), _origin_of(d, lb)),
            ("joint.angle", ja.angle, jb.angle),
            ("joint.axis", tuple(ja.axis), tuple(jb.axis)),
            ("joint.actuated", ja.actuated, jb.actuated),
            ("joint.rotor_inertia", ja.rotor_inertia, jb.rotor_inertia),
            ("joint.gear_ratio", ja.gear_ratio, jb.gear_ratio),
        ]
        for field, va, vb in pairs:
            if va != vb:
                raise ValueError(
                    f"links[{index[b]}].{field}: the legs must be identical: {b}.{field} = {vb!r} but {a}.{field} = "
                    f"{va!r}"
                )


def _leg_foot(d) -> complex:
    """The foot on the leg's last link, u + i v in its frame (ValueError if it is at the link's joint)."""
    foot = complex(*d.legs.foot)
    if foot == 0:
        raise ValueError(
            "legs.foot: the foot must not be at the joint of the leg's last link (q1 is the angle of the foot -> joint "
            "direction)"
        )
    return foot


# -- model order, the re-rooted tree ---------------------------------------------------------------
def _model_order(d, root, left: list, right: list, leg_of: dict) -> tuple[list, list]:
    """The link names in model order (stance leg up, torso, swing leg down, other links) and their labels."""
    body = [lk.name for lk in d.links if lk.name not in leg_of and lk.parent is not None]
    order = list(reversed(left)) + [root.name] + right + body
    labels = []
    for name in order:
        if name in leg_of:
            side, _ = leg_of[name]
            labels.append(("stance_" if side == "left" else "swing_") + leg_point_role(name, side))
        else:
            labels.append(name)
    return order, labels


def _reroot(d, order: list, pos: dict, L: int, left: list, foot: complex):
    """The tree re-rooted at the stance foot: parent, sign, the joint's link and unit of each coordinate, T."""
    n = len(order)
    parent = np.full(n, -1, dtype=int)
    sign = np.zeros(n, dtype=int)
    joints = [None] * n  # the description joint (LinkSpec owning it) of coordinate k
    units = [0j] * n
    units[0] = (_direction(-foot)).conjugate()  # a_0 = q1 = angle of the foot -> joint direction
    for k in range(1, n):
        name = order[k]
        if k < L:  # stance leg, going up: entered through the joint of the link below
            below = d.link(order[k - 1])
            parent[k], sign[k], joints[k] = k - 1, -below.joint.sign, below
            units[k] = units[k - 1] * exact_unit(below.joint.angle).conjugate()
        elif k == L:  # the torso, through the stance leg's first joint
            below = d.link(left[0])
            parent[k], sign[k], joints[k] = k - 1, -below.joint.sign, below
            units[k] = units[k - 1] * exact_unit(below.joint.angle).conjugate()
        else:  # swing leg and other links, going down
            lk = d.link(name)
            parent[k], sign[k], joints[k] = pos[lk.parent], lk.joint.sign, lk
            units[k] = units[parent[k]] * exact_unit(lk.joint.angle)
    T = np.zeros((n, n))
    T[0, 0] = 1.0
    for k in range(1, n):
        T[k] = T[parent[k]]
        T[k, k] = float(sign[k])
    return parent, sign, joints, units, T


# -- position chains -------------------------------------------------------------------------------
class _Chains:
    """Position chains (``terms``) and their coefficient rows (``rows``), in the order they are added."""

    def __init__(self, n: int, foot: complex, units: list):
        self.n, self.foot, self.units = n, foot, units
        self.terms: dict[str, Term] = {}
        self.rows: dict[str, np.ndarray] = {}

    def add(self, key: str, base: str | None, link: int, w: complex) -> None:
        """Add position(key) = position(base) + w e(a_link) (base None: the stance foot)."""
        self.terms[key] = Term(base, link, w)
        row = self.rows[base].copy() if base is not None else np.zeros(self.n, dtype=complex)
        if w != 0:
            row[link] = row[link] + w
        self.rows[key] = row

    def point(self, key: str, k: int, r: complex) -> None:
        """Add the point r (link k's description frame) of link k."""
        if k == 0:  # on the stance foot's link: from the foot itself
            self.add(key, None, 0, (r - self.foot) * self.units[0])
        else:
            self.add(key, f"o{k}", k, r * self.units[k])

    def key_rows_by_name(self) -> None:
        """Key the rows of points and CoMs by point name and link label (the ``p:``/``com:`` prefixes dropped)."""
        rows = self.rows
        for key in list(rows):
            if key.startswith("p:"):
                rows[key[2:]] = rows.pop(key)
            elif key.startswith("com:"):
                rows[key[4:]] = rows.pop(key)


def _link_chains(d, chains: _Chains, order: list, labels: list, parent, joints: list, L: int) -> dict:
    """Add the chains of every joint origin (``o<k>``) and centre of mass; return the CoMs by link label."""
    n, units = chains.n, chains.units
    chains.add("o0", None, 0, -chains.foot * units[0])  # the foot link's joint
    for k in range(1, n):
        name = order[k]
        if k <= L:  # origin(upper) = origin(lower) - R(b_upper) j_lower
            below = joints[k]
            chains.add(f"o{k}", f"o{k - 1}", k, -(_origin_of(d, below) * units[k]))
        else:
            lk = d.link(name)
            chains.add(f"o{k}", f"o{parent[k]}", parent[k], _origin_of(d, lk) * units[parent[k]])
    coms = {}
    for k, name in enumerate(order):
        lk = d.link(name)
        chains.point(f"com:{labels[k]}", k, complex(*lk.com))
        coms[labels[k]] = chains.terms[f"com:{labels[k]}"]
    return coms


# -- named points ----------------------------------------------------------------------------------
def _sorted_points(d, index: dict, root, left: list, leg_of: dict, L: int, foot: complex) -> tuple[list, list]:
    """Check the named points; return the leg points (depth, i, name, r), feet included, and the body points."""
    names_seen: dict[str, int] = {}
    leg_pts, body_pts = [], []
    for i, pt in enumerate(d.points):
        if pt.link not in index:
            raise ValueError(f"points[{i}].link: unknown link {pt.link!r} (links: {sorted(index)})")
        if pt.name in names_seen:
            raise ValueError(f"points[{i}].name: duplicate point name {pt.name!r} (also points[{names_seen[pt.name]}])")
        if pt.name.startswith(("stance_", "swing_")):
            raise ValueError(
                f"points[{i}].name: {pt.name!r}: the prefixes stance_ and swing_ are given by the model to the points "
                "of the legs"
            )
        names_seen[pt.name] = i
        if pt.link in leg_of:
            if pt.name == "foot":
                raise ValueError(f"points[{i}].name: 'foot' is the legs' point foot (legs.foot)")
            leg_pts.append((leg_of[pt.link][1], i, pt.name, complex(*pt.position)))
        else:
            if pt.name in ("stance_foot", "swing_foot"):
                raise ValueError(f"points[{i}].name: reserved")
            body_pts.append((pt.name, pt.link, complex(*pt.position)))
    leg_pts.sort(key=lambda t: (t[0], t[1]))
    leg_pts.append((L - 1, len(d.points), "foot", foot))
    if "hip" not in names_seen:
        first = d.link(left[0])
        body_pts.insert(0, ("hip", root.name, _origin_of(d, first)))
    elif d.points[names_seen["hip"]].link in leg_of:
        raise ValueError(f"points[{names_seen['hip']}].link: the hip must be on the torso (where the legs attach)")
    return leg_pts, body_pts


def _point_chains(chains: _Chains, leg_pts: list, body_pts: list, pos: dict, left: list, right: list):
    """Add the named points' chains (stance leg foot first, body, swing leg); return them by name and the names."""
    points: dict[str, Term] = {}
    names: list[str] = []
    for depth, _, pname, r in reversed(leg_pts):  # stance leg: foot first
        k = pos[left[depth]]
        chains.point(f"p:stance_{pname}", k, r)
        points[f"stance_{pname}"] = chains.terms[f"p:stance_{pname}"]
        names.append(f"stance_{pname}")
    for pname, link, r in body_pts:
        chains.point(f"p:{pname}", pos[link], r)
        points[pname] = chains.terms[f"p:{pname}"]
        names.append(pname)
    for depth, _, pname, r in leg_pts:
        k = pos[right[depth]]
        chains.point(f"p:swing_{pname}", k, r)
        points[f"swing_{pname}"] = chains.terms[f"p:swing_{pname}"]
        names.append(f"swing_{pname}")
    return points, names


# -- inputs, relabeling ----------------------------------------------------------------------------
def _inputs(d, joints: list, n: int):
    """The actuated coordinates, B (n, n_u) and the reflected rotor inertia of each coordinate."""
    actuated = [k for k in range(1, n) if joints[k].joint.actuated]
    n_u = len(actuated)
    B = np.zeros((n, n_u))
    for c, k in enumerate(actuated):
        B[k, c] = 1.0
    rotor = np.zeros(n)
    if d.rotor_inertia:
        for k in actuated:
            j = joints[k].joint
            rotor[k] = j.rotor_inertia * j.gear_ratio**2
    return actuated, B, rotor


def _relabeling(d, order: list, pos: dict, left: list, right: list, joints: list, T, actuated: list):
    """The leg swap: mirror links, R = T^-1 P T, joint names, mirror coordinates, the torque relabeling."""
    n, n_u = len(order), len(actuated)
    mirror_name = {a: b for a, b in zip(left, right)} | {b: a for a, b in zip(left, right)}
    P = np.zeros((n, n))
    mirror_link = []
    for k, name in enumerate(order):
        m = pos[mirror_name.get(name, name)]
        P[k, m] = 1.0
        mirror_link.append(m)
    Tinv = np.linalg.inv(T)
    R = Tinv @ P @ T
    Ri = np.round(R)
    if np.abs(R - Ri).max() > 1e-12:  # pragma: no cover - T is unit triangular up to signs
        raise ValueError("internal: the relabel matrix is not an integer matrix")
    R = Ri + 0.0
    joint_name = [None] + [joints[k].joint.name for k in range(1, n)]
    coord_of_joint = {joint_name[k]: k for k in range(1, n)}
    jmirror = {}
    for a, b in zip(left, right):
        jmirror[d.link(a).joint.name] = d.link(b).joint.name
        jmirror[d.link(b).joint.name] = d.link(a).joint.name
    # coordinate k names the same role after the impact; its joint is then the mirror joint
    mirror_coordinate = [0] + [coord_of_joint.get(jmirror.get(joint_name[k], joint_name[k]), k) for k in range(1, n)]
    Tu = np.zeros((n_u, n_u))
    col = {k: c for c, k in enumerate(actuated)}
    for c, k in enumerate(actuated):
        Tu[c, col[mirror_coordinate[k]]] = 1.0
    return mirror_link, R, joint_name, mirror_coordinate, Tu


# -- labels ----------------------------------------------------------------------------------------
def _coordinate_and_torque_labels(labels: list, joints: list, leg_of: dict, L: int, actuated: list):
    """``q<k> <joint label>`` of each coordinate and the joint label of each torque."""

    def jlabel(k):
        lk = joints[k]
        name = lk.joint.name
        if lk.name in leg_of:
            side = leg_of[lk.name][0]
            role = leg_point_role(name, side)
            stance = k <= L
            return ("stance " if stance else "swing ") + role.replace("_", " ")
        return name.replace("_", " ")

    n = len(labels)
    coordinate_labels = (f"q1 {labels[0].replace('_', ' ')}",) + tuple(f"q{k + 1} {jlabel(k)}" for k in range(1, n))
    torque_labels = tuple(jlabel(k) for k in actuated)
    return coordinate_labels, torque_labels


# -- phase row, falls ------------------------------------------------------------------------------
def _phase_row(d, T, hip_row, L: int, coordinate_labels: tuple) -> np.ndarray:
    """The phase row (given, or the stance foot-hip line's, checked linear in q), checked monotone along a gait."""
    n = T.shape[0]
    if d.phase.kind == "row":
        row = np.array(d.phase.row, dtype=float)
        if row.shape != (n,):
            raise ValueError(
                f"phase.row: must have n = {n} entries (one per coordinate {coordinate_labels}); got {len(d.phase.row)}"
            )
    else:
        z = complex(hip_row.sum())  # hip at a = 0 (zero joint angles, q1 = 0)
        g = np.array([(w / z).real for w in hip_row])
        row = g @ T
        row[np.abs(row) < 1e-15] = 0.0
        rng = np.random.default_rng(0)
        worst = 0.0
        for _ in range(8):
            q = rng.uniform(-1.0, 1.0, n)
            a = T @ q
            ang = cmath.phase(complex(np.sum(hip_row * np.exp(1j * a))))
            worst = max(worst, abs(math.remainder(ang - float(row @ q), 2 * math.pi)))
        if worst > 1e-9:
            raise ValueError(
                "phase.kind: the angle of the stance foot-hip line is not linear in q for this leg (it departs from "
                f"theta = {np.round(row, 6).tolist()} . q by up to {worst:.3g} rad: unequal link lengths, or a leg not "
                "straight at zero joint angles); give phase.kind = 'row' and phase.row"
            )
    pivot = np.linalg.solve(T, np.array([1.0 if k < L else 0.0 for k in range(n)]))
    adv = float(row @ pivot)
    if not adv > 1e-9 * max(1.0, float(np.abs(row).max())):
        raise ValueError(
            f"phase.row: theta = row . q = {np.round(row, 6).tolist()} . q is not monotone along a gait: walking "
            "forward the stance leg pivots over its foot with the other links' absolute angles roughly kept, and theta "
            f"must decrease along that motion (row . pivot must be > 0; it is {adv:.3g}); the default phase.kind = "
            "'foot_hip' (the angle of the stance foot-hip line) always is"
        )
    return row


def _fall_points(d, names: list) -> tuple:
    """The points that must stay above the ground (given, or every point but the feet and the hip)."""
    if d.contact.fall_points is None:
        legs_first = [p for p in names if p.startswith("stance_")] + [p for p in names if p.startswith("swing_")]
        body = [p for p in names if not p.startswith(("stance_", "swing_"))]
        return tuple(p for p in legs_first + body if p not in ("stance_foot", "swing_foot", "hip"))
    for i, p in enumerate(d.contact.fall_points):
        if p not in names:
            raise ValueError(f"contact.fall_points[{i}]: unknown point {p!r} (points: {names})")
        if p in ("stance_foot", "swing_foot"):
            raise ValueError(f"contact.fall_points[{i}]: the feet touch the ground by design")
    return tuple(d.contact.fall_points)
