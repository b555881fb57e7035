"""Gait optimization (section 5.2): minimal sthenic cost subject to walking constraints.

Decision variables: the last M - 1 Bézier columns (n_u x (M - 1), M the
degree, 5 by default) and theta-; the first two columns and theta+ follow
from the impact map (hybrid zero dynamics invariance,
:func:`hinfwalk.gait.zero_dynamics.hzd_first_columns`). The zero dynamics
are integrated exactly in theta (RK4 in s on ``n_grid`` intervals), the fixed
point zeta- = K / (1 - delta^2 Psi) of the restricted Poincaré map is
explicit, so the nonlinear program has n_u (M - 1) + 1 variables (17 for
RABBIT) and no dynamics defects. IPOPT (through CasADi, exact Hessian) solves it.

Objective: int Gamma^T Gamma dt / step_length. Constraints (SPEC section 3.2):
swing foot on the ground at the impact at ``step_length`` ahead, period =
step_length / speed, theta' away from zero, stance force F_y >= ``min_normal_force``
and |F_x| <= mu F_y along the step, impulse F_y > 0 and |F_x| <= mu F_y at the
impact, swing-foot clearance >= ``clearance`` sin(pi s) inside the step, swing
foot moving down at the impact, new swing foot lifting off, the joint limits
of the robot's description (RABBIT: knees not hyperextended, q2, q5 >= 0),
|torque| <= ``max_torque``, alpha_bar >=
``min_alpha_bar`` (the virtual inertia never crosses zero), delta^2 Psi <=
``max_stability`` (a stable zero dynamics).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .._validation import check_positive
from ..model.biped import rabbit
from ..model.interface import HybridBipedModel
from .gait import Gait, model_spec
from .orbit import compute_orbit, zero_dynamics_functions
from .postures import leg_line_length, posture
from .zero_dynamics import hzd_first_columns, integrate_linear_zeta

__all__ = ["optimize_gait", "GaitOptimizationError", "GaitSettings"]


class GaitOptimizationError(RuntimeError):
    """IPOPT did not find a gait meeting the constraints.

    Attributes
    ----------
    status : str
        IPOPT's return status.
    violations : dict
        Constraint group -> largest violation at the last iterate.
    """

    def __init__(self, message: str, status: str, violations: dict):
        super().__init__(message)
        self.status = status
        self.violations = violations


@dataclass(frozen=True)
class GaitSettings:
    """Constraint settings of :func:`optimize_gait` (SI units).

    ``strike_window`` > 0 asks that a strike anywhere in the last
    ``strike_window`` fraction of the step (the foot meeting raised ground
    early, section 5.4.3) would also give an admissible impulse and a
    lifting foot: robustness of the landing, at some cost.

    ``torso_lean_max`` (rad), if given, bounds the torso's angle from the
    vertical along the step (a robot whose torso CoM is close to the hip is
    otherwise free to carry its torso at any angle).

    ``impact_mu`` bounds |F_x / F_y| of the impact impulse. Without a margin
    (``impact_mu = mu``) the optimum puts the impulse exactly on the friction
    cone (ratio 0.6000), so that any perturbation of the impact state slips;
    the default 0.55 keeps a margin of 0.05 for a 1.5 % higher cost. ``None``
    means ``mu``.

    Attributes
    ----------
    step_length : float
        Step length (m).
    speed : float
        Average speed (m/s).
    mu : float
        Friction ratio |F_x/F_y| allowed along the step.
    impact_mu : float or None
        Friction ratio allowed for the impact impulse (above); None: ``mu``.
    clearance : float
        Swing-foot height >= ``clearance`` sin(pi s) inside the step (m).
    min_normal_force : float
        Smallest stance normal force along the step (N).
    max_torque : float
        Bound on each joint torque (N m).
    min_zeta : float
        Smallest zeta* = theta'*^2 / 2 along the step (rad^2/s^2): the robot keeps moving forward.
    min_alpha_bar : float
        Lower bound of alpha_bar(theta) of (32) along the step (the virtual inertia never crosses zero).
    max_stability : float
        Largest delta^2 psi of the restricted Poincare map (< 1: the zero dynamics are stable).
    min_strike_velocity : float
        Smallest downward swing-foot velocity at the strike (m/s).
    strike_window : float
        Share of the end of the step over which an early strike must be admissible (above); 0: off.
    n_grid : int
        RK4 intervals in s of the zero dynamics and the constraints' grid (even, in [10, 400]).
    degree : int
        Degree of the Bézier polynomials.
    torso_lean_max : float or None
        Largest torso angle from the vertical (rad, above); None: unbounded.
    """

    step_length: float = 0.45
    speed: float = 0.80
    mu: float = 0.4
    impact_mu: float | None = 0.45
    clearance: float = 0.02
    min_normal_force: float = 50.0
    max_torque: float = 150.0  # robot-independent: a generous default bound; for_model uses the robot's actuator limit
    min_zeta: float = 0.05
    min_alpha_bar: float = 0.5
    max_stability: float = 0.95
    min_strike_velocity: float = 0.05
    strike_window: float = 0.1
    n_grid: int = 30
    degree: int = 5
    torso_lean_max: float | None = None

    @classmethod
    def for_model(cls, model: HybridBipedModel, **overrides) -> "GaitSettings":
        """The settings for ``model``: these defaults, then its description's gait targets, then ``overrides``.

        Without a ``max_torque`` target, the robot's torque limit is used if
        its description gives one (else the default 150 N m).

        Parameters
        ----------
        model : HybridBipedModel
            The robot (its description's gait targets and torque limit).
        **overrides
            Settings by name; None values are ignored.

        Returns
        -------
        GaitSettings

        Raises
        ------
        ValueError
            If a name is not a setting.
        """
        values: dict = {}
        desc = getattr(model, "description", None)
        targets = getattr(desc, "gait", None)
        if targets is not None:
            values.update({k: v for k, v in targets.model_dump().items() if v is not None})
        limit = getattr(model, "torque_limit", None)
        if "max_torque" not in values and limit is not None:
            values["max_torque"] = float(limit)
        values.update({k: v for k, v in overrides.items() if v is not None})
        unknown = sorted(set(values) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"unknown gait settings {unknown}; known: {sorted(cls.__dataclass_fields__)}")
        return cls(**values)

    def __post_init__(self):
        check_positive(self.step_length, "step_length")
        if self.step_length > 1.5:
            raise ValueError(f"step_length must be in (0, 1.5] m; got {self.step_length!r}")
        check_positive(self.speed, "speed")
        if self.speed > 10:
            raise ValueError(f"speed must be in (0, 10] m/s; got {self.speed!r}")
        check_positive(self.mu, "mu")
        if self.impact_mu is not None:
            check_positive(self.impact_mu, "impact_mu")
        check_positive(self.clearance, "clearance", strict=False)
        check_positive(self.max_torque, "max_torque")
        if self.torso_lean_max is not None and not (0 < self.torso_lean_max <= np.pi / 2):
            raise ValueError(f"torso_lean_max must be in (0, pi/2] rad; got {self.torso_lean_max!r}")
        if not 0.0 <= self.strike_window <= 0.5:
            raise ValueError(f"strike_window must be in [0, 0.5]; got {self.strike_window!r}")
        if int(self.n_grid) != self.n_grid or not 10 <= self.n_grid <= 400 or self.n_grid % 2:
            raise ValueError(f"n_grid must be an even integer in [10, 400]; got {self.n_grid!r}")
        if int(self.degree) != self.degree or not 3 <= self.degree <= 12:
            raise ValueError(
                "degree must be an integer in [3, 12] (Bézier polynomials of the virtual constraints); "
                f"got {self.degree!r}"
            )


def initial_guesses(model: HybridBipedModel, settings: GaitSettings):
    """Heuristic starting points: symmetric legs at the impact, leaning torso, flexed knees.

    Postures come from :func:`hinfwalk.gait.postures.posture` (the legs'
    foot-hip lines, their knee flexion and the torso's angle), so the
    heuristic holds for any biped of the interface. Bézier columns 2..M
    (degree M) lie on the path q+ -> mid-step -> q- (for M = 5: halfway to
    mid-step, mid-step, halfway to q-, q-).
    """
    guesses = []
    act = model.actuated
    M = int(settings.degree)
    for k_imp, lean, k_mid_st, k_mid_sw, sw_mid in (
        (0.3, 0.2, 0.4, 0.6, 0.2),
        (0.4, 0.2, 0.4, 0.6, 0.2),
        (0.2, 0.2, 0.4, 0.6, 0.2),
        (0.3, 0.1, 0.3, 1.0, 0.0),
    ):
        l_eff = leg_line_length(model, k_imp)
        b = math.asin(min(0.95, settings.step_length / (2 * l_eff)))
        torso = math.pi / 2 - lean
        q_minus = posture(model, math.pi / 2 - b, math.pi / 2 + b, k_imp, k_imp, torso)
        q_mid = posture(model, math.pi / 2, math.pi / 2 + sw_mid, k_mid_st, k_mid_sw, torso)
        q_plus = model.relabel @ q_minus
        # columns 2..M: a fraction f = (k - 1) / (M - 1) along the path q+ -> mid-step -> q-
        cols = []
        for k in range(2, M + 1):
            f = (k - 1) / (M - 1)
            lo, hi, w = (q_plus, q_mid, 2 * f) if f <= 0.5 else (q_mid, q_minus, 2 * f - 1)
            cols.append(((1 - w) * lo + w * hi)[act])
        tail = np.column_stack(cols)
        guesses.append(np.concatenate([tail.ravel(order="F"), [math.pi / 2 - b]]))
    return guesses


def coordinate_limits(model: HybridBipedModel) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (n,) of q along a gait: the description's joint limits.

    A model without them gets the convention of SPEC section 1: a knee
    (a coordinate labelled "knee") is not hyperextended, q >= 0.
    """
    lims = getattr(model, "coordinate_limits", None)
    if lims is not None:
        lo, hi = lims
        return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    lo = np.array([0.0 if "knee" in lab else -np.inf for lab in model.coordinate_labels])
    return lo, np.full(model.n, np.inf)


def _smooth_positive(z, eps=1e-8):
    # max(z, 0) smoothed below ~1e-4: keeps sqrt(2 zeta) defined at infeasible iterates
    return 0.5 * (z + ca.sqrt(z**2 + eps))


def build_nlp(model: HybridBipedModel, settings: GaitSettings):
    """Symbolic NLP: returns (x, objective, groups, aux) with groups = [(name, expr, lo, hi)]."""
    M = int(settings.degree)
    zd = zero_dynamics_functions(model, M)
    N = int(settings.n_grid)
    L, mu = settings.step_length, settings.mu
    mu_i = settings.mu if settings.impact_mu is None else settings.impact_mu
    n_u = model.n_u
    n_tail = n_u * (M - 1)
    x = ca.SX.sym("x", n_tail + 1)
    tail = ca.reshape(x[:n_tail], n_u, M - 1)
    thm = x[n_tail]
    alpha, thp, delta = hzd_first_columns(model, tail, thm)
    s_nodes = np.linspace(0, 1, N + 1)
    cols = _grid_columns(zd, ca.vec(alpha), thp, thm, s_nodes)
    span = thm - thp
    ab, a, b, zeta, zeta_m, stability = _zeta_along_step(cols, span, delta, N)
    tau, grf = _torques_and_forces(cols, a, b, zeta, N)
    foot = ca.horzcat(*cols["swing_foot"][: N + 1])
    q = ca.horzcat(*cols["q"][: N + 1])
    period, cost = _period_and_cost(tau, zeta, span, N, L)
    impulse, lift_v, foot_v_end = _impact_at_step_end(model, cols, zeta_m, N)
    inf = np.inf
    scuffing = getattr(model, "scuffing", "fall")
    groups = [
        ("swing foot on the ground at the impact", foot[1, N], 0.0, 0.0),
        ("step length", foot[0, N], L, L),
        ("period = step_length / speed", period, L / settings.speed, L / settings.speed),
        ("theta' away from zero (zeta >= min_zeta)", zeta, settings.min_zeta, inf),
        ("stance normal force F_y >= min_normal_force", grf[1, :].T, settings.min_normal_force, inf),
        ("friction cone along the step (F_x <= mu F_y)", (grf[0, :] - mu * grf[1, :]).T, -inf, 0.0),
        ("friction cone along the step (-F_x <= mu F_y)", (-grf[0, :] - mu * grf[1, :]).T, -inf, 0.0),
        _clearance_group(model, settings, foot, s_nodes, N, scuffing),
    ]
    groups += _joint_limit_groups(model, q)
    groups += _torso_lean_groups(model, settings, q)
    groups += [
        ("torque limits", ca.vec(tau), -settings.max_torque, settings.max_torque),
        ("virtual inertia alpha_bar away from zero", ab[: N + 1], settings.min_alpha_bar, inf),
        ("zero-dynamics stability delta^2 Psi", stability, 0.0, settings.max_stability),
        ("impact impulse F_y > 0", impulse[1], 0.0, inf),
        ("impact friction cone (F_x <= impact_mu F_y)", impulse[0] - mu_i * impulse[1], -inf, 0.0),
        ("impact friction cone (-F_x <= impact_mu F_y)", -impulse[0] - mu_i * impulse[1], -inf, 0.0),
        ("swing foot moving down at the impact", foot_v_end[1], -inf, -settings.min_strike_velocity),
    ]
    if scuffing != "ignored":  # (a foot allowed through the ground need not lift off)
        groups.append(("new swing foot lifts off", lift_v[1], 0.0, inf))
    groups += _early_strike_groups(model, settings, cols, zeta, s_nodes, N, mu_i, scuffing)
    aux = {"alpha": alpha, "theta_plus": thp, "stability": stability, "period": period, "zeta_minus": zeta_m}
    return x, cost, groups, aux


def _grid_columns(zd, af, thp, thm, s_nodes: np.ndarray) -> dict:
    """The zero dynamics' pointwise outputs by name, at the nodes of s and then at the midpoints."""
    s_mid = (s_nodes[:-1] + s_nodes[1:]) / 2
    cols = {name: [] for name in zd.point.name_out()}
    for s in list(s_nodes) + list(s_mid):
        for name, val in zip(zd.point.name_out(), zd.point(af, thp, thm, s)):
            cols[name].append(val)
    return cols


def _zeta_along_step(cols: dict, span, delta, N: int):
    """alpha_bar, the coefficients a, b of zeta' = a zeta + b, and zeta at the nodes on the periodic orbit.

    Returns (alpha_bar, a, b, zeta (N + 1), zeta-, delta^2 Psi).
    """
    ab, bb, gb = (ca.vertcat(*cols[k]) for k in ("alpha_bar", "beta_bar", "gamma_bar"))
    a = -2 * bb / ab
    b = -gb / ab
    h = 1.0 / N
    Psi, K = integrate_linear_zeta(
        span,
        [a[j] for j in range(N + 1)],
        [b[j] for j in range(N + 1)],
        [a[N + 1 + j] for j in range(N)],
        [b[N + 1 + j] for j in range(N)],
        h,
    )
    stability = delta**2 * Psi[-1]
    zeta_m = K[-1] / (1 - stability)
    zeta_p = delta**2 * zeta_m
    zeta = ca.vertcat(*[Psi[j] * zeta_p + K[j] for j in range(N + 1)])
    return ab, a, b, zeta, zeta_m, stability


def _torques_and_forces(cols: dict, a, b, zeta, N: int):
    """The torques (n_u, N + 1) and the stance foot's force (2, N + 1) at the nodes."""
    ddth = a[: N + 1] * zeta + b[: N + 1]
    dth2 = 2 * zeta
    tau = ca.horzcat(
        *[cols["torque_a"][j] * ddth[j] + cols["torque_b"][j] * dth2[j] + cols["torque_c"][j] for j in range(N + 1)]
    )
    grf = ca.horzcat(
        *[cols["grf_a"][j] * ddth[j] + cols["grf_b"][j] * dth2[j] + cols["grf_c"][j] for j in range(N + 1)]
    )
    return tau, grf


def _period_and_cost(tau, zeta, span, N: int, L: float):
    """The step's period and the cost int Gamma^T Gamma dt / step_length (Simpson's rule in s)."""
    h = 1.0 / N
    w = np.ones(N + 1)
    w[1:-1:2], w[2:-1:2] = 4, 2
    w *= h / 3  # Simpson weights
    dt_ds = -span / ca.sqrt(2 * _smooth_positive(zeta))
    period = ca.dot(ca.DM(w), dt_ds)
    cost = ca.dot(ca.DM(w), ca.sum1(tau**2).T * dt_ds) / L
    return period, cost


def _impact_at_step_end(model: HybridBipedModel, cols: dict, zeta_m, N: int):
    """At the end of the step: the impact impulse, the new swing foot's velocity, the swing foot's velocity."""
    q_m, dq_m = cols["q"][N], cols["dq_dtheta"][N]
    _, _, imp, lift = model.casadi.impact(q_m, dq_m)
    dth_m = -ca.sqrt(2 * _smooth_positive(zeta_m))
    impulse = imp * dth_m
    lift_v = lift * dth_m
    foot_v_end = cols["swing_foot_velocity"][N] * dth_m
    return impulse, lift_v, foot_v_end


def _clearance_group(model: HybridBipedModel, settings: GaitSettings, foot, s_nodes: np.ndarray, N: int, scuffing):
    """The swing foot's clearance inside the step (scuffing ``ignored``: above the ground ahead of strike_min_x)."""
    clear = settings.clearance * np.sin(np.pi * s_nodes[1:-1])
    if scuffing == "ignored":
        # the swing foot may pass under the ground only at x <= strike_min_x (straight legs);
        # ahead of it, it stays above (the simulator's rule): y + 10 max(0, x_min - x) >= 0
        x_min = float(model.strike_min_x)
        return (
            "swing foot above the ground ahead of strike_min_x",
            (foot[1, 1:N] + 10.0 * _smooth_positive(x_min - foot[0, 1:N], 1e-10)).T,
            0.0,
            np.inf,
        )
    return ("swing-foot clearance", foot[1, 1:N].T - ca.DM(clear), 0.0, np.inf)


def _joint_limit_groups(model: HybridBipedModel, q) -> list:
    """The joint limits of the description along the step (RABBIT: knees q2, q5 >= 0)."""
    groups = []
    lo_q, hi_q = coordinate_limits(model)
    for i in range(model.n):
        if np.isfinite(lo_q[i]) or np.isfinite(hi_q[i]):
            groups.append(
                (
                    f"joint limit of {model.coordinate_labels[i]} ({lo_q[i]:g} <= q{i + 1} <= {hi_q[i]:g})",
                    q[i, :].T,
                    float(lo_q[i]),
                    float(hi_q[i]),
                )
            )
    return groups


def _torso_lean_groups(model: HybridBipedModel, settings: GaitSettings, q) -> list:
    """The torso within ``torso_lean_max`` of the vertical along the step, if that is set."""
    if settings.torso_lean_max is None:
        return []
    row = model.angle_map[list(model.link_names).index(model.description.links[0].name)]  # the root link (torso)
    lean = ca.mtimes(ca.DM(row).T, q) - np.pi / 2
    return [
        (
            f"torso within {settings.torso_lean_max:g} rad of the vertical",
            lean.T,
            -settings.torso_lean_max,
            settings.torso_lean_max,
        )
    ]


def _early_strike_groups(model, settings: GaitSettings, cols: dict, zeta, s_nodes, N: int, mu_i, scuffing) -> list:
    """An admissible impact at every node in the last ``strike_window`` of the step (before its end)."""
    groups = []
    if settings.strike_window > 0:
        for j in range(N + 1):
            if s_nodes[j] < 1.0 - settings.strike_window - 1e-12 or j == N:
                continue
            _, _, imp_j, lift_j = model.casadi.impact(cols["q"][j], cols["dq_dtheta"][j])
            dth_j = -ca.sqrt(2 * _smooth_positive(zeta[j]))
            F_j, L_j = imp_j * dth_j, lift_j * dth_j
            groups += [
                (f"early strike at s = {s_nodes[j]:.3f}: impulse F_y > 0", F_j[1], 0.0, np.inf),
                (
                    f"early strike at s = {s_nodes[j]:.3f}: friction cone",
                    ca.vertcat(F_j[0] - mu_i * F_j[1], -F_j[0] - mu_i * F_j[1]),
                    -np.inf,
                    0.0,
                ),
            ]
            if scuffing != "ignored":
                groups.append((f"early strike at s = {s_nodes[j]:.3f}: lift-off", L_j[1], 0.0, np.inf))
    return groups


def optimize_gait(
    model: HybridBipedModel | None = None,
    step_length: float = 0.45,
    speed: float = 0.80,
    mu: float = 0.4,
    *,
    settings: GaitSettings | None = None,
    initial: np.ndarray | None = None,
    tol: float = 1e-10,
    max_iter: int = 300,
    hessian: str = "exact",
    verbose: bool = False,
) -> Gait:
    """Optimize a walking gait with IPOPT (see the module docstring).

    Parameters
    ----------
    model : HybridBipedModel, optional
        The biped; RABBIT by default.
    step_length : float
        Distance between the feet at the impact (m).
    speed : float
        Average speed (m/s); the period is step_length / speed.
    mu : float
        Friction ratio allowed along the step (a margin below the ground's 0.6).
    settings : GaitSettings, optional
        All constraint settings (overrides the three above).
    initial : ndarray (n_u (M - 1) + 1,), optional
        Starting point (the last M - 1 Bézier columns column-major, then
        theta-); default: a few heuristic guesses tried in turn.
    tol : float
        IPOPT tolerance.
    max_iter : int
        IPOPT iteration limit.
    hessian : {"exact", "limited-memory"}
        Exact Hessian of the Lagrangian by CasADi's automatic differentiation
        (default), or IPOPT's L-BFGS approximation.
    verbose : bool
        Print IPOPT's log.

    Returns
    -------
    Gait
        With ``meta`` recording the settings, IPOPT's status, iterations,
        solve time and the constraint margins.

    Raises
    ------
    GaitOptimizationError
        If no starting point leads to a solution; the message gives IPOPT's
        status and the constraint groups that failed.
    """
    t_start = time.perf_counter()
    model = model if model is not None else rabbit()
    if settings is None:
        settings = GaitSettings(step_length=step_length, speed=speed, mu=mu)
    x, cost, groups, aux = build_nlp(model, settings)
    g = ca.vertcat(*[ca.vec(e) for _, e, _, _ in groups])
    lbg = np.concatenate([np.full(ca.vec(e).numel(), lo) for _, e, lo, _ in groups])
    ubg = np.concatenate([np.full(ca.vec(e).numel(), hi) for _, e, _, hi in groups])
    opts = {
        "ipopt.print_level": 5 if verbose else 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.max_iter": int(max_iter),
    }
    if hessian not in ("exact", "limited-memory"):
        raise ValueError(f"hessian must be 'exact' or 'limited-memory'; got {hessian!r}")
    if hessian == "limited-memory":
        opts["ipopt.hessian_approximation"] = "limited-memory"
    solver = ca.nlpsol("gait", "ipopt", {"x": x, "f": cost, "g": g}, opts)
    evaluate = ca.Function("evaluate", [x], [g, cost, aux["theta_plus"], ca.vec(aux["alpha"])])
    t_built = time.perf_counter()
    starts = [np.asarray(initial, dtype=float)] if initial is not None else initial_guesses(model, settings)
    attempts = []
    for k, x0 in enumerate(starts):
        t0 = time.perf_counter()
        sol = solver(x0=x0, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        xs = np.array(sol["x"]).ravel()
        gv, fv, thp, af = (np.array(v).ravel() for v in evaluate(xs))
        violations = _violations(groups, gv, lbg, ubg)
        attempts.append(
            {
                "start": k,
                "status": stats["return_status"],
                "iterations": stats["iter_count"],
                "cost": float(fv[0]),
                "solve_time": time.perf_counter() - t0,
            }
        )
        if stats["success"] and not violations:
            break
    else:
        worst = ", ".join(
            f"{name} (violated by {v:.3g})" for name, v in sorted(violations.items(), key=lambda kv: -kv[1])
        )
        raise GaitOptimizationError(
            f"no gait found for step_length = {settings.step_length} m, speed = {settings.speed} m/s: IPOPT status "
            f"{attempts[-1]['status']!r} after {len(attempts)} starting point(s); "
            f"constraints that failed: {worst or 'none (no convergence)'}",
            status=attempts[-1]["status"],
            violations=violations,
        )
    alpha = af.reshape(model.n_u, settings.degree + 1, order="F")
    theta_plus, theta_minus = float(thp[0]), float(xs[-1])
    gait = finalize_gait(
        model,
        alpha,
        theta_plus,
        theta_minus,
        meta={
            "settings": settings.__dict__,
            "optimizer": "ipopt",
            "status": attempts[-1]["status"],
            "iterations": attempts[-1]["iterations"],
            "attempts": attempts,
            "nlp_cost": attempts[-1]["cost"],
            "decision_variables": xs.tolist(),
            "build_time": t_built - t_start,
        },
    )
    gait.meta["total_time"] = time.perf_counter() - t_start
    return gait


def _violations(groups, gv, lbg, ubg, tol=1e-6) -> dict:
    out = {}
    i = 0
    for name, e, lo, hi in groups:
        n = ca.vec(e).numel()
        seg = gv[i : i + n]
        v = float(np.max(np.maximum(lbg[i : i + n] - seg, seg - ubg[i : i + n]), initial=0.0))
        scale = 1.0 + max(abs(lo) if np.isfinite(lo) else 0.0, abs(hi) if np.isfinite(hi) else 0.0)
        if v > tol * scale:
            out[name] = v
        i += n
    return out


def finalize_gait(
    model: HybridBipedModel,
    alpha: np.ndarray,
    theta_plus: float,
    theta_minus: float,
    meta: dict | None = None,
    n: int = 2000,
) -> Gait:
    """Build a :class:`Gait` from its coefficients, with every number from the dense orbit.

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    alpha : (n_u, M + 1) array
        Bézier coefficients of the virtual constraints.
    theta_plus, theta_minus : float
        Phase just after and just before the impact (rad).
    meta : dict, optional
        What the gait's ``meta`` starts from (the optimizer's report); ``margins`` and ``delta2_psi`` are added.
    n : int
        Grid points of the orbit.

    Returns
    -------
    Gait
    """
    orb = compute_orbit(model, alpha, theta_plus, theta_minus, n=n)
    st = orb.step
    dth = -np.sqrt(2 * orb.zeta[st])
    integrand = np.sum(orb.torque[st] ** 2, axis=1) / np.abs(dth)  # Gamma^T Gamma dt/dtheta
    th = orb.theta[st]
    q_minus = orb.q[orb.i_minus]
    L = float(model.points(q_minus)["swing_foot"][0])
    work = float(_simpson(integrand, np.abs(np.diff(th)).mean()))
    period = orb.period
    gait = Gait(
        alpha=alpha,
        theta_plus=theta_plus,
        theta_minus=theta_minus,
        dtheta_plus=orb.dtheta_plus,
        dtheta_minus=orb.dtheta_minus,
        period=period,
        step_length=L,
        speed=L / period,
        cost=work / L,
        model_params=model_spec(model),
        meta=dict(meta or {}),
    )
    gait._orbits[n] = orb  # reuse the orbit just computed
    gait.meta["margins"] = gait.margins()
    gait.meta["delta2_psi"] = orb.stability
    return gait


def _simpson(y: np.ndarray, h: float) -> float:
    n = len(y) - 1
    if n % 2:
        # odd number of intervals: Simpson on the first n-1, trapezoid... use 3/8 rule on the last three
        return _simpson(y[:-3], h) + 3 * h / 8 * (y[-4] + 3 * y[-3] + 3 * y[-2] + y[-1])
    w = np.ones(n + 1)
    w[1:-1:2], w[2:-1:2] = 4, 2
    return float(h / 3 * w @ y)
