"""matplotlib's pyplot on the Agg backend (files only, no display), for the figure functions.

Imported when a figure is drawn, not with the experiment modules: `reproduce` imports those to
plan its runs, and pyplot's import would sit on its serial start, before the workers."""

from __future__ import annotations

from types import ModuleType


def pyplot() -> ModuleType:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
