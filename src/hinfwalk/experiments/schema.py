"""Scenario files: one TOML file per numerical test of section 5.4, validated on load.

An unknown key, a wrong type or an out-of-range value is an error that names
the field (pydantic). Example::

    name = "undisturbed"
    title = "5.4.1 undisturbed, 5 % off the orbit"
    steps = 18
    seed = 0
    sample_time = 0.001

    [controller]
    type = "hinf_output_feedback"

    [initial]
    deviation = 0.05

    [sensor]
    type = "joints"

    [disturbances]
    hip_force = [5.0, 0.0]

    [terrain]
    slopes_deg = [5.0]
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_serializer, field_validator, model_validator

from ..control.config import RHO_MAX, ControllerConfig, resolve_table

__all__ = [
    "Scenario",
    "load_scenario",
    "list_scenarios",
    "ScenarioError",
    "scenario_from_dict",
    "robot_description",
    "RHO_MAX",
    "MAX_SLOPES",
]


@functools.lru_cache(maxsize=64)
def _description_cached(robot: str, stamp: float):
    from ..model.description import load_description

    return load_description(robot)


def robot_description(robot: str = "rabbit"):
    """The validated description of a shipped robot name or a ``.toml``/``.urdf`` file (cached per file version).

    Parameters
    ----------
    robot : str
        A shipped robot's name or a description file.

    Returns
    -------
    RobotDescription
    """
    p = Path(robot)
    stamp = p.stat().st_mtime if p.is_file() else 0.0
    return _description_cached(str(robot), stamp)


#: Longest slope list: one entry per step, at most the largest ``steps`` (500), and a margin.
MAX_SLOPES = 1000


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class InitialSpec(_Strict):
    """Initial condition: plant and observer."""

    deviation: float = Field(0.0, ge=0.0, le=0.3, description="relative deviation of the plant's start-of-step state")
    velocity_estimate_error: float = Field(
        0.0, ge=-0.5, le=0.5, description="relative error of the observer's initial velocities"
    )


class SensorSpec(_Strict):
    """Joint encoders, or an IMU at the hip for q1 (section 5.4.2)."""

    type: Literal["joints", "imu"] = "joints"
    precision: float = Field(0.01, ge=0.0, le=0.5, description="IMU accelerometer precision (fraction of the range)")
    range_g: float = Field(2.0, gt=0.0, le=50.0, description="IMU range (g)")
    q1_noise: float = Field(0.0, ge=0.0, le=1.0, description="white noise on the reconstructed q1")
    noise_mode: Literal["relative", "absolute"] = "relative"
    position_noise: float = Field(0.0, ge=0.0, le=1.0, description="joints: white noise on every position (rad)")


class DisturbanceSpec(_Strict):
    """Persistent disturbances (sections 5.4.4, 5.4.6) and a push."""

    hip_force: tuple[float, float] = Field(
        (0.0, 0.0), description="constant force at the hip (N) during single support"
    )
    push: tuple[float, float] = Field((0.0, 0.0), description="impulse (N s) of a short push at the hip")
    push_time: float = Field(0.84375, ge=0.0, le=1000.0, description="s; default: the middle of the second step")
    push_duration: float = Field(0.01, gt=0.0, le=1.0, description="s")
    friction_scale: float = Field(
        1.0, ge=0.0, le=100.0, description="factor on the Coulomb coefficients (with friction = true)"
    )
    friction: bool = Field(False, description="Coulomb friction (88) on the actuated joints")
    friction_coefficients: tuple[float, ...] | None = Field(
        None,
        description="Coulomb coefficients (N m) of (88), one per coordinate (q1 first); "
        "default: the robot's disturbances.joint_friction",
    )
    impact_perturbation: float = Field(
        0.0, ge=-0.5, le=0.5, description="relative change of the post-impact velocities"
    )
    measurement_amplitude: float = Field(
        0.0, ge=0.0, le=1.0, description="w_y = A sin(omega t) on every measured position (rad)"
    )
    measurement_omega: float = Field(2.0, gt=0.0, le=1000.0, description="rad/s")
    measurement_joints: tuple[int, ...] | None = Field(
        None, description="which measured positions (0 = q1) get the sine and the bias; default: all"
    )
    measurement_bias: float = Field(
        0.0, ge=-0.5, le=0.5, description="constant offset on the measured positions (rad): a sensor bias"
    )

    @field_validator("hip_force", "push", "friction_coefficients")
    @classmethod
    def _finite_tuple(cls, v, info):
        if v is not None and any(not math.isfinite(x) or abs(x) > 1e5 for x in v):
            raise ValueError(f"{info.field_name} entries must be finite numbers of magnitude <= 1e5; got {v}")
        if info.field_name == "friction_coefficients" and v is not None and any(x < 0 for x in v):
            raise ValueError(
                "friction_coefficients entries are Coulomb magnitudes (N m), "
                f">= 0 (the sign follows the motion); got {v}"
            )
        return v

    @field_validator("measurement_joints")
    @classmethod
    def _joints(cls, v):
        if v is not None and (not v or any(j < 0 for j in v) or len(set(v)) != len(v)):
            raise ValueError(f"measurement_joints must be distinct indices >= 0 (0 = q1); got {v}")
        return v


class TerrainSpec(_Strict):
    """Virtual slope per step (section 5.4.3), degrees; flat after the list unless ``repeat``; the ground's friction."""

    slopes_deg: tuple[float, ...] = ()
    repeat: bool = False
    friction_coefficient: float | None = Field(
        None,
        gt=0.0,
        le=10.0,
        description="ground Coulomb coefficient mu; default the robot's contact.friction_coefficient",
    )

    @field_validator("slopes_deg")
    @classmethod
    def _range(cls, v):
        if len(v) > MAX_SLOPES:
            raise ValueError(f"slopes_deg has {len(v)} entries; at most {MAX_SLOPES} (one per step, and steps <= 500)")
        for i, a in enumerate(v):
            if not -30.0 <= a <= 30.0:
                raise ValueError(f"slopes_deg[{i}] must be in [-30, 30] degrees; got {a}")
        return v


class PlantSpec(_Strict):
    """The simulated robot, when it differs from the controller's model (model mismatch)."""

    torso_mass_error: float = Field(0.0, gt=-0.9, le=5.0, description="relative change of the torso mass (0.1 = +10 %)")
    torso_inertia_error: float = Field(
        0.0, gt=-0.9, le=10.0, description="relative change of the torso's inertia about its CoM (mass and CoM kept)"
    )
    leg_length_error: float = Field(
        0.0, ge=-0.5, le=0.5, description="relative change of the femur and tibia lengths (and their CoM distances)"
    )


class Scenario(_Strict):
    """One numerical test (see the module docstring).

    Attributes
    ----------
    name : str
        Identifier (letters, digits, ``_``, ``-``; at most 64 characters): the file stem of its results.
    title, description : str
        Descriptive text.
    paper : str
        Where in the paper (section, figures).
    claim : str
        What the paper reports for it.
    robot : str
        A shipped robot or a robot description file (.toml, .urdf).
    gait : str or None
        A shipped gait name or a gait JSON file; None: the robot's shipped gait.
    steps : int
        Steps to walk, in [1, 500].
    seed : int
        Seed of the random disturbances and noise, >= 0.
    sample_time : float
        Controller sample time (s), in [1e-4, 0.1].
    mode : {"sampled", "continuous"}
        Sampled-data loop, or the idealized continuous one.
    contact : {"unilateral", "pinned"}
        Stance contact: unilateral with friction (falls), or pinned (violations counted).
    engine : {"rigid", "mujoco"}
        The simulator.
    controller : ControllerConfig
        The controller's configuration (unset fields by the precedence rule for the robot and sample time).
    initial, sensor, disturbances, terrain, plant : InitialSpec, SensorSpec, DisturbanceSpec, TerrainSpec, PlantSpec
        The start, the sensors, the disturbances, the ground and the plant's model errors (their own tables).
    """

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", min_length=1, max_length=64)
    title: str = ""
    description: str = ""
    paper: str = Field("", description="where in the paper (section, figures)")
    claim: str = Field("", description="what the paper reports for it")
    robot: str = Field(
        "rabbit",
        min_length=1,
        description="a shipped robot (hinfwalk robots list) or a robot description file (.toml, .urdf)",
    )
    gait: str | None = Field(
        None,
        min_length=1,
        description="a shipped gait name or a path to a gait JSON file; default: the robot's shipped gait",
    )
    steps: int = Field(10, ge=1, le=500, strict=True, description="steps to walk (an integer: true is not 1)")
    seed: int = Field(0, ge=0, strict=True)
    sample_time: float = Field(1e-3, description="controller sample time (s), in [1e-4, 0.1]")
    mode: Literal["sampled", "continuous"] = "sampled"
    contact: Literal["unilateral", "pinned"] = Field(
        "unilateral", description="stance contact: unilateral with friction (falls), or pinned (violations counted)"
    )
    engine: Literal["rigid", "mujoco"] = Field(
        "rigid", description="the simulator: hinfwalk's rigid-impact one, or MuJoCo's soft contact"
    )
    controller: ControllerConfig = Field(
        default_factory=lambda: ControllerConfig.from_table({}, robot_description("rabbit")),
        description="the controller's configuration: its type, variant and fields "
        "(hinfwalk.control.config; unset fields by the precedence rule)",
    )
    initial: InitialSpec = InitialSpec()
    sensor: SensorSpec = SensorSpec()
    disturbances: DisturbanceSpec = DisturbanceSpec()
    terrain: TerrainSpec = TerrainSpec()
    plant: PlantSpec = PlantSpec()

    @field_validator("sample_time")
    @classmethod
    def _sample_time(cls, v):
        # the designs are continuous-time: they walk with 1 ms (the paper) to about 40 ms samples (at 100 ms every
        # controller falls within a step); samples of more than 10 plant substeps run in CasADi's VM (their C
        # code would take minutes to compile); the observer takes one substep per 2 ms (control/config.py)
        if not (math.isfinite(v) and 1e-4 <= v <= 0.1):
            raise ValueError(
                "sample_time must be in [1e-4, 0.1] s: the controllers are continuous-time designs (1 ms in the paper; "
                f"at 0.1 s every controller falls within a step); got {v!r}"
            )
        return v

    @model_validator(mode="before")
    @classmethod
    def _controller_table(cls, data):
        """``[controller]``: filled by the precedence rule for the scenario's robot and sample time
        (hinfwalk.control.config).
        """
        if not isinstance(data, dict):
            return data
        table = data.get("controller", {})
        if isinstance(table, ControllerConfig):
            table = table.to_table(explicit_only=True)  # resolved again for this scenario's robot and sample time
        if not isinstance(table, dict):
            return data  # the field validation reports it
        robot = data.get("robot", "rabbit")
        try:
            desc = robot_description(robot) if isinstance(robot, str) else None
        except (ValueError, OSError):
            desc = None  # the robot's own validation reports it
        try:
            filled = ControllerConfig.from_table(table, desc, data.get("sample_time", 1e-3))
        except ValidationError:
            return {
                **data,
                "controller": resolve_table(table, desc, data.get("sample_time", 1e-3)),
            }  # validated again: the errors name the fields
        except ValueError as exc:
            raise ValueError(str(exc)) from None
        return {**data, "controller": filled}

    @field_serializer("controller")
    def _controller_table_out(self, c: ControllerConfig):
        """The controller as its scenario table: the fields it was given (the others resolve again on load)."""
        return c.model_dump(include=c.model_fields_set | {"type", "variant"})

    @model_validator(mode="before")
    @classmethod
    def _default_gait(cls, data):
        """``gait`` left out: the robot's shipped gait (a gait named as the robot)."""
        if not isinstance(data, dict) or data.get("gait") is not None:
            return data
        robot = data.get("robot", "rabbit")
        if not isinstance(robot, str):
            return data  # the field validation reports it
        try:
            name = robot_description(robot).name
        except (ValueError, OSError) as exc:
            raise ValueError(f"robot: {exc}") from None
        from ..gait.gait import shipped_gaits

        if name not in shipped_gaits():
            raise ValueError(
                f"robot {robot!r} has no shipped gait (shipped: {shipped_gaits()}); optimize one with "
                f'`hinfwalk gait optimize --robot {robot} --out gait.json` and set gait = "gait.json"'
            )
        return {**data, "gait": name}

    def robot_description(self):
        """The robot's validated description (:class:`~hinfwalk.model.description.RobotDescription`)."""
        return robot_description(self.robot)

    def joint_friction(self) -> tuple[float, ...]:
        """Coulomb coefficients of (88) (N m per coordinate), scaled by ``friction_scale``."""
        c = self.disturbances.friction_coefficients
        if c is None:
            c = self.robot_description().disturbances.joint_friction
        return tuple(self.disturbances.friction_scale * x for x in c)

    def measurement_joints(self) -> tuple[int, ...]:
        """Which measured positions the measurement disturbances act on (all by default)."""
        j = self.disturbances.measurement_joints
        return tuple(range(self.robot_description().n)) if j is None else j

    @model_validator(mode="after")
    def _consistent(self) -> "Scenario":
        try:
            desc = self.robot_description()
        except (ValueError, OSError) as exc:
            raise ValueError(f"robot: {exc}") from None
        n = desc.n
        r = self.controller
        d = self.disturbances
        if d.friction_coefficients is not None and len(d.friction_coefficients) != n:
            raise ValueError(
                f"disturbances.friction_coefficients must have {n} entries (one per "
                f"coordinate of {desc.name}, q1 first); got {len(d.friction_coefficients)}"
            )
        if d.friction and d.friction_coefficients is None and desc.disturbances.joint_friction is None:
            raise ValueError(
                "disturbances.friction = true needs disturbances.friction_coefficients "
                f"({n} values): robot {desc.name!r} gives no joint_friction"
            )
        if d.measurement_joints is not None and any(j >= n for j in d.measurement_joints):
            raise ValueError(
                f"disturbances.measurement_joints must be indices in 0..{n - 1} (robot "
                f"{desc.name!r} has {n} coordinates); got {d.measurement_joints}"
            )
        from ..gait.gait import gait_robot

        try:
            gait_name, gait_digest = gait_robot(self.gait)
        except ValueError as exc:
            raise ValueError(f"gait: {exc}") from None
        if gait_digest != desc.digest():
            raise ValueError(
                f"gait {self.gait!r} was designed for robot {gait_name!r}, not for robot {self.robot!r} (their "
                f"descriptions differ): optimize a gait for it (`hinfwalk gait optimize --robot {self.robot} --out "
                "gait.json`)"
            )
        mu = (
            self.terrain.friction_coefficient
            if self.terrain.friction_coefficient is not None
            else desc.contact.friction_coefficient
        )
        if r.contact_aware and r.mu_c >= mu:
            raise ValueError(
                f"controller.mu_c = {r.mu_c} must be below the ground's friction coefficient mu = {mu} "
                "(terrain.friction_coefficient)"
            )
        if self.engine == "mujoco" and (self.contact == "pinned" or self.mode == "continuous"):
            raise ValueError(
                "engine = 'mujoco' needs contact = 'unilateral' and mode = 'sampled' (MuJoCo's contacts are "
                "unilateral, its loop is sampled)"
            )
        from ..control.registry import controller_entry

        if self.sensor.type == "imu" and controller_entry(self.controller.type).measures_velocities:
            raise ValueError(
                "sensor.type = 'imu' measures positions only; controller.type = "
                f"{self.controller.type!r} needs velocities (use hinf_output_feedback or pd_luenberger)"
            )
        return self

    def digest(self) -> str:
        """Hash of the settings (not of name/title/description): a saved run is reused only if it matches."""
        d = self.model_dump(exclude={"name", "title", "description", "paper", "claim"})
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names the fields."""


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a scenario given as a dictionary (a parsed TOML table, or a model dump).

    Parameters
    ----------
    data : dict
        The scenario's fields.
    source : str
        What the error message calls it.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        If a field is invalid (one line per error, naming the field and the value).
    """
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            loc = ".".join(str(p) for p in e["loc"])
            got = f" (got {e['input']!r})" if "input" in e and not isinstance(e["input"], dict) else ""
            lines.append(f"  {loc}: {e['msg']}{got}" if loc else f"  {e['msg'].removeprefix('Value error, ')}")
        raise ScenarioError(f"invalid scenario {source}:\n" + "\n".join(lines)) from None


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Read a scenario: a path to a TOML file, or the name of a shipped one.

    Files the scenario names (its robot, its gait) are taken relative to the scenario file.

    Parameters
    ----------
    path_or_name : str or Path
        A ``.toml`` file (or any existing path), or a shipped scenario's name.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        If the file does not exist, is not a text TOML file, no shipped scenario has the name, or a field is invalid.
    """
    p = Path(path_or_name)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise ScenarioError(f"scenario file {p} does not exist")
        if not p.is_file():
            raise ScenarioError(f"{p} is not a file (give a scenario TOML file or the name of a shipped scenario)")
        from .._io import read_toml_text

        try:
            text = read_toml_text(p)
        except UnicodeDecodeError:
            raise ScenarioError(f"{p} is not a text (UTF-8) TOML file") from None
        source = str(p)
    else:
        tables = _shipped_tables()
        for file_name, data in tables:  # validate only the one asked for (each validation costs ~10 ms)
            if data.get("name") == str(path_or_name):
                return scenario_from_dict(data, file_name)
        shipped = sorted(str(data.get("name")) for _, data in tables)
        raise ScenarioError(f"no scenario named {path_or_name!r}; shipped: {shipped}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source} is not valid TOML: {exc}") from None
    from .._io import resolve_beside

    # files the scenario names (its robot, its gait) are relative to the scenario file, not to the working folder
    data = {**data, **{k: resolve_beside(data[k], p.parent) for k in ("robot", "gait") if k in data}}
    return scenario_from_dict(data, source)


def _shipped_tables() -> list[tuple[str, dict]]:
    """(file name, parsed TOML) of each shipped scenario, in file-name order (not validated)."""
    folder = resources.files("hinfwalk.experiments") / "scenarios"
    return [
        (f.name, tomllib.loads(f.read_text()))
        for f in sorted(folder.iterdir(), key=lambda x: x.name)
        if f.name.endswith(".toml")
    ]


def list_scenarios() -> list[Scenario]:
    """The scenarios shipped with hinfwalk, in file-name order."""
    return [scenario_from_dict(data, file_name) for file_name, data in _shipped_tables()]
