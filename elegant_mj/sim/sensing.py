"""Sensing on MuJoCo's `sensordata`: stance, obstacle contact, reflex events, belt gating and
the trial's bookkeeping.

These functions are compiled with numba and run on flat arrays, so that the batch runner's
compiled loop and the dm_control task call one implementation. `elegant_mj.sim.physics` builds the
index map `idx` and the trial parameters `tp` once per model.
"""

from __future__ import annotations

import math

import numpy as np

from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.layout import REFLEX_NONE, REFLEX_PE, REFLEX_PP

# Index map into sensordata, built by LegPhysics.
I_Q = 0
I_QDOT = 1
I_FOOT_Z = 2
I_BELT_X = 3
I_BELT_V = 4
I_RANGE = 5
I_FOOT_BELT = 6
I_N_OBS = 7
I_OBS0 = 8
"""Then, per obstacle j: the foot sensor's address at I_OBS0 + 2j, the shank's at + 1."""

# Layout of one contact sensor's data: found, force (3, contact frame), dist, normal (3).
C_FOUND = 0
C_FORCE_N = 1
C_NORMAL_Z = 7

# Trial parameters tp.
TP_DT = 0
TP_PERIOD = 1
TP_STRIDE_M = 2
TP_NEAR_LOCAL_M = 3
TP_FAR_LOCAL_M = 4
TP_BELT_SPEED_M = 5
TP_DEBOUNCE = 6
TP_TIMEOUT_S = 7
TP_STALL_S = 8
TP_TOP_NZ = 9
N_TP = 10

# Trial state ts.
TS_T = 0
TS_STEP = 1
TS_DOWN = 2
TS_IN_EPISODE = 3
TS_LAST_SEEN = 4
TS_CONTACT_SINCE = 5
TS_N_FOOTFALLS = 6
TS_N_REFLEX = 7
TS_OUTCOME = 8
TS_REFLEX = 9
TS_OBS_FORCE = 10
TS_OBS_FOUND = 11
TS_TOUCHDOWN = 12
TS_DIST = 13
N_TS = 14

OUTCOME_RUNNING = 0
OUTCOME_CLEARED = 1
OUTCOME_TIMEOUT = 2
OUTCOME_FAILED = 3
OUTCOME_NAMES = ("running", "cleared", "timeout", "failed")

MAX_FOOTFALLS = 128
MAX_REFLEXES = 128


@njit
def foot_down(sd: np.ndarray, idx: np.ndarray, top_nz: float) -> float:
    """1.0 in stance: the foot touches the belt, or stands on an obstacle's top face."""
    if sd[idx[I_FOOT_BELT] + C_FOUND] > 0.0:
        return 1.0
    for j in range(idx[I_N_OBS]):
        a = idx[I_OBS0 + 2 * j]
        if sd[a + C_FOUND] > 0.0 and abs(sd[a + C_NORMAL_Z]) >= top_nz:
            return 1.0
    return 0.0


@njit
def obstacle_contact(sd: np.ndarray, idx: np.ndarray) -> tuple[float, float]:
    """(found, total normal force in N) over foot and shank against every obstacle."""
    found = 0.0
    force = 0.0
    for j in range(idx[I_N_OBS]):
        for k in range(2):
            a = idx[I_OBS0 + 2 * j + k]
            if sd[a + C_FOUND] > 0.0:
                found = 1.0
                force += abs(sd[a + C_FORCE_N])
    return found, force


@njit
def contact_obstacle(sd: np.ndarray, idx: np.ndarray) -> int:
    """Index of the first obstacle the foot or shank touches, -1 if none."""
    for j in range(idx[I_N_OBS]):
        for k in range(2):
            if sd[idx[I_OBS0 + 2 * j + k] + C_FOUND] > 0.0:
                return j
    return -1


@njit
def record_reflex(reflexes: np.ndarray, n: int, kind: int, t: float, period: float,
                  obstacle: int) -> int:
    """Reflex event n's row, if there is room: kind, time, cycle and (with a 4th column) the
    obstacle touched; returns n + 1. Both worlds' monitors record events with it."""
    if n < reflexes.shape[0]:
        reflexes[n, 0] = kind
        reflexes[n, 1] = t
        reflexes[n, 2] = math.floor(t / period + 1e-9)
        if reflexes.shape[1] > 3:  # which obstacle (a course has several)
            reflexes[n, 3] = obstacle
    return n + 1


@njit
def belt_command(down: float, tp: np.ndarray) -> float:
    """Belt velocity command, m/s: toward the leg while the foot is in the air, 0 in stance.

    `down` is the monitor's stance flag (`ts[TS_DOWN]`), computed once per physics step."""
    if down > 0.0:
        return 0.0
    return -tp[TP_BELT_SPEED_M]


@njit
def monitor_reset(ts: np.ndarray, sd: np.ndarray, idx: np.ndarray, tp: np.ndarray) -> None:
    """Start of a trial. Fills the same sensed fields (stance, contact, distance) that
    `monitor_step` keeps current, so that they can be read before the first step."""
    ts[:] = 0.0
    ts[TS_DOWN] = foot_down(sd, idx, tp[TP_TOP_NZ])
    ts[TS_OBS_FOUND], ts[TS_OBS_FORCE] = obstacle_contact(sd, idx)
    ts[TS_CONTACT_SINCE] = -1.0
    ts[TS_LAST_SEEN] = -1.0e9
    ts[TS_DIST] = (sd[idx[I_BELT_X]] + tp[TP_NEAR_LOCAL_M]) / tp[TP_STRIDE_M]


@njit
def monitor_step(sd: np.ndarray, act_dot: np.ndarray, idx: np.ndarray, tp: np.ndarray,
                 ts: np.ndarray, footfalls: np.ndarray, reflexes: np.ndarray) -> int:
    """Bookkeeping after one physics step; returns this step's reflex event (0, pp or pe).

    Until the next step, `ts` holds what was sensed: stance (`TS_DOWN`), obstacle contact
    (`TS_OBS_FOUND`, `TS_OBS_FORCE`), distance (`TS_DIST`) and the reflex (`TS_REFLEX`); the
    controller, the belt gate and the observation read them there rather than sensing again.

    A reflex fires once per obstacle-contact episode, at its onset: paw placement (pp) if the
    muscle is flexing (dFlex/dt > 0, MuJoCo's act_dot), paw extension (pe) otherwise. A
    `reflexes` array with a 4th column also gets the index of the obstacle touched. An episode
    ends when contact has been absent for `debounce` s. Touchdowns are recorded as signed
    distances from the foot to the near face, in S; the first touchdown beyond the far face
    clears the trial.
    """
    dt = tp[TP_DT]
    t = ts[TS_T] + dt
    ts[TS_T] = t
    ts[TS_STEP] += 1.0
    found, force = obstacle_contact(sd, idx)
    ts[TS_OBS_FOUND] = found
    ts[TS_OBS_FORCE] = force
    reflex = REFLEX_NONE
    if found > 0.0:
        if ts[TS_IN_EPISODE] == 0.0:
            ts[TS_IN_EPISODE] = 1.0
            reflex = REFLEX_PP if act_dot[0] > 0.0 else REFLEX_PE
            j = contact_obstacle(sd, idx) if reflexes.shape[1] > 3 else -1
            ts[TS_N_REFLEX] = record_reflex(reflexes, int(ts[TS_N_REFLEX]), reflex, t,
                                            tp[TP_PERIOD], j)
        ts[TS_LAST_SEEN] = t
        if ts[TS_CONTACT_SINCE] < 0.0:
            ts[TS_CONTACT_SINCE] = t
        elif t - ts[TS_CONTACT_SINCE] >= tp[TP_STALL_S]:
            ts[TS_OUTCOME] = OUTCOME_FAILED
    else:
        ts[TS_CONTACT_SINCE] = -1.0
        if ts[TS_IN_EPISODE] > 0.0 and t - ts[TS_LAST_SEEN] >= tp[TP_DEBOUNCE]:
            ts[TS_IN_EPISODE] = 0.0
    ts[TS_REFLEX] = reflex

    belt_x = sd[idx[I_BELT_X]]
    dist = (belt_x + tp[TP_NEAR_LOCAL_M]) / tp[TP_STRIDE_M]
    ts[TS_DIST] = dist
    down = foot_down(sd, idx, tp[TP_TOP_NZ])
    ts[TS_TOUCHDOWN] = 0.0
    if down > 0.0 and ts[TS_DOWN] == 0.0:
        ts[TS_TOUCHDOWN] = 1.0
        n = int(ts[TS_N_FOOTFALLS])
        if n < footfalls.shape[0]:
            footfalls[n] = dist
        ts[TS_N_FOOTFALLS] = n + 1
        if belt_x + tp[TP_FAR_LOCAL_M] < 0.0 and ts[TS_OUTCOME] == OUTCOME_RUNNING:
            ts[TS_OUTCOME] = OUTCOME_CLEARED
    ts[TS_DOWN] = down
    if ts[TS_OUTCOME] == OUTCOME_RUNNING and t >= tp[TP_TIMEOUT_S] - 0.5 * dt:
        ts[TS_OUTCOME] = OUTCOME_TIMEOUT
    return reflex
