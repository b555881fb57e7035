"""How close the simulators run to their floors: measured RTF over the RTF of their compiled (or MuJoCo) calls.

For each controller (robust and paper variants), one 10-step walk from 5 % off the orbit:

* ``run``: CPU time of ``Simulator.run`` (best of ``--repeat``), as a real-time factor (simulated s / CPU s);
* ``floor``: the same run's compiled chunk calls replayed with their recorded inputs (best of ``--repeat``):
  what the run would cost with no Python between the compiled calls;
* ``ratio`` = run RTF / floor RTF (1 = no Python overhead).

Then ``run_batch`` of ``--batch`` runs (the robust H-inf output feedback, seeds and starts varied) against its
floor (the mapped chunk calls replayed). Everything is measured in this one process (``time.process_time``),
so the ratios hold on a loaded machine; the absolute RTFs are printed too.

Run: ``python bench/bench_floor.py`` (about a minute once the designs are in the design store).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import hinfwalk as hw

CONTROLLERS = ("hzd", "hinf_state_feedback", "hinf_output_feedback", "pd_luenberger")


class _Recorder:
    """Wraps a compiled chunk: records each call's inputs (copies) and forwards it."""

    def __init__(self, fn):
        self.fn = fn
        self.calls = []

    def __call__(self, *args):
        self.calls.append(tuple(np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in args))
        return self.fn(*args)

    def replay(self) -> float:
        t = time.process_time()
        for args in self.calls:
            self.fn(*args)
        return time.process_time() - t


def _best(f, repeat: int) -> float:
    return min(f() for _ in range(repeat))


def single(gait, ctype: str, variant: str, steps: int, repeat: int) -> dict:
    ctrl = hw.controller(gait, ctype, variant=variant)
    sim = hw.simulator(ctrl)
    q0, dq0 = gait.deviated_initial_state(0.05)
    sim.run(q0, dq0, steps=1)  # warm: compiled code loaded

    def run_once():
        t = time.process_time()
        sim.run(q0, dq0, steps=steps)
        return time.process_time() - t

    cpu = _best(run_once, repeat)
    res = sim.run(q0, dq0, steps=steps)
    rec = _Recorder(sim._chunk)
    sim._chunk = rec
    try:
        sim.run(q0, dq0, steps=steps)
    finally:
        sim._chunk = rec.fn
    floor = _best(rec.replay, repeat)
    simulated = float(res.end_time)
    return {
        "controller": f"{ctype} ({variant})",
        "rtf": simulated / cpu,
        "floor": simulated / floor,
        "chunks": len(rec.calls),
    }


def batch(gait, size: int, steps: int, repeat: int) -> dict:
    ctrl = hw.controller(gait, "hinf_output_feedback")
    sim = hw.simulator(ctrl)
    rng = np.random.default_rng(0)
    q0, dq0 = gait.initial_state()
    Q = np.array([q0 * (1 + 0.04 * rng.uniform(-1, 1)) for _ in range(size)])
    DQ = np.array([dq0 * (1 + 0.04 * rng.uniform(-1, 1)) for _ in range(size)])
    seeds = list(range(size))
    sim.run_batch(Q[:2], DQ[:2], steps=1, seeds=seeds[:2])  # warm

    def run_once():
        t = time.process_time()
        sim.run_batch(Q, DQ, steps=steps, seeds=seeds)
        return time.process_time() - t

    cpu = _best(run_once, repeat)
    results = sim.run_batch(Q, DQ, steps=steps, seeds=seeds)
    recorders = {}
    original = sim._batch_chunk

    def recording(k):
        if k not in recorders:
            recorders[k] = _Recorder(original(k))
        return recorders[k]

    sim._batch_chunk = recording
    try:
        sim.run_batch(Q, DQ, steps=steps, seeds=seeds)
    finally:
        del sim._batch_chunk

    def replay_all():
        return sum(r.replay() for r in recorders.values())

    floor = _best(replay_all, repeat)
    simulated = float(sum(r.end_time for r in results))
    return {"controller": f"run_batch of {size}", "rtf": simulated / cpu, "floor": simulated / floor, "chunks": 0}


def mujoco_ratio(gait, ctype: str, steps: int, repeat: int) -> dict:
    """The MuJoCo engine against raw ``mj_step`` on the same MJCF and time step, replaying the run's torques."""
    import mujoco

    ctrl = hw.controller(gait, ctype)
    sim = hw.simulator(ctrl, engine="mujoco")
    q0, dq0 = gait.initial_state()
    sim.run(q0, dq0, steps=1)

    def run_once():
        t = time.process_time()
        sim.run(q0, dq0, steps=steps)
        return time.process_time() - t

    cpu = _best(run_once, repeat)
    res = sim.run(q0, dq0, steps=steps)
    # raw MuJoCo: the same number of MuJoCo steps from the same start, the run's motor commands held per
    # sample, one mj_step call per sample (nstep = steps per sample): physics and contact only
    stance = np.zeros(len(res.t), dtype=int)
    stance[1:] = np.cumsum(np.diff(res.step) != 0) % 2
    commands = [sim._ctrl_vector(tau, int(s)) for tau, s in zip(res.torque, stance)]
    m, n_sub = sim.mj, sim.n_sub

    def raw_once():
        d = mujoco.MjData(m)
        sim._start(q0, dq0, steps=steps, t_max=None, seed=0, z0=None)  # the engine's initial MuJoCo state
        d.qpos[:], d.qvel[:], d.mocap_pos[:], d.mocap_quat[:] = (
            sim.data.qpos,
            sim.data.qvel,
            sim.data.mocap_pos,
            sim.data.mocap_quat,
        )
        t = time.process_time()
        for u in commands:
            d.ctrl[:] = u
            mujoco.mj_step(m, d, n_sub)
        return time.process_time() - t

    raw = _best(raw_once, repeat)
    simulated = float(res.end_time)
    return {
        "controller": f"MuJoCo {ctype} vs raw mj_step",
        "rtf": simulated / cpu,
        "floor": simulated / raw,
        "chunks": 0,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--batch", type=int, default=64)
    args = ap.parse_args(argv)
    gait = hw.load_gait("rabbit")
    rows = [single(gait, c, v, args.steps, args.repeat) for v in ("robust", "paper") for c in CONTROLLERS]
    rows.append(batch(gait, args.batch, args.steps, max(2, args.repeat // 2)))
    rows += [mujoco_ratio(gait, c, args.steps, max(2, args.repeat // 2)) for c in ("hzd", "hinf_output_feedback")]
    print(f"{'run':38s} {'RTF':>8s} {'floor RTF':>10s} {'ratio':>6s}")
    for r in rows:
        print(f"{r['controller']:38s} {r['rtf']:8.1f} {r['floor']:10.1f} {r['rtf'] / r['floor']:6.2f}")


if __name__ == "__main__":
    main()
