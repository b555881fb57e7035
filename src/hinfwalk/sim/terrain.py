"""Terrain: the ground the swing foot lands on, step by step.

The swing foot of step k lands on the line through the stance foot with the
virtual slope alpha_k (rad, positive uphill) (SPEC section 3, item 7; Dai and
Tedrake 2013): the footholds lie on a polyline, so that in the stance frame the
ground is y = tan(alpha_k) x ahead of the stance foot and y = tan(alpha_{k-1}) x
behind it (where the previous stance foot, now the swing foot, stood). Each
foothold is a level patch at that height ("floor height variation", section
5.4.3): ground forces and impulses are checked against the vertical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .._validation import check_range

__all__ = ["Terrain", "FlatGround", "SlopeSequence"]


class Terrain:
    """Flat ground by default; subclasses give a slope per step."""

    def slope(self, step: int) -> float:
        """Virtual slope (rad) ahead of the stance foot during step ``step`` (0-based).

        Parameters
        ----------
        step : int
            Step index (0 before the first impact).

        Returns
        -------
        float
            0 for flat ground.
        """
        return 0.0


class FlatGround(Terrain):
    """Level ground everywhere."""


class SlopeSequence(Terrain):
    """Virtual slopes given per step, in degrees; flat after the list ends (or repeated).

    Parameters
    ----------
    slopes_deg : sequence of float
        Slope of steps 0, 1, 2, ... in degrees, each in [-30, 30].
    repeat : bool
        Cycle through the list forever instead of returning to flat ground.
    """

    def __init__(self, slopes_deg: Sequence[float], repeat: bool = False):
        self.slopes_deg = [check_range(s, f"slopes_deg[{i}]", -30.0, 30.0) for i, s in enumerate(slopes_deg)]
        self.repeat = bool(repeat)

    def slope(self, step: int) -> float:
        """The step's slope from the list (in rad), 0 past its end unless ``repeat``.

        Parameters
        ----------
        step : int
            Step index (0 before the first impact).

        Returns
        -------
        float
        """
        if not self.slopes_deg:
            return 0.0
        if self.repeat:
            return math.radians(self.slopes_deg[step % len(self.slopes_deg)])
        return math.radians(self.slopes_deg[step]) if step < len(self.slopes_deg) else 0.0
