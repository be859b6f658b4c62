"""The compiled closed loop, made ready in this process before anything runs it (every
`TrialRunner` calls `prepare_loop`; `reproduce` calls it itself before forking its workers).

With a warm numba cache this only loads it (about 0.4 s). On a cold one, numba compiles
`run_trial` and every jitted function it calls one after another, on one core, for about
3.5 s: the controller (`controller_step` and its callees) is 40 % of that. Each callee is a
function cached on its own, so a forked child compiles the controller into the disk cache
while this process compiles the sensing functions, and `run_trial` then loads the controller
from the cache instead of compiling it. The code is the same either way; a test checks that
the child's compile is the one used, and the trials do not depend on which process compiled.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
from numba import typeof, types

from elegant_mj.config import Config
from elegant_mj.controllers import _jit
from elegant_mj.controllers import layout as L
from elegant_mj.controllers.stepper import controller_reset, controller_step
from elegant_mj.files import signals_held
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S

_READY = False
_BUSY = False

_F1 = typeof(np.zeros(1))
_I1 = typeof(np.zeros(1, dtype=np.int64))
_F2 = typeof(np.zeros((1, 1)))
_f, _i = types.float64, types.int64
# The signatures `run_trial` calls these with (its arguments are C-contiguous float64 arrays,
# `idx` int64; `reflex` is int64 and the readings float64).
CONTROLLER = (controller_step, (_F1, _F1, _F1, _F1, _F1, _f, _f, _i, _f))
SENSING = (
    (S.monitor_reset, (_F1, _F1, _I1, _F1)),
    (S.monitor_step, (_F1, _F1, _I1, _F1, _F1, _F1, _F2)),
    (K.write_frame, (_F1, _F1, _F1, _F1, _I1, _F1, _i, _f)),
    (K.write_controller_fields, (_F1, _F1)),
    (S.belt_command, (_f, _F1)),
    (controller_reset, (_F1, _F1, _F1, _F1)),
)


def loop_cached() -> bool:
    """Whether numba's cache holds the compiled loop for these sources (see `_jit`)."""
    root = _jit.cache_dir()
    return root.is_dir() and any(root.rglob("kernel.run_trial-*.nbi"))


def prepare_loop(cfg: Config) -> float:
    """Load or compile the closed loop here, once per process; returns the seconds it took.

    The controller is compiled in a forked child only when that is safe and useful: the cache
    is cold, there is a second core, and this process runs no other thread (a fork copies only
    the calling thread, so locks held by others would stay locked in the child)."""
    global _READY, _BUSY
    if cfg.world.kind == "kinematic":
        from elegant_mj.sim.kinematic_runner import prepare_kinematic_loop

        return prepare_kinematic_loop(cfg)
    if _READY or _BUSY or K.run_trial.signatures:  # ready, getting ready, or inherited
        _READY = _READY or bool(K.run_trial.signatures)
        return 0.0
    _BUSY = True  # the one-step trial below builds a TrialRunner, which calls this again
    t = time.perf_counter()
    # A signal is held until the compile is done (seconds at most): raised inside numba, it
    # lands in one of LLVM's ctypes callbacks, which swallow it with a traceback and leave the
    # half-compiled function broken ("no compiled object yet"), instead of one clean line.
    with signals_held():
        if (not loop_cached() and (os.cpu_count() or 1) > 1 and hasattr(os, "fork")
                and threading.active_count() == 1):
            pid = os.fork()
            if pid == 0:  # the child: compile into the cache, then leave without clean-up
                code = 1
                try:
                    fn, sig = CONTROLLER
                    fn.compile(sig)
                    code = 0
                finally:
                    os._exit(code)
            try:
                for fn, sig in SENSING:
                    fn.compile(sig)
            finally:
                os.waitpid(pid, 0)
        try:
            _run_one_step(cfg)
        finally:
            _BUSY = False
    _READY = True
    return time.perf_counter() - t


def _run_one_step(cfg: Config) -> None:
    """Compile (or load) `run_trial` by running one step of a trial, with placeholder
    amplitudes: only the argument types matter here."""
    from elegant_mj.sim.params import stepper_params
    from elegant_mj.sim.trial import TrialRunner

    params = stepper_params(cfg, 1.0, 1.0, 1.0, 1.0, 0.0, learn=False)
    runner = TrialRunner(cfg, params)
    runner.run(cfg.trial.d0_min, max_steps=1)
    assert runner.stepper.s[L.S_STEP] == 1.0
