"""`elegant-mj compare`: each learner x seed on the same task and budget, one results file per
run (written when the run ends), then the figure and REPORT.md.

DIR/config.toml and DIR/compare.json hold the configuration and the command's settings; a
second call with the same DIR and settings reuses the finished runs (resume), with other
settings it is refused so that nothing on disk is mixed or lost.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from elegant_mj.config import Config, save_toml, to_dict
from elegant_mj.errors import ConfigError
from elegant_mj.learners.bln import OnTrial, run_bln
from elegant_mj.learners.cmaes import run_cmaes
from elegant_mj.learners.criterion import criterion
from elegant_mj.learners.ppo import run_ppo
from elegant_mj.sim.calibration import Calibration, calibrate

LEARNERS: dict[str, Callable[[Config, Calibration, int, int, OnTrial], None]] = {
    "bln": run_bln, "cmaes": run_cmaes, "ppo": run_ppo}
QUICK = {"seeds": 1, "budget_trials": 100, "timeout_cycles": 10}
"""--quick: one seed, 100 trials per learner, trials time out after 10 cycles instead of 25
(a clear takes about 6.4). An agent that stands still (PPO early on) then costs 1,000 actions
per trial instead of 2,500."""


def parse_learners(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in LEARNERS]
    if not names or bad:
        raise ConfigError(f"--learners takes a comma-separated list of {', '.join(LEARNERS)}; "
                          f"got {text!r}")
    if len(set(names)) != len(names):
        raise ConfigError(f"--learners names a learner twice: {text!r}")
    return names


def _settings(learners: Sequence[str], seeds: int, budget: int) -> dict[str, Any]:
    return {"learners": list(learners), "seeds": list(range(seeds)), "budget_trials": budget}


def _check_dir(out: Path, cfg: Config, settings: dict[str, Any]) -> None:
    """Refuse a DIR that holds a comparison with other settings (resume needs the same)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a directory")
    old = out / "compare.json"
    if not old.exists():
        return
    try:
        prev = json.loads(old.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{old} is not readable JSON ({exc}); use another --out") from None
    now = {"settings": settings, "config": to_dict(cfg)}
    if prev != now:
        raise ConfigError(f"{out} holds a comparison with other settings or configuration; "
                          "use another --out to keep both")


def run_compare(cfg: Config, learners: Sequence[str], seeds: int, budget: int, out: Path,
                progress: bool = True) -> list[dict[str, Any]]:
    """Run (or reuse) every learner x seed; returns the results, also in DIR/results/."""
    if seeds < 1 or budget < 1:
        raise ConfigError(f"--seeds and --budget-trials must be at least 1, got {seeds} and "
                          f"{budget}")
    settings = _settings(learners, seeds, budget)
    _check_dir(out, cfg, settings)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results").mkdir(exist_ok=True)
    save_toml(cfg, out / "config.toml")
    (out / "compare.json").write_text(json.dumps({"settings": settings, "config": to_dict(cfg)},
                                                 indent=1), encoding="utf-8")
    cal = calibrate(cfg)
    results = []
    for name in learners:
        for seed in range(seeds):
            path = out / "results" / f"{name}-seed{seed}.json"
            if path.exists():
                try:
                    results.append(json.loads(path.read_text(encoding="utf-8")))
                except (OSError, ValueError) as exc:
                    raise ConfigError(f"{path} is not a readable result ({exc}); delete it "
                                      "to run that learner and seed again") from None
                continue
            results.append(_run_one(cfg, cal, name, seed, budget, path, progress))
    return results


def _run_one(cfg: Config, cal: Calibration, name: str, seed: int, budget: int, path: Path,
             progress: bool) -> dict[str, Any]:
    errors: list[bool] = []
    bar = tqdm(total=budget, desc=f"{name} seed {seed}", unit="trial", disable=not progress,
               leave=False)

    def on_trial(error: bool) -> None:
        errors.append(bool(error))
        bar.update(1)
        bar.set_postfix(errors=sum(errors), refresh=False)

    t0 = time.perf_counter()
    try:
        LEARNERS[name](cfg, cal, seed, budget, on_trial)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    c = criterion(errors, cfg.compare.window, cfg.compare.max_error_rate)
    rec = {"learner": name, "seed": seed, "budget_trials": budget, "trials_run": len(errors),
           "wall_s": round(wall, 3), **c.to_dict(), "errors": [int(e) for e in errors]}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rec), encoding="utf-8")
    tmp.replace(path)  # a run killed before this line leaves no half-written result
    return rec
