"""`elegant-mj bench --studies`: each study's `--quick` against the physics it simulates.

Each study runs in a fresh process (`elegant-mj study NAME --quick`, warm caches) and its wall
time is set beside its physics-limited time, as `bench --reproduce` does for the reproduction:
the physics steps of its learning runs (summed from their trials.jsonl) x the cost of one bare
`mj_step` with every worker's core stepping, sampled `SAMPLES` times before and after the run
(median) / workers.
"""

from __future__ import annotations

import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from elegant_mj.bench.reproduce_bench import SAMPLES, concurrent_bare_step_s
from elegant_mj.config import Config

STUDIES = ("gating", "course", "noise")
GOAL_RATIO = 0.7


def learning_steps(out: Path) -> int:
    """Physics steps of every learning trial under `out` (each trials.jsonl line's count)."""
    steps = 0
    for path in sorted(out.rglob("trials.jsonl")):
        with open(path) as fh:
            steps += sum(int(json.loads(line)["physics_steps"]) for line in fh if line.strip())
    return steps


def run_study_process(name: str, out: Path, workers: int) -> float:
    """`study NAME --quick` in a fresh process; its wall seconds."""
    cmd = [sys.executable, "-m", "elegant_mj.cli", "study", name, "--quick", "--quiet",
           "--out", str(out), "--workers", str(workers)]
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"study {name} failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    return wall


def bench_studies(cfg: Config, workers: int | None = None,
                  names: tuple[str, ...] = STUDIES) -> dict[str, Any]:
    n = workers or os.cpu_count() or 1

    def samples() -> list[float]:
        return [concurrent_bare_step_s(cfg, n) for _ in range(SAMPLES)]

    res: dict[str, Any] = {"workers": n, "goal_ratio": GOAL_RATIO}
    with tempfile.TemporaryDirectory(prefix="elegant-mj-bench-studies-") as tmp:
        before = samples()
        for name in names:
            out = Path(tmp) / name
            wall = run_study_process(name, out, n)
            after = samples()
            step_s = statistics.median(before + after)
            steps = learning_steps(out / "runs")
            limited = steps * step_s / n
            results = (out / "results.json").read_bytes()
            res[name] = {"wall_s": round(wall, 2), "physics_limited_s": round(limited, 2),
                         "ratio": round(limited / wall, 3), "physics_steps": steps,
                         "bare_mj_step_us": round(step_s * 1e6, 3),
                         "bare_mj_step_us_measured": [round(x * 1e6, 3)
                                                      for x in before + after],
                         "results_sha256": hashlib.sha256(results).hexdigest()}
            before = after
    res["load_average_1min"] = round(os.getloadavg()[0], 2)
    return res
