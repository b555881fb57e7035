"""Planar URDF import and export of robot descriptions (through yourdfpy, a maintained URDF parser).

Import (:func:`from_urdf`)
--------------------------
A planar URDF: every moving joint ``revolute`` or ``continuous`` about one
axis, the plane's normal (z: the x-y plane; or y: the x-z plane, z up, as
MuJoCo-style files have it), every joint origin and inertial frame in the
plane and turned only about the normal. Fixed joints attach *frames*
(massless links: the named points, the feet) or rigid extra masses (merged
into their parent exactly: mass, CoM, inertia about the new CoM). Anything
else is an error naming the element: another joint type, an axis out of the
plane's normal, an origin out of the plane, inertia products coupling the
plane with the normal, ``<mimic>``, joint ``<dynamics>`` with damping or
friction, a fixed joint to a link that has children. Visuals, collisions,
materials, joint position limits and ``<gazebo>`` blocks do not enter the
model and are ignored.

What URDF does not say is read from a ``<hinfwalk:biped .../>`` element (the
project writes it; see :func:`to_urdf`) or given as keyword overrides, with
these defaults:

* the legs: the two chains from the root that end in a frame named
  ``<side>_foot`` (sides ``left``/``right``; left = stance labels), or the
  ``legs_left``/``legs_right`` attributes;
* named points: the other frames; a frame ``<side>_<name>`` on a leg link is
  the leg point ``<name>``;
* actuation: the joints named by a ``<transmission>`` (all revolute joints if
  the file has none); gear ratio from ``<mechanicalReduction>`` or
  ``drake:gear_ratio``, rotor inertia from ``drake:rotor_inertia`` (Drake's
  URDF extension); torque limit from the joints' ``<limit effort>``;
* gravity 9.81 m/s^2, friction 0.6, phase ``foot_hip``, fall points every
  named point but the feet and the hip, scuffing ``fall``.

Export (:func:`to_urdf`)
------------------------
The x-y plane, joints ``continuous`` about [0, 0, +-1], links with their
inertials (I about z; I also about x and y), frames as massless links on
fixed joints, transmissions for the actuated joints, and the
``<hinfwalk:biped>`` element: ``from_urdf(to_urdf(d))`` equals ``d``.
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path

import numpy as np

from .._io import reraise_interrupt
from .description import DescriptionError, RobotDescription, register_file_format, validate_description_data
from .topology import leg_point_role

__all__ = ["from_urdf", "to_urdf", "URDFError"]

HINFWALK_NS = "urn:hinfwalk:urdf"
DRAKE_NS = "http://drake.mit.edu"


class URDFError(DescriptionError):
    """A URDF element that a planar biped description cannot represent (the message names it)."""


_NO_TRANSFORM = np.eye(4)  # robot-independent: the identity homogeneous transform of URDF's 3-D frames


def _f(x: float) -> str:
    return repr(float(x))


# ----------------------------------------------------------------------------------------------
# Export
# ----------------------------------------------------------------------------------------------
def to_urdf(d: RobotDescription) -> str:
    """The description as a planar URDF (x-y plane) with the ``<hinfwalk:biped>`` extension.

    Parameters
    ----------
    d : RobotDescription

    Returns
    -------
    str
        The URDF document; :func:`from_urdf` reads it back to an equal description.
    """
    from .topology import compile_topology

    topo = compile_topology(d)
    lines = [
        '<?xml version="1.0"?>',
        f'<robot name="{d.name}" xmlns:drake="{DRAKE_NS}" xmlns:hinfwalk="{HINFWALK_NS}">',
        f"  <!-- {d.title} -->" if d.title else "",
        "  <!-- written by hinfwalk.model.urdf.to_urdf: planar (x-y plane, joints about z) -->",
    ]
    lines = [ln for ln in lines if ln]
    limit = d.actuators.torque_limit
    for lk in d.links:
        i = float(lk.inertia)
        lines += [
            f'  <link name="{lk.name}">',
            "    <inertial>",
            f'      <origin xyz="{_f(lk.com[0])} {_f(lk.com[1])} 0" rpy="0 0 0"/>',
            f'      <mass value="{_f(lk.mass)}"/>',
            f'      <inertia ixx="{_f(i)}" ixy="0" ixz="0" iyy="{_f(i)}" iyz="0" izz="{_f(i)}"/>',
            "    </inertial>",
            "  </link>",
        ]
    for lk in d.links:
        if lk.joint is None:
            continue
        j = lk.joint
        o = j.origin if j.origin is not None else (d.link(lk.parent).length, 0.0)
        lim = f'\n    <limit effort="{_f(limit)}" velocity="1000"/>' if (limit is not None and j.actuated) else ""
        lines += [
            f'  <joint name="{j.name}" type="continuous">',
            f'    <parent link="{lk.parent}"/>',
            f'    <child link="{lk.name}"/>',
            f'    <origin xyz="{_f(o[0])} {_f(o[1])} 0" rpy="0 0 {_f(j.angle)}"/>',
            f'    <axis xyz="0 0 {int(j.sign)}"/>{lim}',
            "  </joint>",
        ]
    # frames: leg points on both legs (<side>_<name>), the feet, other points by name
    legs = {"left": d.legs.left, "right": d.legs.right}
    leg_of = {nm: (side, i) for side, chain in legs.items() for i, nm in enumerate(chain)}
    frames = []
    for pt in d.points:
        if pt.link in leg_of:
            depth = leg_of[pt.link][1]
            for side, chain in legs.items():
                frames.append((f"{side}_{pt.name}", chain[depth], pt.position))
        else:
            frames.append((pt.name, pt.link, pt.position))
    for side, chain in legs.items():
        frames.append((f"{side}_foot", chain[-1], d.legs.foot))
    for name, link, pos in frames:
        lines += [
            f'  <link name="{name}"/>',
            f'  <joint name="{name}_frame" type="fixed">',
            f'    <parent link="{link}"/>',
            f'    <child link="{name}"/>',
            f'    <origin xyz="{_f(pos[0])} {_f(pos[1])} 0" rpy="0 0 0"/>',
            "  </joint>",
        ]
    for lk in d.links:
        if lk.joint is None or not lk.joint.actuated:
            continue
        j = lk.joint
        lines += [
            f'  <transmission name="{j.name}_transmission">',
            "    <type>transmission_interface/SimpleTransmission</type>",
            f'    <joint name="{j.name}">'
            "<hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>",
            f'    <actuator name="{j.name}_motor">',
            f"      <mechanicalReduction>{_f(j.gear_ratio)}</mechanicalReduction>",
            f'      <drake:gear_ratio value="{_f(j.gear_ratio)}"/>',
            f'      <drake:rotor_inertia value="{_f(j.rotor_inertia)}"/>',
            "    </actuator>",
            "  </transmission>",
        ]
    c = d.contact
    attrs = {
        "title": d.title,
        "source": d.source,
        "gravity": _f(d.gravity),
        "rotor_inertia": "true" if d.rotor_inertia else "false",
        "legs_left": " ".join(d.legs.left),
        "legs_right": " ".join(d.legs.right),
        "phase_kind": d.phase.kind,
        "phase_row": " ".join(_f(v) for v in d.phase.row) if d.phase.row is not None else "",
        "friction_coefficient": _f(c.friction_coefficient),
        "fall_points": " ".join(topo.fall_points),
        "scuffing": c.scuffing,
        "strike_min_x": _f(c.strike_min_x),
        "torque_limit": _f(limit) if limit is not None else "",
        "point_order": " ".join(pt.name for pt in d.points),
    }
    # the optimizer's targets (not dynamics), so that a round trip keeps them
    attrs.update(
        {
            f"gait_{k}": _f(v) if isinstance(v, float) else str(v)
            for k, v in d.gait.model_dump().items()
            if v is not None
        }
    )
    if d.disturbances.joint_friction is not None:
        attrs["joint_friction"] = " ".join(_f(v) for v in d.disturbances.joint_friction)
    from xml.sax.saxutils import quoteattr

    lines.append("  <hinfwalk:biped " + " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items()) + "/>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# Import
# ----------------------------------------------------------------------------------------------
def _in_plane(T: np.ndarray, normal: int, what: str) -> tuple[float, float, float]:
    """(u, v, angle) of a 4x4 transform in the plane (u, v) turned about the normal; URDFError otherwise."""
    R, p = T[:3, :3], T[:3, 3]
    if abs(p[normal]) > 1e-12:
        raise URDFError(
            f"{what}: origin out of the plane ({'xyz'[normal]} = {p[normal]:g}); "
            "a planar biped needs every origin in the plane"
        )
    n = np.zeros(3)
    n[normal] = 1.0
    if np.abs(R @ n - n).max() > 1e-9:
        raise URDFError(
            f"{what}: rotation out of the plane (only a rotation about the plane's normal {'xyz'[normal]} is planar)"
        )
    if normal == 2:
        return float(p[0]), float(p[1]), math.atan2(R[1, 0], R[0, 0])
    # x-z plane seen with z up: u = x, v = z; a rotation about +y by b turns x toward -z: angle = -b
    return float(p[0]), float(p[2]), -math.atan2(R[0, 2], R[0, 0])


def _check_link_references(xml, where: str) -> None:
    """Every joint names a parent and a child among the file's links, and no link has two parent joints
    (URDFError naming them).
    """
    links = [lk.get("name") for lk in xml.findall("link")]
    known = set(links)
    parents: dict[str, str] = {}
    for j in xml.findall("joint"):
        name = j.get("name", "?")
        for role in ("parent", "child"):
            el = j.find(role)
            ref = el.get("link") if el is not None else None
            if ref is None:
                raise URDFError(f"{where}: joint {name!r} (line {j.sourceline}): no <{role} link=...> element")
            if ref not in known:
                raise URDFError(
                    f"{where}: joint {name!r} (line {j.sourceline}): "
                    f"{role} link {ref!r} is not defined (links: {', '.join(sorted(known))})"
                )
        child = j.find("child").get("link")
        if child in parents:
            raise URDFError(
                f"{where}: link {child!r} is the child of two joints, "
                f"{parents[child]!r} and {name!r} (a URDF is a tree)"
            )
        parents[child] = name


def _snap(a: float) -> float:
    k = round(a / (math.pi / 2))
    return k * (math.pi / 2) if abs(a - k * (math.pi / 2)) < 1e-12 else a


def from_urdf(source, **overrides) -> RobotDescription:
    """A robot description from a planar URDF file (or its text).

    Parameters
    ----------
    source : str or Path
        Path of a ``.urdf`` file, or the URDF document itself.
    **overrides
        Description fields to set or replace (``gravity``, ``contact``,
        ``phase``, ``legs``, ``actuators``, ``name`` ...), as in the TOML.

    Returns
    -------
    RobotDescription

    Raises
    ------
    URDFError
        Naming the unsupported element (joint type, axis, origin, ...).
    DescriptionError
        If the resulting description is invalid (naming the field).
    """
    data, where = _read_source(source)
    xml = _parse_xml(data, where)
    robot = _load_urdf(data, where)

    moving = _check_joints(robot, where)
    axes, normal = _joint_axes(moving, where)
    links = {lk.name: lk for lk in robot.links}
    children, parent_joint, root = _joint_tree(robot, links, where)
    frames, merged = _fixed_joints(robot, links, children, normal, where)

    # -- the hinfwalk extension ---------------------------------------------------------------------
    ext = xml.find(f"{{{HINFWALK_NS}}}biped")
    ext = dict(ext.attrib) if ext is not None else {}

    desc_links = _description_links(xml, robot, links, root, children, parent_joint, merged, axes, normal, where)
    left, right, foot_frame = _legs(ext, frames, parent_joint, root, where)
    data = {
        "name": robot.name,
        "title": ext.get("title", ""),
        "source": ext.get("source", f"URDF {where}"),
        "gravity": float(ext.get("gravity", 9.81)),
        "rotor_inertia": ext.get("rotor_inertia", "true") == "true",
        "links": desc_links,
        "legs": {"left": left, "right": right, "foot": list(foot_frame[1])},
        "points": _points(frames, left, right, ext),
    }
    _add_extension_fields(data, ext, moving)
    for key, value in overrides.items():
        data[key] = value
    if "fall_points" not in data["contact"]:
        # the default of the TOML, made explicit so that a round trip compares equal
        probe = validate_description_data({**data, "contact": {**data["contact"], "fall_points": None}}, where)
        from .topology import compile_topology

        data["contact"] = {**data["contact"], "fall_points": list(compile_topology(probe).fall_points)}
    return validate_description_data(data, where)


# -- the file: bytes, XML, yourdfpy ----------------------------------------------------------------
def _read_source(source) -> tuple[bytes, str]:
    """The document's bytes and the name errors give it (the file's name, or ``URDF`` for a text)."""
    if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip().startswith("<")):
        path = Path(source)
        try:
            data = path.read_bytes()
        except IsADirectoryError:
            raise URDFError(f"{path}: is a folder, not a URDF file") from None
        return data, path.name
    return str(source).encode(), "URDF"


def _parse_xml(data: bytes, where: str):
    """The XML tree of a ``<robot>`` whose joints name known links (URDFError naming the line otherwise)."""
    from lxml import etree

    # the XML first, as bytes (lxml reads the encoding from the declaration): a syntax error names its line
    try:
        xml = etree.fromstring(data, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as exc:
        msg = re.sub(r",? line \d+, column \d+$", "", str(exc.msg))
        raise URDFError(f"{where}: not well-formed XML at line {exc.lineno}, column {exc.offset}: {msg}") from None
    if xml.tag != "robot":
        raise URDFError(f"{where}: the root element is <{xml.tag}>, not <robot> (not a URDF file)")
    _check_link_references(xml, where)
    return xml


def _load_urdf(data: bytes, where: str):
    """The yourdfpy robot of the document (its parser's errors as URDFError)."""
    import yourdfpy

    try:
        urdf = yourdfpy.URDF.load(
            io.BytesIO(data), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as exc:  # the parser's own errors (missing attributes, bad numbers)
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        raise URDFError(f"{where}: not a readable URDF: {' '.join(str(exc).split()) or type(exc).__name__}") from None
    return urdf.robot


# -- joints: planar revolute, or fixed -------------------------------------------------------------
def _check_joints(robot, where: str) -> list:
    """Check every joint is revolute, continuous or fixed, without mimic or friction; return the moving ones."""
    moving = [j for j in robot.joints if j.type != "fixed"]
    for j in robot.joints:
        if j.type not in ("revolute", "continuous", "fixed"):
            raise URDFError(
                f"{where}: joint {j.name!r}: type {j.type!r} is not supported (only "
                "revolute or continuous joints about one axis, and fixed joints)"
            )
        if j.mimic is not None:
            raise URDFError(
                f"{where}: joint {j.name!r}: <mimic> is not supported (every joint is a coordinate of the model)"
            )
        if j.dynamics is not None and ((j.dynamics.damping or 0.0) != 0.0 or (j.dynamics.friction or 0.0) != 0.0):
            raise URDFError(
                f"{where}: joint {j.name!r}: <dynamics damping/friction> is not supported (the "
                "model has no joint friction; use the simulator's JointFriction disturbance)"
            )
    if not moving:
        raise URDFError(f"{where}: no revolute joint")
    return moving


def _joint_axes(moving: list, where: str) -> tuple[dict, int]:
    """Each moving joint's (axis index, sign) and the plane's normal (1: y, 2: z), shared by all joints."""
    axes = {}
    for j in moving:
        a = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        a = a / np.linalg.norm(a)
        k = int(np.argmax(np.abs(a)))
        if abs(abs(a[k]) - 1.0) > 1e-12 or k == 0:
            raise URDFError(
                f"{where}: joint {j.name!r}: axis {a.tolist()} is not the normal "
                "of a plane of the walk (z for the x-y plane, y for the x-z plane)"
            )
        axes[j.name] = (k, float(np.sign(a[k])))
    normals = {k for k, _ in axes.values()}
    if len(normals) != 1:
        names = {k: [n for n, (kk, _) in axes.items() if kk == k] for k in normals}
        raise URDFError(
            f"{where}: joints turn about different axes "
            f"({ {'xyz'[k]: v for k, v in names.items()} }): a planar robot has one"
        )
    return axes, normals.pop()


def _joint_tree(robot, links: dict, where: str) -> tuple[dict, dict, str]:
    """The child joints of each link, the parent joint of each link, and the one root link."""
    children = {}
    parent_joint = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
        parent_joint[j.child] = j
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        raise URDFError(f"{where}: exactly one root link is needed; found {roots}")
    return children, parent_joint, roots[0]


def _joint_in_plane(j, normal: int, where: str) -> tuple[float, float, float]:
    """(u, v, angle) of a joint's origin in the plane."""
    return _in_plane(j.origin if j.origin is not None else _NO_TRANSFORM, normal, f"{where}: joint {j.name!r}")


def _inertial(lk, what: str, normal: int):
    """(mass, (u, v) CoM, inertia about the normal) of a link, None if massless (URDFError if not planar)."""
    ine = lk.inertial
    if ine is None or (ine.mass or 0.0) == 0.0:
        return None
    u, v, _ = _in_plane(ine.origin if ine.origin is not None else _NO_TRANSFORM, normal, f"{what} <inertial>")
    I = np.asarray(ine.inertia, dtype=float)
    off = [I[normal, i] for i in range(3) if i != normal]
    if max(abs(x) for x in off) > 1e-12:
        raise URDFError(f"{what} <inertia>: products coupling the plane with its normal are not planar ({off})")
    return float(ine.mass), (u, v), float(I[normal, normal])


def _fixed_joints(robot, links: dict, children: dict, normal: int, where: str) -> tuple[list, dict]:
    """The fixed joints: frames (name, parent link, (u, v)) and rigid masses to merge, by parent link."""
    frames = []  # (name, parent link, (u, v))
    merged = {}
    for j in robot.joints:
        if j.type != "fixed":
            continue
        if children.get(j.child):
            raise URDFError(
                f"{where}: fixed joint {j.name!r}: its child link {j.child!r} has "
                "children (only frames and rigid masses may be fixed)"
            )
        u, v, ang = _joint_in_plane(j, normal, where)
        ine = _inertial(links[j.child], f"{where}: link {j.child!r}", normal)
        if ine is None:
            frames.append((j.child, j.parent, (u, v)))
        else:
            m, (cu, cv), izz = ine
            c, s = math.cos(ang), math.sin(ang)
            merged.setdefault(j.parent, []).append((m, (u + c * cu - s * cv, v + s * cu + c * cv), izz))
    return frames, merged


# -- links ------------------------------------------------------------------------------------------
def _actuation(xml) -> tuple[list, set, dict, dict]:
    """The ``<transmission>`` elements, the joints they actuate, their gear ratios and rotor inertias."""
    transmissions = xml.findall("transmission")
    actuated_names, gear, rotor = set(), {}, {}
    for tr in transmissions:
        for tj in tr.findall("joint"):
            actuated_names.add(tj.get("name"))
            act = tr.find("actuator")
            if act is not None:
                red = act.find("mechanicalReduction")
                g = act.find(f"{{{DRAKE_NS}}}gear_ratio")
                r = act.find(f"{{{DRAKE_NS}}}rotor_inertia")
                if g is not None:
                    gear[tj.get("name")] = float(g.get("value"))
                elif red is not None and red.text:
                    gear[tj.get("name")] = float(red.text)
                if r is not None:
                    rotor[tj.get("name")] = float(r.get("value"))
    return transmissions, actuated_names, gear, rotor


def _combined_mass(parts: list) -> tuple[float, float, float, float]:
    """Mass, CoM (u, v) and inertia about the CoM of a link's own inertial and the masses merged into it."""
    if not parts:
        return 0.0, 0.0, 0.0, 0.0
    mass = sum(p[0] for p in parts)
    cu = sum(p[0] * p[1][0] for p in parts) / mass
    cv = sum(p[0] * p[1][1] for p in parts) / mass
    izz = sum(p[2] + p[0] * ((p[1][0] - cu) ** 2 + (p[1][1] - cv) ** 2) for p in parts)
    if len(parts) == 1:
        cu, cv, izz = parts[0][1][0], parts[0][1][1], parts[0][2]
    return mass, cu, cv, izz


def _description_links(xml, robot, links, root, children, parent_joint, merged, axes, normal, where) -> list:
    """The description's links (root first, then the moving joints' children), as plain data."""
    moving_links = [root] + [j.child for j in robot.joints if j.type != "fixed"]
    transmissions, actuated_names, gear, rotor = _actuation(xml)
    desc_links = []
    for name in moving_links:
        lk = links[name]
        ine = _inertial(lk, f"{where}: link {name!r}", normal)
        parts = ([ine] if ine is not None else []) + merged.get(name, [])
        mass, cu, cv, izz = _combined_mass(parts)
        ends = [abs(complex(*_joint_in_plane(j, normal, where)[:2])) for j in children.get(name, [])]
        length = max([e for e in ends if e > 0] or [2 * abs(complex(cu, cv)) or 0.1])
        entry = {"name": name, "length": length, "mass": mass, "com": [cu, cv], "inertia": izz}
        if name in parent_joint:
            j = parent_joint[name]
            u, v, ang = _joint_in_plane(j, normal, where)
            k, sgn = axes[j.name]
            sign = sgn if normal == 2 else -sgn  # about +y is clockwise in the x-z plane seen with z up
            entry["parent"] = j.parent
            entry["joint"] = {
                "name": j.name,
                "type": "revolute",
                "origin": [u, v],
                "angle": _snap(ang),
                "axis": [0.0, 0.0, float(sign)],
                "actuated": (j.name in actuated_names) if transmissions else True,
                "rotor_inertia": rotor.get(j.name, 0.0),
                "gear_ratio": gear.get(j.name, 1.0),
            }
        desc_links.append(entry)
    return desc_links


# -- legs, points, the extension's fields ---------------------------------------------------------
def _legs(ext: dict, frames: list, parent_joint: dict, root: str, where: str) -> tuple[list, list, tuple]:
    """The legs (from the extension, or the chains to the foot frames) and the left foot's frame."""

    def chain_to(link):
        out = []
        while link != root:
            out.append(link)
            link = parent_joint[link].parent
        return list(reversed(out))

    frame_by_name = {nm: (par, pos) for nm, par, pos in frames}
    if "legs_left" in ext:
        left, right = ext["legs_left"].split(), ext["legs_right"].split()
    else:
        feet = {side: frame_by_name.get(f"{side}_foot") for side in ("left", "right")}
        if feet["left"] is None or feet["right"] is None:
            raise URDFError(
                f"{where}: no legs: name the feet's frames left_foot and right_foot "
                "(fixed joints to massless links on the legs' last links)"
            )
        left, right = chain_to(feet["left"][0]), chain_to(feet["right"][0])
    foot_frame = frame_by_name.get("left_foot")
    if foot_frame is None or foot_frame[0] != left[-1]:
        raise URDFError(f"{where}: the frame 'left_foot' must be fixed to the left leg's last link {left[-1]!r}")
    return left, right, foot_frame


def _points(frames: list, left: list, right: list, ext: dict) -> list:
    """The named points: leg frames ``left_<name>`` as leg points, then the body's frames (``point_order``)."""
    leg_of = {nm: ("left", i) for i, nm in enumerate(left)} | {nm: ("right", i) for i, nm in enumerate(right)}
    leg_points, body_points, seen = [], [], set()
    for nm, par, pos in frames:
        if nm in ("left_foot", "right_foot"):
            continue
        if par in leg_of:
            side = leg_of[par][0]
            role = leg_point_role(nm, side)
            if side == "left" and role not in seen:
                leg_points.append({"name": role, "link": par, "position": list(pos)})
                seen.add(role)
        else:
            body_points.append({"name": nm, "link": par, "position": list(pos)})
    points = leg_points + body_points
    if ext.get("point_order"):
        order = ext["point_order"].split()
        points.sort(key=lambda p: order.index(p["name"]) if p["name"] in order else len(order))
    return points


def _add_extension_fields(data: dict, ext: dict, moving: list) -> None:
    """Add phase, contact, actuators, gait and disturbances from the extension (torque limit: else the efforts)."""
    efforts = {j.name: j.limit.effort for j in moving if j.limit is not None and j.limit.effort}
    if ext.get("phase_kind") == "row":
        data["phase"] = {"kind": "row", "row": [float(v) for v in ext["phase_row"].split()]}
    contact = {}
    if "friction_coefficient" in ext:
        contact["friction_coefficient"] = float(ext["friction_coefficient"])
    if ext.get("fall_points"):
        contact["fall_points"] = ext["fall_points"].split()
    if "scuffing" in ext:
        contact["scuffing"] = ext["scuffing"]
    if "strike_min_x" in ext:
        contact["strike_min_x"] = float(ext["strike_min_x"])
    data["contact"] = contact
    if ext.get("torque_limit"):
        data["actuators"] = {"torque_limit": float(ext["torque_limit"])}
    elif "torque_limit" not in ext and efforts:
        vals = {efforts[j.name] for j in moving if j.name in efforts}
        if len(vals) == 1:
            data["actuators"] = {"torque_limit": float(vals.pop())}
    gait = {k.removeprefix("gait_"): v for k, v in ext.items() if k.startswith("gait_")}
    if gait:
        data["gait"] = {k: int(v) if k == "degree" else float(v) for k, v in gait.items()}  # every target is a number
    if ext.get("joint_friction"):
        data["disturbances"] = {"joint_friction": [float(v) for v in ext["joint_friction"].split()]}


register_file_format(".urdf", from_urdf)
