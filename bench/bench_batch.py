"""Batched simulation: CPU time of a 10-step H-infinity output-feedback run alone and inside a batch of 64.

Run: ``.venv/bin/python bench/bench_batch.py`` (about a minute on a quiet core). The controller is the
robust default H-infinity output feedback built as the runner builds it, from the shipped ``undisturbed``
scenario (RABBIT, 5 % off the orbit) with ``steps = 10``. In the same process:

1. the single-run path, ``Simulator.run``, from 5 % off the orbit (best and median of repeated runs);
2. the same 64 runs one at a time and in one ``Simulator.run_batch`` call, twice over: 64 initial
   deviations (4 % to 6 % off the orbit) and 64 hip-force magnitudes (0 to 6.3 N, a run-time magnitude)
   from 5 % off: CPU per run in the batch, and the ratio against the single runs of the same 64 cases.

CPU time is ``time.process_time`` (this process only; the machine's other load, printed, still slows it
through shared caches). Compilation is excluded: every simulator is built and run once before the timings.
Issue 11's target: <= 30 ms of CPU per run inside a batch of 64. The last lines split one batch's CPU time
into the compiled chunk calls (the samples themselves), the per-run handling of special samples (impacts
located by Newton, falls), the rest of the lockstep loop (logs, packing) and the runs' start and finish.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

from hinfwalk.control.synthesis import Syntheses
from hinfwalk.experiments.runner import build, plant_model, scenario_options
from hinfwalk.experiments.schema import load_scenario, scenario_from_dict
from hinfwalk.gait import load
from hinfwalk.sim import HipForce, Simulator

B = 64
STEPS = 10
TARGET_MS = 30.0


def _scenario():
    base = load_scenario("undisturbed").model_dump(mode="json")
    return scenario_from_dict({**base, "steps": STEPS}, source="bench")


def _cpu(fn):
    c = time.process_time()
    out = fn()
    return time.process_time() - c, out


def main():
    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores, shared)")
    gait = load("rabbit")
    designs = Syntheses(gait)
    sc = _scenario()
    ctrl, sensor, dist, terrain, q0, dq0 = build(sc, designs)
    assert (
        sc.initial.deviation == 0.05
        and sc.controller.type == "hinf_output_feedback"
        and sc.controller.variant == "robust"
    )
    opts = scenario_options(sc)
    t_max = 3.0 * STEPS + 2.0
    model = plant_model(sc, gait)
    sim = Simulator(
        model, ctrl, sample_time=sc.sample_time, sensor=sensor, disturbance=dist, terrain=terrain, options=opts
    )
    hip = HipForce((1.0, 0.0))
    sim_f = Simulator(
        model, ctrl, sample_time=sc.sample_time, sensor=sensor, disturbance=hip, terrain=terrain, options=opts
    )

    # 1. the single-run path (warm: the first run loads the compiled code)
    sim.run(q0, dq0, steps=STEPS, t_max=t_max)
    singles = []
    for _ in range(7):
        c, res = _cpu(lambda: sim.run(q0, dq0, steps=STEPS, t_max=t_max))
        singles.append(c)
    assert res.status == "completed", res.fall_reason
    print(
        f"single run, 5 % off, {STEPS} steps ({res.end_time:.2f} s simulated, {len(res.t)} samples): "
        f"CPU best {1e3 * min(singles):.1f} ms, median {1e3 * statistics.median(singles):.1f} ms"
    )

    # 2. 64 cases one at a time and as one batch
    devs = np.linspace(0.04, 0.06, B)
    states = [gait.deviated_initial_state(float(d)) for d in devs]
    Q0, DQ0 = np.array([s[0] for s in states]), np.array([s[1] for s in states])
    forces = [HipForce((0.1 * k, 0.0)) for k in range(B)]
    cases = {
        "initial deviations 4-6 %": (sim, lambda i: dict(q0=Q0[i], dq0=DQ0[i]), dict(q0=Q0, dq0=DQ0)),
        "hip force 0-6.3 N (run-time)": (
            sim_f,
            lambda i: dict(q0=q0, dq0=dq0, disturbance=forces[i]),
            dict(q0=q0, dq0=dq0, disturbances=forces),
        ),
    }
    print(
        f"\n{'batch of 64':<30}{'single (ms/run)':>16}{'batch (ms/run)':>16}"
        f"{'ratio':>8}{'sim. s/run':>12}{'completed':>11}{'target':>9}"
    )
    for label, (s, one, many) in cases.items():
        s.run_batch(
            **{k: (v[:2] if isinstance(v, (np.ndarray, list)) and len(v) == B else v) for k, v in many.items()},
            steps=STEPS,
            t_max=t_max,
        )  # warm-up
        s.run(**one(0), steps=STEPS, t_max=t_max)
        # _cpu calls the lambda at once, in this iteration
        c_single, res_single = _cpu(lambda: [s.run(**one(i), steps=STEPS, t_max=t_max) for i in range(B)])  # noqa: B023
        c_batch, res_batch = _cpu(lambda: s.run_batch(**many, steps=STEPS, t_max=t_max))  # noqa: B023
        same = all(a == b for a, b in zip(res_single, res_batch))
        ok = sum(r.status == "completed" for r in res_batch)
        per_s, per_b = 1e3 * c_single / B, 1e3 * c_batch / B
        sim_t = float(np.mean([r.end_time for r in res_batch]))
        print(
            f"{label:<30}{per_s:>16.1f}{per_b:>16.1f}{per_s / per_b:>8.2f}{sim_t:>12.2f}{ok:>8}/{B}"
            f"{'met' if per_b <= TARGET_MS else 'MISSED':>9}"
        )
        assert same, "a batched run differs from its single run"
    print(
        "\n(ratio = CPU of the 64 single runs / CPU of the batch; every batched result equals its single run bit for "
        "bit)"
    )
    _split(sim, Q0, DQ0, t_max)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


def _split(sim, Q0, DQ0, t_max):
    """Where one batch's CPU goes (instance-level wrappers around the simulator's pieces; the code is unchanged)."""
    acc = {"chunk": 0.0, "advance": 0.0, "special": 0.0}

    def timed(name, fn):
        def call(*a):
            c = time.process_time()
            try:
                return fn(*a)
            finally:
                acc[name] += time.process_time() - c

        return call

    batch_chunk, advance, special = sim._batch_chunk, sim._advance, sim._special_sample
    sim._batch_chunk = lambda k: timed("chunk", batch_chunk(k))
    sim._advance = timed("advance", advance)
    sim._special_sample = timed("special", special)
    try:
        total, _ = _cpu(lambda: sim.run_batch(Q0, DQ0, steps=STEPS, t_max=t_max))
    finally:
        del sim._batch_chunk, sim._advance, sim._special_sample
    ms = lambda v: 1e3 * v / B  # noqa: E731
    print(
        f"one batch of {B} (initial deviations), CPU per run: {ms(total):.1f} ms = compiled chunk calls "
        f"{ms(acc['chunk']):.1f} + special samples (impacts, falls) {ms(acc['special']):.1f} + the rest of the "
        f"lockstep loop {ms(acc['advance'] - acc['special']):.1f} + start, packing, finish "
        f"{ms(total - acc['chunk'] - acc['advance']):.1f}"
    )


if __name__ == "__main__":
    main()
