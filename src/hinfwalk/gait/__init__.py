"""Stage 2 of the pipeline: gait design with virtual constraints and hybrid zero dynamics.

Public surface: :class:`Gait`, :func:`load` and :func:`shipped_gaits` (the gaits shipped for each robot),
:func:`optimize_gait`, :class:`GaitSettings`, :class:`GaitOptimizationError`, :class:`NominalOrbit`,
:func:`compute_orbit`, the outputs eta and their input-output linearization (:func:`outputs`, :func:`io_linearization`),
the impact-aware reference :class:`ImpactBlend`, and the Bézier helpers :func:`bezier`, :func:`bezier_ds`,
:func:`bezier_dss`.
"""

from .._lazy import lazy_names
from .bezier import bezier, bezier_ds, bezier_dss
from .blend import ImpactBlend
from .gait import Gait, load, shipped_gaits
from .orbit import NominalOrbit, compute_orbit
from .outputs import io_linearization, outputs

# the optimizer (IPOPT set-up, 27 kB of source) on first use: running a shipped gait does not need it
__getattr__, __dir__ = lazy_names(
    __name__, dict.fromkeys(("GaitOptimizationError", "GaitSettings", "finalize_gait", "optimize_gait"), ".optimize")
)

__all__ = [
    "Gait",
    "load",
    "shipped_gaits",
    "optimize_gait",
    "GaitSettings",
    "GaitOptimizationError",
    "finalize_gait",
    "NominalOrbit",
    "compute_orbit",
    "ImpactBlend",
    "outputs",
    "io_linearization",
    "bezier",
    "bezier_ds",
    "bezier_dss",
]
