"""Model evaluations per second and the simulator's real-time factor, against naive baselines.

Run: ``.venv/bin/python bench/bench_model.py``. Every ratio compares two
measurements taken in the same run on the same machine.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from hinfwalk.control import JointPD
from hinfwalk.model import PlanarBiped, list_robots, rabbit
from hinfwalk.sim import SimOptions, Simulator


def rate(fn, n):
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def main():
    m = rabbit()
    rng = np.random.default_rng(0)
    q = np.array([1.7, 0.3, -0.1, 0.5, 0.4])
    dq = rng.normal(size=5)
    Q = q + 0.1 * rng.normal(size=(10000, 5))
    dQ = rng.normal(size=(10000, 5))

    print("model evaluations per second (one state per call unless batched)")
    print(f"{'function':<10}{'hinfwalk':>14}{'batched':>14}{'casadi DM call':>16}{'ratio':>8}")
    for name, fast, batch, naive in (
        ("D", lambda: m.D(q), lambda: m.D(Q), lambda: m.casadi.D(q)),
        ("H", lambda: m.H(q, dq), lambda: m.H(Q, dQ), lambda: m.casadi.H(q, dq)),
        (
            "impact",
            lambda: m.impact(q, dq),
            lambda: m._call("impact", [(Q, "q", 5), (dQ, "dq", 5)]),
            lambda: m.casadi.impact(q, dq),
        ),
    ):
        r_fast = rate(fast, 20000)
        t0 = time.perf_counter()
        batch()
        r_batch = len(Q) / (time.perf_counter() - t0)
        r_naive = rate(naive, 3000)
        print(f"{name:<10}{r_fast:>14,.0f}{r_batch:>14,.0f}{r_naive:>16,.0f}{r_fast / r_naive:>8.1f}")

    # Real-time factor of a passive swing (zero torque, 0.6 s, until just before the collapse)
    from hinfwalk.control import ZeroTorque

    one_leg = np.array([np.pi / 2 + 0.01, 0.0, 0.0, -0.4, 0.8])
    passive = Simulator(m, ZeroTorque(), options=SimOptions(max_step_time=5.0))
    passive.run(one_leg, np.zeros(5), steps=1, t_max=0.6)
    wall_p = min(passive.run(one_leg, np.zeros(5), steps=1, t_max=0.6).meta["wall_time"] for _ in range(5))
    x = np.concatenate([one_leg, np.zeros(5)])
    t0 = time.perf_counter()
    ref = solve_ivp(
        lambda _, s: np.concatenate([s[5:], m.forward_dynamics(s[:5], s[5:])]),
        (0, 0.6),
        x,
        method="DOP853",
        rtol=1e-9,
        atol=1e-9,
    )
    wall_p_naive = time.perf_counter() - t0
    print()
    print("passive swing, 0.6 s simulated")
    print(f"  hinfwalk (compiled chunks, 1 ms samples) {wall_p * 1e3:8.1f} ms   {0.6 / wall_p:7.0f}x real time")
    print(
        f"  solve_ivp DOP853, Python callbacks        {wall_p_naive * 1e3:8.1f} ms   "
        f"{0.6 / wall_p_naive:7.0f}x real time  ({ref.nfev} evaluations)"
    )
    print(f"  speed-up                                  {wall_p_naive / wall_p:8.1f}x")

    # Real-time factor of a 1 s one-leg stance (joint PD at 1 kHz) vs solve_ivp with Python callbacks.
    one_leg = np.array([np.pi / 2 + 0.01, 0.0, 0.0, -0.4, 0.8])
    ctrl = JointPD(one_leg[1:], 300.0, 30.0)
    sim = Simulator(m, ctrl, options=SimOptions(max_step_time=5.0))
    sim.run(one_leg, np.zeros(5), steps=1, t_max=1.0)
    reps = 5
    t0 = time.perf_counter()
    for _ in range(reps):
        res = sim.run(one_leg, np.zeros(5), steps=1, t_max=1.0)
    wall = (time.perf_counter() - t0) / reps
    rtf = res.end_time / wall

    h = 1e-3
    x = np.concatenate([one_leg, np.zeros(5)])
    t0 = time.perf_counter()
    for k in range(int(round(1.0 / h))):
        tau = ctrl.kp * (ctrl.q_ref - x[1:5]) - ctrl.kd * x[6:10]
        sol = solve_ivp(
            lambda _, s: np.concatenate([s[5:], m.forward_dynamics(s[:5], s[5:], tau)]),  # noqa: B023 (used in this solve)
            (k * h, (k + 1) * h),
            x,
            method="DOP853",
            rtol=1e-9,
            atol=1e-9,
        )
        x = sol.y[:, -1]
    wall_naive = time.perf_counter() - t0
    print()
    print("one-leg stance with joint PD at 1 kHz, 1 s simulated")
    print(f"  hinfwalk (compiled chunks)      {wall * 1e3:8.1f} ms   {rtf:7.0f}x real time")
    print(f"  solve_ivp per sample (baseline) {wall_naive * 1e3:8.1f} ms   {1.0 / wall_naive:7.1f}x real time")
    print(f"  speed-up                        {wall_naive / wall:8.0f}x")
    print(
        f"  final-state difference          {np.abs(np.concatenate([res.q[-1], res.dq[-1]]) - x).max():.2e} (hinfwalk "
        "logs the last sample start)"
    )

    # Every shipped robot (generic model from its description): build time and evaluation rates.
    print()
    print("every shipped robot: model from its description (derivation + CasADi functions), evaluations per second")
    print(f"{'robot':<16}{'n':>3}{'build ms':>10}{'D':>12}{'H':>12}{'impact':>12}")
    for name in list_robots():
        t0 = time.perf_counter()
        mr = PlanarBiped(name)
        build = time.perf_counter() - t0
        qr = np.r_[np.pi / 2 - 0.1, 0.1 * rng.normal(size=mr.n - 1)]
        dqr = rng.normal(size=mr.n)
        # rate() calls each lambda at once, in this iteration
        rates = [rate(fn, 20000) for fn in (lambda: mr.D(qr), lambda: mr.H(qr, dqr), lambda: mr.impact(qr, dqr))]  # noqa: B023
        print(f"{name:<16}{mr.n:>3}{build * 1e3:>10.1f}" + "".join(f"{r:>12,.0f}" for r in rates))


if __name__ == "__main__":
    main()
