"""Disturbances: external forces on the swing phase, measurement offsets and impact-map errors.

A disturbance may act in three places (all optional):

* :meth:`Disturbance.generalized_force`: a CasADi expression of
  ``(t, q, dq)`` giving the generalized force in the extended coordinates
  ``q_e = (q, x_st, y_st)`` (7,): its first five entries are w_c of (1), the
  last two act on the stance foot (they shift the ground reaction);
* :meth:`Disturbance.measurement_offset`: a deterministic w_y(t) (5,) added
  to the measured joint positions;
* :meth:`Disturbance.impact`: a change of the post-impact state (w_d of (2)).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

__all__ = ["Disturbance", "NoDisturbance", "CompositeDisturbance"]


class Disturbance:
    """No effect; subclasses override what they disturb."""

    def generalized_force(self, model, t, q, dq):
        """Extended generalized force (7,) as a CasADi expression."""
        return ca.SX.zeros(7)

    def measurement_offset(self, t):
        """Deterministic offset (5,) on the measured positions, CasADi expression of t."""
        return ca.SX.zeros(5)

    def impact(self, step: int, q_plus: np.ndarray, dq_plus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Post-impact state after the disturbance (default: unchanged)."""
        return q_plus, dq_plus


class NoDisturbance(Disturbance):
    """The undisturbed plant."""


class CompositeDisturbance(Disturbance):
    """Several disturbances at once: forces and offsets add, impact changes compose in order."""

    def __init__(self, parts: Sequence[Disturbance]):
        self.parts = list(parts)

    def generalized_force(self, model, t, q, dq):
        total = ca.SX.zeros(7)
        for p in self.parts:
            total = total + p.generalized_force(model, t, q, dq)
        return total

    def measurement_offset(self, t):
        total = ca.SX.zeros(5)
        for p in self.parts:
            total = total + p.measurement_offset(t)
        return total

    def impact(self, step, q_plus, dq_plus):
        for p in self.parts:
            q_plus, dq_plus = p.impact(step, q_plus, dq_plus)
        return q_plus, dq_plus
