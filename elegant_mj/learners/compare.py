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
from elegant_mj.files import write_text_atomic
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
    write_text_atomic(out / "compare.json", json.dumps(
        {"settings": settings, "config": to_dict(cfg)}, indent=1))
    runs = [(name, seed, out / "results" / f"{name}-seed{seed}.json")
            for name in learners for seed in range(seeds)]
    # Every finished run's file is checked before anything runs: a damaged one is named in
    # one line, not after the other learners have run.
    finished = {path: read_result(path, name, seed, budget)
                for name, seed, path in runs if path.exists()}
    cal = calibrate(cfg) if len(finished) < len(runs) else None
    results = []
    for name, seed, path in runs:
        if path in finished:
            results.append(finished[path])
        else:
            assert cal is not None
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
    write_text_atomic(path, json.dumps(rec))  # a kill before this leaves no half a result
    return rec


_RESULT_KEYS: dict[str, tuple[type, ...]] = {
    "learner": (str,), "seed": (int,), "budget_trials": (int,), "trials_run": (int,),
    "wall_s": (int, float), "trials": (int, type(None)), "errors_on_the_way": (int,),
    "errors_total": (int,), "errors": (list,)}
"""What the report reads of each per-seed result, and the JSON types it must have."""


def read_result(path: Path, name: str, seed: int, budget: int) -> dict[str, Any]:
    """One finished run's result, checked, so that a damaged file is named in one line
    before the report would trip over it."""
    def bad(why: str) -> ConfigError:
        return ConfigError(f"{path} is not a result of this comparison ({why}); delete it to "
                           f"run {name} seed {seed} again")

    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:
        raise bad(f"unreadable: {str(exc)[:80]}") from None
    if not isinstance(rec, dict):
        raise bad(f"a JSON {type(rec).__name__}, expected an object")
    for key, types in _RESULT_KEYS.items():
        v = rec.get(key, ...)
        if v is ... or not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            raise bad(f"{key!r} is missing or not {' or '.join(t.__name__ for t in types)}")
    if rec["learner"] != name or rec["seed"] != seed or rec["budget_trials"] != budget:
        raise bad(f"it is {rec['learner']} seed {rec['seed']} with {rec['budget_trials']} "
                  f"trials")
    if len(rec["errors"]) != rec["trials_run"] or not all(
            isinstance(e, int) and not isinstance(e, bool) and e in (0, 1)
            for e in rec["errors"]):
        raise bad("'errors' is not one 0/1 per trial run")
    return rec
