"""Worker processes that die with the process that started them.

A pool or LocalCluster worker must not outlive its parent: after a kill -9 of `reproduce` it
would go on writing run directories that nobody reads, behind the back of a `--resume`.
Linux's `PR_SET_PDEATHSIG` has the kernel kill the worker the moment its parent goes; a
watchdog thread that polls the parent pid covers other systems (and a parent that died before
the worker got here).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading

_PR_SET_PDEATHSIG = 1
POLL_S = 0.5


def die_with_parent(parent_pid: int | None = None) -> None:
    """Make this process end when its parent does; call it first thing in a worker."""
    parent = os.getppid() if parent_pid is None else parent_pid
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watchdog below still applies
    if os.getppid() != parent:  # the parent is already gone (or never was ours)
        os._exit(1)

    def watch() -> None:
        ev = threading.Event()
        while not ev.wait(POLL_S):
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="elegant-mj-lifeline", daemon=True).start()
