"""The one place where per-step kernels are compiled.

Every kernel module does ``from .._numba import njit`` (or the right number of dots) and
decorates plain-loop functions with ``@njit``: compiled once per machine by numba
(``cache=True``: later processes load the machine code from ``__pycache__``), IEEE arithmetic
(no fastmath: the distance certificate's rounding margin assumes it), numpy's error model (a
division by zero gives inf/NaN instead of raising inside a kernel).

``@njit(inline="always")`` also inlines a function into its compiled callers (numba's IR
inlining): for the small helpers of a hot loop, so that the loop makes no calls; it costs
compile time in every caller, so it is kept for the narrow phase's inner functions.

``NUMBA_DISABLE_JIT=1`` in the environment turns numba off: the same source then runs as
plain Python, for teaching and for stepping through a kernel in a debugger.

Kernel modules import numba when they are imported; the public modules import kernel modules
inside their functions, so ``import uaibot_davinci`` does not load numba.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Callable

import numba

__all__ = ["njit", "KERNEL_SOURCES", "kernel_digest"]

#: The kernel modules, relative to the package. numba's cache of a kernel is keyed on its own
#: source file only, so a kernel that inlines one from another module (the row kernel and
#: the narrow phase) would keep running the old code after that module changes: the caches
#: of all of them are dropped together whenever any of their sources changes (below).
KERNEL_SOURCES = ("collision/kernels.py", "robots/kernels.py", "control/kernels.py")


def kernel_digest() -> str:
    """A digest (16 hex digits) of the kernel sources: it changes whenever any of them does."""
    root = Path(__file__).resolve().parent
    return hashlib.sha1(b"".join((root / f).read_bytes() for f in KERNEL_SOURCES)).hexdigest()[:16]


def _drop_stale_caches() -> None:
    """Delete the kernels' numba caches when the kernel sources differ from the ones they
    were compiled from (a stamp named after a digest of the sources, in each cache folder).
    A read-only install has no such folders to manage (numba then caches elsewhere, and the
    sources do not change)."""
    root = Path(__file__).resolve().parent
    try:
        digest = kernel_digest()
    except OSError:
        return
    stamp = f"kernels-{digest}.stamp"
    for f in KERNEL_SOURCES:
        cache = (root / f).parent / "__pycache__"
        if (cache / stamp).exists():
            continue
        try:
            cache.mkdir(exist_ok=True)
            for old in cache.glob("kernels.*.nb[ic]"):
                old.unlink()
            for old in cache.glob("kernels-*.stamp"):
                old.unlink()
            (cache / stamp).touch()
        except OSError:
            pass


_drop_stale_caches()


def njit(fn: Callable[..., Any] | None = None, *, inline: str = "never") -> Any:
    """Compile ``fn`` with the project's settings (cached, nogil, numpy error model);
    ``@njit(inline="always")`` also inlines it into its compiled callers."""
    if fn is None:
        return lambda f: njit(f, inline=inline)
    return numba.njit(cache=True, nogil=True, error_model="numpy", inline=inline)(fn)
