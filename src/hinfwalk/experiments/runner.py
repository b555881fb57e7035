"""Turn a :class:`~hinfwalk.experiments.schema.Scenario` into a simulated run.

Syntheses (state feedback, output feedback) come from the one synthesis
cache, :class:`hinfwalk.control.synthesis.Syntheses`, so that the scenarios of
one reproduction share them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._io import atomic_write_json
from ..control.base import Controller
from ..control.registry import build_controller
from ..control.synthesis import Syntheses
from ..gait.gait import Gait, load
from ..sim import SimOptions, SimResult
from ..sim.disturbances import (
    CompositeDisturbance,
    HipForce,
    HipPush,
    ImpactPerturbation,
    JointFriction,
    MeasurementBias,
    MeasurementSine,
)
from ..sim.engines import simulator
from ..sim.metrics import run_metrics
from ..sim.sensors import IMUSensor, JointSensor
from ..sim.terrain import FlatGround, SlopeSequence
from .schema import Scenario

if TYPE_CHECKING:
    from ..sim.mujoco import ContactSettings, MuJoCoOptions

__all__ = [
    "build",
    "plant_model",
    "scenario_options",
    "run_scenario",
    "run_scenario_mujoco",
    "ScenarioRun",
    "load_gait",
    "scenario_gait",
]


def load_gait(spec: str) -> Gait:
    """A shipped gait by name, or a gait JSON file (:func:`hinfwalk.gait.load`).

    Parameters
    ----------
    spec : str or path

    Returns
    -------
    Gait
    """
    return load(spec)


def scenario_gait(scenario: Scenario) -> Gait:
    """The scenario's gait, checked to be designed for the scenario's robot.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its ``gait`` and ``robot``).

    Returns
    -------
    Gait

    Raises
    ------
    ValueError
        If the gait's model is not the robot's (their description digests differ).
    """
    gait = load_gait(scenario.gait)
    want = scenario.robot_description()
    have = gait.model.description
    if have.digest() != want.digest():
        raise ValueError(
            f"gait {scenario.gait!r} was designed for robot {have.name!r} "
            f"(digest {have.digest()[:12]}), not for the scenario's "
            f"robot {scenario.robot!r} ({want.name}, digest {want.digest()[:12]}): "
            f"optimize a gait for it (`hinfwalk gait optimize --robot {scenario.robot}`)"
        )
    return gait


def plant_model(scenario: Scenario, gait: Gait):
    """The simulated robot: the gait's model, or a mismatched one (``[plant]``).

    Parameters
    ----------
    scenario : Scenario
        The scenario (its ``plant`` errors).
    gait : Gait
        The gait (its model is the controllers').

    Returns
    -------
    HybridBipedModel
    """
    p = scenario.plant
    if p.torso_mass_error == 0 and p.leg_length_error == 0 and p.torso_inertia_error == 0:
        return gait.model
    from ..model import load as load_model

    desc = gait.model.description.perturbed(
        torso_mass_factor=1 + p.torso_mass_error,
        leg_length_factor=1 + p.leg_length_error,
        torso_inertia_factor=1 + p.torso_inertia_error,
    )
    return load_model(desc)


def build(scenario: Scenario, designs: Syntheses, *, controller_builder=None):
    """(controller, sensor, disturbance, terrain, q0, dq0) of a scenario.

    Parameters
    ----------
    scenario : Scenario
    designs : Syntheses
        The synthesis cache of the scenario's gait.
    controller_builder : callable, optional
        ``controller_builder(gait, config, designs, initial_estimate=None)``
        (default :func:`hinfwalk.control.registry.build_controller`): lets a
        caller share controllers between scenarios (the atlas's workers).

    Returns
    -------
    tuple
    """
    gait = designs.gait
    q0, dq0 = gait.initial_state()
    if scenario.initial.deviation > 0:
        q0, dq0 = gait.deviated_initial_state(scenario.initial.deviation)
    qn, dqn = gait.initial_state()
    estimate = np.concatenate([qn, dqn * (1 + scenario.initial.velocity_estimate_error)])
    ctrl = (controller_builder or build_controller)(gait, scenario.controller, designs, initial_estimate=estimate)
    d = scenario.disturbances
    parts = []
    if any(f != 0 for f in d.hip_force):
        parts.append(HipForce(force=d.hip_force))
    if any(p != 0 for p in d.push):
        parts.append(HipPush(impulse=d.push, start=d.push_time, duration=d.push_duration))
    if d.friction and d.friction_scale > 0:
        parts.append(JointFriction(coefficients=scenario.joint_friction()))
    if d.impact_perturbation != 0:
        parts.append(ImpactPerturbation(fraction=d.impact_perturbation))
    if d.measurement_amplitude > 0:
        parts.append(
            MeasurementSine(
                amplitude=d.measurement_amplitude, omega=d.measurement_omega, joints=scenario.measurement_joints()
            )
        )
    if d.measurement_bias != 0:
        parts.append(MeasurementBias(bias=d.measurement_bias, joints=scenario.measurement_joints()))
    disturbance = CompositeDisturbance(parts) if parts else None
    s = scenario.sensor
    if s.type == "imu":
        if ctrl.measures_velocities:
            raise ValueError(
                f"sensor.type = 'imu' measures positions only; controller {scenario.controller.type!r} needs velocities"
            )
        sensor = IMUSensor(
            precision=s.precision,
            range_g=s.range_g,
            q1_noise=s.q1_noise,
            noise_mode=s.noise_mode,
            sample_time=scenario.sample_time,
            disturbance=disturbance,
        )
    else:
        sensor = JointSensor(velocities=ctrl.measures_velocities, position_noise=s.position_noise)
    t = scenario.terrain
    terrain = SlopeSequence(t.slopes_deg, repeat=t.repeat) if t.slopes_deg else FlatGround()
    return ctrl, sensor, disturbance, terrain, q0, dq0


@dataclass
class ScenarioRun:
    """A scenario's simulated run and its metrics.

    Attributes
    ----------
    scenario : Scenario
        The scenario.
    result : SimResult
        Its run.
    metrics : dict
        :func:`hinfwalk.sim.metrics.run_metrics` of the run.
    controller : Controller or None
        The controller that ran it (None for a run loaded from disk).
    """

    scenario: Scenario
    result: SimResult
    metrics: dict
    controller: Controller | None = None

    def save(self, folder: str | Path, stem: str | None = None) -> Path:
        """Write ``<stem>.npz``, ``<stem>.json`` (the run) and ``<stem>.metrics.json`` in ``folder``, each atomically.

        Parameters
        ----------
        folder : path
            Created if missing.
        stem : str, optional
            File stem; default the scenario's name.

        Returns
        -------
        Path
            The metrics file.
        """
        folder = Path(folder)
        stem = stem or self.scenario.name
        folder.mkdir(parents=True, exist_ok=True)
        self.result.save(folder / stem)
        return atomic_write_json(
            folder / f"{stem}.metrics.json",
            {"digest": self.scenario.digest(), "scenario": self.scenario.model_dump(), "metrics": self.metrics},
        )

    @classmethod
    def load(cls, folder: str | Path, scenario: Scenario) -> "ScenarioRun | None":
        """A saved run of this scenario with the same settings, or None.

        Parameters
        ----------
        folder : str or Path
            Where runs are saved (``<name>.npz`` and ``<name>.metrics.json``).
        scenario : Scenario
            The scenario (its digest must match the saved one).

        Returns
        -------
        ScenarioRun or None
        """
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


def scenario_options(scenario: Scenario, **overrides) -> SimOptions:
    """Simulator options of a scenario: its contact model and ground friction, 3 s per step at most.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    **overrides
        Other :class:`~hinfwalk.sim.SimOptions` fields, or replacements.

    Returns
    -------
    SimOptions
    """
    kw = {
        "max_step_time": 3.0,
        "contact": scenario.contact,
        "friction_coefficient": scenario.terrain.friction_coefficient,
    }
    kw.update(overrides)
    return SimOptions(**kw)


def run_scenario(
    scenario: Scenario, designs: Syntheses | None = None, *, progress=None, options: SimOptions | None = None
) -> ScenarioRun:
    """Simulate one scenario (designs synthesized on demand and cached), on the engine it names.

    Parameters
    ----------
    scenario : Scenario
    designs : Syntheses, optional
        The synthesis cache of the scenario's gait (default: a new one).
    progress : callable, optional
        ``progress(t, steps_done)``.
    options : SimOptions, optional
        The rigid simulator's options (default :func:`scenario_options`).

    Returns
    -------
    ScenarioRun
    """
    if designs is None:
        designs = Syntheses(scenario_gait(scenario))
    engine_options = {"options": options} if scenario.engine == "rigid" else {}
    run = _run_on_engine(scenario.engine, scenario, designs, progress, **engine_options)
    _describe(run, scenario, designs.gait.model, scenario.engine)
    return run


def run_scenario_mujoco(
    scenario: Scenario,
    designs: Syntheses | None = None,
    contact: ContactSettings | None = None,
    *,
    options: MuJoCoOptions | None = None,
    progress=None,
) -> ScenarioRun:
    """Simulate one scenario on MuJoCo; the same :class:`~hinfwalk.experiments.runner.ScenarioRun` as the rigid
    ``run_scenario``.

    The controller, sensor, disturbances, terrain and initial state come from
    :func:`hinfwalk.experiments.runner.build`, exactly as for the rigid run;
    the motors get a control range only if the controller has a numeric
    ``torque_limit``.

    Parameters
    ----------
    scenario : Scenario
        A sampled-data scenario (``mode = "sampled"``; the continuous-time
        closed loop has no MuJoCo counterpart).
    designs : Syntheses, optional
        Shared syntheses; built for the scenario's gait if None.
    contact : ContactSettings, optional
        MuJoCo's contact model; default :class:`ContactSettings` with the
        scenario's ground friction coefficient if it sets one.
    options : MuJoCoOptions, optional
        Touchdown and fall detection; default 3 s per step at most (as the
        rigid runner).
    progress : callable, optional
        ``progress(t, steps_done)``.

    Raises
    ------
    ValueError
        If the scenario's mode is not "sampled" or its contact model is
        "pinned" (MuJoCo's contacts are unilateral).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if designs is None:
        designs = Syntheses(scenario_gait(scenario))
    return _run_on_engine("mujoco", scenario, designs, progress, contact=contact, options=options)


def _run_on_engine(engine: str, scenario: Scenario, designs: Syntheses, progress, **engine_options) -> ScenarioRun:
    """Build the scenario's closed loop, simulate it on ``engine`` (chosen in the sim stage) and measure it."""
    ctrl, sensor, dist, terrain, q0, dq0 = build(scenario, designs)
    settings = {"sample_time": scenario.sample_time, "sensor": sensor, "disturbance": dist, "terrain": terrain}
    settings.update((_mujoco_settings if engine == "mujoco" else _rigid_settings)(scenario, ctrl, **engine_options))
    sim = simulator(ctrl, engine=engine, model=plant_model(scenario, designs.gait), **settings)
    res = sim.run(
        q0, dq0, steps=scenario.steps, seed=scenario.seed, progress=progress, t_max=3.0 * scenario.steps + 2.0
    )
    return ScenarioRun(scenario=scenario, result=res, metrics=run_metrics(res, designs.gait), controller=ctrl)


def _rigid_settings(scenario: Scenario, ctrl, options: SimOptions | None = None) -> dict:
    """The rigid engine's settings of a scenario: its options (default :func:`scenario_options`) and mode."""
    return {"options": options if options is not None else scenario_options(scenario), "mode": scenario.mode}


def _mujoco_settings(scenario: Scenario, ctrl, contact=None, options=None) -> dict:
    """MuJoCo's settings of a scenario: the contact (the scenario's ground friction), detection options, motor range.

    The motors get a control range only if the controller has a numeric ``torque_limit``.
    """
    if scenario.mode != "sampled":
        raise ValueError(
            "scenario.mode must be 'sampled' on MuJoCo (the continuous-time loop has no MuJoCo counterpart); "
            f"got {scenario.mode!r}"
        )
    if getattr(scenario, "contact", "unilateral") == "pinned":
        raise ValueError(
            "scenario.contact = 'pinned' has no MuJoCo counterpart (MuJoCo's contacts are unilateral); use 'unilateral'"
        )
    from ..sim.mujoco import ContactSettings, MuJoCoOptions  # MuJoCo only when asked for

    mu = getattr(getattr(scenario, "terrain", None), "friction_coefficient", None)
    if contact is None:
        contact = ContactSettings(friction=float(mu)) if mu is not None else ContactSettings()
    limits = getattr(ctrl, "contact", None)
    if limits is not None and hasattr(limits, "check_ground"):
        limits.check_ground(contact.friction)
    limit = getattr(ctrl, "torque_limit", None)
    limit = float(limit) if isinstance(limit, (int, float)) and not isinstance(limit, bool) and limit > 0 else None
    return {
        "contact": contact,
        "options": options if options is not None else MuJoCoOptions(max_step_time=3.0),
        "torque_limit": limit,
    }


def _describe(run: ScenarioRun, scenario: Scenario, model, engine: str) -> None:
    """What a saved run must say about itself (plots, exports, animations read it): scenario, engine, robot, labels."""
    meta = run.result.meta
    meta.setdefault("scenario", scenario.name)
    meta.setdefault("engine", engine)
    meta.setdefault("robot", scenario.robot)
    meta.setdefault("phase_row", [float(v) for v in model.phase_row])
    meta.setdefault("coordinate_labels", list(model.coordinate_labels))
    meta.setdefault("torque_labels", list(model.torque_labels))
    meta.setdefault("weight", float(model.total_mass) * float(model.gravity))
