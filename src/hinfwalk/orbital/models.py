"""Example systems with exact or published answers: the rimless wheel, the simplest walker,
the compass-gait walker and the cart-pole.

Each function returns a :class:`~hinfwalk.orbital.system.HybridSystem` (and, where the answer
is known in closed form, that answer). Sources of the models and their parameters are in each
docstring; the published numbers they are checked against are in the tests
(``tests/orbital/test_exact_values.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .._validation import check_positive, check_range
from .system import HybridSystem, hybrid_system, smooth_system

__all__ = [
    "rimless_wheel",
    "RimlessWheelExact",
    "simplest_walker",
    "compass_gait",
    "CompassGaitParameters",
    "cart_pole",
    "lagrangian_dynamics",
]


def lagrangian_dynamics(q, dq, masses, positions, height, *, inertias=(), angles=()):
    """Mass matrix, Coriolis/centrifugal and gravity terms of point masses (and rigid inertias) by automatic
    differentiation.

    .. math::

        M(q) = \\sum_i m_i J_i^T J_i + \\sum_j I_j a_j^T a_j, \\quad
        h(q, \\dot q) = \\frac{\\partial (M \\dot q)}{\\partial q}\\dot q
        - \\frac{1}{2} \\frac{\\partial(\\dot q^T M \\dot q)}{\\partial q}, \\quad
        G(q) = \\frac{\\partial V}{\\partial q},

    :math:`J_i = \\partial p_i/\\partial q`, :math:`V = \\sum_i m_i\\, g\\, y_i`.

    Parameters
    ----------
    q, dq : casadi.SX (n, 1)
    masses : sequence of float (kg)
    positions : sequence of casadi.SX (2, 1)
        Position (m) of each point mass.
    height : float
        Gravity (m/s^2) times... the gravitational acceleration ``g`` (m/s^2).
    inertias, angles : sequences, optional
        Rotational inertias (kg m^2) of rigid bodies and their absolute angle expressions.

    Returns
    -------
    (M (n, n), h (n, 1), G (n, 1)) as CasADi expressions.
    """
    n = q.size1()
    M = ca.SX.zeros(n, n)
    V = ca.SX(0)
    for m_i, p in zip(masses, positions):
        J = ca.jacobian(p, q)
        M += m_i * (J.T @ J)
        V += m_i * height * p[1]
    for I_j, a in zip(inertias, angles):
        Ja = ca.jacobian(a, q)
        M += I_j * (Ja.T @ Ja)
    Mdq = M @ dq
    h = ca.jacobian(Mdq, q) @ dq - 0.5 * ca.gradient(dq.T @ M @ dq, q)
    G = ca.gradient(V, q)
    return M, h, G


@dataclass(frozen=True)
class RimlessWheelExact:
    """The rimless wheel's step-to-step map in closed form.

    With :math:`\\theta` the stance spoke's angle from the vertical, spokes :math:`2\\alpha` apart,
    slope :math:`\\gamma` and :math:`\\dot\\theta = \\omega`: energy is conserved between impacts and
    angular momentum about the new contact at the impact, :math:`\\omega^+ = \\cos(2\\alpha)\\,\\omega^-`, so
    the post-impact rate obeys

    .. math::

        \\omega_{k+1}^2 = \\cos^2(2\\alpha)\\,\\big(\\omega_k^2 + 4 (g/l) \\sin\\alpha \\sin\\gamma\\big), \\qquad
        \\lambda = \\frac{\\partial \\omega_{k+1}}{\\partial \\omega_k}\\Big|_{\\omega^*} = \\cos^2(2\\alpha),

    :math:`\\omega^{*2} = 4 (g/l) \\sin\\alpha\\sin\\gamma \\cos^2 2\\alpha / (1 - \\cos^2 2\\alpha)`
    (McGeer 1990; Coleman, Chatterjee and Ruina 1997).

    Attributes
    ----------
    alpha, slope, g_over_l : float
    omega_star : float
        Post-impact rate of the fixed point (rad/s).
    theta_plus : float
        :math:`\\gamma - \\alpha` (rad).
    eigenvalue : float
        :math:`\\cos^2(2\\alpha)`.
    """

    alpha: float
    slope: float
    g_over_l: float
    omega_star: float
    theta_plus: float
    eigenvalue: float


def rimless_wheel(
    *, alpha: float = np.pi / 8, slope: float = 0.08, g_over_l: float = 9.81
) -> tuple[HybridSystem, RimlessWheelExact]:
    """The planar rimless wheel rolling down a slope (point mass at the hub), and its exact step-to-step answer.

    State :math:`x = (\\theta, \\omega)`, :math:`\\theta` the stance spoke's angle from the vertical
    (forward positive); flow :math:`\\dot\\theta = \\omega`, :math:`\\dot\\omega = (g/l)\\sin\\theta`;
    the next spoke strikes at :math:`\\theta = \\gamma + \\alpha`; reset
    :math:`(\\theta, \\omega) \\to (\\theta - 2\\alpha, \\cos(2\\alpha)\\,\\omega)`.

    Parameters
    ----------
    alpha : float
        Half the angle between spokes (rad), in (0, pi/2).
    slope : float
        Ramp angle :math:`\\gamma` (rad), in (0, alpha).
    g_over_l : float
        Gravity over spoke length (1/s^2).

    Returns
    -------
    (HybridSystem, RimlessWheelExact)
    """
    alpha = check_range(alpha, "alpha", 1e-6, np.pi / 2 - 1e-6)
    slope = check_range(slope, "slope", 1e-9, alpha - 1e-9)
    g_over_l = check_positive(g_over_l, "g_over_l")
    x = ca.SX.sym("x", 2)
    flow = ca.vertcat(x[1], g_over_l * ca.sin(x[0]))
    c2 = np.cos(2 * alpha) ** 2
    sys = hybrid_system(
        x,
        flow,
        x[0] - (slope + alpha),
        ca.vertcat(x[0] - 2 * alpha, np.cos(2 * alpha) * x[1]),
        guard_direction=1,
        name="rimless_wheel",
        state_names=("theta", "omega"),
    )
    omega = float(np.sqrt(4 * g_over_l * np.sin(alpha) * np.sin(slope) * c2 / (1 - c2)))
    if 0.5 * omega**2 <= g_over_l * (1 - np.cos(slope - alpha)):
        raise ValueError(
            f"with alpha = {alpha:g} and slope = {slope:g} the wheel's fixed "
            "point does not pass over the spoke: choose a steeper slope"
        )
    return sys, RimlessWheelExact(
        alpha=alpha, slope=slope, g_over_l=g_over_l, omega_star=omega, theta_plus=slope - alpha, eigenvalue=float(c2)
    )


def simplest_walker(slope: float = 0.009) -> HybridSystem:
    """The simplest walking model of Garcia, Chatterjee, Ruina and Coleman (1998), nondimensional.

    State :math:`(\\theta, \\dot\\theta, \\phi, \\dot\\phi)` (stance-leg angle from the slope normal,
    angle between the legs); with the foot mass ratio :math:`\\beta \\to 0`,

    .. math::

        \\ddot\\theta = \\sin(\\theta - \\gamma), \\qquad
        \\ddot\\phi = \\sin(\\theta - \\gamma) + \\dot\\theta^2 \\sin\\phi - \\cos(\\theta - \\gamma)\\sin\\phi,

    heel strike at :math:`\\phi - 2\\theta = 0` (crossed upward, enabled only with the swing leg in
    front, :math:`\\phi < -0.05`, the scuffing at mid-stance being ignored as in the paper), and
    :math:`\\theta^+ = -\\theta^-`, :math:`\\dot\\theta^+ = \\cos 2\\theta^- \\dot\\theta^-`,
    :math:`\\phi^+ = -2\\theta^-`, :math:`\\dot\\phi^+ = \\cos 2\\theta^- (1 - \\cos 2\\theta^-)\\dot\\theta^-`.

    Parameters
    ----------
    slope : float
        :math:`\\gamma` (rad), the paper's standard slope is 0.009.

    Returns
    -------
    HybridSystem
    """
    g = check_range(slope, "slope", 0.0, 0.05)
    x = ca.SX.sym("x", 4)
    th, dth, ph, dph = x[0], x[1], x[2], x[3]
    flow = ca.vertcat(dth, ca.sin(th - g), dph, ca.sin(th - g) + dth**2 * ca.sin(ph) - ca.cos(th - g) * ca.sin(ph))
    c = ca.cos(2 * th)
    reset = ca.vertcat(-th, c * dth, -2 * th, c * (1 - c) * dth)
    return hybrid_system(
        x,
        flow,
        ph - 2 * th,
        reset,
        enabled=-ph - 0.05,
        guard_direction=1,
        name="simplest_walker",
        state_names=("theta", "dtheta", "phi", "dphi"),
    )


@dataclass(frozen=True)
class CompassGaitParameters:
    """Parameters of the compass-gait walker (Goswami, Thuilot and Espiau 1996, RR-2996 section 2; IJRR 1998).

    Attributes
    ----------
    m : float
        Mass of each leg (kg), a point mass at ``a`` from the foot (default 5).
    m_hip : float
        Hip mass (kg) (default 10).
    a, b : float
        Foot to leg mass, leg mass to hip (m) (default 0.5, 0.5).
    g : float
        Gravity (m/s^2) (default 9.8, the source's: the commonly transcribed four-decimal fixed point
        of the 3-degree gait has the rates of g = 9.8, not of 9.81; the angles and the Poincaré-map
        eigenvalues do not depend on g, which only rescales time by :math:`\\sqrt{g}`).
    """

    m: float = 5.0
    m_hip: float = 10.0
    a: float = 0.5
    b: float = 0.5
    g: float = 9.8

    @property
    def l(self) -> float:  # noqa: E743 - the paper's name
        """Leg length a + b (m)."""
        return self.a + self.b


def compass_gait(
    slope: float = np.radians(3.0),
    params: CompassGaitParameters | None = None,
    *,
    hip_torque: bool = True,
    disturbance: bool = True,
) -> HybridSystem:
    """The compass-gait walker on a slope, with an optional hip torque.

    Coordinates :math:`q = (\\theta_{st}, \\theta_{sw})`: absolute angles from the vertical of the
    foot-to-hip direction of each leg (forward positive), the stance foot at the origin, the ground
    :math:`y = -x \\tan\\gamma` going down in the walking direction. Point masses: ``m`` on each leg
    at ``a`` from its foot, ``m_hip`` at the hip. The hip torque ``u`` acts between the legs
    (:math:`B = (-1, 1)^T`); the disturbance ``w`` is a generalized force on both coordinates.
    Heel strike when the swing foot reaches the ground ahead of the stance foot; the impact
    conserves angular momentum (a rigid, plastic impact, solved in extended coordinates) and
    swaps the legs.

    Parameters
    ----------
    slope : float
        Ramp angle (rad), >= 0 (0: flat ground).
    params : CompassGaitParameters, optional
    hip_torque : bool
        Include the input ``u`` (1).
    disturbance : bool
        Include the input ``w`` (2).

    Returns
    -------
    HybridSystem
        State :math:`(\\theta_{st}, \\theta_{sw}, \\dot\\theta_{st}, \\dot\\theta_{sw})`, output the two angles.
    """
    p = params or CompassGaitParameters()
    slope = check_range(slope, "slope", 0.0, 0.5)
    q = ca.SX.sym("q", 2)
    dq = ca.SX.sym("dq", 2)
    foot = ca.SX.sym("foot", 2)
    l = p.l

    def points(qq, ff):
        e1 = ca.vertcat(ca.sin(qq[0]), ca.cos(qq[0]))
        e2 = ca.vertcat(ca.sin(qq[1]), ca.cos(qq[1]))
        hip = ff + l * e1
        return [ff + p.a * e1, hip, hip - p.b * e2], hip - l * e2

    pts, swing = points(q, ca.DM.zeros(2))
    M, h, G = lagrangian_dynamics(q, dq, [p.m, p.m_hip, p.m], pts, p.g)
    u = ca.SX.sym("u", 1 if hip_torque else 0)
    w = ca.SX.sym("w", 2 if disturbance else 0)
    force = -h - G
    if hip_torque:
        force = force + ca.vertcat(-u[0], u[0])
    if disturbance:
        force = force + w
    ddq = ca.solve(M, force)
    x = ca.vertcat(q, dq)
    # impact: extended coordinates (q, foot), the swing foot stops, the legs swap
    qe = ca.vertcat(q, foot)
    pts_e, swing_e = points(q, foot)
    dqe = ca.SX.sym("dqe", 4)
    De, _, _ = lagrangian_dynamics(qe, dqe, [p.m, p.m_hip, p.m], pts_e, p.g)
    E = ca.jacobian(swing_e, qe)
    dqe_minus = ca.vertcat(dq, 0, 0)
    K = ca.vertcat(ca.horzcat(De, -E.T), ca.horzcat(E, ca.SX.zeros(2, 2)))
    sol = ca.solve(K, ca.vertcat(De @ dqe_minus, ca.SX.zeros(2)))
    dq_plus = sol[:2]
    dq_plus = ca.substitute(dq_plus, foot, ca.DM.zeros(2))
    reset = ca.vertcat(q[1], q[0], dq_plus[1], dq_plus[0])
    guard = swing[1] + swing[0] * np.tan(slope)
    return hybrid_system(
        x,
        ca.vertcat(dq, ddq),
        guard,
        reset,
        u=u if hip_torque else None,
        w=w if disturbance else None,
        enabled=swing[0] - 0.1 * l,
        output=q,
        guard_direction=-1,
        name="compass_gait",
        state_names=("theta_st", "theta_sw", "dtheta_st", "dtheta_sw"),
    )


def cart_pole(*, cart_mass: float = 1.0, pole_mass: float = 0.2, length: float = 0.5, g: float = 9.81) -> HybridSystem:
    """The cart-pole (a point mass on a massless rod, hinged on a cart), a smooth system.

    State :math:`(x_c, \\theta, \\dot x_c, \\dot\\theta)`, :math:`\\theta` from the downward vertical;
    the force ``u`` (N) pushes the cart; the disturbance ``w`` is a generalized force on both
    coordinates; the output is the two positions :math:`(x_c, \\theta)`. Unforced, the pendulum's
    swings with the cart oscillating under it are periodic (momentum is conserved): a family of
    orbits, all of whose Floquet multipliers are 1.

    Parameters
    ----------
    cart_mass, pole_mass : float
        kg.
    length : float
        m.
    g : float
        m/s^2.

    Returns
    -------
    HybridSystem
    """
    mc, mp, l = (
        check_positive(cart_mass, "cart_mass"),
        check_positive(pole_mass, "pole_mass"),
        check_positive(length, "length"),
    )
    q = ca.SX.sym("q", 2)
    dq = ca.SX.sym("dq", 2)
    cart = ca.vertcat(q[0], 0)
    bob = ca.vertcat(q[0] + l * ca.sin(q[1]), -l * ca.cos(q[1]))
    M, h, G = lagrangian_dynamics(q, dq, [mc, mp], [cart, bob], g)
    u = ca.SX.sym("u", 1)
    w = ca.SX.sym("w", 2)
    ddq = ca.solve(M, ca.vertcat(u[0], 0) + w - h - G)
    return smooth_system(
        ca.vertcat(q, dq),
        ca.vertcat(dq, ddq),
        u=u,
        w=w,
        output=q,
        name="cart_pole",
        state_names=("x_cart", "theta", "dx_cart", "dtheta"),
    )
