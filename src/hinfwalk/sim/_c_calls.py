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

import casadi as ca

from .._casadi import compiled_library

__all__ = ["CasadiCall", "casadi_call", "DOUBLE_P"]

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
