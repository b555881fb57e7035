"""Sensors: what the controller sees of the plant at each sample.

A sensor is a CasADi function ``(t, x, torque_prev, s, noise, impact, offset)
-> (y, s_next)`` of the plant state ``x = (q, dq)``, the torque held during
the last sample, its own internal state ``s`` (e.g. an IMU's integrators),
a vector of standard-normal draws ``noise`` (one column per sample, drawn by
the simulator from its seeded generator), the contact flag and a
deterministic measurement disturbance ``offset`` (5,) on the joint
positions (w_y of (8)).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import casadi as ca
import numpy as np

from .._validation import check_positive

__all__ = ["Sensor", "JointSensor"]


class Sensor(ABC):
    """Base class of sensors (see the module docstring).

    Attributes
    ----------
    n_y : int
        Length of the measurement.
    n_state : int
        Length of the sensor's internal state.
    n_noise : int
        Standard-normal draws consumed per sample.
    measures_velocities : bool
        True if ``y`` holds joint velocities after the positions.
    """

    n_y: int
    n_state: int = 0
    n_noise: int = 0
    measures_velocities: bool = True

    @abstractmethod
    def casadi_function(self, model) -> ca.Function:
        """``(t, x, torque_prev, s, noise, impact, offset) -> (y, s_next)``."""

    def initial_state(self, model, q0: np.ndarray, dq0: np.ndarray) -> np.ndarray:
        """Sensor state at t = 0."""
        return np.zeros(self.n_state)


def _inputs(n_s: int, n_noise: int):
    return (
        ca.SX.sym("t"),
        ca.SX.sym("x", 10),
        ca.SX.sym("torque_prev", 4),
        ca.SX.sym("s", n_s),
        ca.SX.sym("noise", n_noise),
        ca.SX.sym("impact"),
        ca.SX.sym("offset", 5),
    )


class JointSensor(Sensor):
    """Joint encoders: ``y = q + offset + noise`` and, optionally, ``dq (+ noise)``.

    Parameters
    ----------
    velocities : bool
        Also measure joint velocities (``y = (q, dq)``, 10 entries).
    position_noise : float
        Standard deviation (rad) of white noise on each position.
    velocity_noise : float
        Standard deviation (rad/s) of white noise on each velocity.
    """

    def __init__(self, velocities: bool = True, position_noise: float = 0.0, velocity_noise: float = 0.0):
        self.measures_velocities = bool(velocities)
        self.position_noise = check_positive(position_noise, "position_noise", strict=False)
        self.velocity_noise = check_positive(velocity_noise, "velocity_noise", strict=False)
        self.n_y = 10 if velocities else 5
        self.n_noise = self.n_y if (self.position_noise > 0 or self.velocity_noise > 0) else 0

    def casadi_function(self, model) -> ca.Function:
        t, x, tau, s, noise, impact, offset = _inputs(self.n_state, self.n_noise)
        q, dq = x[:5], x[5:]
        yq = q + offset
        if self.n_noise:
            yq = yq + self.position_noise * noise[:5]
        if self.measures_velocities:
            ydq = dq + (self.velocity_noise * noise[5:10] if self.n_noise else 0)
            y = ca.vertcat(yq, ydq)
        else:
            y = yq
        return ca.Function(
            "joint_sensor",
            [t, x, tau, s, noise, impact, offset],
            [y, s],
            ["t", "x", "torque_prev", "s", "noise", "impact", "offset"],
            ["y", "s_next"],
        )
