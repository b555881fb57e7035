"""Robustness-atlas throughput: runs per second, aggregate real-time factor, scaling from 1 to 2 workers,
and the split of a task into compilation and simulation.

Run: ``.venv/bin/python bench/bench_atlas.py`` (about 4 minutes on 2 cores). A small atlas (HZD and the
robust H-infinity output feedback; a run-time family, the down-slope; a compiled one, the hip force;
the impact map; a 3 x 3 basin) is run

1. with ``engine = "compiled"`` from an empty compile cache: every new disturbance magnitude compiles
   new C code today, which gives the compile vs simulate time per task (the number to compare once
   the simulator takes magnitudes as run-time parameters);
2. with ``engine = "auto"`` (the default: CasADi's VM for the compiled families, compiled code
   otherwise) on 1 and on 2 workers, each into a fresh output folder (no resume) with the compile
   cache warm (the baselines' code): runs/s, real-time factor = simulated seconds / wall seconds,
   and the scaling efficiency (runs/s on 2) / (2 x runs/s on 1).

Each configuration is a fresh ``LocalCluster``; its start is in the wall time. The other processes
of the machine share its cores: the load average is printed.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

BENCH_SPEC = {
    "name": "bench",
    "steps": 10,
    "probe_fractions": [0.5],
    "designs": [
        {"name": "hzd", "controller": {"type": "hzd", "variant": "paper"}},
        {"name": "hinf", "controller": {"type": "hinf_output_feedback"}},
    ],
    "families": {
        "slope_down": {"hi": 8.0, "resolution": 0.5},
        "hip_force": {"hi": 32.0, "resolution": 2.0},
        "impact_map": {"hi": 40.0, "resolution": 2.5},
    },
    "basins": [
        {
            "name": "initial",
            "x": {"key": "initial.deviation", "values": [0.0, 0.04, 0.08]},
            "y": {"key": "initial.velocity_estimate_error", "values": [-0.2, 0.0, 0.2]},
        }
    ],
}


def _run(spec: dict, workers: int, out: Path) -> dict:
    from hinfwalk.experiments.atlas import run_atlas, spec_from_dict

    t0 = time.perf_counter()
    res = run_atlas(spec_from_dict(spec, "bench"), out, workers=workers, progress="none", figures=False)
    t = dict(res.timing)
    t["total_wall"] = time.perf_counter() - t0
    return t


def _line(label: str, t: dict) -> str:
    return (
        f"{label:34s} {t['runs']:4d} runs  {t['wall_time']:6.1f} s  {t['runs_per_second']:5.2f} runs/s  real-time "
        f"factor {t['real_time_factor']:5.1f}  per task {t['task_time_mean']:.2f} s = compile "
        f"{t['compile_time_mean']:.2f} + simulate {t['sim_time_mean']:.3f} + synthesis {t['synthesis_time_mean']:.2f} "
        f"+ other {t['other_time_total'] / max(t['runs'], 1):.2f}; CPU {t['cpu_time_mean']:.2f} s/task, load "
        f"{t['load_average'][0]:.1f}"
    )


def main():
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    with tempfile.TemporaryDirectory(prefix="bench_atlas_") as tmp:
        tmp = Path(tmp)
        os.environ["HINFWALK_CACHE"] = str(tmp / "cache")  # the workers inherit it: an empty compile cache
        compiled = _run({**BENCH_SPEC, "engine": "compiled"}, 2, tmp / "compiled")
        print(_line("engine=compiled, cold cache, 2 w", compiled))
        print(
            f"  {compiled['tasks_with_compilation']} of {compiled['runs']} tasks compiled new code; compilation is "
            f"{100 * compiled['compile_fraction']:.0f} % of the task time, "
            f"simulation {100 * compiled['sim_fraction']:.0f} %"
        )
        one = _run(BENCH_SPEC, 1, tmp / "auto1")
        print(_line("engine=auto, 1 worker", one))
        two = _run(BENCH_SPEC, 2, tmp / "auto2")
        print(_line("engine=auto, 2 workers", two))
        eff = two["runs_per_second"] / (2 * one["runs_per_second"])
        print(
            f"scaling 1 -> 2 workers: {two['runs_per_second'] / one['runs_per_second']:.2f}x, efficiency "
            f"{100 * eff:.0f} % (worker busy {100 * one['worker_busy_fraction']:.0f} % / "
            f"{100 * two['worker_busy_fraction']:.0f} %)"
        )
        # the same from CPU time (what the tasks cost, whatever else runs on the machine): runs/s if each worker had a
        # core
        cpu1, cpu2 = one["runs"] / one["cpu_time_total"], two["runs"] * 2 / two["cpu_time_total"]
        print(
            f"CPU-bound: {cpu1:.2f} runs/s per core (1 worker) vs {cpu2 / 2:.2f} (2 workers): {cpu2:.2f} runs/s on 2 "
            f"idle cores (wall time on 2 idle cores {two['cpu_bound_wall_time']:.1f} s for the {two['runs']} runs, "
            "plus the cluster start)"
        )
        print(f"engine=auto vs compiled on 2 workers: {compiled['wall_time'] / two['wall_time']:.1f}x less wall time")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
