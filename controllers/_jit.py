"""numba's njit when numba is installed; otherwise the functions run as plain Python/numpy.

The controller's equations are written once, in the scalar style numba compiles well, and the
same functions serve the batch runner's compiled loop and the per-step policy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

try:
    from numba import njit as _njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False


def njit(func: Callable[..., Any]) -> Callable[..., Any]:
    if HAVE_NUMBA:
        return _njit(cache=True, nogil=True)(func)
    return func  # pragma: no cover
