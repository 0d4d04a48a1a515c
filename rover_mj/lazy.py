"""Names of a package that load their module when first used (PEP 562)."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_names(package: str, where: dict[str, str]) -> tuple[Callable, Callable]:
    """Returns the ``__getattr__`` and ``__dir__`` of ``package`` for the names of
    ``where`` (name -> the submodule that defines it): a name's submodule is imported when
    the name is first read, and the name is then kept in the package."""
    module_globals = importlib.import_module(package).__dict__

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{where[name]}"), name)
        module_globals[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(module_globals) | set(where))

    return __getattr__, __dir__
