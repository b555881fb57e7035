"""Stage 5 of the pipeline: controllers.

Public surface so far: the sampled-data :class:`Controller` interface and the
simple :class:`ZeroTorque`, :class:`ConstantTorque`, :class:`JointPD`.
"""

from .base import ConstantTorque, Controller, JointPD, ZeroTorque

__all__ = ["Controller", "ZeroTorque", "ConstantTorque", "JointPD"]
