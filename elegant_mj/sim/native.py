"""MuJoCo's C entry points, for the compiled closed loop.

The loop calls `mj_step` of the very library the `mujoco` bindings load (same file, same
process-wide state) on the bindings' own `MjModel`/`MjData`, through their addresses. This
removes the Python interpreter from the per-step path without changing the physics: a test
checks that it reproduces `mujoco.mj_step` bit for bit.
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco


def _load() -> ctypes.CDLL:
    here = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(glob.glob(os.path.join(here, pattern)))
        if found:
            return ctypes.CDLL(found[0])
    raise ImportError(f"cannot find the MuJoCo shared library next to {mujoco.__file__}")


_lib = _load()
mj_step = _lib.mj_step
mj_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
mj_step.restype = None
mj_forward = _lib.mj_forward
mj_forward.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
mj_forward.restype = None
