"""How close the simulators run to their floors: measured RTF over the RTF of their compiled (or MuJoCo) calls.

For each controller (robust and paper variants), one 10-step walk from 5 % off the orbit:

* ``run``: CPU time of ``Simulator.run`` (best of ``--repeat``), as a real-time factor (simulated s / CPU s);
* ``floor``: the same run's compiled chunk calls replayed with their recorded inputs (best of ``--repeat``):
  what the run would cost with no Python between the compiled calls;
* ``ratio`` = run RTF / floor RTF (1 = no Python overhead). Runs and replays alternate, and each side keeps
  its best: on a shared machine the noise only ever slows a measurement down (bursts of +50 % were seen), so
  the best of several is the estimate of the cost, and alternating spreads a slow spell over both sides.

Then ``run_batch`` of ``--batch`` runs (the robust H-inf output feedback, seeds and starts varied) against its
floor (the mapped chunk calls replayed), and the MuJoCo engine (HZD, the robust H-inf output feedback) against
its own ``mj_step`` calls replayed from the states recorded before them. Everything is measured in this one
process (``time.process_time``), so the ratios hold on a loaded machine; the absolute RTFs are printed too.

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


def _paired(run, floor, repeat: int) -> tuple[float, float, float]:
    """(best run time, best floor time, their ratio floor / run) over ``repeat`` alternations (CPU s)."""
    pairs = [(run(), floor()) for _ in range(repeat)]
    best_run, best_floor = min(p[0] for p in pairs), min(p[1] for p in pairs)
    return best_run, best_floor, best_floor / best_run


def single(gait, ctype: str, variant: str, steps: int, repeat: int) -> dict:
    ctrl = hw.controller(gait, ctype, variant=variant)
    sim = hw.simulator(ctrl)
    q0, dq0 = gait.deviated_initial_state(0.05)
    sim.run(q0, dq0, steps=1)  # warm: compiled code loaded

    def run_once():
        t = time.process_time()
        sim.run(q0, dq0, steps=steps)
        return time.process_time() - t

    res = sim.run(q0, dq0, steps=steps)
    rec = _Recorder(sim._chunk)
    sim._chunk = rec  # a stand-in for the chunk: the run takes its Python loop (bitwise the same calls) and records
    try:
        sim.run(q0, dq0, steps=steps)
    finally:
        sim._chunk = rec.fn
    cpu, floor, ratio = _paired(run_once, rec.replay, repeat)
    simulated = float(res.end_time)
    return {
        "controller": f"{ctype} ({variant})",
        "rtf": simulated / cpu,
        "floor": simulated / floor,
        "ratio": ratio,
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

    cpu, floor, ratio = _paired(run_once, replay_all, repeat)
    simulated = float(sum(r.end_time for r in results))
    return {
        "controller": f"run_batch of {size}",
        "rtf": simulated / cpu,
        "floor": simulated / floor,
        "ratio": ratio,
        "chunks": 0,
    }


class _StepRecorder:
    """Stands for the ``mujoco`` module inside the engine: each ``mj_step`` call records the whole integration
    state before it (``mj_getState``, ``mjSTATE_INTEGRATION``: time, qpos, qvel, act, warm start, controls,
    applied forces, mocap poses) and its step count, then steps."""

    def __init__(self, module, model):
        self._module, self._model = module, model
        self._spec = module.mjtState.mjSTATE_INTEGRATION
        self._size = module.mj_stateSize(model, self._spec)
        self.calls = []

    def __getattr__(self, name):
        return getattr(self._module, name)

    def mj_step(self, m, d, nstep=1):
        state = np.empty(self._size)
        self._module.mj_getState(m, d, state, self._spec)
        self.calls.append((state, int(nstep)))
        self._module.mj_step(m, d, nstep)

    def replay(self) -> float:
        """CPU time (s) of the recorded ``mj_step`` calls, each from its recorded state (setting the state is
        not timed; the timer's own cost is subtracted)."""
        mj, m, spec = self._module, self._model, self._spec
        d = mj.MjData(m)
        clock = time.process_time_ns
        t0 = clock()
        for _ in range(1000):
            clock()
        timer = (clock() - t0) / 1000  # ns per clock() call
        total = 0
        for state, nstep in self.calls:
            mj.mj_setState(m, d, state, spec)
            t = clock()
            mj.mj_step(m, d, nstep)
            total += clock() - t
        return max(total - timer * len(self.calls), 0.0) * 1e-9


def mujoco_ratio(gait, ctype: str, steps: int, repeat: int) -> dict:
    """The MuJoCo engine against raw ``mj_step`` in the same states: the run's own MuJoCo calls replayed.

    The floor replays every ``mj_step`` call of the run from the state recorded before it (what the run would
    cost with no Python between the calls), as the rigid simulator's floor replays its compiled chunks. (An
    open-loop replay of the run's torques from its first state is no floor: it falls after about 1.5 s and a
    robot lying on the ground costs 2.4x less per step than a walking one.)
    """
    import mujoco

    import hinfwalk.sim.mujoco as engine

    ctrl = hw.controller(gait, ctype)
    sim = hw.simulator(ctrl, engine="mujoco")
    q0, dq0 = gait.initial_state()
    sim.run(q0, dq0, steps=1)

    def run_once():
        t = time.process_time()
        sim.run(q0, dq0, steps=steps)
        return time.process_time() - t

    res = sim.run(q0, dq0, steps=steps)
    rec = _StepRecorder(mujoco, sim.mj)
    # recorded on the Python loop (the quiet samples' C loop calls mj_step from C): bitwise the same states
    engine.mujoco, quiet, sim._quiet = rec, sim._quiet, None
    try:
        sim.run(q0, dq0, steps=steps)
    finally:
        engine.mujoco, sim._quiet = mujoco, quiet
    cpu, raw, ratio = _paired(run_once, rec.replay, repeat)
    simulated = float(res.end_time)
    return {
        "controller": f"MuJoCo {ctype} vs its mj_step calls",
        "rtf": simulated / cpu,
        "floor": simulated / raw,
        "ratio": ratio,
        "chunks": len(rec.calls),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--batch", type=int, default=64)
    args = ap.parse_args(argv)
    gait = hw.load_gait("rabbit")
    rows = [single(gait, c, v, args.steps, args.repeat) for v in ("robust", "paper") for c in CONTROLLERS]
    rows.append(batch(gait, args.batch, args.steps, args.repeat))
    rows += [mujoco_ratio(gait, c, args.steps, args.repeat) for c in ("hzd", "hinf_output_feedback")]
    print(f"{'run':42s} {'RTF':>8s} {'floor RTF':>10s} {'ratio':>6s}")
    for r in rows:
        print(f"{r['controller']:42s} {r['rtf']:8.1f} {r['floor']:10.1f} {r['ratio']:6.2f}")


if __name__ == "__main__":
    main()
