"""Controllers on moving Poincaré sections: transverse state feedback and H-infinity output feedback.

Every controller finds the phase :math:`\\tau(x)` of a state, the section
:math:`n(\\tau)^T (x - x^*(\\tau)) = 0` it lies on (:class:`SectionProjector`),
and its transverse coordinates :math:`x_\\perp = \\Pi(\\tau)(x - x^*(\\tau))`;
the gains and the nominal input are indexed by that phase, not by the time
since the impact (a disturbance that speeds the motion up moves the reference
with it). The interface the simulator uses (:class:`OrbitalController`):
``n_z`` internal states, ``measures`` (``"state"`` or ``"output"``),
``initial_state``, ``control``, ``derivative`` and ``jump`` (at an impact).
"""

from __future__ import annotations

import numpy as np

from .synthesis import OutputFeedbackDesign, TransverseDesign
from .system import HybridSystem
from .transverse import TransverseLinearization

__all__ = ["SectionProjector", "OrbitalController", "TransverseStateFeedback", "TransverseOutputFeedback", "OpenLoop"]


class SectionProjector:
    """Phase and transverse coordinates of states near an orbit, from the linearization's tables.

    Parameters
    ----------
    lin : TransverseLinearization
    """

    def __init__(self, lin: TransverseLinearization):
        self.lin = lin
        self.t = lin.t
        self.x = lin.x_star
        self.f = lin.f_star
        self.normal = lin.normal
        self.frame = lin.frame
        self.period = lin.period
        self.periodic = not lin.hybrid

    def _xstar(self, k: int, tau: float) -> np.ndarray:
        """Cubic Hermite x*(tau) on [t_k, t_k+1] (the flow as slope)."""
        t0, t1 = self.t[k], self.t[k + 1]
        h = t1 - t0
        s = (tau - t0) / h
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * self.x[k] + h10 * h * self.f[k] + h01 * self.x[k + 1] + h11 * h * self.f[k + 1]

    def _normal(self, k: int, tau: float) -> np.ndarray:
        s = (tau - self.t[k]) / (self.t[k + 1] - self.t[k])
        n = (1 - s) * self.normal[k] + s * self.normal[k + 1]
        return n / np.linalg.norm(n)

    def interval(self, x) -> tuple[int, float]:
        """(grid interval k, weight in [0, 1]) of the phase of ``x``.

        The phase is where ``x`` crosses the moving section near the closest point of the orbit, refined to
        round-off on the Hermite orbit.

        Parameters
        ----------
        x : (N,) array_like
            A state near the orbit.

        Returns
        -------
        (int, float)
        """
        x = np.asarray(x, dtype=float)
        d = x[None, :] - self.x
        s = np.einsum("ki,ki->k", self.normal, d)
        dist = np.einsum("ki,ki->k", d, d)
        # s goes from positive (x ahead of the section) to negative (behind) as tau grows past the phase of x
        cross = np.flatnonzero((s[:-1] >= 0) & (s[1:] <= 0))
        # the sections are whole hyperplanes: only crossings near the closest point of the orbit count
        K = len(self.t)
        k_near = int(np.argmin(dist))
        window = max(3, K // 10)
        gap = np.abs(cross - k_near)
        if self.periodic:
            gap = np.minimum(gap, K - 1 - gap)
        cross = cross[gap <= window]
        if cross.size == 0:
            # before the first section or past the last one: clamp to the nearer end
            return (0, 0.0) if k_near < K // 2 else (K - 2, 1.0)
        k = int(cross[np.argmin(np.minimum(dist[cross], dist[cross + 1]))])
        # Illinois (modified regula falsi) on s(tau) inside the interval, with the Hermite orbit, to round-off:
        # a phase that is exact to round-off keeps the closed loop smooth (finite differences of it are clean)
        lo, hi = self.t[k], self.t[k + 1]
        slo, shi = s[k], s[k + 1]
        if slo == shi:
            return k, 0.0
        tau = lo + (hi - lo) * slo / (slo - shi)
        side = 0
        for _ in range(50):
            st = float(self._normal(k, tau) @ (x - self._xstar(k, tau)))
            if st == 0.0:
                break
            if st > 0:
                lo, slo = tau, st
                if side == 1:
                    shi *= 0.5
                side = 1
            else:
                hi, shi = tau, st
                if side == -1:
                    slo *= 0.5
                side = -1
            new = lo + (hi - lo) * slo / (slo - shi)
            if abs(new - tau) <= 1e-15 * max(1.0, abs(tau)) or hi - lo <= 1e-15 * max(1.0, abs(tau)):
                tau = new
                break
            tau = new
        return k, float((tau - self.t[k]) / (self.t[k + 1] - self.t[k]))

    def project(self, x) -> tuple[float, np.ndarray, int, float]:
        """``(tau, x_perp, k, weight)`` of a state ``x`` (N,).

        Outside the orbit's phase range (before the first section of a hybrid
        orbit, or past the last) the phase is clamped to 0 or ``period``.

        Parameters
        ----------
        x : (N,) array_like
            A state near the orbit.

        Returns
        -------
        tau : float
            Phase (s).
        x_perp : (N-1,) array
            Transverse coordinates.
        k : int
            Grid interval.
        weight : float
            Position in the interval, in [0, 1].
        """
        k, s = self.interval(x)
        tau = (1 - s) * self.t[k] + s * self.t[k + 1]
        frame = (1 - s) * self.frame[k] + s * self.frame[k + 1]
        xp = frame @ (np.asarray(x, float) - self._xstar(k, tau))
        return float(tau), xp, k, s

    def table(self, values: np.ndarray, k: int, s: float) -> np.ndarray:
        """Linear interpolation of a tabulated quantity (K, ...) at (k, s).

        Parameters
        ----------
        values : (K, ...) array
            The table, one entry per grid point.
        k : int
            Grid interval.
        s : float
            Weight in [0, 1].

        Returns
        -------
        array
        """
        return (1 - s) * values[k] + s * values[k + 1]


class OrbitalController:
    """Interface of the controllers the simulator runs (see the module)."""

    n_z: int = 0
    measures: str = "state"
    name: str = "controller"

    def initial_state(self, x0) -> np.ndarray:
        """Internal state at the start (size ``n_z``).

        Parameters
        ----------
        x0 : (N,) array
            The plant's initial state.

        Returns
        -------
        (n_z,) array
        """
        return np.zeros(self.n_z)

    def control(self, t: float, z: np.ndarray, measurement: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        """The input ``u`` (m,) from the internal state and the measurement (the state or the output).

        Parameters
        ----------
        t : float
            Time (s).
        z : (n_z,) array
            Internal state.
        measurement : array
            The state (``measures = "state"``) or the output y = h(x) (``"output"``).

        Returns
        -------
        (m,) array
        """
        raise NotImplementedError

    def derivative(self, t: float, z: np.ndarray, measurement: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``dz/dt`` between samples (size ``n_z``).

        Parameters
        ----------
        t : float
            Time (s).
        z : (n_z,) array
            Internal state.
        measurement : array
            The state or the output.
        u : (m,) array
            The applied input.

        Returns
        -------
        (n_z,) array
        """
        return np.zeros(self.n_z)

    def jump(self, z: np.ndarray) -> np.ndarray:
        """The internal state just after an impact of the plant.

        Parameters
        ----------
        z : (n_z,) array
            The internal state just before.

        Returns
        -------
        (n_z,) array
        """
        return z


class OpenLoop(OrbitalController):
    """The nominal input only, :math:`u = u^*(\\tau(x))` (phase-indexed feedforward; zero for a passive orbit).

    Parameters
    ----------
    lin : TransverseLinearization
    """

    name = "open_loop"

    def __init__(self, lin: TransverseLinearization):
        self.proj = SectionProjector(lin)
        self.lin = lin

    def control(self, t, z, x):
        """The nominal input at the phase of ``x`` (an empty array for a passive orbit).

        Parameters
        ----------
        t : float
            Time (s).
        z : (n_z,) array
            Internal state.
        x : (N,) array
            The measured state.

        Returns
        -------
        (m,) array
        """
        if self.lin.u_star.shape[1] == 0:
            return np.zeros(0)
        _, _, k, s = self.proj.project(x)
        return self.proj.table(self.lin.u_star, k, s)


class TransverseStateFeedback(OrbitalController):
    """:math:`u = u^*(\\tau) - K(\\tau) x_\\perp` with the phase and coordinates of the measured state.

    Parameters
    ----------
    design : TransverseDesign
    limit : float or array_like (m,), optional
        Saturation :math:`|u_i| \\le` ``limit`` (none by default).
    """

    name = "transverse_state_feedback"

    def __init__(self, design: TransverseDesign, *, limit=None):
        self.design = design
        self.lin = design.linearization
        self.proj = SectionProjector(self.lin)
        self.limit = None if limit is None else np.broadcast_to(np.asarray(limit, float), (self.lin.B.shape[2],))

    def control(self, t, z, x):
        """``u = u*(tau) - K(tau) x_perp`` at the phase and coordinates of ``x`` (saturated with ``limit``).

        Parameters
        ----------
        t : float
            Time (s).
        z : (n_z,) array
            Internal state.
        x : (N,) array
            The measured state.

        Returns
        -------
        (m,) array
        """
        _, xp, k, s = self.proj.project(x)
        u = self.proj.table(self.lin.u_star, k, s) - self.proj.table(self.design.gain, k, s) @ xp
        return u if self.limit is None else np.clip(u, -self.limit, self.limit)


class TransverseOutputFeedback(OrbitalController):
    """H-infinity output feedback from ``y = h(x)``: observer of the full state, transverse control law.

    .. math::

        \\dot{\\hat x} = f(\\hat x, u, \\hat w) + L(\\hat\\tau)(y - h(\\hat x)), \\qquad
        u = u^*(\\hat\\tau) - K(\\hat\\tau) \\hat x_\\perp,

    :math:`\\hat w = \\gamma^{-2} B_1^T P_x (\\hat x - x^*(\\hat\\tau))`; at an impact of the plant
    :math:`\\hat x^+ = \\Delta(\\hat x^-)`.

    Parameters
    ----------
    system : HybridSystem
    design : OutputFeedbackDesign
    limit : float or array_like (m,), optional
        Input saturation.
    worst_case : bool
        Include :math:`\\hat w` (the paper's (21)); default True.
    """

    measures = "output"
    name = "transverse_output_feedback"

    def __init__(self, system: HybridSystem, design: OutputFeedbackDesign, *, limit=None, worst_case: bool = True):
        self.system = system
        self.design = design
        self.lin = design.state.linearization
        self.proj = SectionProjector(self.lin)
        self.n_z = system.n_x
        self.worst_case = bool(worst_case)
        m = self.lin.B.shape[2]
        self.limit = None if limit is None else np.broadcast_to(np.asarray(limit, float), (m,))
        self._zero_w = np.zeros(system.n_w)

    def initial_state(self, x0):
        """The estimate starts at ``x0`` (a copy).

        Parameters
        ----------
        x0 : (N,) array_like
            The initial estimate.

        Returns
        -------
        (N,) array
        """
        return np.asarray(x0, dtype=float).copy()

    def control(self, t, z, y):
        """``u = u*(tau^) - K(tau^) x^_perp`` at the estimate ``z`` (saturated with ``limit``).

        Parameters
        ----------
        t : float
            Time (s).
        z : (N,) array
            The estimate x^.
        y : array
            The measured output (not used by the law).

        Returns
        -------
        (m,) array
        """
        _, xp, k, s = self.proj.project(z)
        u = self.proj.table(self.lin.u_star, k, s) - self.proj.table(self.design.state.gain, k, s) @ xp
        return u if self.limit is None else np.clip(u, -self.limit, self.limit)

    def derivative(self, t, z, y, u):
        """The observer's right-hand side (above), with the worst case :math:`\\hat w` if ``worst_case``.

        Parameters
        ----------
        t : float
            Time (s).
        z : (N,) array
            The estimate x^.
        y : array
            The measured output.
        u : (m,) array
            The applied input.

        Returns
        -------
        (N,) array
        """
        tau, _, k, s = self.proj.project(z)
        L = self.proj.table(self.design.observer_gain, k, s)
        innov = np.asarray(y, float) - self.system.output(z)[0]
        w, uu = self._zero_w, np.asarray(u, float)
        if self.worst_case:
            wh = self.proj.table(self.design.worst_case_gain, k, s) @ (z - self.proj._xstar(k, tau))
            if self.design.disturbance == "w":
                w = self.design.state.sigma_w * wh
            else:
                uu = uu + self.design.state.sigma_w * wh
        return self.system.flow(z, uu, w) + L @ innov

    def jump(self, z):
        """:math:`\\hat x^+ = \\Delta(\\hat x^-)` for a hybrid plant; unchanged otherwise.

        Parameters
        ----------
        z : (N,) array
            The estimate just before the plant's impact.

        Returns
        -------
        (N,) array
        """
        if self.system.hybrid:
            return self.system.reset(z)[0]
        return z
