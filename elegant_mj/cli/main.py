"""The `elegant-mj` command line.

Every error caused by input (a bad value, an unknown key, a corrupt file) or by a diverging
simulation ends in one line on stderr, `elegant-mj: error: ...`, and exit code 2. Whatever was
computed before the error stays on disk.
"""

from __future__ import annotations

import sys
from typing import Any

from elegant_mj.cli.commands import COMMANDS
from elegant_mj.cli.environment import check_environment
from elegant_mj.cli.parser import build_parser
from elegant_mj.cli.safety import run_guarded

__all__ = ["build_parser", "entry", "main"]


def _quiet_mujoco_warnings() -> None:
    """dm_control logs MuJoCo's warnings through absl; a diverging run is reported once, as
    the one-line error, not also as a log record."""
    from absl import logging as absl_logging  # absl comes with dm_control

    absl_logging.set_verbosity(absl_logging.ERROR)


def _run(argv: list[str] | None) -> Any:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help, or a one-line usage error
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    check_environment(args.command)  # and MUJOCO_GL chosen, before anything imports dm_control
    _quiet_mujoco_warnings()
    COMMANDS[args.command](args)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command; every failure ends in one line on stderr (see `cli.safety`)."""
    return run_guarded(_run, argv)


def entry() -> None:
    """The `elegant-mj` console command: `main`, then exit without the interpreter's last
    garbage collections. numba, scipy and matplotlib leave about a million objects, which
    teardown collected several times over, 0.4 s of every command's wall time; frozen, they
    are left to the operating system. Every file is closed by then (`main` closes its own)."""
    code = run_guarded(_run, None, then_ignore=True)  # the command has ended: its code stands
    import gc

    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()
