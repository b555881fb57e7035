"""Floquet / Poincaré certificates of a closed loop, and the check by a nonlinear simulation.

The closed-loop Poincaré map is taken on the section through the orbit's
start, :math:`S(0)`: a point of it is given by its transverse coordinates
:math:`\\xi` (``x = x^*(0) + \\Pi(0)^T \\xi``) and, for a dynamic controller, its
internal-state error :math:`e = z - x` (an observer's estimation error). The
map sends it to the next return: for a hybrid orbit the state just after the
next impact, read in transverse coordinates through
:math:`\\xi' = L_x(0)(x^+ - x^*(0))` (the projection along the flow onto
:math:`S(0)`, exact to first order); for a smooth orbit the next crossing of
the hyperplane :math:`S(0)`. Its Jacobian is taken by central differences of
simulated returns (continuous closed loop); the orbit is exponentially stable
when its spectral radius is below 1. For a state feedback the Jacobian's
eigenvalues must agree with the design's linear multipliers (tested).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .control import OrbitalController
from .simulate import simulate
from .system import HybridSystem
from .transverse import TransverseLinearization

__all__ = ["FloquetCertificate", "poincare_certificate", "closed_loop_return", "deviation_check", "DeviationCheck"]


@dataclass(frozen=True)
class FloquetCertificate:
    """Jacobian of the closed-loop Poincaré map at the orbit and its eigenvalues.

    Attributes
    ----------
    matrix : ndarray (M, M)
        :math:`\\partial(\\xi', e')/\\partial(\\xi, e)`, M = N - 1 + n_z.
    eigenvalues : ndarray complex (M,)
        By decreasing modulus.
    spectral_radius : float
    fixed_point_residual : float
        :math:`\\max|P(0) - 0|`.
    step : float
        Finite-difference step.
    meta : dict
    """

    matrix: np.ndarray
    eigenvalues: np.ndarray
    spectral_radius: float
    fixed_point_residual: float
    step: float
    meta: dict = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        """True if the spectral radius is below 1."""
        return self.spectral_radius < 1.0


def closed_loop_return(
    system: HybridSystem,
    lin: TransverseLinearization,
    controller: OrbitalController | None,
    xi,
    e=None,
    *,
    dt: float = 1e-3,
    sample_time=None,
    t_max: float | None = None,
):
    """One return of the closed loop from :math:`(\\xi, e)` on :math:`S(0)` (see the module).

    Parameters
    ----------
    system : HybridSystem
        The plant.
    lin : TransverseLinearization
        The orbit's linearization (its first section S(0) and its frame).
    controller : OrbitalController or None
        The controller; None: open loop.
    xi : (N-1,) array_like
        Transverse coordinates of the start on S(0).
    e : (n_z,) array_like, optional
        The controller state's initial error (internal state = start + e); default zero.
    dt : float
        Integration step (s).
    sample_time : float, optional
        Controller sample time (s); None: continuous.
    t_max : float, optional
        Longest time to wait for the return (s); default three periods.

    Returns
    -------
    (xi_next (N-1,), e_next (n_z,), return time (s)) or None if there is no return within ``t_max``.
    """
    x0 = lin.x_star[0] + lin.frame[0].T @ np.asarray(xi, float)
    nz = controller.n_z if controller is not None else 0
    z0 = None
    if nz:
        z0 = x0 + (np.zeros(nz) if e is None else np.asarray(e, float))
    t_max = 3.0 * lin.period if t_max is None else t_max
    if system.hybrid:
        run = simulate(
            system, x0, controller=controller, t_final=t_max, impacts=1, dt=dt, sample_time=sample_time, z0=z0
        )
        if not run.impacts:
            return None
        xp, zp, tr = run.impacts[0]["x_plus"], run.impacts[0]["z_plus"], run.impacts[0]["t"]
        xi_next = lin.coordinate_jacobian[0] @ (xp - lin.x_star[0])
    else:
        run = simulate(
            system,
            x0,
            controller=controller,
            t_final=t_max,
            crossings=1,
            section=(lin.x_star[0], lin.normal[0]),
            dt=dt,
            sample_time=sample_time,
            z0=z0,
            min_step_time=0.0,
            crossing_after=0.5 * lin.period,
        )
        # the first recorded crossing may be the start itself (on the section): take the first one after a half period
        later = [c for c in run.crossings if c["t"] > 0.5 * lin.period]
        if not later:
            return None
        xp, zp, tr = later[0]["x"], later[0]["z"], later[0]["t"]
        xi_next = lin.frame[0] @ (xp - lin.x_star[0])
    e_next = (zp - xp) if nz else np.zeros(0)
    return xi_next, e_next, tr


def poincare_certificate(
    system: HybridSystem,
    lin: TransverseLinearization,
    controller: OrbitalController | None = None,
    *,
    step: float = 1e-5,
    dt: float = 1e-3,
    sample_time=None,
) -> FloquetCertificate:
    """Closed-loop Poincaré-map Jacobian by central differences of simulated returns.

    Parameters
    ----------
    system : HybridSystem
    lin : TransverseLinearization
        The orbit's sections.
    controller : OrbitalController, optional
        None: the passive (``u = 0``) system.
    step : float
        Central-difference step in every coordinate.
    dt : float
        Integration step of the simulations (s).
    sample_time : float, optional
        A sampled controller (the map is then only approximately a map of the state).

    Returns
    -------
    FloquetCertificate

    Raises
    ------
    RuntimeError
        If a perturbed start does not return.
    """
    nz = controller.n_z if controller is not None else 0
    m = lin.n + nz
    base = closed_loop_return(system, lin, controller, np.zeros(lin.n), np.zeros(nz), dt=dt, sample_time=sample_time)
    if base is None:
        raise RuntimeError("the nominal orbit does not return in closed loop: no Poincaré map")
    p0 = np.concatenate([base[0], base[1]])
    J = np.zeros((m, m))
    for i in range(m):
        cols = []
        for sign in (1.0, -1.0):
            v = np.zeros(m)
            v[i] = sign * step
            out = closed_loop_return(system, lin, controller, v[: lin.n], v[lin.n :], dt=dt, sample_time=sample_time)
            if out is None:
                raise RuntimeError(f"a perturbation of coordinate {i} by {sign * step:g} does not return")
            cols.append(np.concatenate([out[0], out[1]]))
        J[:, i] = (cols[0] - cols[1]) / (2 * step)
    ev = np.linalg.eigvals(J)
    ev = ev[np.argsort(-np.abs(ev), kind="stable")]
    return FloquetCertificate(
        matrix=J,
        eigenvalues=ev,
        spectral_radius=float(np.abs(ev[0])),
        fixed_point_residual=float(np.abs(p0).max()),
        step=step,
        meta={
            "controller": getattr(controller, "name", "none"),
            "dt": dt,
            "sample_time": sample_time,
            "return_time": float(base[2]),
        },
    )


@dataclass(frozen=True, eq=False)
class DeviationCheck:
    """A nonlinear closed-loop run from a deviated start, read at every return.

    Attributes
    ----------
    deviations : ndarray (k,)
        :math:`|x_\\perp|` at the start and at every return (impact or section crossing).
    ratio : float
        Last over first deviation.
    converged : bool
        True if the run completed, returned every time and the last deviation is below ``tol_ratio`` of the first.
    status : str
    trajectory : object
        The :class:`~hinfwalk.orbital.simulate.Trajectory`.
    """

    deviations: np.ndarray
    ratio: float
    converged: bool
    status: str
    trajectory: object = field(repr=False)


def deviation_check(
    system: HybridSystem,
    lin: TransverseLinearization,
    controller: OrbitalController | None,
    *,
    fraction: float = 0.05,
    returns: int = 10,
    dt: float = 1e-3,
    sample_time=None,
    tol_ratio: float = 0.05,
    failure=None,
    x0=None,
) -> DeviationCheck:
    """Run the closed loop from the orbit's start scaled by ``1 + fraction`` and measure the transverse deviation at
    each return.

    "5 % off the orbit" is the project's convention (``Gait.deviated_initial_state``): every
    component of the post-impact state (or the state on the section) is scaled by ``1 + fraction``.

    Parameters
    ----------
    system, lin, controller
    fraction : float
        Relative deviation of every state component.
    returns : int
        Impacts (hybrid) or section crossings (smooth) to simulate.
    dt, sample_time
        As for :func:`hinfwalk.orbital.simulate.simulate`.
    tol_ratio : float
        ``converged`` needs the last deviation below this share of the first.
    failure : callable x -> str or None, optional
        A fall condition.
    x0 : array_like (N,), optional
        Start state (overrides ``fraction``).

    Returns
    -------
    DeviationCheck
    """
    from .control import SectionProjector

    xs = lin.x_star[0]
    start = (1.0 + fraction) * xs if x0 is None else np.asarray(x0, float)
    proj = SectionProjector(lin)
    t_final = (returns + 2) * lin.period * 3
    if system.hybrid:
        run = simulate(
            system,
            start,
            controller=controller,
            t_final=t_final,
            impacts=returns,
            dt=dt,
            sample_time=sample_time,
            failure=failure,
        )
        states = [start] + [i["x_plus"] for i in run.impacts]
        devs = [np.linalg.norm(lin.coordinate_jacobian[0] @ (s - xs)) for s in states]
        n_ret = len(run.impacts)
    else:
        run = simulate(
            system,
            start,
            controller=controller,
            t_final=t_final,
            crossings=returns,
            section=(xs, lin.normal[0]),
            dt=dt,
            sample_time=sample_time,
            failure=failure,
            min_step_time=0.0,
            crossing_after=0.25 * lin.period,
        )
        cr = run.crossings
        devs = [np.linalg.norm(proj.project(start)[1])] + [np.linalg.norm(lin.frame[0] @ (c["x"] - xs)) for c in cr]
        n_ret = len(cr)
    devs = np.array(devs)
    ratio = float(devs[-1] / devs[0]) if devs[0] > 0 else float("nan")
    ok = run.status == "completed" and n_ret >= returns and ratio < tol_ratio
    return DeviationCheck(deviations=devs, ratio=ratio, converged=bool(ok), status=run.status, trajectory=run)
