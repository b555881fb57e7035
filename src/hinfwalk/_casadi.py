"""CasADi helpers: fast NumPy calls and compiled (C) functions with a disk cache.

Two things make CasADi fast from Python:

* :class:`FastFunction` calls a ``casadi.Function`` through preallocated
  buffers (``Function.buffer``): about 1-3 microseconds per call instead of
  the ~80 microseconds of the generic ``f(x)`` path, which converts every
  argument to a ``DM``.
* :func:`compile_function` generates C code for a function, compiles it once
  with the system C compiler and loads it back; the shared library is cached
  on disk under a hash of the functions' CasADi serialization (what the
  generated source is a function of; cheaper to compute than the source), the
  compiler, its flags and CasADi's version, so a second process (or a second
  run) pays nothing. Without a compiler the CasADi virtual machine is used,
  which gives the same numbers, only slower.

The default flags, ``-O3 -fno-semantic-interposition -ffp-contract=off``
(measured on the simulator's chunks): CasADi's generated helpers
(``casadi_sq``, ``casadi_fabs``, ``casadi_copy``, ...) are global symbols of
a position-independent library, so without ``-fno-semantic-interposition``
the compiler may not inline them, and ``-O2``/``-O3`` then run within 4-10 %
of ``-O1``; with it the replayed chunk calls of a 10-step walk run 1.17-1.32x
faster than at ``-O1`` (best of 31 replays in one process: HZD paper 1.18,
output feedback 1.24-1.31, PD 1.26, state feedback 1.32), for about 1.5x the
compile CPU (the test suite's 8 chunk libraries: 21 -> 32 s). ``-ffp-contract=off`` keeps the compiler from fusing a
multiply and an add into one rounding (FMA, the default at ``-O2`` on targets
that have it): the compiled numbers stay bitwise those of CasADi's VM and of
``-O1``. On Linux x86-64 ``-march=native`` is added (the processor's own
instructions, AVX and the like; still no FMA): another 4-7 %, 1.35x over
``-O1`` for the robust output feedback; the library's key then holds the
processor (:func:`host_cpu`). ``-O0`` compiles 2-5x faster than ``-O1`` but
runs 1.4-1.9x slower.
``HINFWALK_CFLAGS`` chooses others. ``HINFWALK_COMPILE`` (:func:`compile_mode`)
says whether to compile at all: a simulator that runs once is done sooner in
CasADi's VM than compiled (e.g. 0.7 s against 2.9 s for 18 steps of the
H-infinity output feedback, 0.9 s against 17 s for the 10 ms sample).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import warnings
import weakref
from pathlib import Path

import casadi as ca
import numpy as np

from ._io import atomic_write_bytes, pid_alive, reraise_interrupt

__all__ = [
    "FastFunction",
    "compile_function",
    "compile_functions",
    "load_compiled",
    "cache_dir",
    "clean_stale_temporaries",
    "default_flags",
    "DEFAULT_FLAGS",
    "PORTABLE_FLAGS",
    "host_cpu",
    "compile_mode",
    "COMPILE_MODES",
    "compiled_library",
    "compile_c_library",
]


def cache_dir() -> Path:
    """Folder of compiled functions: ``$HINFWALK_CACHE`` or ``~/.cache/hinfwalk``."""
    root = os.environ.get("HINFWALK_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "hinfwalk"
    path.mkdir(parents=True, exist_ok=True)
    return path


#: What :func:`compile_functions` does on a cache miss (``$HINFWALK_COMPILE``).
COMPILE_MODES = ("always", "cached", "never")


def compile_mode() -> str:
    """What :func:`compile_functions` does with a function whose library is not cached (``$HINFWALK_COMPILE``).

    ``"always"`` (the default): compile it; ``"cached"``: use a library that
    is already cached, never run the compiler (the CasADi VM otherwise);
    ``"never"``: the VM (also what ``HINFWALK_NO_COMPILE`` set to anything
    means).

    The VM gives bitwise the same numbers as the compiled code (checked on whole
    runs) and is 1.5-5x slower to evaluate, but needs no compile: for a
    simulator run once, the VM is the faster way (``reproduce`` uses
    ``"cached"`` for its one-shot tasks).

    Returns
    -------
    str
        One of :data:`COMPILE_MODES`.
    """
    if os.environ.get("HINFWALK_NO_COMPILE"):
        return "never"
    mode = os.environ.get("HINFWALK_COMPILE", "always").strip().lower() or "always"
    if mode not in COMPILE_MODES:
        raise ValueError(f"HINFWALK_COMPILE must be one of {', '.join(COMPILE_MODES)}; got {mode!r}")
    return mode


def _compiler() -> str | None:
    if compile_mode() == "never":
        return None
    for cc in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


#: Flags of the C compiler for any target: optimized, CasADi's helpers inlinable, no fused multiply-adds.
PORTABLE_FLAGS: tuple[str, ...] = ("-O3", "-fno-semantic-interposition", "-ffp-contract=off")
#: Optimization flags of the C compiler (``$HINFWALK_CFLAGS`` overrides them): :data:`PORTABLE_FLAGS`, and on
#: Linux x86-64 (where GCC and Clang both take it and :func:`host_cpu` can name the processor) also
#: ``-march=native``, the processor's own instruction set (with ``-ffp-contract=off`` the numbers stay bitwise the
#: VM's; the library is keyed by the processor, so a shared cache never hands it to another one).
DEFAULT_FLAGS: tuple[str, ...] = PORTABLE_FLAGS + (
    ("-march=native",) if sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64") else ()
)
_NATIVE = ("-march=native", "-mcpu=native", "-mtune=native")


@functools.lru_cache(maxsize=None)
def host_cpu() -> str:
    """The processor a ``-march=native`` library is compiled for: its vendor, model and instruction-set flags
    (``/proc/cpuinfo``; elsewhere :func:`platform.uname`'s machine and processor).

    Returns
    -------
    str
        An identity string; equal on processors with the same model and the same flags.
    """
    with contextlib.suppress(OSError, ValueError):
        first = Path("/proc/cpuinfo").read_text().split("\n\n", 1)[0]
        fields = {k.strip(): v.strip() for k, _, v in (line.partition(":") for line in first.splitlines())}
        keys = ("vendor_id", "model name", "flags", "CPU implementer", "CPU part", "Features")
        return "|".join(fields.get(k, "") for k in keys)
    uname = platform.uname()
    return f"{uname.machine}|{uname.processor}"


def _target(flags: tuple[str, ...]) -> tuple[str, ...]:
    """What a library's key holds besides its flags: the processor, for flags that compile for this one."""
    return (host_cpu(),) if any(f.startswith(_NATIVE) for f in flags) else ()


def compile_function(fn: ca.Function, *, flags: tuple[str, ...] | None = None, verbose: bool = False) -> ca.Function:
    """Return a compiled (C) equivalent of ``fn``, or ``fn`` itself if no compiler works.

    Parameters
    ----------
    fn : casadi.Function
        Any CasADi function that supports code generation.
    flags : tuple of str, optional
        Optimization flags for the C compiler (default :func:`default_flags`).
    verbose : bool
        Print the compiler command.

    Returns
    -------
    casadi.Function
        A function with the same signature, evaluated by compiled code.
    """
    return compile_functions([fn], flags=flags, verbose=verbose)[0]


def compile_functions(
    fns: list, *, flags: tuple[str, ...] | None = None, verbose: bool = False, alias: str | None = None
) -> list:
    """Compile several CasADi functions into one shared library (one compiler call); see :func:`compile_function`.

    The functions must have distinct names. Returns them in the same order,
    compiled, or unchanged if no compiler works.

    A process that needs a library another process is compiling waits for it
    (a lock file next to the library) instead of compiling it a second time;
    temporary folders that killed compiles left behind are removed first
    (:func:`clean_stale_temporaries`).

    ``alias``: a key of the caller that determines ``fns`` (a digest of what they are built from,
    :func:`hinfwalk._fingerprint.state_digest`); the library is then also recorded under it, so that
    :func:`load_compiled` finds it without the functions being built.
    """
    fns = list(fns)
    names = [f.name() for f in fns]
    if len(set(names)) != len(names):
        raise ValueError(f"compile_functions needs distinct function names; got {names}")
    cc = _compiler()
    if cc is None or not fns:
        return fns
    flags = tuple(flags) if flags is not None else default_flags()
    name = names[0] if len(fns) == 1 else f"{names[0]}_and_{len(fns) - 1}"
    t_gen = time.perf_counter()
    source = None
    key = _structure_key(fns)
    if key is None:  # a function CasADi cannot serialize: key the library by its C source
        source = _generate(fns, name)
        key = "c:" + source
    digest = hashlib.sha256("|".join((key, *flags, cc, ca.__version__, *_target(flags))).encode()).hexdigest()[:16]
    t_gen = time.perf_counter() - t_gen
    folder = cache_dir()
    lib = folder / f"{name}_{digest}.so"
    t_cc = time.perf_counter()
    hit = lib.exists()
    if not hit and compile_mode() == "cached":
        _log_compile(name, digest, None, t_gen, 0.0, False, flags, vm=True)
        return fns
    if not hit:
        with _compile_lock(folder / f".{lib.name}.lock"):
            hit = lib.exists()  # another process compiled it while this one waited
            if not hit:
                clean_stale_temporaries(folder)
                t = time.perf_counter()
                source = source if source is not None else _generate(fns, name)
                t_gen += time.perf_counter() - t
                t_cc += time.perf_counter() - t  # compile_s: the compiler only
                if not _compile_source(cc, flags, name, source, lib, verbose):
                    return fns
    _log_compile(
        name, digest, len(source) if source is not None else None, t_gen, time.perf_counter() - t_cc, hit, flags
    )
    if alias is not None:
        _record_alias(alias, flags, cc, lib, names)
    return _externals(lib, names)


#: The shared library and symbol of each function that :func:`compile_functions` or :func:`load_compiled` returned.
_LIBRARY_OF: "weakref.WeakKeyDictionary[ca.Function, tuple[str, str]]" = weakref.WeakKeyDictionary()


def _externals(lib: Path, names: list) -> list:
    fns = [ca.external(str(n), str(lib)) for n in names]
    for f, n in zip(fns, names):
        _LIBRARY_OF[f] = (str(lib), str(n))
    return fns


def compiled_library(fn: ca.Function) -> tuple[str, str] | None:
    """Where a compiled function's C code is: (shared library path, symbol name), or None.

    For the functions :func:`compile_functions` and :func:`load_compiled` return (None for any other,
    the CasADi VM's among them). The symbol follows CasADi's generated C interface
    (``name(arg, res, iw, w, mem)`` with ``name_work`` giving the work sizes), so C code of the
    caller's can call it with no Python in between (the MuJoCo engine's quiet samples do).

    Parameters
    ----------
    fn : casadi.Function
        A function returned by :func:`compile_functions` or :func:`load_compiled`.

    Returns
    -------
    tuple of (str, str) or None
    """
    return _LIBRARY_OF.get(fn)


def _alias_path(alias: str, flags: tuple[str, ...], cc: str) -> Path:
    digest = hashlib.sha256("|".join((alias, *flags, cc, ca.__version__, *_target(flags))).encode()).hexdigest()[:32]
    return cache_dir() / "aliases" / f"{digest}.json"


def _record_alias(alias: str, flags: tuple[str, ...], cc: str, lib: Path, names: list) -> None:
    """Write ``alias -> (library, function names)`` atomically (a read-only cache records nothing)."""
    path = _alias_path(alias, flags, cc)
    record = json.dumps({"library": lib.name, "functions": list(names)}).encode()
    with contextlib.suppress(OSError):
        if not path.exists() or path.read_bytes() != record:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, record)


def load_compiled(alias: str, *, flags: tuple[str, ...] | None = None) -> list | None:
    """The compiled functions an earlier :func:`compile_functions` call recorded under ``alias``, or None.

    None when nothing was recorded under this alias with these flags, this compiler and this CasADi
    version, when the library is gone, or when no compiler is to be used (``HINFWALK_COMPILE=never``):
    the caller then builds the functions and calls :func:`compile_functions`. The library is the very
    file that :func:`compile_functions` would load for the functions the alias stands for, so the
    numbers are the same bit for bit.

    Parameters
    ----------
    alias : str
        The caller's key (see :func:`compile_functions`).
    flags : tuple of str, optional
        The C compiler's flags (default :func:`default_flags`).

    Returns
    -------
    list of casadi.Function or None
        In the order they were compiled.
    """
    cc = _compiler()
    if cc is None:
        return None
    flags = tuple(flags) if flags is not None else default_flags()
    t = time.perf_counter()
    try:
        record = json.loads(_alias_path(alias, flags, cc).read_text())
        lib_name, names = record["library"], record["functions"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    lib = cache_dir() / str(lib_name)
    if Path(str(lib_name)).name != lib_name or not lib.is_file():
        return None
    try:
        fns = _externals(lib, names)
    except RuntimeError:  # a library that does not load (or lacks a function): build and compile instead
        return None
    base = lib.stem.rsplit("_", 1)
    _log_compile(base[0], base[-1], None, time.perf_counter() - t, 0.0, True, flags, alias=True)
    return fns


def _generate(fns: list, name: str) -> str:
    """The C source of ``fns`` (one file)."""
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "verbose": False})
    for f in fns:
        cg.add(f)
    return cg.dump()


def _structure_key(fns: list) -> str | None:
    """CasADi's serialization of ``fns`` (names included): what the generated C is a function of.

    Serializing is several times cheaper than generating the C (0.02 s instead
    of 0.2 s for a simulator chunk), so a cached library is found without
    generating its source; deterministic across processes. None if a function
    cannot be serialized.
    """
    try:
        return "s:" + "\x00".join(f"{f.name()}\x01{f.serialize()}" for f in fns)
    except Exception as exc:
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        return None


def default_flags() -> tuple[str, ...]:
    """The C compiler's flags: ``$HINFWALK_CFLAGS`` (split on spaces) or :data:`DEFAULT_FLAGS`."""
    env = os.environ.get("HINFWALK_CFLAGS")
    return tuple(env.split()) if env else DEFAULT_FLAGS


def compile_c_library(
    name: str, source: str, *, extra_flags: tuple[str, ...] = (), include: tuple[str, ...] = (), key: str = ""
) -> Path | None:
    """A shared library of C ``source`` of the caller's, compiled once into :func:`cache_dir`; None if none is had.

    Keyed like :func:`compile_functions`' libraries (the source, the flags, the compiler, the processor for
    ``-march=native``) and by ``key`` (what else the library depends on: the versions of the headers it
    includes); compiled under a lock, replaced atomically. None when :func:`compile_mode` is ``"never"``,
    when it is ``"cached"`` and the library was never compiled, when no compiler is found or when the
    compile fails or the cache cannot be written (a warning says so).

    Parameters
    ----------
    name : str
        Stem of the library's file name.
    source : str
        The C source (one file).
    extra_flags : tuple of str
        Compiler flags after :func:`default_flags`.
    include : tuple of str
        Folders of headers (``-I``).
    key : str
        More of the library's key.

    Returns
    -------
    pathlib.Path or None
        The library's path.
    """
    cc = _compiler()
    if cc is None:
        return None
    flags = (*default_flags(), *extra_flags)
    extra = tuple(a for folder in include for a in ("-I", str(folder)))
    digest = hashlib.sha256("|".join((source, *flags, *extra, cc, key, *_target(flags))).encode()).hexdigest()[:16]
    lib = cache_dir() / f"{name}_{digest}.so"
    if lib.exists():
        return lib
    if compile_mode() == "cached":
        return None
    try:
        with _compile_lock(lib.parent / f".{lib.name}.lock"):
            if lib.exists() or _compile_source(cc, flags, name, source, lib, False, extra=extra, fallback="Python"):
                return lib
    except OSError as exc:  # e.g. a read-only cache that holds the other libraries: the caller's Python path
        warnings.warn(f"compiling {name} failed, using Python instead: {exc}", stacklevel=2)
    return None


def _compile_source(
    cc: str,
    flags: tuple[str, ...],
    name: str,
    source: str,
    lib: Path,
    verbose: bool,
    extra: tuple[str, ...] = (),
    fallback: str = "the CasADi VM",
) -> bool:
    """Compile ``source`` into ``lib`` through a temporary folder named after this process
    (see :func:`clean_stale_temporaries`); ``extra``: more compiler arguments (include folders);
    ``fallback``: what the warning of a failed compile says is used instead.
    """
    tmp = Path(tempfile.mkdtemp(dir=lib.parent, prefix=_tmp_prefix()))
    try:
        src_path = tmp / f"{name}.c"
        src_path.write_text(source)
        out_path = tmp / f"{name}.so"
        cmd = [cc, *flags, *extra, "-shared", "-fPIC", str(src_path), "-o", str(out_path), "-lm"]
        if verbose:
            print(" ".join(cmd))
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode < 0:  # the compiler was killed by a signal (a Ctrl-C reaches it too): not a failed compile
            import signal

            if -proc.returncode == signal.SIGINT:
                raise KeyboardInterrupt
            raise RuntimeError(f"compiling {name}: the C compiler was stopped by signal {-proc.returncode}")
        if proc.returncode != 0:
            warnings.warn(f"compiling {name} failed, using {fallback} instead: {proc.stderr[-500:]}", stacklevel=3)
            return False
        os.replace(out_path, lib)  # atomic: a concurrent process sees all or nothing
        return True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def _compile_lock(path: Path):
    """An exclusive ``flock`` on ``path`` (created if needed; removed by the holder when done).

    Without ``fcntl`` (Windows) or on a file system without locks, nothing is
    locked: two processes may then compile the same library, which is only
    wasted time (the library is replaced atomically).
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    try:
        fh = open(path, "a")
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError:
            pass
        yield
    finally:
        with contextlib.suppress(OSError):
            # a process waiting on this inode finds the library when it gets the lock; a later one no longer looks for
            # the lock
            os.unlink(path)
        fh.close()


#: A temporary compile folder older than this (s) is stale whoever owns it.
STALE_AGE = 1800.0


def _tmp_prefix() -> str:
    return f"tmp-{socket.gethostname()}-{os.getpid()}-"


def _unheld(path: str) -> bool:
    """Whether nobody holds the lock file ``path`` (the lock of a killed process is released by the kernel)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return False
    try:
        with open(path, "a") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fh, fcntl.LOCK_UN)
        return True
    except OSError:
        return False


def clean_stale_temporaries(folder: str | os.PathLike | None = None, max_age: float = STALE_AGE) -> list[Path]:
    """Remove the temporary folders of compiles that will never finish.

    :func:`compile_functions` compiles in ``tmp-<host>-<pid>-*`` folders of
    the cache; a compile that is killed (SIGKILL, a lost machine) leaves one
    behind (about 9 MB for a simulator). A folder is stale when its process,
    on this host, no longer runs, or when it is older than ``max_age`` seconds
    (folders of other hosts sharing the cache, and the ``tmp*`` folders of
    older versions, are judged by age only). Lock files that nobody holds (a
    killed process's lock is released by the kernel) or older than
    ``max_age`` go too.

    Parameters
    ----------
    folder : path, optional
        The cache (default :func:`cache_dir`).
    max_age : float
        Age (s) beyond which any temporary folder is stale.

    Returns
    -------
    list of Path
        What was removed.
    """
    folder = Path(folder) if folder is not None else cache_dir()
    mine = f"tmp-{socket.gethostname()}-"
    now = time.time()
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        try:
            if e.name.startswith("tmp") and e.is_dir(follow_symlinks=False):
                stale = now - e.stat(follow_symlinks=False).st_mtime > max_age
                if not stale and e.name.startswith(mine):
                    pid = e.name[len(mine) :].split("-", 1)[0]
                    stale = pid.isdigit() and int(pid) != os.getpid() and not pid_alive(int(pid))
                if stale:
                    shutil.rmtree(e.path, ignore_errors=True)
                    removed.append(Path(e.path))
            elif (
                e.name.startswith(".")
                and e.name.endswith(".lock")
                and (now - e.stat(follow_symlinks=False).st_mtime > max_age or _unheld(e.path))
            ):
                os.unlink(e.path)
                removed.append(Path(e.path))
        except OSError:
            continue
    return removed


def _log_compile(name, digest, c_bytes, t_gen, t_cc, hit, flags, vm: bool = False, alias: bool = False) -> None:
    """Append one JSON line per :func:`compile_functions` call to ``$HINFWALK_COMPILE_LOG`` (if set).

    Fields: ``name``, ``digest``, ``c_bytes`` (size of the generated C; None
    on a cache hit, where no C is generated), ``codegen_s`` (the cache key and,
    on a miss, the C generation), ``compile_s`` (the compiler, or
    waiting for another process's compile; ~0 on a cache hit), ``cached``,
    ``flags``, ``pid``, ``time``, ``context`` (``$HINFWALK_COMPILE_CONTEXT``:
    what the process was doing, e.g. the task of ``hinfwalk reproduce``),
    ``vm`` (not cached and not compiled: ``HINFWALK_COMPILE=cached``), ``alias`` (found by
    :func:`load_compiled`: the functions were not built).
    """
    log = os.environ.get("HINFWALK_COMPILE_LOG")
    if not log:
        return
    rec = {
        "name": name,
        "digest": digest,
        "c_bytes": c_bytes,
        "codegen_s": round(t_gen, 4),
        "compile_s": round(t_cc, 4),
        "cached": hit,
        "flags": list(flags),
        "pid": os.getpid(),
        "time": time.time(),
        "context": os.environ.get("HINFWALK_COMPILE_CONTEXT"),
        "vm": vm,
        "alias": alias,
    }
    with contextlib.suppress(OSError), open(log, "a") as fh:
        fh.write(json.dumps(rec) + "\n")


class FastFunction:
    """Call a ``casadi.Function`` from NumPy through preallocated buffers.

    Every input and output is dense; inputs are copied into the buffers and
    outputs are returned as fresh NumPy arrays (vectors as ``(n,)``, matrices
    as ``(rows, cols)``, scalars as ``float``). Not thread-safe: use one
    instance per thread.

    Parameters
    ----------
    fn : casadi.Function
        The function; its outputs are densified if needed.
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._in_shapes = [(fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
        self._out_shapes = [(fn.size1_out(i), fn.size2_out(i)) for i in range(fn.n_out())]
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"input {i} of {fn.name()} is sparse; FastFunction needs dense inputs")
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise ValueError(f"output {i} of {fn.name()} is sparse; densify it first")
        self._buf, self._eval = fn.buffer()
        self._in = [np.zeros(r * c) for r, c in self._in_shapes]
        self._out = [np.zeros(r * c) for r, c in self._out_shapes]
        # column-major views of the buffers, shaped as the function's matrices
        self._in_views = [b.reshape(c, r).T for b, (r, c) in zip(self._in, self._in_shapes)]
        self._out_views = [
            (float if r * c == 1 else (b if (r == 1 or c == 1) else b.reshape(c, r).T))
            for b, (r, c) in zip(self._out, self._out_shapes)
        ]
        self._vector_in = [r == 1 or c == 1 for r, c in self._in_shapes]
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))

    @property
    def name(self) -> str:
        return self.fn.name()

    def __fingerprint__(self) -> ca.Function:
        """What stands for this object in :func:`hinfwalk._fingerprint.state_digest`: its function (not its buffers)."""
        return self.fn

    def __call__(self, *args):
        if len(args) != len(self._in):
            raise TypeError(f"{self.fn.name()} takes {len(self._in)} arguments, got {len(args)}")
        for buf, view, vec, arg in zip(self._in, self._in_views, self._vector_in, args):
            if vec:
                buf[...] = arg if (type(arg) is np.ndarray and arg.ndim == 1) or type(arg) is float else np.ravel(arg)
            else:
                view[...] = arg
        self._eval()
        outs = [float(buf[0]) if view is float else view.copy() for buf, view in zip(self._out, self._out_views)]
        return outs[0] if len(outs) == 1 else tuple(outs)


def dense_function(name: str, inputs, outputs, input_names=None, output_names=None) -> ca.Function:
    """Build a ``casadi.Function`` whose outputs are dense (for :class:`FastFunction`)."""
    outputs = [ca.densify(o) for o in outputs]
    if input_names is None:
        return ca.Function(name, list(inputs), outputs)
    return ca.Function(name, list(inputs), outputs, list(input_names), list(output_names))


def spd_solve(A, B):
    """Solve A X = B for a symmetric positive definite CasADi matrix A by an explicit LDL^T.

    Symbolically about half the operations of ``casadi.solve`` (QR) for the
    5x5 inertia matrix; B may have several columns.
    """
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    d = [None] * n
    for j in range(n):
        d[j] = A[j, j] - sum(L[j][k] ** 2 * d[k] for k in range(j))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum(L[i][k] * L[j][k] * d[k] for k in range(j))) / d[j]
    cols = []
    for c in range(B.shape[1]):
        b = B[:, c]
        y = [None] * n
        for i in range(n):
            y[i] = b[i] - sum(L[i][k] * y[k] for k in range(i))
        z = [y[i] / d[i] for i in range(n)]
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = z[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)
