"""Stopping a run between two trials from outside it: a unit that nobody waits for any more.

A Dask task cannot be interrupted while its worker thread runs it, so a unit whose client
was interrupted would run on to its end, on someone else's cluster too. Every trial runner
calls `between_trials()` before a trial; it asks the check that the code running the unit
installed for this thread (`stop_when`), and raises `Cancelled` if the check says stop.
Without a check (every run but a Dask unit's) nothing happens, and a trial is never cut.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextvars import ContextVar

_CHECK: ContextVar[Callable[[], bool] | None] = ContextVar("elegant_mj_stop", default=None)


class Cancelled(Exception):
    """The unit was cancelled by whoever ran it; its finished trials are on disk."""


@contextlib.contextmanager
def stop_when(check: Callable[[], bool]) -> Iterator[None]:
    """Within the block, in this thread, a trial does not start once `check()` is true."""
    token = _CHECK.set(check)
    try:
        yield
    finally:
        _CHECK.reset(token)


def between_trials() -> None:
    check = _CHECK.get()
    if check is not None and check():
        raise Cancelled("the unit was cancelled; its finished trials are on disk")
