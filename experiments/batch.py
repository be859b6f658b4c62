"""Run a batch of units on a backend: the process pool or Dask.

`units` defines what a unit is; `pool` and `dask_backend` run them; this module chooses
between the two, so that neither backend imports the other or this dispatcher (no cycle).
"""

from __future__ import annotations

from typing import Any

from elegant_mj.errors import ConfigError
from elegant_mj.experiments.units import (
    UnitFn,
    check_finished_files,
    check_unit_files,
    clear_stale,
    is_finished,
    load_unit,
    run_unit,
    with_calibrations,
)


def run_units(specs: list[dict[str, Any]], workers: int | None = None, resume: bool = True,
              backend: str = "process", address: str | None = None, desc: str = "runs",
              progress: bool = True, fn: UnitFn = run_unit,
              timings: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Run every unfinished unit; return all units' results in the order of `specs`.

    `fn` runs one unit (default `run_unit`; the studies pass `run_study_unit`). Every unit
    carries its configuration's calibration, computed here once per physics key.
    `timings`, if given, receives the "timing" entry of each unit run now.
    """
    if backend not in ("process", "dask"):
        raise ConfigError(f"unknown backend {backend!r} (choose process or dask)")
    todo = [s for s in specs if not (resume and is_finished(s))]
    for s in specs:  # all checked before any unit is cleared or run
        if s in todo:
            check_unit_files(s)
        else:
            check_finished_files(s)
    for s in todo:
        clear_stale(s, resume)
    todo = with_calibrations(todo)
    done: list[dict[str, Any]] = []
    if todo and backend == "dask":
        from elegant_mj.experiments.dask_backend import run_on_dask

        done = run_on_dask(todo, workers=workers, address=address, desc=desc,
                           progress=progress, fn=fn)
    elif todo:
        from elegant_mj.experiments.pool import run_on_processes

        done = run_on_processes(todo, workers, desc, progress, fn)
    if timings is not None:
        timings.extend(r["timing"] for r in done if isinstance(r, dict) and "timing" in r)
    return [load_unit(s) for s in specs]
