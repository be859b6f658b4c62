"""The Foxglove layout for the MCAP logs (`layout.json`), shipped as package data."""

from __future__ import annotations

from importlib.resources import files


def layout_json() -> str:
    """The layout's JSON text, as Foxglove's and Lichtblick's "Import from file" read it."""
    return files(__name__).joinpath("layout.json").read_text(encoding="utf-8")
