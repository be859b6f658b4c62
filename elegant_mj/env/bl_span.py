"""The compiled span of one `SteppingBL-v0` action: the built-in controller with an external
Delta bl (eq. 5), the physics and the episode's bookkeeping, for up to `n_max` physics steps.

Per physics step, the batch loop's order (`sim.kernel.run_trial`): the controller's second half
(`controller_drive`: bl, CPG, lift reflex, pp response) with the held Delta bl, Lift and the
belt gate, `mj_step`, the monitor and reward (`episode.episode_update`), and then the
controller's first half of the *next* step (`controller_sense`: pp trigger, encoding, STM,
traces), which reads this step's sensors and reflex exactly as the batch loop's next
iteration does. So an observation shows the STM that the next action's Delta bl meets, and a
policy that answers it with sum_i w_i x_i^STM is the BLN, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from elegant_mj.controllers import layout as L
from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.bln import bln_drive
from elegant_mj.controllers.layout import numbered
from elegant_mj.controllers.stepper import controller_drive, controller_sense
from elegant_mj.env.episode import ended, physics_step
from elegant_mj.sim import sensing as S


class SenseSlots(NamedTuple):
    """What the last sense computed."""

    d: int
    """Slot of the range in strides (-1: nothing in sight) that the last sense computed."""


SENSE = numbered(SenseSlots)


@njit
def sense_now(p: np.ndarray, s: np.ndarray, stm: np.ndarray, trace: np.ndarray,
              w: np.ndarray, noise: np.ndarray, sd: np.ndarray, idx: np.ndarray,
              ts: np.ndarray, reflex: int, sense: np.ndarray) -> None:
    """The controller's first half for the coming step, on the current sensors."""
    k = int(s[L.STATE.step])
    nz = noise[k] if k < noise.shape[0] else 0.0
    sense[SENSE.d] = controller_sense(p, s, stm, trace, w, sd[idx[S.SENSOR.range]],
                                      ts[S.MONITOR.down], reflex, nz)


@njit
def bl_span(step_fn: int, m_ptr: int, d_ptr: int, sd: np.ndarray, ctrl: np.ndarray,
            act_dot: np.ndarray, idx: np.ndarray, tp: np.ndarray, ts: np.ndarray,
            footfalls: np.ndarray, reflexes: np.ndarray, es: np.ndarray, rw: np.ndarray,
            terms: np.ndarray, p: np.ndarray, s: np.ndarray, stm: np.ndarray,
            trace: np.ndarray, w: np.ndarray, noise: np.ndarray, sense: np.ndarray,
            dbl: float, n_max: int, until_touchdown: bool, muscle: int, belt: int,
            frozen: np.ndarray, use_frozen: bool) -> int:
    """Up to `n_max` physics steps at Delta bl = `dbl`; with `until_touchdown` the span also
    ends at the first touchdown. Ends early with the episode. Returns the last reflex event.
    With `use_frozen`, Delta bl is the BLN's own sum_i w_i x_i^STM with the weights `frozen`
    at every step instead (the frozen controller, for learners that search the weights)."""
    event = 0
    for _ in range(n_max):
        u = bln_drive(frozen, stm) if use_frozen else dbl
        lift = controller_drive(p, s, u, sense[SENSE.d])
        r = physics_step(step_fn, m_ptr, d_ptr, sd, ctrl, act_dot, idx, tp, ts, footfalls,
                         reflexes, es, rw, terms, lift, muscle, belt)
        if r != 0:
            event = r
        sense_now(p, s, stm, trace, w, noise, sd, idx, ts, r, sense)
        if ended(ts, es):
            break
        if until_touchdown and ts[S.MONITOR.touchdown] > 0.0:
            break
    return event
