"""User-facing errors. The command line turns each into a one-line message and exit code 2."""

from __future__ import annotations


class ElegantError(Exception):
    """Base class for errors caused by the user's input or by a failed simulation."""


class ConfigError(ElegantError):
    """A configuration value, key or file is invalid."""


class WeightsError(ElegantError):
    """A weights file is missing, corrupt, or of the wrong shape."""


class SimulationError(ElegantError):
    """The physics diverged or MuJoCo reported an invalid state."""


class RunFileError(ElegantError):
    """A file of a run directory (trials.jsonl, checkpoint.npz, ...) is unreadable or corrupt."""


class ResumeError(ElegantError):
    """`--resume` was asked to continue a run with settings that would change it."""


class OutputPathError(ElegantError):
    """An output path cannot be written (a file where a directory is needed, read-only, ...)."""


class ArgumentError(ConfigError, ValueError, TypeError):
    """A keyword argument of the Python API (the environments) has a bad name, type or value;
    a ValueError and a TypeError as Python users expect, whose message names the argument."""


_WARNED: set[str] = set()


def warn_once(kind: str, message: str) -> None:
    """One line on stderr, `elegant-mj: warning: ...`, the first time `kind` happens in this
    process (a corrupt cache entry, say, that is then recomputed)."""
    import sys

    if kind in _WARNED:
        return
    _WARNED.add(kind)
    try:
        sys.stderr.write(f"elegant-mj: warning: {message}\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
