"""Modules imported on first use: matplotlib's pyplot (Agg) and the claims report.

The experiment modules are imported to plan their runs long before they draw or grade anything;
importing pyplot and scipy.stats (through the report) then would put about a second on the
serial start of `reproduce`, before its workers start. `reproduce` imports them on a thread
while the workers run instead (`reproduce._Prefetch`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


class LazyModule:
    """Forwards attribute access to module `name`, imported (after `setup`) on first use."""

    def __init__(self, name: str, setup: Callable[[], None] | None = None) -> None:
        self._name = name
        self._setup = setup

    def __getattr__(self, attr: str) -> Any:
        if self._setup is not None:
            self._setup()
        return getattr(importlib.import_module(self._name), attr)


def _agg() -> None:
    import matplotlib

    matplotlib.use("Agg")


plt: Any = LazyModule("matplotlib.pyplot", _agg)
report: Any = LazyModule("elegant_mj.experiments.report")
