"""The MuJoCo engine's quiet samples as one C call (``_mujoco_quiet.c``): no Python between ``mj_step`` calls.

A quiet sample is one that :meth:`MuJoCoSimulator._sample` takes on its fast path (single support, the stance
foot on the ground, the swing foot clear of it, away from the Poincaré section, no force or measurement offset,
no impact flag; sensor noise is drawn ahead as the Python samples would draw it): measure, the compiled
sensor and controller, the motor commands, the swing foot's patch, the sample's MuJoCo steps, the feet's
contact states, the end-of-sample fall tests. :class:`QuietLoop` runs
such samples one after the other in C and hands back to Python the sample that needs it (an event near,
a fall test that fires, an unstable step); the numbers are bitwise those of the Python loop (same
operations in the same order; a test compares whole runs).

The C source is compiled once per machine (the MuJoCo version, the compiler and its flags key it) into the
cache of compiled functions (:func:`hinfwalk._casadi.cache_dir`) and needs MuJoCo's headers (shipped in its
wheel); where any of that is missing the engine runs its Python loop, with the same numbers.
"""

from __future__ import annotations

import ctypes
import functools
import math
from pathlib import Path

import mujoco
import numpy as np

from ._c_calls import DOUBLE_P, CasadiCall, casadi_call, has_sizes, load_loop

_MAXN, _MAXC = 32, 16
HW_DONE, HW_PYTHON, HW_UNSTABLE, HW_CHECK = 0, 1, 2, 3

_dp = DOUBLE_P


def _d(*names):
    return [(n, ctypes.c_double) for n in names]


def _i(*names):
    return [(n, ctypes.c_int) for n in names]


def _p(*names):
    return [(n, _dp) for n in names]


class _Loop(ctypes.Structure):
    """Mirror of ``HwLoop`` (checked against the C side's ``hw_layout`` when the library loads)."""

    _fields_ = [
        ("m", ctypes.c_void_p),
        ("d", ctypes.c_void_p),
        ("mj_step", ctypes.c_void_p),
        ("sensor", CasadiCall),
        ("ctrl", CasadiCall),
        *_i("sensor_n_out", "ctrl_n_out"),
        *_i("n", "n_u", "n_y", "n_z", "n_s", "n_diag", "nsub", "n_link", "link0", "n_noise"),
        *_d("h", "dt", "off_time", "rooty0", "foot_x", "foot_y", "hip_x", "hip_y", "foot_radius", "patch_half_z"),
        *_d("hidden", "buried", "strike_min_x", "max_slip", "hip_min", "t_max", "max_step_time", "section"),
        *_i("section_on", "scuffing_ignored"),
        ("fast_idx", (ctypes.c_int * _MAXN) * 2),
        ("fast_sign", (ctypes.c_double * _MAXN) * 2),
        ("fast_t", (ctypes.c_double * _MAXN) * 2),
        ("chain_len", ctypes.c_int * 2),
        ("chain_idx", (ctypes.c_int * _MAXC) * 2),
        ("chain_ang", (ctypes.c_double * _MAXC) * 2),
        ("chain_ox", (ctypes.c_double * _MAXC) * 2),
        ("chain_oy", (ctypes.c_double * _MAXC) * 2),
        ("phase_row", ctypes.c_double * _MAXN),
        ("ctrl_index", (ctypes.c_int * _MAXN) * 2),
        ("ctrl_sign", (ctypes.c_double * _MAXN) * 2),
        ("patch_mocap", ctypes.c_int * 2),
        *_p("x", "y", "s_next", "tau", "z_next", "diag", "noise", "zero_offset"),
        *_d("t", "t_step_start"),
        ("zero_since", ctypes.c_double * 2),
        *_d("both_zero_since", "airborne", "fn_max", "slip_max"),
        ("slip_ref", ctypes.c_double * 2),
        *_d("pen"),
        ("foothold", ctypes.c_double * 2),
        ("ground", ctypes.c_double * 4),
        *_d("flag"),
        *_i("k", "step", "stance"),
        ("on", ctypes.c_int * 2),
        *_i("airborne_events", "readings", "unloaded", "double_support", "done"),
        *_p("taup", "s", "z"),
        *_i("cap", "rows"),
        *_p("log_t", "log_x", "log_tau", "log_grf", "log_z", "log_y", "log_d"),
    ]


_CHECKED = ("sensor", "ctrl", "n", "h", "section_on", "fast_idx", "chain_len", "phase_row", "ctrl_index")
_CHECKED += ("patch_mocap", "x", "t", "flag", "k", "taup", "cap", "log_t", "log_d")


@functools.lru_cache(maxsize=None)
def _mujoco_library() -> Path | None:
    folder = Path(mujoco.__file__).parent
    found = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    return found[0] if found else None


def _library():
    """The compiled quiet-sample loop and MuJoCo's ``mj_step``, or None (no compiler, headers or library)."""
    include = Path(mujoco.__file__).parent / "include"
    mjlib = _mujoco_library()
    if not (include / "mujoco" / "mujoco.h").is_file() or mjlib is None:
        return None
    c = load_loop(
        "_mujoco_quiet",
        _Loop,
        "hw_run",
        "hw_layout",
        _CHECKED,
        extra_flags=("-fno-builtin-sin", "-fno-builtin-cos"),  # no sincos merging: libm's sin and cos, as Python's
        include=(str(include),),
        key=f"mujoco {mujoco.__version__}",
    )
    if c is None:
        return None
    return c, ctypes.cast(ctypes.CDLL(str(mjlib)).mj_step, ctypes.c_void_p).value


class QuietLoop:
    """The C loop of one :class:`~hinfwalk.sim.mujoco.MuJoCoSimulator` (see the module docstring).

    Built by :meth:`build`; None there when the simulator's samples cannot run in C (no compiled sensor or
    controller, a force or a measurement offset, sizes past the C side's).
    """

    CAPACITY = 128

    def __init__(self, sim, lib, mj_step, sensor: CasadiCall, ctrl: CasadiCall, patch: tuple[float, float, float]):
        self.sim, self.lib = sim, lib
        p, m = sim.layout, sim.model
        n, nu, cap = m.n, m.n_u, self.CAPACITY
        L = _Loop()
        L.m, L.d, L.mj_step = sim.mj._address, sim.data._address, mj_step
        L.sensor, L.ctrl = sensor, ctrl
        L.sensor_n_out, L.ctrl_n_out = sim._sensor.fn.n_out(), sim._ctrl.fn.n_out()
        L.n, L.n_u, L.n_y, L.n_z, L.n_s, L.n_diag = n, nu, sim.sensor.n_y, sim.n_z, sim.n_s, sim.n_diag
        L.nsub, L.n_link, L.link0, L.n_noise = sim.n_sub, len(p.link_geoms), 6, sim.n_noise
        L.h, L.dt, L.off_time, L.rooty0 = sim.h, sim.contact.timestep, sim.options.off_time, p.rooty0
        L.foot_x, L.foot_y, L.hip_x, L.hip_y = p.foot.real, p.foot.imag, p.hip_local.real, p.hip_local.imag
        L.foot_radius, (L.patch_half_z, L.hidden, L.buried) = sim.contact.foot_radius, patch
        L.strike_min_x, L.max_slip, L.hip_min = p.strike_min_x, sim.options.max_slip, sim.hip_min
        L.max_step_time = sim.options.max_step_time
        L.section_on = sim.options.section is not None
        L.section = sim.options.section if sim.options.section is not None else 0.0
        L.scuffing_ignored = p.scuffing == "ignored"
        for s in (0, 1):
            for k, (idx, sign, t) in enumerate(p.fast[s]):
                L.fast_idx[s][k], L.fast_sign[s][k], L.fast_t[s][k] = idx, sign, t
            L.chain_len[s] = len(p.chains[s])
            for k, (idx, ang, ox, oy) in enumerate(p.chains[s]):
                L.chain_idx[s][k], L.chain_ang[s][k], L.chain_ox[s][k], L.chain_oy[s][k] = idx, ang, ox, oy
            for j in range(nu):
                L.ctrl_index[s][j], L.ctrl_sign[s][j] = int(p.ctrl_index[s][j]), float(p.ctrl_sign[s][j])
            L.patch_mocap[s] = sim._mocap[f"patch{s}"]
        for i, v in enumerate(np.asarray(sim._phase_row, dtype=float)):
            L.phase_row[i] = float(v)
        ny, nz, ns, nd = L.n_y, L.n_z, L.n_s, L.n_diag
        # Python-owned buffers (kept alive by self) the C side reads and writes
        self.buf = {
            "x": np.zeros(2 * n), "y": np.zeros(max(ny, 1)), "s_next": np.zeros(max(ns, 1)), "tau": np.zeros(nu),
            "z_next": np.zeros(max(nz, 1)), "diag": np.zeros(max(nd, 1)), "noise": np.zeros(1),
            "zero_offset": sim._zero_offset, "taup": np.zeros(nu), "s": np.zeros(max(ns, 1)), "z": np.zeros(max(nz, 1)),
            "log_t": np.zeros(cap), "log_x": np.zeros((cap, 2 * n)), "log_tau": np.zeros((cap, nu)),
            "log_grf": np.zeros((cap, 2)), "log_z": np.zeros((cap, nz)), "log_y": np.zeros((cap, ny)),
            "log_d": np.zeros((cap, nd)),
        }  # fmt: skip
        for name, a in self.buf.items():
            setattr(L, name, a.ctypes.data_as(_dp))
        L.cap = cap
        self.L = L
        self._sensor, self._ctrl = sensor, ctrl  # keep the call structures' buffers alive

    @classmethod
    def build(cls, sim, patch: tuple[float, float, float]) -> "QuietLoop | None":
        """The loop of ``sim``, or None if its samples must stay in Python.

        ``patch``: the foothold patch's half height, the depth of a hidden patch and of a buried swing
        foot (m; the engine's constants).
        """
        if sim._ctrl is None or sim._has_force or not sim._offset_zero:
            return None
        m = sim.model
        if m.n > _MAXN or len(sim.layout.chains[0]) > _MAXC or len(sim.layout.chains[1]) > _MAXC:
            return None
        found = _library()
        if found is None:
            return None
        lib, mj_step = found
        n, nu, ny, nz, ns, nd = m.n, m.n_u, sim.sensor.n_y, sim.n_z, sim.n_s, sim.n_diag
        # the sizes the loop's buffers are made for (a plug-in sensor or controller of other sizes stays in Python)
        if not has_sizes(sim._sensor.fn, (1, 2 * n, nu, ns, sim.n_noise, 1, 2 * n), (ny, ns)) or not has_sizes(
            sim._ctrl.fn, (1, 1, ny, 1, nz), (nu, nz) + ((nd,) if nd else ())
        ):
            return None
        keep: list = []
        sensor = casadi_call(sim._sensor.fn, keep)
        ctrl = casadi_call(sim._ctrl.fn, keep)
        if sensor is None or ctrl is None:
            return None
        loop = cls(sim, lib, mj_step, sensor, ctrl, patch)
        loop._keep = keep
        return loop

    def ready(self, r) -> bool:
        """Whether run ``r``'s next sample may be quiet (the C side decides the rest)."""
        return not (r.flag or r.double_support or r.done or r.touch_state is not None) and r.on[r.stance]

    def run(self, r, max_samples: int) -> tuple[int, int]:
        """Up to ``max_samples`` quiet samples of run ``r``: (samples done, why it stopped)."""
        sim, L, b = self.sim, self.L, self.buf
        n_s, n_z = sim.n_s, sim.n_z
        # the run's state in
        L.t, L.t_step_start, L.k, L.step, L.stance, L.flag = r.t, r.t_step_start, r.k, r.step, r.stance, r.flag
        L.t_max = r.t_max
        L.on[0], L.on[1] = r.on
        zs = r.zero_since
        L.zero_since[0] = math.nan if zs[0] is None else zs[0]
        L.zero_since[1] = math.nan if zs[1] is None else zs[1]
        L.both_zero_since = math.nan if r.both_zero_since is None else r.both_zero_since
        diag = r.diag
        L.airborne, L.airborne_events, L.fn_max = diag["airborne"], diag["airborne_events"], diag["fn"]
        L.readings, L.unloaded, L.pen = diag["readings"], diag["unloaded"], diag["pen"]
        L.slip_max, (L.slip_ref[0], L.slip_ref[1]) = r.slip_max, r.slip_ref
        L.foothold[0], L.foothold[1] = sim._foothold
        L.ground[0], L.ground[1], L.ground[2], L.ground[3] = sim._ground
        L.double_support, L.done = r.double_support, r.done
        b["taup"][:] = r.taup
        b["s"][:n_s] = r.s
        b["z"][:n_z] = r.z
        max_samples = min(int(max_samples), self.CAPACITY)
        if sim.n_noise:
            # the noise of the samples to come drawn as their Python samples would (one sequential stream),
            # rewound below to the rows the C side used (one per logged sample)
            state = r.rng.bit_generator.state
            noise = np.ascontiguousarray(r.rng.standard_normal((max_samples, sim.n_noise)))
            L.noise = noise.ctypes.data_as(_dp)
        code = self.lib.hw_run(ctypes.byref(L), max_samples)
        m = L.rows
        if sim.n_noise:
            L.noise = b["noise"].ctypes.data_as(_dp)
            r.rng.bit_generator.state = state
            r.rng.standard_normal((m, sim.n_noise))
        # the state out
        r.t, r.k = L.t, L.k
        r.on = [bool(L.on[0]), bool(L.on[1])]
        r.zero_since = [None if math.isnan(v) else v for v in (L.zero_since[0], L.zero_since[1])]
        r.both_zero_since = None if math.isnan(L.both_zero_since) else L.both_zero_since
        diag["airborne"], diag["airborne_events"], diag["fn"] = L.airborne, L.airborne_events, L.fn_max
        diag["readings"], diag["unloaded"], diag["pen"] = L.readings, L.unloaded, L.pen
        r.slip_max = L.slip_max
        if m:
            # the held torque, sensor and controller states after the last sample that ended (an unstable
            # sample ends nowhere: the C side left them as they were)
            r.taup = b["taup"].copy()
            r.s = b["s"][:n_s].copy()
            r.z = b["z"][:n_z].copy()
            log = r.log
            log["t"].extend(b["log_t"][:m].tolist())
            log["x"].extend(b["log_x"][:m].copy())
            log["tau"].extend(b["log_tau"][:m].copy())
            log["grf"].extend(b["log_grf"][:m].copy())
            log["z"].extend(b["log_z"][:m].copy())
            log["y"].extend(b["log_y"][:m].copy())
            log["d"].extend(b["log_d"][:m].copy())
            log["step"].extend([r.step] * m)
            log["foot"].extend([sim._foothold.copy()] * m)
        r.proj = None
        return m, code
