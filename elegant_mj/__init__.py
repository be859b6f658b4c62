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

GYM_ENV_ID = "elegant_mj/Stepping-v0"


def _register_gymnasium_env() -> None:
    """Register the Gymnasium id. Only gymnasium is imported here: the environment module (and
    dm_control, MuJoCo) loads when `gymnasium.make` first builds one. No max_episode_steps:
    the task's own timeout (trial.timeout_cycles) truncates, at any control timestep."""
    import gymnasium

    if GYM_ENV_ID not in gymnasium.registry:
        gymnasium.register(GYM_ENV_ID, entry_point="elegant_mj.env.gym_env:SteppingEnv")


_register_gymnasium_env()
