"""`reproduce` on the task runner's process pool, and its progress: workers die with the parent (even by SIGKILL),
Ctrl-C stops the pool, every stage reaches its total, failed tasks do not sink the others, resumed tasks are not
recomputed, a change of code recomputes them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import hinfwalk.experiments.reproduce as R


def _gone(pid: int) -> bool:
    """The process does not exist or is a zombie (a zombie has exited; only its parent has not reaped it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat[stat.rindex(")") + 2] in "ZX"


def _wait_gone(pids, timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = [p for p in pids if not _gone(p)]
        if not alive:
            return []
        time.sleep(0.05)
    return [p for p in pids if not _gone(p)]


_POOL_SCRIPT = textwrap.dedent(
    """
    import sys, time
    import os
    from hinfwalk.experiments.tasks import LocalPool
    pool = LocalPool(2)
    pids = pool.run_on_workers(os.getpid)
    handles = [pool.submit(time.sleep, 120) for _ in range(2)]
    print(" ".join(str(p) for p in pids.values()), flush=True)
    time.sleep(120)
    """
)


def _start(script: str) -> tuple[subprocess.Popen, list[int]]:
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    pids = [int(p) for p in line.split()]
    assert len(pids) == 2 and proc.pid not in pids, line
    assert not any(_gone(p) for p in pids)
    return proc, pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_parent_is_sigkilled():
    proc, pids = _start(_POOL_SCRIPT)
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        # the workers were sleeping for two minutes: only the parent's death can end them this soon
        assert _wait_gone(pids, 10.0) == []
    finally:
        for p in pids:
            if not _gone(p):
                os.kill(p, signal.SIGKILL)


_RUN_TASKS_SCRIPT = textwrap.dedent(
    """
    import os, signal, sys, time
    from pathlib import Path
    import hinfwalk.experiments.reproduce as R

    # as in a terminal (a background job inherits SIGINT ignored)
    signal.signal(signal.SIGINT, signal.default_int_handler)

    def slow(kind, payload, folder, designs=None):
        (Path(folder) / f"{os.getpid()}.pid").write_text("")
        time.sleep(120)

    R._task = slow
    out = Path(sys.argv[1])
    try:
        R._run_tasks(
            [(f"t{i}", "slow", {"i": i}) for i in range(4)],
            lambda needed: None, out, R.ResultCache(out / "cache", "code"), 2, R._Progress(None), "stage",
        )
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(130)
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_the_pool_at_once(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _RUN_TASKS_SCRIPT, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:  # both workers are inside a task
            time.sleep(0.02)
        pids = [int(p.stem) for p in tmp_path.glob("*.pid")]
        assert len(pids) == 2
        t = time.monotonic()
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(20) == 130
        assert "interrupted" in proc.stdout.read()
        assert time.monotonic() - t < 15  # not the two minutes of the running tasks
        assert _wait_gone(pids, 5.0) == []
    finally:
        if proc.poll() is None:
            proc.kill()


def test_die_with_parent_arms_the_death_signal():
    from hinfwalk.experiments.tasks import die_with_parent

    assert die_with_parent(os.getppid()) == ("prctl" if sys.platform.startswith("linux") else "watchdog")


# -- progress protocol and task bookkeeping (tasks replaced by cheap ones; the pool forks, so they reach the workers) --
def _fake_task(kind, payload, folder, designs=None):
    if payload.get("fail"):
        raise ValueError(f"task {payload['i']} fails")
    return {"value": payload["i"] ** 2, "pid": os.getpid()}


@pytest.fixture
def fake_tasks(monkeypatch):
    monkeypatch.setattr(R, "_task", _fake_task)


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_events_reach_the_total_and_resume(tmp_path, fake_tasks, workers):
    events = []
    tasks = [(f"t{i}", "fake", {"i": i}) for i in range(5)]
    cache = R.ResultCache(tmp_path / "cache", R._task_code())
    calls = []
    results, loaded = R._run_tasks(
        tasks,
        lambda needed: calls.append(needed),
        tmp_path,
        cache,
        workers,
        R._Progress(lambda *a: events.append(a)),
        "runs",
    )
    assert {k: v["value"] for k, v in results.items()} == {f"t{i}": i * i for i in range(5)} and loaded == {}
    assert calls == [True]  # the designs were asked for once, before the stage started
    evs = [a[3] for a in events]
    assert all(isinstance(e, R.ProgressEvent) for e in evs)
    assert [e.event for e in evs] == ["start"] + ["item"] * 5 + ["end"]
    assert evs[0].done == 0 and evs[-1].done == evs[-1].total == 5
    assert sorted(e.item for e in evs[1:-1]) == [f"t{i}" for i in range(5)]
    assert [e.done for e in evs[1:-1]] == [1, 2, 3, 4, 5]
    assert all(e.kind == "fake" and e.stage == "runs" for e in evs[1:-1])
    assert all(e.elapsed >= 0 for e in evs) and evs[-1].elapsed >= evs[0].elapsed
    assert evs[1].line().startswith("[runs 1/5, ") and "t" in evs[1].line()
    # resumed: nothing computed, the designs are not needed, the stage still ends at its total
    events.clear()
    again, _ = R._run_tasks(
        tasks,
        lambda needed: pytest.fail("designs needed on a resume") if needed else calls.append(needed),
        tmp_path,
        cache,
        workers,
        R._Progress(lambda *a: events.append(a)),
        "runs",
    )
    assert again == results and calls == [True, False]
    assert [a[3].event for a in events] == ["start", "end"]
    assert events[0][3].done == 5 and events[0][3].cached and events[-1][3].cached


def test_a_three_argument_callback_still_works(tmp_path, fake_tasks):
    seen = []
    R._run_tasks(
        [("a", "fake", {"i": 2})],
        lambda needed: None,
        tmp_path,
        R.ResultCache(tmp_path / "c", R._task_code()),
        1,
        R._Progress(lambda stage, done, total: seen.append((stage, done, total))),
        "s",
    )
    assert seen == [("s", 0, 1), ("s", 1, 1), ("s", 1, 1)]


def test_a_failed_task_does_not_sink_the_others(tmp_path, fake_tasks):
    tasks = [(f"t{i}", "fake", {"i": i, "fail": i == 1}) for i in range(4)]
    cache = R.ResultCache(tmp_path / "cache", R._task_code())
    events = []
    with pytest.raises(RuntimeError, match="1 of 4 tasks .* failed .*t1: ValueError: task 1 fails"):
        R._run_tasks(
            tasks, lambda needed: None, tmp_path, cache, 2, R._Progress(lambda *a: events.append(a[3])), "runs"
        )
    assert [e.event for e in events].count("end") == 0  # the stage did not complete
    assert any(e.item == "t1" and e.detail.startswith("FAILED") for e in events)
    for i in (0, 2, 3):  # the others are cached: a rerun computes only the failed one
        assert cache.get("fake", tasks[i][2]) == pytest.approx(
            {"value": i * i, "pid": cache.get("fake", tasks[i][2])["pid"]}
        )
    assert cache.get("fake", tasks[1][2]) is None


# -- resume of the syntheses and figures ---------------------------------------------------------------
def test_figures_are_drawn_again_only_when_their_inputs_change(tmp_path):
    events = []
    drawn = []

    def draw(path):
        drawn.append(path.name)
        path.write_bytes(b"png")

    def figures():
        f = R._Figures(
            tmp_path, tmp_path / "cache" / "figures", False, R._Progress(lambda *a: events.append(a[3])), total=2
        )
        return f

    f = figures()
    f.save("a", ["run a", "digest 1"], draw)
    f.save("b", ["run b", "digest 1"], draw)
    assert drawn == ["a.png", "b.png"] and f.files == {"a": "a.png", "b": "b.png"}
    assert [e.done for e in events] == [1, 2] and all(e.total == 2 for e in events)
    f = figures()
    assert f.fresh("a", ["run a", "digest 1"]) and not f.fresh("a", ["run a", "digest 2"])
    f.save("a", ["run a", "digest 1"], draw)  # unchanged: not drawn
    f.save("b", ["run b", "digest 2"], draw)  # its run changed: drawn
    assert drawn == ["a.png", "b.png", "b.png"] and f.drawn == 1
    (tmp_path / "a.png").unlink()  # a missing file is drawn again whatever the record says
    assert not figures().fresh("a", ["run a", "digest 1"])
    # a failing figure is recorded, not raised, and is not recorded as fresh
    f = figures()
    f.save("c", [], lambda path: 1 / 0)
    assert f.files["c"].startswith("FAILED: ZeroDivisionError") and not f.fresh("c", [])


def test_the_synthesis_stage_reads_the_one_design_store(tmp_path, monkeypatch):
    """reproduce keeps no designs of its own: its stage reports the designs of the one cache and its store."""
    from hinfwalk.control.synthesis import Syntheses
    from hinfwalk.experiments.runner import load_gait

    monkeypatch.setenv("HINFWALK_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("HINFWALK_DESIGN_CACHE", raising=False)
    gait = load_gait(R.GAIT)
    one = R._design_specs(gait)[:1]
    monkeypatch.setattr(R, "_design_specs", lambda gait: one)
    events = []
    (tmp_path / "synthesis").mkdir()
    (tmp_path / "synthesis" / "designs-old.pkl").write_bytes(b"an earlier version's per-run pickle")
    s = R._Syntheses(gait, tmp_path / "synthesis", False, R._Progress(lambda *a: events.append(a[3])))
    d = s.get()
    assert isinstance(d, Syntheses)
    assert [e.event for e in events] == ["start", "item", "end"] and events[-1].done == events[-1].total == 1
    assert not list((tmp_path / "synthesis").glob("*.pkl"))  # the old pickle is gone, none written
    stored = sorted((tmp_path / "cache" / "designs").glob("output_feedback-*.pkl"))
    assert len(stored) == 1
    mtime = stored[0].stat().st_mtime_ns
    again = R._Syntheses(gait, tmp_path / "synthesis", True, R._Progress(lambda *a: None)).get()
    ((label, spec, _),) = one
    assert again.output_feedback(spec).P.eigenvalues.tolist() == d.output_feedback(spec).P.eigenvalues.tolist()
    assert stored[0].stat().st_mtime_ns == mtime  # read from the store, not synthesized again


def test_a_resume_after_a_change_of_code_recomputes(tmp_path, fake_tasks, monkeypatch):
    """A task's name carries the digest of the code that computes it: new code never reuses an old result."""
    tasks = [(f"t{i}", "fake", {"i": i}) for i in range(3)]
    cache = R.ResultCache(tmp_path / "cache", R._task_code())

    def run():
        events = []
        R._run_tasks(tasks, lambda needed: None, tmp_path, cache, 1, R._Progress(lambda *a: events.append(a[3])), "s")
        return events[0].done  # reused at the start

    assert run() == 0
    assert run() == 3  # same code: all reused
    cache = R.ResultCache(tmp_path / "cache", "another version of the code")
    assert run() == 0  # nothing reused
    assert len(list((tmp_path / "cache" / "fake").glob("*.json"))) == 6
    assert run() == 3  # the new code's results are reused in turn
