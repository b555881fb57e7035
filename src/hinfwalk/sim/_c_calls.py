"""C entry points of compiled CasADi functions, for the engines' C loops (ctypes).

A function compiled by :func:`hinfwalk._casadi.compile_functions` lives in a shared library under its
own name with CasADi's generated C interface, ``int name(const double** arg, double** res,
casadi_int* iw, double* w, int mem)``, and ``name_work`` for the sizes of those arrays.
:func:`casadi_call` finds them and allocates the arrays, so that C code (the MuJoCo engine's quiet
samples, the rigid simulator's quiet chunks) calls the very code the Python side calls, with no
Python in between: the same numbers bit for bit.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import casadi as ca

from .._casadi import compile_c_library, compile_mode, compiled_library

__all__ = ["CasadiCall", "casadi_call", "DOUBLE_P", "load_loop", "has_sizes"]

_HERE = Path(__file__).parent
_LOADED: dict = {}  # name -> the loaded loop or None, once known for this process

DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class CasadiCall(ctypes.Structure):
    """Mirror of the C loops' ``HwCall``: the function and its argument, result and work arrays."""

    _fields_ = [
        ("fn", ctypes.c_void_p),
        ("arg", ctypes.POINTER(DOUBLE_P)),
        ("res", ctypes.POINTER(DOUBLE_P)),
        ("iw", ctypes.POINTER(ctypes.c_longlong)),
        ("w", DOUBLE_P),
        ("mem", ctypes.c_int),
    ]


def casadi_call(fn: ca.Function, keep: list) -> CasadiCall | None:
    """The C entry of a compiled CasADi function, or None (a function of CasADi's VM).

    Parameters
    ----------
    fn : casadi.Function
        A function returned by :func:`hinfwalk._casadi.compile_functions` (or ``load_compiled``).
    keep : list
        Receives the objects (library handle, arrays) that must outlive the entry.

    Returns
    -------
    CasadiCall or None
        Its ``arg`` and ``res`` arrays have room for at least ``fn.n_in()`` and ``fn.n_out()``
        pointers (CasADi may use more as scratch).
    """
    where = compiled_library(fn)
    if where is None:
        return None
    lib, name = ctypes.CDLL(where[0]), where[1]
    sizes = [ctypes.c_longlong() for _ in ("arg", "res", "iw", "w")]
    getattr(lib, f"{name}_work")(*(ctypes.byref(v) for v in sizes))
    n_arg, n_res, n_iw, n_w = (max(int(v.value), 1) for v in sizes)
    checkout = getattr(lib, f"{name}_checkout", None)
    mem = int(checkout()) if checkout is not None else 0
    arg, res = (DOUBLE_P * max(n_arg, fn.n_in()))(), (DOUBLE_P * max(n_res, fn.n_out()))()
    iw, w = (ctypes.c_longlong * n_iw)(), (ctypes.c_double * n_w)()
    keep += [lib, arg, res, iw, w]
    return CasadiCall(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value, arg, res, iw, w, mem)


def _source(name: str) -> str:
    """The C source ``name`` of this folder with ``_hw_call.h`` inlined (the library's key is the whole text)."""
    header = (_HERE / "_hw_call.h").read_text()
    return (_HERE / name).read_text().replace('#include "_hw_call.h"\n', header)


def load_loop(
    name: str, struct: type, run: str, layout: str, fields: tuple[str, ...], **compile_options
) -> ctypes.CDLL | None:
    """A C loop of this folder compiled (:func:`hinfwalk._casadi.compile_c_library`) and loaded, or None.

    Its ``run(struct*, int) -> int`` gets its ctypes signature; its ``layout(long*) -> int`` must give
    ``sizeof`` of the struct and the offsets of ``fields``, as ``struct`` (the Python mirror) has them, or
    the library is not used (None).

    Parameters
    ----------
    name : str
        The source, ``name + ".c"``.
    struct : ctypes.Structure subclass
        The mirror of the loop's C struct.
    run, layout : str
        The names of the loop's entry and of its layout function.
    fields : tuple of str
        Fields whose offsets are checked.
    **compile_options
        For :func:`hinfwalk._casadi.compile_c_library` (``extra_flags``, ``include``, ``key``).

    Returns
    -------
    ctypes.CDLL or None
        Once loaded (or failed for good), the same answer for the rest of the process; a library missing
        only for this process's compile mode (:func:`hinfwalk._casadi.compile_mode` ``"never"``, or
        ``"cached"`` before it was ever compiled) is looked for again at the next call.
    """
    if name in _LOADED:
        return _LOADED[name]
    path = compile_c_library(name, _source(f"{name}.c"), **compile_options)
    if path is None:
        if compile_mode() != "always":
            return None
        _LOADED[name] = None
        return None
    lib = ctypes.CDLL(str(path))
    entry = getattr(lib, run)
    entry.argtypes, entry.restype = [ctypes.POINTER(struct), ctypes.c_int], ctypes.c_int
    out = (ctypes.c_long * max(64, len(fields) + 1))()  # room for what the C side writes
    count = getattr(lib, layout)(out)
    want = [ctypes.sizeof(struct)] + [getattr(struct, f).offset for f in fields]
    _LOADED[name] = lib if count == len(want) and list(out[:count]) == want else None
    return _LOADED[name]


def has_sizes(fn: ca.Function, inputs: tuple[int, ...], outputs: tuple[int, ...]) -> bool:
    """Whether ``fn`` has exactly these dense input sizes and at least these dense output sizes (numbers of
    entries; the outputs past them are not written by the C loops): what a loop's buffers are sized for.

    Parameters
    ----------
    fn : casadi.Function
    inputs, outputs : tuple of int

    Returns
    -------
    bool
    """
    if fn.n_in() != len(inputs) or fn.n_out() < len(outputs):
        return False
    dense_in = all(fn.sparsity_in(i).is_dense() and fn.numel_in(i) == k for i, k in enumerate(inputs))
    return dense_in and all(fn.sparsity_out(i).is_dense() and fn.numel_out(i) == k for i, k in enumerate(outputs))
