"""`elegant-mj bench --studies`: each study's `--quick` against the physics it simulates.

Each study runs in a fresh process (`elegant-mj study NAME --quick`, warm caches) and its wall
time is set beside its physics-limited time, as `bench --reproduce` does for the reproduction:
the physics steps of every trial it simulated (its learning runs' trials.jsonl and the frozen
tests after them, post.jsonl) x the cost of one bare `mj_step` of the model that trial ran on,
with every worker's core stepping, sampled `SAMPLES` times before and after the run (median)
/ workers. A course trial runs on the model with `course.max_obstacles` boxes, whose bare step
costs more than the one-obstacle model's, so the course study samples both.
"""

from __future__ import annotations

import copy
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


MODELS = ("single", "course")
"""The models a study's trials run on: the one obstacle, or a course of boxes."""


def simulated_steps(out: Path) -> dict[str, int]:
    """Physics steps of every trial recorded under `out` (any `*.jsonl` line with a
    `physics_steps`: learning trials and frozen tests), by model: "course" for a trial whose
    record names its course, else "single"."""
    steps = dict.fromkeys(MODELS, 0)
    for path in sorted(out.rglob("*.jsonl")):
        with open(path) as fh:
            for line in fh:
                r = json.loads(line) if line.strip() else {}
                if "physics_steps" in r:
                    steps["course" if r.get("course") else "single"] += int(r["physics_steps"])
    return steps


def model_config(cfg: Config, model: str) -> Config:
    """`cfg` as the trials of `model` run it."""
    c = copy.deepcopy(cfg)
    c.course.enabled = model == "course"
    return c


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

    def samples(model: str) -> list[float]:
        c = model_config(cfg, model)
        return [concurrent_bare_step_s(c, n) for _ in range(SAMPLES)]

    res: dict[str, Any] = {"workers": n, "goal_ratio": GOAL_RATIO}
    with tempfile.TemporaryDirectory(prefix="elegant-mj-bench-studies-") as tmp:
        before = {"single": samples("single")}
        for name in names:
            models = MODELS if name == "course" else ("single",)
            before.update({m: samples(m) for m in models if m not in before})
            out = Path(tmp) / name
            wall = run_study_process(name, out, n)
            after = {m: samples(m) for m in models}
            steps = simulated_steps(out / "runs")
            unpriced = [m for m in MODELS if steps[m] and m not in models]
            if unpriced:
                raise RuntimeError(f"study {name} ran trials on the {unpriced} model, "
                                   f"whose bare cost this bench did not sample")
            step_s = {m: statistics.median(before[m] + after[m]) for m in models}
            limited = sum(steps[m] * step_s[m] for m in models) / n
            results = (out / "results.json").read_bytes()
            res[name] = {"wall_s": round(wall, 2), "physics_limited_s": round(limited, 2),
                         "ratio": round(limited / wall, 3),
                         "physics_steps": sum(steps.values()),
                         "physics_steps_by_model": {m: steps[m] for m in models},
                         "bare_mj_step_us": {m: round(step_s[m] * 1e6, 3) for m in models},
                         "bare_mj_step_us_measured": {
                             m: [round(x * 1e6, 3) for x in before[m] + after[m]]
                             for m in models},
                         "results_sha256": hashlib.sha256(results).hexdigest()}
            before = {"single": after["single"]}
    res["load_average_1min"] = round(os.getloadavg()[0], 2)
    return res
