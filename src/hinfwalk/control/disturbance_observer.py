"""A disturbance-estimating H-infinity observer: the filter (17) on the error system augmented with disturbance states.

Why. The filter (17) of the paper has no model of a persistent disturbance:
under a constant force on the hip its estimate of the velocities settles with
a bias (0.14-0.17 rad/s on q1' for a 12 N forward force on RABBIT), and the
control law and the contact-aware torque act on that bias. A disturbance that
persists is a state of the plant's environment; estimating it removes the bias.

Model. The observer assumes a disturbance d (k,) in physical units on named
channels (:mod:`hinfwalk.model.channels`: a hip force in N, a torso moment in
N m, ...), entering the swing dynamics as a generalized force G(q) d and
varying slowly (a random walk of intensity ``rate``, or a first-order process
with ``time_constant``):

.. math::

    D(q)\\ddot q + H(q, \\dot q) = B\\Gamma + G(q)\\, d, \\qquad
    \\dot d = -d / \\tau_d + \\mathrm{diag}(r)\\, w_d .

Linearized along the orbit, the error system (79)-(85) becomes, with
x_a = (x1, x2, d) (2n + k states),

.. math::

    A_a = \\begin{bmatrix} A & \\begin{bmatrix} 0 \\\\ D^{-1} G \\end{bmatrix} \\\\
          0 & -I/\\tau_d \\end{bmatrix}, \\quad
    B_{1,a} = \\begin{bmatrix} B_1 & 0 \\\\ 0 & \\mathrm{diag}(r) \\end{bmatrix}, \\quad
    C_{2,a} = [C_2 \\; 0], \\quad
    J_a = \\begin{bmatrix} J & 0 \\\\ 0 & J_d \\end{bmatrix},

and the filter Riccati equation (17) with its jump (24) (Z^-1 form) is solved
for Z_a ((2n + k) x (2n + k)) by the same periodic solver, coupled to the
control solution P of (16) on the leading 2n states (the disturbance states
carry no control cost: the control cannot move them). The observer gain is
L_a = Z_a C_{2,a}^T diag(sigma_y)^-2.

At an impact (a design choice, ``at_impact``): ``"keep"`` (default) maps the
estimate through the channels' impact map J_d (a world-frame hip force and a
torso moment are the same after the impact, a joint's torque error stays with
its joint), so a persistent force is not re-learned every step; ``"reset"``
sets J_d = 0 (each step starts from no disturbance).

An error of the impact map itself (w_d of (2): the post-impact velocities
scaled by 1 + kappa, a restitution the model gets wrong) is the channel
``impact_map``: a state kappa with no flow dynamics that enters only at the
impact,

.. math::

    \\dot q^+ = (1 + \\kappa)\\, \\mu_{\\dot q}(x^-), \\qquad \\kappa^+ = \\kappa^-,

i.e. the column E = (0, \\dot q^{*+}) of the augmented jump, with a random walk
of ``rate`` (a fraction per impact) added to the jump weight:
Z_{kappa kappa}(0+) = Z_{kappa kappa}(T-) + rate^2. The filter learns kappa from the
innovations after each impact (its covariance with the velocities is created
by the jump), so a persistent restitution error is not re-learned every step.

Detectability. The disturbance states are seen only through q'' = D^-1 G d: a
combination v of channels with D(q*)^-1 G(q*) v = 0 along the whole orbit
never moves the measured positions, and with tau_d = inf it never decays
either, so the augmented pair is not detectable. :func:`check_detectability`
tests this on the grid (the smallest singular value of the stacked, column-
normalized D^-1 G along the orbit) and names the invisible combination.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.channels import ChannelError, DisturbanceChannels, parse_channels
from ..model.interface import HybridBipedModel

__all__ = [
    "DisturbanceModel",
    "DetectabilityError",
    "IMPACT_CHANNEL",
    "augmented_filter_system",
    "check_detectability",
    "channel_matrix_along",
]


#: The channel name of an impact-map (restitution) error.
IMPACT_CHANNEL = "impact_map"


class DetectabilityError(ValueError):
    """The augmented pair (A_a, C_2,a) is not detectable: some disturbance combination is invisible."""


@dataclass(frozen=True)
class DisturbanceModel:
    """What a disturbance-estimating observer assumes (module docstring).

    Attributes
    ----------
    channels : tuple of str
        Channel names (:func:`hinfwalk.model.channels.channel_names`), and
        optionally ``"impact_map"`` (module docstring).
    rates : tuple of float
        Random-walk intensity of each channel (unit / sqrt(s), unit = N or
        N m; for ``impact_map`` a fraction per impact): how fast the observer
        lets the estimate move. Larger: faster and noisier.
    time_constant : float
        tau_d (s) of the first-order disturbance process; ``inf`` (default):
        a random walk (the estimate of a constant force does not decay).
    at_impact : {"keep", "reset"}
        What the estimate does at an impact (module docstring).
    """

    channels: tuple
    rates: tuple
    time_constant: float = math.inf
    at_impact: str = "keep"

    def __post_init__(self):
        if len(self.channels) != len(self.rates) or not self.channels:
            raise ValueError(
                f"disturbance observer: one rate per channel is needed; got {len(self.channels)} channels and "
                f"{len(self.rates)} rates"
            )
        for nm, r in zip(self.channels, self.rates):
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0:
                raise ValueError(
                    f"disturbance observer: the rate of channel {nm!r} must be a finite number > 0 (unit/sqrt(s)); got "
                    f"{r!r}"
                )
        tc = self.time_constant
        if isinstance(tc, bool) or not isinstance(tc, (int, float)) or not tc > 0 or tc != tc:
            raise ValueError(f"disturbance observer: time_constant must be > 0 s (inf: a random walk); got {tc!r}")
        if self.at_impact not in ("keep", "reset"):
            raise ValueError(f"disturbance observer: at_impact must be 'keep' or 'reset'; got {self.at_impact!r}")
        if self.channels.count(IMPACT_CHANNEL) > 1 or (
            IMPACT_CHANNEL in self.channels and self.channels[-1] != IMPACT_CHANNEL
        ):
            raise ValueError(
                f"disturbance observer: {IMPACT_CHANNEL!r} may appear once, as the last channel; got {self.channels}"
            )

    @property
    def size(self) -> int:
        """Number of disturbance states k (force channels, then the impact-map state if any)."""
        return len(self.channels)

    @property
    def estimates_impact(self) -> bool:
        """True if the impact-map error kappa is a state (the last one)."""
        return IMPACT_CHANNEL in self.channels

    @property
    def force_channels(self) -> tuple:
        """The channels that are forces, moments or torques (all but ``impact_map``)."""
        return tuple(c for c in self.channels if c != IMPACT_CHANNEL)

    @property
    def force_rates(self) -> tuple:
        """The rates of the force channels (every channel but ``impact_map``), in order."""
        return tuple(r for c, r in zip(self.channels, self.rates) if c != IMPACT_CHANNEL)

    def channel_set(self, model: HybridBipedModel) -> DisturbanceChannels | None:
        """The force channels in physical units (scale 1), validated for ``model`` (None if there are none).

        Parameters
        ----------
        model : HybridBipedModel
            The robot the channels act on.

        Returns
        -------
        DisturbanceChannels or None

        Raises
        ------
        ChannelError
            If a channel is not one of ``model``'s.
        """
        names = list(self.force_channels)
        return parse_channels(model, names) if names else None

    def impact_map(self, model: HybridBipedModel) -> np.ndarray:
        """J_d (k, k): the estimate just after an impact from the one just before.

        Zero with ``at_impact = "reset"``; otherwise the identity but for the force channels' block, their
        impact map (:meth:`hinfwalk.model.channels.DisturbanceChannels.impact_map`).

        Parameters
        ----------
        model : HybridBipedModel
            The robot (its impact relabeling).

        Returns
        -------
        (k, k) array
        """
        k = self.size
        if self.at_impact == "reset":
            return np.zeros((k, k))
        out = np.eye(k)
        chans = self.channel_set(model)
        if chans is not None:
            kf = chans.size
            out[:kf, :kf] = chans.impact_map(model)
        return out

    def key(self) -> tuple:
        """A hashable summary (design caches)."""
        return (tuple(self.channels), tuple(float(r) for r in self.rates), float(self.time_constant), self.at_impact)

    def as_dict(self) -> dict:
        """Plain data (lists and floats) of the four fields, as JSON and the design store keep them."""
        return {
            "channels": list(self.channels),
            "rates": [float(r) for r in self.rates],
            "time_constant": float(self.time_constant),
            "at_impact": self.at_impact,
        }


def channel_matrix_along(
    model: HybridBipedModel, channels: DisturbanceChannels, q_star: np.ndarray, *, inverse_inertia: bool = True
) -> np.ndarray:
    """D(q*)^-1 G(q*) (or G(q*) alone) at each row of ``q_star`` (N, n): an array (N, n, k).

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    channels : DisturbanceChannels
        The k channels (columns of G).
    q_star : (N, n) array
        Configurations (rad), one per row.
    inverse_inertia : bool
        True: D(q*)^-1 G(q*) (the channels' effect on the accelerations); False: G(q*).

    Returns
    -------
    (N, n, k) array
    """
    return channels.along(model, q_star, inverse_inertia=inverse_inertia)


def check_detectability(
    model: HybridBipedModel, dist: DisturbanceModel, q_star: np.ndarray, *, tol: float = 1e-8
) -> dict:
    """Whether every disturbance combination moves the measured positions somewhere along the orbit.

    The stacked matrix [M(t_1); ...; M(t_N)], M = D(q*)^-1 G(q*) with each
    column scaled to unit norm, has a null vector v exactly when the
    combination v of channels is invisible to y = q along the whole orbit.

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    dist : DisturbanceModel
        The disturbance the observer assumes.
    q_star : (N, n) array
        Configurations along the orbit (rad), one per row.
    tol : float
        Smallest margin that counts as detectable.

    Returns
    -------
    dict
        ``margin`` (sigma_min / sigma_max of the stacked matrix, in [0, 1]),
        ``weakest`` (the least visible combination: channel -> coefficient),
        ``detectable`` (bool), ``channels`` (the force channels' names).

    Raises
    ------
    DetectabilityError
        If a channel is not one of ``model``'s, or the margin is below ``tol`` and the disturbance does not decay
        (``time_constant = inf``), naming the invisible combination.
    """
    try:
        chans = dist.channel_set(model)
    except ChannelError as exc:
        raise DetectabilityError(str(exc)) from None
    if chans is None:  # only the impact-map state: seen through the post-impact velocities, which the positions show
        return {"margin": 1.0, "weakest": {}, "detectable": True, "channels": []}
    M = channel_matrix_along(model, chans, q_star)
    S = M.reshape(-1, chans.size)
    norms = np.linalg.norm(S, axis=0)
    if np.any(norms == 0):
        bad = [nm for nm, v in zip(chans.names, norms) if v == 0]
        margin, weakest = 0.0, {nm: 1.0 for nm in bad}
    else:
        _, sv, vt = np.linalg.svd(S / norms, full_matrices=False)
        margin = float(sv[-1] / sv[0]) if chans.size > 1 else 1.0
        v = vt[-1] / norms
        v = v / np.abs(v).max()
        weakest = {nm: float(c) for nm, c in zip(chans.names, v) if abs(c) > 1e-6}
    detectable = margin >= tol or math.isfinite(dist.time_constant)
    report = {"margin": margin, "weakest": weakest, "detectable": bool(detectable), "channels": list(chans.names)}
    if not detectable:
        combo = " + ".join(f"{c:+.3g} {nm}" for nm, c in weakest.items())
        why = (
            f"more channels ({chans.size}) than measured positions ({model.n})"
            if chans.size > model.n
            else "their generalized forces are parallel along the orbit"
        )
        raise DetectabilityError(
            f"disturbance observer: the combination {combo} is not seen by the joint positions ({why}; "
            f"observability margin {margin:.2e} < {tol:g}) and does not decay (time_constant = inf): "
            "drop one of these channels or give a finite time_constant"
        )
    return report


def augmented_filter_system(
    err, model: HybridBipedModel, dist: DisturbanceModel, sigma_c: float = 1.0, B1: np.ndarray | None = None
):
    """The matrices of (17) on the augmented error system (module docstring).

    Parameters
    ----------
    err : ErrorLinearization
        The 2n-state error system (79)-(85).
    model : HybridBipedModel
    dist : DisturbanceModel
    sigma_c : float
        Unit of the error system's own disturbance (B1 is scaled by it when ``B1`` is not given).
    B1 : ndarray (N, 2n, m), optional
        The error system's disturbance input as the design uses it (e.g. on
        physical channels); default ``err.B1 * sigma_c``.

    Returns
    -------
    dict with ``A`` (N, 2n+k, 2n+k), ``B1`` (N, 2n+k, m), ``B2`` (N, 2n+k, n_u),
    ``C2`` (n, 2n+k) (unscaled by sigma_y), ``jump`` (2n+k, 2n+k), ``t``, ``M`` (N, n, k),
    the channel matrix D^-1 G along the orbit.
    """
    n, k = model.n, dist.size
    N = len(err.t)
    q_star = err.x_star[:, :n]
    chans = dist.channel_set(model)
    kf = 0 if chans is None else chans.size
    M = channel_matrix_along(model, chans, q_star) if chans is not None else np.zeros((N, n, 0))
    A = np.zeros((N, 2 * n + k, 2 * n + k))
    A[:, : 2 * n, : 2 * n] = err.A
    A[:, n : 2 * n, 2 * n : 2 * n + kf] = M
    if math.isfinite(dist.time_constant) and kf:
        A[:, 2 * n : 2 * n + kf, 2 * n : 2 * n + kf] = -np.eye(kf) / dist.time_constant
    B1x = err.B1 * float(sigma_c) if B1 is None else np.asarray(B1, dtype=float)
    mx = B1x.shape[2]
    B1 = np.zeros((N, 2 * n + k, mx + kf))
    B1[:, : 2 * n, :mx] = B1x
    B1[:, 2 * n : 2 * n + kf, mx:] = np.diag(np.asarray(dist.force_rates, dtype=float))
    B2 = np.zeros((N, 2 * n + k, err.B2.shape[2]))
    B2[:, : 2 * n] = err.B2
    C2 = np.hstack([err.C2, np.zeros((n, k))])
    J = np.zeros((2 * n + k, 2 * n + k))
    J[: 2 * n, : 2 * n] = err.jump
    J[2 * n :, 2 * n :] = dist.impact_map(model)
    W = np.zeros((2 * n + k, 2 * n + k))  # added to eps I in the jump weight of (17)
    if dist.estimates_impact:
        J[n : 2 * n, -1] = err.x_star[0, n:]  # d dq+ / d kappa = dq*(0+)
        W[-1, -1] = float(dist.rates[-1]) ** 2
    return {"t": err.t, "A": A, "B1": B1, "B2": B2, "C2": C2, "jump": J, "jump_weight": W, "M": M}
