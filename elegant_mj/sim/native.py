"""MuJoCo's C entry points, for the compiled closed loop.

The loop calls `mj_step` of the very library the `mujoco` bindings load (same file, same
process-wide state) on the bindings' own `MjModel`/`MjData`, through their addresses. This
removes the Python interpreter from the per-step path without changing the physics: a test
checks that it reproduces `mujoco.mj_step` bit for bit.

The function's address is an *argument* of the compiled loop (`MJ_STEP`), called through
`call_model_data`, and never a constant of the compiled code: with ASLR the library loads at
another address in every process, so a baked-in address would make the loop uncacheable
(numba refuses to cache ctypes function pointers) and cost each worker a fresh compile.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
from typing import Any

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@functools.cache
def _lib() -> ctypes.CDLL:
    """The MuJoCo library the bindings loaded, at the first use of an entry point: the
    compiled loops' intrinsics below need no MuJoCo, so the kinematic world never imports it."""
    import mujoco

    here = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(glob.glob(os.path.join(here, pattern)))
        if found:
            return ctypes.CDLL(found[0])
    raise ImportError(f"cannot find the MuJoCo shared library next to {mujoco.__file__}")


def _address(name: str) -> int:
    fn = getattr(_lib(), name)
    addr = ctypes.cast(fn, ctypes.c_void_p).value
    assert addr, name
    return int(addr)


@functools.cache
def _timer() -> tuple[ctypes.c_void_p, Any]:
    """MuJoCo's `mjcb_time`, and the clock that mujoco's Python bindings (4.x) install there
    when imported (read before anything here changes it)."""
    t = ctypes.c_void_p.in_dll(_lib(), "mjcb_time")
    return t, t.value


def __getattr__(name: str) -> Any:
    if name == "MJ_STEP":  # the address of `void mj_step(const mjModel*, mjData*)` here
        return _address("mj_step")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def profiling_timer(enabled: bool) -> None:
    """Turn MuJoCo's per-stage profiling timers (`MjData.timer`) on or off, process-wide.

    With a timer installed, every `mj_step` reads the clock at the start and end of each
    pipeline stage: on this small model that was 20 % of a step (3.8 vs 3.05 us in one
    process, `elegant-mj bench` prints it). Nothing here reads `MjData.timer`, so `LegPhysics`
    turns it off; the physics does not depend on it (a test checks trials bit for bit). A
    timer installed with `mujoco.set_mjcb_time(f)` is the user's and is left alone.
    """
    import mujoco

    if mujoco.get_mjcb_time() is not None:
        return
    timer, bindings = _timer()
    timer.value = bindings if enabled else None


def profiling_timer_on() -> bool:
    return _timer()[0].value is not None


@intrinsic
def call_model_data(typingctx, fn, m, d):  # type: ignore[no-untyped-def]
    """`fn(m, d)` for a C function `void fn(const mjModel*, mjData*)` given by its address.

    All three are integers (addresses). The call is opaque to the optimiser, which must
    therefore assume it writes any memory the loop can see (MjData's arrays), exactly as for
    a ctypes call.
    """
    if not all(isinstance(t, types.Integer) for t in (fn, m, d)):
        return None
    sig = types.void(fn, m, d)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
        f_addr, m_addr, d_addr = args
        f = builder.inttoptr(f_addr, fnty.as_pointer())
        builder.call(f, [builder.inttoptr(m_addr, vp), builder.inttoptr(d_addr, vp)])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def f64_pointer(typingctx, addr):  # type: ignore[no-untyped-def]
    """The address `addr` (an integer) as a float64 pointer, for `numba.carray`: a compiled
    loop over several MjData reads each one's arrays (sensordata, ctrl, ...) through them."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.float64)(addr)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.inttoptr(args[0], ir.DoubleType().as_pointer())

    return sig, codegen


@intrinsic
def i32_pointer(typingctx, addr):  # type: ignore[no-untyped-def]
    """The address `addr` as an int32 pointer (MjData's warning counters)."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.CPointer(types.int32)(addr)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.inttoptr(args[0], ir.IntType(32).as_pointer())

    return sig, codegen
