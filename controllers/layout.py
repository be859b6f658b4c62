"""Index maps into the controller's flat parameter and state vectors.

The compiled loop passes plain float64 arrays; these names keep the indexing readable.
"""

from __future__ import annotations

# Parameter vector P.
P_DT = 0
P_PERIOD = 1
P_SOFTNESS = 2
P_AMP = 3
P_AMP_REFLEX = 4
P_AMP_PP = 5
P_PP_HOLD = 6
P_TONIC_BL = 7
P_BL_MIN = 8
P_BL_MAX = 9
P_AUTHORITY = 10
P_TAU_BL = 11
P_TAU_STM = 12
P_TAU_ACT = 13
P_CELL_WIDTH = 14
P_N_CELLS = 15
P_LEARNING_RATE = 16
P_EPSILON = 17
P_LIFT_REFLEX_RANGE = 18
P_STRIDE_M = 19
P_RANGE_OFFSET_M = 20
P_PHASE_PULSE = 21
P_TRACE_SYNAPSE = 22
P_LEARN = 23
P_GATE = 24
P_GATE_GAIN = 25
P_ELIG_NONE = 26
P_RANGE_BIAS = 27
N_PARAMS = 28

# Gate codes of eq. 2 (P_GATE), MODEL.md §7.
GATE_STANCE = 0
GATE_PHASE = 1
GATE_CONTINUOUS = 2
GATE_SWING = 3
GATE_NAMES = ("stance", "phase", "continuous", "swing")

# StepperParams field -> index in P. Booleans pack as 1.0 / 0.0.
PARAM_INDEX = {
    "dt": P_DT, "period": P_PERIOD, "softness": P_SOFTNESS, "amp": P_AMP,
    "amp_reflex": P_AMP_REFLEX, "amp_pp": P_AMP_PP, "pp_hold": P_PP_HOLD,
    "tonic_bl": P_TONIC_BL, "bl_min": P_BL_MIN, "bl_max": P_BL_MAX, "authority": P_AUTHORITY,
    "tau_bl": P_TAU_BL, "tau_stm": P_TAU_STM, "tau_act": P_TAU_ACT,
    "cell_width": P_CELL_WIDTH, "n_cells": P_N_CELLS, "learning_rate": P_LEARNING_RATE,
    "epsilon": P_EPSILON, "lift_reflex_range": P_LIFT_REFLEX_RANGE, "stride_m": P_STRIDE_M,
    "range_offset_m": P_RANGE_OFFSET_M, "phase_pulse": P_PHASE_PULSE,
    "trace_synapse": P_TRACE_SYNAPSE, "learn": P_LEARN, "gate": P_GATE,
    "gate_gain": P_GATE_GAIN, "eligibility_none": P_ELIG_NONE, "range_bias": P_RANGE_BIAS,
}

# State vector S.
S_PHI = 0
S_BL = 1
S_DBL = 2
S_AMP = 3
S_LIFT_REFLEX = 4
S_PP_ACTIVE = 5
S_PP_UNTIL = 6
S_TIME = 7
S_CYCLE = 8
S_CELL = 9
S_LIFT = 10
S_PHASE = 11
S_BURST_ON = 12
S_BURST_LEN = 13
S_BURST_DBL = 14
S_STEP = 15
N_STATE = 16

# Reflex codes, shared with the sensing layer and the environment's observation.
REFLEX_NONE = 0
REFLEX_PP = 1
REFLEX_PE = 2
REFLEX_NAMES = ("none", "pp", "pe")
