"""Stage 6 of the pipeline: the hybrid simulator and its plug-ins.

Public surface: :class:`Engine` (the shared loop and the contract every engine keeps,
:mod:`hinfwalk.sim.loop`), :func:`simulate` (a model and a controller; the front door's
:func:`hinfwalk.simulate` is :func:`hinfwalk.sim.engines.simulate`), :class:`Simulator`, :class:`SimOptions`,
:class:`SimResult`, :func:`integrate_swing`; Poincaré-map certificates
(:func:`poincare_jacobian`, :func:`poincare_map`, :class:`PoincareJacobian`); sensors (:class:`Sensor`,
:class:`JointSensor`), disturbances (:class:`Disturbance`,
:class:`CompositeDisturbance`, :class:`HipForce`, :class:`HipPush`, :class:`JointFriction`,
:class:`ImpactPerturbation`, :class:`MeasurementSine`, :class:`RandomGeneralizedForce`),
:class:`IMUSensor`, terrain (:class:`Terrain`, :class:`FlatGround`,
:class:`SlopeSequence`). The numbers that summarize a run (Poincaré deviations, tracking error, speed per
step, the estimation record) are in :mod:`hinfwalk.sim.metrics`.
"""

from .._lazy import lazy_names
from .disturbances import (
    ChannelSignal,
    CompositeDisturbance,
    Disturbance,
    HipForce,
    HipPush,
    ImpactPerturbation,
    JointFriction,
    MeasurementBias,
    MeasurementSine,
    NoDisturbance,
    RandomGeneralizedForce,
)
from .loop import Engine
from .result import SimResult
from .sensors import STANDARD_GRAVITY, IMUSensor, JointSensor, Sensor
from .simulator import SimOptions, Simulator, integrate_swing, simulate
from .terrain import FlatGround, SlopeSequence, Terrain

# Poincaré-map certificates on first use (a run does not need them)
__getattr__, __dir__ = lazy_names(
    __name__, dict.fromkeys(("PoincareJacobian", "poincare_jacobian", "poincare_map"), ".poincare")
)

__all__ = [
    "Engine",
    "simulate",
    "Simulator",
    "SimOptions",
    "SimResult",
    "integrate_swing",
    "poincare_jacobian",
    "poincare_map",
    "PoincareJacobian",
    "Sensor",
    "JointSensor",
    "Disturbance",
    "NoDisturbance",
    "CompositeDisturbance",
    "HipForce",
    "HipPush",
    "ImpactPerturbation",
    "JointFriction",
    "MeasurementSine",
    "MeasurementBias",
    "RandomGeneralizedForce",
    "ChannelSignal",
    "IMUSensor",
    "STANDARD_GRAVITY",
    "Terrain",
    "FlatGround",
    "SlopeSequence",
]
