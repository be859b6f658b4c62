"""numba's njit, cached on disk in a directory named after the compiled code's sources.

The controller's equations are written once, in the scalar style numba compiles well, and the
same functions serve the batch runner's compiled loop and the per-step policy.

Why not numba's own cache location: numba invalidates a cached function only when *its own*
file changes, yet a compiled function contains every jitted function it calls and every
module constant it reads, from other files too (the trial loop inlines the controller, the
sensing and the layout constants). So the cache lives in a directory keyed by a hash of all
sources that hold jitted code (`JIT_PACKAGES`): any edit there starts a fresh cache, and a
stale loop can never be loaded. Location, first that is set:
  $NUMBA_CACHE_DIR/elegant_mj-<hash>, $ELEGANT_MJ_CACHE/numba/<hash>,
  $XDG_CACHE_HOME/elegant_mj/numba/<hash>, ~/.cache/elegant_mj/numba/<hash>
— outside the installed package, which may be read-only. Each directory holds a few MB;
deleting it only costs one compile (about 10 s).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from numba import config as _numba_config
from numba import njit as _njit

JIT_PACKAGES = ("sim", "env")
"""Subpackages of elegant_mj that hold jitted code, besides this package (controllers)."""


def jit_source_dirs() -> list[Path]:
    dirs = [Path(__file__).parent]
    root = sys.modules.get(__package__.rpartition(".")[0]) if __package__ else None
    if root is not None and getattr(root, "__file__", None):
        dirs += [Path(root.__file__).parent / p for p in JIT_PACKAGES]
    return dirs


@functools.lru_cache(maxsize=1)
def sources_hash() -> str:
    """The hash of the packages with jitted code, computed once per process."""
    return hash_sources(jit_source_dirs())


def hash_sources(dirs: list[Path]) -> str:
    """sha256 (16 hex digits) over every .py file of `dirs`, names and contents."""
    h = hashlib.sha256()
    for d in dirs:
        for f in sorted(d.glob("*.py")):
            h.update(f"{d.name}/{f.name}\0".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where the compiled functions of these sources are cached (see the module doc)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / f"elegant_mj-{sources_hash()}"
    root = os.environ.get("ELEGANT_MJ_CACHE")
    if root:
        return Path(root) / "numba" / sources_hash()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "elegant_mj" / "numba" / sources_hash()


@contextlib.contextmanager
def _numba_cache_dir(path: Path) -> Iterator[None]:
    # numba's locator reads config.CACHE_DIR when a function is decorated, so setting it
    # around our own decorations leaves other packages' numba caches alone.
    old = _numba_config.CACHE_DIR
    _numba_config.CACHE_DIR = str(path)
    try:
        yield
    finally:
        _numba_config.CACHE_DIR = old


def njit(func: Callable[..., Any] | None = None, *, inline: str = "never") -> Any:
    """numba's njit, cached here and without the GIL; `@njit` or `@njit(inline="always")`.

    `inline="always"` inlines the function into its compiled callers in numba's own IR, before
    LLVM sees them: for the small per-step helpers of a trial loop, which LLVM otherwise leaves
    as calls, each passing its arrays field by field (the kinematic loop ran ~20 % slower per
    step when its bookkeeping moved into such helpers). The arithmetic is the same, operation
    for operation, so the results are bit-identical."""
    if func is None:
        return functools.partial(njit, inline=inline)
    with _numba_cache_dir(cache_dir()):
        dispatcher = _njit(cache=True, nogil=True, inline=inline)(func)
    _recompile_when_unreadable(dispatcher)
    return dispatcher


def _recompile_when_unreadable(dispatcher: Any) -> None:
    """A cache file that numba cannot read (truncated by a full disk or a kill, foreign bytes)
    is compiled again, with one warning line, instead of failing the command: numba itself
    only forgives a missing file. The unreadable index is removed first (it lies in this
    project's own cache directory), or numba's save, which reads it again, would fail too.
    `_cache` is numba's FunctionCache of a `cache=True` dispatcher (numba 0.60-0.68)."""
    cache = getattr(dispatcher, "_cache", None)
    load = getattr(cache, "load_overload", None)
    if load is None:
        return

    def load_or_none(sig: Any, target_context: Any) -> Any:
        try:
            return load(sig, target_context)
        except Exception as exc:
            from elegant_mj.errors import warn_once
            from elegant_mj.files import remove

            index = Path(cache._cache_file._index_path)
            with contextlib.suppress(OSError):
                remove(index)
            warn_once("numba-cache", f"numba's cache of {dispatcher.py_func.__name__} in "
                                     f"{index.parent} was unreadable ({type(exc).__name__}); "
                                     f"compiling it again")
            return None

    save = cache.save_overload

    def save_or_skip(sig: Any, data: Any) -> None:
        # A cache that cannot be written (full disk, file-size limit) only costs a compile
        # next time; numba forgives nothing but EACCES here.
        try:
            save(sig, data)
        except OSError as exc:
            from elegant_mj.errors import warn_once

            warn_once("numba-cache-write", f"numba's cache could not be written "
                                           f"({exc.strerror or exc}); compiled code is kept "
                                           f"in memory only")

    cache.load_overload = load_or_none
    cache.save_overload = save_or_skip
