"""The disturbance-estimating observer's cost: CPU per 10-step run of the robust H-inf output feedback, against the same
controller with the paper's filter.

Run: ``.venv/bin/python bench/bench_disturbance_observer.py`` (about a minute). In one process, from
the shipped ``undisturbed`` scenario (RABBIT, 5 % off the orbit) with ``steps = 10``:

* ``robust``: the robust default (disturbance-estimating observer: hip force x, y, torso moment and
  the impact map's restitution error; the surface reference with a speed floor);
* ``robust, plain filter``: the same robust configuration with ``disturbance_observer = false`` and
  ``reference = "phase"``, i.e. the robust output feedback before the disturbance observer.

Both are compiled and run once before the timings; CPU time is ``time.process_time`` of repeated runs
(best and median), alternated so that the machine's load affects both alike. Issue 16's budget: the
augmented observer costs at most 25 % more CPU per 10-step run.
"""

from __future__ import annotations

import os
import statistics
import time

from hinfwalk.control.synthesis import Syntheses
from hinfwalk.experiments.runner import build, plant_model, scenario_options
from hinfwalk.experiments.schema import load_scenario, scenario_from_dict
from hinfwalk.gait import load
from hinfwalk.sim import Simulator

STEPS = 10
REPEATS = 9
BUDGET = 1.25


def _simulator(designs, controller: dict):
    base = load_scenario("undisturbed").model_dump(mode="json")
    base["controller"] = {**base["controller"], **controller}
    sc = scenario_from_dict({**base, "steps": STEPS}, source="bench")
    ctrl, sensor, dist, terrain, q0, dq0 = build(sc, designs)
    sim = Simulator(
        plant_model(sc, designs.gait),
        ctrl,
        sample_time=sc.sample_time,
        sensor=sensor,
        disturbance=dist,
        terrain=terrain,
        options=scenario_options(sc),
    )
    return sim, q0, dq0, ctrl


def main():
    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores, shared)")
    designs = Syntheses(load("rabbit"))
    cases = {
        "robust (disturbance observer)": _simulator(designs, {}),
        "robust, plain filter (before)": _simulator(designs, {"disturbance_observer": False, "reference": "phase"}),
    }
    times = {k: [] for k in cases}
    for name, (sim, q0, dq0, ctrl) in cases.items():
        res = sim.run(q0, dq0, steps=STEPS)  # compile and warm up
        print(f"{name}: {res.status}, {res.steps} steps, controller state {ctrl.n_state}")
    for _ in range(REPEATS):
        for name, (sim, q0, dq0, _c) in cases.items():
            c = time.process_time()
            sim.run(q0, dq0, steps=STEPS)
            times[name].append(time.process_time() - c)
    for name, ts in times.items():
        print(
            f"{name:34s} CPU per 10-step run: best {1e3 * min(ts):6.1f} ms, "
            f"median {1e3 * statistics.median(ts):6.1f} ms"
        )
    a, b = (times[k] for k in cases)
    ratio_best, ratio_median = min(a) / min(b), statistics.median(a) / statistics.median(b)
    print(
        f"ratio (disturbance observer / before): best {ratio_best:.3f}, "
        f"median {ratio_median:.3f}; budget {BUDGET:.2f}: " + ("within" if ratio_best <= BUDGET else "OVER")
    )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
