"""Calibration runs on the obstacle-free treadmill, cached per configuration.

- Lift amplitudes: bisection on the amplitude until the peak foot height of a swing at the
  largest bl equals `peak_height` (and `lift_reflex_height`, `pp_lift_height`).
- Nominal stride S: belt travel per cycle at tonic burst length, no learning, no obstacle.
S is measured, never assumed: it depends on the muscle lag, the servo and the belt dynamics.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config, physics_key
from elegant_mj.controllers import StepperParams
from elegant_mj.errors import SimulationError, warn_once
from elegant_mj.files import write_text_atomic
from elegant_mj.sim import kernel as K
from elegant_mj.sim.literals import world_config
from elegant_mj.sim.params import stepper_params
from elegant_mj.sim.world import is_kinematic, make_runner

CALIBRATION_CYCLES = 12
SETTLE_CYCLES = 3


@dataclass
class Calibration:
    key: str
    amp: float
    amp_reflex: float
    amp_pp: float
    stride_m: float
    peak_height_u: float
    reflex_height_u: float
    pp_height_u: float
    range_offset_m: float
    stride_sd_m: float
    notes: list[str] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def cache_dir() -> Path:
    root = os.environ.get("ELEGANT_MJ_CACHE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "elegant_mj"


def _free_params(cfg: Config, amp: float) -> StepperParams:
    params = stepper_params(cfg, amp, amp, amp, 1.0, 0.0)
    params.learn = False
    params.authority = 0.0
    return params


def _free_runner(cfg: Config, amp: float, bl: float, cycles: int) -> Any:
    c = dataclasses.replace(cfg, controller=dataclasses.replace(
        cfg.controller, tonic_bl=bl, bl_min=min(bl, cfg.controller.bl_min),
        bl_max=max(bl, cfg.controller.bl_max)))
    c = dataclasses.replace(c, trial=dataclasses.replace(cfg.trial, timeout_cycles=cycles))
    runner = make_runner(c, _free_params(c, amp), obstacles=[], log_every=1)
    runner.context = "on the obstacle-free belt (calibration; check the model.* settings)"
    return runner


class _Swing:
    """The steady gait at one burst length, for any amplitude: one runner (model, data and
    buffers) serves every amplitude a bisection tries, since only the amplitude entries of the
    controller's parameters change; building one per try was most of calibration's time."""

    def __init__(self, cfg: Config, bl: float) -> None:
        self.cfg = cfg
        self.bl = bl
        self.runner = _free_runner(cfg, 1.0, bl, SETTLE_CYCLES)

    def peak_height_u(self, amp: float) -> float:
        """Peak foot height of the steady gait at amplitude amp, u."""
        r = self.runner
        r.stepper.params = _free_params(r.cfg, amp)
        r.stepper.p[:] = r.stepper.params.vector()
        f = r.run(0.0).frames
        assert f is not None
        late = f[f[:, K.FRAME.time] >= (SETTLE_CYCLES - 1) * self.cfg.controller.period]
        return float(late[:, K.FRAME.foot_z].max()) / self.cfg.model.unit_length


def _bisect_amp(swing: _Swing, target_u: float, notes: list[str]) -> float:
    peak, bl = swing.peak_height_u, swing.bl
    lo, hi = 0.0, 3.0
    while peak(hi) < target_u:
        if hi >= 20.0:
            notes.append(f"peak height {target_u} u is unreachable at bl {bl}: amplitude capped "
                         f"at 20 (reached {peak(20.0):.3f} u)")
            return 20.0
        hi = min(hi * 2.0, 20.0)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if peak(mid) < target_u:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-5:
            break
    return 0.5 * (lo + hi)


def measure_stride(cfg: Config, amp: float) -> tuple[float, float]:
    """(mean, SD) of belt travel per cycle at tonic bl, m."""
    runner = _free_runner(cfg, amp, cfg.controller.tonic_bl, CALIBRATION_CYCLES)
    runner.physics.set_stride(1.0)
    res = runner.run(0.0)
    f = res.frames
    assert f is not None
    period = cfg.controller.period
    xs = []
    for c in range(SETTLE_CYCLES, CALIBRATION_CYCLES):
        i = np.searchsorted(f[:, K.FRAME.time], c * period - 1e-9)
        xs.append(f[min(i, len(f) - 1), K.FRAME.belt_x])
    travel = -np.diff(np.array(xs))
    return float(travel.mean()), float(travel.std())


def cached(path: Path, key: str) -> Calibration | None:
    """The cache entry at `path` if it is whole and of this key: every field there, of its
    type, finite (a positive stride), and nothing else; None without one. A corrupt entry
    (truncated, foreign bytes, a NaN, a string for a number) says so in one warning line and
    is recomputed: used, it gave other trials or a "diverging" run that blamed the physics."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        why = _invalid(data, key)
    except (OSError, ValueError, RecursionError) as exc:
        why = f"unreadable: {type(exc).__name__}"
    if why is None:
        return Calibration(**data)
    warn_once("calibration-cache", f"calibration cache entry {path} is corrupt ({why}); "
                                   f"recomputing it")
    return None


def _invalid(data: object, key: str) -> str | None:
    if not isinstance(data, dict):
        return f"a JSON {type(data).__name__}, expected an object"
    fields = {f.name: f for f in dataclasses.fields(Calibration)}
    if set(data) != set(fields):
        return f"fields {sorted(set(data) ^ set(fields))} missing or unknown"
    if data["key"] != key:
        return "made for another configuration"
    for name, v in data.items():
        if name == "key":
            continue
        if name == "notes":
            if not isinstance(v, list) or not all(isinstance(n, str) for n in v):
                return "notes is not a list of strings"
        elif isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return f"{name} is {v!r}, not a finite number"
    if data["stride_m"] <= 0.0:
        return f"stride_m is {data['stride_m']!r}, not positive"
    return None


def calibrate(cfg: Config, use_cache: bool = True) -> Calibration:
    cfg = world_config(cfg)  # the kinematic world calibrates the readings it runs
    key = physics_key(cfg)
    path = cache_dir() / f"calibration-{key}.json"
    if use_cache:
        hit = cached(path, key)
        if hit is not None:
            return hit
    c = cfg.controller
    notes: list[str] = []
    swing = _Swing(cfg, c.bl_max)
    amp = _bisect_amp(swing, c.peak_height, notes)
    amp_reflex = _bisect_amp(swing, c.lift_reflex_height, notes)
    amp_pp = _bisect_amp(swing, c.pp_lift_height, notes)
    stride, stride_sd = measure_stride(cfg, amp)
    if stride <= 0.0:
        raise SimulationError("calibration measured no belt travel per cycle; check model.*")
    cal = Calibration(
        key=key, amp=amp, amp_reflex=amp_reflex, amp_pp=amp_pp, stride_m=stride,
        peak_height_u=swing.peak_height_u(amp),
        reflex_height_u=swing.peak_height_u(amp_reflex),
        pp_height_u=swing.peak_height_u(amp_pp),
        range_offset_m=swing.runner.physics.range_offset_m, stride_sd_m=stride_sd, notes=notes)
    if use_cache:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(path, json.dumps(cal.to_dict(), indent=2))
        except OSError:
            pass  # caching is an optimisation only
    return cal


def params_for(cfg: Config, cal: Calibration) -> StepperParams:
    """The controller's parameters: `cfg`'s, with the calibrated amplitudes and stride, and the
    gate gain that gives a "phase" or "swing" gate the stance gate's drive."""
    from elegant_mj.sim.gating import gate_gain

    cfg = world_config(cfg)
    # The kinematic world's pp reflex is only the teaching signal unless world.pp_response:
    # a zero pp amplitude never raises Lift (`controller_step`).
    amp_pp = 0.0 if is_kinematic(cfg) and not cfg.world.pp_response else cal.amp_pp
    return stepper_params(cfg, cal.amp, cal.amp_reflex, amp_pp, cal.stride_m,
                          cal.range_offset_m, gate_gain=gate_gain(cfg, cal.amp))
