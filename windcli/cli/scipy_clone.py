"""scipy's copy of the numpy namespace, made without importing numpy's unused submodules.

Every scipy import (scipy.sparse among them) runs ``scipy._lib.array_api_compat.numpy``, which
copies numpy's namespace (scipy >= 1.15: ``clone_module("numpy", ...)``) with
``from numpy import *`` and ``hasattr(numpy, name)`` for each name of ``dir(numpy)``. numpy 2
lists its lazily loaded submodules in both, so the copy imports numpy.f2py, numpy.testing,
numpy.ma, numpy.polynomial, numpy.ctypeslib, numpy.char, numpy.rec, numpy.strings and numpy.core
(the rest of scipy uses none of them on a windcli command): ~0.14 s of CPU, a quarter of a
``windcli dispatch`` (measured: docs/startup.md, "Round 3").

:func:`install` (called by the CLI's ``main`` before any numpy import) puts a one-shot finder
on ``sys.meta_path``: when that module is imported, numpy's ``__all__`` and ``__dir__`` leave
those submodules out while the module runs and are put back at once; the copy then gets a
module ``__getattr__`` that hands out numpy's own submodule on first use and the names in its
``__all__`` (so ``dir()`` of it is what it was). Nothing else changes: the copy holds the same
objects, numpy is left as it was, and a scipy or numpy without these names skips the step.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

#: the module that copies numpy's namespace (scipy/_lib/array_api_compat/numpy/__init__.py)
CLONE = "scipy._lib.array_api_compat.numpy"

#: numpy submodules left out of the copy while it is made (each then loads on first use)
DEFERRED = frozenset(
    ("f2py", "testing", "ma", "polynomial", "ctypeslib", "char", "rec", "strings", "core", "test")
)


class _CloneFinder:
    """Finds nothing itself: on the import of :data:`CLONE` it takes the path finder's spec and
    wraps its loader's ``exec_module`` once, then leaves ``sys.meta_path``."""

    @classmethod
    def find_spec(cls, fullname: str, path: Sequence[str] | None, target: object = None) -> Any:
        if fullname != CLONE:
            return None
        uninstall()
        from importlib.machinery import PathFinder

        spec = PathFinder.find_spec(fullname, path)
        loader = getattr(spec, "loader", None)
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            del loader.exec_module  # the instance attribute: back to the class's method
            _exec_deferring(run, module)

        loader.exec_module = exec_module
        return spec


def _exec_deferring(run: Callable[[ModuleType], None], module: ModuleType) -> None:
    import numpy as np

    ns: dict[str, Any] = np.__dict__
    saved: dict[str, Any] = {k: ns[k] for k in ("__all__", "__dir__") if k in ns}
    listing = saved.get("__dir__")
    if "__all__" not in saved or not callable(listing):
        run(module)  # not the numpy this was written for: make the copy as scipy does
        return
    listed = set(listing())
    deferred = {n for n in DEFERRED if n in listed}
    ns["__all__"] = [n for n in saved["__all__"] if n not in deferred]
    ns["__dir__"] = lambda: [n for n in listing() if n not in deferred]
    try:
        run(module)
    finally:
        ns.update(saved)
    absent = {n for n in deferred if n not in module.__dict__}
    if not absent:
        return

    def __getattr__(name: str) -> Any:
        if name in absent:
            value = getattr(np, name)  # numpy imports the submodule now
            setattr(module, name, value)
            return value
        raise AttributeError(f"module {module.__name__!r} has no attribute {name!r}")

    space: dict[str, Any] = module.__dict__
    space["__getattr__"] = __getattr__
    names = space.get("__all__")
    if isinstance(names, list):
        space["__all__"] = sorted(set(names) | absent)


def install() -> None:
    """Put the finder first on ``sys.meta_path`` unless the copy is made already."""
    if CLONE not in sys.modules and _CloneFinder not in sys.meta_path:
        sys.meta_path.insert(0, _CloneFinder)


def uninstall() -> None:
    """Take the finder off ``sys.meta_path`` (an in-process ``main`` that imported no scipy)."""
    while _CloneFinder in sys.meta_path:
        sys.meta_path.remove(_CloneFinder)
