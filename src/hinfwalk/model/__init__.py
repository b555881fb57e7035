"""Stage 1 of the pipeline: the biped's hybrid model.

Public surface: :class:`PlanarBiped`, :func:`rabbit`, :class:`BipedParameters`,
:func:`rabbit_parameters`, :class:`ImpactResult`, and the constants
``RELABEL``, ``INPUT_MATRIX``, ``POINT_NAMES``.
"""

from .biped import CasadiBiped, ImpactResult, PlanarBiped, rabbit
from .parameters import BipedParameters, rabbit_parameters
from .symbolic import INPUT_MATRIX, POINT_NAMES, RELABEL

__all__ = [
    "PlanarBiped",
    "rabbit",
    "BipedParameters",
    "rabbit_parameters",
    "ImpactResult",
    "CasadiBiped",
    "RELABEL",
    "INPUT_MATRIX",
    "POINT_NAMES",
]
