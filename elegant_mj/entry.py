"""The `elegant-mj` console command's first module: signal handlers before any heavy import.

Importing the command line (numpy, numba, MuJoCo, dm_control) takes a second or more; a
Ctrl-C in that time used to print a KeyboardInterrupt traceback. This module imports nothing
of the project but the package itself, installs handlers that turn SIGINT/SIGTERM into one
line and exit 130/143, then imports and runs the command line, whose `cli.safety` takes over
for the command itself. The command line owns the handlers: no library module installs any.
"""

from __future__ import annotations

import os
import signal
import sys

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}


def _line(signum: int) -> None:
    try:
        sys.stderr.write(f"elegant-mj: error: interrupted by {signal.Signals(signum).name} "
                         f"while starting; nothing was written\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def _early(signum: int, _frame: object) -> None:
    """Before the command has touched anything: one line, and out (no clean-up is owed)."""
    _line(signum)
    os._exit(EXIT_CODES[signum])


def main() -> None:
    for s in EXIT_CODES:
        signal.signal(s, _early)
    from elegant_mj.cli.main import entry

    entry()


if __name__ == "__main__":
    main()
