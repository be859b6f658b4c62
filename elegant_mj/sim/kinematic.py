"""The paper's own world (MODEL.md §8), compiled: a kinematic leg whose foot passes through the
obstacle, stepped by Euler at the paper's dt, driven by the same `controller_step` as the leg.

Per Euler step, in the order of the physical loop (`kernel.run_trial`):
  1. the controller reads range, stance and the last step's reflex event and returns Lift;
  2. the muscle of eq. 1, Flex <- Flex + dt/tau_FLEX (Lift - Flex), and q = Flex;
  3. the ground: the obstacles move toward the foot at the belt speed if the foot was up;
  4. `monitor` infers reflexes, touchdowns and the end of the trial from the geometry.
Lengths are in metres (u times `model.unit_length`), so that the controller, the frames and the
calibration read the same units as in the physical world. The frames use the physical loop's
layout (`kernel.FRAME`), and obstacles sit where the physical model puts its boxes in the belt
frame: the near face is `belt_x + near_local` ahead of the foot.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from elegant_mj.controllers import layout as L
from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.layout import REFLEX, numbered
from elegant_mj.controllers.stepper import ControllerArrays, controller_step
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S


class WorldParamSlots(NamedTuple):
    """World parameters wp."""

    dt: int
    tau_flex: int
    hip_m: int
    """A, the hip height (two links of A/2), m."""
    speed_m: int
    """Ground speed toward the foot while the foot is up, m/s."""
    ground_tol_m: int
    """The foot is down when its height is at most this, m (`world.ground_tolerance`)."""
    stride_m: int
    period: int
    timeout_s: int


WORLD_PARAM = numbered(WorldParamSlots)
N_WP = len(WORLD_PARAM)


class BoxSlots(NamedTuple):
    """Obstacle rows: belt-frame near face, far face, height, m."""

    near: int
    far: int
    height: int


BOX = numbered(BoxSlots)
N_O = len(BOX)


class WorldSlots(NamedTuple):
    """World state ws: the leg and the ground. The clock, stance, counts and outcome are the
    monitor's (`sensing.MONITOR`), in a `ts` array as in the physical world."""

    flex: int
    dflex: int
    h: int
    belt_x: int
    belt_v: int
    episode: int
    """1 + the index of the obstacle the foot point is inside, 0 outside every one."""


WORLD = numbered(WorldSlots)
N_WS = len(WORLD)


class KinematicLeg(NamedTuple):
    """What the kinematic loop steps (`run_kinematic_trial`), as `kernel.Leg` for the leg."""

    wp: np.ndarray
    """The world's parameters (`WORLD_PARAM`)."""
    ws: np.ndarray
    """The world's state (`WORLD`)."""
    obs: np.ndarray
    """Obstacle rows (`BOX`)."""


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
        if belt_x + obs[j, BOX.near] <= 0.0 <= belt_x + obs[j, BOX.far] and 0.0 <= h \
                <= obs[j, BOX.height]:
            return j
    return -1


@njit
def range_reading(belt_x: float, obs: np.ndarray) -> float:
    """Distance from the foot to the nearest near face still ahead, m; -1 once every one is
    passed: the physical rangefinder's "nothing in sight" (MuJoCo's rangefinder reads -1)."""
    best = -1.0
    for j in range(obs.shape[0]):
        d = belt_x + obs[j, BOX.near]
        if d >= 0.0 and (best < 0.0 or d < best):
            best = d
    return best


@njit
def world_reset(ws: np.ndarray, ts: np.ndarray, wp: np.ndarray, obs: np.ndarray,
                belt_x: float) -> None:
    """Start of a trial: foot down (Flex = 0), the belt at `belt_x`, the monitor's state
    cleared with the stance and distance of the start."""
    ws[:] = 0.0
    ts[:] = 0.0
    ws[WORLD.belt_x] = belt_x
    ts[S.MONITOR.down] = is_down(0.0, wp[WORLD_PARAM.ground_tol_m])
    near = obs[0, BOX.near] if obs.shape[0] > 0 else 0.0
    ts[S.MONITOR.dist] = (belt_x + near) / wp[WORLD_PARAM.stride_m]


@njit(inline="always")
def world_step(ws: np.ndarray, wp: np.ndarray, lift: float, down: float) -> None:
    """One Euler step of the muscle (eq. 1) and the ground (dx/dt = speed F, F = foot up);
    `down` is the stance of the step before (`ts[MONITOR.down]`)."""
    dt = wp[WORLD_PARAM.dt]
    flex = ws[WORLD.flex]
    new = flex + dt / wp[WORLD_PARAM.tau_flex] * (lift - flex)
    ws[WORLD.dflex] = (new - flex) / dt
    ws[WORLD.flex] = new
    # The ground moves while the foot was up during this step (the belt gate of the physical
    # loop also reads the stance of the step before).
    v = 0.0 if down > 0.0 else wp[WORLD_PARAM.speed_m]
    ws[WORLD.belt_v] = -v
    ws[WORLD.belt_x] -= v * dt
    ws[WORLD.h] = foot_height(new, wp[WORLD_PARAM.hip_m])


@njit(inline="always")
def monitor(ws: np.ndarray, ts: np.ndarray, wp: np.ndarray, obs: np.ndarray,
            footfalls: np.ndarray, reflexes: np.ndarray) -> int:
    """Bookkeeping after one step into `ts` (`sensing.MONITOR`), as `sensing.monitor_step`
    does for the leg; returns this step's reflex event (0, pp or pe).

    A contact episode is the foot point inside an obstacle's rectangle; at its onset the
    reflex is pp if the leg is flexing (dFlex/dt > 0), pe otherwise: one event per episode.
    Touchdowns, clearing (past the last far face) and the timeout are `sensing.note_footing`'s,
    measured from the first near face.
    """
    dt = wp[WORLD_PARAM.dt]
    t = ts[S.MONITOR.t] + dt
    ts[S.MONITOR.t] = t
    ts[S.MONITOR.step] += 1.0
    h = ws[WORLD.h]
    bx = ws[WORLD.belt_x]
    j = inside(bx, h, obs)
    reflex = REFLEX.none
    if j >= 0 and ws[WORLD.episode] != j + 1:
        reflex = REFLEX.pp if ws[WORLD.dflex] > 0.0 else REFLEX.pe
        ts[S.MONITOR.n_reflex] = S.record_reflex(reflexes, int(ts[S.MONITOR.n_reflex]), reflex,
                                                 t, wp[WORLD_PARAM.period], j)
    ws[WORLD.episode] = j + 1
    ts[S.MONITOR.reflex] = reflex

    n_obs = obs.shape[0]
    near = obs[0, BOX.near] if n_obs > 0 else 0.0
    S.note_footing(ts, footfalls, is_down(h, wp[WORLD_PARAM.ground_tol_m]),
                   (bx + near) / wp[WORLD_PARAM.stride_m],
                   n_obs > 0 and bx + obs[n_obs - 1, BOX.far] < 0.0,
                   wp[WORLD_PARAM.timeout_s], dt)
    return reflex


@njit
def write_frame(f: np.ndarray, ws: np.ndarray, ts: np.ndarray, obs: np.ndarray,
                lift: float) -> None:
    """One logged frame's world fields, in the physical loop's layout (`kernel.FRAME`)."""
    f[K.FRAME.time] = ts[S.MONITOR.t]
    f[K.FRAME.q] = ws[WORLD.flex]
    f[K.FRAME.qdot] = ws[WORLD.dflex]
    f[K.FRAME.flex] = ws[WORLD.flex]
    f[K.FRAME.foot_z] = ws[WORLD.h]
    f[K.FRAME.down] = ts[S.MONITOR.down]
    f[K.FRAME.belt_x] = ws[WORLD.belt_x]
    f[K.FRAME.belt_v] = ws[WORLD.belt_v]
    f[K.FRAME.range] = range_reading(ws[WORLD.belt_x], obs)
    f[K.FRAME.lift] = lift
    f[K.FRAME.obs_force] = 0.0  # the foot passes through: no force
    f[K.FRAME.obs_found] = 1.0 if ws[WORLD.episode] > 0.0 else 0.0
    f[K.FRAME.dist] = ts[S.MONITOR.dist]
    f[K.FRAME.knee] = -2.0 * ws[WORLD.flex]
    f[K.FRAME.reflex] = ts[S.MONITOR.reflex]


@njit
def run_kinematic_trial(leg: KinematicLeg, ts: np.ndarray, ctl: ControllerArrays,
                        buf: K.Buffers, lim: K.Limits) -> tuple[int, int, int, int, int, int]:
    """One trial from the state `world_reset` left, as `kernel.run_trial` runs the leg: the
    counts and end step it returns, the outcome in `ts[MONITOR.outcome]`."""
    wp, ws, obs = leg
    p, s, stm, trace, w, noise = ctl
    footfalls, reflexes, cycles, frames = buf
    log_every, max_steps, extra_steps = lim
    reflex = np.int64(0)
    n_cycles = 0
    n_frames = 0
    last_cycle = s[L.STATE.cycle]
    k = 0
    e = K.loop_end(max_steps)
    while k < e[K.END.limit]:
        nz = noise[k] if k < noise.shape[0] else 0.0
        lift = controller_step(p, s, stm, trace, w, range_reading(ws[WORLD.belt_x], obs),
                               ts[S.MONITOR.down], reflex, nz)
        if s[L.STATE.cycle] != last_cycle:
            last_cycle = s[L.STATE.cycle]
            n_cycles = K.record_cycle(cycles, n_cycles, s, ws[WORLD.belt_x])
        world_step(ws, wp, lift, ts[S.MONITOR.down])
        k += 1
        if not math.isfinite(ws[WORLD.flex]):
            ts[S.MONITOR.outcome] = -1.0
            break
        reflex = monitor(ws, ts, wp, obs, footfalls, reflexes)
        if log_every > 0 and k % log_every == 0 and n_frames < frames.shape[0]:
            write_frame(frames[n_frames], ws, ts, obs, lift)
            K.write_controller_fields(frames[n_frames], s)
            n_frames += 1
        K.note_end(e, k, extra_steps, ts)
    K.close_end(e, k, ts)
    if s[L.STATE.burst_len] >= 0 and n_cycles < cycles.shape[0]:
        n_cycles = K.record_cycle(cycles, n_cycles, s, ws[WORLD.belt_x])
    return K.counts(e, k, n_cycles, n_frames)
