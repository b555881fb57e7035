"""Turn a :class:`~hinfwalk.experiments.schema.Scenario` into a simulated run.

Syntheses (state feedback, output feedback, PD + Luenberger gains) are cached
per set of parameters in a :class:`DesignCache`, so that the scenarios of one
reproduction share them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._io import atomic_write_json
from ..control.base import Controller
from ..control.hzd import HZDController
from ..control.output_feedback import HinfOutputFeedback, OutputFeedbackDesign, PDLuenberger, design_output_feedback, pd_luenberger_gains
from ..control.state_feedback import HinfStateFeedback, StateFeedbackDesign, design_state_feedback
from ..gait.gait import Gait, load
from ..sim import SimOptions, Simulator, SimResult
from ..sim.disturbances import CompositeDisturbance, HipForce, ImpactPerturbation, JointFriction, MeasurementSine
from ..sim.sensors import IMUSensor, JointSensor
from ..sim.terrain import FlatGround, SlopeSequence
from .metrics import run_metrics
from .schema import ControllerSpec, Scenario

__all__ = ["DesignCache", "build", "run_scenario", "ScenarioRun", "load_gait"]


def load_gait(spec: str) -> Gait:
    """A shipped gait by name, or a gait JSON file."""
    p = Path(spec)
    if p.suffix == ".json" or p.exists():
        return Gait.load(p)
    return load(spec)


@dataclass
class DesignCache:
    """Synthesized designs by parameters (one gait)."""

    gait: Gait
    state_feedback: dict = field(default_factory=dict)
    output_feedback: dict = field(default_factory=dict)

    def sf(self, spec: ControllerSpec) -> StateFeedbackDesign:
        key = (spec.gamma, spec.eps, tuple(spec.rho))
        if key not in self.state_feedback:
            self.state_feedback[key] = design_state_feedback(self.gait.model, self.gait, rho=spec.rho, eps=spec.eps, gamma=spec.gamma)
        return self.state_feedback[key]

    def of(self, spec: ControllerSpec) -> OutputFeedbackDesign:
        key = (spec.gamma, spec.eps, tuple(spec.rho), spec.rho3, spec.sigma_y if isinstance(spec.sigma_y, tuple) else (spec.sigma_y,) * 5)
        if key not in self.output_feedback:
            self.output_feedback[key] = design_output_feedback(
                self.gait.model, self.gait, rho=spec.rho, rho3=spec.rho3, eps=spec.eps, gamma=spec.gamma, sigma_y=spec.sigma_y, state_feedback=self.sf(spec)
            )
        return self.output_feedback[key]


def build_controller(spec: ControllerSpec, gait: Gait, designs: DesignCache, initial_estimate=None) -> Controller:
    m = gait.model
    if spec.type == "hzd":
        return HZDController(m, gait, kp=spec.kp, kd=spec.kd, torque_limit=spec.torque_limit)
    if spec.type == "hinf_state_feedback":
        return HinfStateFeedback(m, gait, designs.sf(spec), torque_limit=spec.torque_limit)
    d = designs.of(spec)
    kw = {"reference": spec.reference, "initial_estimate": initial_estimate, "observer_substeps": spec.observer_substeps, "torque_limit": spec.torque_limit}
    if spec.type == "hinf_output_feedback":
        return HinfOutputFeedback(m, gait, d, **kw)
    return PDLuenberger(m, gait, d, gains=pd_luenberger_gains(d), **kw)


def build(scenario: Scenario, designs: DesignCache):
    """(controller, sensor, disturbance, terrain, q0, dq0) of a scenario."""
    gait = designs.gait
    q0, dq0 = gait.initial_state()
    if scenario.initial.deviation > 0:
        q0, dq0 = gait.deviated_initial_state(scenario.initial.deviation)
    qn, dqn = gait.initial_state()
    estimate = np.concatenate([qn, dqn * (1 + scenario.initial.velocity_estimate_error)])
    ctrl = build_controller(scenario.controller, gait, designs, initial_estimate=estimate)
    d = scenario.disturbances
    parts = []
    if any(f != 0 for f in d.hip_force):
        parts.append(HipForce(force=d.hip_force))
    if d.friction:
        parts.append(JointFriction(coefficients=d.friction_coefficients))
    if d.impact_perturbation != 0:
        parts.append(ImpactPerturbation(fraction=d.impact_perturbation))
    if d.measurement_amplitude > 0:
        parts.append(MeasurementSine(amplitude=d.measurement_amplitude, omega=d.measurement_omega, joints=d.measurement_joints))
    disturbance = CompositeDisturbance(parts) if parts else None
    s = scenario.sensor
    if s.type == "imu":
        if ctrl.measures_velocities:
            raise ValueError(f"sensor.type = 'imu' measures positions only; controller {scenario.controller.type!r} needs velocities")
        sensor = IMUSensor(
            precision=s.precision, range_g=s.range_g, q1_noise=s.q1_noise, noise_mode=s.noise_mode, sample_time=scenario.sample_time, disturbance=disturbance
        )
    else:
        sensor = JointSensor(velocities=ctrl.measures_velocities, position_noise=s.position_noise)
    t = scenario.terrain
    terrain = SlopeSequence(t.slopes_deg, repeat=t.repeat) if t.slopes_deg else FlatGround()
    return ctrl, sensor, disturbance, terrain, q0, dq0


@dataclass
class ScenarioRun:
    """A scenario's simulated run and its metrics."""

    scenario: Scenario
    result: SimResult
    metrics: dict
    controller: Controller | None = None

    def save(self, folder: str | Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.result.save(folder / self.scenario.name)
        return atomic_write_json(folder / f"{self.scenario.name}.metrics.json", {"digest": self.scenario.digest(), "scenario": self.scenario.model_dump(), "metrics": self.metrics})

    @classmethod
    def load(cls, folder: str | Path, scenario: Scenario) -> "ScenarioRun | None":
        """A saved run of this scenario with the same settings, or None."""
        folder = Path(folder)
        mfile = folder / f"{scenario.name}.metrics.json"
        if not mfile.exists() or not (folder / f"{scenario.name}.npz").exists():
            return None
        try:
            info = json.loads(mfile.read_text())
            if info.get("digest") != scenario.digest():
                return None
            return cls(scenario=scenario, result=SimResult.load(folder / scenario.name), metrics=info["metrics"])
        except (OSError, ValueError, KeyError):
            return None


def run_scenario(scenario: Scenario, designs: DesignCache | None = None, *, progress=None, options: SimOptions | None = None) -> ScenarioRun:
    """Simulate one scenario (designs synthesized on demand and cached)."""
    if designs is None:
        designs = DesignCache(load_gait(scenario.gait))
    ctrl, sensor, dist, terrain, q0, dq0 = build(scenario, designs)
    opts = options if options is not None else SimOptions(max_step_time=3.0)
    sim = Simulator(designs.gait.model, ctrl, sample_time=scenario.sample_time, sensor=sensor, disturbance=dist, terrain=terrain, options=opts, mode=scenario.mode)
    res = sim.run(q0, dq0, steps=scenario.steps, seed=scenario.seed, progress=progress, t_max=3.0 * scenario.steps + 2.0)
    return ScenarioRun(scenario=scenario, result=res, metrics=run_metrics(res, designs.gait), controller=ctrl)
