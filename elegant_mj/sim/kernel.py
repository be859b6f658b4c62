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
from elegant_mj.controllers.stepper import ControllerArrays, controller_step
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


class Leg(NamedTuple):
    """What the physical loop steps (`run_trial`): MuJoCo's model and data, by address and by
    the MjData arrays it reads and writes, and `LegPhysics`' index maps (`LegPhysics.leg()`)."""

    step_fn: int
    """`native.MJ_STEP`."""
    m_ptr: int
    d_ptr: int
    sd: np.ndarray
    ctrl: np.ndarray
    act_dot: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    idx: np.ndarray
    """Sensor addresses (`sensing.SENSOR`)."""
    tp: np.ndarray
    """Trial parameters (`sensing.TRIAL_PARAM`)."""
    muscle: int
    belt: int
    knee_adr: int


class Buffers(NamedTuple):
    """What a trial's loop records, in either world: touchdown distances (S), reflex rows
    (kind, t, cycle and, with a 4th column, the obstacle), cycle rows (`CYCLE`) and frames
    (`FRAME`)."""

    footfalls: np.ndarray
    reflexes: np.ndarray
    cycles: np.ndarray
    frames: np.ndarray


class Limits(NamedTuple):
    """How long a trial's loop runs and what it logs, in either world."""

    log_every: int
    """A frame every this many steps; 0 logs none."""
    max_steps: int
    extra_steps: int
    """Steps walked on after the trial's end (for figures of what follows)."""


class Counts(NamedTuple):
    """What a trial's loop returns, in either world, as a plain tuple: the runner makes it a
    `Counts` (`Counts(*run_trial(...))`). Not returned as a NamedTuple by the compiled code,
    whose boxing would call the tuple class's Python `__new__` with the GIL back: a pending
    signal's handler runs there, raises, and numba, which does not check for that, crashes
    (SIGSEGV on Ctrl-C mid-trial, tests/test_bad_input.py)."""

    steps: int
    """Steps run (the end plus `extra_steps`, at most `max_steps`)."""
    cycles: int
    frames: int
    footfalls: int
    """Touchdowns, and below reflexes, counted at the trial's end."""
    reflexes: int
    end: int
    """The step at which the trial ended."""


@njit
def loop_end(max_steps: int) -> np.ndarray:
    e = np.zeros(N_E)
    e[END.step] = -1.0
    e[END.limit] = max_steps
    return e


@njit(inline="always")
def note_end(e: np.ndarray, k: int, extra_steps: int, ts: np.ndarray) -> None:
    """After step k: when the monitor's outcome (`ts`, `sensing.MONITOR`) first leaves
    "running", keep the counts and outcome of the end, and walk on `extra_steps` more."""
    outcome = ts[S.MONITOR.outcome]
    if e[END.step] < 0 and outcome != S.OUTCOME.running:
        e[END.step] = k
        e[END.limit] = k + extra_steps
        e[END.n_footfalls] = ts[S.MONITOR.n_footfalls]
        e[END.n_reflex] = ts[S.MONITOR.n_reflex]
        e[END.outcome] = outcome


@njit
def close_end(e: np.ndarray, k: int, ts: np.ndarray) -> None:
    """After the loop: the end is step k if the trial never ended (max_steps, or a non-finite
    state); `ts` gets the trial's outcome (a divergence after the end still counts)."""
    if e[END.step] < 0:
        note_end(e, k, 0, ts)
        e[END.step] = k
    if ts[S.MONITOR.outcome] >= 0.0:
        ts[S.MONITOR.outcome] = e[END.outcome]


@njit
def counts(e: np.ndarray, k: int, n_cycles: int, n_frames: int
           ) -> tuple[int, int, int, int, int, int]:
    """The loop's `Counts`, as a plain tuple."""
    return (k, n_cycles, n_frames, int(e[END.n_footfalls]), int(e[END.n_reflex]),
            int(e[END.step]))


@njit
def record_cycle(cycles: np.ndarray, n: int, s: np.ndarray, belt_x: float) -> int:
    """Cycle n's row, if there is room: its burst length (bl while its burst is still on),
    Delta bl at the burst's end and the belt position; returns n + 1."""
    if n < cycles.shape[0]:
        burst = s[L.STATE.burst_len]
        cycles[n, CYCLE.bl] = burst if burst >= 0 else s[L.STATE.bl]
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
def run_trial(leg: Leg, ts: np.ndarray, ctl: ControllerArrays, buf: Buffers,
              lim: Limits) -> tuple[int, int, int, int, int, int]:
    """Run one trial from the current MuJoCo state, the monitor's state in `ts`.

    Returns the counts written and the step at which the trial ended (`Counts`'s). With
    `lim.extra_steps` > 0 the leg walks on that many steps after the trial's end (for figures
    of what follows); the counts of footfalls and reflexes, and the outcome, are those at the
    end. `ts[MONITOR.outcome]` holds the outcome; a non-finite state stops the loop with
    outcome -1.
    """
    step_fn, m_ptr, d_ptr, sd, ctrl, act_dot, qpos, qvel, act, idx, tp, muscle, belt, knee = leg
    p, s, stm, trace, w, noise = ctl
    cycles, frames = buf.cycles, buf.frames
    S.monitor_reset(ts, sd, idx, tp)
    # int64, not the literal 0: numba would otherwise compile controller_step a second time,
    # for Literal[int](0), before unifying the loop's type (about 1 s of a cold start).
    reflex = np.int64(0)
    n_cycles = 0
    n_frames = 0
    last_cycle = s[L.STATE.cycle]
    k = 0
    e = loop_end(lim.max_steps)
    while k < e[END.limit]:
        down = ts[S.MONITOR.down]
        nz = noise[k] if k < noise.shape[0] else 0.0
        lift = controller_step(p, s, stm, trace, w, sd[idx[S.SENSOR.range]], down, reflex, nz)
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
        reflex = S.monitor_step(sd, act_dot, idx, tp, ts, buf.footfalls, buf.reflexes)
        if lim.log_every > 0 and k % lim.log_every == 0 and n_frames < frames.shape[0]:
            write_frame(frames[n_frames], sd, act, qpos, idx, ts, knee, lift)
            write_controller_fields(frames[n_frames], s)
            n_frames += 1
        note_end(e, k, lim.extra_steps, ts)
    close_end(e, k, ts)
    # The cycle in progress, if its burst has ended.
    if s[L.STATE.burst_len] >= 0 and n_cycles < cycles.shape[0]:
        n_cycles = record_cycle(cycles, n_cycles, s, sd[idx[S.SENSOR.belt_x]])
    return counts(e, k, n_cycles, n_frames)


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
