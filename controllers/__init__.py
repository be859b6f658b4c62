"""The elegant-stepping controller, in pure numpy (compiled with numba where available).

This package imports neither MuJoCo nor `elegant_mj`: it sees the world only through the
observation it is given.
"""

from .layout import REFLEX, REFLEX_NAMES
from .stepper import (
    ControllerArrays,
    ElegantStepper,
    StepperParams,
    controller_drive,
    controller_reset,
    controller_sense,
    controller_step,
    dbl_bound,
)

__all__ = [
    "REFLEX",
    "REFLEX_NAMES",
    "ControllerArrays",
    "ElegantStepper",
    "StepperParams",
    "controller_drive",
    "controller_reset",
    "controller_sense",
    "controller_step",
    "dbl_bound",
]
