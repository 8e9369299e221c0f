"""Names of a package imported on first use (PEP 562), for ``plant`` and ``controllers``."""

from __future__ import annotations

import importlib

__all__ = ["lazy_names"]


def lazy_names(package: str, namespace: dict, lazy: dict, submodules) -> tuple:
    """The module-level ``__getattr__`` and ``__dir__`` of a package with deferred names.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    namespace : dict
        Its ``globals()`` (a resolved name is stored there, so it is looked up once).
    lazy : dict
        ``{public name: submodule that defines it}``.
    submodules : collection of str
        Submodules reachable as attributes before they are imported.

    Returns
    -------
    tuple
        ``(__getattr__, __dir__)``.
    """
    def __getattr__(name):
        if name in lazy:
            value = getattr(importlib.import_module(f".{lazy[name]}", package), name)
            namespace[name] = value
            return value
        if name in submodules:
            return importlib.import_module(f".{name}", package)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(lazy))

    return __getattr__, __dir__
