"""The `elegant-mj` command line."""

from elegant_mj.cli.main import main

__all__ = ["main"]
