"""The paper's own world (MODEL.md §8), compiled: a kinematic leg whose foot passes through the
obstacle, stepped by Euler at the paper's dt, driven by the same `controller_step` as the leg.

Per Euler step, in the order of the physical loop (`kernel.run_trial`):
  1. the controller reads range, stance and the last step's reflex event and returns Lift;
  2. the muscle of eq. 1, Flex <- Flex + dt/tau_FLEX (Lift - Flex), and q = Flex;
  3. the ground: the obstacles move toward the foot at the belt speed if the foot was up;
  4. `monitor` infers reflexes, touchdowns and the end of the trial from the geometry.
Lengths are in metres (u times `model.unit_length`), so that the controller, the frames and the
calibration read the same units as in the physical world. The frames use the physical loop's
layout (`kernel.F_*`), and obstacles sit where the physical model puts its boxes in the belt
frame: the near face is `belt_x + near_local` ahead of the foot.
"""

from __future__ import annotations

import math

import numpy as np

from elegant_mj.controllers import layout as L
from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.layout import REFLEX_NONE, REFLEX_PE, REFLEX_PP
from elegant_mj.controllers.stepper import controller_step
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S

# World parameters wp.
WP_DT = 0
WP_TAU_FLEX = 1
WP_HIP_M = 2
"""A, the hip height (two links of A/2), m."""
WP_SPEED_M = 3
"""Ground speed toward the foot while the foot is up, m/s."""
WP_GROUND_TOL_M = 4
"""The foot is down when its height is at most this, m (`world.ground_tolerance`)."""
WP_STRIDE_M = 5
WP_PERIOD = 6
WP_TIMEOUT_S = 7
N_WP = 8

# Obstacle rows: belt-frame near face, far face, height, m.
O_NEAR = 0
O_FAR = 1
O_HEIGHT = 2
N_O = 3

# World state ws.
WS_T = 0
WS_FLEX = 1
WS_DFLEX = 2
WS_H = 3
WS_BELT_X = 4
WS_BELT_V = 5
WS_DOWN = 6
WS_EPISODE = 7
"""1 + the index of the obstacle the foot point is inside, 0 outside every one."""
WS_N_FOOTFALLS = 8
WS_N_REFLEX = 9
WS_OUTCOME = 10
WS_REFLEX = 11
WS_DIST = 12
WS_TOUCHDOWN = 13
N_WS = 14


@njit
def foot_height(flex: float, hip_m: float) -> float:
    """H = A (1 - cos Flex): the paper's 1-DOF leg of two links A/2 (§3.4)."""
    return hip_m * (1.0 - math.cos(flex))


@njit
def is_down(h: float, tol_m: float) -> float:
    """1.0 while the foot is down: at most the ground tolerance high (an exponential decay of
    Flex never reaches H = 0 exactly)."""
    return 1.0 if h <= tol_m else 0.0


@njit
def inside(belt_x: float, h: float, obs: np.ndarray) -> int:
    """Index of the obstacle rectangle [near, far] x [0, height] holding the foot point
    (x = 0, height h), edges included; -1 if none."""
    for j in range(obs.shape[0]):
        if belt_x + obs[j, O_NEAR] <= 0.0 <= belt_x + obs[j, O_FAR] and 0.0 <= h \
                <= obs[j, O_HEIGHT]:
            return j
    return -1


@njit
def range_reading(belt_x: float, obs: np.ndarray) -> float:
    """Distance from the foot to the nearest near face still ahead, m; -1 once every one is
    passed: the physical rangefinder's "nothing in sight" (MuJoCo's rangefinder reads -1)."""
    best = -1.0
    for j in range(obs.shape[0]):
        d = belt_x + obs[j, O_NEAR]
        if d >= 0.0 and (best < 0.0 or d < best):
            best = d
    return best


@njit
def world_reset(ws: np.ndarray, wp: np.ndarray, obs: np.ndarray, belt_x: float) -> None:
    """Start of a trial: foot down (Flex = 0), the belt at `belt_x`."""
    ws[:] = 0.0
    ws[WS_BELT_X] = belt_x
    ws[WS_DOWN] = is_down(0.0, wp[WP_GROUND_TOL_M])
    near = obs[0, O_NEAR] if obs.shape[0] > 0 else 0.0
    ws[WS_DIST] = (belt_x + near) / wp[WP_STRIDE_M]


@njit
def world_step(ws: np.ndarray, wp: np.ndarray, lift: float) -> None:
    """One Euler step of the muscle (eq. 1) and the ground (dx/dt = speed F, F = foot up)."""
    dt = wp[WP_DT]
    flex = ws[WS_FLEX]
    new = flex + dt / wp[WP_TAU_FLEX] * (lift - flex)
    ws[WS_DFLEX] = (new - flex) / dt
    ws[WS_FLEX] = new
    # The ground moves while the foot was up during this step (the belt gate of the physical
    # loop also reads the stance of the step before).
    v = 0.0 if ws[WS_DOWN] > 0.0 else wp[WP_SPEED_M]
    ws[WS_BELT_V] = -v
    ws[WS_BELT_X] -= v * dt
    ws[WS_H] = foot_height(new, wp[WP_HIP_M])
    ws[WS_T] += dt


@njit
def monitor(ws: np.ndarray, wp: np.ndarray, obs: np.ndarray, footfalls: np.ndarray,
            reflexes: np.ndarray) -> int:
    """Bookkeeping after one step, as `sensing.monitor_step` does for the leg; returns this
    step's reflex event (0, pp or pe).

    A contact episode is the foot point inside an obstacle's rectangle; at its onset the
    reflex is pp if the leg is flexing (dFlex/dt > 0), pe otherwise: one event per episode.
    Touchdowns are recorded as signed distances from the foot to the first near face, in S;
    the first one beyond the last far face clears the trial.
    """
    t = ws[WS_T]
    h = ws[WS_H]
    bx = ws[WS_BELT_X]
    j = inside(bx, h, obs)
    reflex = REFLEX_NONE
    if j >= 0 and ws[WS_EPISODE] != j + 1:
        reflex = REFLEX_PP if ws[WS_DFLEX] > 0.0 else REFLEX_PE
        ws[WS_N_REFLEX] = S.record_reflex(reflexes, int(ws[WS_N_REFLEX]), reflex, t,
                                          wp[WP_PERIOD], j)
    ws[WS_EPISODE] = j + 1
    ws[WS_REFLEX] = reflex

    n_obs = obs.shape[0]
    near = obs[0, O_NEAR] if n_obs > 0 else 0.0
    dist = (bx + near) / wp[WP_STRIDE_M]
    ws[WS_DIST] = dist
    down = is_down(h, wp[WP_GROUND_TOL_M])
    ws[WS_TOUCHDOWN] = 0.0
    if down > 0.0 and ws[WS_DOWN] == 0.0:
        ws[WS_TOUCHDOWN] = 1.0
        n = int(ws[WS_N_FOOTFALLS])
        if n < footfalls.shape[0]:
            footfalls[n] = dist
        ws[WS_N_FOOTFALLS] = n + 1
        if n_obs > 0 and bx + obs[n_obs - 1, O_FAR] < 0.0 \
                and ws[WS_OUTCOME] == S.OUTCOME_RUNNING:
            ws[WS_OUTCOME] = S.OUTCOME_CLEARED
    ws[WS_DOWN] = down
    if ws[WS_OUTCOME] == S.OUTCOME_RUNNING and t >= wp[WP_TIMEOUT_S] - 0.5 * wp[WP_DT]:
        ws[WS_OUTCOME] = S.OUTCOME_TIMEOUT
    return reflex


@njit
def write_frame(f: np.ndarray, ws: np.ndarray, obs: np.ndarray, lift: float) -> None:
    """One logged frame's world fields, in the physical loop's layout (`kernel.F_*`)."""
    f[K.F_TIME] = ws[WS_T]
    f[K.F_Q] = ws[WS_FLEX]
    f[K.F_QDOT] = ws[WS_DFLEX]
    f[K.F_FLEX] = ws[WS_FLEX]
    f[K.F_FOOT_Z] = ws[WS_H]
    f[K.F_DOWN] = ws[WS_DOWN]
    f[K.F_BELT_X] = ws[WS_BELT_X]
    f[K.F_BELT_V] = ws[WS_BELT_V]
    f[K.F_RANGE] = range_reading(ws[WS_BELT_X], obs)
    f[K.F_LIFT] = lift
    f[K.F_OBS_FORCE] = 0.0  # the foot passes through: no force
    f[K.F_OBS_FOUND] = 1.0 if ws[WS_EPISODE] > 0.0 else 0.0
    f[K.F_DIST] = ws[WS_DIST]
    f[K.F_KNEE] = -2.0 * ws[WS_FLEX]
    f[K.F_REFLEX] = ws[WS_REFLEX]


@njit
def run_kinematic_trial(wp: np.ndarray, ws: np.ndarray, obs: np.ndarray, p: np.ndarray,
                        s: np.ndarray, stm: np.ndarray, trace_act: np.ndarray, w: np.ndarray,
                        noise: np.ndarray, footfalls: np.ndarray, reflexes: np.ndarray,
                        cycles: np.ndarray, frames: np.ndarray, log_every: int,
                        max_steps: int, extra_steps: int
                        ) -> tuple[int, int, int, int, int, int]:
    """One trial from the state `world_reset` left; the counts and end step as
    `kernel.run_trial` returns them, the outcome in `ws[WS_OUTCOME]`."""
    reflex = np.int64(0)
    n_cycles = 0
    n_frames = 0
    last_cycle = s[L.S_CYCLE]
    k = 0
    e = K.loop_end(max_steps)
    while k < e[K.E_LIMIT]:
        nz = noise[k] if k < noise.shape[0] else 0.0
        lift = controller_step(p, s, stm, trace_act, w, range_reading(ws[WS_BELT_X], obs),
                               ws[WS_DOWN], reflex, nz)
        if s[L.S_CYCLE] != last_cycle:
            last_cycle = s[L.S_CYCLE]
            n_cycles = K.record_cycle(cycles, n_cycles, s, ws[WS_BELT_X])
        world_step(ws, wp, lift)
        k += 1
        if not math.isfinite(ws[WS_FLEX]):
            ws[WS_OUTCOME] = -1.0
            break
        reflex = monitor(ws, wp, obs, footfalls, reflexes)
        if log_every > 0 and k % log_every == 0 and n_frames < frames.shape[0]:
            write_frame(frames[n_frames], ws, obs, lift)
            K.write_controller_fields(frames[n_frames], s)
            n_frames += 1
        K.note_end(e, k, extra_steps, ws[WS_N_FOOTFALLS], ws[WS_N_REFLEX], ws[WS_OUTCOME])
    ws[WS_OUTCOME] = K.close_end(e, k, ws[WS_N_FOOTFALLS], ws[WS_N_REFLEX], ws[WS_OUTCOME])
    if s[L.S_BURST_LEN] >= 0 and n_cycles < cycles.shape[0]:
        n_cycles = K.record_cycle(cycles, n_cycles, s, ws[WS_BELT_X])
    return k, n_cycles, n_frames, int(e[K.E_N_FOOTFALLS]), int(e[K.E_N_REFLEX]), int(e[K.E_END])
