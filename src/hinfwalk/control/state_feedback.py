"""H-infinity state feedback for orbital stabilization (Theorem 3).

Gamma is the control transformation (64), implemented as the exact
input-output linearization of eta (so eta'' = v to round-off), with

    v = -B2(s(theta))^T P(s(theta)) x_perp                                   (57)

where P is the periodic solution of the Riccati equation (16) with the
impact condition (23) on the transverse linearization, and s(theta) is the
nominal time at which theta*(t) = theta (the phase index of Theorem 3).

Indexing by phase rather than by time since the impact keeps the gain
synchronized with the robot's actual progress along the step: a disturbance
that speeds the robot up moves s(theta) forward with it, and after an impact
the gain is at once the post-impact gain because theta is back near theta+.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..gait.blend import ImpactBlend
from ..gait.gait import Gait
from ..gait.outputs import io_linearization, outputs, phase_of
from ..model.channels import parse_channels
from ..model.interface import HybridBipedModel
from ..riccati import PeriodicRiccatiSolution
from ..transverse import TransverseLinearization, blended_jump, linearize
from .config import DEFAULT_EPS, DEFAULT_GAMMA, DEFAULT_GRID, DEFAULT_RHO
from .contact import CONTACT_DIAGNOSTICS, ContactLimits
from .reference import FullStateController
from .tables import grid_table, phase_table

__all__ = [
    "HinfStateFeedback",
    "StateFeedbackDesign",
    "design_state_feedback",
    "gamma_min_state_feedback",
    "steady_jump_weight",
    "transverse_input",
    "phase_table",
    "grid_table",
]


@dataclass(frozen=True)
class StateFeedbackDesign:
    """What the state-feedback synthesis produced.

    Attributes
    ----------
    linearization : TransverseLinearization
        The transverse linearization (68)-(73) the design is on.
    riccati : PeriodicRiccatiSolution
        P(t) on the linearization's grid (or denser).
    gamma, eps : float
        Attenuation level and epsilon of (16).
    jump : str
        ``"impact"`` (the jump F of (23)) or ``"blended"`` (Pi F: the design for
        an impact-aware reference, :func:`hinfwalk.transverse.blended_jump`).
    gain_t : ndarray (N,)
        Grid times of the gain table.
    gain : ndarray (N, n_u, 2 n_u + 1)
        K(t) = B2(t)^T P(t): v = -K(s(theta)) x_perp.
    meta : dict
        What else the synthesis reports: ``terminal``, and ``channels`` with physical channels.
    """

    linearization: TransverseLinearization
    riccati: PeriodicRiccatiSolution
    gamma: float
    eps: float
    gain_t: np.ndarray
    gain: np.ndarray
    meta: dict = field(default_factory=dict)
    jump: str = "impact"


def check_jump(jump: str) -> str:
    if jump not in ("impact", "blended"):
        raise ValueError(
            "jump must be 'impact' (the impact map's jump, (23)) or 'blended' (for an impact-aware reference); "
            f"got {jump!r}"
        )
    return jump


def check_terminal(terminal: str) -> str:
    if terminal not in ("eps", "steady"):
        raise ValueError(
            "terminal must be 'eps' (jump weight W = eps I, the paper's) or 'steady' (W "
            f"also charges what the blend discards at the mid-step cost); got {terminal!r}"
        )
    return terminal


def steady_jump_weight(solve, discard: np.ndarray, eps: float):
    """Solve with W = eps I, then again with W = eps I + D^T P(T/2) D (returns the second solution).

    With the blended jump Pi F the pre-impact cost of eta and eta' is zero
    (the blend discards them), so the eta gains fall to ~0 in the last tenth
    of the step and nothing steers the landing. Charging the discarded part
    D x = (I - Pi) x of the pre-impact state at the mid-step cost-to-go
    P(T/2) makes the end of the step look like its middle: the gains stay
    flat up to the impact (neither the paper's x9 rise nor a collapse).
    ``solve(W)`` returns a :class:`~hinfwalk.riccati.PeriodicRiccatiSolution`.

    Parameters
    ----------
    solve : callable
        ``solve(W) -> PeriodicRiccatiSolution``: (16) with the jump weight W.
    discard : (m, m) array
        D = I - Pi, what the blend discards of the pre-impact state.
    eps : float
        The epsilon of (16).

    Returns
    -------
    PeriodicRiccatiSolution
    """
    n = discard.shape[0]
    first = solve(eps * np.eye(n))
    Pm = first.P_at(0.5 * first.period)
    W = eps * np.eye(n) + discard.T @ Pm @ discard
    return solve(0.5 * (W + W.T))


def design_state_feedback(
    model: HybridBipedModel,
    gait: Gait,
    *,
    rho=DEFAULT_RHO,
    eps: float = DEFAULT_EPS,
    gamma: float = DEFAULT_GAMMA,
    n: int = DEFAULT_GRID,
    form: str = "exact",
    linearization: TransverseLinearization | None = None,
    jump: str = "impact",
    terminal: str = "eps",
    channels=None,
    **riccati_options,
) -> StateFeedbackDesign:
    r"""Solve (16) with (23) on the transverse linearization and tabulate K = B2^T P.

    .. math::

        -\dot P_\varepsilon = P_\varepsilon A + A^T P_\varepsilon + C_1^T C_1
            + P_\varepsilon \big[\gamma^{-2} B_1 B_1^T - B_2 B_2^T\big] P_\varepsilon + \varepsilon I, \qquad (16)

        x^T P_\varepsilon(T^-) x \ge (F x)^T P_\varepsilon(0^+) (F x). \qquad (23)

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    gait : Gait
        The orbit.
    rho : (rho0, rho1, rho2)
        Output weights of (73).
    eps : float
        The epsilon of (16).
    gamma : float
        Attenuation level (must exceed gamma_min).
    n : int
        Grid points of the linearization.
    form : {"exact", "printed"}
        Transverse linearization variant (see :func:`hinfwalk.transverse.linearize`).
    linearization : TransverseLinearization, optional
        A linearization to reuse (then ``rho``, ``n`` and ``form`` are not used).
    jump : {"impact", "blended"}
        The jump condition: P(T-) >= F^T P(0+) F (the paper's (23)), or
        with Pi F for a controller with an impact-aware reference (the
        reference restarts at the post-impact output, so only I carries
        over the impact; removes the pre-impact rise of the eta gains).
    terminal : {"eps", "steady"}
        The jump weight W of P(T-) = J^T P(0+) J + W: eps I (the paper's), or
        with the blended jump also the mid-step cost of what the blend
        discards (:func:`steady_jump_weight`: flat gains up to the impact).
    channels : mapping or sequence of channel names, optional
        The disturbance w_c of (69) on named physical channels
        (:mod:`hinfwalk.model.channels`, e.g. ``{"hip_force_x": 10.0}``: one
        unit of w is 10 N at the hip) instead of every generalized force in
        N m (the paper's B1, the default): gamma is then in units of z per
        channel unit.
    riccati_options
        Passed to :func:`hinfwalk.riccati.solve_periodic_riccati`.

    Returns
    -------
    StateFeedbackDesign

    Raises
    ------
    ValueError
        If ``jump`` or ``terminal`` is not one of the above.
    RiccatiError
        If (16) has no bounded positive definite periodic solution (gamma below gamma_min, say).
    """
    jump = check_jump(jump)
    terminal = check_terminal(terminal)
    lin = linearization if linearization is not None else linearize(model, gait, rho, n, form=form)
    F = lin.F if jump == "impact" else blended_jump(lin.F)
    B1 = transverse_input(lin, model, gait, channels)

    from ..riccati import solve_periodic_riccati  # the solvers load on first use (a stored design needs none)

    def solve(W=None):
        kw = dict(riccati_options)
        if W is not None:
            kw["jump_weight"] = W
        return solve_periodic_riccati(
            lin.sampled("A"), (lin.t, B1), lin.sampled("B2"), lin.C1, lin.period, F, gamma, eps, **kw
        )

    if terminal == "steady":
        discard = np.eye(lin.n)
        discard[0, 0] = 0.0  # the blend keeps I, discards eta and eta'
        sol = steady_jump_weight(solve, discard, eps)
    else:
        sol = solve()
    P = np.array([sol.P_at(tk) for tk in lin.t])
    gain = np.einsum("kji,kjl->kil", lin.B2, P)  # B2^T P, (N, n_u, m)
    meta = {"terminal": terminal}
    if channels is not None:
        meta["channels"] = parse_channels(model, channels).describe()
    return StateFeedbackDesign(
        linearization=lin,
        riccati=sol,
        gamma=float(gamma),
        eps=float(eps),
        gain_t=lin.t.copy(),
        gain=gain,
        jump=jump,
        meta=meta,
    )


def transverse_input(lin: TransverseLinearization, model: HybridBipedModel, gait: Gait, channels=None) -> np.ndarray:
    """B1 (N, m, k) of the transverse linearization on physical channels (every generalized force, B1 of (69),
    if None).

    Parameters
    ----------
    lin : TransverseLinearization
        The linearization (its B1 of (69) and phase grid).
    model : HybridBipedModel
        The robot.
    gait : Gait
        The orbit (q*(theta) along the grid).
    channels : dict or list, optional
        Physical channels with their scales (:func:`hinfwalk.model.channels.parse_channels`); None: ``lin.B1``.

    Returns
    -------
    (N, m, k) array
    """
    if channels is None:
        return lin.B1
    q_star = np.array([gait.q_star(float(th)) for th in lin.theta])
    return parse_channels(model, channels).input_matrix(lin.B1, model, q_star)


def gamma_min_state_feedback(
    model: HybridBipedModel,
    gait: Gait,
    *,
    rho=DEFAULT_RHO,
    eps: float = DEFAULT_EPS,
    n: int = DEFAULT_GRID,
    form: str = "exact",
    rtol: float = 1e-3,
    jump: str = "impact",
    channels=None,
    **kw,
):
    """gamma_min of the state-feedback design by bisection (:func:`hinfwalk.riccati.find_gamma_min`);
    ``channels`` as for :func:`design_state_feedback`.

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    gait : Gait
        The orbit.
    rho, eps, n, form, jump, channels
        As for :func:`design_state_feedback`.
    rtol : float
        Relative resolution of the bisection.
    **kw
        Passed to :func:`hinfwalk.riccati.find_gamma_min`.

    Returns
    -------
    search : GammaSearch
        The bisection's result (:func:`hinfwalk.riccati.find_gamma_min`).
    linearization : TransverseLinearization
        The linearization it was computed on.

    Raises
    ------
    ValueError
        If ``jump`` is neither ``"impact"`` nor ``"blended"``.
    """
    from ..riccati import find_gamma_min

    jump = check_jump(jump)
    lin = linearize(model, gait, rho, n, form=form)
    F = lin.F if jump == "impact" else blended_jump(lin.F)
    return find_gamma_min(
        lin.sampled("A"),
        (lin.t, transverse_input(lin, model, gait, channels)),
        lin.sampled("B2"),
        lin.C1,
        lin.period,
        F,
        eps,
        rtol=rtol,
        **kw,
    ), lin


class HinfStateFeedback(FullStateController):
    """Theorem 3: Gamma from (64) (exact input-output linearization) with v = -B2^T P(s(theta)) x_perp.

    Parameters
    ----------
    model : PlanarBiped
    gait : Gait
    design : StateFeedbackDesign
        From :func:`design_state_feedback`.
    torque_limit : float or None
        Optional saturation (N m).
    blend : float or None
        Impact-aware reference (:mod:`hinfwalk.gait.blend`): the share of the
        step over which the post-impact output blends into the constraint.
        x_perp is then measured from the blended reference.
    contact : ContactLimits or None
        Contact-aware torque (:mod:`hinfwalk.control.contact`).
    blend_from : {"measurement", "prediction"}
        Where the blend restarts at an impact (:mod:`hinfwalk.control.reference`).
    """

    name = "hinf_state_feedback"
    function_prefix = "hinf_sf"
    #: Built from the gait's orbit and the design (or caches of functions of the state): not fingerprinted.
    __fingerprint_derived__ = ("_gain_of_theta", "_zeta_star", "_fns")

    def __init__(
        self,
        model: HybridBipedModel,
        gait: Gait,
        design: StateFeedbackDesign,
        torque_limit: float | None = None,
        *,
        blend: float | None = None,
        contact: ContactLimits | None = None,
        blend_from: str = "measurement",
    ):
        self.model = model
        self.gait = gait
        self.design = design
        self.torque_limit = torque_limit
        self.blend = ImpactBlend(gait, blend) if blend is not None else None
        self.contact = contact
        self.blend_from = self._check_blend_from(blend_from)
        self.n_state = self._n_blend + self._n_memory
        self.diagnostic_names = CONTACT_DIAGNOSTICS if contact is not None else ()
        orbit = gait.orbit()
        self._gain_of_theta = phase_table(orbit, design.gain_t, design.gain, "hinf_gain")
        self._zeta_star = orbit.casadi_zeta()
        self._fns = {}

    def law(self, q, dq, gain=None, offset=None, w=None):
        r"""Symbolic torque for the state (q, dq), before any saturation; returns (torque, x_perp, v).

        The feedback of Theorem 3 on the transverse coordinates (48), with
        :math:`I = \dot\theta^2 - \dot\theta_\star(\theta)^2`, through the exact form of (64) (the
        input-output linearization that makes :math:`\ddot\eta = v`):

        .. math::

            v = -B_2^T P_\varepsilon(s(\theta))\, x_\perp, \quad
            x_\perp = [I, \eta^T, \dot\eta^T]^T, \qquad (57)

            \Gamma = (J D^{-1} B)^{-1} \big(v + J D^{-1} (H - w) + \phi_a''(\theta)\,\dot\theta^2\big),
            \quad J = \partial\eta/\partial q. \qquad (64)

        ``gain`` (n_u x m expression) replaces the phase-indexed table lookup when
        the caller has already looked it up (the output feedback does, together
        with its own gains, in one table). ``offset`` (c, c', c'') is the
        impact-aware correction of the reference (eta is measured from it).
        ``w`` (n,) is an estimated generalized disturbance force that the
        input-output linearization compensates (eta'' = v despite it: the
        feedforward the actuated joints can give; its effect on theta, the
        unactuated direction, is left to the feedback on I).

        Parameters
        ----------
        q, dq : CasADi (n,)
            The state the law acts on (measured or estimated; rad, rad/s).
        gain : CasADi (n_u, 2 n_u + 1), optional
            K(s(theta)) already looked up; default: the design's table at the phase of ``q``.
        offset : (c, c', c''), optional
            The impact-aware correction of the reference; None: the plain virtual constraint.
        w : CasADi (n,), optional
            An estimated generalized disturbance force (N m) to compensate; None: none.

        Returns
        -------
        torque : CasADi (n_u,)
            (N m), before the contact-aware torque or saturation.
        x_perp : CasADi (2 n_u + 1,)
            The transverse state (I, eta, eta').
        v : CasADi (n_u,)
            The transverse control (57).
        """
        theta = phase_of(self.model, q)
        dtheta = phase_of(self.model, dq)
        o = outputs(self.gait, q, dq, offset)
        I = dtheta**2 - 2 * self._zeta_star(theta)
        x_perp = ca.vertcat(I, o["eta"], o["deta"])
        K = self._gain_of_theta(theta) if gain is None else gain
        v = -K @ x_perp
        tau, _ = io_linearization(self.model, self.gait, q, dq, v, w_assumed=w, offset=offset)
        return tau, x_perp, v

    def transverse_state(self) -> ca.Function:
        """CasADi function (q, dq) -> (x_perp (2n-1), v (n_u)) of the unblended reference,
        for logging and L2-gain checks.
        """
        q, dq = ca.SX.sym("q", self.model.n), ca.SX.sym("dq", self.model.n)
        _, x_perp, v = self.law(q, dq)
        return ca.Function("transverse_state", [q, dq], [x_perp, v])
