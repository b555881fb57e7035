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

import hashlib
import json
import tomllib
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

__all__ = ["Scenario", "ControllerSpec", "load_scenario", "list_scenarios", "ScenarioError", "scenario_from_dict"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ControllerSpec(_Strict):
    """Which controller, with its synthesis parameters (defaults: section 5.4)."""

    type: Literal["hinf_output_feedback", "hinf_state_feedback", "pd_luenberger", "hzd"] = "hinf_output_feedback"
    gamma: float = Field(1e4, gt=0, description="attenuation level")
    eps: float = Field(1e-3, gt=0, le=1.0, description="epsilon of (16), (17)")
    rho: tuple[float, float, float] = Field((1.0, 200.0, 10.0), description="(rho0, rho1, rho2) of (73)")
    rho3: float = Field(100.0, gt=0, description="weight of (77)")
    sigma_y: float | tuple[float, float, float, float, float] = Field(
        1e-3, description="unit of the measurement disturbance w_y (rad), one value or one per joint"
    )
    torque_limit: float | None = Field(None, gt=0, le=1000.0, description="saturation of each joint torque (N m)")
    reference: Literal["phase", "time"] = "phase"
    observer_substeps: int = Field(1, ge=1, le=100)
    kp: float = Field(400.0, gt=0, description="HZD only: PD gain on eta")
    kd: float = Field(40.0, gt=0, description="HZD only: PD gain on eta'")

    @field_validator("sigma_y")
    @classmethod
    def _sigma(cls, v):
        vals = v if isinstance(v, tuple) else (v,)
        if any(not (0 < x <= 10.0) for x in vals):
            raise ValueError(f"sigma_y must be in (0, 10] rad; got {v}")
        return v

    @field_validator("rho")
    @classmethod
    def _positive(cls, v):
        if any(r <= 0 for r in v):
            raise ValueError(f"every rho must be > 0; got {v}")
        return v


class InitialSpec(_Strict):
    """Initial condition: plant and observer."""

    deviation: float = Field(0.0, ge=0.0, le=0.3, description="relative deviation of the plant's start-of-step state")
    velocity_estimate_error: float = Field(0.0, ge=-0.5, le=0.5, description="relative error of the observer's initial velocities")


class SensorSpec(_Strict):
    """Joint encoders, or an IMU at the hip for q1 (section 5.4.2)."""

    type: Literal["joints", "imu"] = "joints"
    precision: float = Field(0.01, ge=0.0, le=0.5, description="IMU accelerometer precision (fraction of the range)")
    range_g: float = Field(2.0, gt=0.0, le=50.0, description="IMU range (g)")
    q1_noise: float = Field(0.0, ge=0.0, le=1.0, description="white noise on the reconstructed q1")
    noise_mode: Literal["relative", "absolute"] = "relative"
    position_noise: float = Field(0.0, ge=0.0, le=1.0, description="joints: white noise on every position (rad)")


class DisturbanceSpec(_Strict):
    """Persistent disturbances (sections 5.4.4, 5.4.6)."""

    hip_force: tuple[float, float] = Field((0.0, 0.0), description="constant force at the hip (N) during single support")
    friction: bool = Field(False, description="Coulomb friction (88) on the actuated joints")
    friction_coefficients: tuple[float, float, float, float, float] = (0.0, 2.1, 1.02, 1.02, 2.1)
    impact_perturbation: float = Field(0.0, ge=-0.5, le=0.5, description="relative change of the post-impact velocities")
    measurement_amplitude: float = Field(0.0, ge=0.0, le=1.0, description="w_y = A sin(omega t) on every measured position (rad)")
    measurement_omega: float = Field(2.0, gt=0.0, le=1000.0, description="rad/s")
    measurement_joints: tuple[int, ...] = Field((0, 1, 2, 3, 4), description="which measured positions (0 = q1) get the sine")

    @field_validator("measurement_joints")
    @classmethod
    def _joints(cls, v):
        if not v or any(j not in range(5) for j in v) or len(set(v)) != len(v):
            raise ValueError(f"measurement_joints must be distinct indices in 0..4; got {v}")
        return v


class TerrainSpec(_Strict):
    """Virtual slope per step (section 5.4.3), degrees; flat after the list unless ``repeat``."""

    slopes_deg: tuple[float, ...] = ()
    repeat: bool = False

    @field_validator("slopes_deg")
    @classmethod
    def _range(cls, v):
        for i, a in enumerate(v):
            if not -30.0 <= a <= 30.0:
                raise ValueError(f"slopes_deg[{i}] must be in [-30, 30] degrees; got {a}")
        return v


class Scenario(_Strict):
    """One numerical test (see the module docstring)."""

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", min_length=1, max_length=64)
    title: str = ""
    description: str = ""
    paper: str = Field("", description="where in the paper (section, figures)")
    claim: str = Field("", description="what the paper reports for it")
    gait: str = Field("rabbit", description="a shipped gait name or a path to a gait JSON file")
    steps: int = Field(10, ge=1, le=500)
    seed: int = Field(0, ge=0)
    sample_time: float = Field(1e-3, gt=0.0, le=0.1, description="s")
    mode: Literal["sampled", "continuous"] = "sampled"
    controller: ControllerSpec = ControllerSpec()
    initial: InitialSpec = InitialSpec()
    sensor: SensorSpec = SensorSpec()
    disturbances: DisturbanceSpec = DisturbanceSpec()
    terrain: TerrainSpec = TerrainSpec()

    def digest(self) -> str:
        """Hash of the settings (not of name/title/description): a saved run is reused only if it matches."""
        d = self.model_dump(exclude={"name", "title", "description", "paper", "claim"})
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names the fields."""


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            loc = ".".join(str(p) for p in e["loc"])
            lines.append(f"  {loc}: {e['msg']}" + (f" (got {e['input']!r})" if "input" in e and not isinstance(e["input"], dict) else ""))
        raise ScenarioError(f"invalid scenario {source}:\n" + "\n".join(lines)) from None


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Read a scenario: a path to a TOML file, or the name of a shipped one."""
    p = Path(path_or_name)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise ScenarioError(f"scenario file {p} does not exist")
        text = p.read_text()
        source = str(p)
    else:
        shipped = {s.name: s for s in list_scenarios()}
        if str(path_or_name) not in shipped:
            raise ScenarioError(f"no scenario named {path_or_name!r}; shipped: {sorted(shipped)}")
        return shipped[str(path_or_name)]
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source} is not valid TOML: {exc}") from None
    return scenario_from_dict(data, source)


def list_scenarios() -> list[Scenario]:
    """The scenarios shipped with hinfwalk, in file-name order."""
    folder = resources.files("hinfwalk.experiments") / "scenarios"
    out = []
    for f in sorted(folder.iterdir(), key=lambda x: x.name):
        if f.name.endswith(".toml"):
            out.append(scenario_from_dict(tomllib.loads(f.read_text()), f.name))
    return out
