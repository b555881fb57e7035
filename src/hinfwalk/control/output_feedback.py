"""H-infinity output feedback from joint positions only (Theorems 1 and 4), and PD + Luenberger (89)-(92).

Synthesis (:func:`design_output_feedback`)
------------------------------------------
1. The state feedback of Theorem 3 on the transverse linearization (Gamma*^s, (64), (57)).
2. The 10-state error system (76) linearized along the nominal period (79)-(85)
   (:func:`hinfwalk.transverse.error_system.linearize_error_system`), rho3 = 100.
3. P_eps from (16) with the jump (23) on it, and Z_eps from (17) forward,
   coupled through A_eps = A + gamma^-2 B1 B1^T P_eps, with the jump (24) in its
   Z^-1 form (SPEC section 5). Conditions C1-C4 are checked and reported by name.

Controller (:class:`HinfOutputFeedback`)
----------------------------------------
The observer state is the estimate x^ = (q^, dq^) of the plant's state (the
estimate xi of (21) is x^ - x*), reset through the impact map at impacts
(xi+ = Delta(xi-), (84), i.e. x^+ = mu(x^-)). Between samples it integrates

    dx^/dt = F(x^, Gamma) + Z C2^T (y - q^) + gamma^-2 g1 g1^T P_eps xi          (21)

where F is the model's swing dynamics driven by the applied torque
Gamma = Gamma*^s(x^) + u, u = -g2(x^)^T P_eps xi (22), (75); y = q + w_y is the
only measurement (no velocity is ever read). theta' and theta'' come from the estimate.

Reference indexing: the nominal state x* and the gains P_eps, Z_eps are taken
at the phase index s(theta^) (the nominal time at which theta*(t) equals the
estimated phase), not at the time since the last impact. A disturbance that
speeds the robot up (or slows it down) then does not desynchronize the
reference: the error xi stays transverse to the orbit instead of growing
with the accumulated time shift. ``reference="time"`` selects the time since
the last detected impact instead, for comparison.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._casadi import spd_solve
from ..gait.gait import Gait
from ..model.channels import parse_channels
from ..model.interface import HybridBipedModel
from ..riccati import PeriodicRiccatiSolution
from ..transverse.error_system import (
    ErrorLinearization,
    blended_error_jump,
    linearize_error_system,
    zero_dynamics_projection,
)
from .config import DEFAULT_EPS, DEFAULT_GAMMA, DEFAULT_GRID, DEFAULT_RHO, DEFAULT_RHO3, DEFAULT_SIGMA_Y
from .disturbance_observer import IMPACT_CHANNEL, DisturbanceModel, augmented_filter_system, check_detectability
from .observer import ConstantSchedule, ObserverBasedController, TableSchedule
from .state_feedback import (
    HinfStateFeedback,
    StateFeedbackDesign,
    check_jump,
    check_terminal,
    design_state_feedback,
    steady_jump_weight,
)

__all__ = [
    "OutputFeedbackDesign",
    "design_output_feedback",
    "HinfOutputFeedback",
    "PDLuenberger",
    "HinfLaw",
    "SpeedYield",
    "make_speed_yield",
    "PDLaw",
    "pd_luenberger_gains",
    "DesignConditionError",
    "gamma_min_output_feedback",
    "OutputFeedbackGammaSearch",
    "error_input",
]


def _sigma_y(sigma_y, n: int) -> np.ndarray:
    """sigma_y as n positive finite values (a scalar is repeated)."""
    try:
        sig = np.broadcast_to(np.asarray(sigma_y, dtype=float), (n,)).copy()
    except ValueError as exc:
        raise ValueError(f"sigma_y must be a scalar or one value per measured position ({n}); got {sigma_y!r}") from exc
    if not np.all(np.isfinite(sig)) or np.any(sig <= 0):
        raise ValueError(f"sigma_y must be > 0 (a scalar or one value per joint); got {sigma_y!r}")
    return sig


class DesignConditionError(RuntimeError):
    """A condition C1-C4 of Theorem 1 fails; ``conditions`` holds the full report."""

    def __init__(self, message: str, conditions: dict):
        super().__init__(message)
        self.conditions = conditions


@dataclass(frozen=True)
class OutputFeedbackDesign:
    """Everything the output-feedback synthesis produced.

    Attributes
    ----------
    state_feedback : StateFeedbackDesign
        The transverse design of Theorem 3 (Gamma*^s).
    error : ErrorLinearization
        The 10-state error system (79)-(85).
    P, Z : PeriodicRiccatiSolution
        Solutions of (16) and (17) on the error system.
    gamma, eps, rho3 : float
        Attenuation level, epsilon of (16), (17) and the weight of (77).
    sigma_y : ndarray (n,)
        Scale (rad) of the measurement disturbance of each joint: y = x1 + diag(sigma_y) w_y.
    sigma_c : float
        Scale (N m) of the generalized-force disturbance w_c in (16), (17): B1 -> sigma_c B1.
    conditions : dict
        C1-C4 by name: ``{"C1": {"ok": bool, ...}, ...}``.
    meta : dict
        What else the synthesis reports: ``terminal``, and ``detectability``
        (:func:`~hinfwalk.control.disturbance_observer.check_detectability`) with a disturbance model,
        ``channels`` and ``channel_spec`` with physical channels.
    jump : str
        ``"impact"`` or ``"blended"``: the jump of the control equation (16)
        (the filter equation (17) always takes the impact map's).
    disturbance : DisturbanceModel or None
        The disturbance the filter estimates (k states), or None (the paper's filter).
    """

    state_feedback: StateFeedbackDesign
    error: ErrorLinearization
    P: PeriodicRiccatiSolution
    Z: PeriodicRiccatiSolution
    gamma: float
    eps: float
    rho3: float
    sigma_y: np.ndarray
    conditions: dict
    sigma_c: float = 1.0
    meta: dict = field(default_factory=dict)
    jump: str = "impact"
    disturbance: DisturbanceModel | None = None

    @property
    def n_disturbance(self) -> int:
        """Number of disturbance states of the observer (0 without a disturbance model)."""
        return 0 if self.disturbance is None else self.disturbance.size

    def tables(self):
        """P(t) (N, 2n, 2n), L(t) = Z C2^T (N, 2n + k, n) and K(t) = B2^T P (N, n_u, 2n) on the error grid.

        RABBIT: n = 5, n_u = 4; k disturbance states (0 without a disturbance model).
        Computed once and kept with the design (read-only arrays), so that a stored design builds its
        controller without evaluating the Riccati splines again.
        """
        cached = self.__dict__.get("_tables")
        if cached is None:
            cached = self._compute_tables()
            for a in cached:
                a.setflags(write=False)
            object.__setattr__(self, "_tables", cached)  # frozen dataclass: a cache, not a field
        return cached

    def _compute_tables(self):
        t = np.array(self.error.t, dtype=float)
        P = np.array([self.P.P_at(tk) for tk in t])
        Z = np.array([self.Z.P_at(tk) for tk in t])
        sig = np.asarray(self.sigma_y, dtype=float)
        C2 = np.hstack([self.error.C2, np.zeros((self.error.C2.shape[0], self.n_disturbance))])
        L = Z @ C2.T / sig**2  # Z (C2/sigma)^T applied to (y - q^)/sigma, per channel
        K = np.einsum("kji,kjl->kil", self.error.B2, P)
        return t, P, L, K


def check_conditions(
    err: ErrorLinearization,
    P: PeriodicRiccatiSolution,
    Z: PeriodicRiccatiSolution,
    gamma: float,
    omega_norm: float = 1.0,
    jump_P: np.ndarray | None = None,
    jump_Z: np.ndarray | None = None,
) -> dict:
    """Conditions C1-C4 of Theorem 1 with their figures.

    C1: P_eps bounded, symmetric positive definite (min eigenvalue > 0).
    C2: Z_eps bounded, symmetric positive definite.
    C3: ||omega|| <= gamma sqrt(2)/2 (omega = I, (85)).
    C4: V decreases through the impact, P(T-) - J^T P(0+) J >= 0 (23), and W
        does, Z(T-)^-1 - J^T Z(0+)^-1 J >= 0 ((20), (24) with Z^-1).
        ``jump_P`` replaces J in the first (the blended jump of an
        impact-aware reference), ``jump_Z`` in the second (the augmented
        jump of a disturbance-estimating observer).
    """
    J = err.jump
    JP = J if jump_P is None else np.asarray(jump_P, dtype=float)
    JZ = J if jump_Z is None else np.asarray(jump_Z, dtype=float)
    PT, P0 = P.P[-1], P.P[0]
    ZT, Z0 = Z.P[-1], Z.P[0]
    c4_v = float(np.linalg.eigvalsh(PT - JP.T @ P0 @ JP).min())
    Zi_T, Zi_0 = np.linalg.inv(ZT), np.linalg.inv(Z0)
    M = Zi_T - JZ.T @ Zi_0 @ JZ
    c4_w = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    scale_v = max(1.0, float(np.abs(PT).max()))
    scale_w = max(1.0, float(np.abs(Zi_T).max()))
    out = {
        "C1": {
            "ok": bool(P.eigenvalues.min() > 0),
            "min_eigenvalue": float(P.eigenvalues.min()),
            "max_eigenvalue": float(P.eigenvalues.max()),
        },
        "C2": {
            "ok": bool(Z.eigenvalues.min() > 0),
            "min_eigenvalue": float(Z.eigenvalues.min()),
            "max_eigenvalue": float(Z.eigenvalues.max()),
        },
        "C3": {
            "ok": bool(omega_norm <= gamma * np.sqrt(2) / 2),
            "omega_norm": omega_norm,
            "bound": gamma * np.sqrt(2) / 2,
        },
        "C4": {
            "ok": bool(c4_v >= -1e-9 * scale_v and c4_w >= -1e-9 * scale_w),
            "V_margin": c4_v,
            "W_margin": c4_w,
        },
    }
    return out


def design_output_feedback(
    model: HybridBipedModel,
    gait: Gait,
    *,
    rho=DEFAULT_RHO,
    rho3: float = DEFAULT_RHO3,
    eps: float = DEFAULT_EPS,
    gamma: float = DEFAULT_GAMMA,
    sigma_y=DEFAULT_SIGMA_Y,
    sigma_c: float = 1.0,
    n: int = DEFAULT_GRID,
    state_feedback: StateFeedbackDesign | None = None,
    strict: bool = True,
    jump: str = "impact",
    terminal: str = "eps",
    disturbance: DisturbanceModel | None = None,
    channels=None,
) -> OutputFeedbackDesign:
    r"""The output-feedback synthesis of section 5.3.2 (defaults: rho3 = 100, eps = 0.001, gamma = 10000).

    ``sigma_y`` (a scalar, or one value per joint) is the unit in which the
    measurement disturbance w_y is counted: y = x1 + diag(sigma_y) w_y, i.e.
    the filter equation (17) is solved with diag(sigma_y)^-1 C2 so that (9)
    holds (k21 k21^T = I); it should match the sensors' noise (for q1 read
    from an IMU, its precision). The paper's formulation is
    sigma_y = 1 rad: the filter then trusts the model far more than the
    joint encoders, its error dynamics are slower than the step (frozen-time
    eigenvalues up to +4 1/s), and from the 5.4.1 start (plant 5 % off, observer
    on the nominal state) the estimation error has not decayed when the robot
    slips at t = 0.39 s. The default 1e-3 rad (a one-milliradian position
    sensor) gives an observer that converges within the first step; the
    observer gains grow like 1/sigma_y, so the sample time must stay below
    ~2/max|L| (use ``observer_substeps`` for long samples).

    ``sigma_c`` (N m) is the unit of the generalized-force disturbance w_c
    (model errors, unknown forces, impact-map errors show up there): B1 is
    scaled by it in (16) and (17). The paper's formulation is 1; a larger
    value tells the filter that the model is less trustworthy relative to the
    encoders, so its velocity estimate follows the measurements faster (with
    the persistent disturbances of section 5.4.6, sigma_c = 100 N m halves the
    velocity estimation error). ``sigma_c`` is limited by the sample time: the
    observer gains grow with it.

    ``jump="blended"`` designs for an impact-aware reference: (16) then
    takes the jump Pi J (:func:`hinfwalk.transverse.blended_error_jump`),
    and so does the transverse state feedback Gamma*^s (when it is designed
    here); the filter (17) keeps J, since the estimate is still reset
    through the impact map.

    ``channels`` (names with scales, :mod:`hinfwalk.model.channels`) puts the
    generalized-force disturbance of (80) on named physical channels, B1 =
    [0; D^-1 G diag(scales)] (one unit of w is the channel's scale in N or
    N m; ``sigma_c`` is then not used); the default is every generalized
    force in units of ``sigma_c`` (the paper's B1). The state feedback
    designed here takes the same channels.

    ``disturbance`` (a :class:`~hinfwalk.control.disturbance_observer.DisturbanceModel`)
    augments the filter with disturbance states (a hip force, a torso
    moment, ...): (17) is then solved on the augmented error system
    (:mod:`hinfwalk.control.disturbance_observer`), after its detectability
    is checked (``meta["detectability"]``), and Z, L cover 2n + k states.

    The pair solved on the error system (79)-(85), with the jumps (23), (24):

    .. math::

        -\dot P_\varepsilon = P_\varepsilon A + A^T P_\varepsilon + C_1^T C_1
            + P_\varepsilon \big[\gamma^{-2} B_1 B_1^T - B_2 B_2^T\big] P_\varepsilon + \varepsilon I, \qquad (16)

        \dot Z_\varepsilon = A_\varepsilon Z_\varepsilon + Z_\varepsilon A_\varepsilon^T + B_1 B_1^T
            + Z_\varepsilon \big[\gamma^{-2} P_\varepsilon B_2 B_2^T P_\varepsilon - C_2^T C_2\big] Z_\varepsilon
            + \varepsilon I, \quad A_\varepsilon = A + \gamma^{-2} B_1 B_1^T P_\varepsilon. \qquad (17)

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    gait : Gait
        The orbit to stabilize.
    rho : (float, float, float)
        Output weights (rho0, rho1, rho2) of (73) for the transverse state feedback Gamma*^s.
    rho3 : float
        Weight of (77).
    eps : float
        Epsilon of (16), (17).
    gamma : float
        Attenuation level.
    sigma_y : float or (n,) array_like
        Unit (rad) of the measurement disturbance w_y (above).
    sigma_c : float
        Unit (N m) of the generalized-force disturbance w_c (above), > 0.
    n : int
        Grid points of the linearizations along the period.
    state_feedback : StateFeedbackDesign, optional
        The transverse design Gamma*^s to use; default: designed here with ``rho``, ``eps``, ``gamma``, ``jump``,
        ``terminal`` and ``channels``.
    strict : bool
        Raise if a condition C1-C4 fails (otherwise the design reports it in ``conditions``).
    jump : {"impact", "blended"}
        Jump condition of (16) (above).
    terminal : {"eps", "steady"}
        Jump weight of (16): eps I, or also the mid-step cost of what the blend discards
        (:func:`~hinfwalk.control.state_feedback.steady_jump_weight`).
    disturbance : DisturbanceModel, optional
        Disturbance states of the filter (above).
    channels : dict or list, optional
        Physical disturbance channels with their scales (above); None: every generalized force.

    Returns
    -------
    OutputFeedbackDesign

    Raises
    ------
    ValueError
        If ``sigma_c`` is not a finite number > 0, or ``jump``/``terminal`` is not one of the above.
    DesignConditionError
        If ``strict`` and a condition C1-C4 fails (the report names which).
    DetectabilityError
        If the disturbance model has a combination of channels the joint
        positions cannot see (the message names it).
    RiccatiError
        If (16) or (17) has no bounded positive definite periodic solution.
    """
    jump = check_jump(jump)
    terminal = check_terminal(terminal)
    if not (isinstance(sigma_c, (int, float)) and np.isfinite(sigma_c) and sigma_c > 0):
        raise ValueError(f"sigma_c must be a finite number > 0 (N m); got {sigma_c!r}")
    sf = (
        state_feedback
        if state_feedback is not None
        else design_state_feedback(
            model, gait, rho=rho, eps=eps, gamma=gamma, n=n, jump=jump, terminal=terminal, channels=channels
        )
    )
    sig = _sigma_y(sigma_y, model.n)
    err = linearize_error_system(model, gait, rho3=rho3, n=n)
    jump_P = err.jump if jump == "impact" else blended_error_jump(err, gait)

    B1 = (err.t, error_input(err, model, sigma_c, channels))
    from ..riccati import solve_periodic_filter_riccati, solve_periodic_riccati  # on first use (see state_feedback)

    def solve(W=None):
        return solve_periodic_riccati(
            err.sampled("A"), B1, err.sampled("B2"), err.C1, err.period, jump_P, gamma, eps, jump_weight=W
        )

    if terminal == "steady":
        # what the blend discards of the pre-impact error: off the zero-dynamics surface at theta-
        discard = np.eye(2 * model.n) - zero_dynamics_projection(gait, gait.theta_minus, gait.dtheta_minus)
        P = steady_jump_weight(solve, discard, eps)
    else:
        P = solve()
    meta = {"terminal": terminal}
    if disturbance is None:
        Z = solve_periodic_filter_riccati(
            err.sampled("A"), B1, err.sampled("B2"), err.C2 / sig[:, None], P, err.period, err.jump, gamma, eps
        )
        jump_Z = None
    else:
        meta["detectability"] = check_detectability(model, disturbance, err.x_star[:, : model.n])
        aug = augmented_filter_system(err, model, disturbance, B1=B1[1])
        jump_Z = aug["jump"]
        W = eps * np.eye(len(jump_Z)) + aug["jump_weight"]
        Z = solve_periodic_filter_riccati(
            (err.t, aug["A"]),
            (err.t, aug["B1"]),
            (err.t, aug["B2"]),
            aug["C2"] / sig[:, None],
            P,
            err.period,
            jump_Z,
            gamma,
            eps,
            jump_weight=W,
        )
    cond = check_conditions(err, P, Z, gamma, jump_P=jump_P, jump_Z=jump_Z)
    failed = [k for k, v in cond.items() if not v["ok"]]
    if failed and strict:
        raise DesignConditionError(
            f"output-feedback design fails condition(s) {', '.join(failed)}: {[cond[k] for k in failed]}", cond
        )
    if channels is not None:
        ch = parse_channels(model, channels)
        meta["channels"] = ch.describe()
        meta["channel_spec"] = dict(zip(ch.names, ch.scales))
    design = OutputFeedbackDesign(
        state_feedback=sf,
        error=err,
        P=P,
        Z=Z,
        gamma=float(gamma),
        eps=float(eps),
        rho3=float(rho3),
        sigma_y=sig,
        sigma_c=float(sigma_c),
        conditions=cond,
        jump=jump,
        meta=meta,
        disturbance=disturbance,
    )
    design.tables()  # kept with the design (and in the design store)
    return design


def error_input(err: ErrorLinearization, model: HybridBipedModel, sigma_c: float = 1.0, channels=None) -> np.ndarray:
    """B1 (N, 2n, n + k) of the error system for w = [w_y; w_c]: w_c as every generalized force in units of ``sigma_c``
    (the paper's), or on physical channels.

    The first n columns (w_y, which enters the measurement only) are zero either way.

    Parameters
    ----------
    err : ErrorLinearization
        The error system (79)-(85) (its B1 of (80), one column per generalized force).
    model : HybridBipedModel
        The robot.
    sigma_c : float
        Unit (N m) of w_c when ``channels`` is None.
    channels : dict or list, optional
        Physical channels with their scales (:func:`hinfwalk.model.channels.parse_channels`); None: every
        generalized force (k = n).

    Returns
    -------
    (N, 2n, n + k) array
    """
    if channels is None:
        return err.B1 * float(sigma_c)
    n = model.n
    ch = parse_channels(model, channels)
    out = np.zeros((len(err.t), 2 * n, n + ch.size))
    out[:, :, n:] = ch.input_matrix(err.B1[:, :, n:], model, err.x_star[:, :n])
    return out


#: Parameters and returns of an observer law's call (:data:`~hinfwalk.control.observer.Law`).
_LAW_CALL_DOC = """
        Parameters
        ----------
        xh : CasADi (2n,) or (2n + k,)
            The estimate (q^, dq^[, d^]) (rad, rad/s).
        gains : dict
            The schedule's gains at the estimate.
        offset : (c, c', c'') or None
            The impact-aware correction of the reference.
        x_star : CasADi (2n,)
            The nominal state the error xi = x^ - x* is measured from.
        w_hat : CasADi (n,), optional
            The estimated generalized disturbance force (N m) the linearization compensates.

        Returns
        -------
        tau_cmd : CasADi (n_u,)
            The command (N m), before shaping.
        worst : CasADi (n,)
            The observer's worst-case term (zero for a law without one).
        """


@dataclass(frozen=True, eq=False)
class HinfLaw:
    r"""Theorem 4's law at the estimate: :math:`\Gamma = \Gamma^{*s}(\hat x) + u`, :math:`u = -g_2^T P_\varepsilon \xi`.

    .. math::

        u = -g_2(\hat x)^T P_\varepsilon \xi = -B^T D^{-1} (P_\varepsilon \xi)_2, \qquad (22), (75)

        w^\star = \gamma^{-2} g_1 g_1^T P_\varepsilon \xi = \gamma^{-2} D^{-1} D^{-1} (P_\varepsilon \xi)_2,

    with :math:`g_2 = [0; D^{-1} B]`, :math:`g_1 = [0\ 0; 0\ D^{-1}]` (only the velocity rows of
    :math:`P_\varepsilon`, the schedule's ``"P"``, are needed; D is symmetric). The estimated generalized
    disturbance force ``w_hat`` is compensated by the input-output linearization of :math:`\Gamma^{*s}`.

    Attributes
    ----------
    model : HybridBipedModel
        The controller's model (D, B).
    transverse : callable
        :math:`\Gamma^{*s}`, the transverse state feedback of Theorem 3:
        ``transverse(q, dq, gain=, offset=, w=) -> (tau, x_perp, v)`` (:meth:`HinfStateFeedback.law`).
    gamma : float
        The design's attenuation level.
    """

    model: HybridBipedModel
    transverse: Callable
    gamma: float

    def __call__(self, xh, gains, offset, x_star, w_hat=None):
        m = self.model
        n = m.n
        q, dq = xh[:n], xh[n:]
        tau_s, _, _ = self.transverse(q, dq, gain=gains["K_sf"], offset=offset, w=w_hat)
        xi = xh - x_star
        Pxi2 = gains["P"] @ xi
        D = m.casadi.D(q)
        Dinv_Pxi2 = spd_solve(D, Pxi2)
        u = -ca.vertcat(*[Dinv_Pxi2[int(i)] for i in m.actuated])
        worst = spd_solve(D, Dinv_Pxi2) / self.gamma**2
        return tau_s + u, worst

    __call__.__doc__ = "(torque command (n_u,), worst-case disturbance (n,)) at the estimate ``xh``.\n" + _LAW_CALL_DOC


@dataclass(frozen=True, eq=False)
class PDLaw:
    r"""PD + Luenberger (89)-(92): :math:`\Gamma = \Gamma^{*s}(\hat x;\ v = K_\perp x_\perp) - K \xi`.

    No worst-case term (the observer is the plain Luenberger one).

    Attributes
    ----------
    model : HybridBipedModel
    transverse : callable
        :math:`\Gamma^{*s}` as for :class:`HinfLaw`, with the constant gain ``K_perp``.
    """

    model: HybridBipedModel
    transverse: Callable

    def __call__(self, xh, gains, offset, x_star, w_hat=None):
        n = self.model.n
        q, dq = xh[:n], xh[n:]
        tau_s, _, _ = self.transverse(q, dq, gain=gains["K_perp"], offset=offset, w=w_hat)
        return tau_s - gains["K"] @ (xh - x_star), ca.DM.zeros(n)

    __call__.__doc__ = "(torque command (n_u,), zero worst-case term (n,)) at the estimate ``xh``.\n" + _LAW_CALL_DOC


@dataclass(frozen=True, eq=False)
class SpeedYield:
    r"""The speed loop of :math:`\Gamma^{*s}` yields to an estimated persistent disturbance that feeds the walk
    energy (configured by :class:`~hinfwalk.control.config.SpeedYieldConfig`).

    .. math::

        k_I^{\mathrm{eff}} = \alpha\, k_I(t) + (1 - \alpha)\, \bar k_I, \qquad
        \alpha = \Big(1 + \sum_j \big(\hat d_j^{+} / s_j\big)^2\Big)^{-1},

    with :math:`k_I` the speed column of the transverse gain, :math:`\bar k_I` its mean over the period,
    :math:`\hat d_j` the estimated forward hip force (:math:`\hat d^{+} = \max(\hat d, 0)`: a backward force
    keeps the whole loop) or impact-map error and :math:`s_j` its scale.

    Why: under a persistent forward hip force or a more elastic impact the robot walks on a faster orbit. The
    time-varying speed gain, designed for small deviations from the nominal orbit, holds the speed by bending
    the joints off the virtual constraints over the step, and that tilts the touchdown impulse out of the
    friction cone (at 48 N: 6.5 rad/s of velocity off the constraints at touchdown against 2.2 for PD +
    Luenberger; ARCHITECTURE.md has the measurements). Its mean keeps the loop's average action; on the orbit,
    and on slopes (where the estimate stays near zero), the law is the design's.

    Attributes
    ----------
    indices : tuple of int
        Entries of the disturbance estimate that enter.
    scales : tuple of float
        Their scales (N for a force, a fraction for the impact map).
    forward_only : tuple of bool
        Per entry: only positive values enter (a force's forward part).
    mean_gain : (n_u,) array
        :math:`\bar k_I`, the mean of the speed column of the transverse gain over the period.
    """

    indices: tuple
    scales: tuple
    forward_only: tuple
    mean_gain: np.ndarray

    def factor(self, d_hat):
        """alpha at the disturbance estimate.

        Parameters
        ----------
        d_hat : CasADi (k,)
            The disturbance estimate.

        Returns
        -------
        CasADi scalar in (0, 1]
        """
        total = 0
        for i, s, fwd in zip(self.indices, self.scales, self.forward_only):
            d = ca.fmax(d_hat[i], 0) if fwd else d_hat[i]
            total = total + (d / s) ** 2
        return 1.0 / (1.0 + total)

    def gain(self, gain, d_hat):
        """The transverse gain with the yielded speed column.

        Parameters
        ----------
        gain : CasADi (n_u, 2 n_u + 1)
            The schedule's transverse gain (speed column first).
        d_hat : CasADi (k,)
            The disturbance estimate.

        Returns
        -------
        CasADi (n_u, 2 n_u + 1)
        """
        a = self.factor(d_hat)
        return ca.horzcat(a * gain[:, 0] + (1 - a) * ca.DM(self.mean_gain), gain[:, 1:])


def _period_mean(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time average of a table over its grid (trapezoidal rule): the constant gains of PD + Luenberger and the speed
    yield's mean speed gain."""
    return np.trapezoid(values, t, axis=0) / (t[-1] - t[0])


def make_speed_yield(scales: dict, disturbance, model, sf) -> SpeedYield:
    """The :class:`SpeedYield` of channel scales ``scales`` for an observer with ``disturbance``.

    Parameters
    ----------
    scales : dict of str to float
        Channel (``hip_force_x`` or ``impact_map``) -> scale.
    disturbance : DisturbanceModel
        The observer's disturbance model (it must estimate every channel of ``scales``).
    model : HybridBipedModel
        The robot (the order of the estimated force channels).
    sf : StateFeedbackDesign
        The transverse design (its gain table, speed column first).

    Returns
    -------
    SpeedYield

    Raises
    ------
    ValueError
        If a channel of ``scales`` is not estimated.
    """
    channels = disturbance.channel_set(model)
    names = list(channels.names) if channels is not None else []
    if disturbance.estimates_impact:
        names.append(IMPACT_CHANNEL)
    idx, sc, fwd = [], [], []
    for name, s in scales.items():
        if name not in names:
            raise ValueError(f"speed_yield.{name}: the disturbance observer does not estimate it (it has {names})")
        idx.append(names.index(name))
        sc.append(float(s))
        fwd.append(name != IMPACT_CHANNEL)
    return SpeedYield(tuple(idx), tuple(sc), tuple(fwd), _period_mean(sf.gain, sf.gain_t)[:, 0])


class HinfOutputFeedback(ObserverBasedController):
    """Theorem 4: the H-infinity observer (21), u = -g2^T P xi (22), Gamma = Gamma*^s(x^) + u (75).

    The observer of :class:`~hinfwalk.control.observer.ObserverBasedController`
    with the gains P_eps (velocity rows), L = Z C2^T / sigma_y^2 and the
    transverse gain K(s) tabulated along the period and looked up at the
    estimated phase (``reference="phase"``) or at the time since the impact
    (``reference="time"``), and the law :class:`HinfLaw`.

    Parameters
    ----------
    model, gait : the plant and the orbit.
    design : OutputFeedbackDesign
        From :func:`design_output_feedback`.
    reference : {"phase", "time", "surface", "surface_floor"}
        How x*, P_eps and Z_eps are indexed (module docstring and
        :class:`~hinfwalk.control.observer.ObserverBasedController`). Default "phase".
    initial_estimate : array (2n,), optional
        The observer's initial (q^, dq^); default the orbit's start-of-step state.
    observer_substeps : int
        RK4 substeps per sample for the observer (default 1).
    torque_limit, blend, contact
        Saturation, impact-aware reference, contact-aware torque.
    speed_yield : dict, optional
        Channel -> scale of :class:`SpeedYield` (needs a disturbance model estimating those channels); None:
        the design's gain at every estimate.
    """

    name = "hinf_output_feedback"

    def __init__(self, model, gait, design: OutputFeedbackDesign, *, reference: str = "phase", speed_yield=None, **kw):
        t, P, L, K = design.tables()
        sf = design.state_feedback
        n = model.n
        K_sf = np.stack(
            [
                np.interp(t, sf.gain_t, sf.gain[:, i, j])
                for i in range(sf.gain.shape[1])
                for j in range(sf.gain.shape[2])
            ],
            axis=1,
        ).reshape(len(t), *sf.gain.shape[1:])
        # only (P xi)_2 is ever used: the velocity rows of P
        kind = "time" if reference == "time" else "phase"
        schedule = TableSchedule(
            gait, t, {"P": P[:, n:, :], "L": L, "K_sf": K_sf}, kind=kind, name=f"{self.name}_gains"
        )
        self.design = design
        self.transverse = HinfStateFeedback(model, gait, sf)
        law = HinfLaw(model, self.transverse.law, float(design.gamma))
        if speed_yield and design.disturbance is None:
            raise ValueError("speed_yield: needs a disturbance-estimating observer (the design has none)")
        self.speed_yield = make_speed_yield(speed_yield, design.disturbance, model, sf) if speed_yield else None
        super().__init__(
            model, gait, schedule, law, reference=reference, name=self.name, disturbance=design.disturbance, **kw
        )

    def _gains(self, xh, tau_since, dh):
        """The schedule's gains, the speed column yielded to the disturbance estimate (:class:`SpeedYield`)."""
        gains = super()._gains(xh, tau_since, dh)
        if self.speed_yield is None or dh is None:
            return gains
        return {**gains, "K_sf": self.speed_yield.gain(gains["K_sf"], dh)}


def pd_luenberger_gains(design: OutputFeedbackDesign) -> dict:
    r"""Constant gains (91), (92) and K_perp: averages of the H-infinity gains over one step.

    An undisturbed H-infinity run started on the orbit traverses the nominal
    period exactly, so the averages over its first step are the time averages
    of the gains along the nominal period (trapezoidal rule on the design grid):

    .. math::

        L = \frac{1}{t_1} \int_0^{t_1} Z_\varepsilon(t) C_2^T(t)\, dt, \qquad (91)

        K = \frac{1}{t_1} \int_0^{t_1} B_2^T(t) P_\varepsilon(t)\, dt, \qquad (92)

    and K_perp the average of the transverse gain the same way.

    Parameters
    ----------
    design : OutputFeedbackDesign
        The H-infinity output-feedback design whose gains are averaged.

    Returns
    -------
    dict
        ``L`` (2n + k, n), ``K`` (n_u, 2n), ``K_perp`` (n_u, 2n - 1) and ``period`` (s, the t_1 of the average).
    """
    t, P, L, K = design.tables()
    sf = design.state_feedback
    T = t[-1] - t[0]
    return {
        "L": _period_mean(L, t),
        "K": _period_mean(K, t),
        "K_perp": -_period_mean(sf.gain, sf.gain_t),
        "period": T,
    }


class PDLuenberger(ObserverBasedController):
    r"""PD + Luenberger (89)-(92): the same observer with constant gains L, K and K_perp.

    u = -K xi (90); the observer (89) is dx^/dt = F(x^, Gamma) + L (y - q^);
    the transverse control of (64) is v = K_perp x_perp with constant K_perp:

    .. math::

        \dot\xi = f(\xi, t) - g_2(\xi, t) K \xi + L \big[y - h_2(\xi, t)\big], \quad
        \xi^+ = \Delta(\xi^-, t_i), \qquad (89)

        u = -K \xi. \qquad (90)

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    gait : Gait
        The orbit.
    design : OutputFeedbackDesign
        The H-infinity design the gains come from (and its transverse design and disturbance model).
    gains : dict, optional
        ``L``, ``K`` and ``K_perp`` (:func:`pd_luenberger_gains`); default: computed from ``design``.
    reference : {"phase", "time", "surface", "surface_floor"}
        How the nominal state is taken (:class:`~hinfwalk.control.observer.ObserverBasedController`).
    **kw
        The other options of :class:`~hinfwalk.control.observer.ObserverBasedController`.
    """

    name = "pd_luenberger"

    def __init__(
        self, model, gait, design: OutputFeedbackDesign, gains: dict | None = None, *, reference: str = "phase", **kw
    ):
        self.gains = gains if gains is not None else pd_luenberger_gains(design)
        schedule = ConstantSchedule(
            {"L": self.gains["L"], "K": self.gains["K"], "K_perp": -np.asarray(self.gains["K_perp"])}
        )
        self.design = design
        self.transverse = HinfStateFeedback(model, gait, design.state_feedback)
        super().__init__(
            model,
            gait,
            schedule,
            PDLaw(model, self.transverse.law),
            reference=reference,
            name=self.name,
            disturbance=design.disturbance,
            **kw,
        )


@dataclass(frozen=True)
class OutputFeedbackGammaSearch:
    """Result of :func:`gamma_min_output_feedback`.

    Attributes
    ----------
    gamma_min : float
        Smallest gamma found for which (16) and (17) both have bounded
        positive definite periodic solutions and C1-C4 hold.
    gamma_infeasible : float or None
        Largest gamma found without (within ``rtol`` of ``gamma_min``).
    rtol : float
        Relative resolution of the bisection.
    history : list of (gamma, feasible, reason)
        Every gamma tried, in order.
    """

    gamma_min: float
    gamma_infeasible: float | None
    rtol: float
    history: list = field(repr=False)


def gamma_min_output_feedback(
    model: HybridBipedModel,
    gait: Gait,
    *,
    rho3: float = DEFAULT_RHO3,
    eps: float = DEFAULT_EPS,
    sigma_y=DEFAULT_SIGMA_Y,
    sigma_c: float = 1.0,
    n: int = DEFAULT_GRID,
    jump: str = "impact",
    rtol: float = 1e-2,
    gamma_high: float = 1e4,
    error: ErrorLinearization | None = None,
    channels=None,
) -> OutputFeedbackGammaSearch:
    """gamma_min of the coupled pair (16), (17) on the 10-state error system, by bisection on log gamma.

    Feasible means: P from (16) and Z from (17) exist (bounded, positive
    definite, stabilizing) and the conditions C1-C4 of Theorem 1 hold. C3
    (||omega|| <= gamma sqrt(2)/2) alone already needs gamma >= sqrt(2).
    This is the output-feedback part only; the transverse state feedback
    Gamma*^s has its own gamma_min (:func:`~hinfwalk.control.state_feedback.gamma_min_state_feedback`).

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    gait : Gait
        The orbit.
    rho3, eps, sigma_y, sigma_c, n, jump
        As for :func:`design_output_feedback`.
    rtol : float
        Relative resolution of the bisection.
    gamma_high : float
        A feasible starting value (multiplied by 10 until feasible, up to 1e12).
    error : ErrorLinearization, optional
        A linearization to reuse (must have this ``rho3``).
    channels : optional
        Physical disturbance channels (as for :func:`design_output_feedback`):
        gamma_min in units of z per channel unit.

    Returns
    -------
    OutputFeedbackGammaSearch

    Raises
    ------
    RiccatiError
        If no gamma up to 1e12 is feasible.
    ValueError
        If ``jump`` is neither ``"impact"`` nor ``"blended"``.
    """
    from ..riccati import RiccatiError, solve_periodic_filter_riccati, solve_periodic_riccati

    jump = check_jump(jump)
    sig = _sigma_y(sigma_y, model.n)
    err = error if error is not None else linearize_error_system(model, gait, rho3=rho3, n=n)
    jump_P = err.jump if jump == "impact" else blended_error_jump(err, gait)
    args = (err.sampled("A"), (err.t, error_input(err, model, sigma_c, channels)), err.sampled("B2"))
    history = []

    def feasible(g: float) -> bool:
        try:
            P = solve_periodic_riccati(*args, err.C1, err.period, jump_P, g, eps)
            Z = solve_periodic_filter_riccati(*args, err.C2 / sig[:, None], P, err.period, err.jump, g, eps)
        except RiccatiError as exc:
            history.append((g, False, str(exc)))
            return False
        cond = check_conditions(err, P, Z, g, jump_P=jump_P)
        bad = [k for k, v in cond.items() if not v["ok"]]
        history.append((g, not bad, "ok" if not bad else f"fails {', '.join(bad)}"))
        return not bad

    hi = float(gamma_high)
    while not feasible(hi):
        if hi >= 1e12:
            raise RiccatiError("no_convergence", "no feasible gamma up to 1e12 for the output-feedback pair")
        hi *= 10.0
    lo = hi / 10.0
    while feasible(lo):
        hi = lo
        if lo < 1e-6:
            return OutputFeedbackGammaSearch(gamma_min=hi, gamma_infeasible=None, rtol=rtol, history=history)
        lo /= 10.0
    while hi / lo > 1.0 + rtol:
        mid = float(np.sqrt(hi * lo))
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return OutputFeedbackGammaSearch(gamma_min=hi, gamma_infeasible=lo, rtol=rtol, history=history)
