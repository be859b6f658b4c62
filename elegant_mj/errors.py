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
