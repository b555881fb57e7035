"""Real-time factor of 10-step closed-loop simulations at 1 ms (target: output feedback >= 100x on one core).

Run: ``.venv/bin/python bench/bench_controllers.py``. Every controller runs the
same 10 steps from the orbit; the state feedback and HZD runs are the
baselines measured in the same process. Compilation is excluded (the C code
is built once and cached); the best of five runs is reported.
"""

from __future__ import annotations

from hinfwalk.control.hzd import HZDController
from hinfwalk.control.output_feedback import HinfOutputFeedback, PDLuenberger, design_output_feedback
from hinfwalk.control.state_feedback import HinfStateFeedback
from hinfwalk.gait import load
from hinfwalk.sim import Simulator


def main():
    g = load("rabbit")
    m = g.model
    d = design_output_feedback(m, g)
    q0, dq0 = g.initial_state()
    rows = []
    for ctrl in (HinfOutputFeedback(m, g, d), PDLuenberger(m, g, d), HinfStateFeedback(m, g, d.state_feedback), HZDController(m, g)):
        sim = Simulator(m, ctrl)
        sim.run(q0, dq0, steps=10)
        best = min(sim.run(q0, dq0, steps=10).meta["wall_time"] for _ in range(5))
        res = sim.run(q0, dq0, steps=10)
        rows.append((ctrl.name, res.end_time, best, len(res.t)))
    base = rows[2][2]
    print(f"{'controller':<24}{'simulated (s)':>14}{'wall (ms)':>11}{'real-time x':>13}{'us/sample':>11}{'vs state fb':>13}")
    for name, sim_t, wall, n in rows:
        print(f"{name:<24}{sim_t:>14.3f}{wall * 1e3:>11.1f}{sim_t / wall:>13.0f}{wall / n * 1e6:>11.1f}{wall / base:>13.2f}")


if __name__ == "__main__":
    main()
