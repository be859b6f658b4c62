"""SIGTERM closes a log like Ctrl-C does (a trial goes into the file whole or not at all: the
logger holds signals around each with `files.signals_held`)."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any


def _sigterm_to_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def install_sigterm() -> Any:
    """Make SIGTERM raise KeyboardInterrupt (so the log is closed) where nobody handles it yet,
    e.g. in a worker process; the CLI installs its own. Returns what to restore, or None."""
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return None
    signal.signal(signal.SIGTERM, _sigterm_to_interrupt)
    return signal.SIG_DFL


def restore_sigterm(old: Any) -> None:
    if old is not None and threading.current_thread() is threading.main_thread():
        with contextlib.suppress(ValueError):
            if signal.getsignal(signal.SIGTERM) is _sigterm_to_interrupt:
                signal.signal(signal.SIGTERM, old)
