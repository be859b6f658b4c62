"""`elegant-mj bench --scaling`: how `reproduce --full` scales from 1 to 2 workers, projected to N.

Both runs are fresh processes sharing one warm cache (calibration and compiled loop), so they
differ only in workers. From each run's `timing.json`: the serial part (start-up, calibration,
analysis: wall minus the batch's span) and the units' own busy time. The projection for N
workers is serial + max(busy / N, longest unit): the batch cannot end before its longest unit,
and the serial part does not shrink. $ELEGANT_MJ_REPRODUCE_SIZES measures other sizes the same
way.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

PROJECT = (1, 2, 4, 8, 16, 32)


def summarize(wall: float, timing: dict[str, Any]) -> dict[str, Any]:
    units = timing["units"]
    span = timing["batch_end"] - timing["batch_start"]
    busy = [u["end"] - u["start"] for u in units]
    return {"wall_s": round(wall, 1), "batch_s": round(span, 1),
            "serial_s": round(wall - span, 1), "busy_s": round(sum(busy), 1),
            "longest_unit_s": round(max(busy), 1), "units": len(units),
            "physics_steps": int(sum(u["physics_steps"] for u in units))}


def project(one: dict[str, Any], n: int) -> float:
    """Wall time with n workers from the 1-worker run's parts (see the module's doc)."""
    return one["serial_s"] + max(one["busy_s"] / n, one["longest_unit_s"])


def bench_scaling(workers: tuple[int, ...] = (1, 2)) -> dict[str, Any]:
    from elegant_mj.bench.reproduce_bench import run_reproduction

    with tempfile.TemporaryDirectory(prefix="elegant-mj-scaling-") as tmp:
        cache = Path(tmp) / "cache"
        runs: dict[str, Any] = {}
        digests = set()
        # Warm the cache first (calibration, compiled loop), so that neither run pays for it.
        warm = subprocess.run([sys.executable, "-m", "elegant_mj.cli", "learn", "--trials", "1",
                               "--out", str(Path(tmp) / "warm")],
                              env={**os.environ, "ELEGANT_MJ_CACHE": str(cache)},
                              capture_output=True, text=True)
        if warm.returncode != 0:
            raise RuntimeError(f"warming the cache failed: {warm.stderr.strip()[-2000:]}")
        for n in workers:
            out = Path(tmp) / f"w{n}"
            wall, timing = run_reproduction(out, cache, n, preset="--full")
            runs[str(n)] = summarize(wall, timing)
            digests.add(hashlib.sha256((out / "results.json").read_bytes()).hexdigest())
    one = runs[str(min(workers))]
    res: dict[str, Any] = {"runs_by_workers": runs,
                           "results_identical": len(digests) == 1,
                           "results_sha256": sorted(digests)}
    if min(workers) == 1:
        res["projected_wall_s"] = {str(n): round(project(one, n), 1) for n in PROJECT}
        for n in workers:
            if n > 1:
                res[f"speedup_{n}_vs_1"] = round(one["wall_s"] / runs[str(n)]["wall_s"], 3)
                res[f"projected_{n}_vs_measured"] = round(
                    project(one, n) / runs[str(n)]["wall_s"], 3)
    res["load_average_1min"] = round(os.getloadavg()[0], 2)
    res["cores"] = os.cpu_count()
    return res
