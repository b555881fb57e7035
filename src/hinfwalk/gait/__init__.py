"""Stage 2 of the pipeline: gait design with virtual constraints and hybrid zero dynamics.

Public surface: :class:`Gait`, :func:`load` (shipped gaits), :func:`optimize_gait`,
:class:`GaitSettings`, :class:`GaitOptimizationError`, :class:`NominalOrbit`,
:func:`compute_orbit`, and the Bézier helpers :func:`bezier`, :func:`bezier_ds`,
:func:`bezier_dss`.
"""

from .bezier import bezier, bezier_ds, bezier_dss
from .gait import Gait, load
from .optimize import GaitOptimizationError, GaitSettings, finalize_gait, optimize_gait
from .orbit import NominalOrbit, compute_orbit

__all__ = [
    "Gait",
    "load",
    "optimize_gait",
    "GaitSettings",
    "GaitOptimizationError",
    "finalize_gait",
    "NominalOrbit",
    "compute_orbit",
    "bezier",
    "bezier_ds",
    "bezier_dss",
]
