"""Real-time factor of the same 10-step walk on the rigid simulator and on MuJoCo (soft contact).

Run: ``.venv/bin/python bench/bench_mujoco.py``. Each controller walks 10 steps
from the orbit at 1 ms samples on both engines: the rigid simulator (compiled
chunks of samples, rtol = atol = 1e-9) and MuJoCo (0.2 ms steps, the
controller's compiled update called once per 1 ms sample; the quiet samples
in C, ``hinfwalk.sim._mujoco_quiet``, the others from Python).
Construction and compilation are excluded (C code is built once and cached);
the best of three runs is reported, timed with ``time.perf_counter``.
"""

from __future__ import annotations

import time

from hinfwalk.control.hzd import HZDController
from hinfwalk.control.output_feedback import HinfOutputFeedback, design_output_feedback
from hinfwalk.gait import load
from hinfwalk.sim import Simulator
from hinfwalk.sim.mujoco import ContactSettings, MuJoCoSimulator


def best_wall(sim, q0, dq0, steps: int, repeats: int = 3):
    """(best wall time (s), simulated time (s), steps, samples) over ``repeats`` runs."""
    best = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = sim.run(q0, dq0, steps=steps)
        wall = time.perf_counter() - t0
        if res.steps != steps:
            raise RuntimeError(f"{type(sim).__name__}: {res.status} after {res.steps} steps ({res.fall_reason})")
        if best is None or wall < best[0]:
            best = (wall, res.end_time, res.steps, len(res.t))
    return best


def main(steps: int = 10):
    g = load("rabbit")
    m = g.model
    q0, dq0 = g.initial_state()
    contact = ContactSettings()
    rows = []
    for ctrl in (HinfOutputFeedback(m, g, design_output_feedback(m, g)), HZDController(m, g)):
        rigid = Simulator(m, ctrl)
        mj = MuJoCoSimulator(m, ctrl, contact=contact)
        rigid.run(q0, dq0, steps=1)  # warm up (compiled code loaded)
        mj.run(q0, dq0, steps=1)
        for engine, sim in (("rigid", rigid), ("mujoco", mj)):
            wall, t_sim, n_steps, samples = best_wall(sim, q0, dq0, steps)
            rows.append((ctrl.name, engine, t_sim, wall, samples))
    print(
        f"MuJoCo: timestep {1e3 * contact.timestep:g} ms, contact time constant "
        f"{1e3 * contact.timeconst:g} ms; {steps} steps from the orbit, 1 ms samples"
    )
    print(f"{'controller':<24}{'engine':<8}{'simulated (s)':>14}{'wall (ms)':>11}{'real-time x':>13}{'us/sample':>11}")
    rtf = {}
    for name, engine, t_sim, wall, samples in rows:
        rtf[(name, engine)] = t_sim / wall
        print(
            f"{name:<24}{engine:<8}{t_sim:>14.3f}{wall * 1e3:>11.1f}{t_sim / wall:>13.1f}{wall / samples * 1e6:>11.1f}"
        )
    for name in dict.fromkeys(r[0] for r in rows):
        print(f"{name}: rigid / MuJoCo real-time factor = {rtf[(name, 'rigid')] / rtf[(name, 'mujoco')]:.1f}")


if __name__ == "__main__":
    main()
