"""The gate g(t) of eq. 2 scaled to equal drive (MODEL.md §7).

A gate open for less of the cycle than the stance gate also drives STM less: the Phase pulse
is open 0.02 P, so with tau_STM = 1 s it leaves x_STM near 0.02. To test the gate's timing and
not its drive, the "phase" and "swing" gates are open at a gain that makes their integral over
a nominal cycle equal the stance gate's. The stance time per cycle is measured on the
obstacle-free belt at tonic burst length (it depends on the muscle, servo and belt dynamics).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from elegant_mj.config import Config, physics_key
from elegant_mj.sim import kernel as K

CYCLES = 8
SETTLE = 3
_cache: dict[tuple[str, float], float] = {}


def stance_fraction(cfg: Config, amp: float) -> float:
    """Fraction of a nominal cycle (tonic bl, no obstacle, no learning) with the foot down."""
    key = (physics_key(cfg), float(amp))
    if key not in _cache:
        from elegant_mj.sim.calibration import _free_runner

        base = dataclasses.replace(cfg, controller=dataclasses.replace(
            cfg.controller, gate="stance", range_noise=0.0, range_dropout=0.0))
        runner = _free_runner(base, amp, cfg.controller.tonic_bl, CYCLES)
        runner.context = "on the obstacle-free belt (measuring the stance gate's duty)"
        f = runner.run(0.0).frames
        assert f is not None
        late = f[f[:, K.FRAME.time] > SETTLE * cfg.controller.period]
        _cache[key] = float(np.mean(late[:, K.FRAME.down]))
    return _cache[key]


def gate_gain(cfg: Config, amp: float) -> float:
    """g while the gate is open: 1 for "stance" and "continuous" and for unscaled gates;
    stance time / open time per nominal cycle for scaled "phase" and "swing"."""
    c = cfg.controller
    if c.gate in ("stance", "continuous") or not c.gate_scaled:
        return 1.0
    duty = stance_fraction(cfg, amp)
    open_fraction = c.phase_pulse if c.gate == "phase" else 1.0 - duty
    return duty / open_fraction
