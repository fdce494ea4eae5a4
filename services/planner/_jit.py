"""The kernels' two forms: plain Python functions, and numba dispatchers built from them on demand.

``@kernel`` / ``@inline`` only record numba's options for a function and return it unchanged, so
``services.planner._kernels`` imports without numba and its functions run as written (the uncompiled path).
:func:`compile_module` imports numba (:func:`load_numba`) and builds, from one such module, a namespace of
``njit(cache=True)`` dispatchers: every tagged function is re-created over a copy of the module's globals in
which each tagged name is its dispatcher, so a kernel calls (and numba inlines, ``inline="always"``) the
compiled helpers; a helper tagged :func:`twin` compiles its intrinsic form instead.  A kernel's first call
loads its machine code from numba's cache without numba's registry refresh (:func:`load_cached`); a cache
miss compiles as numba does.  docs/planner.md, "Cold start and memory".
"""

from __future__ import annotations

import contextlib
import os
import sys
import types
import weakref
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

#: numba options of every tagged function (weak: tags die with their functions)
_OPTIONS: weakref.WeakKeyDictionary[Callable[..., Any], dict[str, Any]] = weakref.WeakKeyDictionary()

#: numba's optional bindings that the kernels do not use, kept out while numba imports and compiles (when
#: not imported already): scipy's BLAS (numba's ``np.linalg``; importing ``scipy.linalg`` takes 0.7 s and
#: 14 MiB) and cffi (numba's cffi function types, 0.08 s).  Neither is a dependency of the project.
UNUSED_BINDINGS = ("scipy.linalg", "cffi")


def kernel(fn: F) -> F:
    """A kernel: compiled on its own (``njit(cache=True)``) when the compiled form is built."""
    _OPTIONS[fn] = {}
    return fn


def inline(fn: F) -> F:
    """A helper that numba inlines into its callers (``njit(cache=True, inline="always")``)."""
    _OPTIONS[fn] = {"inline": "always"}
    return fn


def twin(compiled: str) -> Callable[[F], F]:
    """A helper inlined as :func:`inline` does, whose compiled form is ``compiled``, a function of
    ``services.planner._intrinsics`` (numba intrinsics: one instruction where the plain form takes a dozen);
    the plain form runs as written.  Both give the same values
    (tests/unit/services/planner/test_kernel_forms.py)."""

    def tag(fn: F) -> F:
        _OPTIONS[fn] = {"inline": "always", "twin": compiled}
        return fn

    return tag


def options(fn: object) -> dict[str, Any] | None:
    """numba's options of a tagged function; None if it is not tagged."""
    try:
        return _OPTIONS.get(fn)  # type: ignore[call-overload]
    except TypeError:  # not weak-referenceable: not a function
        return None


@contextlib.contextmanager
def without_unused_bindings() -> Iterator[None]:
    """Within: ``import`` of any of :data:`UNUSED_BINDINGS` not imported already raises ImportError (numba
    then leaves that support out, as when the package is not installed)."""
    blocked = [m for m in UNUSED_BINDINGS if m not in sys.modules]
    for m in blocked:
        sys.modules[m] = None  # type: ignore[assignment]
    try:
        yield
    finally:
        for m in blocked:
            if m in sys.modules and sys.modules[m] is None:
                del sys.modules[m]


def load_numba() -> None:
    """Import numba without :data:`UNUSED_BINDINGS` (about 0.7 s in a new process)."""
    with without_unused_bindings():
        import numba  # noqa: F401


def load_cached(dispatcher: Any, args: tuple[object, ...]) -> bool:
    """Load ``dispatcher``'s machine code for the types of ``args`` from numba's on-disk cache, as
    ``Dispatcher.compile`` does on a cache hit but without refreshing numba's typing and lowering registries
    first (about 1 s of a new process's first cache load; machine code needs only numba's runtime).  False
    (nothing changed) on a miss or if this numba's internals differ: the caller then calls the dispatcher,
    which compiles (or loads) as usual."""
    try:
        from numba.core.compiler_lock import global_compiler_lock
        from numba.core.runtime import rtsys

        with global_compiler_lock:  # every compile holds it: none sees the refresh skipped
            sig = tuple(dispatcher.typeof_pyval(a) for a in args)
            if sig in dispatcher.overloads:
                return True
            ctx = dispatcher.targetctx
            rtsys.initialize(ctx)  # numba's runtime (NRT), the one part of the refresh machine code needs
            ctx.refresh = _no_refresh  # an instance attribute: shadows the method for this call only
            try:
                cres = dispatcher._cache.load_overload(sig, ctx)
            finally:
                del ctx.refresh
            if cres is None or cres.objectmode:
                return False
            dispatcher._cache_hits[sig] += 1
            ctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
            dispatcher.add_overload(cres)
            return True
    except Exception:  # another numba's internals: let the dispatcher do it its way
        return False


def _no_refresh() -> None:
    pass


#: called with a kernel's name after its first call returns (the ``compile`` command reports with it)
after_first_call: Callable[[str], None] | None = None

#: [s] longest wait for another process to compile a kernel before compiling it here
ELSEWHERE_WAIT = 900.0


class _FirstCall:
    """A dispatcher until its first call, which waits if another process is compiling it
    (``services.planner.service.compile_elsewhere``), tries :func:`load_cached` (compiles on a miss) and
    puts the dispatcher itself in its place in the namespace (later calls go straight to numba)."""

    __slots__ = ("_dispatcher", "_name", "_space", "elsewhere")

    def __init__(self, dispatcher: Any, name: str, space: types.SimpleNamespace) -> None:
        self._dispatcher, self._name, self._space = dispatcher, name, space
        self.elsewhere: Any = None  # a threading.Event set once another process has compiled it

    def __call__(self, *args: object) -> Any:
        if self.elsewhere is not None:
            self.elsewhere.wait(ELSEWHERE_WAIT)
        setattr(self._space, self._name, self._dispatcher)
        if load_cached(self._dispatcher, args):
            out = self._dispatcher(*args)
        else:
            with without_unused_bindings():  # a compile: numba loads its registries, without these
                out = self._dispatcher(*args)
        if after_first_call is not None:
            after_first_call(self._name)
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._dispatcher, name)


def dispatcher(space: types.SimpleNamespace, name: str) -> Any:
    """The numba dispatcher of ``name`` in a :func:`compile_module` namespace."""
    return space.__globals__[name]


def cached(disp: Any) -> bool:
    """Whether numba's on-disk cache holds machine code of ``disp``'s current source for this CPU (any
    signature; False if this numba's internals differ)."""
    try:
        cache = disp._cache
        key = cache._index_key((), disp.targetctx.codegen())
        return any(k[1:] == key[1:] for k in cache._cache_file._load_index())
    except Exception:
        return False


def kernel_names(module: types.ModuleType) -> tuple[str, ...]:
    """The kernels of ``module`` (tagged, not inlined; :func:`compile_module`'s ``__kernels__``), found
    without numba."""
    return tuple(name for name, obj in vars(module).items()
                 if (opts := options(obj)) is not None and not opts.get("inline"))


def nothing_cached(module: types.ModuleType) -> bool:
    """True when numba's on-disk cache certainly holds no kernel of ``module``, found without importing
    numba (a fresh install): no index file of the module (``<module>.<kernel>-<line>.py<ver>.nbi``) where
    numba keeps them: under ``$NUMBA_CACHE_DIR`` when it is set (numba then looks nowhere else), else in the
    ``__pycache__`` beside the module's source or the user-wide ``numba`` cache folder.  False when one is
    there (whether it is valid for this source and CPU only numba can tell: :func:`cached`), or when the
    module has no source file."""
    source = getattr(module, "__file__", None)
    if not source:
        return False
    src = Path(source).resolve()
    pattern = f"{src.stem}.*.nbi"
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen:
        return not any(Path(chosen).rglob(pattern))
    if any((src.parent / "__pycache__").glob(pattern)):
        return False
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"
    return not any(user.rglob(pattern))


def restrict(space: types.SimpleNamespace, module: types.ModuleType, names: list[str]) -> None:
    """In ``space`` (:func:`compile_module` of ``module``), every kernel but ``names`` runs its plain
    function (on the same arrays): only ``names`` are compiled on their first calls."""
    for n in space.__kernels__:
        if n not in names:
            setattr(space, n, getattr(module, n))


def compile_module(module: types.ModuleType) -> types.SimpleNamespace:
    """The compiled form of ``module``: one numba dispatcher per tagged name (compiled on first call, or
    loaded from numba's on-disk cache), the module's other globals as they are (``__globals__``), the names
    of its kernels in the module's order (``__kernels__``: tagged, not inlined)."""
    load_numba()
    from numba import njit

    src = vars(module)
    ns: dict[str, Any] = dict(src)
    tagged = [(name, obj, opts) for name, obj in src.items() if (opts := options(obj)) is not None]
    for name, fn, opts in tagged:
        opts = dict(opts)
        if "twin" in opts:
            from services.planner import _intrinsics

            ns[name] = njit(cache=True, inline=opts["inline"])(getattr(_intrinsics, opts.pop("twin")))
            continue
        if isinstance(fn, types.FunctionType) and fn.__globals__ is src:
            # the same code over the new globals: its helpers resolve to their dispatchers
            fn = types.FunctionType(fn.__code__, ns, fn.__name__, fn.__defaults__, fn.__closure__)
            fn.__qualname__ = src[name].__qualname__
            fn.__doc__ = src[name].__doc__
        ns[name] = njit(cache=True, **opts)(fn)
    out = types.SimpleNamespace()
    for name, _, _ in tagged:
        setattr(out, name, _FirstCall(ns[name], name, out))
    out.__globals__ = ns
    out.__kernels__ = tuple(name for name, _, opts in tagged if not opts.get("inline"))
    return out
