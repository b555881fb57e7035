"""Orbital stabilization of any hybrid or smooth periodic system.

The generic layer beside the biped pipeline: it reads only :mod:`hinfwalk.riccati`
(and, for the biped adapter :mod:`hinfwalk.orbital.biped`, the model, gait and
transverse stages), never the control, simulation or experiment stages.

1. :func:`hybrid_system` / :func:`smooth_system`: flow :math:`f(x, u, w)`, guard, reset
   (and an output) as CasADi expressions (:class:`HybridSystem`).
2. :func:`find_orbit`: a periodic orbit by Newton shooting with the exact return-map
   Jacobian (:class:`PeriodicOrbit`: Floquet multipliers, save/load).
3. :func:`linearize_transverse`: transverse coordinates on moving Poincaré sections
   (orthogonal or given by a phase), with the impact jump (:class:`TransverseLinearization`).
4. :func:`design_lqr`, :func:`design_hinf`, :func:`gamma_min`,
   :func:`design_state_feedback` (``method=``), :func:`design_output_feedback`,
   :func:`gamma_min_output_feedback`: the
   periodic Riccati syntheses of :mod:`hinfwalk.riccati` on that system.
5. :class:`TransverseStateFeedback`, :class:`TransverseOutputFeedback`: controllers indexed
   by the phase of the measured (or estimated) state; :func:`simulate` (RK4, guard crossings
   located by Newton, continuous or sampled control).
6. :func:`poincare_certificate` (the closed-loop Poincaré map's Jacobian),
   :func:`deviation_check` (a nonlinear run from 5 % off).

Examples with exact or published answers: :mod:`hinfwalk.orbital.models`.
"""

from .certificate import DeviationCheck, FloquetCertificate, closed_loop_return, deviation_check, poincare_certificate
from .control import OpenLoop, OrbitalController, SectionProjector, TransverseOutputFeedback, TransverseStateFeedback
from .flow import FlowSegment, integrate_segment
from .orbit import OrbitError, PeriodicOrbit, find_orbit, periodic_orbit, return_map
from .simulate import Trajectory, simulate
from .synthesis import (
    OutputFeedbackDesign,
    OutputFeedbackGammaSearch,
    TransverseDesign,
    design_hinf,
    design_lqr,
    design_output_feedback,
    design_state_feedback,
    gamma_min,
    gamma_min_output_feedback,
)
from .system import HybridSystem, hybrid_system, smooth_system
from .transverse import TransverseLinearization, linearize_transverse, transport_frames

__all__ = [
    "HybridSystem",
    "hybrid_system",
    "smooth_system",
    "FlowSegment",
    "integrate_segment",
    "PeriodicOrbit",
    "OrbitError",
    "find_orbit",
    "periodic_orbit",
    "return_map",
    "TransverseLinearization",
    "linearize_transverse",
    "transport_frames",
    "TransverseDesign",
    "OutputFeedbackDesign",
    "design_lqr",
    "design_hinf",
    "gamma_min",
    "design_state_feedback",
    "design_output_feedback",
    "OutputFeedbackGammaSearch",
    "gamma_min_output_feedback",
    "OrbitalController",
    "SectionProjector",
    "OpenLoop",
    "TransverseStateFeedback",
    "TransverseOutputFeedback",
    "Trajectory",
    "simulate",
    "FloquetCertificate",
    "DeviationCheck",
    "poincare_certificate",
    "closed_loop_return",
    "deviation_check",
]
