"""Numerical certificates of orbital stability: the closed-loop Poincaré map and its Jacobian.

The Poincaré section is theta = const (pi/2 by default, as in Figs. 5, 10,
12, 18), crossed with theta decreasing. A point of the section is given by
its transverse coordinates x_perp (2 n_u + 1; 9 for RABBIT) and, for a dynamic controller, the
controller's state z; the map P sends it to the next crossing, one impact
later. Its Jacobian is taken by central finite differences of simulated
steps in ``mode="continuous"`` (the idealized closed loop of the theory:
feedback evaluated continuously, impacts known at once); the orbit is
exponentially stable if the spectral radius is below 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..gait.gait import Gait
from ..transverse.coordinates import TransverseCoordinates
from .simulator import SimOptions, Simulator

__all__ = ["PoincareJacobian", "poincare_map", "poincare_jacobian"]


@dataclass(frozen=True)
class PoincareJacobian:
    """Jacobian of the closed-loop Poincaré map at the orbit's fixed point.

    Attributes
    ----------
    matrix : ndarray (m, m)
        d P / d (x_perp, z), m = 2 n_u + 1 + n_z (9 + n_z for RABBIT).
    eigenvalues : ndarray (m,) complex, by decreasing modulus
    spectral_radius : float
    step : ndarray (m,)
        Finite-difference step of each coordinate.
    fixed_point_residual : float
        max |P(x*) - x*| (how exactly the nominal point is a fixed point).
    section : float
        The Poincare section theta = section (rad).
    labels : list of str
        Names of the m coordinates.
    meta : dict
        The controller's name and the number of map evaluations.
    """

    matrix: np.ndarray
    eigenvalues: np.ndarray
    spectral_radius: float
    step: np.ndarray
    fixed_point_residual: float
    section: float
    labels: list
    meta: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """Spectral radius, eigenvalue moduli, fixed-point residual and steps, as plain data (``summary.json``)."""
        return {
            "spectral_radius": self.spectral_radius,
            "eigenvalues_abs": np.abs(self.eigenvalues).tolist(),
            "fixed_point_residual": self.fixed_point_residual,
            "step": self.step.tolist(),
        }


def _section_simulator(sim: Simulator, section: float) -> Simulator:
    if sim.mode != "continuous" or sim.options.section != section:
        opts = sim.options
        new_opts = SimOptions(**{**opts.__dict__, "section": section})
        sim = Simulator(
            sim.model,
            sim.controller,
            sample_time=sim.h,
            sensor=sim.sensor,
            disturbance=sim.disturbance,
            terrain=sim.terrain,
            options=new_opts,
            mode="continuous",
        )
    return sim


def poincare_map(
    sim: Simulator, gait: Gait, x_perp: np.ndarray, z: np.ndarray | None = None, *, section: float = np.pi / 2
):
    """One application of the Poincaré map: (x_perp, z) on the section -> the next crossing.

    Parameters
    ----------
    sim : Simulator
        The closed loop (its section must be ``section``).
    gait : Gait
        The orbit (the transverse coordinates).
    x_perp : (2 n_u + 1,) array
        Transverse state (I, eta, eta') on the section.
    z : (n_z,) array, optional
        Controller state; default the controller's own.
    section : float
        The section theta = section (rad).

    Returns
    -------
    (x_perp_next (2 n_u + 1,), z_next (n_z,)) or None if the robot fell.
    """
    tc = TransverseCoordinates(gait)
    q, dq = tc.from_transverse(section, x_perp)
    res = sim.run(q, dq, steps=2, z0=z, stop_after_sections=1)
    if len(res.section_t) < 1:
        return None
    xs = res.section_x[0]
    n = gait.model.n
    return tc.to_transverse(xs[:n], xs[n:]), res.section_z[0] if sim.n_z else np.zeros(0)


def poincare_jacobian(
    sim: Simulator,
    gait: Gait,
    *,
    z_star: np.ndarray | None = None,
    section: float = np.pi / 2,
    step: float = 1e-6,
) -> PoincareJacobian:
    """Jacobian of the closed-loop Poincaré map by central differences.

    Parameters
    ----------
    sim : Simulator
        The closed loop (rebuilt in ``mode="continuous"`` with the section if needed).
    gait : Gait
        The orbit; its crossing of the section is the nominal fixed point (x_perp = 0).
    z_star : ndarray (n_z,), optional
        The controller state on the orbit at the section (default zeros).
    section : float
        theta of the section (rad).
    step : float
        Finite-difference step (relative to 1 for every coordinate: rad, rad/s, rad^2/s^2).
    """
    sim = _section_simulator(sim, section)
    nz = sim.n_z
    z_star = np.zeros(nz) if z_star is None else np.asarray(z_star, dtype=float)
    tc = TransverseCoordinates(gait)
    k = tc.size
    m = k + nz
    base = poincare_map(sim, gait, np.zeros(k), z_star if nz else None, section=section)
    if base is None:
        raise RuntimeError("the nominal orbit falls in closed loop: no Poincaré map")
    p0 = np.concatenate([base[0], base[1]])
    x_star = np.concatenate([np.zeros(k), z_star])
    residual = float(np.abs(p0 - x_star).max())
    J = np.zeros((m, m))
    steps = np.full(m, step)
    for i in range(m):
        cols = []
        for sign in (1.0, -1.0):
            pert = x_star.copy()
            pert[i] += sign * steps[i]
            out = poincare_map(sim, gait, pert[:k], pert[k:] if nz else None, section=section)
            if out is None:
                raise RuntimeError(f"a perturbation of coordinate {i} by {sign * steps[i]:g} makes the robot fall")
            cols.append(np.concatenate([out[0], out[1]]))
        J[:, i] = (cols[0] - cols[1]) / (2 * steps[i])
    ev = np.linalg.eigvals(J)
    ev = ev[np.argsort(-np.abs(ev))]
    n_u = (k - 1) // 2
    labels = (
        ["I"]
        + [f"eta{i}" for i in range(1, n_u + 1)]
        + [f"deta{i}" for i in range(1, n_u + 1)]
        + [f"z{i}" for i in range(nz)]
    )
    return PoincareJacobian(
        matrix=J,
        eigenvalues=ev,
        spectral_radius=float(np.abs(ev[0])),
        step=steps,
        fixed_point_residual=residual,
        section=section,
        labels=labels,
        meta={"controller": sim.controller.name, "evaluations": 2 * m + 1},
    )
