"""Environment variables from outside the project, checked (and `MUJOCO_GL` chosen) before a
command starts.

dm_control reads `MUJOCO_GL` once, when it is first imported, and without it tries GLFW first,
which needs a window system that a headless machine does not have (rendering then fails much
later, in `rollout --video`). The command line picks a headless backend before any command
imports dm_control; the Python API leaves `MUJOCO_GL` to the caller, as dm_control and
Gymnasium do (docs/ENV.md): importing the package sets no environment variable.
"""

from __future__ import annotations

import ctypes.util
import os

from elegant_mj.errors import ConfigError

GL_BACKENDS = ("", "0", "1", "disable", "disabled", "egl", "enable", "enabled", "false", "glfw",
               "off", "on", "osmesa", "true")
"""The MUJOCO_GL values dm_control 1.0.52 accepts (dm_control/_render/__init__.py); MuJoCo's
own renderer accepts each of them too. Any other value made dm_control or MuJoCo raise a
RuntimeError at import, which ended in "internal error"."""


def headless_gl() -> str:
    """EGL where its library exists, else OSMesa, else rendering off."""
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return "disable"


def check_environment(command: str) -> None:
    """Refuse a `MUJOCO_GL` that dm_control does not know (one line); set `headless_gl()` if
    it is unset."""
    gl = os.environ.get("MUJOCO_GL")
    if command != "log" and gl is not None and gl not in GL_BACKENDS:
        raise ConfigError(f"MUJOCO_GL={gl!r} is not a rendering backend dm_control and MuJoCo "
                          f"accept: use egl, osmesa, glfw or disable, or unset it")
    if gl is None:
        os.environ["MUJOCO_GL"] = headless_gl()
