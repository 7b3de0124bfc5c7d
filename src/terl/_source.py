"""What identifies the code that produced a result: a hash of the package's source.

Git revisions miss uncommitted edits, and Numba's cache keys each compiled
function on its *own* file only, so a function that inlines another module's
functions (the planar trial loop inlines the agent) would keep running stale
machine code after that module changed.  :func:`source_hash` covers every
Python file of the package; the Numba cache lives in a directory named by it
(:mod:`terl._jit`) and every run records it (``run.json``).
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


@functools.cache
def source_hash() -> str:
    """SHA-256 (first 16 hex digits) over the path and content of every ``*.py`` of terl."""
    digest = hashlib.sha256()
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        digest.update(path.relative_to(PACKAGE_DIR).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:16]


def project_docs_dir() -> Path:
    """The ``docs/`` folder of the source checkout terl runs from (``--write-docs``)."""
    root = PACKAGE_DIR.parents[1]
    if not (root / "pyproject.toml").is_file() or not (root / "docs").is_dir():
        raise FileNotFoundError(
            f"terl runs from {PACKAGE_DIR}, which is not inside a source "
            f"checkout with a docs/ folder: --write-docs needs one (or name "
            f"a file with --results-md)"
        )
    return root / "docs"


def cache_root() -> Path:
    """Where terl caches what it builds (compiled code, iCub models): ``$TERL_CACHE``,
    else ``~/.cache/terl``."""
    return Path(os.environ.get("TERL_CACHE", Path.home() / ".cache" / "terl"))


def numba_cache_dir() -> Path:
    """Numba's cache for this exact source: ``$NUMBA_CACHE_DIR`` (else ``cache_root()/numba``)
    / ``source_hash()``.  An edit anywhere in the package selects a fresh directory."""
    base = os.environ.get("NUMBA_CACHE_DIR") or cache_root() / "numba"
    return Path(base) / source_hash()
