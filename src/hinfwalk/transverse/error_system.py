"""The 10-state error system of the output-feedback design (76)-(85) and its linearization.

x = [x1; x2] = [q - q*; dq - dq*] along the nominal motion, with the torque
Gamma = Gamma*^s + u (75), where Gamma*^s keeps the nominal motion (74):

    x1' = x2
    x2' = D(x1 + q*)^-1 [D(q*) ddq* + H(q*, dq*) - H(x1 + q*, x2 + dq*) + B u + w_c] - ddq*     (76)

Output to be controlled (77): z = [u; rho3 (q_a - q_a*)], i.e. C1 = [0; rho3 K_o 0]
with K_o = [0 I4] and D12 = [I4; 0] (the paper's (81) names rho1; §5.4 sets rho3 = 100,
SPEC section 5). Measurement (78), (83): y = x1 + w_y, C2 = [I5 0], D21 = [I5 0]
with w = [w_y; w_c] (10), B1 = g1 = [0 0; 0 D^-1] (80), B2 = [0; D^-1 B] (81).
Impact (84): Delta(x) = mu(x1 + q*, x2 + dq*) - mu(q*, dq*), whose Jacobian at the
nominal pre-impact state is the jump matrix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .._io import atomic_save_npz, atomic_write_json, result_stem
from .._validation import check_positive
from ..gait.gait import Gait
from ..gait.orbit import evaluate_points
from ..model.interface import HybridBipedModel

__all__ = [
    "ErrorLinearization",
    "linearize_error_system",
    "error_output_matrices",
    "nominal_state_table",
    "blended_error_jump",
    "zero_dynamics_projection",
]


@dataclass(frozen=True)
class ErrorLinearization:
    """Linearization of (76) along the nominal period, on a time grid.

    Attributes
    ----------
    t : ndarray (N,)
        Nominal time from 0+ to T-.
    theta : ndarray (N,)
    x_star : ndarray (N, 2n)
        The nominal state (q*, dq*) at the grid times (RABBIT: n = 5).
    ddq_star : ndarray (N, n)
    A : ndarray (N, 2n, 2n)
    B1 : ndarray (N, 2n, 2n)
        w = [w_y; w_c]: the first n columns are zero (w_y enters y only).
    B2 : ndarray (N, 2n, n_u)
    C1 : ndarray (2 n_u, 2n)
    D12 : ndarray (2 n_u, n_u)
    C2 : ndarray (n, 2n)
    D21 : ndarray (n, 2n)
        The output matrices (:func:`error_output_matrices`).
    jump : ndarray (2n, 2n)
        d mu at the nominal pre-impact state: x+ = jump x- (84).
    period : float
    rho3 : float
    meta : dict
        ``n`` (the grid size) and ``orbit_residual`` (how exactly the nominal motion solves (76) at x = 0).
    """

    t: np.ndarray
    theta: np.ndarray
    x_star: np.ndarray
    ddq_star: np.ndarray
    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D12: np.ndarray
    C2: np.ndarray
    D21: np.ndarray
    jump: np.ndarray
    period: float
    rho3: float
    meta: dict = field(default_factory=dict)

    def sampled(self, name: str):
        """``(t, values)`` of a time-varying matrix, the sampled form the Riccati solver takes.

        Parameters
        ----------
        name : str
            ``"A"``, ``"B1"`` or ``"B2"``.

        Returns
        -------
        ((N,) array, (N, ...) array)
        """
        return self.t, getattr(self, name)

    _ARRAYS = ("t", "theta", "x_star", "ddq_star", "A", "B1", "B2", "C1", "D12", "C2", "D21", "jump")

    def save(self, path: str | Path):
        """Write ``<path>.npz`` (the arrays) and ``<path>.json`` (period, rho3, meta), atomically.

        Parameters
        ----------
        path : str or Path
            The stem.
        """
        stem = result_stem(path)
        atomic_save_npz(stem.with_suffix(".npz"), **{k: getattr(self, k) for k in self._ARRAYS})
        atomic_write_json(stem.with_suffix(".json"), {"period": self.period, "rho3": self.rho3, "meta": self.meta})

    @classmethod
    def load(cls, path: str | Path) -> "ErrorLinearization":
        """Read a linearization written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        ErrorLinearization
        """
        stem = result_stem(path)
        info = json.loads(stem.with_suffix(".json").read_text())
        with np.load(stem.with_suffix(".npz")) as d:
            arrays = {k: d[k] for k in cls._ARRAYS}
        return cls(**arrays, period=info["period"], rho3=info["rho3"], meta=info["meta"])


def error_output_matrices(rho3: float, n: int = 5, actuated=(1, 2, 3, 4)):
    r"""C1 (2 n_u x 2n), D12 (2 n_u x n_u), C2 (n x 2n), D21 (n x 2n) of (77), (78), (81)-(83).

    .. math::

        z = C_1 x + D_{12} u = \begin{bmatrix} u \\ \rho_3 (q_a - q_{a\star}) \end{bmatrix}, \qquad (77)

        y = C_2 x + D_{21} w = x_1 + w_y, \quad w = [w_y; w_c]. \qquad (78)

    Parameters
    ----------
    rho3 : float
        Weight on the actuated position errors.
    n : int
        Number of generalized coordinates.
    actuated : sequence of int
        Indices of the actuated coordinates.

    Returns
    -------
    C1, D12, C2, D21 : array
    """
    act = list(actuated)
    nu = len(act)
    C1 = np.zeros((2 * nu, 2 * n))
    C1[nu + np.arange(nu), act] = rho3
    D12 = np.zeros((2 * nu, nu))
    D12[:nu] = np.eye(nu)
    C2 = np.hstack([np.eye(n), np.zeros((n, n))])
    D21 = np.hstack([np.eye(n), np.zeros((n, n))])
    return C1, D12, C2, D21


def nominal_state_table(model: HybridBipedModel, gait: Gait, t: np.ndarray):
    """Nominal (q*, dq*, ddq*, theta*) at the times t since the impact (exact on the zero dynamics).

    Parameters
    ----------
    model : HybridBipedModel
        The robot.
    gait : Gait
        The orbit.
    t : (N,) array
        Times since the impact (s).

    Returns
    -------
    q, dq, ddq : (N, n) array
    theta : (N,) array
    """
    orb = gait.orbit()
    theta = orb.theta_at(t)
    zeta = orb.zeta_at(theta)
    pts = evaluate_points(model, gait.alpha, gait.theta_plus, gait.theta_minus, gait.s_of(theta))
    dzeta = -(2 * pts["beta_bar"] * zeta + pts["gamma_bar"]) / pts["alpha_bar"]
    dth = -np.sqrt(2 * zeta)
    q = pts["q"]
    dq = pts["dq_dtheta"] * dth[:, None]
    ddq = pts["dq_dtheta"] * dzeta[:, None] + pts["d2q_dtheta2"] * (dth**2)[:, None]
    return q, dq, ddq, theta


def linearize_error_system(
    model: HybridBipedModel, gait: Gait, rho3: float = 100.0, n: int = 1000
) -> ErrorLinearization:
    r"""Linearize (76) at x = 0 along the nominal motion (79)-(85).

    The error dynamics of x = (q - q*, dq - dq*):

    .. math::

        \dot x_1 = x_2, \qquad
        \dot x_2 = D(x_1 + q_\star)^{-1} \big[D(q_\star)\ddot q_\star + H(q_\star, \dot q_\star)
            - H(x_1 + q_\star, x_2 + \dot q_\star) + B u + w_c\big] - \ddot q_\star. \qquad (76)

    Parameters
    ----------
    model : HybridBipedModel
        The controller's model of the robot.
    gait : Gait
        The orbit.
    rho3 : float
        Weight on the actuated position errors in (77); §5.4 uses 100.
    n : int
        Grid points over the period, >= 10.

    Returns
    -------
    ErrorLinearization

    Raises
    ------
    ValueError
        If ``rho3`` is not positive or ``n`` is not an integer >= 10.
    """
    rho3 = check_positive(rho3, "rho3")
    if int(n) != n or n < 10:
        raise ValueError(f"n must be an integer >= 10; got {n!r}")
    orb = gait.orbit()
    T = orb.period
    t = np.linspace(0.0, T, int(n))
    q_s, dq_s, ddq_s, theta = nominal_state_table(model, gait, t)
    c = model.casadi
    nq, nu = model.n, model.n_u
    x = ca.SX.sym("x", 2 * nq)
    qs, dqs, ddqs = ca.SX.sym("qs", nq), ca.SX.sym("dqs", nq), ca.SX.sym("ddqs", nq)
    u = ca.SX.sym("u", nu)
    w = ca.SX.sym("w", 2 * nq)
    B = ca.DM(np.asarray(model.B, dtype=float))
    q = x[:nq] + qs
    dq = x[nq:] + dqs
    r = c.D(qs) @ ddqs + c.H(qs, dqs) - c.H(q, dq) + B @ u + w[nq:]
    rhs = ca.vertcat(x[nq:], ca.solve(c.D(q), r) - ddqs)
    zero = ca.DM.zeros(4 * nq + nu)
    vars_ = ca.vertcat(x, u, w)
    jac = ca.Function(
        "error_jacobians",
        [qs, dqs, ddqs],
        [ca.substitute(J, vars_, zero) for J in (ca.jacobian(rhs, x), ca.jacobian(rhs, w), ca.jacobian(rhs, u), rhs)],
    )
    Jm = jac.map(len(t))
    Aa, B1a, B2a, r0 = (np.array(o) for o in Jm(q_s.T, dq_s.T, ddq_s.T))
    N = len(t)
    A = Aa.reshape(2 * nq, N, 2 * nq).transpose(1, 0, 2)
    B1 = B1a.reshape(2 * nq, N, 2 * nq).transpose(1, 0, 2)
    B2 = B2a.reshape(2 * nq, N, nu).transpose(1, 0, 2)
    # Jacobian of the impact map at the nominal pre-impact state
    qi, dqi = ca.SX.sym("q", nq), ca.SX.sym("dq", nq)
    qo, dqo, _, _ = c.impact(qi, dqi)
    dmu = ca.Function("dmu", [qi, dqi], [ca.jacobian(ca.vertcat(qo, dqo), ca.vertcat(qi, dqi))])
    q_m, dq_m, _, _ = nominal_state_table(model, gait, np.array([T]))
    jump = np.array(dmu(q_m[0], dq_m[0]))
    C1, D12, C2, D21 = error_output_matrices(rho3, nq, model.actuated)
    return ErrorLinearization(
        t=t,
        theta=theta,
        x_star=np.hstack([q_s, dq_s]),
        ddq_star=ddq_s,
        A=A,
        B1=B1,
        B2=B2,
        C1=C1,
        D12=D12,
        C2=C2,
        D21=D21,
        jump=jump,
        period=T,
        rho3=rho3,
        meta={"n": int(n), "orbit_residual": float(np.abs(r0).max())},
    )


def zero_dynamics_projection(gait: Gait, theta: float, dtheta: float) -> np.ndarray:
    r"""Linearization (2n x 2n) of (q, dq) -> (q*(theta), q*'(theta) theta') at the orbit's state of phase ``theta``.

    theta = c q, theta' = c dq with c = ``model.phase_row``: the state moved
    onto the zero-dynamics surface at equal phase and phase rate, which is
    what an impact-aware reference does to the error right after an impact:

    .. math::

        \Pi = \begin{bmatrix} n c^T & 0 \\ n' \dot\theta\, c^T & n c^T \end{bmatrix}, \qquad
        n = \frac{dq_\star}{d\theta}, \quad n' = \frac{d^2 q_\star}{d\theta^2} \text{ at } \theta.

    (c . n = 1, so Pi is a projection.)

    Parameters
    ----------
    gait : Gait
        The orbit.
    theta : float
        Phase (rad).
    dtheta : float
        Phase rate theta' (rad/s).

    Returns
    -------
    (2n, 2n) array
    """
    c = np.asarray(gait.model.phase_row, dtype=float)
    nq = len(c)
    n = gait.dq_dtheta(theta)
    n2 = gait.d2q_dtheta2(theta)
    Pi = np.zeros((2 * nq, 2 * nq))
    Pi[:nq, :nq] = np.outer(n, c)
    Pi[nq:, :nq] = np.outer(n2 * dtheta, c)
    Pi[nq:, nq:] = np.outer(n, c)
    return Pi


def blended_error_jump(err: ErrorLinearization, gait: Gait) -> np.ndarray:
    """Jump of the 10-state error system under an impact-aware reference (:mod:`hinfwalk.gait.blend`).

    The blended reference restarts at the post-impact output, so right
    after an impact the error keeps only the motion along the zero-dynamics
    surface: e+ = Pi J e-, Pi = :func:`zero_dynamics_projection` at the
    nominal post-impact state. The estimation error still jumps through J
    (the observer is reset through the impact map), so only the control
    equation (16) takes Pi J.

    Parameters
    ----------
    err : ErrorLinearization
        The error system (its impact Jacobian J).
    gait : Gait
        The orbit (its post-impact state).

    Returns
    -------
    ndarray (2n, 2n)
    """
    return zero_dynamics_projection(gait, gait.theta_plus, gait.dtheta_plus) @ np.asarray(err.jump, dtype=float)
