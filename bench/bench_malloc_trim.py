"""Does Dask's worker setting MALLOC_TRIM_THRESHOLD_=65536 slow a synthesis down?

Dask's nanny starts every worker process with ``MALLOC_TRIM_THRESHOLD_=65536``
(``distributed.nanny.pre-spawn-environ``): glibc then gives freed memory back to
the system eagerly, which costs time in an allocation-heavy computation. glibc
reads the variable when the process starts, so each measurement is a fresh
process: this script alternates child processes with and without the variable
(A B A B ..., so that a drift of the machine's speed affects both), each timing
one synthesis of the robust H-inf output feedback of the three-link biped with
the design store off (``time.process_time`` inside the child: its own CPU, not its
start-up), and prints the per-pair ratios and their median.

Run: ``python bench/bench_malloc_trim.py [--pairs 5] [--gait three_link]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = """
import json, os, time
os.environ["HINFWALK_DESIGN_CACHE"] = "0"
import hinfwalk as hw
from hinfwalk.control import Syntheses
gait = hw.load_gait({gait!r})
config = hw.controller_config("hinf_output_feedback", gait)
hw.controller(gait, "hzd")  # imports and the gait's orbit: not timed
t = time.process_time()
Syntheses(gait).output_feedback(config)
print(json.dumps({{"cpu": time.process_time() - t}}))
"""


def _one(gait: str, trim: bool) -> float:
    env = dict(os.environ)
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    if trim:
        env["MALLOC_TRIM_THRESHOLD_"] = "65536"
    out = subprocess.run(
        [sys.executable, "-c", CHILD.format(gait=gait)], env=env, capture_output=True, text=True, check=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])["cpu"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--gait", default="three_link")
    args = ap.parse_args(argv)
    _one(args.gait, False)  # warm: compiled code and files in the page cache
    ratios, with_trim, without = [], [], []
    for _ in range(args.pairs):
        a = _one(args.gait, True)
        b = _one(args.gait, False)
        with_trim.append(a)
        without.append(b)
        ratios.append(a / b)
        print(f"synthesis CPU: with MALLOC_TRIM_THRESHOLD_=65536 {a:.3f} s, without {b:.3f} s, ratio {a / b:.3f}")
    print(
        f"median: with {statistics.median(with_trim):.3f} s, without {statistics.median(without):.3f} s, "
        f"ratio {statistics.median(ratios):.3f} (min {min(ratios):.3f}, max {max(ratios):.3f})"
    )


if __name__ == "__main__":
    main()
