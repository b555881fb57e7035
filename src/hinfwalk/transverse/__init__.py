"""Stage 3 of the pipeline: transverse coordinates and the transverse linearization.

Public surface: :class:`TransverseCoordinates`, :func:`linearize`,
:class:`TransverseLinearization`, :func:`impact_jump`,
:func:`transverse_dynamics`, :func:`output_matrices`.
"""

from .coordinates import TransverseCoordinates
from .linearization import TransverseLinearization, impact_jump, linearize, output_matrices, transverse_dynamics

__all__ = ["TransverseCoordinates", "TransverseLinearization", "linearize", "impact_jump", "transverse_dynamics", "output_matrices"]
