"""Lazy public names of a domain package (PEP 562), as scipy's subpackages do.

A package's ``__init__`` lists which submodule defines each public name; the submodule is
imported on first access, so ``import railvib_ros.<domain>`` stays cheap and the domains'
mutual imports cannot form a cycle at import time.
"""

import importlib

__all__ = ["exports"]


def exports(package, names):
    """Return ``(__all__, __getattr__, __dir__)`` for ``package`` and ``{name: submodule}``.

    Examples
    --------
    >>> from railvib_ros.util.lazy import exports
    >>> all_, getattr_, dir_ = exports("railvib_ros.util", {"check_range": "checks"})
    >>> getattr_("check_range").__name__
    'check_range'
    """
    def __getattr__(name):
        try:
            module = names[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__():
        return sorted(set(names) | set(importlib.import_module(package).__dict__))

    return sorted(names), __getattr__, __dir__
