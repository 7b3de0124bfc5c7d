"""What identifies the code that produced a result: a hash of the package's source.

Git revisions miss uncommitted edits, and Numba's cache keys each compiled
function on its *own* file only, so a function that inlines or calls another module's
functions (the planar trial loop calls the agent) would keep running stale
machine code after that module changed.  :func:`source_hash` covers every
Python file of the package and every run records it (``run.json``); the Numba
cache lives in a directory named by :func:`compiled_source_hash`, the hash of the
modules compiled code can reach (:mod:`terl._jit`, D84).
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


#: the modules and subpackages compiled code can reach (D84): the layers of
#: docs/architecture.md up to ``terl.engine``, which import nothing above them
#: (tests/test_layering.py checks both, and that no other module compiles anything)
COMPILED_MODULES = (
    "_source",
    "_version",
    "_jit",
    "_exp",
    "config",
    "kinematics",
    "kernel",
    "seeding",
    "adapters",
    "envs",
    "engine",
)


def _hash(paths) -> str:
    """SHA-256 (first 16 hex digits) over the path and content of each file."""
    digest = hashlib.sha256()
    for path in sorted(paths):
        digest.update(path.relative_to(PACKAGE_DIR).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:16]


@functools.cache
def source_hash() -> str:
    """The hash of every ``*.py`` of terl: what ``run.json`` records."""
    return _hash(PACKAGE_DIR.rglob("*.py"))


def is_compiled_module(path: Path) -> bool:
    """Whether ``path`` (a ``*.py`` of terl) is one of :data:`COMPILED_MODULES`."""
    head = path.relative_to(PACKAGE_DIR).parts[0]
    return head.removesuffix(".py") in COMPILED_MODULES


@functools.cache
def compiled_source_hash() -> str:
    """The hash of the :data:`COMPILED_MODULES` only: what names the Numba cache (D84), so
    that an edit of the analysis, the runner or the CLI compiles nothing again."""
    return _hash(p for p in PACKAGE_DIR.rglob("*.py") if is_compiled_module(p))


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
    """Numba's cache for this exact compiled source: ``$NUMBA_CACHE_DIR`` (else
    ``cache_root()/numba``) / ``compiled_source_hash()``.  An edit of any module compiled
    code can reach selects a fresh directory."""
    base = os.environ.get("NUMBA_CACHE_DIR") or cache_root() / "numba"
    return Path(base) / compiled_source_hash()
