"""The learning rule (§3.5.3, eq. 7), applied once per reflex event."""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit


@njit
def learn(w: np.ndarray, act: np.ndarray, delta: float, rate: float, epsilon: float) -> None:
    """Eq. 7, Delta w_i = delta x_i^act (|w_i| + epsilon) a_act, then renormalise to ||w|| = 1.

    delta is +1 for paw placement (shorter strides follow) and -1 for paw extension (longer).
    Renormalisation is skipped while w is all zero, where it is undefined.
    """
    for i in range(w.shape[0]):
        w[i] += delta * act[i] * (abs(w[i]) + epsilon) * rate
    norm = 0.0
    for i in range(w.shape[0]):
        norm += w[i] * w[i]
    norm = math.sqrt(norm)
    if norm > 0.0:
        for i in range(w.shape[0]):
            w[i] /= norm
