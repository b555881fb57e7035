"""Periodic orbits by shooting, their return-map Jacobian and Floquet multipliers.

For a hybrid system the return map sends a state ``x0`` just after an impact
to the state just after the next impact,

.. math::

    P(x_0) = \\Delta\\big(\\varphi(T(x_0), x_0)\\big), \\qquad
    \\frac{\\partial P}{\\partial x_0} = \\Delta_x \\Big(I - \\frac{f^- \\nabla g^T}{\\nabla g^T f^-}\\Big) \\Phi(T),

with :math:`T(x_0)` the impact time and :math:`\\Phi` the transition matrix of the
variational equation (exact, integrated with the flow). A smooth system is
treated alike with a Poincaré section ``n_s^T (x - x_s) = 0`` as the guard and
the identity as the reset. Shooting is Newton's method on ``P(x0) - x0 = 0``
with the exact Jacobian, by least squares so that a family of orbits (a
conservative system) converges to a nearby member; components of ``x0`` can be
held fixed (``fixed=``) to pick one.

For an autonomous system the Jacobian has the eigenvalue 0 along the flow
(``f(x0)``); the other N - 1 are the Floquet multipliers of the orbit (the
eigenvalues of the Poincaré map), computed on the hyperplane orthogonal to the
flow at ``x0``. With a feedforward input ``u(t)`` (``t`` the time since the
impact) the map is not invariant under shifts along the flow and all N
eigenvalues are kept.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline
from scipy.linalg import null_space

from .._io import atomic_save_npz, atomic_write_json, result_stem
from .._validation import check_positive
from .flow import Guard, integrate_segment, saltation, system_guard
from .system import HybridSystem

__all__ = ["PeriodicOrbit", "OrbitError", "find_orbit", "periodic_orbit", "return_map"]

_FORMAT = "hinfwalk.orbital.PeriodicOrbit/1"


class OrbitError(RuntimeError):
    """Shooting did not converge, or the motion from the given state is not periodic."""


@dataclass(frozen=True, eq=False)
class PeriodicOrbit:
    """A periodic orbit of a :class:`HybridSystem`, sampled on a time grid.

    Attributes
    ----------
    t : ndarray (K,)
        Times from 0 (just after the impact, or on the section) to ``period`` (just before the next).
    x : ndarray (K, N)
        States on the grid.
    u : ndarray (K, m)
        Nominal input on the grid (zero without feedforward).
    f : ndarray (K, N)
        Flow ``f(x, u, 0)`` on the grid (the orbit's tangent, per second).
    period : float
        Period ``T`` (s).
    x0 : ndarray (N,)
        State at ``t = 0`` (post-impact).
    x_minus : ndarray (N,)
        State at ``t = T`` (pre-impact; equals ``x0`` for a smooth system).
    return_jacobian : ndarray (N, N)
        :math:`\\partial P/\\partial x_0` (see the module).
    multipliers : ndarray complex
        Floquet multipliers by decreasing modulus (N - 1 for an autonomous system, N with feedforward).
    residual : float
        :math:`\\max |P(x_0) - x_0|`.
    hybrid : bool
    autonomous : bool
        False if a feedforward input of time was used.
    section_normal : ndarray (N,) or None
        For a smooth orbit, the normal of the shooting section through ``x0``.
    meta : dict
        ``iterations``, tolerances.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    f: np.ndarray
    period: float
    x0: np.ndarray
    x_minus: np.ndarray
    return_jacobian: np.ndarray
    multipliers: np.ndarray
    residual: float
    hybrid: bool
    autonomous: bool
    section_normal: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def spectral_radius(self) -> float:
        """Largest modulus of the Floquet multipliers (< 1: the orbit is exponentially stable)."""
        return float(np.abs(self.multipliers).max()) if self.multipliers.size else 0.0

    def state_at(self, t) -> np.ndarray:
        """States at times ``t`` in ``[0, period]`` by cubic Hermite interpolation (with the flow as slope): (k, N).

        Parameters
        ----------
        t : float or (k,) array_like
            Times (s), clipped to ``[0, period]``.

        Returns
        -------
        (k, N) array (or (N,) for a scalar t)
        """
        return CubicHermiteSpline(self.t, self.x, self.f, axis=0)(np.clip(np.asarray(t, float), 0.0, self.period))

    def input_at(self, t) -> np.ndarray:
        """Nominal input at times ``t`` (cubic spline of the samples): (k, m).

        Parameters
        ----------
        t : float or (k,) array_like
            Times (s), clipped to ``[0, period]``.

        Returns
        -------
        (k, m) array (or (m,) for a scalar t)
        """
        if self.u.shape[1] == 0:
            return np.zeros(np.shape(t) + (0,))
        return CubicSpline(self.t, self.u, axis=0)(np.clip(np.asarray(t, float), 0.0, self.period))

    def save(self, path) -> Path:
        """Write ``<path>.npz`` and ``<path>.json`` atomically; returns the ``.npz`` path.

        Parameters
        ----------
        path : str or Path
            The stem (a ``.npz`` or ``.json`` suffix is dropped).

        Returns
        -------
        Path
        """
        stem = result_stem(path)
        arrays = dict(
            t=self.t,
            x=self.x,
            u=self.u,
            f=self.f,
            x0=self.x0,
            x_minus=self.x_minus,
            return_jacobian=self.return_jacobian,
            multipliers=self.multipliers,
        )
        if self.section_normal is not None:
            arrays["section_normal"] = self.section_normal
        npz = atomic_save_npz(stem.with_name(stem.name + ".npz"), **arrays)
        atomic_write_json(
            stem.with_name(stem.name + ".json"),
            {
                "format": _FORMAT,
                "period": self.period,
                "residual": self.residual,
                "hybrid": self.hybrid,
                "autonomous": self.autonomous,
                "meta": self.meta,
            },
        )
        return npz

    @classmethod
    def load(cls, path) -> "PeriodicOrbit":
        """Read an orbit written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The stem (or either file).

        Returns
        -------
        PeriodicOrbit

        Raises
        ------
        ValueError
            If the files are not a saved orbit.
        """
        stem = result_stem(path)
        info = json.loads(stem.with_name(stem.name + ".json").read_text())
        if info.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a saved PeriodicOrbit (format {info.get('format')!r})")
        with np.load(stem.with_name(stem.name + ".npz")) as d:
            arrays = {k: d[k] for k in d.files}
        arrays.setdefault("section_normal", None)
        return cls(
            **arrays,
            period=info["period"],
            residual=info["residual"],
            hybrid=info["hybrid"],
            autonomous=info["autonomous"],
            meta=info["meta"],
        )


def _section_guard(x_s: np.ndarray, normal: np.ndarray) -> Guard:
    return Guard(value=lambda x: (float(normal @ (x - x_s)), normal), direction=1)


def return_map(
    system: HybridSystem,
    x0,
    *,
    feedforward=None,
    section=None,
    t_max: float = 100.0,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    variational: bool = True,
):
    """One application of the return map and its Jacobian.

    Parameters
    ----------
    system : HybridSystem
    x0 : array_like (N,)
        Post-impact state (hybrid) or a state near the section (smooth).
    feedforward : callable t -> ndarray (m,), optional
        Input along the step, ``t`` the time since the impact.
    section : (x_s, normal), optional
        The section of a smooth system (required for a smooth system).
    t_max : float
        Longest step (s).
    rtol, atol : float
        Integration tolerances.
    variational : bool
        Compute the Jacobian.

    Returns
    -------
    (x_next (N,), jacobian (N, N) or None, segment)
    """
    if system.hybrid:
        guard = system_guard(system)
    else:
        if section is None:
            raise ValueError("section=(x_s, normal) is required for a smooth system")
        guard = _section_guard(*section)
    seg = integrate_segment(
        system, x0, (0.0, t_max), u=feedforward, guard=guard, variational=variational, rtol=rtol, atol=atol
    )
    if not seg.event:
        raise OrbitError(
            f"no {'impact' if system.hybrid else 'section crossing'} within "
            f"t_max = {t_max:g} s from x0 = {np.round(seg.x0, 6).tolist()}"
        )
    xm = seg.x_end
    um = None if feedforward is None else feedforward(seg.t_end)
    f_minus = system.flow(xm, um)
    if system.hybrid:
        x_next, dreset = system.reset(xm)
        _, gx = system.guard(xm)
    else:
        x_next, dreset = xm.copy(), np.eye(system.n_x)
        gx = section[1]
    jac = saltation(dreset, f_minus, None, gx) @ seg.transition if variational else None
    return x_next, jac, seg


def _nontrivial(jac: np.ndarray, f0: np.ndarray) -> np.ndarray:
    """Eigenvalues of the return-map Jacobian on the hyperplane orthogonal to the flow ``f0`` (drops the 0 along f0)."""
    n0 = f0 / np.linalg.norm(f0)
    E = null_space(n0[None, :])
    proj = np.eye(f0.size) - np.outer(f0, n0) / (n0 @ f0)
    ev = np.linalg.eigvals(E.T @ proj @ jac @ E)
    return ev[np.argsort(-np.abs(ev), kind="stable")]


def periodic_orbit(
    system: HybridSystem,
    x0,
    *,
    feedforward=None,
    section=None,
    n_grid: int = 2001,
    t_max: float = 100.0,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    tol: float = 1e-8,
    meta: dict | None = None,
) -> PeriodicOrbit:
    """The orbit through ``x0`` (already a fixed point of the return map), sampled on a grid.

    Parameters
    ----------
    system : HybridSystem
    x0 : array_like (N,)
    feedforward, section, t_max, rtol, atol
        As for :func:`return_map`.
    n_grid : int
        Grid points over the period (>= 11).
    tol : float
        Largest accepted :math:`|P(x_0) - x_0|`; above it :class:`OrbitError`.
    meta : dict, optional
        Stored in the result.

    Returns
    -------
    PeriodicOrbit
    """
    if int(n_grid) != n_grid or n_grid < 11:
        raise ValueError(f"n_grid must be an integer >= 11; got {n_grid!r}")
    x0 = np.asarray(x0, dtype=float).reshape(system.n_x)
    x_next, jac, seg = return_map(
        system, x0, feedforward=feedforward, section=section, t_max=t_max, rtol=rtol, atol=atol
    )
    residual = float(np.abs(x_next - x0).max())
    if residual > tol:
        raise OrbitError(f"the motion from x0 is not periodic: |P(x0) - x0| = {residual:.3g} > tol = {tol:g}")
    T = seg.t_end
    t = np.linspace(0.0, T, int(n_grid))
    x = seg.state(t)
    x[0], x[-1] = x0, seg.x_end
    u = (
        np.array([feedforward(tk) for tk in t]).reshape(len(t), system.n_u)
        if feedforward is not None
        else np.zeros((len(t), system.n_u))
    )
    f = np.array([system.flow(xk, uk) for xk, uk in zip(x, u)])
    autonomous = feedforward is None
    mult = _nontrivial(jac, f[0]) if autonomous else np.sort_complex(np.linalg.eigvals(jac))[::-1]
    if not autonomous:
        mult = mult[np.argsort(-np.abs(mult), kind="stable")]
    return PeriodicOrbit(
        t=t,
        x=x,
        u=u,
        f=f,
        period=float(T),
        x0=x0,
        x_minus=seg.x_end.copy(),
        return_jacobian=jac,
        multipliers=mult,
        residual=residual,
        hybrid=system.hybrid,
        autonomous=autonomous,
        section_normal=None if section is None else np.asarray(section[1], float),
        meta=dict(meta or {}, rtol=rtol, atol=atol),
    )


def find_orbit(
    system: HybridSystem,
    x0,
    *,
    feedforward=None,
    section_normal=None,
    fixed=(),
    tol: float = 1e-11,
    max_iter: int = 30,
    n_grid: int = 2001,
    t_max: float = 100.0,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> PeriodicOrbit:
    """Periodic orbit by Newton shooting on the return map, from a guess ``x0``.

    Parameters
    ----------
    system : HybridSystem
    x0 : array_like (N,)
        Guess of the post-impact state (hybrid) or of a state on the orbit (smooth).
    feedforward : callable t -> ndarray (m,), optional
        Nominal input along the step (``t`` since the impact).
    section_normal : array_like (N,), optional
        Smooth systems: the normal of the shooting section through ``x0`` (default: the flow at ``x0``).
    fixed : sequence of int
        Components of ``x0`` held at their given values (to pick one orbit of a family).
    tol : float
        Convergence: :math:`\\max|P(x_0) - x_0| \\le` ``tol``.
    max_iter : int
        Newton iterations.
    n_grid, t_max, rtol, atol
        As for :func:`periodic_orbit`.

    Returns
    -------
    PeriodicOrbit

    Raises
    ------
    OrbitError
        If Newton's method does not reach ``tol``.
    """
    n = system.n_x
    x = np.array(x0, dtype=float).reshape(n)
    check_positive(tol, "tol")
    fixed = sorted({int(i) for i in fixed})
    if any(i < 0 or i >= n for i in fixed):
        raise ValueError(f"fixed must hold state indices in [0, {n - 1}]; got {fixed}")
    free = [i for i in range(n) if i not in fixed]
    section = None
    if not system.hybrid:
        normal = system.flow(x) if section_normal is None else np.asarray(section_normal, float).reshape(n)
        nn = np.linalg.norm(normal)
        if nn == 0:
            raise ValueError("section_normal must be nonzero (and the flow at x0 must not vanish)")
        section = (x.copy(), normal / nn)
    history = []
    for it in range(int(max_iter) + 1):
        x_next, jac, _ = return_map(
            system, x, feedforward=feedforward, section=section, t_max=t_max, rtol=rtol, atol=atol
        )
        r = x_next - x
        err = float(np.abs(r).max())
        history.append(err)
        if err <= tol:
            return periodic_orbit(
                system,
                x,
                feedforward=feedforward,
                section=section,
                n_grid=n_grid,
                t_max=t_max,
                rtol=rtol,
                atol=atol,
                tol=max(10 * tol, 1e-10),
                meta={"iterations": it, "history": history},
            )
        if it == max_iter:
            break
        G = (jac - np.eye(n))[:, free]
        step = np.linalg.lstsq(G, -r, rcond=1e-12)[0]
        # backtracking on the residual keeps a poor first guess from jumping off the basin of the guard
        lam = 1.0
        for _ in range(6):
            trial = x.copy()
            trial[free] += lam * step
            try:
                xn2, _, _ = return_map(
                    system,
                    trial,
                    feedforward=feedforward,
                    section=section,
                    t_max=t_max,
                    rtol=rtol,
                    atol=atol,
                    variational=False,
                )
                if np.abs(xn2 - trial).max() < err or lam < 0.1:
                    break
            except OrbitError:
                pass
            lam *= 0.5
        x = trial
    raise OrbitError(
        f"shooting did not converge in {max_iter} iterations: |P(x0) - x0| = "
        f"{history[-1]:.3g} > tol = {tol:g} (history {['%.2g' % h for h in history]})"
    )
