"""Postures of a biped from its legs' foot-hip lines, knee flexion and torso angle.

Starting points of the gait optimization are written in these terms, so that
the same heuristic holds for any biped of the model interface: a leg is a
chain of segments from the foot to the hip (lengths ``model.leg_lengths``,
foot first), described by the angle of its foot -> hip line and the flexion
k of its knee (the relative angle between its segments; k >= 0 puts the
knee ahead of the line, SPEC section 1). The absolute link angles (every
leg link measured towards the hip, the torso away from it:
``model.link_names``) map to q through ``model.angle_map`` (a = T q).
"""

from __future__ import annotations

import math

import numpy as np

from ..model.interface import HybridBipedModel

__all__ = ["posture", "leg_line_length", "leg_segment_angles"]


def _structure(model: HybridBipedModel):
    """(angle map T (n, n), link names, leg lengths foot -> hip) of the model."""
    return np.asarray(model.angle_map, dtype=float), tuple(model.link_names), tuple(float(x) for x in model.leg_lengths)


def leg_segment_angles(lengths, line_angle: float, flexion: float) -> list[float]:
    """Absolute angles (towards the hip) of a leg's segments, foot first, for a foot -> hip line angle and a knee
    flexion.

    One segment: the line itself. Two: the exact triangle (l1 e(a1) + l2 e(a1 + k) is
    along the line). More: the flexion spread evenly over the joints, the
    offset from the line computed from the sum of the segments.

    Parameters
    ----------
    lengths : sequence of float
        The segments' lengths (m), foot first.
    line_angle : float
        Angle of the foot -> hip line from +x (rad).
    flexion : float
        Knee flexion (rad).

    Returns
    -------
    list of float
        One absolute angle per segment (rad).
    """
    lengths = list(lengths)
    m = len(lengths)
    if m == 1:
        return [line_angle]
    rel = [0.0] + [flexion / (m - 1)] * (m - 1)
    cum = np.cumsum(rel)
    x = sum(l * math.cos(c) for l, c in zip(lengths, cum))
    y = sum(l * math.sin(c) for l, c in zip(lengths, cum))
    a1 = line_angle - math.atan2(y, x)
    return [a1 + c for c in cum]


def leg_line_length(model: HybridBipedModel, flexion: float) -> float:
    """Foot-hip distance (m) of a leg with knee flexion ``flexion`` (rad).

    Parameters
    ----------
    model : HybridBipedModel
        The robot (its leg segments' lengths).
    flexion : float
        Knee flexion (rad), spread evenly over the leg's joints.

    Returns
    -------
    float
    """
    _, _, lengths = _structure(model)
    m = len(lengths)
    rel = [0.0] + [flexion / (m - 1)] * (m - 1) if m > 1 else [0.0]
    cum = np.cumsum(rel)
    return float(
        math.hypot(
            sum(l * math.cos(c) for l, c in zip(lengths, cum)), sum(l * math.sin(c) for l, c in zip(lengths, cum))
        )
    )


def posture(
    model: HybridBipedModel,
    theta_stance: float,
    theta_swing: float,
    flexion_stance: float,
    flexion_swing: float,
    torso: float,
) -> np.ndarray:
    """q (n,) of the posture: the legs' foot -> hip line angles, knee flexions and the torso's absolute angle (rad).

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    theta_stance, theta_swing : float
        Foot -> hip line angles of the stance and swing legs (rad, from +x).
    flexion_stance, flexion_swing : float
        Knee flexions (rad).
    torso : float
        Absolute angle of the torso links (rad).

    Returns
    -------
    (n,) array
    """
    T, names, lengths = _structure(model)
    m = len(lengths)
    a = np.zeros(len(names))
    st = leg_segment_angles(lengths, theta_stance, flexion_stance)
    sw = leg_segment_angles(lengths, theta_swing, flexion_swing)
    # link_names: the stance leg foot -> hip, the torso links, the swing leg hip -> foot
    a[:m] = st
    a[len(names) - m :] = sw[::-1]
    a[m : len(names) - m] = torso
    return np.linalg.solve(T, a)
