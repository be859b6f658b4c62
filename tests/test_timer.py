"""MuJoCo's profiling timer (the clock mujoco's bindings install as `mjcb_time`) is off
while the leg runs: it cost a fifth of every step and changes no number of the physics."""

from __future__ import annotations

import json

import mujoco

from elegant_mj.sim import native
from elegant_mj.sim.trial import TrialRunner, d0_for_trial


def _records(runner: TrialRunner) -> list[str]:
    return [json.dumps(runner.run(d0_for_trial(runner.cfg, 2, i)).record(i + 1))
            for i in range(3)]


STEP = int(mujoco.mjtTimer.mjTIMER_STEP)


def test_trials_do_not_depend_on_the_timer(cfg, params):
    off = _records(TrialRunner(cfg, params, seed=2))
    assert not native.profiling_timer_on()  # building the runner turned it off
    r = TrialRunner(cfg, params, seed=2)
    native.profiling_timer(True)
    try:
        on = _records(r)
        assert r.physics.data.ptr.timer[STEP].number > 0  # these steps were timed
    finally:
        native.profiling_timer(False)
    assert on == off


def test_the_timer_counts_when_on_and_not_when_off(cfg, params):
    r = TrialRunner(cfg, params, seed=2)
    d = r.physics.data.ptr
    mujoco.mj_resetData(r.physics.model.ptr, d)
    mujoco.mj_step(r.physics.model.ptr, d, 5)
    assert d.timer[STEP].duration == 0.0
    try:
        native.profiling_timer(True)
        mujoco.mj_step(r.physics.model.ptr, d, 5)
        assert d.timer[STEP].duration > 0.0
    finally:
        native.profiling_timer(False)


def test_a_users_timer_is_left_alone(cfg, params):
    calls = []

    def clock() -> float:
        calls.append(1)
        return float(len(calls))

    mujoco.set_mjcb_time(clock)
    try:
        r = TrialRunner(cfg, params, seed=2)
        assert native.profiling_timer_on()
        mujoco.mj_step(r.physics.model.ptr, r.physics.data.ptr, 1)
        assert calls
    finally:
        mujoco.set_mjcb_time(None)
        native.profiling_timer(False)
