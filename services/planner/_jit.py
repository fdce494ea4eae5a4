"""The kernels' two forms: plain Python functions, and numba dispatchers built from them on demand.

``@kernel`` / ``@inline`` only record numba's options for a function and return it unchanged, so
``services.planner._kernels`` imports without numba and its functions run as written (the uncompiled path).
:func:`compile_module` imports numba and builds, from one such module, a namespace of ``njit(cache=True)``
dispatchers: every tagged function is re-created over a copy of the module's globals in which each tagged
name is its dispatcher, so a kernel calls (and numba inlines, ``inline="always"``) the compiled helpers.
docs/planner.md, "Cold start and memory".
"""

from __future__ import annotations

import types
import weakref
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

#: numba options of every tagged function (weak: tags die with their functions)
_OPTIONS: weakref.WeakKeyDictionary[Callable[..., Any], dict[str, Any]] = weakref.WeakKeyDictionary()


def kernel(fn: F) -> F:
    """A kernel: compiled on its own (``njit(cache=True)``) when the compiled form is built."""
    _OPTIONS[fn] = {}
    return fn


def inline(fn: F) -> F:
    """A helper that numba inlines into its callers (``njit(cache=True, inline="always")``)."""
    _OPTIONS[fn] = {"inline": "always"}
    return fn


def options(fn: object) -> dict[str, Any] | None:
    """numba's options of a tagged function; None if it is not tagged."""
    try:
        return _OPTIONS.get(fn)  # type: ignore[call-overload]
    except TypeError:  # not weak-referenceable: not a function
        return None


def compile_module(module: types.ModuleType) -> types.SimpleNamespace:
    """The compiled form of ``module``: one numba dispatcher per tagged name (compiled on first call, or
    loaded from numba's on-disk cache), the module's other globals as they are."""
    from numba import njit

    src = vars(module)
    ns: dict[str, Any] = dict(src)
    tagged = [(name, obj, opts) for name, obj in src.items() if (opts := options(obj)) is not None]
    for name, fn, opts in tagged:
        if isinstance(fn, types.FunctionType) and fn.__globals__ is src:
            # the same code over the new globals: its helpers resolve to their dispatchers
            fn = types.FunctionType(fn.__code__, ns, fn.__name__, fn.__defaults__, fn.__closure__)
            fn.__qualname__ = src[name].__qualname__
            fn.__doc__ = src[name].__doc__
        ns[name] = njit(cache=True, **opts)(fn)
    out = types.SimpleNamespace(**{name: ns[name] for name, _, _ in tagged})
    out.__globals__ = ns
    return out
