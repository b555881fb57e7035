"""Real-time factor of 10-step closed-loop simulations at 1 ms (target: output feedback >= 100x on one core).

Run: ``.venv/bin/python bench/bench_controllers.py``. Every controller runs the
same 10 steps from the orbit, in the paper's configuration and in the robust
default (impact-aware reference, contact-aware torque QP inside the compiled
sample); the state feedback run in the paper configuration is the baseline
measured in the same process, and the last column compares each robust
controller with its paper configuration (target for the output feedback:
within 20 %). Compilation is excluded (the C code is built once and cached);
the best of five runs is reported.
"""

from __future__ import annotations

from hinfwalk.control import Syntheses, controller
from hinfwalk.gait import load
from hinfwalk.sim import Simulator


def main():
    g = load("rabbit")
    m = g.model
    designs = Syntheses(g)
    q0, dq0 = g.initial_state()
    rows = []
    for variant in ("paper", "robust"):
        for t in ("hinf_output_feedback", "pd_luenberger", "hinf_state_feedback", "hzd"):
            ctrl = controller(g, t, variant, designs=designs)
            sim = Simulator(m, ctrl)
            sim.run(q0, dq0, steps=10)
            best = min(sim.run(q0, dq0, steps=10).meta["wall_time"] for _ in range(5))
            res = sim.run(q0, dq0, steps=10)
            rows.append((f"{t} ({variant})", res.end_time, best, len(res.t)))
    base = rows[2][2]
    print(
        f"{'controller':<36}{'simulated (s)':>14}{'wall (ms)':>11}{'real-time x':>13}{'us/sample':>11}"
        f"{'vs state fb':>13}{'vs paper':>10}"
    )
    for k, (name, sim_t, wall, n) in enumerate(rows):
        vs_paper = f"{wall / rows[k - 4][2]:>10.2f}" if k >= 4 else f"{'':>10}"
        print(
            f"{name:<36}{sim_t:>14.3f}{wall * 1e3:>11.1f}{sim_t / wall:>13.0f}"
            f"{wall / n * 1e6:>11.1f}{wall / base:>13.2f}{vs_paper}"
        )


if __name__ == "__main__":
    main()
