"""The task runner (hinfwalk.experiments.tasks): the executor contract on each executor, the code digest, the cache.

The contract (the module's docstring) is checked on the in-process executor and on the stdlib process pool, the
priority order on both; the Dask executor runs the same calls once on an embedded cluster of one worker (its start-up
costs seconds), and reproduce's tasks on it give what they give in this process.
"""

from __future__ import annotations

import json
import math
import operator
import os
import signal
import time
from pathlib import Path

import pytest

import hinfwalk
from hinfwalk.experiments import tasks as T

# ---- functions the workers run (module level: they pickle; the pool forks, so this module is loaded there) ----


def _stamp(label):
    """When this call started (monotonic s) and its label."""
    return time.monotonic(), label


def _block(seconds, label):
    time.sleep(seconds)
    return time.monotonic(), label


def _fails(message):
    raise ValueError(message)


def _fails_once(marker: str):
    """Raises the first time (no marker file yet), returns 7 after."""
    p = Path(marker)
    if not p.exists():
        p.write_text("")
        raise RuntimeError("first attempt")
    return 7


def _dies_once(marker: str):
    """Kills its worker process the first time, returns its pid after."""
    p = Path(marker)
    if not p.exists():
        p.write_text("")
        os._exit(3)
    return os.getpid()


def _set_env(name, value):
    os.environ[name] = value


def _dies(_):
    os._exit(3)


EXECUTORS = {
    "inline": lambda: T.InlineExecutor(),
    "pool": lambda: T.LocalPool(2),
}


@pytest.fixture(params=list(EXECUTORS))
def executor(request):
    ex = EXECUTORS[request.param]()
    yield ex
    ex.close()


# ---- the contract, on every executor ------------------------------------------------------------------------


def test_results_errors_and_keys(executor):
    ok = [executor.submit(math.sqrt, float(i * i), key=f"sqrt{i}") for i in range(5)]
    bad = executor.submit(_fails, "no", key="bad")
    seen = [h.key for h in executor.as_completed()]
    assert sorted(seen) == sorted([f"sqrt{i}" for i in range(5)] + ["bad"])  # each handle once
    assert [h.result() for h in ok] == [float(i) for i in range(5)] and all(h.error() is None for h in ok)
    assert isinstance(bad.error(), ValueError) and str(bad.error()) == "no"
    with pytest.raises(ValueError, match="no"):
        bad.result()
    assert all(h.done() and h.worker for h in ok)
    assert list(executor.as_completed()) == []  # nothing left: the iteration ends at once


def test_calls_submitted_while_iterating_are_yielded(executor):
    executor.submit(operator.add, 1, 2, key="first")
    seen = []
    for h in executor.as_completed():
        seen.append((h.key, h.result()))
        if h.key == "first":
            executor.submit(operator.mul, 3, 4, key="second")
    assert seen == [("first", 3), ("second", 12)]


@pytest.mark.parametrize("make", [T.InlineExecutor, lambda: T.LocalPool(1)], ids=["inline", "pool"])
def test_priority_then_submission_order(make):
    """The worker busy: the waiting calls start highest priority first, FIFO among equals (one worker: the order of
    the starts is the order of the calls)."""
    with make() as executor:
        executor.submit(_block, 0.3, "blocker", priority=-100)  # started at once: the others queue behind it
        for label, prio in [("a", 0), ("b", 2), ("c", 1), ("d", 2), ("e", 0)]:
            executor.submit(_stamp, label, priority=prio)
        starts = {}
        for h in executor.as_completed():
            t, label = h.result()
            starts[label] = t
    order = sorted(starts, key=starts.get)
    if isinstance(executor, T.LocalPool):
        assert order == ["blocker", "b", "d", "c", "a", "e"]
    else:  # nothing starts before as_completed: the blocker waits its turn too
        assert order == ["b", "d", "c", "a", "e", "blocker"]


def test_retries_run_a_failed_call_again(executor, tmp_path):
    again = executor.submit(_fails_once, str(tmp_path / "m1"), retries=1)
    once = executor.submit(_fails_once, str(tmp_path / "m2"), retries=0)
    list(executor.as_completed())
    assert again.result() == 7 and again.attempts == 2
    assert isinstance(once.error(), RuntimeError) and once.attempts == 1


def test_run_on_workers_reaches_each_worker_once(executor):
    got = executor.run_on_workers(os.getpid)
    assert len(got) == executor.n_workers and len(set(got.values())) == executor.n_workers
    if isinstance(executor, T.LocalPool):
        assert os.getpid() not in got.values()


# ---- the stdlib pool ----------------------------------------------------------------------------------------


def test_pool_holds_no_more_calls_than_workers():
    with T.LocalPool(2) as pool:
        hs = [pool.submit(_block, 0.05, i) for i in range(10)]
        assert len(pool._running) == 2 and len(pool._queue) == 8
        assert len(pool._pool._pending_work_items) <= 2  # the stdlib pool's own queue is not flooded
        assert sorted(h.result()[1] for h in pool.as_completed()) == list(range(10))
        assert len({h.worker for h in hs}) == 2


def test_pool_goes_on_after_a_worker_dies(tmp_path):
    """A dead worker breaks the stdlib pool: a new one; the calls of the broken pool run again, up to lost_allowed."""
    with T.LocalPool(2, lost_allowed=2) as pool:
        lost = pool.submit(_dies, 0)
        retried = pool.submit(_dies_once, str(tmp_path / "m"))
        list(pool.as_completed())
        assert type(lost.error()).__name__ == "BrokenProcessPool" and lost.lost == 3 and lost.attempts == 3
        assert isinstance(retried.result(), int) and retried.attempts >= 2  # run again on a new pool
        later = pool.submit(operator.add, 2, 2)
        list(pool.as_completed())
        assert later.result() == 4 and len(pool.run_on_workers(os.getpid)) == 2
        lost = pool.submit(_dies, 0)
        time.sleep(1.0)  # the stdlib pool notices the death and breaks before the next call is submitted
        after = pool.submit(operator.add, 1, 1)
        got = {h.key for h in pool.as_completed()}
        assert got == {lost.key, after.key} and after.result() == 2
        assert type(lost.error()).__name__ == "BrokenProcessPool"


def test_pool_initializer_runs_in_every_worker():
    with T.LocalPool(2, initializer=_set_env, initargs=("HINFWALK_TEST_INIT", "yes")) as pool:
        assert set(pool.run_on_workers(os.getenv, "HINFWALK_TEST_INIT").values()) == {"yes"}
    assert "HINFWALK_TEST_INIT" not in os.environ  # the parent is untouched


def test_pool_close_stops_running_calls_at_once():
    pool = T.LocalPool(2)
    pids = list(pool.run_on_workers(os.getpid).values())
    pool.submit(time.sleep, 60)
    pool.submit(time.sleep, 60)
    pool.submit(time.sleep, 60)  # waiting: cancelled
    t = time.monotonic()
    pool.close()
    assert time.monotonic() - t < 10
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_pool_workers_ignore_sigint():
    with T.LocalPool(1) as pool:
        assert set(pool.run_on_workers(signal.getsignal, signal.SIGINT).values()) == {signal.SIG_IGN}


def test_open_executor_choices_and_errors(monkeypatch):
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    with T.open_executor(workers=1) as ex:
        assert isinstance(ex, T.LocalPool) and ex.n_workers == 1 and "process pool" in ex.description
    for bad in (0, -1, 1.5, True):
        with pytest.raises(T.ExecutorError, match="workers"):
            T.open_executor(workers=bad)
    with pytest.raises(T.ExecutorError, match="scheduler: 'nowhere' is not an address"):
        T.open_executor("nowhere")
    with pytest.raises(T.ExecutorError, match="workers: applies to the local pool or cluster only"):
        T.open_executor("tcp://127.0.0.1:9", workers=2)
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:9")
    with pytest.raises(T.ExecutorError, match="scheduler: cannot reach tcp://127.0.0.1:9"):
        T.open_executor(timeout=1.0)


def test_dask_executor_keeps_the_contract():
    """One embedded cluster (seconds to start): results, errors, calls added while iterating, one call per worker."""
    with T.open_executor(T.LOCAL_SCHEDULER, 1) as ex:
        assert isinstance(ex, T.DaskExecutor) and ex.n_workers == 1 and "Dask" in ex.description
        a = ex.submit(math.sqrt, 16.0, key="a", priority=3)
        b = ex.submit(math.sqrt, -1.0, key="b")
        seen = []
        for h in ex.as_completed():
            seen.append(h.key)
            if h.key == "a":
                ex.submit(operator.add, 1, 2, key="c", worker=h.worker)
        assert sorted(seen) == ["a", "b", "c"] and a.result() == 4.0 and isinstance(b.error(), ValueError)
        assert a.worker and a.worker.startswith("tcp://")
        pids = ex.run_on_workers(os.getpid)
        assert len(pids) == 1 and os.getpid() not in pids.values()
        assert T.check_workers(ex, ("experiments/atlas/worker.py",))


# ---- the code digest ----------------------------------------------------------------------------------------


def _package_copy(tmp_path: Path) -> Path:
    root = tmp_path / "pkg"
    for rel, text in {
        "__init__.py": "front door",
        "cli.py": "cli",
        "model/biped.py": "model",
        "model/robots/r.toml": "robot",
        "gait/data/g.json": "{}",
        "report/figures.py": "figures",
        "orbital/orbit.py": "orbital",
        "deploy/export.py": "export",
        "experiments/runner.py": "runner",
        "experiments/tasks.py": "tasks",
        "experiments/reproduce.py": "reproduce",
        "experiments/atlas/worker.py": "worker",
        "experiments/atlas/plan.py": "plan",
        "experiments/atlas/specs/s.toml": "spec",
        "notes.md": "not code",
    }.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


ATLAS = ("experiments/atlas/worker.py",)
REPRODUCE = ("experiments/reproduce.py",)


def test_code_digest_covers_what_determines_a_result(tmp_path):
    root = _package_copy(tmp_path)
    assert T.covered_sources(ATLAS, root) == [
        "experiments/atlas/worker.py",
        "experiments/runner.py",
        "gait/data/g.json",
        "model/biped.py",
        "model/robots/r.toml",
    ]
    assert "experiments/reproduce.py" in T.covered_sources(REPRODUCE, root)
    assert "experiments/atlas/worker.py" not in T.covered_sources(REPRODUCE, root)

    def digests():
        T._CODE_DIGESTS.clear()
        return T.code_digest(*ATLAS, root=root), T.code_digest(*REPRODUCE, root=root)

    before = digests()
    assert before[0] != before[1] and all(len(d) == 16 for d in before)
    for rel in ("report/figures.py", "cli.py", "orbital/orbit.py", "experiments/atlas/plan.py", "notes.md"):
        (root / rel).write_text("changed")
        assert digests() == before, rel  # no result depends on it
    (root / "model/robots/r.toml").write_text("another robot")
    after = digests()
    assert after[0] != before[0] and after[1] != before[1]  # both depend on the robot's data
    (root / "experiments/atlas/worker.py").write_text("another worker")
    assert digests()[0] != after[0] and digests()[1] == after[1]  # the atlas's task module, not reproduce's
    T._CODE_DIGESTS.clear()


def test_code_digest_includes_the_library_versions(tmp_path, monkeypatch):
    root = _package_copy(tmp_path)
    T._CODE_DIGESTS.clear()
    one = T.code_digest(root=root)
    T._CODE_DIGESTS.clear()
    monkeypatch.setattr(T, "library_versions", lambda: {"numpy": "0.0"})
    assert T.code_digest(root=root) != one
    T._CODE_DIGESTS.clear()


def test_library_versions_are_the_installed_ones():
    import casadi
    import numpy
    import scipy

    v = T.library_versions()
    assert v["numpy"] == numpy.__version__ and v["scipy"] == scipy.__version__ and v["casadi"] == casadi.__version__


# Today's two digests, as they were before the task runner: each file they read is still read for that caller.
_OLD_REPRODUCE = (
    "model",
    "gait",
    "transverse",
    "riccati",
    "control",
    "sim",
    "_casadi.py",
    "_io.py",
    "_hermite.py",
    "_store.py",
    "experiments/runner.py",
    "experiments/schema.py",
    "experiments/scenarios",
    "experiments/robustness.py",
    "experiments/diagnosis.py",
    "experiments/validate.py",
    "experiments/reproduce.py",
)
_OLD_ATLAS_EXCLUDED = ("cli.py", "experiments/atlas/", "experiments/reproduce.py", "report/")


def test_the_one_digest_reads_at_least_what_each_old_one_read():
    root = Path(hinfwalk.__file__).parent
    files = sorted(
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix in (".py", ".json", ".toml", ".urdf")
    )
    old_reproduce = {f for f in files if any(f == x or f.startswith(x + "/") for x in _OLD_REPRODUCE)}
    assert old_reproduce <= set(T.covered_sources(("experiments/reproduce.py",)))
    old_atlas = {
        f
        for f in files
        if f.endswith((".py", ".json")) and not any(f == x or f.startswith(x) for x in _OLD_ATLAS_EXCLUDED)
    }
    dropped = old_atlas - set(T.covered_sources(ATLAS))
    # left out on purpose: the lazy front door, the C export and the generic orbital layer (no task imports them),
    # and this task runner (it moves calls and results)
    assert all(
        f in ("__init__.py", "experiments/tasks.py") or f.startswith(("deploy/", "orbital/")) for f in dropped
    ), dropped


def _imports(path: Path, root: Path) -> list[str]:
    """The hinfwalk modules a file imports, as paths relative to the package root without suffix."""
    import ast

    package = path.parent.relative_to(root).parts
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += ["/".join(a.name.split(".")[1:]) for a in node.names if a.name.startswith("hinfwalk.")]
        elif isinstance(node, ast.ImportFrom) and node.level:
            base = list(package[: len(package) - node.level + 1])
            out.append("/".join(base + (node.module.split(".") if node.module else [])))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("hinfwalk."):
            out.append("/".join(node.module.split(".")[1:]))
    return out


#: Imports of a left-out part by a file the digest reads, and why they do not change a result: reproduce's validation
#: task writes its section text and figures through report/ (documents, not numbers); reproduce.py draws its figures
#: and writes report.md through it; every task module names its digest through tasks.py.
_ALLOWED = {("experiments/validate.py", "report/"), ("experiments/reproduce.py", "report/")}


def test_no_covered_module_imports_a_left_out_one():
    """What the digest leaves out is not imported by what it reads (else a change there could change a result)."""
    root = Path(hinfwalk.__file__).parent
    problems = []
    for rel in T.covered_sources(ATLAS + REPRODUCE):
        if not rel.endswith(".py"):
            continue
        for target in _imports(root / rel, root):
            for part in T.NOT_TASK_CODE:
                stem = part.rstrip("/").removesuffix(".py")
                if part == "__init__.py" or not (target == stem or target.startswith(stem + "/")):
                    continue
                if part == "experiments/tasks.py" or (rel, part) in _ALLOWED:
                    continue
                if any(rel == m or rel.startswith(part) for m in ATLAS + REPRODUCE if m.startswith(stem)):
                    continue  # a task module importing its own part (the atlas worker its package)
                problems.append(f"{rel} imports {target}")
    assert not problems, problems


# ---- the result cache ---------------------------------------------------------------------------------------


def test_result_cache_is_keyed_by_kind_payload_and_code(tmp_path):
    c = T.ResultCache(tmp_path, "code-1")
    assert c.get("slope", {"a": 1}) is None
    path = c.put("slope", {"a": 1}, {"max": 2.5})
    assert path.parent == tmp_path / "slope" and json.loads(path.read_text())["result"] == {"max": 2.5}
    assert c.get("slope", {"a": 1}) == {"max": 2.5}
    assert c.get("slope", {"a": 2}) is None and c.get("sine", {"a": 1}) is None
    assert T.ResultCache(tmp_path, "code-2").get("slope", {"a": 1}) is None  # other code: never reused
    assert T.ResultCache(tmp_path, "code-1", force=True).get("slope", {"a": 1}) is None
    path.write_text('{"result": ')  # a damaged file (a write is atomic: only a foreign hand makes one)
    assert c.get("slope", {"a": 1}) is None
    assert not list(tmp_path.rglob("*.tmp"))


# ---- the clients: the atlas's driver and reproduce's tasks on any executor --------------------------------

_TINY_SPEC = {
    "name": "tiny",
    "steps": 2,
    "probe_fractions": [0.5],
    "designs": [{"name": "hzd", "controller": {"type": "hzd"}}],
    "families": {"impact_map": {"hi": 40.0, "resolution": 20.0}},
}


def _drive(plan, out: Path, executor) -> list[dict]:
    """Run ``plan`` into ``out`` on ``executor`` (resuming what ``out`` holds); the outcomes executed."""
    from hinfwalk.experiments.atlas.execute import Driver, make_reporter
    from hinfwalk.experiments.atlas.store import RunStore

    store = RunStore(out)
    store.load()
    with executor:
        driver = Driver(plan, store, executor, make_reporter("none"))
        driver.run("test")
    return driver.executed


def test_atlas_driver_resumes_on_the_code_digest(tmp_path):
    """Rerun: everything reused; a plan of other code: nothing reused (the driver knows only the contract)."""
    from hinfwalk.experiments.atlas.plan import make_plan
    from hinfwalk.experiments.atlas.spec import spec_from_dict
    from hinfwalk.experiments.atlas.worker import code_version

    spec = spec_from_dict(_TINY_SPEC)
    plan = make_plan(spec, code_version())
    first = _drive(plan, tmp_path, T.InlineExecutor())
    assert first and all(o["status"] in ("completed", "fall") for o in first)
    assert _drive(make_plan(spec, code_version()), tmp_path, T.InlineExecutor()) == []  # all reused
    other = make_plan(spec, "another version of the code")
    again = _drive(other, tmp_path, T.InlineExecutor())
    assert len(again) == len(first)  # nothing reused
    key = lambda o: (o["status"], o["steps"], o["end_time"], o["max_torque"])  # noqa: E731
    assert sorted(map(key, again)) == sorted(map(key, first))  # the same runs, the same numbers


def test_reproduce_tasks_give_the_same_results_on_dask(tmp_path):
    """A scenario task of the reproduction: in this process, and on an embedded Dask cluster (the worker takes
    the designs from its design store, not from this process), the same metrics and the same saved run.
    """
    import numpy as np

    import hinfwalk.experiments.reproduce as R
    from hinfwalk.experiments.schema import list_scenarios

    sc = next(s for s in list_scenarios() if s.name == "undisturbed").model_dump()
    sc["steps"] = 2
    tasks = [("undisturbed", "scenario", sc)]
    synth = R._Syntheses(R.load_gait(R.GAIT), tmp_path / "synthesis", False, R._Progress(None))
    results = {}
    for how in ("inline", "dask"):
        folder = tmp_path / how
        folder.mkdir()
        cache = R.ResultCache(tmp_path / f"cache-{how}", R._task_code())
        get = (lambda needed: synth.get()) if how == "inline" else (lambda needed: None)  # Dask: its own designs
        executor = None if how == "inline" else R._dask_executor(T.LOCAL_SCHEDULER, 1)
        try:
            results[how], _ = R._run_tasks(tasks, get, folder, cache, 1, R._Progress(None), "s", executor)
        finally:
            if executor is not None:
                executor.close()
    for r in results.values():
        assert r["undisturbed"].pop("wall_time") > 0  # the one measured time
    assert json.dumps(results["inline"], sort_keys=True) == json.dumps(results["dask"], sort_keys=True)
    a, b = (np.load(tmp_path / how / "undisturbed.npz") for how in ("inline", "dask"))
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        if k not in ("meta", "wall_time"):  # bit for bit (NaN padding included)
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes(), k
