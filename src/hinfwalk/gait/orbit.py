"""The nominal periodic orbit of a gait: the zero dynamics integrated exactly in theta.

Given the virtual constraints, d zeta / d theta = a(theta) zeta + b(theta)
(zeta = theta'^2 / 2) is linear, so the whole nominal motion follows from
quadrature in theta (fourth-order Runge-Kutta on a fine uniform grid in s,
no time stepping):

* zeta*(theta), hence theta'*(theta) = -sqrt(2 zeta*) (theta decreases
  walking forward) and theta''*(theta) = a zeta* + b;
* the nominal time t*(theta) = int dtheta / theta'*, the period T = t*(theta-),
  and its inverse theta*(t) (the phase index s(theta) of Theorem 3 is t*(theta));
* the feedforward torque Gamma*(theta), ground forces, swing-foot clearance.

Values between grid nodes come from cubic Hermite interpolation using the
exact derivatives at the nodes (fourth-order accurate). The grid extends a
little beyond [theta-, theta+] (the Bézier polynomials extend smoothly) so
that perturbed motions can still be referred to the orbit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from .._hermite import CubicHermite
from ..model.interface import HybridBipedModel
from .zero_dynamics import ZeroDynamicsFunctions

__all__ = ["NominalOrbit", "compute_orbit"]

_ZD_CACHE: dict[tuple[int, int], ZeroDynamicsFunctions] = {}


def zero_dynamics_functions(model: HybridBipedModel, degree: int = 5) -> ZeroDynamicsFunctions:
    """The model's zero-dynamics functions for Bézier polynomials of ``degree``, built once per model instance."""
    key = (id(model), int(degree))
    zd = _ZD_CACHE.get(key)
    if zd is None or getattr(zd, "_model_ref", None) is not model:
        zd = ZeroDynamicsFunctions.build(model, degree)
        object.__setattr__(zd, "_model_ref", model)
        _ZD_CACHE[key] = zd
    return zd


def evaluate_points(
    model: HybridBipedModel, alpha: np.ndarray, theta_plus: float, theta_minus: float, s: np.ndarray
) -> dict:
    """Zero-dynamics quantities at the phases s (vectorized); see :class:`ZeroDynamicsFunctions`."""
    zd = zero_dynamics_functions(model, np.asarray(alpha).shape[1] - 1)
    fn = zd.point
    n = len(s)
    outs = fn.map(n)(
        np.tile(alpha.ravel(order="F")[:, None], (1, n)), theta_plus, theta_minus, np.asarray(s).reshape(1, -1)
    )
    names = fn.name_out()
    res = {}
    for name, val in zip(names, outs):
        arr = np.array(val)
        res[name] = arr.ravel() if arr.shape[0] == 1 else arr.T  # (n,) or (n, k)
    return res


@dataclass(frozen=True)
class NominalOrbit:
    """Dense tables of the nominal motion of one gait (all SI units, rad, s).

    Attributes
    ----------
    s : ndarray (N,)
        Normalized phase of the grid nodes, increasing; s = 0 at theta+, 1 at theta-.
    theta : ndarray (N,)
        Phase variable at the nodes (decreasing with s).
    zeta, dzeta : ndarray (N,)
        zeta* = theta'*^2 / 2 and d zeta* / d theta = theta''* at the nodes.
    time : ndarray (N,)
        Nominal time t*(theta) since the impact (0 at theta+, the period at theta-).
    q, dq_dtheta, d2q_dtheta2 : ndarray (N, n)
        Configuration on the orbit and its theta-derivatives.
    torque : ndarray (N, n_u)
        Feedforward torque Gamma*(theta) (N m).
    grf : ndarray (N, 2)
        Stance ground force along the orbit (N).
    swing_foot : ndarray (N, 2)
        Swing-foot position (m).
    swing_foot_velocity : ndarray (N, 2)
        Swing-foot velocity (m/s).
    alpha_bar, beta_bar, gamma_bar : ndarray (N,)
        Coefficients of (32).
    i_plus, i_minus : int
        Grid indices of theta+ (s = 0) and theta- (s = 1).
    theta_plus, theta_minus : float
        Phase just after and just before the impact (rad).
    delta : float
        theta'+ / theta'- of the impact on the orbit.
    psi, K : float
        The zero dynamics' linear map over the step, zeta- = psi zeta+ + K (the restricted Poincare map is
        zeta-_{k+1} = delta^2 psi zeta-_k + K).
    extra : dict
        ``impulse_per_dtheta`` and ``lift_per_dtheta`` (the impact's ground impulse and the new swing foot's
        vertical velocity per unit theta'-) and ``n`` (the grid size).
    """

    s: np.ndarray
    theta: np.ndarray
    zeta: np.ndarray
    dzeta: np.ndarray
    time: np.ndarray
    q: np.ndarray
    dq_dtheta: np.ndarray
    d2q_dtheta2: np.ndarray
    torque: np.ndarray
    grf: np.ndarray
    swing_foot: np.ndarray
    swing_foot_velocity: np.ndarray
    alpha_bar: np.ndarray
    beta_bar: np.ndarray
    gamma_bar: np.ndarray
    i_plus: int
    i_minus: int
    theta_plus: float
    theta_minus: float
    delta: float
    psi: float
    K: float
    extra: dict = field(default_factory=dict)

    # -- scalar summaries ---------------------------------------------------------------
    @property
    def period(self) -> float:
        """Duration of the step (s)."""
        return float(self.time[self.i_minus] - self.time[self.i_plus])

    @property
    def zeta_minus(self) -> float:
        """zeta* = theta'*^2 / 2 just before the impact (rad^2/s^2)."""
        return float(self.zeta[self.i_minus])

    @property
    def zeta_plus(self) -> float:
        """zeta* just after the impact (rad^2/s^2)."""
        return float(self.zeta[self.i_plus])

    @property
    def dtheta_minus(self) -> float:
        """theta' just before the impact (rad/s, negative)."""
        return -float(np.sqrt(2 * self.zeta_minus))

    @property
    def dtheta_plus(self) -> float:
        """theta' just after the impact (rad/s, negative)."""
        return -float(np.sqrt(2 * self.zeta_plus))

    @property
    def stability(self) -> float:
        """delta^2 Psi: the restricted Poincaré map is zeta-_{k+1} = delta^2 Psi zeta-_k + K (stable if < 1)."""
        return float(self.delta**2 * self.psi)

    @property
    def step(self) -> slice:
        """Slice of the grid covering the step itself (theta+ to theta-)."""
        return slice(self.i_plus, self.i_minus + 1)

    # -- interpolation ------------------------------------------------------------------
    def __getstate__(self):
        # pickles hold the grid, not the splines (rebuilt on first use): loading does not import scipy.interpolate
        state = dict(self.__dict__)
        for name in ("_zeta_spline", "_time_spline", "_theta_spline"):
            state.pop(name, None)
        return state

    @cached_property
    def _zeta_spline(self):
        return CubicHermite(self.theta[::-1], self.zeta[::-1], self.dzeta[::-1])

    @cached_property
    def _time_spline(self):
        return CubicHermite(self.theta[::-1], self.time[::-1], -1.0 / np.sqrt(2 * self.zeta[::-1]))

    @cached_property
    def _theta_spline(self):
        return CubicHermite(self.time, self.theta, -np.sqrt(2 * self.zeta))

    def zeta_at(self, theta):
        """zeta*(theta) (rad^2/s^2), a cubic Hermite spline through the grid.

        Parameters
        ----------
        theta : float or array
            Phase (rad).

        Returns
        -------
        float or array
        """
        return self._zeta_spline(theta)

    def dtheta_at(self, theta):
        """Nominal phase velocity theta'*(theta) (rad/s, negative).

        Parameters
        ----------
        theta : float or array
            Phase (rad).

        Returns
        -------
        float or array
        """
        return -np.sqrt(2 * np.maximum(self._zeta_spline(theta), 0.0))

    def ddtheta_at(self, theta):
        """Nominal phase acceleration theta''*(theta) = d zeta*/d theta (rad/s^2).

        Parameters
        ----------
        theta : float or array
            Phase (rad).

        Returns
        -------
        float or array
        """
        return self._zeta_spline.derivative()(theta)

    def time_at(self, theta):
        """Nominal time since the impact at which theta*(t) = theta: the phase index s(theta) of Theorem 3.

        Parameters
        ----------
        theta : float or array
            Phase (rad).

        Returns
        -------
        float or array
            (s).
        """
        return self._time_spline(theta)

    def theta_at(self, t):
        """Nominal phase theta*(t) at time t since the impact.

        Parameters
        ----------
        t : float or array
            Time since the impact (s).

        Returns
        -------
        float or array
            (rad).
        """
        return self._theta_spline(t)

    def state_at_time(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Nominal (q*, dq*) at time t in [0, T] since the impact (interpolated from the grid).

        Parameters
        ----------
        t : float
            Time since the impact (s).

        Returns
        -------
        q, dq : (n,) array
            (rad, rad/s).
        """
        th = float(self.theta_at(t))
        q = np.array([np.interp(-th, -self.theta, self.q[:, i]) for i in range(self.q.shape[1])])
        dq_dth = np.array([np.interp(-th, -self.theta, self.dq_dtheta[:, i]) for i in range(self.q.shape[1])])
        return q, dq_dth * float(self.dtheta_at(th))

    # -- symbolic (CasADi) versions for controllers ---------------------------------------------
    def casadi_zeta(self) -> ca.Function:
        """B-spline interpolant theta -> zeta*(theta) (CasADi, differentiable)."""
        return ca.interpolant("zeta_star", "bspline", [self.theta[::-1].copy()], self.zeta[::-1].copy())

    def casadi_time(self) -> ca.Function:
        """B-spline interpolant theta -> t*(theta), the phase index s(theta) (CasADi)."""
        return ca.interpolant("time_star", "bspline", [self.theta[::-1].copy()], self.time[::-1].copy())


def compute_orbit(
    model: HybridBipedModel,
    alpha: np.ndarray,
    theta_plus: float,
    theta_minus: float,
    *,
    n: int = 2000,
    extend: float = 0.2,
) -> NominalOrbit:
    """Integrate the hybrid zero dynamics of a gait exactly in theta.

    Parameters
    ----------
    model : HybridBipedModel
    alpha : ndarray (n_u, M + 1)
        Bézier coefficients (impact-invariant).
    theta_plus, theta_minus : float
        Phase at the start and end of the step (rad).
    n : int
        Grid intervals over the step (RK4 in s, error ~ n^-4).
    extend : float
        Extra range in s on both sides of [0, 1].

    Returns
    -------
    NominalOrbit

    Raises
    ------
    ValueError
        If the zero dynamics have no positive fixed point (the robot would
        not reach the end of the step).
    """
    h = 1.0 / n
    n_ext = int(round(extend * n))
    s = np.arange(-n_ext, n + n_ext + 1) * h
    s_mid = (s[:-1] + s[1:]) / 2
    pts = evaluate_points(model, alpha, theta_plus, theta_minus, np.concatenate([s, s_mid]))
    N = len(s)
    a_all = -2 * pts["beta_bar"] / pts["alpha_bar"]
    b_all = -pts["gamma_bar"] / pts["alpha_bar"]
    a_n, b_n = a_all[:N], b_all[:N]
    a_m, b_m = a_all[N:], b_all[N:]
    span = theta_minus - theta_plus
    i0, i1 = n_ext, n_ext + n

    # Psi and K from s = 0 to s = 1 (RK4 on the linear system)
    def rk4_linear(y0, j_from, j_to):
        """Integrate (zeta, t) from node j_from to j_to (either direction); returns arrays over nodes."""
        step = 1 if j_to > j_from else -1
        hh = step * h
        out = {j_from: y0}
        y = np.array(y0, dtype=float)
        for j in range(j_from, j_to, step):
            jm = j if step == 1 else j - 1  # midpoint index between j and j+step
            aa = [span * a_n[j], span * a_m[jm], span * a_n[j + step]]
            bb = [span * b_n[j], span * b_m[jm], span * b_n[j + step]]

            # f is called at once, in the RK4 step of this node only
            def f(y, k):
                z, _ = y
                return np.array([aa[k] * z + bb[k], -span / np.sqrt(2 * z) if z > 0 else np.nan])  # noqa: B023

            k1 = f(y, 0)
            k2 = f(y + hh / 2 * k1, 1)
            k3 = f(y + hh / 2 * k2, 1)
            k4 = f(y + hh * k3, 2)
            y = y + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            out[j + step] = y.copy()
        return out

    # Linear map zeta(1) = Psi zeta(0) + K: two runs of the zeta ODE (zeta0 = 0 and 1).
    def zeta_only(z0):
        z = z0
        for j in range(i0, i1):
            aa = [span * a_n[j], span * a_m[j], span * a_n[j + 1]]
            bb = [span * b_n[j], span * b_m[j], span * b_n[j + 1]]
            k1 = aa[0] * z + bb[0]
            k2 = aa[1] * (z + h / 2 * k1) + bb[1]
            k3 = aa[1] * (z + h / 2 * k2) + bb[1]
            k4 = aa[2] * (z + h * k3) + bb[2]
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return z

    K = zeta_only(0.0)
    psi = zeta_only(1.0) - K
    q_minus = pts["q"][i1]
    dq_minus = pts["dq_dtheta"][i1]
    imp = model.impact(q_minus, dq_minus)
    delta = float(np.asarray(model.phase_row) @ imp.dq)
    denom = 1.0 - delta**2 * psi
    if denom <= 0 or K / denom <= 0:
        raise ValueError(
            f"the zero dynamics have no positive fixed point (delta^2 Psi = {delta**2 * psi:.4f}, K = {K:.4g}): "
            "the gait does not walk"
        )
    zeta_minus = K / denom
    zeta_plus = delta**2 * zeta_minus

    fwd = rk4_linear([zeta_plus, 0.0], i0, len(s) - 1)
    bwd = rk4_linear([zeta_plus, 0.0], i0, 0)
    rows = {**bwd, **fwd}
    zeta = np.array([rows[j][0] for j in range(len(s))])
    time = np.array([rows[j][1] for j in range(len(s))])
    # keep only the contiguous range where zeta stays positive
    good = np.isfinite(zeta) & (zeta > 0) & np.isfinite(time)
    lo, hi = i0, i1
    while lo > 0 and good[lo - 1]:
        lo -= 1
    while hi < len(s) - 1 and good[hi + 1]:
        hi += 1
    if not good[i0 : i1 + 1].all():
        raise ValueError("theta' vanishes during the step: the gait does not reach theta-")
    sl = slice(lo, hi + 1)
    zeta, time = zeta[sl], time[sl]
    dzeta = a_n[sl] * zeta + b_n[sl]
    dth2 = 2 * zeta
    torque = (
        pts["torque_a"][:N][sl] * dzeta[:, None] + pts["torque_b"][:N][sl] * dth2[:, None] + pts["torque_c"][:N][sl]
    )
    grf = pts["grf_a"][:N][sl] * dzeta[:, None] + pts["grf_b"][:N][sl] * dth2[:, None] + pts["grf_c"][:N][sl]
    return NominalOrbit(
        s=s[sl],
        theta=pts["theta"][:N][sl],
        zeta=zeta,
        dzeta=dzeta,
        time=time,
        q=pts["q"][:N][sl],
        dq_dtheta=pts["dq_dtheta"][:N][sl],
        d2q_dtheta2=pts["d2q_dtheta2"][:N][sl],
        torque=torque,
        grf=grf,
        swing_foot=pts["swing_foot"][:N][sl],
        swing_foot_velocity=pts["swing_foot_velocity"][:N][sl] * (-np.sqrt(dth2))[:, None],
        alpha_bar=pts["alpha_bar"][:N][sl],
        beta_bar=pts["beta_bar"][:N][sl],
        gamma_bar=pts["gamma_bar"][:N][sl],
        i_plus=i0 - lo,
        i_minus=i1 - lo,
        theta_plus=float(theta_plus),
        theta_minus=float(theta_minus),
        delta=delta,
        psi=float(psi),
        K=float(K),
        extra={"impulse_per_dtheta": imp.impulse, "lift_per_dtheta": imp.lift_velocity, "n": n},
    )
