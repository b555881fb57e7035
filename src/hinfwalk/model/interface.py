"""The hybrid-model interface every later stage reads its sizes and conventions from.

A planar biped with point feet, in the stance-leg labels of SPEC section 1
generalized: ``q`` (n,) is the absolute angle of the stance foot's link
followed by relative joint angles; ``n_u`` joints are actuated
(generalized force ``B @ torque``); the phase variable is linear,
``theta = phase_row @ q``; an impact swaps the legs' roles,
``q+ = relabel @ q-`` (and the velocities likewise, after the impact map),
and the motors' held torques map as ``torque+ = torque_relabel @ torque-``.

Stages after the model never write a robot's dimension or a formula of one
robot: they read them here. :class:`HybridBipedModel` is the abstract
interface; :class:`hinfwalk.model.PlanarBiped` is the implementation (any
planar kinematic tree with a torso and two identical legs, from a robot
description).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["HybridBipedModel"]


class HybridBipedModel(ABC):
    """What a stage may ask of a biped model (sizes, conventions, named points, functions).

    Attributes
    ----------
    name : str
        Robot name (``"rabbit"``).
    n : int
        Number of generalized coordinates (5 for RABBIT).
    n_u : int
        Number of actuated joints (4 for RABBIT).
    B : ndarray (n, n_u)
        Input matrix: the generalized force of the joint torques is ``B @ torque``.
    phase_row : ndarray (n,)
        theta = phase_row @ q (RABBIT: [1, 1/2, 0, 0, 0]).
    relabel : ndarray (n, n)
        q+ = relabel @ q- at an impact.
    torque_relabel : ndarray (n_u, n_u)
        A torque held across an impact in the new labels (the motors keep
        pushing the same physical joints).
    actuated : ndarray (n_u,) of int
        Indices of the actuated coordinates (the rows of B that are not zero).
    unactuated : int
        Index of the unactuated coordinate (0).
    point_names : tuple of str
        Columns of ``casadi.points`` / keys of :meth:`points`; always contains
        ``"stance_foot"``, ``"swing_foot"`` and ``"hip"``.
    fall_points : tuple of str
        Points other than the feet that must stay above the ground (RABBIT:
        the knees and the top of the torso).
    coordinate_labels, torque_labels : tuple of str
        Human-readable labels of q and of the torques (figures, tables).
    leg_length : float
        Hip height standing upright (m): the scale of "the hip dropped".
    angle_map : ndarray (n, n)
        The absolute link angles a = angle_map @ q (leg links measured
        towards the hip, torso links away from it), in the order of
        ``link_names``: the stance leg foot -> hip, the torso, the swing leg
        hip -> foot.
    leg_lengths : tuple of float
        Lengths (m) of a leg's segments, foot first.
    total_mass, gravity, friction_coefficient : float
    torque_limit : float or None
        The motors' torque limit (N m) from the description, if given
        (RABBIT: 150).
    scuffing : {"fall", "ignored"}
        What the swing foot touching the ground at x <= ``strike_min_x``
        (x from the stance foot) is. "fall" (RABBIT): a strike there ends
        the run ("swing foot struck the ground behind the stance foot", as
        today). "ignored" (the three-link biped's straight legs): there the
        swing foot may cross and stay below the ground, which is neither an
        impact nor a fall ("did not lift off" included); the impact is the
        swing foot coming down through the ground at x > strike_min_x, and a
        swing foot below the ground at x > strike_min_x is a fall.
    strike_min_x : float
        m (>= 0): a swing-foot strike counts as the impact only at
        x > strike_min_x (RABBIT: 0.0; three-link: 0.2).
    description : RobotDescription
        The robot description the model was built from (``digest`` its SHA-256).
    casadi : object
        CasADi functions (callable with symbols) of the same names as the
        NumPy methods: ``D``, ``C``, ``G``, ``H``, ``forward_dynamics``,
        ``points``, ``point_velocities``, ``swing_foot``, ``impact``,
        ``ground_reaction``, ``hip_jacobian_e``, ``energy``,
        ``extended_inertia``, ``swing_foot_jacobian_e`` (sizes n, n_u, n + 2).
    """

    name: str
    n: int
    n_u: int
    casadi: object
    point_names: tuple
    fall_points: tuple
    coordinate_labels: tuple
    torque_labels: tuple
    scuffing: str
    strike_min_x: float

    @property
    @abstractmethod
    def B(self) -> np.ndarray:
        """Input matrix (n, n_u): the generalized force of the joint torques is ``B @ torque``."""

    @property
    @abstractmethod
    def phase_row(self) -> np.ndarray:
        """Row c (n,) of the phase theta = c q (RABBIT: [1, 1/2, 0, 0, 0], (59))."""

    @property
    @abstractmethod
    def relabel(self) -> np.ndarray:
        """Relabeling R (n, n) at an impact: q+ = R q- (the legs swap roles)."""

    @property
    @abstractmethod
    def torque_relabel(self) -> np.ndarray:
        """(n_u, n_u): a torque held across an impact in the new labels (the motors push the same joints)."""

    @property
    def actuated(self) -> np.ndarray:
        """Indices of the actuated coordinates."""
        return np.flatnonzero(np.any(self.B != 0, axis=1))

    @property
    def unactuated(self) -> int:
        """Index of the unactuated coordinate."""
        rest = np.flatnonzero(~np.any(self.B != 0, axis=1))  # not np.setdiff1d: it imports numpy.ma (10 ms)
        return int(rest[0])

    @property
    def n_e(self) -> int:
        """Number of extended coordinates (q, x_st, y_st)."""
        return self.n + 2

    def phase(self, q) -> np.ndarray | float:
        """theta = phase_row @ q for one state (n,) or a batch (N, n).

        Parameters
        ----------
        q : (n,) or (N, n) array_like
            Configuration (rad).

        Returns
        -------
        float or (N,) array
            (rad).
        """
        return np.asarray(q, dtype=float) @ self.phase_row

    @abstractmethod
    def D(self, q) -> np.ndarray:
        """Inertia matrix D(q) (n, n), kg m^2.

        Parameters
        ----------
        q : (n,) array_like
            Configuration (rad).

        Returns
        -------
        (n, n) array
        """

    @abstractmethod
    def H(self, q, dq) -> np.ndarray:
        """Bias H(q, dq) = C(q, dq) dq + G(q) (n,), N m.

        Parameters
        ----------
        q, dq : (n,) array_like
            Configuration (rad) and velocity (rad/s).

        Returns
        -------
        (n,) array
        """

    @abstractmethod
    def forward_dynamics(self, q, dq, torque=None, w=None) -> np.ndarray:
        """Accelerations ddq = D^-1 (B torque + w - H) (n,), rad/s^2.

        Parameters
        ----------
        q, dq : (n,) array_like
            State (rad, rad/s).
        torque : (n_u,) array_like, optional
            Joint torques (N m); zero by default.
        w : (n,) array_like, optional
            Generalized disturbance w_c of (1); zero by default.

        Returns
        -------
        (n,) array
        """

    @abstractmethod
    def points(self, q) -> dict:
        """Named points (m), stance foot at the origin.

        Parameters
        ----------
        q : (n,) array_like
            Configuration (rad).

        Returns
        -------
        dict of str to (2,) array
            One entry per name of :attr:`point_names`.
        """

    @abstractmethod
    def impact(self, q, dq):
        """Rigid impact of the swing foot with relabeling (SPEC section 2).

        Parameters
        ----------
        q, dq : (n,) array_like
            Pre-impact state (the swing foot on the ground).

        Returns
        -------
        ImpactResult
            The relabeled post-impact state, the ground impulse and the new swing foot's velocity.
        """

    @abstractmethod
    def ground_reaction(self, q, dq, ddq, w_ext_e=None) -> np.ndarray:
        """Ground force (F_x, F_y) (N) on the stance foot during the swing phase.

        Parameters
        ----------
        q, dq, ddq : (n,) array_like
            State and accelerations (the stance foot pinned).
        w_ext_e : (n + 2,) array_like, optional
            External generalized force in the extended coordinates (q, x_st, y_st).

        Returns
        -------
        (2,) array
        """
