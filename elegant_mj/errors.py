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
