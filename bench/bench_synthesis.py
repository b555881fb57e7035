"""Synthesis timings: transverse linearization, one Riccati solve, gamma_min (target: under 5 s together).

Run: ``.venv/bin/python bench/bench_synthesis.py``. The baseline in the same
run is the Riccati solve with the independent ``method="ode"`` integrator
(scipy's DOP853 on the vectorized equation).
"""

from __future__ import annotations

import time

from hinfwalk.gait import load
from hinfwalk.riccati import find_gamma_min, solve_periodic_riccati
from hinfwalk.transverse import linearize
from hinfwalk.transverse.error_system import linearize_error_system


def timed(fn, reps=3):
    best = float("inf")
    out = None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    g = load("rabbit")
    m = g.model
    g.orbit()
    t_lin, lin = timed(lambda: linearize(m, g, rho=(1, 200, 10), n=1000))
    args = (lin.sampled("A"), lin.sampled("B1"), lin.sampled("B2"), lin.C1, lin.period, lin.F)
    t_sol, sol = timed(lambda: solve_periodic_riccati(*args, 1e4, 1e-3))
    t_ode, _ = timed(lambda: solve_periodic_riccati(*args, 1e4, 1e-3, method="ode"), reps=1)
    t_gam, gs = timed(lambda: find_gamma_min(*args, 1e-3, rtol=1e-3), reps=1)
    t_err, _ = timed(lambda: linearize_error_system(m, g, rho3=100, n=1000))
    print(f"transverse linearization (1000 points, exact Jacobians):   {t_lin:7.3f} s")
    print(
        f"Riccati (16)+(23), magnus + doubling:                      {t_sol:7.3f} s   "
        f"(spectral radius {sol.spectral_radius:.4f}, residual {sol.residual:.1e})"
    )
    print(f"  baseline, method='ode' (DOP853):                         {t_ode:7.3f} s   ratio {t_ode / t_sol:.1f}x")
    print(
        f"gamma_min bisection (rtol 1e-3):                           {t_gam:7.3f} s   gamma_min = {gs.gamma_min:.4g}, "
        f"{len(gs.history)} solves"
    )
    total = t_lin + t_sol + t_gam
    print(f"together: {total:.2f} s (target < 5 s: {'met' if total < 5 else 'MISSED'})")
    print(f"10-state error-system linearization (output feedback):     {t_err:7.3f} s")


if __name__ == "__main__":
    main()
