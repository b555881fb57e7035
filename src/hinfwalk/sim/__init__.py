"""Stage 6 of the pipeline: the hybrid simulator and its plug-ins.

Public surface: :func:`simulate`, :class:`Simulator`, :class:`SimOptions`,
:class:`SimResult`, :func:`integrate_swing`; sensors (:class:`Sensor`,
:class:`JointSensor`), disturbances (:class:`Disturbance`,
:class:`CompositeDisturbance`), terrain (:class:`Terrain`, :class:`FlatGround`,
:class:`SlopeSequence`).
"""

from .disturbances import CompositeDisturbance, Disturbance, NoDisturbance
from .result import SimResult
from .sensors import JointSensor, Sensor
from .simulator import SimOptions, Simulator, integrate_swing, simulate
from .terrain import FlatGround, SlopeSequence, Terrain

__all__ = [
    "simulate",
    "Simulator",
    "SimOptions",
    "SimResult",
    "integrate_swing",
    "Sensor",
    "JointSensor",
    "Disturbance",
    "NoDisturbance",
    "CompositeDisturbance",
    "Terrain",
    "FlatGround",
    "SlopeSequence",
]
