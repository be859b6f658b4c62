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

import numpy as np

from elegant_mj.controllers import layout as L
from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.stepper import controller_step
from elegant_mj.sim import sensing as S
from elegant_mj.sim.native import call_model_data

# Fields of one logged frame (every `log_every` physics steps).
F_TIME = 0
F_Q = 1
F_QDOT = 2
F_FLEX = 3
F_FOOT_Z = 4
F_DOWN = 5
F_BELT_X = 6
F_BELT_V = 7
F_RANGE = 8
F_LIFT = 9
F_PHASE = 10
F_BL = 11
F_DBL = 12
F_CELL = 13
F_LIFT_REFLEX = 14
F_OBS_FORCE = 15
F_OBS_FOUND = 16
F_DIST = 17
F_PP = 18
F_KNEE = 19
F_REFLEX = 20
N_FIELDS = 21

# Per-cycle record: the burst length that cycle used, Delta bl at its burst end, belt x at the
# cycle's end.
C_BL = 0
C_DBL = 1
C_BELT_X = 2
N_CYCLE_FIELDS = 3

# Where a trial's loop ended (`loop_end`), shared by both worlds' loops.
E_END = 0
"""Step at which the outcome left "running" (-1 before)."""
E_LIMIT = 1
"""Steps to run: max_steps, then the end plus the steps walked on after it."""
E_N_FOOTFALLS = 2
E_N_REFLEX = 3
E_OUTCOME = 4
N_E = 5


@njit
def loop_end(max_steps: int) -> np.ndarray:
    e = np.zeros(N_E)
    e[E_END] = -1.0
    e[E_LIMIT] = max_steps
    return e


@njit
def note_end(e: np.ndarray, k: int, extra_steps: int, n_ff: float, n_rf: float,
             outcome: float) -> None:
    """After step k: when the outcome first leaves "running", keep the counts and outcome
    of the end, and walk on `extra_steps` more (for figures of what follows)."""
    if e[E_END] < 0 and outcome != S.OUTCOME_RUNNING:
        e[E_END] = k
        e[E_LIMIT] = k + extra_steps
        e[E_N_FOOTFALLS] = n_ff
        e[E_N_REFLEX] = n_rf
        e[E_OUTCOME] = outcome


@njit
def close_end(e: np.ndarray, k: int, n_ff: float, n_rf: float, outcome: float) -> float:
    """After the loop: the end is step k if the trial never ended (max_steps, or a non-finite
    state); returns the trial's outcome (a divergence after the end still counts)."""
    if e[E_END] < 0:
        note_end(e, k, 0, n_ff, n_rf, outcome)
        e[E_END] = k
    return e[E_OUTCOME] if outcome >= 0.0 else outcome


@njit
def record_cycle(cycles: np.ndarray, n: int, s: np.ndarray, belt_x: float) -> int:
    """Cycle n's row, if there is room: its burst length (bl while its burst is still on),
    Delta bl at the burst's end and the belt position; returns n + 1."""
    if n < cycles.shape[0]:
        cycles[n, C_BL] = s[L.S_BURST_LEN] if s[L.S_BURST_LEN] >= 0 else s[L.S_BL]
        cycles[n, C_DBL] = s[L.S_BURST_DBL]
        cycles[n, C_BELT_X] = belt_x
    return n + 1


@njit
def write_frame(f: np.ndarray, sd: np.ndarray, act: np.ndarray, qpos: np.ndarray,
                idx: np.ndarray, ts: np.ndarray, knee_adr: int, lift: float) -> None:
    """One logged frame's physics and monitor fields, after a physics step and `monitor_step`.
    The batch loop and the dm_control rollout recorder both write frames with it."""
    f[F_TIME] = ts[S.TS_T]
    f[F_Q] = sd[idx[S.I_Q]]
    f[F_QDOT] = sd[idx[S.I_QDOT]]
    f[F_FLEX] = act[0]
    f[F_FOOT_Z] = sd[idx[S.I_FOOT_Z]]
    f[F_DOWN] = ts[S.TS_DOWN]
    f[F_BELT_X] = sd[idx[S.I_BELT_X]]
    f[F_BELT_V] = sd[idx[S.I_BELT_V]]
    f[F_RANGE] = sd[idx[S.I_RANGE]]
    f[F_LIFT] = lift
    f[F_OBS_FORCE] = ts[S.TS_OBS_FORCE]
    f[F_OBS_FOUND] = ts[S.TS_OBS_FOUND]
    f[F_DIST] = ts[S.TS_DIST]
    f[F_KNEE] = qpos[knee_adr]
    f[F_REFLEX] = ts[S.TS_REFLEX]


@njit
def write_controller_fields(f: np.ndarray, s: np.ndarray) -> None:
    """The controller's fields of a frame, from its state vector (`ElegantStepper.s`)."""
    f[F_PHASE] = s[L.S_PHASE]
    f[F_BL] = s[L.S_BL]
    f[F_DBL] = s[L.S_DBL]
    f[F_CELL] = s[L.S_CELL]
    f[F_LIFT_REFLEX] = s[L.S_LIFT_REFLEX]
    f[F_PP] = s[L.S_PP_ACTIVE]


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
    the outcome, are those at the end. `ts[TS_OUTCOME]` holds the outcome; a non-finite state
    stops the loop with outcome -1.
    """
    S.monitor_reset(ts, sd, idx, tp)
    # int64, not the literal 0: numba would otherwise compile controller_step a second time,
    # for Literal[int](0), before unifying the loop's type (about 1 s of a cold start).
    reflex = np.int64(0)
    n_cycles = 0
    n_frames = 0
    last_cycle = s[L.S_CYCLE]
    k = 0
    e = loop_end(max_steps)
    while k < e[E_LIMIT]:
        down = ts[S.TS_DOWN]
        nz = noise[k] if k < noise.shape[0] else 0.0
        lift = controller_step(p, s, stm, trace_act, w, sd[idx[S.I_RANGE]], down, reflex, nz)
        if s[L.S_CYCLE] != last_cycle:
            last_cycle = s[L.S_CYCLE]
            n_cycles = record_cycle(cycles, n_cycles, s, sd[idx[S.I_BELT_X]])
        ctrl[muscle] = lift
        ctrl[belt] = S.belt_command(down, tp)
        call_model_data(step_fn, m_ptr, d_ptr)
        k += 1
        if not (math.isfinite(qpos[0]) and math.isfinite(qvel[0]) and math.isfinite(qpos[2])):
            ts[S.TS_OUTCOME] = -1.0
            break
        reflex = S.monitor_step(sd, act_dot, idx, tp, ts, footfalls, reflexes)
        if log_every > 0 and k % log_every == 0 and n_frames < frames.shape[0]:
            write_frame(frames[n_frames], sd, act, qpos, idx, ts, knee_adr, lift)
            write_controller_fields(frames[n_frames], s)
            n_frames += 1
        note_end(e, k, extra_steps, ts[S.TS_N_FOOTFALLS], ts[S.TS_N_REFLEX], ts[S.TS_OUTCOME])
    ts[S.TS_OUTCOME] = close_end(e, k, ts[S.TS_N_FOOTFALLS], ts[S.TS_N_REFLEX],
                                 ts[S.TS_OUTCOME])
    # The cycle in progress, if its burst has ended.
    if s[L.S_BURST_LEN] >= 0 and n_cycles < cycles.shape[0]:
        n_cycles = record_cycle(cycles, n_cycles, s, sd[idx[S.I_BELT_X]])
    return k, n_cycles, n_frames, int(e[E_N_FOOTFALLS]), int(e[E_N_REFLEX]), int(e[E_END])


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
