"""Compass-gait walker: the passive gait on 3 degrees, then transverse LQR / H-infinity on flat ground with hip torque.

Notebook-style: run ``python examples/orbital_compass_gait.py``; ``main()`` returns the numbers
(tests/orbital/test_examples_scripts.py runs it). Parameters: Goswami, Thuilot and Espiau (1996/1998),
m = 5 kg, m_H = 10 kg, a = b = 0.5 m, g = 9.8 m/s^2.

Basins (``main(basins=True)``, share of 8 starts x*(0) (1 + a (cos phi, cos phi, sin phi, sin phi))
back within 10 % of their transverse deviation after 8 steps, measured 2026 on this code):

=========================  ====  ====  ====  ====  ====
relative amplitude a       0.05  0.1   0.2   0.3   0.4
passive gait, 3 degrees    0.75  0.5   0     0     0
transverse LQR, flat       1     0.625 0.625 0.5   0.375
=========================  ====  ====  ====  ====  ====

The passive gait (one-step multipliers 0.580, 0.580, 0.132) keeps none of the starts from 20 % off;
the transverse LQR on flat ground (closed-loop radius 0.641) keeps more than a third up to 40 %.
"""

from __future__ import annotations

import time

import numpy as np

from hinfwalk.orbital import (
    TransverseStateFeedback,
    design_hinf,
    design_lqr,
    deviation_check,
    find_orbit,
    gamma_min,
    linearize_transverse,
    poincare_certificate,
    simulate,
)
from hinfwalk.orbital.models import compass_gait

PASSIVE_GUESS = [-0.22, 0.32, 1.1, 0.38]  # post-impact (theta_st, theta_sw, rates): near the symmetric gait
HIP_TORQUE = -2.0  # N m, constant: the flat-ground nominal orbit


def fell(x) -> str | None:
    """A fall: the hip below 60 % of the leg length."""
    return "hip below 0.6 l" if np.cos(x[0]) < 0.6 else None


def basin(system, lin, controller, amplitudes, *, feedforward=None, steps: int = 8):
    """Share of starts x*(0) + a (cos phi, 0, 0, sin phi)-scaled perturbations that return within 10 % after ``steps``
    impacts.
    """
    xs = lin.x_star[0]
    ok = np.zeros(len(amplitudes))
    for i, a in enumerate(amplitudes):
        good = 0
        for phi in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            x0 = xs * (1 + a * np.array([np.cos(phi), np.cos(phi), np.sin(phi), np.sin(phi)]))
            run = simulate(
                system, x0, controller=controller, t_final=steps * lin.period * 2, impacts=steps, dt=2e-3, failure=fell
            )
            if run.status == "completed" and len(run.impacts) == steps:
                d = np.linalg.norm(lin.coordinate_jacobian[0] @ (run.impacts[-1]["x_plus"] - xs))
                good += d < 0.1 * np.linalg.norm(lin.coordinate_jacobian[0] @ (x0 - xs)) + 1e-3
        ok[i] = good / 8
    return ok


def main(verbose: bool = True, basins: bool = False, basin_amplitudes=(0.05, 0.1, 0.2, 0.3, 0.4)) -> dict:
    """Run the example; ``basins=True`` adds the basin comparison at ``basin_amplitudes`` (about 20 s per amplitude)."""
    out = {}
    # 1. the passive gait on 3 degrees
    slope = compass_gait(np.radians(3.0))
    t0 = time.perf_counter()
    passive = find_orbit(slope, PASSIVE_GUESS, t_max=3.0)
    out["passive_fixed_point"] = passive.x0.tolist()
    out["passive_period"] = passive.period
    out["passive_multipliers"] = passive.multipliers.tolist()
    out["passive_time"] = time.perf_counter() - t0
    # 2. flat ground, constant hip torque: an unstable orbit, stabilized on moving sections
    flat = compass_gait(0.0)
    t0 = time.perf_counter()
    orbit = find_orbit(flat, PASSIVE_GUESS, t_max=3.0, feedforward=lambda t: np.array([HIP_TORQUE]), n_grid=1001)
    lin = linearize_transverse(flat, orbit)
    lqr = design_lqr(lin, Q=[10.0, 10.0, 1.0], R=1.0)
    out["design_time_lqr"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    search = gamma_min(lin, Q=[10.0, 10.0, 1.0], R=1.0, rtol=1e-2)
    hinf = design_hinf(lin, 2.0 * search.gamma_min, Q=[10.0, 10.0, 1.0], R=1.0)
    out["design_time_hinf"] = out["design_time_lqr"] + time.perf_counter() - t1
    out["flat_period"] = orbit.period
    out["open_loop_multipliers"] = lin.multipliers().tolist()
    out["gamma_min"] = search.gamma_min
    out["lqr_multipliers"] = lqr.multipliers.tolist()
    out["hinf_multipliers"] = hinf.multipliers.tolist()
    for name, design in (("lqr", lqr), ("hinf", hinf)):
        ctrl = TransverseStateFeedback(design)
        cert = poincare_certificate(flat, lin, ctrl, dt=1e-3)
        out[f"{name}_certificate_radius"] = cert.spectral_radius
        out[f"{name}_certificate_eigenvalues"] = cert.eigenvalues.tolist()
        chk = deviation_check(flat, lin, ctrl, fraction=0.05, returns=10, dt=1e-3, sample_time=2e-3, failure=fell)
        out[f"{name}_deviation_ratio"] = chk.ratio
        out[f"{name}_deviation_converged"] = chk.converged
    if basins:
        amps = [float(a) for a in basin_amplitudes]
        plin = linearize_transverse(slope, passive)
        out["basin_amplitudes"] = amps
        out["basin_passive_slope"] = basin(slope, plin, None, amps).tolist()
        out["basin_lqr_flat"] = basin(flat, lin, TransverseStateFeedback(lqr), amps).tolist()
    if verbose:
        for k, v in out.items():
            print(f"{k:32s} {np.round(v, 6) if not isinstance(v, bool) else v}")
    return out


if __name__ == "__main__":
    main(basins=True)
