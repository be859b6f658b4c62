"""`elegant-mj bench --soak`: resident memory over a long learning run.

A 10,000-trial run (the default) writes its run directory as `learn --out` does; resident
memory is sampled after every trial. The goal: after the first 1,000 trials it grows by at
most 10%.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from elegant_mj.config import Config

GOAL_GROWTH = 0.10


def rss_bytes() -> int:
    """This process's resident set size now (Linux /proc; else the peak, from resource)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        import resource

        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def soak(cfg: Config, trials: int = 10_000, settle: int = 1_000,
         progress: bool = True) -> dict[str, Any]:
    from elegant_mj.sim.runner import learn

    if settle >= trials:
        raise ValueError(f"the soak needs more trials ({trials}) than its settling {settle}")
    cfg.run.trials = trials
    samples: dict[int, int] = {}
    t0 = time.perf_counter()

    def sample(i: int, _res: Any, _w: Any) -> None:
        samples[i] = rss_bytes()

    with tempfile.TemporaryDirectory(prefix="elegant-mj-soak-") as tmp:
        summary = learn(cfg, Path(tmp) / "run", on_trial=sample, progress=progress)
    after = [v for k, v in samples.items() if k >= settle]
    base = samples[settle]
    growth = (max(after) - base) / base
    mib = 1.0 / 2**20
    return {
        "trials": trials,
        "physics_steps": summary.physics_steps,
        "wall_s": round(time.perf_counter() - t0, 1),
        "rss_mib_at_trial_1": round(samples[1] * mib, 1),
        f"rss_mib_at_trial_{settle}": round(base * mib, 1),
        f"rss_mib_at_trial_{trials}": round(samples[trials] * mib, 1),
        "rss_mib_max_after_settle": round(max(after) * mib, 1),
        "growth_after_settle": round(growth, 4),
        "goal_growth": GOAL_GROWTH,
        "within_goal": growth <= GOAL_GROWTH,
        "rss_mib_by_1000_trials": [round(samples[k] * mib, 1)
                                   for k in sorted(samples) if k % 1000 == 0],
    }
