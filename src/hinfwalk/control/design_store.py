"""Syntheses kept on disk between processes: the persistent design cache.

A design (the periodic Riccati solutions of a state or output feedback, with
its gain tables) takes 2-15 s to synthesize and is the same in every process
that asks for the same gait and configuration: ``hinfwalk simulate``, the
reproduction's workers, each atlas worker, each test session. The store keeps
each one as a pickle under ``<cache>/designs/`` (the compile cache's folder,
``$HINFWALK_CACHE`` or ``~/.cache/hinfwalk``), named by a digest of

* the kind of synthesis and its configuration key (every argument passed to
  :func:`~hinfwalk.control.state_feedback.design_state_feedback` or
  :func:`~hinfwalk.control.output_feedback.design_output_feedback`),
* the gait (its JSON form) and the robot's description digest,
* the sources of the stages a synthesis depends on (model, gait, transverse,
  riccati, control, the CasADi helpers) and the versions of NumPy, SciPy,
  CasADi and Python,

so that any change of code, data or library gives a new name (the rules of
:mod:`hinfwalk._store`: atomic writes, concurrent misses, unreadable files,
``HINFWALK_DESIGN_CACHE=0`` to turn it off).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, TypeVar

from .._store import digest, library_versions, load_or_compute, package_source_digest, source_digest, store_dir
from .._store import store_enabled as design_store_enabled

__all__ = [
    "STORE_FORMAT",
    "design_store_enabled",
    "design_store_dir",
    "design_digest",
    "load_or_design",
    "package_source_digest",
]

#: Version of the stored form (part of every digest).
STORE_FORMAT = 1

# the parts of the package a synthesis depends on
_SOURCES = ("model", "gait", "transverse", "riccati", "control", "_casadi.py", "_io.py", "_hermite.py", "_store.py")

T = TypeVar("T")


def design_store_dir() -> Path:
    """The store's folder, ``<cache_dir()>/designs``."""
    return store_dir("designs")


def design_digest(kind: str, gait, key) -> str:
    """The store's name (32 hex digits) for the synthesis ``kind`` of ``gait`` with configuration ``key``.

    Parameters
    ----------
    kind : str
        ``"state_feedback"`` or ``"output_feedback"``.
    gait : Gait
        The gait (its JSON form and its robot's description digest enter the digest).
    key : tuple
        Every argument of the synthesis; its ``repr`` enters the digest (floats print exactly).

    Returns
    -------
    str
    """
    return digest([STORE_FORMAT, kind, repr(key), gait.to_dict(), gait.model.digest, library_versions(),
                   source_digest(_SOURCES)])  # fmt: skip


def load_or_design(kind: str, gait, key, design: Callable[[], T]) -> T:
    """The stored design of (``kind``, ``gait``, ``key``), or ``design()`` stored for the next process.

    Parameters
    ----------
    kind, gait, key
        As for :func:`design_digest`.
    design : callable
        Synthesizes the design (called only on a miss, or with the store off).

    Returns
    -------
    object
        The design: bit-for-bit the object ``design()`` returns (pickling keeps every array and CasADi function).
    """
    if not design_store_enabled():
        return design()
    return load_or_compute(design_store_dir() / f"{kind}-{design_digest(kind, gait, key)}.pkl", design)
