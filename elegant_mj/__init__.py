"""elegant_mj: a physics-based reproduction of Lewis & Simo (1999), Elegant Stepping."""

from __future__ import annotations

import ctypes.util
import importlib.abc
import importlib.util
import os
import sys
from typing import Any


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
GYM_BL_ENV_ID = "elegant_mj/SteppingBL-v0"


def _register(gymnasium: Any) -> None:
    """Register the Gymnasium ids. The environment module (and dm_control, MuJoCo) loads only
    when `gymnasium.make` first builds one. No max_episode_steps: the task's own timeout
    (trial.timeout_cycles) truncates, at any control timestep."""
    if GYM_ENV_ID not in gymnasium.registry:
        gymnasium.register(GYM_ENV_ID, entry_point="elegant_mj.env.gym_env:SteppingEnv")
    if GYM_BL_ENV_ID not in gymnasium.registry:
        gymnasium.register(GYM_BL_ENV_ID, entry_point="elegant_mj.env.bl_env:SteppingBLEnv")


class _RegisterOnGymnasiumImport(importlib.abc.MetaPathFinder):
    """Registers the id right after gymnasium is imported, so that `import elegant_mj` does
    not pay for importing gymnasium (about 0.15 s) in every command-line call."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)  # one shot; the real finders locate the package
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module: Any) -> None:
            run(module)
            _register(module)

        spec.loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


if "gymnasium" in sys.modules:
    _register(sys.modules["gymnasium"])
else:
    sys.meta_path.insert(0, _RegisterOnGymnasiumImport())
