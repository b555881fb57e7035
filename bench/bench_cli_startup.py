"""Whole-process wall time of ``hinfwalk simulate <scenario>`` with warm caches, and where it goes.

Each measurement is a fresh process (``python -c "from hinfwalk.cli import main; main()" simulate ...``,
what the ``hinfwalk`` script runs), timed from outside with ``time.perf_counter`` around
``subprocess.run``: interpreter start-up, imports, everything. Inside, the child times its phases
(imports of the CLI module, of the scenario runner, building the scenario's closed loop, building the
simulator, the run, the save; "other" is the rest: Typer's parsing, the scenario's loading and its imports, the summary,
the interpreter's start and exit) and prints them as JSON on stderr's last line.

With ``--baseline REV`` (a commit, exported with ``git archive`` under ``out/``) or
``--baseline-src DIR`` (a ``src`` folder), runs alternate baseline and current code (B C B C ...,
so that a drift of the machine's load affects both alike) in the same interpreter, and the script
prints both and the ratio of the medians. One untimed run of each first warms the compile cache, the
design store and the page cache. ``PYTHONDONTWRITEBYTECODE`` is taken from the environment (set, every
process compiles hinfwalk's sources again: about 0.2 s); ``--bytecode`` unsets it and keeps the
bytecode under ``out/`` (``PYTHONPYCACHEPREFIX``), as an installed package would.

Run: ``python bench/bench_cli_startup.py [--runs 8] [--baseline 9cc99c9] [--scenario undisturbed]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from hinfwalk.cli import main
phases = {"import_cli": time.perf_counter() - t0}
t = time.perf_counter()
from hinfwalk.experiments import runner
from hinfwalk.sim import engines
phases["import_runner"] = time.perf_counter() - t

def timed(owner, name, label):
    fn = getattr(owner, name)
    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            phases[label] = phases.get(label, 0.0) + time.perf_counter() - t
    setattr(owner, name, wrapper)

timed(runner, "build", "build_closed_loop")
timed(engines, "simulator", "build_simulator")
timed(runner.ScenarioRun, "save", "save")
original_simulator = engines.simulator
def simulator_with_timed_run(*args, **kwargs):
    sim = original_simulator(*args, **kwargs)
    timed(sim, "run", "run")
    return sim
engines.simulator = simulator_with_timed_run
runner.simulator = simulator_with_timed_run
sys.argv = ["hinfwalk", *sys.argv[1:]]
try:
    main()
except SystemExit as exc:
    if exc.code not in (0, None):
        raise
phases["inside"] = time.perf_counter() - t0
print(json.dumps(phases), file=sys.stderr)
"""


def _export(rev: str) -> Path:
    """``src`` of commit ``rev`` under ``out/bench_cli_startup/<rev>/`` (git archive)."""
    dest = ROOT / "out" / "bench_cli_startup" / rev
    if not (dest / "src" / "hinfwalk").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest / "src"


def _one(src: Path, args, out: Path, env: dict) -> tuple[float, dict]:
    env = {**env, "PYTHONPATH": str(src)}
    cmd = [sys.executable, "-c", CHILD, "simulate", args.scenario, "--out", str(out), "--force"]
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"{src}: exit {proc.returncode}\n{proc.stderr[-2000:]}")
    phases = json.loads(proc.stderr.strip().splitlines()[-1])
    phases["other"] = wall - sum(v for k, v in phases.items() if k != "inside")
    phases.pop("inside")
    return wall, phases


def _summary(label: str, walls: list, phases: list) -> dict:
    med = statistics.median(walls)
    parts = {k: statistics.median(p[k] for p in phases) for k in phases[0]}
    print(
        f"{label:>9}: median {med:.3f} s (min {min(walls):.3f}, max {max(walls):.3f}, n={len(walls)}); "
        + ", ".join(f"{k} {v:.3f}" for k, v in parts.items())
    )
    return {"median": med, "min": min(walls), "max": max(walls), "walls": walls, "phases": parts}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="timed runs of each code")
    ap.add_argument("--scenario", default="undisturbed")
    ap.add_argument("--baseline", help="a commit to compare with (exported under out/)")
    ap.add_argument("--baseline-src", type=Path, help="a src folder to compare with")
    ap.add_argument("--bytecode", action="store_true", help="let Python keep bytecode (under out/)")
    ap.add_argument("--json", type=Path, help="write the measurements here")
    args = ap.parse_args(argv)
    env = dict(os.environ)
    if args.bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(ROOT / "out" / "bench_cli_startup" / "pycache")
    codes = {"current": ROOT / "src"}
    if args.baseline:
        codes = {"baseline": _export(args.baseline), **codes}
    elif args.baseline_src:
        codes = {"baseline": args.baseline_src.resolve(), **codes}
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        outs = {label: Path(tmp) / label for label in codes}
        for label, src in codes.items():
            _one(src, args, outs[label], env)  # warm
        walls = {label: [] for label in codes}
        phases = {label: [] for label in codes}
        for _ in range(args.runs):
            for label, src in codes.items():
                w, p = _one(src, args, outs[label], env)
                walls[label].append(w)
                phases[label].append(p)
        bytecode = "kept" if args.bytecode else "as the environment says"
        print(f"hinfwalk simulate {args.scenario}, warm, whole process (bytecode {bytecode})")
        for label in codes:
            results[label] = _summary(label, walls[label], phases[label])
    if "baseline" in results:
        print(f"current / baseline (medians): {results['current']['median'] / results['baseline']['median']:.3f}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
