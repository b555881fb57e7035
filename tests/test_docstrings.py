"""Every public function and class has a numpydoc docstring that documents its parameters.

A meta-test in the spirit of python-control's docstring tests. Public means: listed in the ``__all__`` of a
module of ``hinfwalk`` whose dotted path has no component starting with ``_`` (the command-line front-ends
``hinfwalk.cli`` and ``hinfwalk.experiments.atlas.cli`` are documented through their ``--help``), or in the
front door's ``hinfwalk.__all__``; only functions and classes defined in hinfwalk are checked. For each of them:

- it has a docstring (a dataclass's generated ``Name(field, ...)`` does not count);
- a function documents each parameter (but ``self``, ``cls``, ``*args``, ``**kwargs``) as an entry line
  ``name : type`` (or ``name``) of its ``Parameters`` (or ``Other Parameters``) section; a class does the same
  for the parameters of its constructor, when it defines one, in ``Parameters``, ``Other Parameters`` or
  ``Attributes`` (the fields of a dataclass or of a pydantic model);
- each public method and property a class defines has a docstring, and each such method documents its
  parameters as a function does.

An object listed by several modules is checked once, in the test of the module that defines it (or, for an
object of a private module, of the first public module that lists it).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import importlib
import inspect
import re
from pathlib import Path

import pytest

import hinfwalk

SKIP_MODULES = {"hinfwalk.cli", "hinfwalk.experiments.atlas.cli"}
FUNCTION_SECTIONS = ("Parameters", "Other Parameters")
CLASS_SECTIONS = ("Parameters", "Other Parameters", "Attributes")


def _public_modules() -> list[str]:
    """Dotted names of the public modules, from the package's files (nothing imported)."""
    root = Path(hinfwalk.__file__).parent
    names = []
    for path in sorted(root.rglob("*.py")):
        parts = ["hinfwalk", *path.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        name = ".".join(parts)
        if any(p.startswith("_") for p in parts[1:]) or name in SKIP_MODULES:
            continue
        names.append(name)
    return names


MODULES = _public_modules()


def _defined_in_hinfwalk(obj) -> bool:
    return (inspect.isfunction(obj) or inspect.isclass(obj)) and (obj.__module__ or "").split(".")[0] == "hinfwalk"


@functools.cache
def _inventory() -> dict[tuple[str, str], tuple[object, str]]:
    """``(module, qualname) -> (object, home)``: every public function and class, and the test that checks it."""
    listed: dict[tuple[str, str], tuple[object, list[str]]] = {}
    for name in ["hinfwalk", *MODULES]:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr, None)
            if _defined_in_hinfwalk(obj):
                listed.setdefault((obj.__module__, obj.__qualname__), (obj, []))[1].append(name)
    inventory = {}
    for key, (obj, where) in listed.items():
        public = [m for m in where if m != "hinfwalk"]
        home = obj.__module__ if obj.__module__ in public else (public[0] if public else "hinfwalk")
        inventory[key] = (obj, home)
    return inventory


def _docstring(obj) -> str | None:
    """The object's own docstring, cleaned; None if it has none."""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)
    if not isinstance(doc, str) or not doc.strip():
        return None
    if inspect.isclass(obj) and re.fullmatch(rf"{re.escape(obj.__name__)}\(.*\)", doc.strip(), flags=re.S):
        return None  # dataclasses and named tuples make up "Name(field, ...)" for a class without a docstring
    return inspect.cleandoc(doc)


def _section_names(doc: str, sections: tuple[str, ...]) -> set[str]:
    """The names of the entry lines of the numpydoc sections ``sections`` of ``doc``."""
    lines = doc.splitlines()
    names: set[str] = set()
    inside = False
    for i, line in enumerate(lines):
        underlined = i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip()) is not None
        if underlined and line.strip() and not line.startswith(" "):
            inside = line.strip() in sections
            continue
        if not inside or not line.strip() or line.startswith(" ") or re.fullmatch(r"-{3,}", line.strip()):
            continue
        m = re.fullmatch(r"([\w*][\w*, ]*?)\s*(?::.*)?", line.rstrip())
        if m:
            names.update(n.strip().lstrip("*") for n in m.group(1).split(","))
    return names


def _parameters(func) -> list[str]:
    """The parameters to document: all but self, cls, ``*args``, ``**kwargs`` and private (``_name``) ones."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return []
    return [
        p.name
        for p in sig.parameters.values()
        if p.name not in ("self", "cls")
        and not p.name.startswith("_")
        and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]


def _undocumented(func, doc: str, sections: tuple[str, ...]) -> list[str]:
    documented = _section_names(doc, sections)
    return [n for n in _parameters(func) if n not in documented]


def _own_constructor(cls) -> bool:
    if issubclass(cls, (enum.Enum, BaseException)):
        return False
    return dataclasses.is_dataclass(cls) or any(k in cls.__dict__ for k in ("__init__", "__new__", "__signature__"))


def _members(cls):
    """``(name, function or None, docstring)`` of the public methods and properties ``cls`` defines.

    A dataclass field whose default is a function (a callable attribute, not a method) is not a member.
    """
    fields = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()
    for name, value in cls.__dict__.items():
        if name.startswith("_") or name in fields:
            continue
        if isinstance(value, (property, functools.cached_property)):
            fget = value.fget if isinstance(value, property) else value.func
            yield name, None, _docstring(fget) if fget is not None else None
        elif isinstance(value, (staticmethod, classmethod)):
            yield name, value.__func__, _docstring(value.__func__)
        elif inspect.isfunction(value):
            yield name, value, _docstring(value)


def _problems(obj, where: str) -> list[str]:
    label = f"{obj.__module__}.{obj.__qualname__} (listed in {where})"
    doc = _docstring(obj)
    if doc is None:
        out = [f"{label}: no docstring"]
    elif inspect.isclass(obj):
        missing = _undocumented(obj, doc, CLASS_SECTIONS) if _own_constructor(obj) else []
        out = [f"{label}: constructor parameters not documented: {', '.join(missing)}"] if missing else []
    else:
        missing = _undocumented(obj, doc, FUNCTION_SECTIONS)
        out = [f"{label}: parameters not documented: {', '.join(missing)}"] if missing else []
    if inspect.isclass(obj):
        for name, func, mdoc in _members(obj):
            if mdoc is None:
                out.append(f"{label}.{name}: no docstring")
            elif func is not None and (missing := _undocumented(func, mdoc, FUNCTION_SECTIONS)):
                out.append(f"{label}.{name}: parameters not documented: {', '.join(missing)}")
    return out


@pytest.mark.parametrize("module", MODULES)
def test_public_objects_are_documented(module):
    checked = [(obj, home) for obj, home in _inventory().values() if home == module]
    problems = [p for obj, home in checked for p in _problems(obj, home)]
    assert not problems, "\n".join(problems)


def test_the_front_door_is_documented():
    """Every function and class of ``hinfwalk.__all__`` (resolved lazily) is checked, here or with its module."""
    names = [n for n in hinfwalk.__all__ if _defined_in_hinfwalk(getattr(hinfwalk, n))]
    assert names, "the front door names no function or class"
    inventory = _inventory()
    for n in names:
        obj = getattr(hinfwalk, n)
        assert (obj.__module__, obj.__qualname__) in inventory, n
    problems = [p for obj, home in inventory.values() if home == "hinfwalk" for p in _problems(obj, home)]
    assert not problems, "\n".join(problems)


def test_the_meta_test_sees_the_package():
    """The inventory is not empty by mistake: every stage contributes, and nothing it reads is a placeholder."""
    homes = {home.split(".")[1] for _, home in _inventory().values() if home != "hinfwalk"}
    stages = {"model", "gait", "transverse", "riccati", "control", "sim", "report", "experiments", "deploy", "orbital"}
    assert stages <= homes, sorted(stages - homes)
    doc = inspect.cleandoc(
        """Summary.

        Parameters
        ----------
        a, *b : int
            A.
        c
            C : not an entry (indented).

        Returns
        -------
        d : int
        """
    )
    assert _section_names(doc, FUNCTION_SECTIONS) == {"a", "b", "c"}
