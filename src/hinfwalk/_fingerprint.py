"""A digest of the complete state of hinfwalk objects: what code generated from them is a function of.

:func:`state_digest` walks an object graph (attributes in ``__dict__`` and ``__slots__``, containers,
NumPy arrays byte for byte, CasADi objects by their serialization, functions by their closure) and
hashes everything it meets, so that two graphs with the same digest hold the same values. It is the
cheap key of the simulator's compiled chunk (:class:`hinfwalk.sim.simulator.Simulator`): about
0.1 s for a robust H-infinity output feedback (20 MB of design tables) against 0.45 s for building the
chunk's CasADi graph, whose serialization keys the compiled library.

The digest is conservative: an object whose class is not defined in hinfwalk (a user's controller or
sensor plugin), a function of another package, or anything else the walk does not know (an open file,
a C handle) makes it ``None``, and the caller builds the graph as without a key. Code is covered
through the package's source digest, which the caller adds. Code replaced at run time is not in the
source files: a function or method of hinfwalk's modules and classes whose code was not loaded from
an installed file (a researcher's monkeypatch from a script or a notebook, :func:`patched_code`) makes
the digest ``None`` as well.

An object may say what stands for it by a method ``__fingerprint__()`` returning another object to
walk (e.g. :class:`hinfwalk._casadi.FastFunction` returns its CasADi function, not its C buffers), and
a class may name, in a class attribute ``__fingerprint_derived__``, attributes that its constructor
computes from its other attributes (caches of CasADi functions and interpolants built from arrays
it keeps: serializing those would cost more than the rest of the walk); they are not walked, nor are the
values of ``functools.cached_property`` attributes (computed from the instance; present or not after its
history, e.g. a stored design has not rebuilt the splines a synthesized one has used). Such an attribute
must stay a function of the others: replacing it from outside defeats the digest.
"""

from __future__ import annotations

import enum
import functools
import hashlib
import pathlib
import types

import casadi as ca
import numpy as np

__all__ = ["state_digest"]


class _Unknown(Exception):
    """Something the walk cannot hash (the digest is then None)."""


_SCALARS = (type(None), bool, int, float, complex, str, bytes)
_CASADI = (ca.Function, ca.SX, ca.MX, ca.DM, ca.Sparsity)


def _ours(module: str | None) -> bool:
    return module is not None and (module == "hinfwalk" or module.startswith("hinfwalk."))


def state_digest(*objects) -> str | None:
    """sha256 (hex) of the complete state of ``objects``, or None if some part cannot be hashed.

    Parameters
    ----------
    *objects
        Values, containers and instances of hinfwalk classes (any nesting, shared references and cycles).

    Returns
    -------
    str or None
        64 hex digits, equal for two calls exactly when the walked states are equal (same classes, same
        attribute values bit for bit, same CasADi serializations); None if the graph holds an instance or a
        function not defined in hinfwalk, or an object of an unknown kind.
    """
    if patched_code():
        return None
    return _walked_digest(objects)


def _walked_digest(objects) -> str | None:
    """:func:`state_digest` of ``objects`` without the check for patched code (done once, by the outermost call:
    the items of a set are walked on their own, and scanning every loaded module per item cost ~10 ms each)."""
    walk = _Walk()
    try:
        for obj in objects:
            walk.feed(obj)
    except (_Unknown, RecursionError):
        return None
    return walk.hash.hexdigest()


@functools.lru_cache(maxsize=1)
def _installed_roots() -> tuple[str, ...]:
    import sys

    here = str(pathlib.Path(__file__).resolve().parent)
    prefixes = {sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix}
    return (here, *sorted(str(pathlib.Path(p).resolve()) for p in prefixes))


@functools.lru_cache(maxsize=None)
def _installed_file(filename: str, roots: tuple[str, ...]) -> bool:
    if filename.startswith("<frozen "):
        return True  # the interpreter's frozen standard library (abc, os, ...)
    if not filename or filename.startswith("<"):
        return False  # exec'd, a notebook cell, the REPL
    try:
        return str(pathlib.Path(filename).resolve()).startswith(roots)
    except OSError:
        return False


def _foreign(fn, roots: tuple[str, ...]) -> bool:
    code = getattr(fn, "__code__", None)
    return code is not None and not _installed_file(code.co_filename, roots)


# methods that dataclasses and namedtuple generate with exec (their code's file is "<string>")
_GENERATED = frozenset(
    ("__init__", "__repr__", "__eq__", "__hash__", "__setattr__", "__delattr__", "__lt__", "__le__", "__gt__",
     "__ge__", "__new__", "__getstate__", "__setstate__", "__replace__", "__match_args__")
)  # fmt: skip


def patched_code() -> str | None:
    """The first function of hinfwalk's loaded modules, or method of their classes, whose code does not come from
    an installed file (hinfwalk's package or the interpreter's prefixes), or None.

    A monkeypatch (``module.function = f`` or ``Class.method = f`` with ``f`` defined in a script or a notebook)
    changes the generated code without changing a source file: a key of compiled code must then not be trusted.

    Returns
    -------
    str or None
        ``"module.name"`` of the first such function.
    """
    import sys

    roots = _installed_roots()
    for name, mod in list(sys.modules.items()):
        if not _ours(name) or mod is None:
            continue
        for attr, value in list(vars(mod).items()):
            if isinstance(value, types.FunctionType) and _foreign(value, roots):
                return f"{name}.{attr}"
            if isinstance(value, type) and getattr(value, "__module__", None) == name:
                generated = _GENERATED if hasattr(value, "__dataclass_fields__") or hasattr(value, "_fields") else ()
                for meth, member in list(vars(value).items()):
                    fn = getattr(member, "__func__", member)  # staticmethod, classmethod
                    fn = getattr(fn, "fget", fn)  # property
                    if meth in generated and getattr(getattr(fn, "__code__", None), "co_filename", "") == "<string>":
                        continue  # written by dataclasses / namedtuple (exec'd, as they all are)
                    if isinstance(fn, types.FunctionType) and _foreign(fn, roots):
                        return f"{name}.{attr}.{meth}"
    return None


class _Walk:
    def __init__(self):
        self.hash = hashlib.sha256()
        self.seen: dict[int, tuple[int, object]] = {}  # id -> (index, the object: kept alive so ids stay unique)

    def put(self, tag: str, payload=b"") -> None:
        # tag, length, payload: no two different sequences of items give the same bytes
        payload = memoryview(payload).cast("B")
        self.hash.update(tag.encode() + b"\0" + payload.nbytes.to_bytes(8, "little"))
        self.hash.update(payload)  # not copied (an array's buffer)

    def feed(self, obj) -> None:
        t = type(obj)
        if t in _SCALARS:
            self.put(t.__name__, obj if t is bytes else repr(obj).encode())
            return
        if isinstance(obj, np.generic):
            self.put("np." + obj.dtype.str, obj.tobytes())
            return
        key = id(obj)
        if key in self.seen:  # a shared reference (or a cycle): its first position
            self.put("ref", str(self.seen[key][0]).encode())
            return
        self.seen[key] = (len(self.seen), obj)
        if isinstance(obj, np.ndarray):
            self._array(obj)
        elif t in (list, tuple):
            self.put(t.__name__, str(len(obj)).encode())
            for item in obj:
                self.feed(item)
        elif t is dict:
            self.put("dict", str(len(obj)).encode())
            for k, v in obj.items():  # insertion order: a different order may build a different graph
                self.feed(k)
                self.feed(v)
        elif t in (set, frozenset):
            items = (bytes.fromhex(_walked_digest((item,)) or _unknown(item)) for item in obj)
            self.put(t.__name__, b"".join(sorted(items)))
        elif isinstance(obj, _CASADI):
            serializer = ca.StringSerializer()
            serializer.pack(obj)
            self.put("casadi." + t.__name__, serializer.encode().encode())
        elif isinstance(obj, type):
            self._class(obj)
        elif isinstance(obj, enum.Enum):
            self._class(t)
            self.put("enum", obj.name.encode())
        elif isinstance(obj, types.FunctionType):
            self._function(obj)
        elif isinstance(obj, types.MethodType):
            self.put("method")
            self.feed(obj.__func__)
            self.feed(obj.__self__)
        elif t is functools.partial:
            self.put("partial")
            self.feed(obj.func)
            self.feed(obj.args)
            self.feed(obj.keywords)
        elif isinstance(obj, (pathlib.PurePath, np.dtype, range, slice)):
            self.put(t.__name__, repr(obj).encode())
        else:
            self._instance(obj)

    def _array(self, a: np.ndarray) -> None:
        self.put("ndarray", f"{a.dtype.str}{a.shape}".encode())
        if a.dtype.hasobject:
            for item in a.ravel(order="C"):
                self.feed(item)
        else:
            self.put("data", np.ascontiguousarray(a).reshape(-1).view(np.uint8))

    def _class(self, cls: type) -> None:
        if not (_ours(cls.__module__) or cls.__module__ in ("builtins", "numpy")):
            raise _Unknown(cls)
        self.put("class", f"{cls.__module__}:{cls.__qualname__}".encode())

    def _function(self, fn: types.FunctionType) -> None:
        # the code itself is in the package's source digest; its place in the source and what it closes over here
        if not _ours(fn.__module__):
            raise _Unknown(fn)
        code = fn.__code__
        self.put("function", f"{fn.__module__}:{fn.__qualname__}:{code.co_firstlineno}".encode() + code.co_code)
        self.feed(fn.__defaults__)
        self.feed(fn.__kwdefaults__)
        self.feed(tuple(cell.cell_contents for cell in fn.__closure__ or ()))

    def _instance(self, obj) -> None:
        cls = type(obj)
        if not _ours(cls.__module__):
            raise _Unknown(obj)
        self._class(cls)
        own = getattr(cls, "__fingerprint__", None)
        if own is not None:
            self.feed(own(obj))
            return
        derived = set()
        for klass in cls.__mro__:
            derived.update(klass.__dict__.get("__fingerprint_derived__", ()))
            # a cached_property's value is computed from the instance: present or not after its history
            derived.update(k for k, v in klass.__dict__.items() if isinstance(v, functools.cached_property))
        state = dict(getattr(obj, "__dict__", {}))
        for klass in cls.__mro__:
            slots = klass.__dict__.get("__slots__", ())
            for name in (slots,) if isinstance(slots, str) else slots:
                if name in ("__dict__", "__weakref__"):
                    continue
                if name.startswith("__") and not name.endswith("__"):  # a private slot's mangled name
                    name = f"_{klass.__name__.lstrip('_')}{name}"
                if name not in state:
                    try:
                        state[name] = getattr(obj, name)
                    except AttributeError:  # an unset slot
                        continue
        for name in sorted(state.keys() - derived):
            self.put("attr", name.encode())
            self.feed(state[name])


def _unknown(obj):
    raise _Unknown(obj)
