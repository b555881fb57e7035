"""The task runner of ``hinfwalk reproduce`` and of the atlas: executors, the code digest, the result cache.

Executor contract
-----------------
An executor runs picklable function calls on worker processes. Every
implementation (:class:`InlineExecutor`, :class:`LocalPool`,
:class:`DaskExecutor`) keeps these rules:

* ``submit(fn, *args, priority=0, worker=None, key=None, retries=0)``
  returns a :class:`Handle` at once. ``fn`` and ``args`` must pickle (a
  module-level function); ``fn(*args)`` runs on one worker. Of the calls
  waiting for a worker, the one of highest ``priority`` starts first, and
  among equal priorities the one submitted first (FIFO). ``worker`` is a
  hint: the worker that should run it if it is free (another may run it);
  an executor that cannot place calls ignores it. ``retries``: how many
  times a call that raised is run again. A call whose worker was lost (the
  process died) is run again on another worker, up to a few times (Dask:
  ``distributed.scheduler.allowed-failures``; :class:`LocalPool`:
  ``lost_allowed``), whatever its ``retries``.
* ``as_completed()`` yields each submitted handle once, when its call has
  finished (returned, raised or was cancelled), in the order they finish.
  Calls submitted while it is being iterated are yielded by the same
  iteration; it ends when no call is waiting or running.
* ``handle.result()`` is the call's return value, or raises its exception;
  ``handle.error()`` is that exception (None if it returned);
  ``handle.worker`` names the worker that ran it (a value for ``worker=``).
* ``run_on_workers(fn, *args)`` calls ``fn(*args)`` once on every worker
  (warm-up, code check) and returns ``{worker: result}``; it waits for the
  calls running at that moment.
* ``n_workers`` (worker processes now), ``description`` (one line for logs).
* ``close()`` stops at once: calls not started are cancelled, running ones
  are killed, the workers stopped. An executor is a context manager whose
  exit calls ``close()``, so a KeyboardInterrupt (or any exception) in the
  parent stops everything before it propagates; what the parent wrote
  stays written, nothing half-written remains (results are written by the
  parent, atomically, as they arrive).

Worker processes never take a Ctrl-C themselves: the parent handles it and
stops them (a Ctrl-C in a terminal reaches the whole process group; a worker
interrupted inside a C call would look like a failed task).

Choosing one: :func:`open_executor` gives a Dask executor for a scheduler
address (the argument, else ``$DASK_SCHEDULER_ADDRESS``) or ``"local"`` (an
embedded ``distributed.LocalCluster``), and the stdlib :class:`LocalPool`
otherwise: the default of both ``reproduce`` and the atlas.

Code digest
-----------
:func:`code_digest` is the one digest of "the code and library versions a
task's result depends on": reproduce's cached results and the atlas's case
digests are named by it, and both check with it that every Dask worker runs
this process's code (:func:`check_workers`).

Result cache
------------
:class:`ResultCache`: one JSON file per task result, ``<folder>/<kind>/<key>.json``,
named by a digest of the task's kind, its payload and the code digest,
written atomically.
"""

from __future__ import annotations

import ctypes
import hashlib
import heapq
import itertools
import json
import logging
import os
import signal
import socket
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from importlib import metadata
from pathlib import Path
from typing import Any

from .._io import atomic_write_json, reraise_interrupt

__all__ = [
    "ExecutorError",
    "Handle",
    "Executor",
    "InlineExecutor",
    "LocalPool",
    "DaskExecutor",
    "open_executor",
    "code_digest",
    "covered_sources",
    "library_versions",
    "worker_identity",
    "check_workers",
    "ResultCache",
    "die_with_parent",
    "stop_pool",
    "LOCAL_SCHEDULER",
    "NOT_TASK_CODE",
]

#: The ``scheduler`` that asks for an embedded Dask ``LocalCluster`` instead of the stdlib process pool.
LOCAL_SCHEDULER = "local"


class ExecutorError(RuntimeError):
    """An executor cannot be opened or used (scheduler unreachable, no workers, workers on other code, ...)."""


# ---- handles ------------------------------------------------------------------------------------------


class Handle:
    """One submitted call (see the module docstring for the contract).

    Parameters
    ----------
    key : str
        The call's name (unique within its executor).
    fn : callable
        The function.
    args : tuple
        Its positional arguments.
    priority : int
        Higher starts first.
    retries : int
        Times the call is run again after it raised.

    Attributes
    ----------
    worker : str or None
        The worker that ran the call (None before it finished, or if it never ran).
    attempts : int
        Times the call was started.
    failures : int
        Times it raised.
    lost : int
        Times its worker was lost while it ran (or was about to).
    """

    def __init__(self, key: str, fn: Callable, args: tuple, priority: int = 0, retries: int = 0):
        self.key = key
        self.fn = fn
        self.args = args
        self.priority = int(priority)
        self.retries = int(retries)
        self.worker: str | None = None
        self.attempts = 0
        self.failures = 0
        self.lost = 0
        self._done = False
        self._value: Any = None
        self._error: BaseException | None = None
        self._fetch: Callable[[], tuple[str | None, Any]] | None = None

    def _finish(self, value: Any = None, error: BaseException | None = None, worker: str | None = None) -> None:
        self._value, self._error, self._done = value, error, True
        if worker is not None:
            self.worker = worker

    def _resolve(self) -> None:
        """Fetch a lazily delivered result (a Dask future's) once."""
        if self._fetch is not None:
            fetch, self._fetch = self._fetch, None
            try:
                worker, value = fetch()
            except Exception as exc:
                reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
                self._finish(error=exc)
            else:
                self._finish(value=value, worker=worker)

    def done(self) -> bool:
        """Whether the call has finished (returned, raised or was cancelled)."""
        return self._done or self._fetch is not None

    def result(self) -> Any:
        """The call's return value.

        Returns
        -------
        object
            What ``fn(*args)`` returned.

        Raises
        ------
        Exception
            The exception the call raised (or why it could not run).
        RuntimeError
            If the call has not finished.
        """
        self._resolve()
        if not self._done:
            raise RuntimeError(f"task {self.key!r} has not finished")
        if self._error is not None:
            raise self._error
        return self._value

    def error(self) -> BaseException | None:
        """The exception the call raised, or None if it returned.

        Returns
        -------
        BaseException or None
        """
        self._resolve()
        if not self._done:
            raise RuntimeError(f"task {self.key!r} has not finished")
        return self._error

    def __repr__(self) -> str:
        state = "pending" if not self.done() else ("failed" if self._error is not None else "finished")
        return f"Handle({self.key!r}, {state})"


def _this_worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _call(fn: Callable, args: tuple) -> tuple[str, Any]:
    """Run ``fn(*args)`` in a worker process; returns (this worker's name, the result)."""
    return _this_worker(), fn(*args)


# ---- the contract -------------------------------------------------------------------------------------


class Executor:
    """The executor contract (the module docstring states its rules); subclasses implement it.

    Attributes
    ----------
    description : str
        One line on where the calls run (for logs and ``atlas.json``).
    """

    description: str = "executor"

    def __init__(self):
        self._keys = itertools.count()

    def _key(self, fn: Callable, key: str | None) -> str:
        return key if key is not None else f"{getattr(fn, '__name__', 'task')}-{next(self._keys)}"

    @property
    def n_workers(self) -> int:
        """Worker processes (now)."""
        raise NotImplementedError

    def submit(
        self, fn: Callable, *args, priority: int = 0, worker: str | None = None, key: str | None = None, retries=0
    ) -> Handle:
        """Submit ``fn(*args)``; returns its handle at once.

        Parameters
        ----------
        fn : callable
            A picklable (module-level) function.
        *args
            Its arguments (picklable).
        priority : int
            Of the calls waiting for a worker, the highest starts first (FIFO among equals).
        worker : str, optional
            The worker that should run it (a :attr:`Handle.worker` value); a hint.
        key : str, optional
            The call's name (default: the function's name and a counter).
        retries : int
            Times the call is run again after it raised (a lost worker's call is run again regardless).

        Returns
        -------
        Handle
        """
        raise NotImplementedError

    def as_completed(self) -> Iterator[Handle]:
        """Each submitted handle once, as its call finishes, until none is waiting or running.

        Returns
        -------
        iterator of Handle
        """
        raise NotImplementedError

    def run_on_workers(self, fn: Callable, *args) -> dict[str, Any]:
        """``fn(*args)`` once on every worker.

        Parameters
        ----------
        fn : callable
            A picklable function.
        *args
            Its arguments.

        Returns
        -------
        dict
            ``{worker: result}``.
        """
        raise NotImplementedError

    def close(self) -> None:
        """Stop at once: cancel what has not started, stop the workers."""
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---- in this process ----------------------------------------------------------------------------------


class InlineExecutor(Executor):
    """Calls run in this process, one at a time, in priority order, when :meth:`as_completed` is iterated.

    For a single worker without the cost of a process (``hinfwalk reproduce --workers 1``).
    A KeyboardInterrupt inside a call propagates at once.
    """

    description = "this process"

    def __init__(self):
        super().__init__()
        self._queue: list = []
        self._seq = itertools.count()

    @property
    def n_workers(self) -> int:
        """1."""
        return 1

    def submit(self, fn, *args, priority=0, worker=None, key=None, retries=0) -> Handle:
        """See :meth:`Executor.submit` (``worker`` is ignored).

        Parameters
        ----------
        fn : callable
            The function.
        *args
            Its arguments.
        priority : int
            Higher runs first.
        worker : str, optional
            Ignored.
        key : str, optional
            The call's name.
        retries : int
            Times a call that raised is run again.

        Returns
        -------
        Handle
        """
        h = Handle(self._key(fn, key), fn, args, priority, retries)
        heapq.heappush(self._queue, (-h.priority, next(self._seq), h))
        return h

    def as_completed(self) -> Iterator[Handle]:
        """Run the waiting calls one by one, highest priority first; yield each handle when it is done.

        Returns
        -------
        iterator of Handle
        """
        me = _this_worker()
        while self._queue:
            _, _, h = heapq.heappop(self._queue)
            while True:
                h.attempts += 1
                try:
                    h._finish(value=h.fn(*h.args), worker=me)
                except Exception as exc:
                    reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
                    h.failures += 1
                    if h.failures <= h.retries:
                        continue
                    h._finish(error=exc, worker=me)
                break
            yield h

    def run_on_workers(self, fn, *args) -> dict[str, Any]:
        """``{this process: fn(*args)}``.

        Parameters
        ----------
        fn : callable
            The function.
        *args
            Its arguments.

        Returns
        -------
        dict
        """
        return {_this_worker(): fn(*args)}

    def close(self) -> None:
        """Drop the calls not run."""
        self._queue.clear()


# ---- the stdlib process pool --------------------------------------------------------------------------

_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_BARRIER = None  # this pool worker's barrier for run_on_workers (set by the initializer)


def die_with_parent(parent_pid: int | None, poll: float = 1.0) -> str:
    """Make this process exit when ``parent_pid`` dies, even by SIGKILL; returns how (``"prctl"`` or ``"watchdog"``).

    On Linux the kernel sends SIGKILL to the process when its parent exits
    (``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread checks every
    ``poll`` seconds whether the parent is still the parent and calls
    ``os._exit`` otherwise. A parent that died before this call is caught
    too (the process is then already re-parented).

    Parameters
    ----------
    parent_pid : int or None
        The parent's pid (None: do not check that it is still alive now).
    poll : float
        Seconds between the watchdog's checks (not on Linux).

    Returns
    -------
    str
        ``"prctl"`` or ``"watchdog"``.
    """
    how = "watchdog"
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
                how = "prctl"
        except (OSError, AttributeError):
            pass
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)  # the parent died before the death signal was armed
    if how == "watchdog" and parent_pid is not None:

        def watch():
            while True:
                time.sleep(poll)
                if os.getppid() != parent_pid:
                    os._exit(1)

        threading.Thread(target=watch, name="hinfwalk-parent-watchdog", daemon=True).start()
    return how


def _pool_worker_init(parent_pid: int, barrier, initializer: Callable | None, initargs: tuple) -> None:
    """A :class:`LocalPool` worker: die with the parent, leave SIGINT to it, keep the barrier, then the user's init."""
    global _BARRIER
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _BARRIER = barrier
    if initializer is not None:
        initializer(*initargs)


def _on_each_worker(fn: Callable, args: tuple, timeout: float) -> tuple[str, Any]:
    """One of ``n`` calls that ``n`` distinct workers run: each waits at the barrier until all ``n`` have started."""
    result = fn(*args)
    _BARRIER.wait(timeout)
    return _this_worker(), result


def stop_pool(pool: ProcessPoolExecutor, timeout: float = 5.0) -> None:
    """Cancel what has not started, terminate the workers (SIGTERM, then SIGKILL after ``timeout`` s), shut down.

    Parameters
    ----------
    pool : concurrent.futures.ProcessPoolExecutor
        The pool.
    timeout : float
        Seconds the workers get to exit after SIGTERM (s).
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + timeout
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)


class LocalPool(Executor):
    """The stdlib process pool (``concurrent.futures.ProcessPoolExecutor``) behind the executor contract.

    Workers exit when this process dies, even by SIGKILL (:func:`die_with_parent`), and ignore SIGINT.
    Priorities are kept here, in this process: a call goes to the pool only when a worker is free
    (never more calls in the pool than workers), so the highest priority waiting starts next and equal
    priorities start in submission order. The worker hint is ignored (any free worker). A worker that
    dies breaks the stdlib pool (every call in it fails, which one killed it is not known): a new pool
    is started and the calls that were in the broken one run again, each up to ``lost_allowed`` times
    (then it fails with ``BrokenProcessPool``); the waiting ones go on.

    Parameters
    ----------
    workers : int, optional
        Worker processes (default: the CPU count).
    initializer : callable, optional
        Called in every worker process as it starts, with ``initargs`` (with the ``fork`` start method,
        the default on Linux, its arguments are inherited, not pickled).
    initargs : tuple
        Arguments of ``initializer``.
    barrier_timeout : float
        Seconds :meth:`run_on_workers` waits for every worker to be free (s).
    lost_allowed : int
        Times a call may be in a pool that broke and still run again (as Dask's ``allowed-failures``).
    """

    def __init__(
        self,
        workers: int | None = None,
        *,
        initializer: Callable | None = None,
        initargs: tuple = (),
        barrier_timeout: float = 600.0,
        lost_allowed: int = 2,
    ):
        super().__init__()
        n = int(workers) if workers is not None else max(1, os.cpu_count() or 1)
        if n < 1:
            raise ExecutorError(f"workers: must be >= 1; got {workers}")
        self._n = n
        self._init = (initializer, tuple(initargs))
        self._barrier_timeout = float(barrier_timeout)
        self._lost_allowed = int(lost_allowed)
        self._queue: list = []  # (-priority, sequence, handle): waiting for a free worker
        self._seq = itertools.count()
        self._running: dict = {}  # pool future -> handle
        self._failed: list[Handle] = []  # finished with an error outside as_completed, to be yielded
        self._pool: ProcessPoolExecutor | None = None
        self._barrier = None
        self._start_pool()
        self.description = f"local process pool, {n} worker process{'es' if n > 1 else ''}"

    def _start_pool(self) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context()
        self._barrier = ctx.Barrier(self._n)
        self._pool = ProcessPoolExecutor(
            max_workers=self._n,
            mp_context=ctx,
            initializer=_pool_worker_init,
            initargs=(os.getpid(), self._barrier, *self._init),
        )

    @property
    def n_workers(self) -> int:
        """The pool's worker processes."""
        return self._n

    def submit(self, fn, *args, priority=0, worker=None, key=None, retries=0) -> Handle:
        """See :meth:`Executor.submit` (``worker`` is ignored: any free worker runs the call).

        Parameters
        ----------
        fn : callable
            A picklable function.
        *args
            Its arguments.
        priority : int
            Higher starts first.
        worker : str, optional
            Ignored.
        key : str, optional
            The call's name.
        retries : int
            Times the call is run again after it raised (a call of a broken pool: see the class).

        Returns
        -------
        Handle
        """
        h = Handle(self._key(fn, key), fn, args, priority, retries)
        heapq.heappush(self._queue, (-h.priority, next(self._seq), h))
        self._dispatch()
        return h

    def _dispatch(self) -> None:
        """Hand the highest-priority waiting calls to the pool while a worker is free."""
        while self._queue and len(self._running) < self._n:
            _, seq, h = heapq.heappop(self._queue)
            try:
                fut = self._pool.submit(_call, h.fn, h.args)
            except BrokenProcessPool as exc:  # a worker died since the last look: a new pool, then this call
                heapq.heappush(self._queue, (-h.priority, seq, h))
                self._failed += self._restart(exc)
                continue
            h.attempts += 1
            self._running[fut] = h

    def _again_or_fail(self, h: Handle, exc: BaseException, lost: bool = False) -> Handle | None:
        """Queue ``h`` again if its retries (``lost``: its allowance of broken pools) allow (None), else finish it
        with ``exc`` (returns it).
        """
        if lost:
            h.lost += 1
        else:
            h.failures += 1
        if (h.lost <= self._lost_allowed) if lost else (h.failures <= h.retries):
            heapq.heappush(self._queue, (-h.priority, next(self._seq), h))
            return None
        h._finish(error=exc)
        return h

    def _restart(self, exc: BaseException) -> list[Handle]:
        """A worker died: a new pool; the running calls again or failed (the failed ones returned)."""
        lost = list(self._running.values())
        self._running.clear()
        stop_pool(self._pool)
        self._start_pool()
        return [h for h in (self._again_or_fail(h, exc, lost=True) for h in lost) if h is not None]

    def as_completed(self) -> Iterator[Handle]:
        """See :meth:`Executor.as_completed`; the free workers get their next calls before a result is yielded.

        Returns
        -------
        iterator of Handle
        """
        while self._running or self._queue or self._failed:
            self._dispatch()
            finished, self._failed = self._failed, []  # failed by a pool that broke while nothing was read
            done, _ = wait(list(self._running), return_when=FIRST_COMPLETED) if self._running else (set(), set())
            broken = None
            for fut in done:
                h = self._running.pop(fut)
                try:
                    worker, value = fut.result()
                except BrokenProcessPool as exc:
                    broken = exc
                    if (h := self._again_or_fail(h, exc, lost=True)) is not None:
                        finished.append(h)
                except Exception as exc:
                    reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
                    if (h := self._again_or_fail(h, exc)) is not None:
                        finished.append(h)
                else:
                    h._finish(value=value, worker=worker)
                    finished.append(h)
            if broken is not None:
                finished += self._restart(broken)
            self._dispatch()  # the free workers start on the next calls while the caller reads these results
            yield from finished

    def run_on_workers(self, fn, *args) -> dict[str, Any]:
        """``fn(*args)`` once in each worker process (``n`` calls held at a barrier until all ``n`` have started).

        Parameters
        ----------
        fn : callable
            A picklable function.
        *args
            Its arguments.

        Returns
        -------
        dict
            ``{"host:pid": result}``, one entry per worker.

        Raises
        ------
        ExecutorError
            If a worker died or the workers were not all free within the barrier's timeout.
        """
        futs = [self._pool.submit(_on_each_worker, fn, args, self._barrier_timeout) for _ in range(self._n)]
        out = {}
        try:
            for f in futs:
                worker, value = f.result()
                out[worker] = value
        except (BrokenProcessPool, threading.BrokenBarrierError) as exc:
            raise ExecutorError(f"workers: cannot run {getattr(fn, '__name__', fn)} on every worker ({exc})") from None
        return out

    def close(self) -> None:
        """Stop at once (nothing left: a plain shutdown; else cancel the waiting calls and kill the running ones)."""
        pending = bool(self._queue or self._running)
        for _, _, h in self._queue:
            h._finish(error=RuntimeError("cancelled: the executor was closed"))
        self._queue.clear()
        self._running.clear()
        if self._pool is None:
            return
        if pending:
            stop_pool(self._pool)
        else:
            self._pool.shutdown(wait=True)
        self._pool = None


# ---- Dask ---------------------------------------------------------------------------------------------


def _dask_call(fn: Callable, args: tuple) -> tuple[str | None, Any]:
    """Run ``fn(*args)`` on a Dask worker; returns (its address, the result)."""
    from distributed import get_worker

    try:
        address = get_worker().address
    except ValueError:  # not in a worker (a client running the task itself)
        address = None
    return address, fn(*args)


def _local_cluster(n: int):
    """A LocalCluster of ``n`` single-threaded worker processes that leave Ctrl-C to this process.

    A Ctrl-C in a terminal reaches the whole process group: the workers would
    print their KeyboardInterrupt tracebacks (and an interrupted compiler
    would look like a failed one) while this process stops the work and
    closes the cluster. The workers are started with SIGINT ignored, a
    disposition that their interpreters keep; this process's handler is
    restored at once. Its worker processes watch a pipe to this process and
    exit at once when it goes away (distributed's ``AsyncProcess``), also on
    ``kill -9``.
    """
    import warnings

    import dask
    from distributed import LocalCluster

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    # Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536 (memory given back eagerly): a synthesis runs
    # 1.39x slower under it (median of 6 pairs, 1.02-1.71; bench/bench_malloc_trim.py): the workers keep glibc's default
    spawn_environ = dask.config.get("distributed.nanny.pre-spawn-environ", {})
    environ = {k: v for k, v in spawn_environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    try:
        with (
            warnings.catch_warnings(),
            dask.config.set({"distributed.nanny.pre-spawn-environ": environ}),
        ):  # "Port 8787 is already in use": the scheduler's HTTP server takes another port, as it should
            warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
            return LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                scheduler_port=0,
                silence_logs=logging.ERROR,
            )
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


class DaskExecutor(Executor):
    """A Dask client behind the executor contract: an existing scheduler, or an embedded LocalCluster.

    Dask places the calls (its priorities, the worker hint as ``workers=[hint], allow_other_workers=True``,
    work stealing, ``retries``); a lost worker's calls are rescheduled by the scheduler.

    Parameters
    ----------
    scheduler : str, optional
        Address of an existing scheduler (``tcp://HOST:PORT``); None or ``"local"``: an embedded
        ``distributed.LocalCluster`` of single-threaded worker processes (glibc's memory trimming kept,
        SIGINT left to this process).
    workers : int, optional
        Worker processes of the embedded cluster (default: the CPU count); an error with a scheduler.
    timeout : float
        Seconds to reach an existing scheduler.
    worker_timeout : float
        Seconds to wait for a first worker on an existing scheduler.
    initializer : callable, optional
        Run once on every worker present when the executor opens (``client.run``; pickled), with ``initargs``.
        Workers that join later do not run it.
    initargs : tuple
        Arguments of ``initializer``.

    Raises
    ------
    ExecutorError
        The scheduler cannot be reached or has no workers, or ``workers`` is invalid.
    """

    def __init__(
        self,
        scheduler: str | None = None,
        workers: int | None = None,
        *,
        timeout: float = 10.0,
        worker_timeout: float = 30.0,
        initializer: Callable | None = None,
        initargs: tuple = (),
    ):
        super().__init__()
        from distributed import Client, as_completed

        address = None if scheduler in (None, LOCAL_SCHEDULER) else scheduler
        self.cluster = None
        if address:
            if workers is not None:
                raise ExecutorError(
                    "workers: applies to the local pool or cluster only; an existing scheduler has the workers it has"
                )
            if "://" not in address and ":" not in address:
                raise ExecutorError(
                    f"scheduler: {address!r} is not an address (expected tcp://HOST:PORT, or {LOCAL_SCHEDULER!r})"
                )
            try:
                client = Client(address, timeout=f"{timeout}s", set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorError(
                    f"scheduler: cannot reach {address} within {timeout:g} s ({type(exc).__name__}: {exc}); start "
                    "one with `dask scheduler`"
                ) from None
            try:
                client.wait_for_workers(1, timeout=worker_timeout)
            except (TimeoutError, OSError):
                client.close()
                raise ExecutorError(
                    f"scheduler: {address} has no workers after {worker_timeout:g} s; "
                    f"start one with `dask worker {address}`"
                ) from None
            self.description = f"scheduler {address}"
        else:
            n = int(workers) if workers is not None else max(1, os.cpu_count() or 1)
            if n < 1:
                raise ExecutorError(f"workers: must be >= 1; got {workers}")
            self.cluster = _local_cluster(n)
            client = Client(self.cluster, set_as_default=False)
            self.description = f"local Dask cluster, {n} worker process{'es' if n > 1 else ''}"
        self.client = client
        self._uid = uuid.uuid4().hex[:12]
        self._handles: dict[str, tuple[Handle, Any]] = {}  # Dask key -> (handle, future)
        self._ac = as_completed([], with_results=False, loop=client.loop)
        if initializer is not None:
            try:
                self.run_on_workers(initializer, *initargs)
            except BaseException:
                self.close()
                raise

    @property
    def n_workers(self) -> int:
        """Workers the scheduler knows now (at least 1)."""
        return len(self.client.scheduler_info().get("workers", {})) or 1

    def submit(self, fn, *args, priority=0, worker=None, key=None, retries=0) -> Handle:
        """See :meth:`Executor.submit`.

        Parameters
        ----------
        fn : callable
            A picklable function.
        *args
            Its arguments.
        priority : int
            Dask's priority (higher first).
        worker : str, optional
            A worker's address: preferred (``allow_other_workers=True``).
        key : str, optional
            The call's name (default: the function's name and a counter); its Dask key adds this executor's id.
        retries : int
            Dask's retries (a lost worker's call is rescheduled regardless, up to ``allowed-failures``).

        Returns
        -------
        Handle
        """
        h = Handle(self._key(fn, key), fn, args, priority, retries)
        where = {"workers": [worker], "allow_other_workers": True} if worker else {}
        fut = self.client.submit(  # a Dask key names a result on the scheduler: unique to this executor
            _dask_call,
            fn,
            args,
            key=f"{h.key}-{self._uid}",
            pure=False,
            priority=h.priority,
            retries=h.retries,
            **where,
        )
        h.attempts = 1
        self._handles[fut.key] = (h, fut)
        self._ac.add(fut)
        return h

    def as_completed(self) -> Iterator[Handle]:
        """See :meth:`Executor.as_completed` (Dask's ``as_completed``; a result is fetched when read).

        Returns
        -------
        iterator of Handle
        """
        while self._handles:
            fut = next(self._ac)
            h, _ = self._handles.pop(fut.key)

            def fetch(fut=fut):
                try:
                    return fut.result()
                finally:
                    fut.release()

            h._fetch = fetch
            yield h

    def run_on_workers(self, fn, *args) -> dict[str, Any]:
        """``client.run(fn, *args)``: once on every worker.

        Parameters
        ----------
        fn : callable
            A picklable function.
        *args
            Its arguments.

        Returns
        -------
        dict
            ``{worker address: result}``.
        """
        return self.client.run(fn, *args)

    def close(self) -> None:
        """Close the client and, if this executor started it, the cluster (its workers stop at once)."""
        self._handles.clear()
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def open_executor(
    scheduler: str | None = None,
    workers: int | None = None,
    *,
    timeout: float = 10.0,
    initializer: Callable | None = None,
    initargs: tuple = (),
) -> Executor:
    """The executor of a sweep or a reproduction: Dask for a scheduler address, else the stdlib process pool.

    Parameters
    ----------
    scheduler : str, optional
        A Dask scheduler's address (default ``$DASK_SCHEDULER_ADDRESS``); ``"local"``: an embedded Dask
        ``LocalCluster``; neither: :class:`LocalPool`.
    workers : int, optional
        Worker processes of the local pool or cluster (default: the CPU count).
    timeout : float
        Seconds to reach an existing scheduler.
    initializer : callable, optional
        Run in every worker as it starts (see :class:`LocalPool` and :class:`DaskExecutor`).
    initargs : tuple
        Arguments of ``initializer``.

    Returns
    -------
    Executor
        :class:`DaskExecutor` or :class:`LocalPool`.

    Raises
    ------
    ExecutorError
        Invalid ``workers``, an unreachable scheduler or one without workers.
    """
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise ExecutorError(f"workers: must be an integer >= 1; got {workers!r}")
    if address is None:
        return LocalPool(workers, initializer=initializer, initargs=initargs)
    return DaskExecutor(address, workers, timeout=timeout, initializer=initializer, initargs=initargs)


# ---- the code a result depends on ---------------------------------------------------------------------

#: Parts of hinfwalk that no task result depends on (left out of :func:`code_digest`), and why:
#: the front door only names objects of the stages (lazily); the command line parses and prints; ``report``
#: turns results into documents and figures and is never an input of one; ``deploy`` (the C export) and
#: ``orbital`` (the generic layer beside the pipeline) are imported by no module a task runs; the atlas's spec,
#: plan and driver build a case's scenario, which is in the case's digest itself; reproduce's plan, summary and
#: figures (its figures have their own digests); this module moves calls and results and computes none. A caller
#: puts back the module that defines its tasks (``task_modules``).
NOT_TASK_CODE = (
    "__init__.py",
    "cli.py",
    "report/",
    "deploy/",
    "orbital/",
    "experiments/atlas/",
    "experiments/reproduce.py",
    "experiments/tasks.py",
)
#: The files of the package a digest reads: sources and their data (gaits, robots, scenarios).
TASK_CODE_SUFFIXES = (".py", ".json", ".toml", ".urdf")
_CODE_DIGESTS: dict[tuple, str] = {}


def _matches(rel: str, part: str) -> bool:
    return rel.startswith(part) if part.endswith("/") else rel == part


def covered_sources(task_modules: Sequence[str] = (), root: str | os.PathLike | None = None) -> list[str]:
    """The package files :func:`code_digest` reads, relative to the package root, sorted.

    Every file with a suffix of :data:`TASK_CODE_SUFFIXES`, but those under :data:`NOT_TASK_CODE`
    that are not named (or under a folder named) in ``task_modules``.

    Parameters
    ----------
    task_modules : sequence of str
        Files or folders (ending with ``/``) of the package, relative to its root, to include even
        if :data:`NOT_TASK_CODE` leaves them out (the modules that define the caller's tasks).
    root : path, optional
        The package root (default: this hinfwalk's).

    Returns
    -------
    list of str
    """
    root = Path(root) if root is not None else Path(__file__).resolve().parents[1]
    out = []
    for p in root.rglob("*"):
        if p.suffix not in TASK_CODE_SUFFIXES or "__pycache__" in p.parts or not p.is_file():
            continue
        rel = p.relative_to(root).as_posix()
        if any(_matches(rel, x) for x in NOT_TASK_CODE) and not any(_matches(rel, m) for m in task_modules):
            continue
        out.append(rel)
    return sorted(out)


def library_versions() -> dict[str, str | None]:
    """Versions of Python and of the libraries a result depends on (NumPy, SciPy, CasADi, MuJoCo; None if absent).

    Read from the installed distributions' metadata: nothing is imported.

    Returns
    -------
    dict
    """
    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in ("numpy", "scipy", "casadi", "mujoco"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def code_digest(*task_modules: str, root: str | os.PathLike | None = None) -> str:
    """16 hex digits of the code and library versions a task's result depends on (once per process).

    The sha256 of every file of :func:`covered_sources` (its path and bytes) and of
    :func:`library_versions`: a change of any of them is a new digest, so that a result computed by
    other code is never taken for this code's.

    Parameters
    ----------
    *task_modules : str
        The modules that define the caller's tasks (see :func:`covered_sources`), e.g.
        ``"experiments/atlas/worker.py"``.
    root : path, optional
        The package root (default: this hinfwalk's; the tests give a copy).

    Returns
    -------
    str
    """
    key = (tuple(task_modules), None if root is None else str(root))
    if key not in _CODE_DIGESTS:
        base = Path(root) if root is not None else Path(__file__).resolve().parents[1]
        h = hashlib.sha256()
        for rel in covered_sources(task_modules, base):
            h.update(rel.encode() + b"\0" + (base / rel).read_bytes() + b"\0")
        h.update(json.dumps(library_versions(), sort_keys=True).encode())
        _CODE_DIGESTS[key] = h.hexdigest()[:16]
    return _CODE_DIGESTS[key]


def worker_identity(task_modules: Sequence[str] = ()) -> dict:
    """This process: host, pid, hinfwalk's version and the :func:`code_digest` of ``task_modules``.

    Parameters
    ----------
    task_modules : sequence of str
        As for :func:`code_digest`.

    Returns
    -------
    dict
        ``host``, ``pid``, ``version``, ``code_version``.
    """
    import hinfwalk

    return {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "version": hinfwalk.__version__,
        "code_version": code_digest(*task_modules),
    }


def check_workers(executor: Executor, task_modules: Sequence[str] = ()) -> dict:
    """Check that every worker of ``executor`` runs this process's code (:func:`code_digest` of ``task_modules``).

    Parameters
    ----------
    executor : Executor
        The executor.
    task_modules : sequence of str
        As for :func:`code_digest`.

    Returns
    -------
    dict
        ``{worker: worker_identity}``.

    Raises
    ------
    ExecutorError
        A worker cannot run hinfwalk, or runs other code.
    """
    mine = code_digest(*task_modules)
    field = "scheduler" if isinstance(executor, DaskExecutor) else "workers"
    try:
        infos = executor.run_on_workers(worker_identity, tuple(task_modules))
    except Exception as exc:
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        raise ExecutorError(
            f"{field}: its workers cannot run hinfwalk ({type(exc).__name__}: {exc}); install hinfwalk where the "
            "workers run"
        ) from None
    bad = {w: i["code_version"] for w, i in infos.items() if i["code_version"] != mine}
    if bad:
        raise ExecutorError(f"{field}: workers run other hinfwalk code than this process ({mine}): {bad}")
    return infos


# ---- the result cache ---------------------------------------------------------------------------------


class ResultCache:
    """Task results as JSON, ``<folder>/<kind>/<key>.json``, keyed by the task and the code (written atomically).

    The key is a digest of the task's kind, its payload (JSON) and ``code`` (a :func:`code_digest`):
    a result of other code, or of another payload, is never read.

    Parameters
    ----------
    folder : path
        The cache's folder.
    code : str
        The code digest of the tasks' results.
    force : bool
        Read nothing (every task is computed again; results are still written).
    """

    def __init__(self, folder: str | os.PathLike, code: str, *, force: bool = False):
        self.folder = Path(folder)
        self.code = str(code)
        self.force = bool(force)

    def key(self, kind: str, payload) -> str:
        """16 hex digits of ``[kind, payload, code]`` (JSON, keys sorted).

        Parameters
        ----------
        kind : str
            The task's kind.
        payload : object
            Its JSON-able arguments.

        Returns
        -------
        str
        """
        blob = json.dumps([kind, payload, self.code], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def path(self, kind: str, payload) -> Path:
        """The file of a task's result.

        Parameters
        ----------
        kind : str
            The task's kind.
        payload : object
            Its arguments.

        Returns
        -------
        pathlib.Path
        """
        return self.folder / kind / f"{self.key(kind, payload)}.json"

    def get(self, kind: str, payload):
        """The cached result, or None (none, unreadable, or ``force``).

        Parameters
        ----------
        kind : str
            The task's kind.
        payload : object
            Its arguments.

        Returns
        -------
        object or None
        """
        if self.force:
            return None
        try:
            return json.loads(self.path(kind, payload).read_text())["result"]
        except (OSError, ValueError, KeyError):
            return None

    def put(self, kind: str, payload, result) -> Path:
        """Write a result (atomically: a reader sees the old file or the whole new one).

        Parameters
        ----------
        kind : str
            The task's kind.
        payload : object
            Its arguments.
        result : object
            The JSON-able result.

        Returns
        -------
        pathlib.Path
            The file written.
        """
        return atomic_write_json(
            self.path(kind, payload), {"kind": kind, "payload": payload, "code": self.code, "result": result}
        )
