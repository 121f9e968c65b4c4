"""numba compilation of the few hot loops, cached on disk where it can be.

Why one place: each compiled function needs the same three things, and
getting one wrong costs a process seconds or a crash: numba is imported only
when the function is first needed (about 0.5 s of CPU that a process which
never runs it should not pay); the machine code is cached (``NUMBA_CACHE_DIR``
or the package's ``__pycache__``), so only the first process of an
installation compiles; and where no cache folder is writable the function is
compiled in memory with a warning instead of failing. numba's cache is
invalidated by edits to the compiled function's own file only, not to
functions it calls from other modules: :func:`fdrio.fusion.kalman_step.compile_step`
checks its cached step for that reason. The warm-up call makes
numba compile (or load) for the argument types every later call uses, at a
time the caller chooses rather than inside the first scan's latency.
"""

from __future__ import annotations

import warnings
from typing import Any, Callable


def compile_cached(function: Callable[..., Any], what: str, *warm_args: Any) -> Callable[..., Any]:
    """``function`` compiled by numba (nopython, no GIL), called once with
    ``warm_args``; ``what`` names it in the warning of an uncached compile."""
    import numba

    try:
        kernel = numba.njit(cache=True, nogil=True)(function)
    except RuntimeError as err:  # numba: "cannot cache function ...: no locator available"
        warnings.warn(f"{what} compiled without a cache ({err})", RuntimeWarning, stacklevel=3)
        return compile_uncached(function, *warm_args)
    kernel(*warm_args)
    return kernel


def compile_uncached(function: Callable[..., Any], *warm_args: Any) -> Callable[..., Any]:
    """``function`` compiled by numba in memory only (no cache read or
    written), called once with ``warm_args``."""
    import numba

    kernel = numba.njit(nogil=True)(function)
    kernel(*warm_args)
    return kernel
