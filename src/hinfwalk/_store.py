"""Results kept on disk between processes, named by a digest of everything they depend on.

The persistent design cache (:mod:`hinfwalk.control.design_store`) and the gait's nominal
orbit (:meth:`hinfwalk.gait.Gait.orbit`) are the same in every process that asks for the same
inputs: ``hinfwalk simulate``, the reproduction's workers, each atlas worker, each test
session. Each is kept as a pickle under ``<cache>/<folder>/`` (the compile cache's folder,
``$HINFWALK_CACHE`` or ``~/.cache/hinfwalk``), named by a sha256 digest of its inputs, of the
package sources it depends on and of the library versions, so that any change of code, data
or library gives a new name (stale pickles are never read nor deleted). Files are written
atomically; two processes that miss at once both compute and the second ``os.replace`` wins
with the same content; an unreadable pickle is computed again; a read-only cache still
returns the result. ``HINFWALK_DESIGN_CACHE=0`` turns the store off.

A pickle is code: do not point ``$HINFWALK_CACHE`` at a folder you did not fill yourself.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import sys
from pathlib import Path
from typing import Callable, TypeVar

from ._casadi import cache_dir
from ._io import atomic_write_bytes, reraise_interrupt

T = TypeVar("T")

_SOURCE_DIGESTS: dict[tuple, str] = {}


def store_enabled() -> bool:
    """Whether the store is used (``$HINFWALK_DESIGN_CACHE`` unset or not one of 0, off, false, no)."""
    return os.environ.get("HINFWALK_DESIGN_CACHE", "1").strip().lower() not in ("0", "off", "false", "no")


def store_dir(folder: str) -> Path:
    """``<cache_dir()>/<folder>``, created if missing."""
    path = cache_dir() / folder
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
    root = Path(__file__).resolve().parent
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


def source_digest(parts) -> str:
    """:func:`package_source_digest` of ``parts`` with the data files (.py, .json, .toml), once per process."""
    key = tuple(parts)
    if key not in _SOURCE_DIGESTS:
        _SOURCE_DIGESTS[key] = package_source_digest(key, suffixes=(".py", ".json", ".toml"))
    return _SOURCE_DIGESTS[key]


def library_versions() -> dict:
    """Versions of the libraries a stored result depends on (NumPy, SciPy, CasADi, Python)."""
    import casadi
    import numpy
    import scipy

    return {
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "casadi": casadi.__version__,
        "python": sys.version.split()[0],
    }


def digest(payload) -> str:
    """32 hex digits of the sha256 of ``payload``'s JSON form (keys sorted; other objects by ``repr``)."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=repr).encode()).hexdigest()[:32]


def load_or_compute(path: Path, compute: Callable[[], T]) -> T:
    """The result pickled at ``path``, or ``compute()`` pickled there (atomically) for the next process.

    Parameters
    ----------
    path : pathlib.Path
        The pickle's path (its name carries the digest of the inputs).
    compute : callable
        Computes the result (called on a miss, on an unreadable file, or with the store off).

    Returns
    -------
    object
        Bit for bit what ``compute()`` returns (pickling keeps every array and CasADi function).
    """
    if not store_enabled():
        return compute()
    try:
        return pickle.loads(path.read_bytes())
    except FileNotFoundError:
        pass
    except Exception as exc:  # noqa: BLE001 - a truncated or unreadable pickle: compute again and replace it
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
    result = compute()
    try:
        atomic_write_bytes(path, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
    except OSError:  # a read-only cache: the result is still returned
        pass
    return result
