"""The range encoder (§3.2): an interval code of the distance to the obstacle."""

from __future__ import annotations

import math

from ._jit import njit


@njit
def range_to_strides(range_m: float, offset_m: float, stride_m: float, noise: float,
                     bias: float = 0.0) -> float:
    """Distance from the foot to the obstacle's near face, in nominal strides S.

    `range_m` is the rangefinder reading (negative: nothing in sight), `offset_m` the distance
    from the foot to the rangefinder site, `noise` an additive error in S and `bias` a relative
    one: d' = (1 + bias) d + noise (MODEL.md §7). A NaN `noise` is a dropped reading. Returns
    -1 when nothing is in sight (or the reading dropped out).
    """
    if range_m < 0.0 or noise != noise:
        return -1.0
    d = (1.0 + bias) * ((range_m + offset_m) / stride_m) + noise
    return d if d > 0.0 else 0.0


@njit
def encode_cell(d: float, cell_width: float, n_cells: int) -> int:
    """One-hot cell index: cell i is on when d is in [w i, w (i+1)); -1 when none is."""
    if d < 0.0:
        return -1
    i = math.floor(d / cell_width)
    if i >= n_cells:
        return -1
    return i
