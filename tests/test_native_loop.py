"""The compiled loop steps MuJoCo exactly as a Python loop over `mujoco.mj_step` does."""

from __future__ import annotations

import os
import subprocess
import sys

import mujoco
import numpy as np

from elegant_mj.controllers._jit import cache_dir, hash_sources, sources_hash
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
        down = S.foot_down(d.sensordata, ph.idx, ph.tp[S.TRIAL_PARAM.top_nz])
        assert down == ts[S.MONITOR.down]  # what the loop reads instead of sensing again
        lift = controller_step(st.p, st.s, st.stm, st.act_trace, st.w,
                               d.sensordata[ph.idx[S.SENSOR.range]], down, reflex, 0.0)
        d.ctrl[ph.muscle_id] = lift
        d.ctrl[ph.belt_id] = S.belt_command(down, ph.tp)
        mujoco.mj_step(m, d)
        steps += 1
        reflex = S.monitor_step(d.sensordata, d.act_dot, ph.idx, ph.tp, ts, ff, rf)
        if ts[S.MONITOR.outcome] != 0:
            break
    assert steps == res.physics_steps
    assert np.array_equal(d.qpos, q_compiled)
    assert np.array_equal(st.w, w_compiled)
    assert list(ff[: int(ts[S.MONITOR.n_footfalls])]) == res.footfalls


def test_walking_on_after_the_end_keeps_the_trial_record(cfg, params):
    """`extra_steps` (for Fig. 4) adds frames after the end and changes nothing of the record."""
    plain = TrialRunner(cfg, params, log_every=10).run(6.6)
    longer = TrialRunner(cfg, params, log_every=10).run(6.6, extra_steps=1500)
    assert plain.record(1) == {**longer.record(1), "bl": plain.bl, "dbl": plain.dbl}
    assert longer.frames is not None and plain.frames is not None
    assert len(longer.frames) == len(plain.frames) + 150
    assert np.array_equal(longer.frames[: len(plain.frames)], plain.frames)


_PROBE = """
from elegant_mj.config import Config
from elegant_mj.sim import kernel as K
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.trial import TrialRunner
cfg = Config()
TrialRunner(cfg, params_for(cfg, calibrate(cfg))).run(6.5, max_steps=5)
print(sum(K.run_trial.stats.cache_hits.values()), sum(K.run_trial.stats.cache_misses.values()))
"""


def test_a_fresh_process_loads_the_compiled_loop_from_the_cache(cfg, params):
    """The loop takes MuJoCo's address as an argument, so numba can cache it: a new process
    (a pool or Dask worker) loads it from disk instead of compiling it for seconds."""
    TrialRunner(cfg, params).run(6.5, max_steps=5)  # compiled (and saved) here if not cached
    r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                       timeout=300, env=dict(os.environ))
    assert r.returncode == 0, r.stderr
    hits, misses = map(int, r.stdout.split())
    assert (hits, misses) == (1, 0), r.stderr


def test_the_cache_directory_changes_with_any_jitted_source(tmp_path):
    """A compiled function inlines jitted functions and constants of other files, which
    numba's own per-file check misses: the cache is keyed by all of those files."""
    a, b = tmp_path / "controllers", tmp_path / "sim"
    a.mkdir()
    b.mkdir()
    (a / "stepper.py").write_text("x = 1\n")
    (b / "kernel.py").write_text("y = 2\n")
    before = hash_sources([a, b])
    (a / "stepper.py").write_text("x = 3\n")  # a callee changes, the caller's file does not
    assert hash_sources([a, b]) != before
    (a / "stepper.py").write_text("x = 1\n")
    assert hash_sources([a, b]) == before
    assert cache_dir().name.endswith(sources_hash())


def test_per_step_helpers_are_inlined_into_the_kinematic_loop():
    """The kinematic loop's per-step helpers (world_step, monitor and their note_footing,
    note_end) are inlined (`njit(inline="always")`): left as calls, each passing its arrays
    field by field, they cost ~20 % of a step (9a57996). A helper that is a call again shows
    in the loop's LLVM IR as a call to its mangled name."""
    import re

    from numba import njit

    from elegant_mj.config import Config
    from elegant_mj.sim import kernel as K
    from elegant_mj.sim import kinematic as KW
    from elegant_mj.sim.calibration import calibrate, params_for
    from elegant_mj.sim.world import make_runner

    cfg = Config()
    cfg.world.kind = "kinematic"
    runner = make_runner(cfg, params_for(cfg, calibrate(cfg)))
    runner._start(6.3)
    loop = njit(KW.run_kinematic_trial.py_func)  # uncached, so that its IR can be read
    loop(KW.KinematicLeg(runner._wp, runner.ws, runner.physics.obs), runner._ts,
         runner.stepper.arrays, K.Buffers(runner._footfalls, runner._reflexes,
                                          runner._cycles, runner._frames),
         K.Limits(0, 10, 0))
    ir = "\n".join(loop.inspect_llvm().values())
    calls = re.findall(r"call [^\n]*@\"?_ZN\w*?(\d+)(world_step|monitor|note_footing|note_end)B",
                       ir)
    assert calls == []
    assert re.search(r"call [^\n]*@\"?_ZN\w*controller_stepB", ir)  # the pattern finds calls
