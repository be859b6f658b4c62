"""Sensing on MuJoCo's `sensordata`: stance, obstacle contact, reflex events, belt gating and
the trial's bookkeeping.

These functions are compiled with numba and run on flat arrays, so that the batch runner's
compiled loop and the dm_control task call one implementation. `elegant_mj.sim.physics` builds the
index map `idx` and the trial parameters `tp` once per model.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.layout import REFLEX, numbered


class SensorSlots(NamedTuple):
    """Index map into sensordata, built by LegPhysics."""

    q: int
    qdot: int
    foot_z: int
    belt_x: int
    belt_v: int
    range: int
    foot_belt: int
    n_obs: int
    obs0: int
    """Then, per obstacle j: the foot sensor's address at SENSOR.obs0 + 2j, the shank's at + 1."""


SENSOR = numbered(SensorSlots)


class ContactSlots(NamedTuple):
    """One contact sensor's data, in MuJoCo's mjCONDATA order (`sim.model`'s contact sensors)."""

    found: int
    force_n: int
    """The normal force; the force is in the contact frame, normal first."""
    force_t1: int
    force_t2: int
    dist: int
    normal_x: int
    normal_y: int
    normal_z: int


CONTACT = numbered(ContactSlots)


class TrialParamSlots(NamedTuple):
    """Trial parameters tp."""

    dt: int
    period: int
    stride_m: int
    near_local_m: int
    far_local_m: int
    belt_speed_m: int
    debounce: int
    timeout_s: int
    stall_s: int
    top_nz: int


TRIAL_PARAM = numbered(TrialParamSlots)
N_TP = len(TRIAL_PARAM)


class MonitorSlots(NamedTuple):
    """The monitor's trial state ts."""

    t: int
    step: int
    down: int
    in_episode: int
    last_seen: int
    contact_since: int
    n_footfalls: int
    n_reflex: int
    outcome: int
    reflex: int
    obs_force: int
    obs_found: int
    touchdown: int
    dist: int


MONITOR = numbered(MonitorSlots)
N_TS = len(MONITOR)


class OutcomeCodes(NamedTuple):
    """Outcome codes (`MONITOR.outcome`)."""

    running: int
    cleared: int
    timeout: int
    failed: int


OUTCOME = numbered(OutcomeCodes)
OUTCOME_NAMES = OUTCOME._fields

MAX_FOOTFALLS = 128
MAX_REFLEXES = 128


@njit
def foot_down(sd: np.ndarray, idx: np.ndarray, top_nz: float) -> float:
    """1.0 in stance: the foot touches the belt, or stands on an obstacle's top face."""
    if sd[idx[SENSOR.foot_belt] + CONTACT.found] > 0.0:
        return 1.0
    for j in range(idx[SENSOR.n_obs]):
        a = idx[SENSOR.obs0 + 2 * j]
        if sd[a + CONTACT.found] > 0.0 and abs(sd[a + CONTACT.normal_z]) >= top_nz:
            return 1.0
    return 0.0


@njit
def obstacle_contact(sd: np.ndarray, idx: np.ndarray) -> tuple[float, float]:
    """(found, total normal force in N) over foot and shank against every obstacle."""
    found = 0.0
    force = 0.0
    for j in range(idx[SENSOR.n_obs]):
        for k in range(2):
            a = idx[SENSOR.obs0 + 2 * j + k]
            if sd[a + CONTACT.found] > 0.0:
                found = 1.0
                force += abs(sd[a + CONTACT.force_n])
    return found, force


@njit
def contact_obstacle(sd: np.ndarray, idx: np.ndarray) -> int:
    """Index of the first obstacle the foot or shank touches, -1 if none."""
    for j in range(idx[SENSOR.n_obs]):
        for k in range(2):
            if sd[idx[SENSOR.obs0 + 2 * j + k] + CONTACT.found] > 0.0:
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


@njit(inline="always")
def note_footing(ts: np.ndarray, footfalls: np.ndarray, down: float, dist: float,
                 past_far: bool, timeout_s: float, dt: float) -> None:
    """Stance, distance, touchdowns and the end of the trial after a step at `ts[MONITOR.t]`,
    for both worlds' monitors: `down` is this step's stance, `dist` the signed distance from
    the foot to the near face (S), `past_far` whether the foot is beyond the last far face.

    A touchdown (down now, up the step before) records `dist` in `footfalls`; the first one
    past the far face clears the trial. A trial still running at `timeout_s` times out."""
    ts[MONITOR.dist] = dist
    ts[MONITOR.touchdown] = 0.0
    if down > 0.0 and ts[MONITOR.down] == 0.0:
        ts[MONITOR.touchdown] = 1.0
        n = int(ts[MONITOR.n_footfalls])
        if n < footfalls.shape[0]:
            footfalls[n] = dist
        ts[MONITOR.n_footfalls] = n + 1
        if past_far and ts[MONITOR.outcome] == OUTCOME.running:
            ts[MONITOR.outcome] = OUTCOME.cleared
    ts[MONITOR.down] = down
    if ts[MONITOR.outcome] == OUTCOME.running and ts[MONITOR.t] >= timeout_s - 0.5 * dt:
        ts[MONITOR.outcome] = OUTCOME.timeout


@njit
def belt_command(down: float, tp: np.ndarray) -> float:
    """Belt velocity command, m/s: toward the leg while the foot is in the air, 0 in stance.

    `down` is the monitor's stance flag (`ts[MONITOR.down]`), computed once per physics step."""
    if down > 0.0:
        return 0.0
    return -tp[TRIAL_PARAM.belt_speed_m]


@njit
def monitor_reset(ts: np.ndarray, sd: np.ndarray, idx: np.ndarray, tp: np.ndarray) -> None:
    """Start of a trial. Fills the same sensed fields (stance, contact, distance) that
    `monitor_step` keeps current, so that they can be read before the first step."""
    ts[:] = 0.0
    ts[MONITOR.down] = foot_down(sd, idx, tp[TRIAL_PARAM.top_nz])
    ts[MONITOR.obs_found], ts[MONITOR.obs_force] = obstacle_contact(sd, idx)
    ts[MONITOR.contact_since] = -1.0
    ts[MONITOR.last_seen] = -1.0e9
    ts[MONITOR.dist] = ((sd[idx[SENSOR.belt_x]] + tp[TRIAL_PARAM.near_local_m])
                        / tp[TRIAL_PARAM.stride_m])


@njit
def monitor_step(sd: np.ndarray, act_dot: np.ndarray, idx: np.ndarray, tp: np.ndarray,
                 ts: np.ndarray, footfalls: np.ndarray, reflexes: np.ndarray) -> int:
    """Bookkeeping after one physics step; returns this step's reflex event (0, pp or pe).

    Until the next step, `ts` holds what was sensed: stance (`MONITOR.down`), obstacle contact
    (`MONITOR.obs_found`, `MONITOR.obs_force`), distance (`MONITOR.dist`) and the reflex
    (`MONITOR.reflex`); the controller, the belt gate and the observation read them there
    rather than sensing again.

    A reflex fires once per obstacle-contact episode, at its onset: paw placement (pp) if the
    muscle is flexing (dFlex/dt > 0, MuJoCo's act_dot), paw extension (pe) otherwise. A
    `reflexes` array with a 4th column also gets the index of the obstacle touched. An episode
    ends when contact has been absent for `debounce` s. Touchdowns, clearing and the timeout
    are `note_footing`'s, which the kinematic world's monitor shares.
    """
    dt = tp[TRIAL_PARAM.dt]
    t = ts[MONITOR.t] + dt
    ts[MONITOR.t] = t
    ts[MONITOR.step] += 1.0
    found, force = obstacle_contact(sd, idx)
    ts[MONITOR.obs_found] = found
    ts[MONITOR.obs_force] = force
    reflex = REFLEX.none
    if found > 0.0:
        if ts[MONITOR.in_episode] == 0.0:
            ts[MONITOR.in_episode] = 1.0
            reflex = REFLEX.pp if act_dot[0] > 0.0 else REFLEX.pe
            j = contact_obstacle(sd, idx) if reflexes.shape[1] > 3 else -1
            ts[MONITOR.n_reflex] = record_reflex(reflexes, int(ts[MONITOR.n_reflex]), reflex,
                                                 t, tp[TRIAL_PARAM.period], j)
        ts[MONITOR.last_seen] = t
        if ts[MONITOR.contact_since] < 0.0:
            ts[MONITOR.contact_since] = t
        elif t - ts[MONITOR.contact_since] >= tp[TRIAL_PARAM.stall_s]:
            ts[MONITOR.outcome] = OUTCOME.failed
    else:
        ts[MONITOR.contact_since] = -1.0
        if ts[MONITOR.in_episode] > 0.0 \
                and t - ts[MONITOR.last_seen] >= tp[TRIAL_PARAM.debounce]:
            ts[MONITOR.in_episode] = 0.0
    ts[MONITOR.reflex] = reflex

    belt_x = sd[idx[SENSOR.belt_x]]
    note_footing(ts, footfalls, foot_down(sd, idx, tp[TRIAL_PARAM.top_nz]),
                 (belt_x + tp[TRIAL_PARAM.near_local_m]) / tp[TRIAL_PARAM.stride_m],
                 belt_x + tp[TRIAL_PARAM.far_local_m] < 0.0, tp[TRIAL_PARAM.timeout_s], dt)
    return reflex
