"""A compiled trial loop's first call in a process (`run_loop`), which loads or compiles it.

Both runners call their loop through `run_loop` (`kernel.run_trial`, the kinematic world's
`run_kinematic_trial`), so a runner used from the Python API (a notebook's `TrialRunner`, an
environment's calibration, a learner) prepares its loop at its first trial, once per process.
The command line, `reproduce`/`study` before they fork their workers, and each pool worker
prepare it up front instead (`sim.world.prepare_loop`: one step of a placeholder trial), so that
their own trials never pay for it. A forked worker inherits the compiled loop.

With a warm numba cache the first call only loads the loop (about 0.4 s). On a cold one, numba
compiles `run_trial` and every jitted function it calls one after another, on one core, for
about 3.5 s: the controller (`controller_step` and its callees) is 40 % of that. Each callee is
a function cached on its own, so a forked child compiles the controller into the disk cache
while this process compiles the sensing functions, and `run_trial` then loads the controller
from the cache instead of compiling it. The code is the same either way; a test checks that
the child's compile is the one used, and the trials do not depend on which process compiled.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from numba import typeof, types

from elegant_mj.controllers import _jit
from elegant_mj.controllers.stepper import controller_reset, controller_step
from elegant_mj.files import signals_held
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S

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


def loop_cached(loop: str = "kernel.run_trial") -> bool:
    """Whether numba's cache holds the compiled `loop` (module.function) for these sources
    (see `_jit`)."""
    root = _jit.cache_dir()
    return root.is_dir() and any(root.rglob(f"{loop}-*.nbi"))


def can_compile_beside() -> bool:
    """Whether a forked child can compile beside this process, safely and usefully: a second
    core, and no other thread here (a fork copies only the calling thread, so locks held by
    others would stay locked in the child)."""
    return ((os.cpu_count() or 1) > 1 and hasattr(os, "fork")
            and threading.active_count() == 1)


@contextlib.contextmanager
def beside(work: Callable[[], Any]) -> Iterator[None]:
    """`work` (a compile into numba's disk cache) in a forked child while the block runs
    here; the block's end waits for the child. A child that fails leaves the cache without
    its functions, and their first call here compiles them after all."""
    pid = os.fork()
    if pid == 0:  # the child: compile into the cache, then leave without clean-up
        code = 1
        try:
            work()
            code = 0
        finally:
            os._exit(code)
    try:
        yield
    finally:
        os.waitpid(pid, 0)


_READY: set[int] = set()
"""The loops `run_loop` has called here (or a parent before its fork): numba's `signatures`
builds a list of types per look, 50 us a trial, more than a kinematic trial's controller."""


def is_ready(loop: Any) -> bool:
    """Whether this process holds `loop` compiled (loaded, compiled, or inherited by a fork)."""
    return id(loop) in _READY or bool(loop.signatures)


def run_loop(loop: Any, *args: Any) -> Any:
    """`loop(*args)`. Its first call in this process loads or compiles it (see above).

    A signal is held until that call returns (the compile takes seconds at most): raised inside
    numba, it lands in one of LLVM's ctypes callbacks, which swallow it with a traceback and
    leave the half-compiled function broken ("no compiled object yet"), instead of one clean
    line. The controller is compiled in a forked child only when that is safe and useful: the
    physical loop, a cold cache, a second core, and no other thread in this process (a fork
    copies only the calling thread, so locks held by others would stay locked in the child)."""
    if is_ready(loop):
        _READY.add(id(loop))
        return loop(*args)
    with signals_held():
        if loop is K.run_trial and not loop_cached() and can_compile_beside():
            _compile_controller_beside()
        out = loop(*args)
    _READY.add(id(loop))
    return out


def _compile_controller_beside() -> None:
    """The controller compiled into the cache by a forked child while this process compiles
    the sensing functions; `run_trial`'s compile then loads both."""
    fn, sig = CONTROLLER
    with beside(lambda: fn.compile(sig)):
        for f, s in SENSING:
            f.compile(s)
