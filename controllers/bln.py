"""Short-term memory, synaptic eligibility traces and the burst-length neuron (§3.5, eqs. 2-6)."""

from __future__ import annotations

import numpy as np

from ._jit import njit


@njit
def stm_update(stm: np.ndarray, cell: int, gate: float, dt: float, tau_stm: float) -> None:
    """Eq. 2: tau_STM dx_i/dt = -x_i + g x_i^spatial, with x^spatial one-hot at `cell`."""
    k = dt / tau_stm
    for i in range(stm.shape[0]):
        drive = gate if i == cell else 0.0
        stm[i] += k * (drive - stm[i])


@njit
def trace_update(act: np.ndarray, stm: np.ndarray, w: np.ndarray, dt: float, tau_act: float,
                 synapse: bool) -> None:
    """Eq. 4: tau_act dx_i^act/dt = -x_i^act + source_i.

    The source is x_i^STM (default), or with `synapse` the paper's literal s_i = w_i x_i^STM.
    """
    k = dt / tau_act
    for i in range(act.shape[0]):
        src = w[i] * stm[i] if synapse else stm[i]
        act[i] += k * (src - act[i])


@njit
def bln_drive(w: np.ndarray, stm: np.ndarray) -> float:
    """Eqs. 3 and 5: s_i = w_i x_i^STM and Delta bl = sum_i s_i."""
    total = 0.0
    for i in range(w.shape[0]):
        total += w[i] * stm[i]
    return total


@njit
def bl_update(bl: float, dbl: float, dt: float, tau_bl: float, authority: float, tonic: float,
              bl_min: float, bl_max: float) -> float:
    """Eq. 6: tau_bl dbl/dt = -bl - a_bl Delta bl + T_bl, hard-clipped to [bl_min, bl_max]."""
    bl = bl + dt / tau_bl * (-bl - authority * dbl + tonic)
    if bl < bl_min:
        return bl_min
    if bl > bl_max:
        return bl_max
    return bl
