"""Robot descriptions: a planar kinematic tree with a torso, two identical legs and point feet.

A description (a TOML file, validated with pydantic) is everything the model
stage needs to derive a robot's hybrid model: the links (parent, length, mass,
centre of mass, inertia), the joints (axis, zero angle, actuation, rotor
inertia and gear ratio), which links form the two legs (so that the relabeling
of states and torques at an impact is derived, not typed), the named points
(knees, torso top ...), the phase variable, the contact and fall rules, the
ground friction and the actuators' torque limit. The robots that ship with
hinfwalk are ``robots/*.toml`` beside this module (:func:`list_robots`).

Geometry
--------
The tree is rooted at the torso (the one link without a parent). Every link
has its own frame: the origin at the joint with its parent, the x axis along
the link (its far end is at ``(length, 0)``). A joint sits at ``origin`` in
the parent's frame (default: the parent's far end ``(parent.length, 0)``);
at zero joint angle the child's x axis makes the angle ``angle`` (rad,
counter-clockwise) with the parent's; the joint angle phi turns the child
about ``axis`` = [0, 0, 1] (counter-clockwise positive) or [0, 0, -1]
(clockwise positive)::

    angle(child) = angle(parent) + joint.angle + sign(axis) * phi

The plane is x forward, y up (SPEC section 1). RABBIT's femur hangs from the
hip (``angle = pi``), its knee and hip axes are [0, 0, -1] so that phi is
SPEC's q2..q5 exactly (``robots/rabbit.toml``).

Model coordinates (stance-leg labels)
-------------------------------------
q[0] is the absolute angle (rad, from +x) of the direction from the stance
foot to the joint of the stance foot's link (RABBIT: the stance tibia,
foot -> knee); then the angles phi of the stance leg's joints from the foot
up, the swing leg's joints from the hip down, and the joints of any other
link in description order. The left leg is the stance leg of the labels
(the legs are identical, so the model is the same for either).

Errors
------
A bad description raises :class:`DescriptionError` (a ``ValueError``) whose
message names the field by its path in the file, e.g. ``links[2].mass``, and
the allowed range.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = [
    "RobotDescription",
    "LinkSpec",
    "JointSpec",
    "PointSpec",
    "LegsSpec",
    "PhaseSpec",
    "ContactSpec",
    "ActuatorSpec",
    "DescriptionError",
    "load_description",
    "register_file_format",
    "list_robots",
    "robot_path",
    "description_from_parameters",
]

_NAME = r"^[A-Za-z_][A-Za-z0-9_]*$"
# Bounds that no walking robot reaches: past them a number is a typo (1e300 kg passed every check and gave
# a model of overflowing floats). A link of 10 t, 100 m, 1e6 kg m^2 is already far beyond any biped.
MAX_MASS = 1e4  # kg
MAX_LENGTH = 100.0  # m
MAX_INERTIA = 1e6  # kg m^2
_SNAP = 1e-12  # angles within this of a multiple of pi/2 are taken as exact


class DescriptionError(ValueError):
    """A robot description is invalid; the message names the field (``links[2].mass``) and the allowed range."""


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def _finite(values, what: str):
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{what} must be finite; got {list(values)}")
    return values


class JointSpec(_Strict):
    """The joint between a link and its parent.

    Attributes
    ----------
    name : str
        Joint name (unique), e.g. ``"left_knee"``.
    type : {"revolute", "continuous"}
        Only revolute joints about the plane's normal are supported.
    origin : (float, float) or None
        Joint position (m) in the parent's frame; default the parent's far end.
    angle : float
        Angle (rad) of the child's axis relative to the parent's at zero joint angle.
    axis : (0, 0, 1) or (0, 0, -1)
        Rotation axis: counter-clockwise (+1) or clockwise (-1) positive.
    actuated : bool
        Whether a motor drives the joint.
    rotor_inertia : float
        Motor rotor inertia (kg m^2, >= 0); ``rotor_inertia * gear_ratio**2`` is
        added to the joint's diagonal entry of D (if the description's
        ``rotor_inertia`` switch is on and the joint is actuated).
    gear_ratio : float
        Motor to joint reduction (> 0).
    """

    name: str = Field(pattern=_NAME)
    type: str = "revolute"
    origin: tuple[float, float] | None = None
    angle: float = 0.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    actuated: bool = True
    rotor_inertia: float = Field(0.0, ge=0.0, le=10.0)
    gear_ratio: float = Field(1.0, gt=0.0, le=1e4)

    @field_validator("type")
    @classmethod
    def _planar_type(cls, v: str) -> str:
        if v not in ("revolute", "continuous"):
            raise ValueError(
                f"unsupported joint type {v!r}: only 'revolute' (or 'continuous') "
                "joints about the plane's normal [0, 0, +-1] are supported"
            )
        return v

    @field_validator("axis")
    @classmethod
    def _planar_axis(cls, v):
        x, y, z = v
        if not (x == 0.0 and y == 0.0 and abs(z) == 1.0):
            raise ValueError(
                "non-planar joint: the axis must be [0, 0, 1] or [0, 0, -1] "
                f"(the normal of the x-y plane of the walk); got {list(v)}"
            )
        return v

    @field_validator("origin")
    @classmethod
    def _finite_origin(cls, v):
        return v if v is None else _finite(v, "origin")

    @field_validator("angle")
    @classmethod
    def _finite_angle(cls, v):
        if not math.isfinite(v):
            raise ValueError(f"must be finite; got {v}")
        return v

    @property
    def sign(self) -> int:
        """+1 (counter-clockwise positive) or -1."""
        return 1 if self.axis[2] > 0 else -1


class LinkSpec(_Strict):
    """A rigid link.

    Attributes
    ----------
    name : str
        Link name (unique).
    parent : str or None
        Parent link; None for the root (the torso).
    length : float
        m (> 0): the far end is at (length, 0) in the link's frame.
    mass : float
        kg (> 0: a massless link is an error; a point mass is a link with zero inertia).
    com : (float, float)
        Centre of mass (m) in the link's frame.
    inertia : float
        Moment of inertia about the centre of mass (kg m^2, >= 0).
    joint : JointSpec or None
        The joint to the parent (required for every link but the root).
    """

    name: str = Field(pattern=_NAME)
    parent: str | None = None
    length: float = Field(gt=0.0, le=MAX_LENGTH)
    mass: float = Field(gt=0.0, le=MAX_MASS)
    com: tuple[float, float]
    inertia: float = Field(ge=0.0, le=MAX_INERTIA)
    joint: JointSpec | None = None

    @field_validator("com")
    @classmethod
    def _finite_com(cls, v):
        _finite(v, "com")
        if any(abs(x) > MAX_LENGTH for x in v):
            raise ValueError(f"com must be within {MAX_LENGTH:g} m of the joint; got {list(v)}")
        return v

    @field_validator("length", "mass", "inertia")
    @classmethod
    def _finite_number(cls, v):
        if not math.isfinite(v):
            raise ValueError(f"must be finite; got {v}")
        return v


class PointSpec(_Strict):
    """A named point: ``position`` (m) in the frame of ``link``.

    A point on a leg link (of either leg) names two model points,
    ``stance_<name>`` and ``swing_<name>``; a point on another link keeps its name.

    Attributes
    ----------
    name : str
        The point's name.
    link : str
        The link it is fixed to.
    position : (float, float)
        Its position in the link's frame (m).
    """

    name: str = Field(pattern=_NAME)
    link: str
    position: tuple[float, float]

    @field_validator("position")
    @classmethod
    def _finite_position(cls, v):
        return _finite(v, "position")


class LegsSpec(_Strict):
    """The two identical legs: link names from the hip to the foot, and the point foot.

    Attributes
    ----------
    left, right : list of str
        The legs' links, hip to foot; each link the child of the previous one,
        the first a child of the torso. ``left`` is the stance leg of the labels.
    foot : (float, float)
        The point foot (m) in the frame of each leg's last link.
    """

    left: list[str] = Field(min_length=1)
    right: list[str] = Field(min_length=1)
    foot: tuple[float, float]

    @field_validator("foot")
    @classmethod
    def _finite_foot(cls, v):
        return _finite(v, "foot")


class PhaseSpec(_Strict):
    """The phase variable theta = row @ q (linear in q).

    ``kind = "foot_hip"`` (default): the angle of the stance foot -> hip line,
    which must be linear in q for this leg (legs with equal link lengths, or
    straight legs); ``kind = "row"``: the given ``row`` (n entries).
    In both cases theta must decrease as the stance leg pivots forward over its
    foot (the motion of every step), else it is not monotone along a gait.

    Attributes
    ----------
    kind : {"foot_hip", "row"}
        How theta is defined.
    row : list of float or None
        The n coefficients, for ``kind = "row"``.
    """

    kind: Literal["foot_hip", "row"] = "foot_hip"
    row: list[float] | None = None

    @model_validator(mode="after")
    def _row_given(self) -> "PhaseSpec":
        if self.kind == "row" and self.row is None:
            raise ValueError("phase.row: required when phase.kind = 'row'")
        if self.kind == "foot_hip" and self.row is not None:
            raise ValueError(
                "phase.row: give it with phase.kind = 'row' (the default kind 'foot_hip' computes the row)"
            )
        if self.row is not None:
            _finite(self.row, "phase.row")
        return self


class ContactSpec(_Strict):
    """Ground contact and falls.

    Attributes
    ----------
    friction_coefficient : float
        Ground Coulomb coefficient mu (> 0) for the friction-cone checks.
    fall_points : list of str or None
        Model points that must stay above the ground (default: every named
        point but the feet and the hip, the legs' first).
    scuffing : {"fall", "ignored"}
        "fall": a swing-foot strike behind ``strike_min_x`` is a fall (RABBIT);
        "ignored": the swing foot may pass through the ground there (the
        three-link literature's straight legs).
    strike_min_x : float
        m (>= 0): a strike counts as the impact only ahead of this distance
        from the stance foot.
    """

    friction_coefficient: float = Field(0.6, gt=0.0, le=10.0)
    fall_points: list[str] | None = None
    scuffing: Literal["fall", "ignored"] = "fall"
    strike_min_x: float = Field(0.0, ge=0.0)


class ActuatorSpec(_Strict):
    """Actuators: ``torque_limit`` (N m, > 0) of every motor, or None if the source gives none.

    Attributes
    ----------
    torque_limit : float or None
        In (0, 1e5] N m.
    """

    torque_limit: float | None = Field(None, gt=0.0, le=1e5)


class GaitTargets(_Strict):
    """What the gait optimizer aims at for this robot, where it differs from its defaults.

    Read by ``hinfwalk gait optimize --robot NAME`` (command-line options
    override them); None keeps the optimizer's default
    (:class:`hinfwalk.gait.optimize.GaitSettings`). Not part of the dynamics,
    nor of the digest.
    """

    step_length: float | None = Field(None, gt=0.0, le=5.0)
    speed: float | None = Field(None, gt=0.0, le=10.0)
    mu: float | None = Field(None, gt=0.0, le=2.0)
    max_torque: float | None = Field(None, gt=0.0, le=1e4)
    degree: int | None = Field(None, ge=3, le=12)
    clearance: float | None = Field(None, ge=0.0, le=1.0)
    min_normal_force: float | None = Field(None, ge=0.0, le=1e5)
    torso_lean_max: float | None = Field(None, gt=0.0, le=1.5707963267948966, description="rad from the vertical")


class DisturbanceDefaults(_Strict):
    """Values the disturbance experiments use for this robot (not part of the nominal model nor of the digest).

    ``joint_friction``: Coulomb coefficients (N m) of the friction
    disturbance (88), one per generalized coordinate in the stance labels
    (q1 first, 0 for the unactuated one); None if the robot has none published
    (a scenario with ``friction = true`` must then give its coefficients).
    """

    joint_friction: list[float] | None = None

    @field_validator("joint_friction")
    @classmethod
    def _friction(cls, v):
        if v is not None and any(not math.isfinite(x) or x < 0 for x in v):
            raise ValueError(f"joint_friction entries must be finite and >= 0 N m; got {v}")
        return v


class RobotDescription(_Strict):
    """A planar biped: torso, two identical legs, point feet (see the module docstring).

    Attributes
    ----------
    name : str
        Robot name (``"rabbit"``).
    title, source : str
        What the robot is and where every number comes from (not part of the digest).
    gravity : float
        m/s^2 (> 0).
    rotor_inertia : bool
        Add the reflected rotor inertia of the actuated joints to D.
    links, legs, points, phase, contact, actuators, gait
        See :class:`LinkSpec`, :class:`LegsSpec`, :class:`PointSpec`,
        :class:`PhaseSpec`, :class:`ContactSpec`, :class:`ActuatorSpec`, :class:`GaitTargets`.
    disturbances : DisturbanceDefaults
        Values the disturbance experiments use for this robot (not part of the digest).
    """

    name: str = Field(pattern=_NAME)
    title: str = ""
    source: str = ""
    gravity: float = Field(9.81, gt=0.0, le=1000.0)
    rotor_inertia: bool = True
    links: list[LinkSpec] = Field(min_length=2)
    legs: LegsSpec
    points: list[PointSpec] = Field(default_factory=list)
    phase: PhaseSpec = Field(default_factory=PhaseSpec)
    contact: ContactSpec = Field(default_factory=ContactSpec)
    actuators: ActuatorSpec = Field(default_factory=ActuatorSpec)
    gait: GaitTargets = Field(default_factory=GaitTargets)
    disturbances: DisturbanceDefaults = Field(default_factory=DisturbanceDefaults)

    @model_validator(mode="after")
    def _check(self) -> "RobotDescription":
        _check_tree(self)
        jf = self.disturbances.joint_friction
        if jf is not None and len(jf) != len(self.links):
            raise ValueError(
                "disturbances.joint_friction must have one entry per "
                f"generalized coordinate ({len(self.links)}); got {len(jf)}"
            )
        from .topology import compile_topology

        compile_topology(self)  # legs, points, phase: raises with field paths
        return self

    # -- conveniences ----------------------------------------------------------------
    def link(self, name: str) -> LinkSpec:
        """The link called ``name``.

        Parameters
        ----------
        name : str
            A link's name.

        Returns
        -------
        LinkSpec

        Raises
        ------
        KeyError
            If there is no such link.
        """
        for lk in self.links:
            if lk.name == name:
                return lk
        raise KeyError(name)

    @property
    def n(self) -> int:
        """Number of generalized coordinates (one per link: the root's absolute angle and a joint per other link)."""
        return len(self.links)

    @property
    def total_mass(self) -> float:
        """Sum of the link masses (kg)."""
        return float(sum(lk.mass for lk in self.links))

    def to_dict(self) -> dict:
        """Plain (JSON-compatible) dictionary; ``from_dict(to_dict())`` gives an equal description."""
        return self.model_dump(mode="json")

    @classmethod
    def from_dict(cls, data: dict) -> "RobotDescription":
        """Validate a dictionary (as :meth:`to_dict` writes it); errors name the field.

        Parameters
        ----------
        data : dict
            The description.

        Returns
        -------
        RobotDescription

        Raises
        ------
        DescriptionError
            Naming the field.
        """
        return validate_description_data(data, "description")

    def digest(self) -> str:
        """SHA-256 (hex) of the description's content (``title``, ``source``,
        the gait targets and the disturbance defaults excluded).
        """
        d = self.to_dict()
        d.pop("title", None)
        d.pop("source", None)
        d.pop("gait", None)
        d.pop("disturbances", None)
        blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def perturbed(
        self, *, torso_mass_factor: float = 1.0, leg_length_factor: float = 1.0, torso_inertia_factor: float = 1.0
    ) -> "RobotDescription":
        """A plant-mismatch copy: the torso's mass and inertia and the legs' geometry scaled.

        Parameters
        ----------
        torso_mass_factor : float
            The root link's mass is multiplied by it (> 0; its CoM and inertia kept).
        torso_inertia_factor : float
            The root link's inertia about its CoM is multiplied by it (> 0;
            mass and CoM kept): a torso whose mass is distributed differently
            from the controller's model (batteries, a payload).
        leg_length_factor : float
            Every leg link's length and CoM, the joint origins inside the legs,
            the foot and the points on leg links are multiplied by it (> 0;
            masses and inertias kept). For RABBIT this is the scenario runner's
            ``[plant]`` mismatch (torso mass; femur and tibia lengths and CoMs).

        Returns
        -------
        RobotDescription
            Validated (errors name the field).
        """
        for name, v in (
            ("torso_mass_factor", torso_mass_factor),
            ("leg_length_factor", leg_length_factor),
            ("torso_inertia_factor", torso_inertia_factor),
        ):
            if not (math.isfinite(v) and v > 0):
                raise DescriptionError(f"{name} must be finite and > 0; got {v!r}")
        data = self.to_dict()
        k = float(leg_length_factor)
        legs = set(self.legs.left) | set(self.legs.right)
        first = {self.legs.left[0], self.legs.right[0]}
        for lk in data["links"]:
            if lk["parent"] is None:
                lk["mass"] = lk["mass"] * float(torso_mass_factor)
                lk["inertia"] = lk["inertia"] * float(torso_inertia_factor)
            if lk["name"] in legs:
                lk["length"] = lk["length"] * k
                lk["com"] = [c * k for c in lk["com"]]
                if lk["name"] not in first and lk["joint"]["origin"] is not None:
                    lk["joint"]["origin"] = [c * k for c in lk["joint"]["origin"]]
        data["legs"]["foot"] = [c * k for c in data["legs"]["foot"]]
        for pt in data["points"]:
            if pt["link"] in legs:
                pt["position"] = [c * k for c in pt["position"]]
        return validate_description_data(data, "perturbed description")

    def with_rotor_inertia(self, on: bool) -> "RobotDescription":
        """The same description with the reflected rotor inertia switched on or off.

        Parameters
        ----------
        on : bool
            The switch.

        Returns
        -------
        RobotDescription
        """
        return self if self.rotor_inertia == bool(on) else self.model_copy(update={"rotor_inertia": bool(on)})


# ----------------------------------------------------------------------------------------
# Tree checks (names, parents, loops); the legs, points and phase are checked by topology
# ----------------------------------------------------------------------------------------
def _check_tree(d: RobotDescription) -> None:
    index: dict[str, int] = {}
    for i, lk in enumerate(d.links):
        if lk.name in index:
            raise ValueError(f"links[{i}].name: duplicate link name {lk.name!r} (also links[{index[lk.name]}])")
        index[lk.name] = i
    roots = [i for i, lk in enumerate(d.links) if lk.parent is None]
    if len(roots) != 1:
        names = [d.links[i].name for i in roots]
        raise ValueError(f"links: exactly one link (the torso) must have no parent; found {len(roots)}: {names}")
    joints: dict[str, int] = {}
    for i, lk in enumerate(d.links):
        if lk.parent is None:
            if lk.joint is not None:
                raise ValueError(f"links[{i}].joint: the root link {lk.name!r} has no parent, hence no joint")
            continue
        if lk.parent not in index:
            raise ValueError(f"links[{i}].parent: unknown parent {lk.parent!r} (links: {sorted(index)})")
        if lk.joint is None:
            raise ValueError(f"links[{i}].joint: required (the joint between {lk.name!r} and its parent {lk.parent!r})")
        if lk.joint.name in joints:
            raise ValueError(
                f"links[{i}].joint.name: duplicate joint name "
                f"{lk.joint.name!r} (also links[{joints[lk.joint.name]}].joint)"
            )
        joints[lk.joint.name] = i
    # loops: follow parents from every link; a tree reaches the root within len(links) steps
    for i, lk in enumerate(d.links):
        seen = [lk.name]
        cur = lk
        while cur.parent is not None:
            if cur.parent in seen:
                cycle = " -> ".join(seen[seen.index(cur.parent) :] + [cur.parent])
                raise ValueError(f"links[{i}].parent: kinematic loop {cycle}")
            seen.append(cur.parent)
            cur = d.links[index[cur.parent]]


# ----------------------------------------------------------------------------------------
# Loading, errors with field paths
# ----------------------------------------------------------------------------------------
def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _format(exc: ValidationError, where: str) -> str:
    lines = []
    for err in exc.errors():
        msg = str(err.get("msg", ""))
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        loc = _loc(tuple(err.get("loc", ())))
        if err.get("type") == "missing":
            msg = "required field is missing"
        elif "input" in err and err.get("type") not in ("value_error",) and not isinstance(err["input"], (dict, list)):
            msg = f"{msg} (got {err['input']!r})"
        lines.append(f"{loc}: {msg}" if loc and not msg.startswith(loc) else msg)
    return f"{where}: " + "; ".join(lines)


def validate_description_data(data: dict, where: str) -> RobotDescription:
    """A :class:`RobotDescription` from plain data; :class:`DescriptionError` naming ``where`` and each field
    otherwise.
    """
    try:
        return RobotDescription.model_validate(data)
    except ValidationError as exc:
        raise DescriptionError(_format(exc, where)) from None


def _robots_dir():
    return resources.files("hinfwalk.model") / "robots"


def list_robots() -> list[str]:
    """Names of the shipped robots (``robots/*.toml``), sorted."""
    return sorted(p.name[: -len(".toml")] for p in _robots_dir().iterdir() if p.name.endswith(".toml"))


def robot_path(name: str) -> Path:
    """Path of a shipped robot's description file (``.toml``) or of a project-written file (``rabbit.urdf``).

    Parameters
    ----------
    name : str
        The file's name, with or without ``.toml``.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If there is no such file.
    """
    p = _robots_dir() / name
    if not p.is_file():
        p = _robots_dir() / f"{name}.toml"
    if not p.is_file():
        raise ValueError(
            f"unknown robot {name!r}; shipped robots: {list_robots()} (or give the path of a .toml or .urdf file)"
        )
    return Path(str(p))


#: Readers of description files other than TOML, by suffix (``.urdf``: :func:`hinfwalk.model.urdf.from_urdf`,
#: registered when :mod:`hinfwalk.model` is imported): the formats depend on this module, not the reverse.
_FILE_FORMATS: dict = {}


def register_file_format(suffix: str, reader) -> None:
    """Read description files ending in ``suffix`` with ``reader(path) -> RobotDescription``.

    Parameters
    ----------
    suffix : str
        The file suffix, with its dot (``".urdf"``); case-insensitive.
    reader : callable
        ``reader(path)`` returns a validated :class:`RobotDescription` or raises
        :class:`DescriptionError`.
    """
    if not (isinstance(suffix, str) and suffix.startswith(".")) or not callable(reader):
        raise ValueError(
            f"register_file_format needs a suffix such as '.urdf' and a callable; got {suffix!r}, {reader!r}"
        )
    _FILE_FORMATS[suffix.lower()] = reader


def load_description(source: str | Path | dict | RobotDescription) -> RobotDescription:
    """A validated description from a shipped name, a ``.toml``/``.urdf`` path, a dict or a description.

    Parameters
    ----------
    source : str, Path, dict or RobotDescription
        The robot (a description is returned as it is).

    Returns
    -------
    RobotDescription

    Raises
    ------
    DescriptionError
        Naming the file and the field path (``links[2].mass``) with the allowed range.
    ValueError
        If ``source`` is neither a file nor a shipped robot's name.
    """
    if isinstance(source, RobotDescription):
        return source
    if isinstance(source, dict):
        return validate_description_data(source, "description")
    path = Path(source)
    if not path.is_file():
        if isinstance(source, str) and re.match(_NAME, source):
            path = robot_path(source)
        else:
            raise ValueError(f"no robot description at {str(source)!r}; shipped robots: {list_robots()}")
    reader = _FILE_FORMATS.get(path.suffix.lower())
    if reader is not None:
        return reader(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark (some editors write one) is not TOML
    except UnicodeDecodeError:
        raise DescriptionError(f"{path.name}: not a text (UTF-8) TOML file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DescriptionError(f"{path.name}: not valid TOML: {exc}") from None
    return validate_description_data(data, path.name)


# ----------------------------------------------------------------------------------------
# RABBIT's topology from BipedParameters (backward compatibility)
# ----------------------------------------------------------------------------------------
def description_from_parameters(p, *, name: str = "rabbit", torque_limit: float | None = 150.0) -> RobotDescription:
    """The description of a five-link biped with RABBIT's topology and the numbers of ``p``.

    Parameters
    ----------
    p : BipedParameters
        Masses, lengths, inertias, CoMs, rotor inertia and gear ratio, gravity, friction.
    name : str
        Robot name.
    torque_limit : float or None
        N m; RABBIT's motors by default.

    Returns
    -------
    RobotDescription
        Links torso, left/right femur and tibia; SPEC section 1's coordinates.
    """
    rotor = {"rotor_inertia": p.rotor_inertia, "gear_ratio": p.gear_ratio}
    down = (0.0, 0.0, -1.0)
    links = [
        {
            "name": "torso",
            "length": p.torso_length,
            "mass": p.torso_mass,
            "com": (p.torso_com, 0.0),
            "inertia": p.torso_inertia,
        }
    ]
    for side in ("left", "right"):
        links.append(
            {
                "name": f"{side}_femur",
                "parent": "torso",
                "length": p.femur_length,
                "mass": p.femur_mass,
                "com": (p.femur_com, 0.0),
                "inertia": p.femur_inertia,
                "joint": {"name": f"{side}_hip", "origin": (0.0, 0.0), "angle": math.pi, "axis": down, **rotor},
            }
        )
        links.append(
            {
                "name": f"{side}_tibia",
                "parent": f"{side}_femur",
                "length": p.tibia_length,
                "mass": p.tibia_mass,
                "com": (p.tibia_com, 0.0),
                "inertia": p.tibia_inertia,
                "joint": {"name": f"{side}_knee", "origin": (p.femur_length, 0.0), "angle": 0.0, "axis": down, **rotor},
            }
        )
    data = {
        "name": name,
        "title": "Five-link planar biped with RABBIT's topology",
        "source": "BipedParameters",
        "gravity": p.gravity,
        "rotor_inertia": p.use_rotor_inertia,
        "links": links,
        "legs": {
            "left": ["left_femur", "left_tibia"],
            "right": ["right_femur", "right_tibia"],
            "foot": (p.tibia_length, 0.0),
        },
        "points": [
            {"name": "knee", "link": "left_tibia", "position": (0.0, 0.0)},
            {"name": "hip", "link": "torso", "position": (0.0, 0.0)},
            {"name": "torso_top", "link": "torso", "position": (p.torso_length, 0.0)},
        ],
        "contact": {
            "friction_coefficient": p.friction_coefficient,
            "fall_points": ["stance_knee", "swing_knee", "torso_top"],
            "scuffing": "fall",
            "strike_min_x": 0.0,
        },
        "actuators": {"torque_limit": torque_limit},
    }
    if p.femur_length != p.tibia_length:  # today's phase row (the foot-hip angle only for equal lengths)
        data["phase"] = {"kind": "row", "row": [1.0, 0.5, 0.0, 0.0, 0.0]}
    return validate_description_data(data, "BipedParameters")


def _snap_angle(a: float) -> float:
    """``a`` replaced by the exact float multiple of pi/2 nearest to it if within 1e-12."""
    k = round(a / (math.pi / 2))
    return k * (math.pi / 2) if abs(a - k * (math.pi / 2)) < _SNAP else a


def parameters_from_description(d: RobotDescription):
    """The :class:`~hinfwalk.model.BipedParameters` of a description with RABBIT's topology, or None.

    RABBIT's topology: a torso and two legs of a femur (hanging from the hip)
    and a tibia, CoMs on the links' axes, the foot at the tibia's far end, hip
    and knee axes clockwise-positive, all joints actuated with the same motor.
    """
    from .parameters import BipedParameters

    try:
        if len(d.links) != 5 or len(d.legs.left) != 2:
            return None
        torso = next(lk for lk in d.links if lk.parent is None)
        fem, tib = d.link(d.legs.left[0]), d.link(d.legs.left[1])
        hip, knee = fem.joint, tib.joint
        ok = hip.origin is not None and tuple(hip.origin) == (0.0, 0.0)
        ok = ok and _snap_angle(hip.angle) == math.pi and knee.angle == 0.0 and hip.sign == -1 and knee.sign == -1
        ok = ok and tuple(knee.origin if knee.origin is not None else (fem.length, 0.0)) == (fem.length, 0.0)
        ok = (
            ok
            and torso.com[1] == 0.0
            and fem.com[1] == 0.0
            and tib.com[1] == 0.0
            and tuple(d.legs.foot) == (tib.length, 0.0)
        )
        ok = (
            ok
            and hip.actuated
            and knee.actuated
            and hip.rotor_inertia == knee.rotor_inertia
            and hip.gear_ratio == knee.gear_ratio
        )
        ok = ok and (d.phase.kind == "foot_hip" or list(d.phase.row) == [1.0, 0.5, 0.0, 0.0, 0.0])
        if not ok:
            return None
        return BipedParameters(
            torso_mass=torso.mass,
            torso_length=torso.length,
            torso_inertia=torso.inertia,
            torso_com=torso.com[0],
            femur_mass=fem.mass,
            femur_length=fem.length,
            femur_inertia=fem.inertia,
            femur_com=fem.com[0],
            tibia_mass=tib.mass,
            tibia_length=tib.length,
            tibia_inertia=tib.inertia,
            tibia_com=tib.com[0],
            rotor_inertia=hip.rotor_inertia,
            gear_ratio=hip.gear_ratio,
            use_rotor_inertia=d.rotor_inertia,
            gravity=d.gravity,
            friction_coefficient=d.contact.friction_coefficient,
        )
    except (ValueError, StopIteration, KeyError):
        return None
