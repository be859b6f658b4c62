"""The closed loop of one trial, compiled: sense, act, gate the belt, step the physics.

Per physics step, in this order (the dm_control task follows the same order):
  1. the controller reads range, stance and the last step's reflex event and returns Lift;
  2. the muscle control is set to Lift and the belt to its gated speed;
  3. `mj_step`;
  4. `monitor_step` detects reflexes, touchdowns and the end of the trial.
Nothing is skipped between physics steps: the controller runs every step with dt = timestep.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from elegant_mj.controllers import layout as L
from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.layout import numbered
from elegant_mj.controllers.stepper import controller_step
from elegant_mj.sim import sensing as S
from elegant_mj.sim.native import call_model_data


class FrameSlots(NamedTuple):
    """Fields of one logged frame (every `log_every` physics steps)."""

    time: int
    q: int
    qdot: int
    flex: int
    foot_z: int
    down: int
    belt_x: int
    belt_v: int
    range: int
    lift: int
    phase: int
    bl: int
    dbl: int
    cell: int
    lift_reflex: int
    obs_force: int
    obs_found: int
    dist: int
    pp: int
    knee: int
    reflex: int


FRAME = numbered(FrameSlots)
N_FIELDS = len(FRAME)


class CycleSlots(NamedTuple):
    """Per-cycle record: the burst length that cycle used, Delta bl at its burst end, belt x at
    the cycle's end."""

    bl: int
    dbl: int
    belt_x: int


CYCLE = numbered(CycleSlots)
N_CYCLE_FIELDS = len(CYCLE)


class EndSlots(NamedTuple):
    """Where a trial's loop ended (`loop_end`), shared by both worlds' loops."""

    step: int
    """Step at which the outcome left "running" (-1 before)."""
    limit: int
    """Steps to run: max_steps, then the end plus the steps walked on after it."""
    n_footfalls: int
    n_reflex: int
    outcome: int


END = numbered(EndSlots)
N_E = len(END)


@njit
def loop_end(max_steps: int) -> np.ndarray:
    e = np.zeros(N_E)
    e[END.step] = -1.0
    e[END.limit] = max_steps
    return e


@njit
def note_end(e: np.ndarray, k: int, extra_steps: int, n_ff: float, n_rf: float,
             outcome: float) -> None:
    """After step k: when the outcome first leaves "running", keep the counts and outcome
    of the end, and walk on `extra_steps` more (for figures of what follows)."""
    if e[END.step] < 0 and outcome != S.OUTCOME.running:
        e[END.step] = k
        e[END.limit] = k + extra_steps
        e[END.n_footfalls] = n_ff
        e[END.n_reflex] = n_rf
        e[END.outcome] = outcome


@njit
def close_end(e: np.ndarray, k: int, n_ff: float, n_rf: float, outcome: float) -> float:
    """After the loop: the end is step k if the trial never ended (max_steps, or a non-finite
    state); returns the trial's outcome (a divergence after the end still counts)."""
    if e[END.step] < 0:
        note_end(e, k, 0, n_ff, n_rf, outcome)
        e[END.step] = k
    return e[END.outcome] if outcome >= 0.0 else outcome


@njit
def record_cycle(cycles: np.ndarray, n: int, s: np.ndarray, belt_x: float) -> int:
    """Cycle n's row, if there is room: its burst length (bl while its burst is still on),
    Delta bl at the burst's end and the belt position; returns n + 1."""
    if n < cycles.shape[0]:
        cycles[n, CYCLE.bl] = s[L.STATE.burst_len] if s[L.STATE.burst_len] >= 0 else s[L.STATE.bl]
        cycles[n, CYCLE.dbl] = s[L.STATE.burst_dbl]
        cycles[n, CYCLE.belt_x] = belt_x
    return n + 1


@njit
def write_frame(f: np.ndarray, sd: np.ndarray, act: np.ndarray, qpos: np.ndarray,
                idx: np.ndarray, ts: np.ndarray, knee_adr: int, lift: float) -> None:
    """One logged frame's physics and monitor fields, after a physics step and `monitor_step`.
    The batch loop and the dm_control rollout recorder both write frames with it."""
    f[FRAME.time] = ts[S.MONITOR.t]
    f[FRAME.q] = sd[idx[S.SENSOR.q]]
    f[FRAME.qdot] = sd[idx[S.SENSOR.qdot]]
    f[FRAME.flex] = act[0]
    f[FRAME.foot_z] = sd[idx[S.SENSOR.foot_z]]
    f[FRAME.down] = ts[S.MONITOR.down]
    f[FRAME.belt_x] = sd[idx[S.SENSOR.belt_x]]
    f[FRAME.belt_v] = sd[idx[S.SENSOR.belt_v]]
    f[FRAME.range] = sd[idx[S.SENSOR.range]]
    f[FRAME.lift] = lift
    f[FRAME.obs_force] = ts[S.MONITOR.obs_force]
    f[FRAME.obs_found] = ts[S.MONITOR.obs_found]
    f[FRAME.dist] = ts[S.MONITOR.dist]
    f[FRAME.knee] = qpos[knee_adr]
    f[FRAME.reflex] = ts[S.MONITOR.reflex]


@njit
def write_controller_fields(f: np.ndarray, s: np.ndarray) -> None:
    """The controller's fields of a frame, from its state vector (`ElegantStepper.s`)."""
    f[FRAME.phase] = s[L.STATE.phase]
    f[FRAME.bl] = s[L.STATE.bl]
    f[FRAME.dbl] = s[L.STATE.dbl]
    f[FRAME.cell] = s[L.STATE.cell]
    f[FRAME.lift_reflex] = s[L.STATE.lift_reflex]
    f[FRAME.pp] = s[L.STATE.pp_active]


@njit
def run_trial(step_fn: int, m_ptr: int, d_ptr: int, sd: np.ndarray, ctrl: np.ndarray,
              act_dot: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray,
              idx: np.ndarray, tp: np.ndarray, ts: np.ndarray, p: np.ndarray, s: np.ndarray,
              stm: np.ndarray, trace_act: np.ndarray, w: np.ndarray, noise: np.ndarray,
              footfalls: np.ndarray, reflexes: np.ndarray, cycles: np.ndarray,
              frames: np.ndarray, log_every: int, max_steps: int, muscle: int, belt: int,
              knee_adr: int, extra_steps: int) -> tuple[int, int, int, int, int, int]:
    """Run one trial from the current MuJoCo state; `step_fn` is `native.MJ_STEP`.

    Returns (steps, cycles, frames, footfalls, reflexes, steps_at_end): counts written, and the
    step at which the trial ended. With `extra_steps` > 0 the leg walks on that many steps after
    the trial's end (for figures of what follows); the counts of footfalls and reflexes, and
    the outcome, are those at the end. `ts[MONITOR.outcome]` holds the outcome; a non-finite state
    stops the loop with outcome -1.
    """
    S.monitor_reset(ts, sd, idx, tp)
    # int64, not the literal 0: numba would otherwise compile controller_step a second time,
    # for Literal[int](0), before unifying the loop's type (about 1 s of a cold start).
    reflex = np.int64(0)
    n_cycles = 0
    n_frames = 0
    last_cycle = s[L.STATE.cycle]
    k = 0
    e = loop_end(max_steps)
    while k < e[END.limit]:
        down = ts[S.MONITOR.down]
        nz = noise[k] if k < noise.shape[0] else 0.0
        lift = controller_step(p, s, stm, trace_act, w, sd[idx[S.SENSOR.range]], down, reflex, nz)
        if s[L.STATE.cycle] != last_cycle:
            last_cycle = s[L.STATE.cycle]
            n_cycles = record_cycle(cycles, n_cycles, s, sd[idx[S.SENSOR.belt_x]])
        ctrl[muscle] = lift
        ctrl[belt] = S.belt_command(down, tp)
        call_model_data(step_fn, m_ptr, d_ptr)
        k += 1
        if not (math.isfinite(qpos[0]) and math.isfinite(qvel[0]) and math.isfinite(qpos[2])):
            ts[S.MONITOR.outcome] = -1.0
            break
        reflex = S.monitor_step(sd, act_dot, idx, tp, ts, footfalls, reflexes)
        if log_every > 0 and k % log_every == 0 and n_frames < frames.shape[0]:
            write_frame(frames[n_frames], sd, act, qpos, idx, ts, knee_adr, lift)
            write_controller_fields(frames[n_frames], s)
            n_frames += 1
        note_end(e, k, extra_steps, ts[S.MONITOR.n_footfalls], ts[S.MONITOR.n_reflex],
                 ts[S.MONITOR.outcome])
    ts[S.MONITOR.outcome] = close_end(e, k, ts[S.MONITOR.n_footfalls], ts[S.MONITOR.n_reflex],
                                 ts[S.MONITOR.outcome])
    # The cycle in progress, if its burst has ended.
    if s[L.STATE.burst_len] >= 0 and n_cycles < cycles.shape[0]:
        n_cycles = record_cycle(cycles, n_cycles, s, sd[idx[S.SENSOR.belt_x]])
    return k, n_cycles, n_frames, int(e[END.n_footfalls]), int(e[END.n_reflex]), int(e[END.step])


@njit
def replay_controls(step_fn: int, m_ptr: int, d_ptr: int, ctrl: np.ndarray,
                    controls: np.ndarray) -> int:
    """Bare physics: step MuJoCo through a recorded control sequence, nothing else.

    The benchmark's reference: the same compiled harness and trajectory as the closed loop,
    without sensing, reflexes, controller or learning.
    """
    n = controls.shape[0]
    for k in range(n):
        for j in range(controls.shape[1]):
            ctrl[j] = controls[k, j]
        call_model_data(step_fn, m_ptr, d_ptr)
    return n
