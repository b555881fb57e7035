"""Gait optimization time from a cold start (target: under 10 s on 2 cores).

Run: ``.venv/bin/python bench/bench_gait.py``. The cold start is a fresh
Python process (imports, symbolic derivation, NLP construction, IPOPT); the
baseline in the same run is the same NLP solved with IPOPT's L-BFGS Hessian
approximation instead of CasADi's exact Hessian.
"""

from __future__ import annotations

import subprocess
import sys
import time

SNIPPET = (
    "import time; t=time.perf_counter(); from hinfwalk.gait import optimize_gait; g=optimize_gait(step_length=0.45, "
    "speed=0.8{extra}); print(time.perf_counter()-t, g.meta['build_time'], g.meta['attempts'][-1]['solve_time'], "
    "g.meta['attempts'][-1]['iterations'], g.cost)"
)


def cold(extra=""):
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", SNIPPET.format(extra=extra)], capture_output=True, text=True, check=True
    ).stdout.split()
    return time.perf_counter() - t0, [float(v) for v in out]


def main():
    wall, (inproc, build, solve, iters, cost) = cold()
    print(
        f"cold start (fresh process, exact Hessian): {wall:6.2f} s wall; in-process {inproc:5.2f} s "
        f"= NLP build {build:4.2f} s + IPOPT {solve:4.2f} s ({iters:.0f} iterations), cost {cost:.3f}"
    )
    wall_l, (inproc_l, build_l, solve_l, iters_l, cost_l) = cold(", hessian='limited-memory', max_iter=3000")
    print(
        f"baseline (L-BFGS Hessian):                 {wall_l:6.2f} s wall; in-process {inproc_l:5.2f} s = "
        f"NLP build {build_l:4.2f} s + IPOPT {solve_l:4.2f} s ({iters_l:.0f} iterations), cost {cost_l:.3f}"
    )
    print(f"ratio (baseline / exact): {wall_l / wall:.2f}x; target < 10 s: {'met' if wall < 10 else 'MISSED'}")


if __name__ == "__main__":
    main()
