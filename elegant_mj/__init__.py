"""elegant_mj: a physics-based reproduction of Lewis & Simo (1999), Elegant Stepping."""

from __future__ import annotations

import ctypes.util
import os


def _headless_gl() -> str:
    """EGL where its library exists, else OSMesa, else rendering off. dm_control picks its GL
    backend at import time and otherwise probes for a GLFW window system, which a headless
    machine does not have."""
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return "disable"


if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = _headless_gl()

__version__ = "0.1.0"
