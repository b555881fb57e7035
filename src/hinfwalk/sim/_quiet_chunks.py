"""The rigid simulator's quiet chunks as one C call (``_quiet_chunks.c``): no Python between chunk calls.

:meth:`Simulator._advance <hinfwalk.sim.simulator.Simulator._advance>` of a single run calls the compiled
chunk (``options.chunk`` samples) and accepts all of its samples when none needs attention. :class:`QuietChunks`
makes those calls one after the other in C, each chunk from the last state of the one before, until a
chunk needs attention (an event, a fault, a time limit near: Python's :meth:`Simulator._accept` takes that
one) or a given number of chunks are done. The same compiled function is called with the same inputs:
the runs are bitwise those of the Python loop (a test compares whole runs).

Compiled once per machine into the cache of compiled functions; without a compiler, or for a chunk in
CasADi's VM, the simulator keeps its Python loop.
"""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np

from ._c_calls import DOUBLE_P, CasadiCall, casadi_call, has_sizes, load_loop

__all__ = ["QuietChunks", "HW_QUIET", "HW_ATTENTION"]

HW_QUIET, HW_ATTENTION = 0, 1


class _Chunks(ctypes.Structure):
    """Mirror of ``HwChunks`` (checked against ``hw_chunks_layout`` when the library loads)."""

    _fields_ = [
        ("chunk", CasadiCall),
        *[(n, ctypes.c_int) for n in ("n_acc", "n_out", "N", "attention", "n_noise")],
        *[(n, ctypes.c_double) for n in ("h", "t_max", "t_step_start", "max_step_time", "flag")],
        *[(n, DOUBLE_P) for n in ("acc0", "alpha", "p", "noise", "acc", "out")],
        ("chunks", ctypes.c_int),
    ]


_CHECKED = ("n_acc", "h", "acc0", "acc", "chunks")


def _library():
    """The compiled loop (ctypes.CDLL) or None."""
    return load_loop("_quiet_chunks", _Chunks, "hw_chunks", "hw_chunks_layout", _CHECKED)


class QuietChunks:
    """The C loop of one simulator's compiled chunk (see the module docstring); :meth:`build` makes it.

    Parameters
    ----------
    lib : ctypes.CDLL
        The compiled loop.
    call : CasadiCall
        The chunk's C entry.
    n_acc, n_out, chunk, attention, n_noise, n_p : int
        The chunk's layout: packed-state and output rows, samples per chunk, the attention row, noise
        channels, disturbance parameters.
    max_step_time : float
        The simulator's longest step (s).
    keep : list
        Objects the entry needs alive.
    """

    #: chunks per call at most (a Ctrl-C or a progress report waits for one call)
    MAX_CHUNKS = 16

    def __init__(self, lib, call, n_acc, n_out, chunk, attention, n_noise, n_p, max_step_time, keep):
        self.lib, self._keep = lib, keep
        self.n_acc, self.n_out, self.N, self.n_noise = n_acc, n_out, chunk, n_noise
        M = self.MAX_CHUNKS
        self._acc = np.zeros(M * chunk * n_acc)
        self._out = np.zeros(M * chunk * n_out)
        self._acc0, self._alpha, self._p = np.zeros(n_acc), np.zeros(2), np.zeros(max(n_p, 1))
        self._no_noise = np.zeros(1)
        C = _Chunks()
        C.chunk = call
        C.n_acc, C.n_out, C.N, C.attention, C.n_noise = n_acc, n_out, chunk, attention, n_noise
        C.max_step_time = max_step_time
        C.acc0, C.alpha, C.p = (a.ctypes.data_as(DOUBLE_P) for a in (self._acc0, self._alpha, self._p))
        C.acc, C.out = self._acc.ctypes.data_as(DOUBLE_P), self._out.ctypes.data_as(DOUBLE_P)
        C.noise = self._no_noise.ctypes.data_as(DOUBLE_P)
        self.C = C

    @classmethod
    def build(cls, sim) -> "QuietChunks | None":
        """The loop of simulator ``sim``'s compiled chunk, or None (no compiled chunk or no compiler)."""
        fn = getattr(sim._chunk, "fn", None)  # a FastFunction's function (not a stand-in's)
        lay, N = sim.layout, int(sim.options.chunk)
        sizes_in = (lay.n_acc, sim.n_noise * N, 1, 2, 1, sim.n_p)
        if not isinstance(fn, ca.Function) or not has_sizes(fn, sizes_in, (lay.n_acc * N, lay.n_out * N)):
            return None
        lib = _library()
        if lib is None:
            return None
        keep: list = []
        call = casadi_call(fn, keep)
        if call is None:
            return None
        return cls(
            lib, call, lay.n_acc, lay.n_out, int(sim.options.chunk), lay.out_attention, sim.n_noise, sim.n_p,
            float(sim.options.max_step_time), keep,
        )  # fmt: skip

    def run(self, acc0, flag, alpha, h, p, t_max, t_step_start, noise, max_chunks):
        """Chunks from packed state ``acc0`` until one needs attention or ``max_chunks`` are done.

        Parameters
        ----------
        acc0 : (n_acc,) array
            The packed state at the first chunk's start.
        flag : float
            The impact flag of the first chunk's first sample.
        alpha : (2,) array
            Virtual slopes (rad).
        h : float
            Sample time (s).
        p : (n_p,) array
            Disturbance parameters.
        t_max, t_step_start : float
            The run's time limit and the start of its step (s).
        noise : (max_chunks, N, n_noise) array or None
            Each chunk's noise, sample-major (C-contiguous).
        max_chunks : int
            At most :attr:`MAX_CHUNKS`.

        Returns
        -------
        chunks : int
            Chunks computed.
        attention : bool
            Whether the last of them needs attention.
        acc, out : (n_acc, chunks N), (n_out, chunks N) arrays
            Views of the loop's buffers (the next call overwrites them): packed states at the samples' ends
            and the samples' outputs.
        """
        C = self.C
        self._acc0[:] = acc0
        self._alpha[:] = alpha
        if len(p):
            self._p[: len(p)] = p
        C.flag, C.h, C.t_max, C.t_step_start = flag, h, t_max, t_step_start
        if noise is not None:
            C.noise = noise.ctypes.data_as(DOUBLE_P)
        code = self.lib.hw_chunks(ctypes.byref(C), int(min(max_chunks, self.MAX_CHUNKS)))
        if noise is not None:
            C.noise = self._no_noise.ctypes.data_as(DOUBLE_P)
        k, N = C.chunks, self.N
        acc = self._acc[: k * N * self.n_acc].reshape(k * N, self.n_acc).T
        out = self._out[: k * N * self.n_out].reshape(k * N, self.n_out).T
        return k, code == HW_ATTENTION, acc, out
