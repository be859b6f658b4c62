"""One compiled call that steps every leg of a `SteppingVectorEnv` through its action.

Each leg's MjData arrays are read through their addresses (`native.f64_pointer`), so the
legs' own MuJoCo buffers are used in place, and the per-leg work is the single environment's
own compiled span (`episode.control_step` for Lift, `bl_span.bl_span` for Delta bl): the
vector env adds no physics, bookkeeping or reward of its own. What it saves is the Python
of N `step()` calls: argument unboxing, info dicts and the divergence check, about 50 us a
call here against 10 us per physics step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import carray

from elegant_mj.controllers import layout as L
from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.layout import numbered
from elegant_mj.env.bl_span import bl_span
from elegant_mj.env.dm_task import observe
from elegant_mj.env.episode import control_step
from elegant_mj.sim import sensing as S
from elegant_mj.sim.native import f64_pointer, i32_pointer


class PtrSlots(NamedTuple):
    """Columns of the per-leg address table."""

    m: int
    d: int
    sd: int
    ctrl: int
    act_dot: int
    act: int
    qpos: int
    qvel: int
    warn: int


PTR = numbered(PtrSlots)
N_PTR = len(PTR)


class SizeSlots(NamedTuple):
    """Sizes shared by the legs (one model)."""

    sensor: int
    nu: int
    na: int
    nq: int
    nv: int
    nwarn: int


SIZE = numbered(SizeSlots)


@njit
def unstable(ptr: np.ndarray, sizes: np.ndarray, warn_ids: np.ndarray) -> bool:
    """`LegPhysics.diverged()` in compiled code: an instability warning was counted, or the
    state is not finite. MjData's warning counters are (lastinfo, number) int32 pairs."""
    warn = carray(i32_pointer(ptr[PTR.warn]), (2 * sizes[SIZE.nwarn],))
    for w in warn_ids:
        if warn[2 * w] > 0:
            return True
    qpos = carray(f64_pointer(ptr[PTR.qpos]), (sizes[SIZE.nq],))
    qvel = carray(f64_pointer(ptr[PTR.qvel]), (sizes[SIZE.nv],))
    for x in qpos:
        if not np.isfinite(x):
            return True
    for x in qvel:
        if not np.isfinite(x):
            return True
    return False


@njit
def lift_vector_step(step_fn: int, ptrs: np.ndarray, sizes: np.ndarray, idx: np.ndarray,
                     tp: np.ndarray, ts: np.ndarray, ff: np.ndarray, rf: np.ndarray,
                     es: np.ndarray, rw: np.ndarray, terms: np.ndarray, lifts: np.ndarray,
                     n_sub: int, muscle: int, belt: int, warn_ids: np.ndarray,
                     events: np.ndarray, steps: np.ndarray, bad: np.ndarray,
                     obs: np.ndarray) -> None:
    """Every leg: `n_sub` physics steps at its Lift (Stepping-v0), then its observation."""
    for i in range(ptrs.shape[0]):
        p = ptrs[i]
        sd = carray(f64_pointer(p[PTR.sd]), (sizes[SIZE.sensor],))
        ctrl = carray(f64_pointer(p[PTR.ctrl]), (sizes[SIZE.nu],))
        act_dot = carray(f64_pointer(p[PTR.act_dot]), (sizes[SIZE.na],))
        act = carray(f64_pointer(p[PTR.act]), (sizes[SIZE.na],))
        terms[i, :] = 0.0
        s0 = ts[i, S.MONITOR.step]
        events[i] = control_step(step_fn, p[PTR.m], p[PTR.d], sd, ctrl, act_dot, idx, tp[i],
                                 ts[i], ff[i], rf[i], es[i], rw, terms[i], lifts[i], n_sub,
                                 muscle, belt)
        steps[i] = ts[i, S.MONITOR.step] - s0
        bad[i] = unstable(p, sizes, warn_ids)
        observe(sd, act, idx, ts[i], obs[i])


@njit
def bl_vector_step(step_fn: int, ptrs: np.ndarray, sizes: np.ndarray, idx: np.ndarray,
                   tp: np.ndarray, ts: np.ndarray, ff: np.ndarray, rf: np.ndarray,
                   es: np.ndarray, rw: np.ndarray, terms: np.ndarray, prm: np.ndarray,
                   s: np.ndarray, stm: np.ndarray, trace: np.ndarray, w: np.ndarray,
                   noise: np.ndarray, sense: np.ndarray, dbls: np.ndarray, n_max: int,
                   until_touchdown: bool, muscle: int, belt: int, warn_ids: np.ndarray,
                   events: np.ndarray, steps: np.ndarray, bad: np.ndarray,
                   obs: np.ndarray) -> None:
    """Every leg: one action's span at its Delta bl (SteppingBL-v0), then its observation
    (STM, range, phase)."""
    n = stm.shape[1]
    for i in range(ptrs.shape[0]):
        p = ptrs[i]
        sd = carray(f64_pointer(p[PTR.sd]), (sizes[SIZE.sensor],))
        ctrl = carray(f64_pointer(p[PTR.ctrl]), (sizes[SIZE.nu],))
        act_dot = carray(f64_pointer(p[PTR.act_dot]), (sizes[SIZE.na],))
        terms[i, :] = 0.0
        s0 = ts[i, S.MONITOR.step]
        events[i] = bl_span(step_fn, p[PTR.m], p[PTR.d], sd, ctrl, act_dot, idx, tp[i], ts[i],
                            ff[i], rf[i], es[i], rw, terms[i], prm, s[i], stm[i], trace[i],
                            w[i], noise[i], sense[i], dbls[i], n_max, until_touchdown,
                            muscle, belt, w[i], False)
        steps[i] = ts[i, S.MONITOR.step] - s0
        bad[i] = unstable(p, sizes, warn_ids)
        obs[i, :n] = stm[i]
        obs[i, n] = sd[idx[S.SENSOR.range]]
        obs[i, n + 1] = s[i, L.STATE.phi]
