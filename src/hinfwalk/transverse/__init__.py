"""Stage 3 of the pipeline: transverse coordinates and the transverse linearization.

Public surface: :class:`TransverseCoordinates`, :func:`linearize`,
:class:`TransverseLinearization`, :func:`impact_jump`,
:func:`blended_jump`, :func:`transverse_dynamics`, :func:`output_matrices`;
the 10-state error system: :func:`linearize_error_system`,
:class:`ErrorLinearization`, :func:`blended_error_jump`.
"""

from .coordinates import TransverseCoordinates
from .error_system import ErrorLinearization, blended_error_jump, linearize_error_system
from .linearization import (
    TransverseLinearization,
    blended_jump,
    impact_jump,
    linearize,
    output_matrices,
    transverse_dynamics,
)

__all__ = [
    "TransverseCoordinates",
    "TransverseLinearization",
    "linearize",
    "impact_jump",
    "blended_jump",
    "transverse_dynamics",
    "output_matrices",
    "ErrorLinearization",
    "linearize_error_system",
    "blended_error_jump",
]
