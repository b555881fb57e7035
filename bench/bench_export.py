"""Real-time budget of the exported C controllers: microseconds per ``<name>_step`` call beside the 1 ms sample.

Run: ``.venv/bin/python bench/bench_export.py [--calls N] [--repeat R]``. For every
controller type in both variants on RABBIT, and the robust H-inf output feedback on
the three-link biped: a 3-step disturbed walk (5 % off the orbit, 5 N push at the
hip) is simulated, the controller is exported (``hinfwalk.deploy.export``) and
compiled with the system C compiler at ``-O2`` (the exported Makefile's default)
together with ``bench/export_timing.c``, which times each ``step`` call with
``CLOCK_MONOTONIC`` along the walk's measurement log (cycled, re-initialized from
the logged initial state at each cycle; 10^4 warm-up calls not counted). Reported:
mean, median, p99 and max over N = 10^5 calls, in the best and the worst of R = 3
repetitions (the machine is shared), the share of the 1 ms budget, the code size
(``size`` of the library's object: text, which holds the gain tables, and data),
the RAM of one controller instance (``sizeof(<name>_state)``) and the stack of a
step (``-fstack-usage``: the largest frame, and the sum of every function's frame as
an upper bound). Target: p99 of the robust H-inf output feedback <= 50 us.
Results are also written to ``out/bench/export.json``.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from hinfwalk._io import atomic_write_json
from hinfwalk.control.synthesis import Syntheses
from hinfwalk.deploy import ExportedLibrary, export, replay
from hinfwalk.deploy.library import C_WARNINGS, find_compiler
from hinfwalk.deploy.replay import sample_rows
from hinfwalk.experiments.runner import run_scenario, scenario_gait, scenario_options
from hinfwalk.experiments.schema import scenario_from_dict

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "out" / "bench" / "export"
BUDGET_US = 1000.0
TARGET_P99_US = 50.0
CASES = [
    ("rabbit", t, v)
    for t in ("hinf_output_feedback", "hinf_state_feedback", "pd_luenberger", "hzd")
    for v in ("paper", "robust")
]
CASES += [("three_link", "hinf_output_feedback", "robust")]


def _run(cmd, cwd=None):
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))}: {proc.stderr[-2000:]}")
    return proc


def _stack(su: Path) -> tuple[int, int]:
    frames = [int(line.split("\t")[1]) for line in su.read_text().splitlines() if line.count("\t") >= 2]
    return max(frames), sum(frames)


def bench_case(robot, controller, variant, designs, n_calls, repeat):
    sc = scenario_from_dict({"name": f"bench_{robot}_{controller}_{variant}", "robot": robot, "steps": 3,
                             "initial": {"deviation": 0.05}, "controller": {"type": controller, "variant": variant},
                             "disturbances": {"hip_force": [5.0, 0.0]}})  # fmt: skip
    designs = designs.setdefault(robot, Syntheses(scenario_gait(sc)))
    res = run_scenario(sc, designs, options=scenario_options(sc, compile=False)).result
    folder = OUT / sc.name
    if folder.exists():
        shutil.rmtree(folder)
    exp = export(scenario=sc, out=folder, designs=designs)
    lib = ExportedLibrary.build(exp)  # the replay first: the benchmark times the library that reproduces the simulator
    rep = replay(lib, res)
    cc = find_compiler()
    name, P = exp.name, exp.name.upper()
    _run([cc, "-O2", *C_WARNINGS, "-fPIC", "-fstack-usage", "-c", f"{name}.c", "-o", f"{name}.o"], cwd=folder)
    _run([cc, "-O2", "-std=c99", "-fPIC", "-c", str(HERE / "export_timing.c"), "-o", "timing.o", f"-I{folder}",
          f"-DHW_NAME={name}", f'-DHW_HEADER="{name}.h"', f"-DHW_N_Y={P}_N_Y", f"-DHW_N_U={P}_N_U"],
         cwd=folder)  # fmt: skip
    _run([cc, "-shared", "timing.o", f"{name}.o", "-o", "bench.so", "-lm"], cwd=folder)
    size = _run(["size", f"{name}.o"], cwd=folder).stdout.splitlines()[1].split()
    text, data = int(size[0]), int(size[1])
    frame, frames = _stack(folder / f"{name}.su")
    so = ctypes.CDLL(str(folder / "bench.so"))
    dp, lp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_long), ctypes.POINTER(ctypes.c_int)
    so.hw_bench.restype = ctypes.c_int
    so.hw_bench.argtypes = [dp, dp, ip, ctypes.c_long, dp, ctypes.c_double, ctypes.c_long, ctypes.c_long, dp, lp]
    rows, flags = sample_rows(res)
    t = np.ascontiguousarray(res.t[rows])
    y = np.ascontiguousarray(res.measurement[rows])
    imp = np.ascontiguousarray(flags.astype(np.intc))
    z0 = np.ascontiguousarray(res.controller_state[rows[0]]) if lib.n_z else np.zeros(1)
    runs = []
    for _ in range(repeat):
        ns = np.zeros(n_calls)
        counts = np.zeros(8, dtype=np.int_)
        assert so.hw_bench(*(a.ctypes.data_as(dp) for a in (t, y)), imp.ctypes.data_as(ip), len(t),
                           z0.ctypes.data_as(dp), float(res.meta["sample_time"]), 10_000, n_calls,
                           ns.ctypes.data_as(dp), counts.ctypes.data_as(lp)) == 0  # fmt: skip
        us = ns / 1e3
        runs.append({"mean": float(us.mean()), "median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
                     "max": float(us.max()),
                     "statuses": {lib.status_name(k - 6): int(c) for k, c in enumerate(counts) if c}})  # fmt: skip
    if any(name not in ("OK", "SATURATED") for r in runs for name in r["statuses"]):
        raise RuntimeError(
            f"{name}: rejected samples in the timed log {runs[0]['statuses']}: "
            "the timing would not be of the controller"
        )
    best = min(runs, key=lambda r: r["p99"])
    worst = max(runs, key=lambda r: r["p99"])
    return {
        "design": f"{robot} {controller} ({variant})",
        "name": name,
        "replay_torque_error": rep.torque_error,
        "best": best,
        "worst": worst,
        "code_text_bytes": text,
        "code_data_bytes": data,
        "table_values": exp.manifest["table_values"],
        "state_bytes": lib.state_size,
        "n_z": lib.n_z,
        "stack_max_frame_bytes": frame,
        "stack_sum_bytes": frames,
        "calls": n_calls,
        "repeat": repeat,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if find_compiler() is None or shutil.which("size") is None:
        raise SystemExit("needs a C compiler and binutils' size")
    OUT.mkdir(parents=True, exist_ok=True)
    designs: dict = {}
    results = [bench_case(*case, designs, args.calls, args.repeat) for case in CASES]
    print(
        f"{args.calls} step calls per repetition, best / worst p99 of {args.repeat}; budget {BUDGET_US:g} us (1 ms "
        "sample)"
    )
    head = (
        f"{'design':<42}{'mean us':>8}{'p50':>7}{'p99':>7}{'worst p99':>10}{'max':>8}"
        f"{'% of 1 ms':>10}{'text kB':>9}{'state B':>8}{'stack B':>12}{'replay':>9}"
    )
    print(head)
    for r in results:
        b, w = r["best"], r["worst"]
        print(f"{r['design']:<42}{b['mean']:>8.2f}{b['median']:>7.2f}{b['p99']:>7.2f}{w['p99']:>10.2f}{b['max']:>8.1f}"
              f"{100 * b['p99'] / BUDGET_US:>10.2f}{r['code_text_bytes'] / 1024:>9.0f}{r['state_bytes']:>8d}"
              f"{r['stack_max_frame_bytes']:>6d}/{r['stack_sum_bytes']:<5d}"
              f"{r['replay_torque_error']:>9.1g}")  # fmt: skip
    of = next(r for r in results if r["design"] == "rabbit hinf_output_feedback (robust)")
    ok = of["worst"]["p99"] <= TARGET_P99_US
    print(f"robust H-inf output feedback on RABBIT: p99 {of['best']['p99']:.2f} us "
          f"(worst of {args.repeat}: {of['worst']['p99']:.2f} us), "
          f"target <= {TARGET_P99_US:g} us: {'met' if ok else 'NOT met'}")  # fmt: skip
    atomic_write_json(
        OUT.parent / "export.json", {"budget_us": BUDGET_US, "target_p99_us": TARGET_P99_US, "results": results}
    )
    print(f"wrote {OUT.parent / 'export.json'}")
    if not ok:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
