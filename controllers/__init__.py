"""The elegant-stepping controller, in pure numpy (compiled with numba where available).

This package imports neither MuJoCo nor `elegant_mj`: it sees the world only through the
observation it is given.
"""

from .layout import REFLEX_NAMES, REFLEX_NONE, REFLEX_PE, REFLEX_PP
from .stepper import (
    ElegantStepper,
    StepperParams,
    controller_drive,
    controller_reset,
    controller_sense,
    controller_step,
    dbl_bound,
)

__all__ = [
    "REFLEX_NAMES",
    "REFLEX_NONE",
    "REFLEX_PE",
    "REFLEX_PP",
    "ElegantStepper",
    "StepperParams",
    "controller_drive",
    "controller_reset",
    "controller_sense",
    "controller_step",
    "dbl_bound",
]
