"""`elegant-mj bench --reproduce`: the quick reproduction against the physics it simulates.

Runs `elegant-mj reproduce --quick` twice in fresh processes, first with empty calibration
and compilation caches (cold, as on a fresh clone), then again with the caches it left
(warm), and sets each wall time beside its physics-limited time: the physics steps its
learning runs simulated x the cost of one bare `mj_step` (on the same model and trajectories,
measured here) / workers, plus the kinematic columns' own limit (`breakdown`). The rest of
the wall time is broken down from the run's `timing.json`: start-up, planning (calibration,
loading the loop), idle workers, each world's analysis.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from elegant_mj.config import Config


def bare_step_s(cfg: Config, trials: int = 6, repeats: int = 3) -> float:
    """Seconds per bare `mj_step` on recorded closed-loop trajectories (median of repeats)."""
    from elegant_mj.bench.main import bare_replay_rate, recorded_controls
    from elegant_mj.sim.calibration import calibrate, params_for
    from elegant_mj.sim.trial import TrialRunner

    cal = calibrate(cfg)
    recorded = recorded_controls(cfg, cal, trials, 0)
    runner = TrialRunner(cfg, params_for(cfg, cal))
    return 1.0 / statistics.median(bare_replay_rate(runner, recorded) for _ in range(repeats))


def concurrent_bare_step_s(cfg: Config, n: int) -> float:
    """`bare_step_s` in `n` processes at once, averaged: what one `mj_step` costs while every
    core steps, as the workers of a reproduction do (on a virtual machine two busy vCPUs can
    each be much slower than one)."""
    if n <= 1:
        return bare_step_s(cfg)
    from concurrent.futures import ProcessPoolExecutor

    bare_step_s(cfg)  # calibrate and compile once, before the fork
    with ProcessPoolExecutor(max_workers=n) as ex:
        costs = list(ex.map(bare_step_s, [cfg] * n))
    return statistics.fmean(costs)


def _busy(units: list[dict[str, Any]]) -> float:
    """The units' own seconds (monotonic `busy_s`; end - start for older timing files)."""
    return sum(u.get("busy_s", u["end"] - u["start"]) for u in units)


def breakdown(timing: dict[str, Any], wall_s: float, workers: int,
              step_s: float) -> dict[str, Any]:
    """Where a reproduction's wall time went, from its timing.json.

    A physical reproduction runs its kinematic columns' learning runs in the same batch. Its
    physics-limited time is the physical world's (its runs' physics steps x one bare `mj_step`
    / workers) plus the kinematic world's own limit: the seconds its runs computed / workers,
    since the kinematic loop, not `mj_step`, is what those runs cost. Everything else is a
    fixed cost: start-up, planning (calibration, loading the loop), workers idle in the batch,
    and each world's analysis."""
    units = timing["units"]
    physical = [u for u in units if u.get("world", "physical") == "physical"]
    kinematic = [u for u in units if u.get("world", "physical") != "physical"]
    steps = int(sum(u["physics_steps"] for u in physical))
    span = timing["learning_runs_s"]  # monotonic: a wall-clock step does not change it
    busy = _busy(units)
    last_end: dict[tuple[str, int], float] = {}
    for u in units:
        k = (u["host"], u["pid"])
        last_end[k] = max(last_end.get(k, 0.0), u["end"])
    n_seen = max(len(last_end), 1)
    tail = sum(timing["batch_end"] - e for e in last_end.values()) + \
        (workers - n_seen) * span
    physical_limit = steps * step_s / workers
    kinematic_limit = _busy(kinematic) / workers
    limited = physical_limit + kinematic_limit
    analysis = timing["analysis_s"]
    return {
        "wall_s": round(wall_s, 2),
        "physics_limited_s": round(limited, 2),
        "ratio": round(limited / wall_s, 3),
        "physical_limited_s": round(physical_limit, 2),
        "kinematic_limited_s": round(kinematic_limit, 2),
        "physics_steps": steps,
        "units": len(units),
        "startup_s": round(wall_s - timing["wall_s"], 2),
        "planning_s": round(timing["wall_s"] - span - sum(analysis.values()), 2),
        "calibration_s": round(timing["calibration_s"]
                               + sum(u["calibration_s"] for u in units), 2),
        "compile_s": round(timing["warm_up_s"] + sum(u["compile_s"] for u in units), 2),
        "learning_runs_s": round(span, 2),
        "idle_worker_s": round(workers * span - busy, 2),
        "tail_idle_worker_s": round(tail, 2),
        "analysis_s": analysis,
    }


def run_reproduction(out: Path, cache: Path, workers: int, preset: str = "--quick",
                     world: str = "physical") -> tuple[float, dict[str, Any]]:
    """`reproduce PRESET --world WORLD` in a fresh process with its caches in `cache`:
    (wall s, timing)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["ELEGANT_MJ_CACHE"] = str(cache)
    cmd = [sys.executable, "-m", "elegant_mj.cli", "reproduce", preset, "--out", str(out),
           "--workers", str(workers), "--world", world]
    t = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"reproduce failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    return wall, json.loads((out / "timing.json").read_text())


GOAL_RATIO = {"warm": 0.85, "cold": 0.75}
"""Issue 22's goals for the quick reproduction's ratio to its physics-limited time."""

SAMPLES = 3
"""Bare-cost measurements (each about 0.6 s) before and after every run."""


def bench_reproduce(cfg: Config, workers: int | None = None) -> dict[str, Any]:
    """Cold then warm. The bare `mj_step` cost is measured with every worker's core stepping at
    once (`concurrent_bare_step_s`), `SAMPLES` times before and after each run, and the run is
    set against the median of those: on a shared or virtual machine it drifts by a quarter
    within minutes and single samples spike by half, so one measurement at the start, or a
    mean of one before and one after, would misstate a run's physics-limited time."""
    n = workers or os.cpu_count() or 1

    def samples() -> list[float]:
        return [concurrent_bare_step_s(cfg, n) for _ in range(SAMPLES)]

    steps_us = [samples()]
    res: dict[str, Any] = {"workers": n, "goal_ratio": GOAL_RATIO}
    with tempfile.TemporaryDirectory(prefix="elegant-mj-bench-") as tmp:
        cache = Path(tmp) / "cache"  # empty: no calibration, no compiled loop
        for name in ("cold", "warm"):
            wall, timing = run_reproduction(Path(tmp) / name, cache, n)
            steps_us.append(samples())
            step_s = statistics.median(steps_us[-2] + steps_us[-1])
            res[name] = breakdown(timing, wall, n, step_s)
            res[name]["bare_mj_step_us"] = round(step_s * 1e6, 3)
            a = json.loads((Path(tmp) / name / "results.json").read_text())
            res[name]["results_sha256_16"] = _digest(a)
    res["bare_mj_step_us_measured"] = [[round(x * 1e6, 3) for x in xs] for xs in steps_us]
    res["cold_and_warm_results_identical"] = (res["cold"].pop("results_sha256_16")
                                              == res["warm"].pop("results_sha256_16"))
    res["load_average_1min"] = round(os.getloadavg()[0], 2)
    return res


def _digest(obj: Any) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]
