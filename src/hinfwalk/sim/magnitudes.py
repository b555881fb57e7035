"""Run-time magnitudes of disturbances and sensors (shared by :mod:`.disturbances` and :mod:`.sensors`).

A plug-in names the attributes that are magnitudes (``parameter_fields``:
floats or NumPy arrays, e.g. a force in N or a noise level) and those they
are computed from (``derived_fields``). A compiled simulator builds its
code with symbols in their place (:meth:`Magnitudes.symbolic`) and passes
the values at run time (:meth:`Magnitudes.parameter_values`), so plug-ins
that differ only in magnitudes share one compiled function.
"""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np

__all__ = ["Magnitudes"]


class Magnitudes:
    """Mixin: the magnitudes of a plug-in as a flat vector, and a copy with symbols in their place."""

    #: attributes that are magnitudes (the run-time parameters of a compiled simulator)
    parameter_fields: tuple = ()
    #: attributes the magnitudes are computed from (not compiled in either)
    derived_fields: tuple = ()

    def parameter_values(self) -> np.ndarray:
        """The magnitudes, flattened in ``parameter_fields`` order (arrays column-major,
        as ``casadi.reshape`` reads them).
        """
        vals = [
            np.atleast_1d(np.asarray(getattr(self, f), dtype=float)).ravel(order="F") for f in self.parameter_fields
        ]
        return np.concatenate(vals) if vals else np.zeros(0)

    @property
    def n_parameters(self) -> int:
        """Length of :meth:`parameter_values`."""
        return int(self.parameter_values().size)

    def symbolic(self, p):
        """A copy whose magnitudes are the entries of the CasADi vector ``p`` (``n_parameters`` long), shapes kept.

        Parameters
        ----------
        p : CasADi (n_parameters,)
            The symbols, in :meth:`parameter_values` order (matrices column-major).

        Returns
        -------
        A shallow copy of this object.
        """
        out = copy.copy(self)
        off = 0
        for f in self.parameter_fields:
            v = np.asarray(getattr(self, f), dtype=float)
            k = max(1, v.size)
            if v.ndim == 0:
                val = p[off]
            elif v.ndim == 1:
                val = p[off : off + k]
            else:
                val = ca.reshape(p[off : off + k], v.shape[0], v.shape[1])
            setattr(out, f, val)
            off += k
        return out

    def _structure_items(self, skip=()) -> tuple:
        """(name, value) of every attribute that is neither a magnitude, derived from one, private nor in ``skip``."""
        items = []
        for k, v in sorted(vars(self).items()):
            if k in self.parameter_fields or k in self.derived_fields or k.startswith("_") or k in skip:
                continue
            items.append((k, np.asarray(v).tolist() if isinstance(v, np.ndarray) else v))
        return tuple(items)
