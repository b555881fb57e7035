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


class RandomGeneralizedForce(Disturbance):
    """A finite-energy random disturbance w_c(t) on the swing dynamics (for L2-gain checks).

    w_c,i(t) = window(t) sum_k a_ik sin(omega_ik t + phi_ik) for t < ``duration``, 0 after;
    window(t) = sin^2(pi t / duration) makes it smooth. Frequencies in [1, 20] rad/s.

    Parameters
    ----------
    amplitude : float
        Scale of each component (N m).
    duration : float
        Length (s) of the disturbed interval.
    seed : int
        Seed of the random coefficients.
    modes : int
        Sinusoids per component.
    """

    def __init__(self, amplitude: float, duration: float, seed: int = 0, modes: int = 4):
        rng = np.random.default_rng(seed)
        self.amplitude = float(amplitude)
        self.duration = float(duration)
        self.a = rng.normal(size=(5, modes)) / np.sqrt(modes) * self.amplitude
        self.omega = rng.uniform(1.0, 20.0, size=(5, modes))
        self.phi = rng.uniform(0, 2 * np.pi, size=(5, modes))

    def signal(self, t):
        """w_c(t) (5,) as a CasADi expression (or NumPy for a float t)."""
        lib = np if isinstance(t, (float, int, np.ndarray)) else ca
        win = lib.sin(np.pi * t / self.duration) ** 2
        rows = []
        for i in range(5):
            rows.append(sum(self.a[i, k] * lib.sin(self.omega[i, k] * t + self.phi[i, k]) for k in range(self.a.shape[1])))
        w = ca.vertcat(*rows) if lib is ca else np.array(rows)
        active = (t < self.duration) if lib is np else ca.if_else(t < self.duration, 1, 0)
        return w * win * active

    def generalized_force(self, model, t, q, dq):
        return ca.vertcat(self.signal(t), ca.SX.zeros(2))
