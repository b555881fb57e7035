"""The default test suite on a fresh clone: wall and CPU time with an empty cache, and what it compiles.

Run: ``.venv/bin/python bench/suite_cold.py [pytest arguments]`` (5-10 minutes on 2 shared cores; not part of
``make bench``, which would run the suite inside the benchmarks). It runs ``make test``'s command,
``pytest -q -n auto --maxprocesses=4``, with a private empty ``HINFWALK_CACHE`` (so nothing is read from
``~/.cache/hinfwalk``) and ``HINFWALK_COMPILE_LOG`` set, which makes ``tests/conftest.py`` name the running
test in each compile record (``HINFWALK_COMPILE_CONTEXT``). It prints

* pytest's wall time, the CPU time of pytest and all its children (the workers, the C compiler and the
  subprocesses the tests start: less sensitive than the wall time to the other processes of a shared
  machine) and the load average before and after;
* the slowest tests (``--durations``);
* each C library compiled (compile time, C size, how many simulators used it, the test that compiled it),
  the total compile time and how many libraries were used once only (a one-shot simulator may run in
  CasADi's VM instead, ``SimOptions(compile=False)``: the same numbers).

Extra arguments are passed to pytest (e.g. a test file to profile one part).
"""

from __future__ import annotations

import collections
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(args: list[str]) -> int:
    with tempfile.TemporaryDirectory(prefix="hinfwalk-suite-") as tmp:
        log = Path(tmp) / "compiles.jsonl"
        env = {**os.environ, "HINFWALK_CACHE": str(Path(tmp) / "cache"), "HINFWALK_COMPILE_LOG": str(log)}
        env.pop("HINFWALK_COMPILE", None)
        cmd = [sys.executable, "-m", "pytest", "-q", "-n", "auto", "--maxprocesses=4", "--durations=25", *args]
        load_before = os.getloadavg()
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        print(r.stdout[r.stdout.find("slowest") - 30 :] if "slowest" in r.stdout else r.stdout[-3000:])
        print(f"wall {wall:.1f} s, CPU {usage.ru_utime + usage.ru_stime:.1f} s (user {usage.ru_utime:.1f} s)")
        print("load average before", " ".join(f"{x:.2f}" for x in load_before), "after",
              " ".join(f"{x:.2f}" for x in os.getloadavg()))  # fmt: skip
        _compiles(log)
        return r.returncode


def _compiles(log: Path) -> None:
    recs = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    libs = collections.defaultdict(list)
    for rec in recs:
        libs[(rec["name"], rec["digest"])].append(rec)
    rows = []
    for (name, _), uses in libs.items():
        built = [u for u in uses if not u["cached"] and not u["vm"]]
        if built:
            b = built[0]
            rows.append((sum(u["compile_s"] for u in built), b["c_bytes"] or 0, len(uses), name, b["context"] or "?"))
    rows.sort(reverse=True)
    print(f"\n{len(rows)} libraries compiled, {sum(r[0] for r in rows):.1f} s of compiler (wall); "
          f"{sum(1 for r in rows if r[2] == 1)} used by one simulator only")  # fmt: skip
    print(f"{'compile s':>9} {'C MB':>6} {'uses':>4}  first compiled by")
    for s, size, uses, name, test in rows:
        print(f"{s:9.1f} {size / 1e6:6.2f} {uses:4d}  {test}  ({name})")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
