"""`elegant-mj bench`: throughput figures, measured as ratios within one run.

- bare: `mujoco.mj_step(model, data, nstep)` on the same model and timestep, looping in C;
- closed loop: whole learning trials (physics, sensing, reflexes, controller and learning;
  logging off), the controller stepped every physics step;
- env: the dm_control environment driven by `ElegantStepper`, if available;
- logging: closed loop with MCAP logging at the default rate, if available.
Repeats are interleaved and the median of each is reported, so that load from other processes
affects all of them alike.
"""

from __future__ import annotations

import json
import statistics
import time
from typing import Any

import mujoco
import numpy as np

from elegant_mj.calibration import calibrate, params_for
from elegant_mj.config import Config
from elegant_mj.trial import TrialRunner, d0_for_trial


def _bare(runner: TrialRunner, steps: int) -> float:
    ph = runner.physics
    ph.reset_trial(6.5)
    m, d = ph.model.ptr, ph.data.ptr
    d.ctrl[ph.muscle_id] = runner.stepper.params.amp * 0.5
    d.ctrl[ph.belt_id] = -runner.cfg.model.belt_speed * runner.cfg.model.unit_length
    t = time.perf_counter()
    mujoco.mj_step(m, d, steps)
    return steps / (time.perf_counter() - t)


def _closed(runner: TrialRunner, trials: int, first: int) -> float:
    steps = 0
    t = time.perf_counter()
    for i in range(first, first + trials):
        steps += runner.run(d0_for_trial(runner.cfg, 0, i)).physics_steps
    return steps / (time.perf_counter() - t)


def run_bench(cfg: Config | None = None, repeats: int = 5, trials: int = 10) -> dict[str, Any]:
    cfg = cfg or Config()
    cal = calibrate(cfg)
    runner = TrialRunner(cfg, params_for(cfg, cal))
    runner.run(6.5)  # compile
    steps = int(trials * 3500)
    bare, closed = [], []
    extra: dict[str, list[float]] = {}
    extras = _extra_paths(cfg, cal)
    for r in range(repeats):
        bare.append(_bare(runner, steps))
        closed.append(_closed(runner, trials, r * trials))
        for name, fn in extras.items():
            extra.setdefault(name, []).append(fn())
    b = statistics.median(bare)
    c = statistics.median(closed)
    out: dict[str, Any] = {
        "model": {"timestep_s": cfg.model.timestep, "nq": runner.physics.model.nq,
                  "scale": cfg.trial.scale},
        "bare_mj_step_steps_per_s": round(b),
        "closed_loop_steps_per_s": round(c),
        "closed_loop_ratio_to_bare": round(c / b, 3),
        "closed_loop_realtime_factor": round(c * cfg.model.timestep, 1),
        "repeats": repeats,
        "bare_spread": [round(min(bare)), round(max(bare))],
        "closed_spread": [round(min(closed)), round(max(closed))],
    }
    for name, vals in extra.items():
        v = statistics.median(vals)
        if name.endswith("_bytes_per_sim_s"):
            out[name] = round(v)
            continue
        out[f"{name}_steps_per_s"] = round(v)
        out[f"{name}_ratio_to_bare"] = round(v / b, 3)
        if name == "logging":
            out["logging_overhead_fraction"] = round(c / v - 1.0, 3)
    return out


def _extra_paths(cfg: Config, cal: Any) -> dict[str, Any]:
    """Other measured paths, registered by modules that may not be installed yet."""
    paths: dict[str, Any] = {}
    try:
        from elegant_mj.env import bench_env_path
    except ImportError:
        pass
    else:
        paths["env"] = bench_env_path(cfg, cal)
    try:
        from elegant_mj.mcap_log import bench_logging_paths
    except ImportError:
        pass
    else:
        paths.update(bench_logging_paths(cfg, cal))
    return paths


def main_bench(cfg: Config, repeats: int, trials: int) -> None:
    res = run_bench(cfg, repeats=repeats, trials=trials)
    res["numpy"] = np.__version__
    res["mujoco"] = mujoco.__version__
    print(json.dumps(res, indent=2))
