"""Benchmark path: the closed loop with MCAP logging at the default rate."""

from __future__ import annotations

import atexit
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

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
    physics steps per second, opening and closing the file included;
    "logging_bytes_per_sim_s" is the last file's size per simulated second and
    "logging_messages_per_run" its message count.

    "logging_overhead_fraction" and "logging_cpu_overhead_fraction" set that run against the
    same trials unlogged, by a second fresh runner, trial by trial in alternation (unlogged
    trial i, then logged trial i and its log call): wall time and the process's CPU time
    (`time.process_time`). This machine's speed moves by half within seconds, and runs
    compared whole, even back to back, differed by -0.03 to +0.30 for the same code; pairs 20
    ms apart see the same machine.

    A first log is written before any is timed, as the closed loop is run once before it is:
    a process's first log pays once for what every later one reuses (package versions from
    importlib.metadata, imports, the scene's templates), 18 ms here, which would otherwise
    sit in the first repeat alone."""
    geometry = LegGeometry.from_config(cfg)
    tmp = Path(tempfile.mkdtemp(prefix="elegant_mj_bench_"))
    atexit.register(remove_tree, tmp)
    first = TrialRunner(cfg, params_for(cfg, cal), log_every=log_every_for(cfg))
    with McapRunLogger(tmp / "first.mcap", cfg, geometry=geometry, calibration=cal,
                       resume=False, source="bench") as logger:
        logger.trial(1, first.run(d0_for_trial(cfg, 0, 0)), first.weights)
    remove(tmp / "first.mcap")
    last = {"calls": 0, "bytes": 0.0, "sim_s": 0.0, "messages": 0.0, "wall": 0.0, "cpu": 0.0}

    def now() -> np.ndarray:
        return np.array([time.perf_counter(), time.process_time()])

    def logging() -> float:
        path = tmp / f"bench{last['calls']}.mcap"
        last["calls"] += 1
        plain = TrialRunner(cfg, params_for(cfg, cal))
        runner = TrialRunner(cfg, params_for(cfg, cal), log_every=log_every_for(cfg))
        t = now()
        logger = McapRunLogger(path, cfg, geometry=geometry, calibration=cal, resume=False,
                               source="bench")
        logged = now() - t  # wall, CPU of the logged trials, the log's opening and closing
        bare = np.zeros(2)  # of the unlogged ones
        steps = 0
        for i in range(trials):
            d0 = d0_for_trial(cfg, 0, i)
            t = now()
            plain.run(d0)
            u = now()
            res = runner.run(d0)
            logger.trial(i + 1, res, runner.weights)
            steps += res.physics_steps
            bare += u - t
            logged += now() - u
        t = now()
        logger.close()
        logged += now() - t
        last["wall"], last["cpu"] = (logged / bare - 1.0).tolist()
        last["bytes"] = float(path.stat().st_size)
        last["sim_s"] = steps * cfg.model.timestep
        last["messages"] = float(info(path).messages)
        remove(path)
        return steps / logged[0]

    def bytes_per_sim_s() -> float:
        return last["bytes"] / last["sim_s"] if last["sim_s"] else 0.0

    return {"logging": logging, "logging_bytes_per_sim_s": bytes_per_sim_s,
            "logging_messages_per_run": lambda: last["messages"],
            "logging_overhead_fraction": lambda: last["wall"],
            "logging_cpu_overhead_fraction": lambda: last["cpu"]}
