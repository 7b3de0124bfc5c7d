"""The one switch between the compiled engine and the plain NumPy reference.

Every numerical function of the package is written once, as plain Python over
NumPy arrays, and decorated with :func:`jit`.  By default the decorator compiles
it with Numba (``cache=True``, so the CLI and the tests pay for compilation
once per machine and source version).  The cache directory is named by a hash
of the source of every module compiled code can reach (:func:`terl._source.numba_cache_dir`,
D84): Numba alone keys a cached function on its own file, and a cached loop holds the
machine code of the agent it calls, so it would otherwise keep the old agent after
``kernel/equations.py`` changed.  With the
environment variable ``TERL_REFERENCE=1`` set before :mod:`terl` is imported,
the decorator returns the function untouched: the very same code then runs as
an (about 1000x slower) NumPy reference, which the tests compare against the
compiled path.
"""

from __future__ import annotations

import os
from pathlib import Path

from ._source import numba_cache_dir

REFERENCE = os.environ.get("TERL_REFERENCE", "0") not in ("", "0", "false", "False")

if not REFERENCE:
    import numba

    #: the Numba cache of this exact source (set again before each decoration: Numba
    #: re-reads its config from the environment when NUMBA_* variables change)
    CACHE_DIR = str(numba_cache_dir())


def cached(*entries: str) -> bool:
    """Whether this checkout's Numba cache indexes every one of ``entries`` (the start of
    Numba's index file names, ``module.function-``); True in reference mode, where nothing
    compiles.  Only the folders Numba's locator reads for this package's files count: the
    cache of the same source is shared by every checkout of it, but Numba files each
    checkout's entries under a hash of its folder's path, so another checkout's entries
    would not be loaded here."""
    if REFERENCE:
        return True
    from numba.core.caching import _CacheLocator

    package = Path(__file__).parent
    folders = {_CacheLocator.get_suitable_cache_subpath(str(p)) for p in package.rglob("*.py")}
    names = [p.name for folder in folders for p in (numba_cache_dir() / folder).glob("*.nbi")]
    return all(any(name.startswith(entry) for name in names) for entry in entries)


def jit(function=None, *, inline=False, nrt=True):
    """Compile ``function`` with Numba, or return it as is in reference mode.

    ``inline=True`` inlines it into every compiled caller at LLVM level (``forceinline``:
    LLVM's ``alwaysinline``, D91): used for the functions that take the agent's tuples of
    arrays, whose by-value passing would otherwise cost more than the arithmetic of a step,
    and for the small leaves of a step (``exp``, eq. 1's exponent, ...).  Each is compiled
    once per signature, as a function of its own without the reference-counting runtime
    (none of them allocates or returns an array), and cached; its callers link its code and
    LLVM inlines it, so a step is the same machine code as when Numba copied the function's
    IR into every call site, nested calls included, which was most of a compilation's time.
    The two per-step functions every loop calls, ``agent_start`` and ``agent_step``, are
    not inlined (D86): each is compiled once, loaded from the cache by every loop, and
    called once per step.

    ``nrt=False`` compiles without Numba's reference-counting runtime (D68): for
    the compiled trial loops, which only read and write arrays their caller owns.  Inlined
    code still binds every array of the agent's tuples to new variables, and each binding
    was an atomic increment and decrement: ~40 % of a planar step.  Without the runtime
    there is none; code that would allocate an array fails to compile ("NRT required but
    not enabled") instead of leaking.  A function that is not inlined sets
    ``forceinline=False`` itself, so that it is not inlined for being called from one that
    is (Numba's callees inherit the flag).
    """
    if function is None:
        return lambda f: jit(f, inline=inline, nrt=nrt)
    if REFERENCE:
        return function
    numba.config.CACHE_DIR = CACHE_DIR  # read when the dispatcher picks its cache locator
    # fastmath stays off: IEEE semantics keep compiled and reference within 1e-10.
    return numba.njit(
        cache=True, fastmath=False, nogil=True, _nrt=nrt and not inline, forceinline=inline
    )(function)
