"""The one place where per-step kernels are compiled.

Every kernel module does ``from .._numba import njit`` (or the right number of dots) and
decorates plain-loop functions with ``@njit``: compiled once per machine by numba and cached
(later processes load the machine code), IEEE arithmetic (no fastmath: the distance
certificate's rounding margin assumes it), numpy's error model (a division by zero gives
inf/NaN instead of raising inside a kernel).

``@njit(inline="always")`` also inlines a function into its compiled callers (numba's IR
inlining): for the small helpers of a hot loop that take arrays (a call with arrays costs
reference counting per call), so that the loop makes no calls; it costs compile time in
every caller, so it is kept for those only. A helper that takes numbers and tuples is
called (LLVM still inlines it where that pays, when it links it into its caller).

Compile time (what a first run on a machine pays, seconds of CPU): ``@njit(internal=True)``
marks a helper that only other kernels call, compiled without numba's Python wrapper (most
of a small helper's compile time); a callee is compiled for its arguments' plain types,
never for the literal ones its caller's type inference may pass on first (each would be a
second full compilation); and a kernel should be called with the same argument types
(dtypes, C-contiguous views) from every caller, so that one compilation serves them all.

The cache. numba keys a function's cache on its own source file, so a kernel that calls or
inlines one from another file would keep running old code after that file changed. Here every
kernel's cache is stamped with a digest of *all* kernel sources (:func:`kernel_digest`): when
any of them changes, every kernel's cached entry reads as stale and is recompiled and
overwritten on first use; nothing is deleted. The kernel sources are found, not listed: every
module of the package that imports :func:`njit` from here.

The first compilation of a kernel on a machine takes seconds; each says so with one line on
stderr (``UAIBOT_DAVINCI_COMPILE_NOTICE=0`` silences it), and
:mod:`uaibot_davinci.compile_clock` counts the time spent compiling in this process, so that
a controller can keep it out of the build times it records.

Code a normal run never executes can stay out of a kernel's first compilation:
``with objmode(...)`` (numba's, re-exported here) runs a block in Python, so a kernel it
calls is compiled the first time that block runs, not with the kernel around it (the
narrow phase reaches an overlapping pair's penetration depth this way from the row
kernels: ``collision.kernels.penetration.overlap_later``).

``NUMBA_DISABLE_JIT=1`` in the environment turns numba off: the same source then runs as
plain Python, for teaching and for stepping through a kernel in a debugger.

Kernel modules import numba when they are imported; the public modules reach them through
:class:`uaibot_davinci._lazy.LazyModule`, so ``import uaibot_davinci`` does not load numba.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import numba
from numba import objmode
from numba.core import caching, config, types
from numba.core.registry import CPUDispatcher

from .compile_clock import compile_seconds, compiling_ended, compiling_started

__all__ = ["njit", "objmode", "kernel_sources", "kernel_digest", "cache_folder",
           "compile_seconds"]

_ROOT = Path(__file__).resolve().parent
_MARK = "_numba import njit"


@lru_cache(maxsize=1)
def kernel_sources() -> tuple[str, ...]:
    """The package's kernel modules (paths relative to the package, sorted): every module
    that imports :func:`njit` from this one."""
    found = []
    for path in sorted(_ROOT.rglob("*.py")):
        if path.name != "_numba.py" and _MARK in path.read_text(encoding="utf-8"):
            found.append(path.relative_to(_ROOT).as_posix())
    return tuple(found)


@lru_cache(maxsize=1)
def kernel_digest() -> str:
    """A digest (16 hex digits) of the kernel sources: it changes whenever any of them does."""
    h = hashlib.sha1()
    for rel in kernel_sources():
        h.update(rel.encode())
        h.update((_ROOT / rel).read_bytes())
    return h.hexdigest()[:16]


class _DigestStamp:
    """A numba cache locator whose source stamp is the digest of all kernel sources (instead
    of the one file's modification time and size), for the package's own files only."""

    def get_source_stamp(self) -> str:
        return kernel_digest()

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        try:
            Path(py_file).resolve().relative_to(_ROOT)
        except (ValueError, OSError):
            return None
        return super().from_function(py_func, py_file)  # type: ignore[misc]


_LOCATORS = [type(f"Digest{base.__name__}", (_DigestStamp, base), {})
             for base in caching.CacheImpl._locator_classes]


class _KernelCacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = _LOCATORS


_CACHES: list[Any] = []


class _KernelCache(caching.FunctionCache):
    """numba's per-function cache with the digest stamp, which also reports compilations."""

    _impl_class = _KernelCacheImpl

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        data = super().load_overload(sig, target_context)
        if data is None:           # not cached: numba compiles it now, then saves it
            compiling_started(self._py_func.__name__)
        return data

    def save_overload(self, sig: Any, data: Any) -> None:
        try:
            super().save_overload(sig, data)
        finally:
            compiling_ended()


def cache_folder() -> Path | None:
    """The folder numba caches this package's kernels in (None before any kernel module is
    imported, or with ``NUMBA_DISABLE_JIT=1``)."""
    return Path(_CACHES[0].cache_path) if _CACHES else None


class _Kernel(CPUDispatcher):
    """numba's dispatcher, compiling a kernel called from another kernel for its arguments'
    plain types only.

    numba compiles a callee for the types its caller's type inference has so far, and those
    can be literal: a variable that starts at 0 and grows in a loop is ``Literal[int](0)``
    until the loop's type joins it, a module constant passed on is ``Literal[int](2)``. Each
    literal signature was a full second compilation of the callee (and of its callees'
    linking): engine_sweep, sweep_margin and cart_sweep_margin were each compiled twice in a
    thesis step's first call, 4-5 s of CPU. The plain signature computes the same numbers."""

    def get_call_template(self, args: Any, kws: Any) -> Any:
        return super().get_call_template(tuple(types.unliteral(a) for a in args),
                                         {k: types.unliteral(v) for k, v in kws.items()})


class _Internal(_Kernel):
    """A kernel called from other kernels only (``@njit(internal=True)``): numba builds no
    Python wrapper for it (the code that checks and unboxes each argument of a call from
    Python: two thirds of a small helper's compile time, measured 70 -> 25 ms), and a call
    from Python raises TypeError instead of reaching the missing wrapper."""

    def add_overload(self, cres: Any) -> None:
        # (numba's own also enters the overload in the table Python calls dispatch on)
        self.overloads[tuple(cres.signature.args)] = cres

    def _compile_for_args(self, *args: Any, **kws: Any) -> Any:
        raise TypeError(f"{self.py_func.__name__} is called from compiled kernels only "
                        "(@njit(internal=True))")


def njit(fn: Callable[..., Any] | None = None, *, inline: str = "never",
         internal: bool = False) -> Any:
    """Compile ``fn`` with the project's settings (cached with the digest stamp, nogil, numpy
    error model, plain argument types: :class:`_Kernel`); ``@njit(inline="always")`` also
    inlines it into its compiled callers; ``@njit(internal=True)`` marks a helper that only
    other kernels call (:class:`_Internal`: compiled without a Python wrapper). No kernel
    gets the C-callable wrapper numba builds by default (``no_cfunc_wrapper``: nothing here
    takes a kernel's address)."""
    if fn is None:
        return lambda f: njit(f, inline=inline, internal=internal)
    if config.DISABLE_JIT:
        return fn
    options = {"nopython": True, "nogil": True, "error_model": "numpy", "inline": inline,
               "no_cfunc_wrapper": True}
    if internal:
        # (nogil is the Python wrapper's: an internal kernel has none; with it, a block in
        # objmode would warn that it holds the GIL)
        options["no_cpython_wrapper"] = True
        del options["nogil"]
    disp = (_Internal if internal else _Kernel)(py_func=fn, locals={}, targetoptions=options)
    try:
        cache = _KernelCache(fn)
    except RuntimeError:           # no writable cache folder anywhere: compile every time
        return disp
    disp._cache = cache            # what numba's own enable_caching() sets (cache=True)
    _CACHES.append(cache)
    return disp
