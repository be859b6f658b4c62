"""Named layouts of the controller's flat parameter and state vectors, and its codes.

The compiled loop passes plain float64 arrays. A layout is a `NamedTuple` of int fields made
by `numbered`, so that field k holds k: `s[STATE.bl]` reads slot 1 and nobody numbers slots by
hand. numba freezes a global tuple as a constant, so `STATE.bl` compiles to the same machine
code as a module-level int 1 (an IntEnum member would be a typed object instead).
"""

from __future__ import annotations

from typing import NamedTuple, TypeVar

T = TypeVar("T", bound=tuple)


def numbered(layout: type[T]) -> T:
    """The layout `layout` (a NamedTuple of int fields) with each field holding its position."""
    return layout(*range(len(layout._fields)))  # type: ignore[attr-defined]


class ParamSlots(NamedTuple):
    """Parameter vector P; fields named as `StepperParams`' (booleans pack as 1.0 / 0.0)."""

    dt: int
    period: int
    softness: int
    amp: int
    amp_reflex: int
    amp_pp: int
    pp_hold: int
    tonic_bl: int
    bl_min: int
    bl_max: int
    authority: int
    tau_bl: int
    tau_stm: int
    tau_act: int
    cell_width: int
    n_cells: int
    learning_rate: int
    epsilon: int
    lift_reflex_range: int
    stride_m: int
    range_offset_m: int
    phase_pulse: int
    trace_synapse: int
    learn: int
    gate: int
    gate_gain: int
    eligibility_none: int
    range_bias: int


PARAM = numbered(ParamSlots)
N_PARAMS = len(PARAM)


class GateCodes(NamedTuple):
    """Gate codes of eq. 2 (`PARAM.gate`), MODEL.md §7."""

    stance: int
    phase: int
    continuous: int
    swing: int


GATE = numbered(GateCodes)
GATE_NAMES = GATE._fields


# StepperParams field -> index in P (the layout's fields are named after them).
PARAM_INDEX: dict[str, int] = PARAM._asdict()


class StateSlots(NamedTuple):
    """State vector S."""

    phi: int
    bl: int
    dbl: int
    amp: int
    lift_reflex: int
    pp_active: int
    pp_until: int
    time: int
    cycle: int
    cell: int
    lift: int
    phase: int
    burst_on: int
    burst_len: int
    burst_dbl: int
    step: int


STATE = numbered(StateSlots)
N_STATE = len(STATE)


class ReflexCodes(NamedTuple):
    """Reflex codes, shared with the sensing layer and the environment's observation."""

    none: int
    pp: int
    pe: int


REFLEX = numbered(ReflexCodes)
REFLEX_NAMES = REFLEX._fields
