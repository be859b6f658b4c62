"""Benchmark path: the closed loop with MCAP logging at the default rate."""

from __future__ import annotations

import atexit
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from elegant_mj.config import Config
from elegant_mj.files import remove, remove_tree
from elegant_mj.logs.info import info
from elegant_mj.logs.run_logger import McapRunLogger, log_every_for
from elegant_mj.logs.scene import LegGeometry
from elegant_mj.sim.calibration import params_for
from elegant_mj.sim.trial import TrialRunner, d0_for_trial


def bench_logging_paths(cfg: Config, cal: Any, trials: int = 10) -> dict[str, Callable[[], float]]:
    """For `elegant-mj bench`: "logging" runs what the closed-loop path runs (a fresh runner,
    trials 0 .. trials-1) with logging at the default rate into a temporary file, and returns
    physics steps per second, closing the file included; "logging_bytes_per_sim_s" is the last
    file's size per simulated second and "logging_messages_per_run" its message count.

    "logging_cpu_overhead_fraction" runs the same trials without logging right after, and
    compares the two runs' CPU time (`time.process_time`): on a machine shared with other
    processes the wall-clock figures move with their load, the process's own CPU time much
    less."""
    geometry = LegGeometry.from_config(cfg)
    tmp = Path(tempfile.mkdtemp(prefix="elegant_mj_bench_"))
    atexit.register(remove_tree, tmp)
    last = {"calls": 0, "bytes": 0.0, "sim_s": 0.0, "messages": 0.0, "cpu": 0.0}

    def logging() -> float:
        path = tmp / f"bench{last['calls']}.mcap"
        last["calls"] += 1
        runner = TrialRunner(cfg, params_for(cfg, cal), log_every=log_every_for(cfg))
        logger = McapRunLogger(path, cfg, geometry=geometry, calibration=cal, resume=False,
                               source="bench")
        steps = 0
        t0 = time.perf_counter()
        c0 = time.process_time()
        for i in range(trials):
            res = runner.run(d0_for_trial(cfg, 0, i))
            logger.trial(i + 1, res, runner.weights)
            steps += res.physics_steps
        logger.close()
        elapsed = time.perf_counter() - t0
        last["cpu"] = time.process_time() - c0
        last["bytes"] = float(path.stat().st_size)
        last["sim_s"] = steps * cfg.model.timestep
        last["messages"] = float(info(path).messages)
        remove(path)
        return steps / elapsed

    def bytes_per_sim_s() -> float:
        return last["bytes"] / last["sim_s"] if last["sim_s"] else 0.0

    def cpu_overhead() -> float:
        runner = TrialRunner(cfg, params_for(cfg, cal))
        c0 = time.process_time()
        for i in range(trials):
            runner.run(d0_for_trial(cfg, 0, i))
        return last["cpu"] / (time.process_time() - c0) - 1.0

    return {"logging": logging, "logging_bytes_per_sim_s": bytes_per_sim_s,
            "logging_messages_per_run": lambda: last["messages"],
            "logging_cpu_overhead_fraction": cpu_overhead}
