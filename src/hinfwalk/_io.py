"""Atomic file writes: a result is either completely written or not at all."""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = [
    "caused_by_interrupt",
    "reraise_interrupt",
    "resolve_beside",
    "read_toml_text",
    "result_stem",
    "atomic_output",
    "atomic_write_bytes",
    "atomic_save_npz_quick",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_save_npz",
    "to_jsonable",
    "pid_alive",
]


#: Suffixes of the files a TOML file may name (robots, gaits, scenarios); a value with one, or with a folder
#: separator, is a path; anything else is a shipped name.
_PATH_SUFFIXES = (".toml", ".urdf", ".json")


def resolve_beside(value, folder: str | os.PathLike):
    """A relative file path named inside a file, resolved against that file's folder (as TOML users expect).

    Shipped names (no folder separator, no ``.toml``/``.urdf``/``.json``
    suffix), absolute paths and non-strings are returned unchanged.

    Parameters
    ----------
    value : str or object
        What the file says (``robot = "my_biped.toml"``).
    folder : path
        The folder of the file that names it.

    Returns
    -------
    str or object
        ``folder/value`` for a relative path, else ``value``.
    """
    if not isinstance(value, str) or not value:
        return value
    looks_like_path = value.lower().endswith(_PATH_SUFFIXES) or "/" in value or os.sep in value
    if not looks_like_path or os.path.isabs(os.path.expanduser(value)):
        return value
    return str(Path(folder) / value)


def read_toml_text(path: str | os.PathLike) -> str:
    """The text of a TOML file: UTF-8, a leading byte-order mark dropped (TOML has none; some editors write one).

    Raises
    ------
    UnicodeDecodeError
        If the file is not UTF-8 text.
    """
    return Path(path).read_text(encoding="utf-8-sig")


def result_stem(path: str | os.PathLike) -> Path:
    """``run`` for ``run``, ``run.npz`` or ``run.json``: results are saved as a stem's .npz + .json pair."""
    p = Path(path)
    return p.with_suffix("") if p.suffix in (".npz", ".json") else p


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, suffix: str = ".tmp"):
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
        check_interrupt()  # a Ctrl-C swallowed by a C extension: commit nothing
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def to_jsonable(obj):
    """Convert NumPy scalars and arrays (recursively) to plain Python for JSON."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else (1e308 if obj > 0 else -1e308)
    return obj


def atomic_write_json(path, obj, *, indent: int = 2) -> Path:
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=indent) + "\n")


def atomic_save_npz(path, **arrays) -> Path:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


#: :func:`atomic_save_npz_quick` deflates an array whose sampled bytes deflate below this fraction of their size.
QUICK_DEFLATE_RATIO = 0.5
_QUICK_SAMPLE = 1 << 12  # bytes of each of three samples (start, middle, end)


def atomic_save_npz_quick(path, arrays: dict) -> Path:
    """Write ``arrays`` as a ``.npz`` (what :func:`numpy.load` reads), deflating only what deflates well.

    ``numpy.savez_compressed`` deflates every array at zlib's level 6: 0.2-0.3 s for the 4.2 MB of an
    18-step run (``hinfwalk simulate undisturbed``), of which the float trajectories (q, dq, torques,
    measurements) shrink by only 4-5 % and the controller's state by 43 %, while step counters and
    stance-foot positions shrink by 99 %. Here each array is one ZIP entry as in ``numpy.savez``,
    deflated at level 1 if three samples of its ``.npy`` bytes deflate below :data:`QUICK_DEFLATE_RATIO`
    of their size (it at least halves), stored otherwise: for that run 4.0 MB instead of 2.9 MB,
    written in 0.03 s instead of 0.2-0.3 s. The arrays read back are identical (bytes, dtype, shape).

    Parameters
    ----------
    path : str or path-like
        The ``.npz`` file (written atomically).
    arrays : dict of str to array_like
        Entry name (without ``.npy``) -> array; no object arrays.

    Returns
    -------
    Path
        ``path``.
    """
    import zipfile
    import zlib

    from numpy.lib import format as npy_format

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", allowZip64=True) as archive:
        for name, value in arrays.items():
            one = io.BytesIO()
            npy_format.write_array(one, np.asanyarray(value), allow_pickle=False)
            data = one.getvalue()
            n, k = len(data), _QUICK_SAMPLE
            sample = data if n <= 3 * k else data[:k] + data[(n - k) // 2 : (n + k) // 2] + data[-k:]
            deflate = len(zlib.compress(sample, 1)) < QUICK_DEFLATE_RATIO * len(sample)
            archive.writestr(
                f"{name}.npy",
                data,
                compress_type=zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED,
                compresslevel=1 if deflate else None,
            )
    return atomic_write_bytes(path, buf.getvalue())


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this machine exists and is not a zombie (a lock's owner that can still release it)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat[stat.rindex(")") + 2] != "Z"
    except (OSError, ValueError, IndexError):
        return True


#: Set by :func:`note_interrupt` (the command line's SIGINT handler): a Ctrl-C has been asked for.
_INTERRUPT_REQUESTED = False


def note_interrupt() -> None:
    """Record that a Ctrl-C was asked for (the command line's SIGINT handler calls this before raising).

    CasADi's SWIG wrappers try a call's overloads one after the other and clear the
    error of each failed attempt: a KeyboardInterrupt raised while one of them
    converts its arguments is then lost (another overload succeeds) or turns into a
    "Wrong number or type of arguments" error. The record outlives that:
    :func:`check_interrupt` (at every simulator chunk and before every atomic write
    is committed) and :func:`caused_by_interrupt` act on it.
    """
    global _INTERRUPT_REQUESTED
    _INTERRUPT_REQUESTED = True


def interrupt_requested() -> bool:
    """Whether :func:`note_interrupt` was called in this process."""
    return _INTERRUPT_REQUESTED


def check_interrupt() -> None:
    """Raise KeyboardInterrupt if a Ctrl-C was recorded (:func:`note_interrupt`) and may have been swallowed.

    Raises
    ------
    KeyboardInterrupt
        If one was recorded.
    """
    if _INTERRUPT_REQUESTED:
        raise KeyboardInterrupt


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in ``exc``'s chain of causes and contexts, or one was recorded.

    A Ctrl-C that lands inside a C extension's call (CasADi's SWIG functions, its
    unpickling of a design) surfaces as a ``SystemError`` caused by the
    KeyboardInterrupt, or as a ``TypeError`` with no trace of it (SWIG's overload
    dispatch, :func:`note_interrupt`): an ``except Exception`` would swallow it.

    Parameters
    ----------
    exc : BaseException

    Returns
    -------
    bool
    """
    if _INTERRUPT_REQUESTED:
        return True
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def reraise_interrupt(exc: BaseException) -> None:
    """Raise KeyboardInterrupt if ``exc`` was caused by one (see :func:`caused_by_interrupt`); else nothing.

    Called first in every ``except Exception`` block that may catch a C extension's error, so that a
    Ctrl-C is never taken for a failure to recover from.

    Parameters
    ----------
    exc : BaseException
        The exception being handled.

    Raises
    ------
    KeyboardInterrupt
        If ``exc`` was caused by one.
    """
    if caused_by_interrupt(exc):
        raise KeyboardInterrupt from exc
