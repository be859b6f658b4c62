"""The compiled loop steps MuJoCo exactly as a Python loop over `mujoco.mj_step` does."""

from __future__ import annotations

import mujoco
import numpy as np
from elegant_mj.controllers.stepper import controller_step

from elegant_mj.sim import sensing as S
from elegant_mj.sim.trial import TrialRunner


def test_compiled_loop_matches_python_loop_bit_for_bit(cfg, params):
    runner = TrialRunner(cfg, params)
    d0 = 6.3
    res = runner.run(d0)
    q_compiled = runner.physics.data.qpos.copy()
    w_compiled = runner.weights.copy()

    ref = TrialRunner(cfg, params)
    ph, st = ref.physics, ref.stepper
    ph.reset_trial(d0)
    st.reset()
    m, d = ph.model.ptr, ph.data.ptr
    ts = np.zeros(S.N_TS)
    ff = np.zeros(S.MAX_FOOTFALLS)
    rf = np.zeros((S.MAX_REFLEXES, 3))
    S.monitor_reset(ts, d.sensordata, ph.idx, ph.tp)
    reflex = 0
    steps = 0
    while True:
        down = S.foot_down(d.sensordata, ph.idx, ph.tp[S.TP_TOP_NZ])
        assert down == ts[S.TS_DOWN]  # what the loop reads instead of sensing again
        lift = controller_step(st.p, st.s, st.stm, st.act_trace, st.w,
                               d.sensordata[ph.idx[S.I_RANGE]], down, reflex, 0.0)
        d.ctrl[ph.muscle_id] = lift
        d.ctrl[ph.belt_id] = S.belt_command(down, ph.tp)
        mujoco.mj_step(m, d)
        steps += 1
        reflex = S.monitor_step(d.sensordata, d.act_dot, ph.idx, ph.tp, ts, ff, rf)
        if ts[S.TS_OUTCOME] != 0:
            break
    assert steps == res.physics_steps
    assert np.array_equal(d.qpos, q_compiled)
    assert np.array_equal(st.w, w_compiled)
    assert list(ff[: int(ts[S.TS_N_FOOTFALLS])]) == res.footfalls


def test_walking_on_after_the_end_keeps_the_trial_record(cfg, params):
    """`extra_steps` (for Fig. 4) adds frames after the end and changes nothing of the record."""
    plain = TrialRunner(cfg, params, log_every=10).run(6.6)
    longer = TrialRunner(cfg, params, log_every=10).run(6.6, extra_steps=1500)
    assert plain.record(1) == {**longer.record(1), "bl": plain.bl, "dbl": plain.dbl}
    assert longer.frames is not None and plain.frames is not None
    assert len(longer.frames) == len(plain.frames) + 150
    assert np.array_equal(longer.frames[: len(plain.frames)], plain.frames)
