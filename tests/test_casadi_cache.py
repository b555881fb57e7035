"""The compile cache: stale temporary folders of killed compiles are cleaned, a library is compiled once however many
processes need it at the same time, the flags are part of the key."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hinfwalk import _casadi as C

pytestmark = pytest.mark.skipif(C._compiler() is None, reason="no C compiler")


def _fn(name: str, k: float = 2.0) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function(name, [x], [ca.sin(x) * k + ca.dot(x, x)])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("HINFWALK_CACHE", str(folder))
    monkeypatch.delenv("HINFWALK_CFLAGS", raising=False)
    monkeypatch.delenv("HINFWALK_NO_COMPILE", raising=False)
    return C.cache_dir()


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _mkdir(folder: Path, name: str, age: float = 0.0) -> Path:
    d = folder / name
    d.mkdir()
    (d / "f.c").write_text("int x;")
    if age:
        t = time.time() - age
        os.utime(d, (t, t))
    return d


def test_stale_temporaries_are_removed_and_live_ones_kept(cache):
    host = socket.gethostname()
    dead = _mkdir(cache, f"tmp-{host}-{_dead_pid()}-abc")
    mine = _mkdir(cache, f"tmp-{host}-{os.getpid()}-def")
    other_host_new = _mkdir(cache, "tmp-elsewhere-1-ghi")
    other_host_old = _mkdir(cache, "tmp-elsewhere-1-jkl", age=2 * C.STALE_AGE)
    legacy_old = _mkdir(cache, "tmpq8x_old", age=2 * C.STALE_AGE)  # the TemporaryDirectory names of earlier versions
    legacy_new = _mkdir(cache, "tmpq8x_new")
    lock_old = cache / ".x.so.lock"
    lock_old.write_text("")
    os.utime(lock_old, (time.time() - 2 * C.STALE_AGE,) * 2)
    lock_free = cache / ".y.so.lock"  # left by a killed process: the kernel released its lock
    lock_free.write_text("")
    lock_held = cache / ".z.so.lock"  # a compile in progress
    lib = cache / "keep_0123.so"
    lib.write_bytes(b"\0")
    os.utime(lib, (time.time() - 10 * C.STALE_AGE,) * 2)
    with open(lock_held, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        removed = set(C.clean_stale_temporaries(cache))
    assert removed == {dead, other_host_old, legacy_old, lock_old, lock_free}
    for p in (mine, other_host_new, legacy_new, lib, lock_held):
        assert p.exists()


def test_a_killed_compile_is_cleaned_at_the_next_compile(cache, tmp_path):
    slow_cc = tmp_path / "slowcc"
    slow_cc.write_text(f'#!/bin/sh\nsleep 60\nexec {C._compiler()} "$@"\n')
    slow_cc.chmod(0o755)
    script = textwrap.dedent(
        """
        import casadi as ca
        from hinfwalk._casadi import compile_function
        x = ca.SX.sym("x")
        compile_function(ca.Function("killed", [x], [x * 3]))
        """
    )
    env = {**os.environ, "HINFWALK_CACHE": str(cache), "CC": str(slow_cc)}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    try:
        deadline = time.monotonic() + 30
        while not list(cache.glob(f"tmp-*-{proc.pid}-*/killed.c")) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = list(cache.glob(f"tmp-*-{proc.pid}-*"))
        assert len(left) == 1, list(cache.iterdir())
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert left[0].exists()  # what a SIGKILL leaves behind
    f = C.compile_function(_fn("next_compile"))
    assert not left[0].exists()
    assert float(f(np.ones(3))[0]) == pytest.approx(2 * np.sin(1.0) + 3.0)
    assert not list(cache.glob("tmp*")) and not list(cache.glob(".*.lock"))


def test_concurrent_processes_compile_a_library_once(cache, tmp_path):
    slow_cc = tmp_path / "slowcc"
    slow_cc.write_text(f'#!/bin/sh\nsleep 2\nexec {C._compiler()} "$@"\n')
    slow_cc.chmod(0o755)
    log = tmp_path / "log.jsonl"
    script = textwrap.dedent(
        """
        import casadi as ca, numpy as np
        from hinfwalk._casadi import compile_function
        x = ca.SX.sym("x", 3)
        f = compile_function(ca.Function("shared", [x], [ca.sin(x) * 2.0 + ca.dot(x, x)]))
        print(float(f(np.ones(3))[0]))
        """
    )
    env = {**os.environ, "HINFWALK_CACHE": str(cache), "CC": str(slow_cc), "HINFWALK_COMPILE_LOG": str(log)}
    procs = [
        subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, text=True) for _ in range(3)
    ]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert all(float(o) == pytest.approx(2 * np.sin(1.0) + 3.0) for o in outs)
    recs = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(recs) == 3 and len({r["digest"] for r in recs}) == 1
    assert sorted(r["cached"] for r in recs) == [False, True, True]  # one compiled, two waited and loaded it
    assert len(list(cache.glob("shared_*.so"))) == 1
    assert not list(cache.glob("tmp*")) and not list(cache.glob(".*.lock"))


def test_flags_are_part_of_the_key_and_give_the_same_numbers(cache, monkeypatch):
    x = np.array([0.3, -1.2, 2.0])
    assert C.default_flags() == C.DEFAULT_FLAGS
    f2 = C.compile_function(_fn("flagged"))
    monkeypatch.setenv("HINFWALK_CFLAGS", "-O0 -fno-fast-math")
    assert C.default_flags() == ("-O0", "-fno-fast-math")
    f1 = C.compile_function(_fn("flagged"))
    libs = sorted(cache.glob("flagged_*.so"))
    assert len(libs) == 2
    assert np.array_equal(np.asarray(f1(x)), np.asarray(f2(x)))
    assert np.allclose(np.asarray(f1(x)), np.asarray(_fn("flagged")(x)), rtol=1e-14, atol=0)
    shutil.rmtree(cache)


def test_a_cached_library_is_found_without_generating_c_and_content_changes_the_key(cache, tmp_path, monkeypatch):
    log = tmp_path / "log.jsonl"
    monkeypatch.setenv("HINFWALK_COMPILE_LOG", str(log))
    x = np.array([0.1, 0.2, 0.3])
    a = C.compile_function(_fn("same_name", 2.0))
    again = C.compile_function(_fn("same_name", 2.0))  # a new object with the same expression
    other = C.compile_function(_fn("same_name", 3.0))  # same name, other content
    recs = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["cached"] for r in recs] == [False, True, False]
    assert recs[1]["c_bytes"] is None and recs[0]["c_bytes"] > 0  # the hit generated no C
    assert recs[0]["digest"] == recs[1]["digest"] != recs[2]["digest"]
    assert np.allclose(np.asarray(again(x)), np.asarray(a(x)))
    assert np.allclose(np.asarray(other(x)), np.asarray(_fn("same_name", 3.0)(x)), rtol=1e-14, atol=0)


def test_compile_modes(cache, monkeypatch):
    x = np.array([0.1, 0.2, 0.3])
    monkeypatch.setenv("HINFWALK_COMPILE", "cached")
    fn = _fn("moded")
    vm = C.compile_function(fn)
    assert (
        vm is fn and vm.class_name() == "SXFunction" and not list(cache.glob("moded_*.so"))
    )  # not cached: the VM, nothing compiled
    monkeypatch.setenv("HINFWALK_COMPILE", "always")
    compiled = C.compile_function(_fn("moded"))
    assert compiled is not fn and len(list(cache.glob("moded_*.so"))) == 1
    monkeypatch.setenv("HINFWALK_COMPILE", "cached")
    again = C.compile_function(_fn("moded"))  # cached now: the library is used
    assert again.class_name() == "External" and fn.class_name() == "SXFunction"
    monkeypatch.setenv("HINFWALK_COMPILE", "never")
    assert C.compile_function(fn) is fn
    assert np.array_equal(np.asarray(again(x)), np.asarray(compiled(x)))
    assert np.array_equal(np.asarray(vm(x)), np.asarray(compiled(x)))  # the VM: bitwise the same here
    monkeypatch.setenv("HINFWALK_COMPILE", "sometimes")
    with pytest.raises(ValueError, match="HINFWALK_COMPILE must be one of always, cached, never"):
        C.compile_function(fn)
    monkeypatch.delenv("HINFWALK_COMPILE")
    monkeypatch.setenv("HINFWALK_NO_COMPILE", "1")
    assert C.compile_mode() == "never"


def _helpers_fn(name: str) -> ca.Function:
    """A function whose C uses CasADi's generated helpers and multiply-adds (what FMA contraction would fuse)."""
    x = ca.SX.sym("x", 4)
    grid = np.linspace(-3.0, 3.0, 41)
    linear = ca.interpolant("lin", "linear", [grid], np.cos(grid) + 0.1 * grid**2)
    spline = ca.interpolant("spl", "bspline", [grid], np.sin(grid))
    out = [
        x[0] * x[1] + x[2],
        x[0] * x[1] - x[2] * x[3],
        ca.sin(x[0]) * ca.cos(x[1]) + ca.cos(x[0]) * ca.sin(x[1]),
        ca.fmax(x[0], x[1]) * ca.fmin(x[2], x[3]) + ca.fabs(x[3]) * x[0],
        x[0] ** 2 * x[1] + x[2] ** 2,
        ca.if_else(x[0] > x[1], x[2] * x[3] + 1.0, x[3] * x[0] - 1.0),
        linear(x[0]) * x[1] + spline(x[2]),
        ca.sqrt(ca.fabs(x[0] * x[3] + x[1] * x[2])) + ca.atan2(x[1], x[2] * x[0] + x[3]),
    ]
    return ca.Function(name, [x], [ca.vertcat(*out)])


def test_default_flags_give_bitwise_the_vms_numbers(cache):
    # the default flags inline the helpers and optimize (-O3) but must not change a rounding: no FMA contraction,
    # no fast-math; 400 random points where a fused multiply-add would differ from the VM in some last bits
    fn = _helpers_fn("helpers_bitwise")
    X = np.random.default_rng(7).uniform(-2.5, 2.5, size=(4, 400))
    vm = np.asarray(fn.map(400)(X))
    compiled = C.compile_function(fn).map(400)
    assert list(cache.glob("helpers_bitwise_*.so"))
    assert np.array_equal(np.asarray(compiled(X)), vm)


def test_a_native_library_is_keyed_by_the_processor(cache, monkeypatch):
    # a library compiled for this processor's instruction set must never be loaded on another one (a shared cache)
    native = (*C.PORTABLE_FLAGS, "-march=native")
    assert C._target(native) == (C.host_cpu(),) and C._target(C.PORTABLE_FLAGS) == ()
    assert C.host_cpu() and C.host_cpu() == C.host_cpu()
    here = C.compile_function(_fn("native_keyed"), flags=native)
    assert len(list(cache.glob("native_keyed_*.so"))) == 1
    path_here = C._alias_path("some-alias", native, C._compiler())
    monkeypatch.setattr(C, "host_cpu", lambda: "another processor")
    there = C.compile_function(_fn("native_keyed"), flags=native)
    assert len(list(cache.glob("native_keyed_*.so"))) == 2  # compiled again, not loaded
    assert C._alias_path("some-alias", native, C._compiler()) != path_here
    assert C._alias_path("some-alias", C.PORTABLE_FLAGS, C._compiler()) == C._alias_path(
        "some-alias", C.PORTABLE_FLAGS, C._compiler()
    )
    x = np.array([0.3, -1.2, 2.0])
    assert np.array_equal(np.asarray(here(x)), np.asarray(there(x)))


def test_compiled_library_names_the_symbol_of_a_compiled_function(cache):
    """The C entry of a compiled function (what the MuJoCo engine's C loop calls): its library and symbol,
    with CasADi's work-size function beside it; none for the VM's function."""
    import ctypes

    f = _fn("quiet_probe")
    assert C.compiled_library(f) is None
    lib, name = C.compiled_library(C.compile_function(f))
    assert name == "quiet_probe" and Path(lib).parent == cache
    assert hasattr(ctypes.CDLL(lib), "quiet_probe_work")
    again = C.load_compiled  # a library loaded through an alias is known too
    C.compile_functions([_fn("quiet_alias")], alias="probe-alias")
    (loaded,) = again("probe-alias")
    assert C.compiled_library(loaded)[1] == "quiet_alias"


def test_a_c_library_of_the_callers_is_compiled_once_and_keyed(cache, monkeypatch):
    """compile_c_library: compiled once (the second call finds it), a new source or key is a new library, the
    "cached" mode compiles nothing, "never" gives none, a source that does not compile gives None and a warning."""
    import ctypes

    src = "double twice(double x) { return 2.0 * x; }\n"
    lib = C.compile_c_library("probe", src)
    fn = ctypes.CDLL(str(lib)).twice
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
    assert fn(1.25) == 2.5
    stamp = lib.stat().st_mtime_ns
    assert C.compile_c_library("probe", src) == lib and lib.stat().st_mtime_ns == stamp
    other = C.compile_c_library("probe", src, key="headers 2")
    assert other is not None and other != lib
    monkeypatch.setenv("HINFWALK_COMPILE", "cached")
    assert C.compile_c_library("probe", src) == lib
    assert C.compile_c_library("probe", src + "int unused;\n") is None
    monkeypatch.setenv("HINFWALK_COMPILE", "never")
    assert C.compile_c_library("probe", src) is None
    monkeypatch.setenv("HINFWALK_COMPILE", "always")
    with pytest.warns(UserWarning, match="compiling broken failed, using Python instead"):
        assert C.compile_c_library("broken", "this is not C") is None


def test_a_c_library_in_a_read_only_cache_is_none_with_a_warning(cache, monkeypatch):
    """A cache that cannot be written (its other libraries already there): no library, a warning, no error."""

    def read_only(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(cache))

    monkeypatch.setattr(C.tempfile, "mkdtemp", read_only)  # where the compile writes first
    with pytest.warns(UserWarning, match="compiling probe_ro failed, using Python instead: .*Permission denied"):
        assert C.compile_c_library("probe_ro", "int one(void) { return 1; }\n") is None
