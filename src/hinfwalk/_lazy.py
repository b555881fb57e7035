"""Names of a subpackage imported on first use (PEP 562), for submodules that most commands never need."""

from __future__ import annotations

import importlib

__all__ = ["lazy_names"]


def lazy_names(package: str, names: dict[str, str]):
    """``(__getattr__, __dir__)`` for a package whose ``names`` (name -> submodule) load on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : dict of str to str
        Attribute -> the submodule (relative, e.g. ``".optimize"``) that defines it.

    Returns
    -------
    tuple of callable
        The module-level ``__getattr__`` and ``__dir__`` of the package.
    """
    module = importlib.import_module(package)

    def __getattr__(name: str):
        where = names.get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(where, package), name)
        setattr(module, name, value)  # found directly from now on
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(module)) | set(names))

    return __getattr__, __dir__
