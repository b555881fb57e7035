"""hinfwalk: robust orbital stabilization of underactuated walking robots.

The package follows the pipeline of Montano et al. (2016):
``model`` -> ``gait`` -> ``transverse`` -> ``riccati`` -> ``control`` -> ``sim``
-> ``experiments``. Each stage imports only from earlier ones.

The front door gives the everyday objects of every stage under one name::

    import hinfwalk as hw

    gait = hw.load_gait("rabbit")                          # a shipped gait (or a gait JSON file)
    ctrl = hw.controller(gait, "hinf_output_feedback")      # robust default; variant="paper"; **overrides
    run = hw.simulate(ctrl, gait.initial_state(), steps=8, terrain=hw.SlopeSequence([-10.0]))
    run.diagnostics["qp_correction"]; run.to_table()

Names are resolved on first use (importing ``hinfwalk`` loads neither CasADi
nor matplotlib), and importing it changes no global state.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Front-door name -> (module, attribute).
_FRONT_DOOR: dict[str, tuple[str, str]] = {
    # model and gait
    "load_robot": ("hinfwalk.model.biped", "load"),
    "load_gait": ("hinfwalk.gait.gait", "load"),
    "Gait": ("hinfwalk.gait.gait", "Gait"),
    # controllers
    "controller": ("hinfwalk.control.registry", "controller"),
    "controller_config": ("hinfwalk.control.config", "controller_config"),
    "controller_names": ("hinfwalk.control.registry", "controller_names"),
    "register_controller": ("hinfwalk.control.registry", "register_controller"),
    "Controller": ("hinfwalk.control.base", "Controller"),
    "Syntheses": ("hinfwalk.control.synthesis", "Syntheses"),
    "HZDConfig": ("hinfwalk.control.config", "HZDConfig"),
    "StateFeedbackConfig": ("hinfwalk.control.config", "StateFeedbackConfig"),
    "OutputFeedbackConfig": ("hinfwalk.control.config", "OutputFeedbackConfig"),
    # simulation
    "simulate": ("hinfwalk.sim.engines", "simulate"),
    "simulator": ("hinfwalk.sim.engines", "simulator"),
    "ENGINES": ("hinfwalk.sim.engines", "ENGINES"),
    "SimOptions": ("hinfwalk.sim.simulator", "SimOptions"),
    "SimResult": ("hinfwalk.sim.result", "SimResult"),
    "FlatGround": ("hinfwalk.sim.terrain", "FlatGround"),
    "SlopeSequence": ("hinfwalk.sim.terrain", "SlopeSequence"),
    "JointSensor": ("hinfwalk.sim.sensors", "JointSensor"),
    "IMUSensor": ("hinfwalk.sim.sensors", "IMUSensor"),
    "HipForce": ("hinfwalk.sim.disturbances", "HipForce"),
    "HipPush": ("hinfwalk.sim.disturbances", "HipPush"),
    "ImpactPerturbation": ("hinfwalk.sim.disturbances", "ImpactPerturbation"),
    "JointFriction": ("hinfwalk.sim.disturbances", "JointFriction"),
    "MeasurementBias": ("hinfwalk.sim.disturbances", "MeasurementBias"),
    "MeasurementSine": ("hinfwalk.sim.disturbances", "MeasurementSine"),
    "CompositeDisturbance": ("hinfwalk.sim.disturbances", "CompositeDisturbance"),
}

__all__ = ["__version__", *_FRONT_DOOR]


def __getattr__(name: str):
    """Resolve a front-door name on first use (PEP 562) and keep it."""
    try:
        module, attribute = _FRONT_DOOR[name]
    except KeyError:
        raise AttributeError(f"module 'hinfwalk' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
