"""Benchmark of hinfwalk.riccati on a periodic time-varying system (n = 9, m_w = 5, m_u = 4).

Run with ``python bench/bench_riccati.py``. Reports the time of one
``solve_periodic_riccati`` (method "magnus", 2000 grid points), of
``find_gamma_min`` (rtol 1e-3) and, as a baseline in the same run, of the same
single solve with ``method="ode"`` (solve_ivp, DOP853, rtol 1e-12).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hinfwalk.riccati import find_gamma_min, solve_periodic_riccati

N_STATE, M_W, M_U, N_GRID = 9, 5, 4, 2000


def make_system(seed: int = 0):
    """A periodic, time-varying, open-loop unstable test system resembling a walking robot's
    transverse linearization: period 0.7 s, state matrix with sin/cos modulation, a
    rank-deficient impact map."""
    rng = np.random.default_rng(seed)
    n, T = N_STATE, 0.7
    w = 2.0 * np.pi / T
    A0 = rng.standard_normal((n, n)) * 1.5
    A0 -= np.eye(n) * 0.5
    A1 = rng.standard_normal((n, n)) * 1.0
    A2 = rng.standard_normal((n, n)) * 1.0
    B10 = rng.standard_normal((n, M_W)) * 0.5
    B20 = rng.standard_normal((n, M_U))
    B21 = rng.standard_normal((n, M_U)) * 0.3
    C1 = np.vstack([np.eye(n), np.zeros((M_U, n))])[: n + M_U]
    U, _, Vt = np.linalg.svd(rng.standard_normal((n, n)))
    s = np.linspace(1.2, 0.3, n)
    s[-1] = 0.0  # the impact map loses one direction
    J = U @ np.diag(s) @ Vt

    def A(t):
        return A0 + A1 * np.sin(w * t) + A2 * np.cos(2 * w * t)

    def B2(t):
        return B20 + B21 * np.cos(w * t)

    return dict(A=A, B1=B10, B2=B2, C1=C1, period=T, jump=J)


def timed(fn, repeat=1):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--eps", type=float, default=1e-3)
    args = parser.parse_args()
    sysd = make_system()
    eps = args.eps

    t_search, search = timed(lambda: find_gamma_min(**sysd, eps=eps, rtol=1e-3, n_grid=N_GRID), args.repeat)
    gamma = 2.0 * search.gamma_min
    t_magnus, sol = timed(lambda: solve_periodic_riccati(**sysd, gamma=gamma, eps=eps, n_grid=N_GRID), args.repeat)
    t_ode, sol_ode = timed(lambda: solve_periodic_riccati(**sysd, gamma=gamma, eps=eps, n_grid=N_GRID, method="ode"))
    diff = np.max(np.linalg.norm(sol.P - sol_ode.P, axis=(1, 2)) / np.linalg.norm(sol_ode.P, axis=(1, 2)))
    # the same system given as samples (cubic spline): no Python callable in the loop
    ts = np.linspace(0.0, sysd["period"], 401)
    sampled = dict(sysd, A=(ts, np.stack([sysd["A"](t) for t in ts])), B2=(ts, np.stack([sysd["B2"](t) for t in ts])))
    t_sampled, _ = timed(lambda: solve_periodic_riccati(**sampled, gamma=gamma, eps=eps, n_grid=N_GRID), args.repeat)

    print(f"system: n = {N_STATE}, m_w = {M_W}, m_u = {M_U}, grid = {N_GRID} points, period = {sysd['period']} s")
    print(
        f"find_gamma_min (rtol 1e-3): {t_search:8.3f} s   gamma_min = {search.gamma_min:.6g}, "
        f"infeasible = {search.gamma_infeasible:.6g}, {len(search.history)} trials "
        f"({t_search / len(search.history) * 1e3:.1f} ms/trial)"
    )
    print(
        f"solve, method='magnus'    : {t_magnus:8.3f} s   gamma = {gamma:.6g}, rho(M) = {sol.spectral_radius:.4f}, "
        f"residual = {sol.residual:.2e}, iterations = {sol.iterations}"
    )
    print(
        f"solve, method='ode'       : {t_ode:8.3f} s   residual = {sol_ode.residual:.2e}, "
        f"iterations = {sol_ode.iterations}"
    )
    print(f"solve, 'magnus', sampled : {t_sampled:8.3f} s   (A, B2 as 401 samples; the callables cost the rest)")
    print(f"max relative difference magnus vs ode on the grid: {diff:.2e}")
    print(f"ratio ode / magnus (single solve): {t_ode / t_magnus:8.1f}")
    print(f"ratio find_gamma_min / single magnus solve: {t_search / t_magnus:8.1f}")
    print(f"ratio find_gamma_min / single ode solve: {t_search / t_ode:8.3f}")


if __name__ == "__main__":
    main()
