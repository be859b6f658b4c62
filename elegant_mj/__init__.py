"""elegant_mj: a physics-based reproduction of Lewis & Simo (1999), Elegant Stepping."""

from __future__ import annotations

import os

# Headless by default: dm_control otherwise probes for a GLFW window system at import time.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
