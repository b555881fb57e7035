"""Result and error types of the periodic Riccati solvers."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from hinfwalk._hermite import CubicHermite
from hinfwalk._io import atomic_save_npz, atomic_write_json, result_stem

__all__ = ["PeriodicRiccatiSolution", "RiccatiError"]

_KINDS = ("finite_escape", "not_positive_definite", "no_convergence", "not_stabilizing")
_FORMAT = "hinfwalk.riccati.PeriodicRiccatiSolution/1"


class RiccatiError(RuntimeError):
    """No bounded, positive definite, stabilizing periodic solution was found.

    Parameters
    ----------
    kind : {"finite_escape", "not_positive_definite", "no_convergence", "not_stabilizing"}
        What went wrong.
    detail : str
        Human-readable detail (e.g. ``"||P|| > 1e12"``).
    time : float or None
        Time in seconds, in the equation's own clock ``t in [0, T]``, where it
        happened (escape, loss of definiteness), or None.
    gamma : float or None
        The attenuation level ``gamma`` of the H-infinity problem, or None for the
        general solver.

    Attributes
    ----------
    kind, detail, time, gamma
        As given.
    """

    def __init__(self, kind: str, detail: str = "", *, time: float | None = None, gamma: float | None = None) -> None:
        if kind not in _KINDS:
            raise ValueError(f"kind must be one of {_KINDS}; got {kind!r}")
        self.kind = kind
        self.detail = detail
        self.time = None if time is None else float(time)
        self.gamma = None if gamma is None else float(gamma)
        super().__init__(self._message())

    def _message(self) -> str:
        head = "no bounded positive definite periodic solution"
        if self.gamma is not None:
            head += f" for gamma = {self.gamma:.6g}"
        what = {
            "finite_escape": "finite escape",
            "not_positive_definite": "loss of positive definiteness",
            "no_convergence": "no convergence of the periodic fixed-point iteration",
            "not_stabilizing": "the periodic solution is not stabilizing",
        }[self.kind]
        if self.time is not None:
            what += f" at t = {self.time:.4g} s"
        if self.detail:
            what += f" ({self.detail})"
        return f"{head}: {what}"

    def __reduce__(self):
        return (_rebuild_error, (self.kind, self.detail, self.time, self.gamma))


def _rebuild_error(kind, detail, time, gamma):
    return RiccatiError(kind, detail, time=time, gamma=gamma)


@dataclass(frozen=True, eq=False)
class PeriodicRiccatiSolution:
    """Periodic solution of a differential Riccati equation with an impact jump.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Grid in seconds, from 0 (just after the impact, ``0+``) to ``period``
        (just before the next impact, ``T-``).
    P : ndarray, shape (N, n, n)
        Symmetric positive definite solution on the grid (``P`` for the
        backward/control equation (16), ``Z`` for the forward/filter equation (17)).
    dPdt : ndarray, shape (N, n, n)
        Time derivative from the equation's right-hand side on the grid
        (units of ``P`` per second); used for cubic Hermite interpolation.
    period : float
        Period ``T`` in seconds.
    jump : ndarray, shape (n, n)
        Impact matrix ``J`` (``x(0+) = J x(T-)``).
    jump_weight : ndarray, shape (n, n)
        ``W`` in ``P(T-) = J^T P(0+) J + W`` (backward) or
        ``Z(0+) = J Z(T-) J^T + W`` (forward).
    direction : {"backward", "forward"}
    method : {"magnus", "ode"}
    gamma : float or None
        Attenuation level (None for :func:`solve_periodic_dre`).
    eps : float or None
        Regularization ``eps`` (None for :func:`solve_periodic_dre`).
    iterations : int
        Fixed-point iterations used (doubling steps, plus value iterations and
        Newton steps when those were needed).
    converged : bool
        True (a solution is only returned when the iteration converged).
    residual : float
        ``max_k ||dP/dt_FD(t_k) - RHS(t_k)||_F / max(1, ||RHS(t_k)||_F)``, where
        ``dP/dt_FD`` is the eighth-order (nine-point, non-uniform-grid)
        finite-difference derivative of the grid values and ``RHS`` the
        equation's right-hand side. It is an a-posteriori check independent of
        the integrator; it includes the finite-difference truncation error,
        which dominates in fast boundary layers (typically next to the jump).
    periodicity_residual : float
        ``||P(T-) - J^T P(0+) J - W||_F / ||P(T-)||_F`` (backward) or
        ``||Z(0+) - J Z(T-) J^T - W||_F / ||Z(0+)||_F`` (forward).
    jump_margin : float
        Smallest eigenvalue of ``P(T-) - J^T P(0+) J`` (backward) or of
        ``Z(0+) - J Z(T-) J^T`` (forward); the jump condition (23) holds iff >= 0.
    spectral_radius : float
        Spectral radius of the closed-loop monodromy with jump ``monodromy``
        (< 1: the periodic solution is stabilizing).
    monodromy : ndarray, shape (n, n)
        Backward: ``M = Psi J``, ``Psi`` the transition matrix from 0 to T of
        ``A + S P``. Forward: ``M = J Phi``, ``Phi`` the transition matrix from 0
        to T of ``A + Z S``.
    """

    t: np.ndarray
    P: np.ndarray
    dPdt: np.ndarray
    period: float
    jump: np.ndarray
    jump_weight: np.ndarray
    direction: str
    method: str
    gamma: float | None
    eps: float | None
    iterations: int
    converged: bool
    residual: float
    periodicity_residual: float
    jump_margin: float
    spectral_radius: float
    monodromy: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        for name in ("t", "P", "dPdt", "jump", "jump_weight", "monodromy"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __repr__(self) -> str:
        g = "None" if self.gamma is None else f"{self.gamma:.6g}"
        return (
            f"PeriodicRiccatiSolution(n={self.n}, N={self.t.size}, period={self.period:.6g}, "
            f"direction={self.direction!r}, method={self.method!r}, gamma={g}, "
            f"spectral_radius={self.spectral_radius:.4g}, residual={self.residual:.2e})"
        )

    @property
    def n(self) -> int:
        """State dimension."""
        return self.P.shape[-1]

    @cached_property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``P(t_k)``, shape ``(N, n)``, ascending along the last axis."""
        ev = np.linalg.eigvalsh(self.P)
        ev.setflags(write=False)
        return ev

    def __getstate__(self):
        # pickles (the design store) hold the data, not the spline: loading a design does not import scipy.interpolate
        state = dict(self.__dict__)
        state.pop("_spline", None)
        return state

    @cached_property
    def _spline(self):
        return CubicHermite(self.t, self.P, self.dPdt)

    def P_at(self, t) -> np.ndarray:
        """Interpolated solution at arbitrary times.

        Parameters
        ----------
        t : float or array_like
            Time(s) in seconds; wrapped modulo ``period``. Multiples of the period
            (up to a few units of rounding in ``k * period``) give the ``0+``
            value, just after an impact.

        Returns
        -------
        ndarray, shape (n, n) or ``np.shape(t) + (n, n)``
            Cubic Hermite interpolation of the grid values using ``dPdt``
            (fourth-order accurate in the grid spacing), symmetric.
        """
        ta = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(ta)):
            raise ValueError("t must be finite")
        T = self.period
        tw = np.mod(ta, T)
        # k * T computed in floating point may land an ulp below a multiple of T
        snap = (T - tw) <= 8.0 * np.finfo(float).eps * np.maximum(np.abs(ta), T)
        tw = np.where(snap, 0.0, tw)
        return self.interpolate_window(tw)

    def interpolate_window(self, tw) -> np.ndarray:
        """Interpolate at times already in ``[0, period]`` (no wrapping: ``period`` gives ``T-``).

        Parameters
        ----------
        tw : float or array_like
            Times (s), clipped to ``[0, period]``.

        Returns
        -------
        (n, n) or (..., n, n) array
            Symmetrized.
        """
        tw = np.clip(np.asarray(tw, dtype=float), 0.0, self.period)
        val = np.asarray(self._spline(tw))
        return 0.5 * (val + np.swapaxes(val, -1, -2))

    def save(self, path) -> Path:
        """Save to ``<path>.npz`` (arrays) and ``<path>.json`` (scalars), atomically.

        Parameters
        ----------
        path : str or os.PathLike
            Target path; a trailing ``.npz`` is optional.

        Returns
        -------
        pathlib.Path
            The ``.npz`` path.
        """
        base = _base(path)
        npz = base.with_name(base.name + ".npz")
        atomic_save_npz(
            npz,
            t=self.t,
            P=self.P,
            dPdt=self.dPdt,
            jump=self.jump,
            jump_weight=self.jump_weight,
            monodromy=self.monodromy,
        )
        meta = {
            "format": _FORMAT,
            "period": self.period,
            "direction": self.direction,
            "method": self.method,
            "gamma": self.gamma,
            "eps": self.eps,
            "iterations": self.iterations,
            "converged": self.converged,
            "residual": self.residual,
            "periodicity_residual": self.periodicity_residual,
            "jump_margin": self.jump_margin,
            "spectral_radius": self.spectral_radius,
        }
        atomic_write_json(base.with_name(base.name + ".json"), meta)
        return npz

    @classmethod
    def load(cls, path) -> "PeriodicRiccatiSolution":
        """Load a solution written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The path given to :meth:`save` (with or without ``.npz``).

        Returns
        -------
        PeriodicRiccatiSolution

        Raises
        ------
        FileNotFoundError
            If either file is missing.
        ValueError
            If the files are not a saved solution.
        """
        base = _base(path)
        meta = json.loads(base.with_name(base.name + ".json").read_text())
        if meta.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a saved PeriodicRiccatiSolution (format {meta.get('format')!r})")
        with np.load(base.with_name(base.name + ".npz")) as data:
            arrays = {k: data[k] for k in ("t", "P", "dPdt", "jump", "jump_weight", "monodromy")}
        meta.pop("format")
        return cls(**arrays, **meta)

    def plot(self, ax=None):
        """Plot the eigenvalues of ``P(t)`` over one period on a logarithmic axis.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into; a new figure (no pyplot, backend-independent) is
            created if omitted.

        Returns
        -------
        (matplotlib.figure.Figure, matplotlib.axes.Axes)
        """
        if ax is None:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(6.0, 4.0), layout="constrained")
            ax = fig.add_subplot()
        else:
            fig = ax.figure
        ev = self.eigenvalues
        sym_name = "P" if self.direction == "backward" else "Z"
        for i in range(ev.shape[1]):
            ax.plot(self.t, ev[:, i], lw=1.2, label=rf"$\lambda_{{{i + 1}}}$")
        ax.set_yscale("log")
        ax.set_xlim(0.0, self.period)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"eigenvalues of {sym_name}(t)")
        title = f"periodic Riccati solution ({self.direction})"
        if self.gamma is not None:
            title += rf", $\gamma$ = {self.gamma:.4g}"
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        if ev.shape[1] <= 10:
            ax.legend(fontsize="small", ncol=min(5, ev.shape[1]))
        return fig, ax


_base = result_stem
