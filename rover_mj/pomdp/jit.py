"""The POMDP toolkit's numba flags, and its compiled modules imported at their first use.

Importing numba (and its LLVM) takes about half a second and 90 MiB, more than a
two-state model's whole solve: the modules that compile loops (:mod:`.kernels`,
:mod:`.floatkernels`) are reached through :class:`Compiled`, which imports them the
first time one of their functions is asked for. A small model then never loads numba.
"""

from __future__ import annotations

import importlib

__all__ = ["JIT", "Compiled", "floatkernels", "kernels"]

#: The flags of every kernel of the toolkit: cached on disk, numpy's error model (a
#: division by zero gives inf, as in numpy), no GIL held.
JIT = {"cache": True, "error_model": "numpy", "nogil": True}


class Compiled:
    """A module of compiled kernels, imported (numba with it) when an attribute is first
    read; each attribute read is then kept here, as a plain attribute."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr: str):
        if attr.startswith("__"):
            raise AttributeError(attr)
        value = getattr(importlib.import_module(self._name), attr)
        setattr(self, attr, value)
        return value

    def __repr__(self) -> str:
        return f"Compiled({self._name!r})"


#: SARSOP's loops on sparse models (:mod:`rover_mj.pomdp.kernels`).
kernels = Compiled("rover_mj.pomdp.kernels")
#: The float-to-text kernel of large policies (:mod:`rover_mj.pomdp.floatkernels`).
floatkernels = Compiled("rover_mj.pomdp.floatkernels")
