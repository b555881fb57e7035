"""Transverse linearization of a periodic orbit on moving Poincaré sections, with the impact jump.

The orbit :math:`x^*(\\tau)`, :math:`\\tau \\in [0, T]`, carries a moving
hyperplane section :math:`S(\\tau) = \\{x : n(\\tau)^T (x - x^*(\\tau)) = 0\\}`
with unit normal :math:`n(\\tau)`: ``section="orthogonal"`` takes the orbit's
tangent, :math:`n = f^*/|f^*|`; ``section="phase"`` the gradient of a phase
function :math:`\\theta(x)` (the sections are then the level sets
:math:`\\theta(x) = \\theta(x^*(\\tau))` to first order). A state near the orbit
has the phase :math:`\\tau(x)` of the section it lies on and the transverse
coordinates

.. math::

    x_\\perp = \\Pi(\\tau) (x - x^*(\\tau)) \\in \\mathbb{R}^{N-1},

where the rows of :math:`\\Pi(\\tau)` are an orthonormal basis of the section,
carried along the orbit by parallel transport (so :math:`\\Pi' \\Pi^T \\approx 0`;
the term is kept, computed from the tabulated frames). Linearizing
:math:`\\dot x = f(x, u^*(\\tau) + \\delta u, w)` with the phase rate
:math:`\\dot\\tau = n^T \\dot x / (n^T f^* - n'^T (x - x^*))` gives

.. math::

    \\dot x_\\perp = A_\\perp x_\\perp + B_\\perp \\delta u + B_{w\\perp} w, \\qquad
    A_\\perp = \\Pi' \\Pi^T + \\Pi A \\Pi^T - \\frac{\\Pi f^* \\,(n^T A + n'^T)\\Pi^T}{n^T f^*}, \\qquad
    B_\\perp = \\Pi \\Big(I - \\frac{f^* n^T}{n^T f^*}\\Big) B,

with :math:`A = f_x`, :math:`B = f_u` on the orbit (for orthogonal sections
:math:`\\Pi f^* = 0` and the last term vanishes). At the impact the transverse
state jumps, :math:`x_\\perp^+ = F x_\\perp^-`,

.. math::

    F = \\Pi(0) \\Big(I - \\frac{f^+ n(0)^T}{n(0)^T f^+}\\Big) \\Delta_x
        \\Big(I - \\frac{f^- \\nabla g^T}{\\nabla g^T f^-}\\Big) \\Pi(T)^T

(for a smooth orbit the reset and its saltation are the identity: ``F`` only
moves from the section at ``T`` to the one at 0). The monodromy
:math:`F \\Psi(T)` of the transverse system has the orbit's Floquet multipliers
as eigenvalues (tested).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.linalg import null_space

from .._io import atomic_save_npz, atomic_write_json, result_stem
from .flow import saltation
from .orbit import PeriodicOrbit
from .system import HybridSystem

__all__ = ["TransverseLinearization", "linearize_transverse", "transport_frames", "SECTIONS"]

SECTIONS = ("orthogonal", "phase")
_FORMAT = "hinfwalk.orbital.TransverseLinearization/1"
_ARRAYS = (
    "t",
    "x_star",
    "u_star",
    "f_star",
    "normal",
    "frame",
    "coordinate_jacobian",
    "A",
    "B",
    "Bw",
    "F",
    "A_full",
    "B_full",
    "Bw_full",
    "reset_jacobian",
)


@dataclass(frozen=True, eq=False)
class TransverseLinearization:
    """The linear periodic system of the transverse dynamics on a time grid, with its jump.

    Attributes
    ----------
    t : ndarray (K,)
        Phase grid :math:`\\tau` (s), 0 (post-impact) to ``period`` (pre-impact).
    x_star, u_star, f_star : ndarray (K, N), (K, m), (K, N)
        Orbit state, nominal input and flow on the grid.
    normal : ndarray (K, N)
        Unit section normals :math:`n(\\tau)`.
    frame : ndarray (K, N-1, N)
        :math:`\\Pi(\\tau)`.
    coordinate_jacobian : ndarray (K, N-1, N)
        :math:`\\partial x_\\perp / \\partial x = \\Pi (I - f^* n^T / n^T f^*)` on the orbit.
    A : ndarray (K, N-1, N-1)
    B : ndarray (K, N-1, m)
    Bw : ndarray (K, N-1, p)
    F : ndarray (N-1, N-1)
        Jump of the transverse state.
    A_full, B_full, Bw_full : ndarray (K, N, N), (K, N, m), (K, N, p)
        The full-state linearization along the orbit (for the observer of the output feedback).
    reset_jacobian : ndarray (N, N)
        :math:`\\Delta_x` at the pre-impact state (identity for a smooth orbit).
    period : float
    section : str
        ``"orthogonal"`` or ``"phase"``.
    hybrid : bool
    meta : dict
    """

    t: np.ndarray
    x_star: np.ndarray
    u_star: np.ndarray
    f_star: np.ndarray
    normal: np.ndarray
    frame: np.ndarray
    coordinate_jacobian: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Bw: np.ndarray
    F: np.ndarray
    A_full: np.ndarray
    B_full: np.ndarray
    Bw_full: np.ndarray
    reset_jacobian: np.ndarray
    period: float
    section: str
    hybrid: bool
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of transverse states, N - 1."""
        return int(self.A.shape[1])

    def sampled(self, name: str):
        """``(t, values)`` of a tabulated matrix, the sampled form :mod:`hinfwalk.riccati` takes.

        Parameters
        ----------
        name : str
            An attribute holding a table on the grid (``"A"``, ``"B"``, ``"Bw"``, ...).

        Returns
        -------
        ((K,) array, (K, ...) array)
        """
        return self.t, getattr(self, name)

    def transition(self, gain=None, *, rtol: float = 1e-10) -> np.ndarray:
        """Transition matrix :math:`\\Psi(T, 0)` of :math:`A_\\perp - B_\\perp K` (cubic splines of the tables).

        Parameters
        ----------
        gain : ndarray (K, m, N-1), optional
            State feedback :math:`\\delta u = -K x_\\perp` on the grid (none: the open loop).
        rtol : float
            Relative tolerance of the integration.

        Returns
        -------
        ndarray (N-1, N-1)
        """
        Acl = self.A if gain is None else self.A - np.einsum("kij,kjl->kil", self.B, np.asarray(gain, float))
        spl = CubicSpline(self.t, Acl, axis=0)
        m = self.n

        def rhs(t, y):
            return (spl(t) @ y.reshape(m, m)).ravel()

        sol = solve_ivp(rhs, (0.0, self.period), np.eye(m).ravel(), method="DOP853", rtol=rtol, atol=rtol * 1e-2)
        return sol.y[:, -1].reshape(m, m)

    def monodromy(self, gain=None, *, rtol: float = 1e-10) -> np.ndarray:
        """:math:`F \\Psi(T, 0)`: the linearized Poincaré map of the transverse state (N-1, N-1).

        Parameters
        ----------
        gain : ndarray (K, m, N-1), optional
            State feedback on the grid (none: the open loop), as for :meth:`transition`.
        rtol : float
            Relative tolerance of the integration.

        Returns
        -------
        ndarray (N-1, N-1)
        """
        return self.F @ self.transition(gain, rtol=rtol)

    def multipliers(self, gain=None, *, rtol: float = 1e-10) -> np.ndarray:
        """Eigenvalues of :meth:`monodromy`, by decreasing modulus.

        Parameters
        ----------
        gain : ndarray (K, m, N-1), optional
            State feedback on the grid (none: the open loop).
        rtol : float
            Relative tolerance of the integration.

        Returns
        -------
        ndarray complex (N-1,)
        """
        ev = np.linalg.eigvals(self.monodromy(gain, rtol=rtol))
        return ev[np.argsort(-np.abs(ev), kind="stable")]

    def save(self, path) -> Path:
        """Write ``<path>.npz`` and ``<path>.json`` atomically; returns the ``.npz`` path.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        Path
        """
        stem = result_stem(path)
        npz = atomic_save_npz(stem.with_name(stem.name + ".npz"), **{k: getattr(self, k) for k in _ARRAYS})
        atomic_write_json(
            stem.with_name(stem.name + ".json"),
            {
                "format": _FORMAT,
                "period": self.period,
                "section": self.section,
                "hybrid": self.hybrid,
                "meta": self.meta,
            },
        )
        return npz

    @classmethod
    def load(cls, path) -> "TransverseLinearization":
        """Read a linearization written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The stem.

        Returns
        -------
        TransverseLinearization

        Raises
        ------
        ValueError
            If the files are not a saved linearization.
        """
        stem = result_stem(path)
        info = json.loads(stem.with_name(stem.name + ".json").read_text())
        if info.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a saved TransverseLinearization (format {info.get('format')!r})")
        with np.load(stem.with_name(stem.name + ".npz")) as d:
            arrays = {k: d[k] for k in _ARRAYS}
        return cls(**arrays, period=info["period"], section=info["section"], hybrid=info["hybrid"], meta=info["meta"])


def transport_frames(normal: np.ndarray) -> np.ndarray:
    """Orthonormal bases of the hyperplanes orthogonal to ``normal[k]``, carried by parallel transport.

    From one grid point to the next the basis is turned by the rotation in the
    plane of :math:`n_k, n_{k+1}` that takes :math:`n_k` to :math:`n_{k+1}`,

    .. math::

        R = I + (b a^T - a b^T) + \\frac{(b a^T - a b^T)^2}{1 + a^T b}, \\quad a = n_k,\\ b = n_{k+1},

    the discrete form of :math:`E' = -n n'^T E` (so :math:`\\Pi' \\Pi^T = 0`).

    Parameters
    ----------
    normal : ndarray (K, N)
        Unit normals.

    Returns
    -------
    ndarray (K, N-1, N)
        The frames :math:`\\Pi_k` (rows: the basis vectors).
    """
    K, N = normal.shape
    E = null_space(normal[0][None, :])  # (N, N-1)
    out = np.empty((K, N - 1, N))
    out[0] = E.T
    eye = np.eye(N)
    for k in range(K - 1):
        a, b = normal[k], normal[k + 1]
        c = float(a @ b)
        if c <= -0.9:
            raise ValueError(
                f"the section normal turns by more than 150 degrees between grid points {k} and {k + 1}: refine the "
                "grid"
            )
        W = np.outer(b, a) - np.outer(a, b)
        E = (eye + W + W @ W / (1.0 + c)) @ E
        if k % 64 == 63:  # re-orthonormalize against round-off (polar factor keeps the transport)
            U, _, Vt = np.linalg.svd(E - np.outer(b, b @ E), full_matrices=False)
            E = U @ Vt
        out[k + 1] = E.T
    return out


def _phase_gradient(phase, n: int):
    """(grad, hessian) NumPy evaluators of a phase: a casadi.Function x -> scalar, or a constant row vector."""
    if isinstance(phase, ca.Function):
        x = ca.SX.sym("x", n)
        th = phase(x)
        if th.numel() != 1:
            raise ValueError(f"phase must return a scalar; it returns {th.shape}")
        g = ca.gradient(th, x)
        fn = ca.Function("phase_derivatives", [x], [g, ca.jacobian(g, x)])
        return lambda xk: tuple(np.array(v) for v in fn(xk))
    c = np.asarray(phase, dtype=float).reshape(-1)
    if c.size != n or not np.any(c):
        raise ValueError(f"phase must be a casadi.Function of x or a nonzero vector of {n} weights (theta = c . x)")
    return lambda xk: (c[:, None], np.zeros((n, n)))


def linearize_transverse(
    system: HybridSystem, orbit: PeriodicOrbit, *, section: str = "orthogonal", phase=None
) -> TransverseLinearization:
    """Transverse linearization of ``orbit`` on moving sections (see the module).

    Parameters
    ----------
    system : HybridSystem
    orbit : PeriodicOrbit
        Its grid is the linearization's grid.
    section : {"orthogonal", "phase"}
        Section normals: the orbit's tangent, or the gradient of ``phase``.
    phase : casadi.Function x -> scalar, or array_like (N,), optional
        The phase function for ``section="phase"`` (a vector ``c`` means :math:`\\theta = c^T x`).

    Returns
    -------
    TransverseLinearization
    """
    if section not in SECTIONS:
        raise ValueError(f"section must be one of {SECTIONS}; got {section!r}")
    if section == "phase" and phase is None:
        raise ValueError("section='phase' needs phase= (a casadi.Function of x or a vector of weights)")
    if orbit.x.shape[1] != system.n_x:
        raise ValueError(f"orbit has {orbit.x.shape[1]} states, the system {system.n_x}")
    t, X, U, Fs = orbit.t, orbit.x, orbit.u, orbit.f
    K, N = X.shape
    jm = system.functions["flow_jacobians"].map(K)
    f_, A_, B_, Bw_ = jm(X.T, U.T, np.zeros((system.n_w, K)))
    A = np.array(A_).reshape(N, K, N).transpose(1, 0, 2)
    B = np.array(B_).reshape(N, K, system.n_u).transpose(1, 0, 2) if system.n_u else np.zeros((K, N, 0))
    Bw = np.array(Bw_).reshape(N, K, system.n_w).transpose(1, 0, 2) if system.n_w else np.zeros((K, N, 0))
    if section == "orthogonal":
        nrm = Fs / np.linalg.norm(Fs, axis=1, keepdims=True)
        dn = np.zeros_like(nrm)  # multiplies Pi f = 0: not needed
    else:
        der = _phase_gradient(phase, N)
        nrm = np.empty_like(X)
        dn = np.empty_like(X)
        for k in range(K):
            g, H = der(X[k])
            g = g.ravel()
            gn = np.linalg.norm(g)
            nk = g / gn
            nrm[k] = nk
            dn[k] = (np.eye(N) - np.outer(nk, nk)) @ (H @ Fs[k]) / gn
    nf = np.einsum("ki,ki->k", nrm, Fs)
    # orient every normal along the motion (n . f > 0): the phase then grows through the sections
    sign = np.where(nf < 0, -1.0, 1.0)
    if np.any(sign != sign[0]):
        raise ValueError("a section becomes tangent to the orbit (n . f changes sign along it): choose another phase")
    nrm, dn, nf = nrm * sign[:, None], dn * sign[:, None], nf * sign
    if np.any(np.abs(nf) < 1e-9 * np.linalg.norm(Fs, axis=1)):
        raise ValueError("a section is tangent to the orbit (n . f = 0): choose another phase")
    Pi = transport_frames(nrm)
    dPi = CubicSpline(t, Pi, axis=0)(t, 1)
    PiT = np.swapaxes(Pi, 1, 2)
    Pf = np.einsum("kij,kj->ki", Pi, Fs)  # Pi f*
    proj = np.eye(N)[None] - np.einsum("ki,kj->kij", Fs, nrm) / nf[:, None, None]  # I - f n^T / n^T f
    Lx = Pi @ proj
    nA = np.einsum("ki,kij->kj", nrm, A) + dn
    A_perp = (
        dPi @ PiT + Pi @ A @ PiT - np.einsum("ki,kj->kij", Pf, np.einsum("kj,kjl->kl", nA, PiT)) / nf[:, None, None]
    )
    B_perp = Lx @ B
    Bw_perp = Lx @ Bw
    if system.hybrid:
        xm = orbit.x_minus
        _, dreset = system.reset(xm)
        _, gx = system.guard(xm)
        S = saltation(dreset, Fs[-1], None, gx)
    else:
        dreset = np.eye(N)
        S = np.eye(N)
    F = Lx[0] @ S @ PiT[-1]
    return TransverseLinearization(
        t=t.copy(),
        x_star=X.copy(),
        u_star=U.copy(),
        f_star=Fs.copy(),
        normal=nrm,
        frame=Pi,
        coordinate_jacobian=Lx,
        A=A_perp,
        B=B_perp,
        Bw=Bw_perp,
        F=F,
        A_full=A,
        B_full=B,
        Bw_full=Bw,
        reset_jacobian=dreset,
        period=float(orbit.period),
        section=section,
        hybrid=system.hybrid,
        meta={"grid": int(K), "orbit_residual": float(orbit.residual)},
    )
