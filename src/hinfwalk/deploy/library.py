"""Compile an exported controller with the system C compiler and call it from Python (ctypes).

* :func:`compile_library` builds ``lib<name>.so`` from ``<name>.c`` with the
  flags of the exported Makefile (``-std=c99 -Wall -Wextra -pedantic``, ``-O2``
  by default), cached under the compile cache by a hash of the sources, the
  flags and the compiler;
* :class:`ExportedLibrary` loads it, :class:`LibraryInstance` is one
  ``<name>_state`` (init, step, the accessors), with the C status codes in
  :data:`STATUS`;
* :class:`LibraryController` is a :class:`~hinfwalk.control.base.Controller`
  whose every sample is the C library's ``step``: the simulator then drives its
  robot with the exported code (through its per-sample Python path).
"""

from __future__ import annotations

import collections
import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .._casadi import _compile_lock, _tmp_prefix, cache_dir, clean_stale_temporaries
from ..control.base import Controller
from .export import ExportedController, ExportError

__all__ = [
    "STATUS",
    "compile_library",
    "find_compiler",
    "ExportedLibrary",
    "LibraryInstance",
    "LibraryController",
    "DEFAULT_CFLAGS",
    "C_WARNINGS",
]

#: The status codes of the exported C API (``<NAME>_OK`` = 0, ...), by name.
STATUS = {
    "OK": 0,
    "SATURATED": 1,
    "BAD_MEASUREMENT": -1,
    "PHASE_OUT_OF_RANGE": -2,
    "NONFINITE_OUTPUT": -3,
    "BAD_ARGUMENT": -4,
    "NOT_INITIALIZED": -5,
    "SELFTEST_FAILED": -6,
}

#: Optimization flags of :func:`compile_library` (the exported Makefile's default ``CFLAGS``).
DEFAULT_CFLAGS = ("-O2",)
#: The language and warning flags of the exported Makefile.
C_WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-pedantic")


def find_compiler() -> str | None:
    """The system C compiler: ``$CC``, else the first of gcc, cc, clang on the PATH (None if none)."""
    for cc in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


@functools.lru_cache(maxsize=8)
def _compiler_version(cc: str) -> str:
    try:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return proc.stdout.splitlines()[0] if proc.stdout else cc
    except (OSError, subprocess.SubprocessError):
        return cc


def compile_library(
    exported: ExportedController,
    *,
    cflags: tuple[str, ...] | None = None,
    cc: str | None = None,
    werror: bool = False,
    cache: bool = True,
) -> Path:
    """Compile an export into a shared library (``lib<name>.so``) with the system C compiler.

    Parameters
    ----------
    exported : ExportedController
        What :func:`~hinfwalk.deploy.export.export_controller` wrote.
    cflags : tuple of str, optional
        Optimization flags (default :data:`DEFAULT_CFLAGS`); the language and
        warning flags :data:`C_WARNINGS` are always added.
    cc : str, optional
        The compiler (default :func:`find_compiler`).
    werror : bool
        Treat warnings as errors (``-Werror``).
    cache : bool
        Reuse a library compiled from the same sources, flags and compiler
        (under ``<compile cache>/deploy``); False: compile into the export's folder.

    Returns
    -------
    Path
        The shared library.

    Raises
    ------
    ExportError
        Without a C compiler, or if the compile fails (with the compiler's message).
    """
    cc = cc or find_compiler()
    if cc is None:
        raise ExportError(
            "no C compiler found (set CC, or install gcc, cc or clang) to compile the exported controller"
        )
    flags = tuple(cflags) if cflags is not None else DEFAULT_CFLAGS
    cmd_flags = [*flags, *C_WARNINGS, *(["-Werror"] if werror else []), "-fPIC", "-shared"]
    name = exported.name
    source, header = exported.source.read_bytes(), exported.header.read_bytes()
    digest = hashlib.sha256(
        b"\x00".join([source, header, " ".join(cmd_flags).encode(), _compiler_version(cc).encode()])
    ).hexdigest()[:16]
    folder = cache_dir() / "deploy" if cache else exported.folder
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / (f"lib{name}_{digest}.so" if cache else f"lib{name}.so")
    if cache and lib.exists():
        return lib
    with _compile_lock(folder / f".{lib.name}.lock"):
        if cache and lib.exists():
            return lib
        clean_stale_temporaries(folder)
        tmp = Path(tempfile.mkdtemp(dir=folder, prefix=_tmp_prefix()))
        try:
            shutil.copy2(exported.source, tmp / exported.source.name)
            shutil.copy2(exported.header, tmp / exported.header.name)
            out = tmp / lib.name
            cmd = [cc, *cmd_flags, str(tmp / exported.source.name), "-o", str(out), "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise ExportError(
                    f"compiling {exported.source} failed ({' '.join(cmd[:-4])} ...): {proc.stderr.strip()[-2000:]}"
                )
            os.replace(out, lib)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return lib


_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DOUBLE_P)


class ExportedLibrary:
    """An exported controller's compiled library, loaded with ctypes.

    Parameters
    ----------
    path : path
        The shared library (:func:`compile_library`).
    manifest : dict
        The export's manifest (``ExportedController.manifest``).

    Raises
    ------
    ExportError
        If the library's table checksum is not the manifest's (another build).
    """

    def __init__(self, path: str | Path, manifest: dict):
        self.path = Path(path)
        self.manifest = manifest
        self.name = P = manifest["name"]
        self.n_q, self.n_y, self.n_u, self.n_z, self.n_diag = (
            int(manifest[k]) for k in ("n_q", "n_y", "n_u", "n_z", "n_diag")
        )
        lib = ctypes.CDLL(str(self.path))
        self._lib = lib
        n_u, n_y = self.n_u, self.n_y

        class Config(ctypes.Structure):
            _fields_ = [
                ("sample_time", ctypes.c_double),
                ("torque_limit", ctypes.c_double * n_u),
                ("y_min", ctypes.c_double * n_y),
                ("y_max", ctypes.c_double * n_y),
                ("phase_min", ctypes.c_double),
                ("phase_max", ctypes.c_double),
                ("max_hold_samples", ctypes.c_int),
            ]

        self.Config = Config
        vp, dp, cp, i = ctypes.c_void_p, _DOUBLE_P, ctypes.POINTER(Config), ctypes.c_int

        def fn(suffix, restype, *argtypes):
            f = getattr(lib, f"{P}_{suffix}")
            f.restype, f.argtypes = restype, list(argtypes)
            return f

        self._default_config = fn("default_config", None, cp)
        self._init = fn("init", i, vp, cp, ctypes.c_double, dp, dp)
        self._step = fn("step", i, vp, ctypes.c_double, dp, i, dp)
        self._get_state = fn("get_state", i, vp, dp)
        self._set_state = fn("set_state", i, vp, dp)
        self._get_diagnostics = fn("get_diagnostics", i, vp, dp)
        self._get_raw_torque = fn("get_raw_torque", i, vp, dp)
        self._get_plant_estimate = fn("get_plant_estimate", i, vp, dp)
        self._phase = fn("phase", ctypes.c_double, vp)
        self._estimated_phase = fn("estimated_phase", ctypes.c_double, vp)
        self._last_status = fn("last_status", i, vp)
        self._state_size = fn("state_size", ctypes.c_size_t)
        self._status_name = fn("status_name", ctypes.c_char_p, i)
        self._selftest = fn("selftest", i, vp)
        self._checksum = fn("table_checksum", ctypes.c_ulonglong)
        self.state_size = int(self._state_size())
        want = int(manifest["table_checksum"], 16)
        if int(self._checksum()) != want:
            raise ExportError(
                f"{self.path}: table checksum {int(self._checksum()):#018x} is "
                f"not the manifest's {want:#018x} (a library of another export)"
            )

    @classmethod
    def build(cls, exported: ExportedController, **compile_options) -> "ExportedLibrary":
        """Compile ``exported`` (:func:`compile_library` with ``compile_options``) and load it.

        Parameters
        ----------
        exported : ExportedController
            What :func:`~hinfwalk.deploy.export.export_controller` wrote.
        **compile_options
            ``cflags``, ``cc``, ``werror``, ``cache`` of :func:`compile_library`.

        Returns
        -------
        ExportedLibrary

        Raises
        ------
        ExportError
            Without a C compiler, if the compile fails, or if the library is not the manifest's.
        """
        return cls(compile_library(exported, **compile_options), exported.manifest)

    def default_config(self):
        """The library's default configuration (a ctypes structure of ``<name>_config``)."""
        cfg = self.Config()
        self._default_config(ctypes.byref(cfg))
        return cfg

    def config(self, **changes):
        """The default configuration with some fields changed.

        Parameters
        ----------
        **changes
            ``sample_time`` (s), ``torque_limit`` (N m: a number for every
            joint or one per joint; None: no limit), ``y_min``/``y_max`` (one
            per measured entry), ``phase_min``/``phase_max`` (rad),
            ``max_hold_samples``.
        """
        cfg = self.default_config()
        for key, value in changes.items():
            if key == "torque_limit":
                vals = np.broadcast_to(np.inf if value is None else np.asarray(value, dtype=float), (self.n_u,))
                for j, v in enumerate(vals):
                    cfg.torque_limit[j] = float(v)
            elif key in ("y_min", "y_max"):
                vals = np.broadcast_to(np.asarray(value, dtype=float), (self.n_y,))
                arr = getattr(cfg, key)
                for j, v in enumerate(vals):
                    arr[j] = float(v)
            elif key in ("sample_time", "phase_min", "phase_max"):
                setattr(cfg, key, float(value))
            elif key == "max_hold_samples":
                cfg.max_hold_samples = int(value)
            else:
                raise ExportError(
                    f"unknown configuration field {key!r} (sample_time, torque_limit, "
                    "y_min, y_max, phase_min, phase_max, max_hold_samples)"
                )
        return cfg

    def instance(self) -> "LibraryInstance":
        """A new controller instance (its own ``<name>_state``), not yet initialized."""
        return LibraryInstance(self)

    def selftest(self) -> int:
        """``<name>_selftest`` on a scratch state: 0 (OK) or :data:`STATUS` ``["SELFTEST_FAILED"]``."""
        return int(self._selftest(LibraryInstance(self)._handle))

    def table_checksum(self) -> int:
        """The checksum the library computes over its embedded tables."""
        return int(self._checksum())

    def status_name(self, status: int) -> str:
        """The C name of a status code (``"OK"``, ``"BAD_MEASUREMENT"``, ...).

        Parameters
        ----------
        status : int
            A status code (:data:`STATUS`).

        Returns
        -------
        str
        """
        return self._status_name(int(status)).decode()


class LibraryInstance:
    """One ``<name>_state`` of an :class:`ExportedLibrary` (memory owned by this object).

    Parameters
    ----------
    library : ExportedLibrary
        The loaded library.
    """

    def __init__(self, library: ExportedLibrary):
        self.library = library
        words = -(-library.state_size // 8)
        self._buffer = (ctypes.c_double * words)()  # 8-byte aligned storage for the C struct
        self._handle = ctypes.cast(self._buffer, ctypes.c_void_p)
        self._y = np.zeros(max(1, library.n_y))
        self._tau = np.zeros(max(1, library.n_u))
        self._z = np.zeros(max(1, library.n_z))
        self._d = np.zeros(max(1, library.n_diag))
        self._x = np.zeros(2 * library.n_q)
        self._y_ptr, self._tau_ptr, self._z_ptr, self._d_ptr, self._x_ptr = (
            _ptr(a) for a in (self._y, self._tau, self._z, self._d, self._x)
        )

    def init(self, t0: float, y0=None, z0=None, config=None) -> int:
        """``<name>_init``: from the first measurement ``y0`` (n_y), or the internal state ``z0`` (n_z).

        Parameters
        ----------
        t0 : float
            Time of the first sample (s).
        y0 : (n_y,) array_like, optional
            First measurement.
        z0 : (n_z,) array_like, optional
            Internal state to start from.
        config : ctypes structure, optional
            The library's configuration (``<name>_config``); default: the library's defaults.

        Returns
        -------
        int
            A status code (:data:`STATUS`).
        """
        lib = self.library
        y = None if y0 is None else np.ascontiguousarray(np.asarray(y0, dtype=float).reshape(lib.n_y))
        z = None if z0 is None else np.ascontiguousarray(np.asarray(z0, dtype=float).reshape(lib.n_z))
        cfg = ctypes.byref(config) if config is not None else None
        return int(
            lib._init(
                self._handle,
                cfg,
                float(t0),
                None if y is None else _ptr(y),
                None if z is None else _ptr(z if z.size else self._z),
            )
        )

    def step(self, t: float, y, impact: bool | int) -> tuple[int, np.ndarray]:
        """``<name>_step``: (status, torque (n_u,)) of one sample.

        Parameters
        ----------
        t : float
            Sample time (s).
        y : (n_y,) array_like
            Measurement.
        impact : bool or int
            True (or 1) at the first sample after a swing-foot strike.

        Returns
        -------
        status : int
            A status code (:data:`STATUS`).
        torque : (n_u,) array
            (N m).
        """
        self._y[: self.library.n_y] = y
        status = self.library._step(self._handle, float(t), self._y_ptr, 1 if impact else 0, self._tau_ptr)
        return int(status), self._tau[: self.library.n_u].copy()

    def state(self) -> np.ndarray:
        """The internal state z (n_z,)."""
        self._check(self.library._get_state(self._handle, self._z_ptr))
        return self._z[: self.library.n_z].copy()

    def set_state(self, z) -> int:
        """``<name>_set_state``: replace z (a status code).

        Parameters
        ----------
        z : (n_z,) array_like
            The new internal state.

        Returns
        -------
        int
            A status code (:data:`STATUS`).
        """
        self._z[: self.library.n_z] = np.asarray(z, dtype=float).reshape(self.library.n_z)
        return int(self.library._set_state(self._handle, self._z_ptr))

    def diagnostics(self) -> np.ndarray:
        """The diagnostics of the last accepted sample (n_diag,)."""
        self._check(self.library._get_diagnostics(self._handle, self._d_ptr))
        return self._d[: self.library.n_diag].copy()

    def raw_torque(self) -> np.ndarray:
        """The controller's torque of the last accepted sample, before the motor limit."""
        self._check(self.library._get_raw_torque(self._handle, self._tau_ptr))
        return self._tau[: self.library.n_u].copy()

    def plant_estimate(self) -> np.ndarray:
        """(q^, dq^) (2 n_q,) of an observer-based controller."""
        self._check(self.library._get_plant_estimate(self._handle, self._x_ptr))
        return self._x.copy()

    def phase(self) -> float:
        """theta of the last measurement checked (NaN before)."""
        return float(self.library._phase(self._handle))

    def estimated_phase(self) -> float:
        """phase_row . q^ (NaN without a plant estimate)."""
        return float(self.library._estimated_phase(self._handle))

    @property
    def last_status(self) -> int:
        """The status of the last call of step (or init)."""
        return int(self.library._last_status(self._handle))

    def _check(self, status: int) -> None:
        if status != 0:
            raise ExportError(f"{self.library.name}: {self.library.status_name(status)} (status {status})")


class LibraryController(Controller):
    """A controller whose samples are the exported C library's ``step`` (for the simulator).

    Each :meth:`update` sets the library's state to the simulator's z (so the
    simulator keeps the state, as for any controller), calls ``<name>_step``
    and returns its torque and next state. The statuses of the samples are
    counted in :attr:`statuses`.

    Parameters
    ----------
    library : ExportedLibrary
    config : ctypes structure, optional
        The library's configuration (default: its defaults).
    """

    def __init__(self, library: ExportedLibrary, config=None):
        m = library.manifest
        self.library = library
        self.config = config if config is not None else library.default_config()
        self.n_state = int(m["n_z"])
        self.measures_velocities = bool(m["measures_velocities"])
        self.name = f"c:{m['name']}"
        self.diagnostic_names = ()  # the simulator logs diagnostics of CasADi forms only
        self._labels = tuple(m["state_labels"])
        self._instance = library.instance()
        self._initialized = False
        self.statuses: collections.Counter = collections.Counter()

    @property
    def state_labels(self) -> tuple:
        """The exported controller's state labels (its manifest's)."""
        return self._labels

    def bind(self, model) -> "LibraryController":
        """Check that ``model`` is the robot the library was exported for.

        Parameters
        ----------
        model : HybridBipedModel
            The simulator's robot.

        Returns
        -------
        LibraryController
            The controller itself.

        Raises
        ------
        ValueError
            If the sizes or the description's digest differ from the manifest's.
        """
        m = self.library.manifest
        if model.n != m["n_q"] or model.n_u != m["n_u"] or model.description.digest() != m["robot_digest"]:
            raise ValueError(
                f"the library {m['name']!r} was exported for robot {m['robot']!r} (digest "
                f"{m['robot_digest'][:12]}), not for {model.description.name!r}"
            )
        return self

    def initial_state(self, t0, y0, estimate=None) -> np.ndarray:
        """``<name>_init`` from the first measurement; returns the library's initial state (n_state,).

        Parameters
        ----------
        t0 : float
            Time of the first sample (s).
        y0 : array (n_y,)
            The first measurement.
        estimate : None
            Must be None: the library starts from the estimate it was exported with (give the
            run a ``z0`` to start elsewhere).

        Returns
        -------
        array (n_state,)

        Raises
        ------
        ValueError
            If ``estimate`` is given, or the library's init fails.
        """
        if estimate is not None:
            raise ValueError(
                f"{self.library.name}: an exported controller starts from its exported estimate; "
                "give the run a z0 (the library's state) instead of an estimate"
            )
        status = self._instance.init(t0, y0, None, self.config)
        if status != 0:
            raise ValueError(f"{self.library.name}_init from the first measurement: {self.library.status_name(status)}")
        self._initialized = True
        return self._instance.state()

    def update(self, t, h, y, impact, z):
        """One ``<name>_step`` from the state ``z``: ``(torque (n_u,), z_next (n_state,))``.

        The first call without :meth:`initial_state` initializes the library from ``z`` (``<name>_init``).

        Parameters
        ----------
        t : float
            Sample time (s).
        h : float
            Sample period (s); must be the library's configured sample time.
        y : (n_y,) array
            Measurement.
        impact : bool
            True at the first sample after a swing-foot strike.
        z : (n_state,) array
            The simulator's controller state.

        Returns
        -------
        torque : (n_u,) array
            (N m).
        z_next : (n_state,) array

        Raises
        ------
        ValueError
            If ``h`` is not the library's sample time, or ``<name>_init`` rejects ``z``.
        """
        if abs(float(h) - self.config.sample_time) > 1e-12 * self.config.sample_time:
            raise ValueError(
                f"the library runs at h = {self.config.sample_time:g} s (its configuration); the simulator's sample "
                f"time is {h:g} s"
            )
        if not self._initialized:
            status = self._instance.init(t, None, z, self.config)
            if status != 0:
                raise ValueError(f"{self.library.name}_init from the given state: {self.library.status_name(status)}")
            self._initialized = True
        elif self.n_state:
            self._instance.set_state(z)
        status, tau = self._instance.step(t, y, impact)
        self.statuses[self.library.status_name(status)] += 1
        return tau, self._instance.state()
