"""The controller's parameters from the configuration: the one place `StepperParams` is built.

`ControllerConfig` holds every controller default; `StepperParams` (and the packed vector the
compiled loop reads) has none of its own. Fields with the same name are copied as they are; the
rest come from the model section, the calibration, or a renamed choice, listed below.
"""

from __future__ import annotations

import dataclasses

from elegant_mj.config import Config
from elegant_mj.controllers import StepperParams
from elegant_mj.controllers.layout import GATE_NAMES
from elegant_mj.sim.world import step_s

# StepperParams fields that are not a ControllerConfig field of the same name.
NOT_FROM_CONTROLLER = ("dt", "stride_m", "amp", "amp_reflex", "amp_pp", "range_offset_m",
                       "trace_synapse", "learn", "gate", "gate_gain", "eligibility_none")


def stepper_params(cfg: Config, amp: float, amp_reflex: float, amp_pp: float, stride_m: float,
                   range_offset_m: float, learn: bool = True,
                   gate_gain: float = 1.0) -> StepperParams:
    """StepperParams for `cfg` with the calibrated amplitudes and stride (see `params_for`).

    `gate_gain` is g of an open "phase" or "swing" gate; `params_for` measures it
    (`elegant_mj.sim.gating.gate_gain`)."""
    c = cfg.controller
    shared = {f.name: getattr(c, f.name) for f in dataclasses.fields(StepperParams)
              if f.name not in NOT_FROM_CONTROLLER}
    return StepperParams(
        dt=step_s(cfg), stride_m=stride_m, amp=amp, amp_reflex=amp_reflex, amp_pp=amp_pp,
        range_offset_m=range_offset_m, trace_synapse=c.trace_source == "synapse", learn=learn,
        gate=GATE_NAMES.index(c.gate), gate_gain=gate_gain,
        eligibility_none=c.eligibility == "none", **shared)
