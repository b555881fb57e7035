"""Physical parameters of a planar five-link biped (torso, two femurs, two tibias).

The RABBIT values are those fixed by ``SPEC.md`` section 2 (Chevallereau et
al. 2003). Parameters are validated on construction: a negative mass or a
centre of mass outside its link is an error that names the field.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "BipedParameters",
    "rabbit_parameters",
    "RELABEL",
    "INPUT_MATRIX",
    "POINT_NAMES",
    "ANGLE_MAP",
    "PHASE_WEIGHTS",
]


class BipedParameters(BaseModel):
    """Masses (kg), lengths (m), inertias about the centre of mass (kg m^2).

    Centre-of-mass positions are distances along the link: the torso's and
    the femur's from the hip, the tibia's from the knee (as in SPEC section 2).
    The reflected rotor inertia ``rotor_inertia * gear_ratio**2`` is added to
    the diagonal of the inertia matrix for each actuated joint when
    ``use_rotor_inertia`` is true.

    Attributes
    ----------
    torso_mass, femur_mass, tibia_mass : float
        Link masses (kg), > 0.
    torso_length, femur_length, tibia_length : float
        Link lengths (m), > 0 (the torso's from the hip to the head).
    torso_inertia, femur_inertia, tibia_inertia : float
        Inertias about the link's centre of mass (kg m^2), >= 0.
    torso_com, femur_com, tibia_com : float
        Centre-of-mass distances along the link (m): the torso's above the hip, the femur's from the hip, the
        tibia's from the knee.
    rotor_inertia : float
        Motor rotor inertia (kg m^2), >= 0.
    gear_ratio : float
        Motor to joint, > 0.
    use_rotor_inertia : bool
        Add the reflected rotor inertia to D.
    gravity : float
        m/s^2, > 0.
    friction_coefficient : float
        Ground Coulomb coefficient, for feasibility checks, > 0.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    torso_mass: float = Field(12.0, gt=0, description="kg")
    torso_length: float = Field(0.625, gt=0, description="m, hip to head")
    torso_inertia: float = Field(1.33, ge=0, description="kg m^2 about the CoM")
    torso_com: float = Field(0.24, ge=0, description="m above the hip, along the torso")
    femur_mass: float = Field(6.8, gt=0, description="kg")
    femur_length: float = Field(0.4, gt=0, description="m")
    femur_inertia: float = Field(0.47, ge=0, description="kg m^2 about the CoM")
    femur_com: float = Field(0.11, ge=0, description="m from the hip")
    tibia_mass: float = Field(3.2, gt=0, description="kg")
    tibia_length: float = Field(0.4, gt=0, description="m")
    tibia_inertia: float = Field(0.20, ge=0, description="kg m^2 about the CoM")
    tibia_com: float = Field(0.24, ge=0, description="m from the knee")
    rotor_inertia: float = Field(3.32e-4, ge=0, description="kg m^2, motor rotor")
    gear_ratio: float = Field(50.0, gt=0, description="motor to joint")
    use_rotor_inertia: bool = Field(True, description="add the reflected rotor inertia to D")
    gravity: float = Field(9.81, gt=0, description="m/s^2")
    friction_coefficient: float = Field(0.6, gt=0, description="ground Coulomb coefficient, for feasibility checks")

    @model_validator(mode="after")
    def _com_inside_links(self) -> "BipedParameters":
        for link in ("torso", "femur", "tibia"):
            com, length = getattr(self, f"{link}_com"), getattr(self, f"{link}_length")
            if com > length:
                raise ValueError(f"{link}_com must be in [0, {link}_length = {length}]; got {com}")
        return self

    @property
    def reflected_rotor_inertia(self) -> float:
        """Rotor inertia seen at the joint, ``rotor_inertia * gear_ratio**2`` (0 if switched off)."""
        return self.rotor_inertia * self.gear_ratio**2 if self.use_rotor_inertia else 0.0

    @property
    def total_mass(self) -> float:
        """Total mass (kg)."""
        return self.torso_mass + 2 * self.femur_mass + 2 * self.tibia_mass

    @property
    def leg_length(self) -> float:
        """Femur plus tibia (m)."""
        return self.femur_length + self.tibia_length

    def as_dict(self) -> dict:
        """Plain dictionary of every field."""
        return self.model_dump()


def rabbit_parameters(rotor_inertia: bool = True) -> BipedParameters:
    """RABBIT's parameters (SPEC section 2); ``rotor_inertia=False`` drops the reflected rotor inertia.

    Parameters
    ----------
    rotor_inertia : bool
        Include the reflected rotor inertia in D.

    Returns
    -------
    BipedParameters
    """
    return BipedParameters(use_rotor_inertia=rotor_inertia)


# ---- RABBIT's conventions as constants (backward compatibility; every stage reads them from the model) ----
#: RABBIT's impact relabeling q+ = R q- (SPEC section 1): the swing leg becomes the stance leg.
RELABEL = np.array(
    [
        [1, 1, 1, -1, -1],
        [0, 0, 0, 0, 1],
        [0, 0, 0, 1, 0],
        [0, 0, 1, 0, 0],
        [0, 1, 0, 0, 0],
    ],
    dtype=float,
)

#: RABBIT's B = [0; I4]: the four joints q2..q5 are actuated, q1 is not.
INPUT_MATRIX = np.vstack([np.zeros((1, 4)), np.eye(4)])

#: RABBIT's named points, in the order of ``model.casadi.points``' columns.
POINT_NAMES = ("stance_foot", "stance_knee", "hip", "torso_top", "swing_knee", "swing_foot")

#: RABBIT's absolute angles a = ANGLE_MAP @ q (stance tibia, stance femur, torso, swing femur, swing tibia).
ANGLE_MAP = np.array(
    [
        [1, 0, 0, 0, 0],
        [1, 1, 0, 0, 0],
        [1, 1, 1, 0, 0],
        [1, 1, 1, -1, 0],
        [1, 1, 1, -1, -1],
    ],
    dtype=float,
)

#: RABBIT's theta = q1 + q2 / 2 (59): the phase row of results saved before runs recorded theirs.
PHASE_WEIGHTS = np.array([1.0, 0.5, 0.0, 0.0, 0.0])
