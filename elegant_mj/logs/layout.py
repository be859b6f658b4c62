"""The Foxglove / Lichtblick layout for the logs (`foxglove/layout.json` in the repository).

The folder `foxglove/` has no `__init__.py` on purpose: run from the repository root (where
`python -m` puts the current directory first on `sys.path`) a package of that name would hide
foxglove-sdk's `foxglove`, which writes the logs. The file ships as package data under
`elegant_mj/foxglove/` (see pyproject) and is read from there, or from the source tree in an
editable install.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def layout_path() -> Path:
    installed = files("elegant_mj").joinpath("foxglove", "layout.json")
    if installed.is_file():
        return Path(str(installed))
    return Path(__file__).resolve().parents[2] / "foxglove" / "layout.json"


def layout_json() -> str:
    """The layout's JSON text, as Foxglove's and Lichtblick's "Import from file" read it."""
    return layout_path().read_text(encoding="utf-8")
