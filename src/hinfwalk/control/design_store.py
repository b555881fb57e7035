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

so that any change of code, data or library gives a new name (stale pickles
are never read; ``hinfwalk`` does not delete them). Files are written
atomically; two processes that miss at once both synthesize and the second
``os.replace`` wins with the same content. An unreadable pickle is
synthesized again. ``HINFWALK_DESIGN_CACHE=0`` turns the store off.

A pickle is code: do not point ``$HINFWALK_CACHE`` at a folder you did not
fill yourself.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import sys
from pathlib import Path
from typing import Callable, TypeVar

from .._casadi import cache_dir
from .._io import atomic_write_bytes, reraise_interrupt

__all__ = ["STORE_FORMAT", "design_store_enabled", "design_store_dir", "design_digest", "load_or_design"]

#: Version of the stored form (part of every digest).
STORE_FORMAT = 1

# the parts of the package a synthesis depends on
_SOURCES = ("model", "gait", "transverse", "riccati", "control", "_casadi.py", "_io.py")
_SOURCE_DIGEST: str | None = None

T = TypeVar("T")


def design_store_enabled() -> bool:
    """Whether the store is used (``$HINFWALK_DESIGN_CACHE`` unset or not one of 0, off, false, no)."""
    return os.environ.get("HINFWALK_DESIGN_CACHE", "1").strip().lower() not in ("0", "off", "false", "no")


def design_store_dir() -> Path:
    """The store's folder, ``<cache_dir()>/designs``."""
    path = cache_dir() / "designs"
    path.mkdir(parents=True, exist_ok=True)
    return path


def package_source_digest(parts, suffixes=(".py",)) -> str:
    """sha256 (hex) of hinfwalk's files under ``parts`` (subpackages or files of the package) with these suffixes.

    Parameters
    ----------
    parts : sequence of str
        Paths relative to the package root (``"control"``, ``"_casadi.py"``).
    suffixes : sequence of str
        File suffixes taken from folders (a named file is always taken).

    Returns
    -------
    str
        64 hex digits.
    """
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for part in parts:
        p = root / part
        files = (
            sorted(f for f in p.rglob("*") if f.is_file() and f.suffix in suffixes and "__pycache__" not in f.parts)
            if p.is_dir()
            else [p]
        )
        for f in files:
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _source_digest() -> str:
    global _SOURCE_DIGEST
    if _SOURCE_DIGEST is None:
        _SOURCE_DIGEST = package_source_digest(_SOURCES, suffixes=(".py", ".json", ".toml"))
    return _SOURCE_DIGEST


def _versions() -> dict:
    import casadi
    import numpy
    import scipy

    return {
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,
        "python": sys.version.split()[0],
    }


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
    payload = [STORE_FORMAT, kind, repr(key), gait.to_dict(), gait.model.digest, _versions(), _source_digest()]
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=repr).encode()).hexdigest()[:32]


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
    path = design_store_dir() / f"{kind}-{design_digest(kind, gait, key)}.pkl"
    try:
        return pickle.loads(path.read_bytes())
    except FileNotFoundError:
        pass
    except Exception as exc:  # noqa: BLE001 - a truncated or unreadable pickle: synthesize again and replace it
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        pass
    result = design()
    try:
        atomic_write_bytes(path, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
    except OSError:  # a read-only cache: the design is still returned
        pass
    return result
