"""Environment variables from outside the project, checked before a command starts."""

from __future__ import annotations

import os

from elegant_mj.errors import ConfigError

GL_BACKENDS = ("", "0", "1", "disable", "disabled", "egl", "enable", "enabled", "false", "glfw",
               "off", "on", "osmesa", "true")
"""The MUJOCO_GL values dm_control 1.0.52 accepts (dm_control/_render/__init__.py); MuJoCo's
own renderer accepts each of them too. Any other value made dm_control or MuJoCo raise a
RuntimeError at import, which ended in "internal error"."""


def check_environment(command: str) -> None:
    gl = os.environ.get("MUJOCO_GL")
    if command != "log" and gl is not None and gl not in GL_BACKENDS:
        raise ConfigError(f"MUJOCO_GL={gl!r} is not a rendering backend dm_control and MuJoCo "
                          f"accept: use egl, osmesa, glfw or disable, or unset it")
