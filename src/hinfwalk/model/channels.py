"""Physical disturbance channels: named columns of the disturbance input, in physical units.

The paper's disturbance w_c of (1) is a generalized force (one N m entry per
generalized coordinate). A robot meets disturbances that have a physical
meaning instead: a force on the hip (N), a moment on the torso (N m), a torque
error on one joint (N m), a moment at the stance foot (N m). Each is a column
of extended generalized forces g_k(q) (n + 2, the extended coordinates
q_e = (q, x_st, y_st) of SPEC section 2), so that a disturbance d (k,) in
physical units enters the swing dynamics and the ground reaction as

.. math::

    D(q)\\ddot q + H(q, \\dot q) = B\\Gamma + G(q)\\, d, \\qquad
    w_{e} = G_e(q)\\, d, \\quad G = (G_e)_{1..n}

where the last two rows of G_e (the net force on the stance foot's balance)
are the hip force itself for the hip channels and zero for the internal
moments and torques.

Channels (``CHANNELS``):

* ``hip_force_x``, ``hip_force_y`` (N): a world-frame force on the hip,
  g = J_hip,e(q)^T e_x (or e_y);
* ``torso_moment`` (N m): a pure moment on the torso (the root link),
  g = (d a_torso / d q_e)^T;
* ``ankle_moment`` (N m): a moment between the ground and the stance foot's
  link (the unactuated direction), g = e_1;
* ``torque:<joint>`` (N m): a torque error on one actuated joint, a column
  of B (``<joint>`` is a torque label with ``_`` for spaces, e.g.
  ``torque:stance_knee``);
* ``generalized:<i>`` (N m): the i-th generalized force of the paper's w_c
  (``generalized`` alone: all n of them, the paper's B1).

At an impact the legs swap roles. What a channel's value becomes
(:meth:`DisturbanceChannels.impact_map`) is physical: a world-frame hip force
or a moment on the torso is the same after the impact (identity); a moment at
the stance foot is taken to persist at the new stance foot (identity); a joint
torque error stays with its physical joint (the torque relabeling, as a held
motor torque does); a generalized force of the stance labels keeps its label
(identity).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .interface import HybridBipedModel

__all__ = ["CHANNELS", "DisturbanceChannels", "channel_names", "parse_channels", "ChannelError"]

#: Channel kinds: name -> (unit, description). ``torque:`` and ``generalized:`` are families.
CHANNELS = {
    "hip_force_x": ("N", "horizontal force on the hip (world frame, +x forward)"),
    "hip_force_y": ("N", "vertical force on the hip (world frame, +y up)"),
    "torso_moment": ("N m", "pure moment on the torso (counter-clockwise)"),
    "ankle_moment": ("N m", "moment between the ground and the stance foot's link (the unactuated direction)"),
    "torque:<joint>": ("N m", "torque error on one actuated joint (torque label, spaces as _)"),
    "generalized:<i>": ("N m", "the i-th generalized force of w_c in (1), i = 1..n ('generalized': all n)"),
}


class ChannelError(ValueError):
    """A channel name or weight that does not fit the robot."""


def _torso_link(model: HybridBipedModel) -> str:
    return next(lk.name for lk in model.description.links if lk.parent is None)


def _joint_key(label: str) -> str:
    return label.strip().replace(" ", "_")


def channel_names(model: HybridBipedModel) -> list[str]:
    """Every channel name ``model`` admits (``torque:`` per actuated joint, ``generalized:`` per coordinate).

    Parameters
    ----------
    model : HybridBipedModel
        The robot.

    Returns
    -------
    list of str
    """
    out = ["hip_force_x", "hip_force_y", "torso_moment", "ankle_moment"]
    out += [f"torque:{_joint_key(lb)}" for lb in model.torque_labels]
    out += [f"generalized:{i + 1}" for i in range(model.n)]
    return out


def parse_channels(model: HybridBipedModel, spec) -> "DisturbanceChannels":
    """Channels from a mapping name -> scale (or a sequence of names, scale 1), validated for ``model``.

    ``generalized`` (without an index) expands to all n generalized forces.

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    spec : dict of str to float, sequence of str, or DisturbanceChannels
        The channels (a :class:`DisturbanceChannels` is returned as it is).

    Returns
    -------
    DisturbanceChannels

    Raises
    ------
    ChannelError
        Naming an unknown channel (and listing the known ones), a repeated
        channel, a scale that is not a finite number > 0, or no channel at all.
    """
    if isinstance(spec, DisturbanceChannels):
        return spec
    items = list(spec.items()) if isinstance(spec, dict) else [(name, 1.0) for name in spec]
    known = channel_names(model)
    names, scales = [], []
    for name, scale in items:
        if not isinstance(name, str):
            raise ChannelError(f"channel names must be strings; got {name!r}")
        expanded = [f"generalized:{i + 1}" for i in range(model.n)] if name == "generalized" else [name]
        for nm in expanded:
            if nm not in known:
                raise ChannelError(
                    f"unknown disturbance channel {nm!r} for robot {model.name!r}; known: {', '.join(known)}"
                )
            if nm in names:
                raise ChannelError(f"disturbance channel {nm!r} is given twice")
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not np.isfinite(scale) or scale <= 0:
                raise ChannelError(
                    f"the scale of disturbance channel {nm!r} must be a finite number > 0 (its unit: {_unit(nm)}); got "
                    f"{scale!r}"
                )
            names.append(nm)
            scales.append(float(scale))
    if not names:
        raise ChannelError("at least one disturbance channel is needed")
    return DisturbanceChannels(tuple(names), tuple(scales))


def _unit(name: str) -> str:
    return "N" if name.startswith("hip_force") else "N m"


@dataclass(frozen=True)
class DisturbanceChannels:
    """Named disturbance channels with a scale each (module docstring).

    Attributes
    ----------
    names : tuple of str
        Channel names (:func:`channel_names`).
    scales : tuple of float
        One unit of the design's disturbance w in channel k is ``scales[k]``
        physical units (N or N m): the columns of :meth:`generalized_force`
        are multiplied by it. 1 keeps the physical unit.
    """

    names: tuple
    scales: tuple

    @property
    def size(self) -> int:
        """Number of channels k."""
        return len(self.names)

    @property
    def units(self) -> tuple:
        """Physical unit of each channel ("N" or "N m")."""
        return tuple(_unit(nm) for nm in self.names)

    def columns_e(self, model: HybridBipedModel, q):
        """Extended generalized forces G_e(q) diag(scales) (n + 2, k), CasADi (q symbolic or numeric).

        Column k is the extended generalized force of one unit of channel k.

        Parameters
        ----------
        model : HybridBipedModel
            The robot.
        q : CasADi (n,) or (n,) array
            Configuration (rad).

        Returns
        -------
        CasADi (n + 2, k)
        """
        n, ne = model.n, model.n_e
        cols = []
        hip = None
        for name, scale in zip(self.names, self.scales):
            if name.startswith("hip_force"):
                if hip is None:
                    hip = model.casadi.hip_jacobian_e(q)  # (2, n + 2)
                col = hip[0 if name.endswith("_x") else 1, :].T
            elif name == "torso_moment":
                row = np.zeros(ne)
                row[:n] = np.asarray(model.angle_map, dtype=float)[list(model.link_names).index(_torso_link(model))]
                col = ca.DM(row)
            elif name == "ankle_moment":
                row = np.zeros(ne)
                row[int(model.unactuated)] = 1.0
                col = ca.DM(row)
            elif name.startswith("torque:"):
                j = [_joint_key(lb) for lb in model.torque_labels].index(name.split(":", 1)[1])
                row = np.zeros(ne)
                row[:n] = np.asarray(model.B, dtype=float)[:, j]
                col = ca.DM(row)
            else:  # generalized:i
                row = np.zeros(ne)
                row[int(name.split(":", 1)[1]) - 1] = 1.0
                col = ca.DM(row)
            cols.append(col * float(scale))
        return ca.horzcat(*cols)

    def generalized_force(self, model: HybridBipedModel, q):
        """G(q) diag(scales) (n, k): the swing-dynamics part of :meth:`columns_e`.

        Parameters
        ----------
        model : HybridBipedModel
            The robot.
        q : CasADi (n,) or (n,) array
            Configuration (rad).

        Returns
        -------
        CasADi (n, k)
        """
        return self.columns_e(model, q)[: model.n, :]

    def along(self, model: HybridBipedModel, q_star, *, inverse_inertia: bool = False) -> np.ndarray:
        """G(q) diag(scales) (or D(q)^-1 G(q) diag(scales)) at each row of ``q_star`` (N, n): an array (N, n, k).

        Parameters
        ----------
        model : HybridBipedModel
            The robot.
        q_star : (N, n) array
            Configurations (rad), one per row.
        inverse_inertia : bool
            True: D(q)^-1 G(q) diag(scales).

        Returns
        -------
        (N, n, k) array
        """
        q = ca.SX.sym("q", model.n)
        G = self.generalized_force(model, q)
        M = ca.solve(model.casadi.D(q), G) if inverse_inertia else G
        q_star = np.atleast_2d(np.asarray(q_star, dtype=float))
        out = np.array(ca.Function("channels_along", [q], [M]).map(len(q_star))(q_star.T))  # (n, k N)
        # map() concatenates the (n, k) results horizontally: column j k + c is column c of evaluation j
        return out.reshape(model.n, len(q_star), self.size).transpose(1, 0, 2)

    def input_matrix(self, B1_generalized: np.ndarray, model: HybridBipedModel, q_star) -> np.ndarray:
        """B1 (N, rows, k) of these channels from the B1 of every generalized force (N, rows, n) along ``q_star``.

        A linearization's input matrix for w_c (the paper's B1 of (69) or
        (80), one column per generalized force) times G(q*) diag(scales): the
        same system driven by the channels in their physical units.

        Parameters
        ----------
        B1_generalized : (N, rows, n) array
            The input matrix of every generalized force along the orbit.
        model : HybridBipedModel
            The robot.
        q_star : (N, n) array
            The configurations of the N grid points (rad).

        Returns
        -------
        (N, rows, k) array
        """
        return np.einsum("kij,kjl->kil", np.asarray(B1_generalized, dtype=float), self.along(model, q_star))

    def numeric(self, model: HybridBipedModel, q) -> np.ndarray:
        """:meth:`columns_e` at a numeric q (n,), as an array (n + 2, k).

        Parameters
        ----------
        model : HybridBipedModel
            The robot.
        q : (n,) array
            Configuration (rad).

        Returns
        -------
        (n + 2, k) array
        """
        qs = ca.SX.sym("q", model.n)
        fn = ca.Function("channels", [qs], [self.columns_e(model, qs)])
        return np.array(fn(np.asarray(q, dtype=float)))

    def impact_map(self, model: HybridBipedModel) -> np.ndarray:
        """(k, k): the channel values just after an impact from those just before (module docstring).

        Parameters
        ----------
        model : HybridBipedModel
            The robot (its torque relabeling).

        Returns
        -------
        (k, k) array

        Raises
        ------
        ChannelError
            If a joint-torque channel moves to a joint whose channel is not estimated.
        """
        k = self.size
        M = np.eye(k)
        labels = [_joint_key(lb) for lb in model.torque_labels]
        R = np.asarray(model.torque_relabel, dtype=float)
        idx = {nm: i for i, nm in enumerate(self.names)}
        for i, nm in enumerate(self.names):
            if nm.startswith("torque:"):
                M[i, i] = 0.0
                j = labels.index(nm.split(":", 1)[1])
                # torque+ = R torque-: the error on joint label j before lands on label jj after
                for jj in np.flatnonzero(R[:, j]):
                    other = f"torque:{labels[jj]}"
                    if other not in idx:
                        raise ChannelError(
                            f"channel {nm!r} moves to {other!r} at an impact (the legs swap): estimate both or neither"
                        )
                    M[idx[other], i] = R[jj, j] * self.scales[i] / self.scales[idx[other]]
        return M

    def describe(self) -> list[str]:
        """One 'name (scale unit)' string per channel."""
        return [f"{nm} ({s:g} {u})" for nm, s, u in zip(self.names, self.scales, self.units)]
