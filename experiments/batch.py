"""Run a batch of units on a backend: the process pool or Dask.

`units` defines what a unit is; `pool` and `dask_backend` run them; this module chooses
between the two, so that neither backend imports the other or this dispatcher (no cycle).
"""

from __future__ import annotations

from typing import Any

from elegant_mj.experiments.backend import Backend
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


def run_units(specs: list[dict[str, Any]], backend: Backend = Backend(resume=True), *,
              desc: str = "runs", fn: UnitFn = run_unit,
              timings: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Run every unfinished unit (every unit without `backend.resume`) on `backend`; return
    all units' results in the order of `specs`.

    `fn` runs one unit (default `run_unit`; the studies pass `run_study_unit`). Every unit
    carries its configuration's calibration, computed here once per physics key.
    `timings`, if given, receives the "timing" entry of each unit run now.
    """
    resume = backend.resume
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
    if todo and backend.kind == "dask":
        from elegant_mj.experiments.dask_backend import run_on_dask

        done = run_on_dask(todo, workers=backend.workers, address=backend.address, desc=desc,
                           progress=backend.progress, fn=fn)
    elif todo:
        from elegant_mj.experiments.pool import run_on_processes

        done = run_on_processes(todo, backend.workers, desc, backend.progress, fn)
    if timings is not None:
        timings.extend(r["timing"] for r in done if isinstance(r, dict) and "timing" in r)
    return [load_unit(s) for s in specs]
