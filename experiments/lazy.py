"""Modules imported on first use: matplotlib's pyplot (Agg) and the claims report.

The experiment modules are imported to plan their runs long before they draw or grade anything;
importing pyplot and scipy.stats (through the report) then would put about a second on the
serial start of `reproduce`, before its workers start. `reproduce` imports them on a thread
while the workers run instead (`analysis_pool.Prefetch`).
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

    def load(self) -> Any:
        """The module, imported now if it was not."""
        if self._setup is not None:
            self._setup()
        return importlib.import_module(self._name)

    def __getattr__(self, attr: str) -> Any:
        return getattr(self.load(), attr)


def _agg() -> None:
    import matplotlib

    matplotlib.use("Agg")


plt: Any = LazyModule("matplotlib.pyplot", _agg)
report: Any = LazyModule("elegant_mj.experiments.report")
"""The claims report; it imports every claims module and, through them, scipy.stats."""
ANALYSIS: tuple[LazyModule, ...] = (plt, report)
"""What the analysis imports and a batch does not (about a second)."""
