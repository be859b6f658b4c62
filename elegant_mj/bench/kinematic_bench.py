"""The paper's own world's speed (`elegant-mj bench`, `bench --kinematic`).

- Trials per second in each world, learning on, from the same start sequence: each repeat
  times both, one after the other, and the ratio is the median of those paired ratios, so that
  the machine's load moves both alike.
- `bench --kinematic`: `reproduce --quick --world kinematic` cold (empty caches) and warm, and
  `--full --world kinematic` warm, in fresh processes, each against its goal (5 s and 60 s on
  two cores), with the CPU seconds the run's processes used and the load average around it:
  on a shared machine the wall time alone says more about the neighbours than the code.
"""

from __future__ import annotations

import copy
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from elegant_mj.config import Config
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.trial import d0_for_trial
from elegant_mj.sim.world import make_runner

GOALS_S = {"quick": 5.0, "full": 60.0}
"""Warm wall-time goals of the kinematic reproduction on two cores (issue 18)."""
KINEMATIC_TRIALS_PER_PHYSICAL = 50
"""The kinematic world runs this many times the physical trials per repeat, so that both
timings last long enough to measure."""


def in_world(cfg: Config, kind: str) -> Config:
    c = copy.deepcopy(cfg)
    c.world.kind = kind
    return c


def trials_per_s(cfg: Config, trials: int) -> float:
    """Learning trials per second from seed 0's starts, on a fresh runner (calibrated and
    compiled beforehand, so that only the trials are timed)."""
    runner = make_runner(cfg, params_for(cfg, calibrate(cfg)), seed=0)
    t = time.perf_counter()
    for i in range(trials):
        runner.run(d0_for_trial(cfg, 0, i))
    return trials / (time.perf_counter() - t)


def world_rates(cfg: Config, trials: int, repeats: int) -> dict[str, Any]:
    """Trials per second in both worlds and their paired ratio (kinematic / physical)."""
    phys, kin = in_world(cfg, "physical"), in_world(cfg, "kinematic")
    n_kin = trials * KINEMATIC_TRIALS_PER_PHYSICAL
    trials_per_s(phys, 1)
    trials_per_s(kin, 1)
    p_rates, k_rates = [], []
    for _ in range(repeats):
        p_rates.append(trials_per_s(phys, trials))
        k_rates.append(trials_per_s(kin, n_kin))
    return {"physical_trials_per_s": round(statistics.median(p_rates), 2),
            "kinematic_trials_per_s": round(statistics.median(k_rates), 1),
            "kinematic_to_physical_trials_ratio": round(statistics.median(
                k / p for k, p in zip(k_rates, p_rates, strict=True)), 1),
            "trials_timed": {"physical": trials, "kinematic": n_kin}}


def _timed_reproduction(out: Path, cache: Path, workers: int, preset: str) -> dict[str, Any]:
    from elegant_mj.bench.reproduce_bench import run_reproduction

    load0 = os.getloadavg()[0]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall, timing = run_reproduction(out, cache, workers, preset, world="kinematic")
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "cpu_s_per_core": round(cpu / workers, 2),
            "in_process_s": timing["wall_s"], "warm_up_s": timing["warm_up_s"],
            "learning_runs_s": timing["learning_runs_s"],
            "analysis_s": round(sum(timing["analysis_s"].values()), 2),
            "startup_s": round(wall - timing["wall_s"], 2),
            "load_average_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def bench_kinematic(cfg: Config, workers: int | None = None, trials: int = 10,
                    repeats: int = 3) -> dict[str, Any]:
    """The trial-rate ratio, then the kinematic reproductions' times against their goals."""
    n = workers or os.cpu_count() or 1
    res: dict[str, Any] = {"workers": n, "goals_s": GOALS_S,
                           **world_rates(cfg, trials, repeats)}
    with tempfile.TemporaryDirectory(prefix="elegant-mj-bench-kin-") as tmp:
        cache = Path(tmp) / "cache"
        for name, preset in (("quick_cold", "--quick"), ("quick_warm", "--quick"),
                             ("full_warm", "--full")):
            # The quick runs leave the calibrations and the compiled loop that --full uses.
            run = _timed_reproduction(Path(tmp) / name, cache, n, preset)
            goal = GOALS_S[name.split("_")[0]]
            run["goal_met"] = run["wall_s"] <= goal if name.endswith("warm") else None
            res[name] = run
    res["cpu_count"] = os.cpu_count()
    return res
