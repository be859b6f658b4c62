"""The MJCF files (`scene.xml` includes `leg.xml` and `treadmill.xml`), shipped as package data.

Installed as `elegant_mj.models`; read them through `models_dir()`, never through a path
relative to the source tree.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def models_dir() -> Path:
    """The folder holding the MJCF files. MuJoCo resolves `<include>` against the file system,
    so the package must be installed as files (pip's default), not zipped."""
    return Path(str(files(__name__)))
