"""What the three studies share: sizes, the per-seed measures, 95 % CIs over seeds, the unit
that trains and then tests with learning off, and the study's output directory.

A unit is one learning run (`experiments.units.unit_spec`); the studies submit theirs to
`run_units` with `run_study_unit`, which is `run_unit` plus an optional frozen test phase on
other settings (`post_changes`, e.g. courses after single-obstacle training).
"""

from __future__ import annotations

import copy
import json
import warnings
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from elegant_mj.config import Config, set_value
from elegant_mj.config.declare import COUNT, Range
from elegant_mj.errors import ConfigError
from elegant_mj.experiments.backend import Backend
from elegant_mj.files import write_text_atomic

if TYPE_CHECKING:
    from elegant_mj.experiments.units import Unit

SEEDS = Range(2, COUNT.hi)
"""Seeds of a study: its CIs are over seeds, so at least 2."""
CRITERION_WINDOW = 50
CRITERION_RATE = 0.05
"""Learned: the error rate over the last 50 trials is at most 0.05 (at most 2 errors)."""
TEST_SEED_OFFSET = 7_000_003
"""Frozen test trials draw starts, courses and noise from seed + this (unseen in training)."""


def study_spec(cfg: Config, out: Path, name: str, changes: dict[str, Any],
               post_trials: int = 0, post_changes: dict[str, Any] | None = None) -> Unit:
    """A unit: `cfg` with `changes` trained for run.trials, then `post_trials` with learning
    off and `post_changes` applied (the frozen test). `unit.json` records the test settings;
    `run` refuses to reuse a unit finished under other ones."""
    from elegant_mj.experiments.units import unit_spec

    return unit_spec(cfg, out, name, post_trials=post_trials, changes=changes,
                     post_changes=dict(post_changes or {}) if post_trials else None)


def config_with(cfg: Config, changes: dict[str, Any]) -> Config:
    c = copy.deepcopy(cfg)
    for k, v in changes.items():
        set_value(c, k, v)
    return c


def run_study_unit(unit: Unit) -> dict[str, Any]:
    """`run_unit`, whose frozen phase (if any) runs on `unit.post_changes`: the weights
    after training, learning off, starts (and courses, and noise) from seed + TEST_SEED_OFFSET.
    Writes `post.jsonl` and `unit.json` (which records the post changes)."""
    from elegant_mj.experiments.units import config_of, frozen_replay, run_unit
    from elegant_mj.sim.calibration import calibrate

    if unit.post_changes is None:
        return run_unit(unit)
    post = unit.post_changes
    out = Path(unit.dir)
    result = run_unit(replace(unit, post_trials=0, post_changes=None))
    cfg = config_with(config_of(unit), post)
    # The study's own test starts (seed + TEST_SEED_OFFSET, from trial 0): its results.
    records = frozen_replay(cfg, calibrate(cfg), np.load(out / "weights.npy"),
                            unit.post_trials, cfg.run.seed + TEST_SEED_OFFSET)
    write_text_atomic(out / "post.jsonl", "\n".join(json.dumps(r) for r in records) + "\n")
    result.update(post_trials=unit.post_trials, post_changes=post)
    timing = result.pop("timing", None)  # differs from run to run: not in unit.json
    write_text_atomic(out / "unit.json", json.dumps(result, indent=2))
    if timing is not None:
        result["timing"] = timing
    return result


def run(specs: list[Unit], backend: Backend, desc: str) -> None:
    from elegant_mj.experiments.batch import run_units
    from elegant_mj.experiments.units import by_cost

    run_units(by_cost(specs), backend, desc=desc, fn=run_study_unit)
    for s in specs:  # a unit finished under other test settings is not this one
        done = json.loads((Path(s.dir) / "unit.json").read_text())
        if done.get("post_changes") != s.post_changes:
            raise ConfigError(f"{s.dir} holds a run with other test settings; run the "
                              f"study without --resume or into another --out")


def records(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


# ---- measures per seed --------------------------------------------------------------------

def error_matrix(dirs: list[Path], trials: int, key: str = "error") -> np.ndarray:
    """m[seed, trial-1]: 1 where the trial erred (`key`: a bool, or a count made 0/1)."""
    m = np.zeros((len(dirs), trials))
    for i, d in enumerate(dirs):
        for r in records(d / "trials.jsonl"):
            if r["trial"] <= trials:
                m[i, r["trial"] - 1] = float(bool(r[key]))
    return m


def trials_to_criterion(err_row: np.ndarray, window: int = CRITERION_WINDOW,
                        rate: float = CRITERION_RATE) -> int | None:
    """The first trial T >= window at which trials T-window+1..T err at most `rate`; None if
    the run never gets there."""
    if err_row.size < window:
        return None
    c = np.convolve(err_row, np.ones(window), mode="valid")
    ok = np.nonzero(c <= rate * window + 1e-9)[0]
    return int(ok[0] + window) if ok.size else None


def seed_measures(err: np.ndarray) -> dict[str, list[Any]]:
    """Per seed: trials to criterion (None: never), errors, final (last-50) error rate."""
    tail = min(CRITERION_WINDOW, err.shape[1])
    return {"trials_to_criterion": [trials_to_criterion(row) for row in err],
            "errors": [int(row.sum()) for row in err],
            "final_error_rate": [float(row[-tail:].mean()) for row in err]}


# ---- statistics ---------------------------------------------------------------------------

def ci95(values: list[float] | np.ndarray, paired_with: list[float] | None = None
         ) -> dict[str, Any]:
    """Mean and 95 % bootstrap CI over seeds (the claims table's `verdicts.ci`: percentile
    bootstrap, seeded). With `paired_with`, of the per-seed differences values - paired_with.
    A single seed or identical values give a zero-width interval, reported as such."""
    from elegant_mj.experiments import verdicts as V

    x = np.asarray(values, dtype=float)
    if paired_with is not None:
        x = x - np.asarray(paired_with, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"mean": None, "lo": None, "hi": None, "n": 0}
    m = float(x.mean())
    if x.size < 2 or np.ptp(x) == 0.0:
        return {"mean": m, "lo": m, "hi": m, "n": int(x.size)}
    lo, hi = V.ci([x], V.mean, name="studies.ci95")
    return {"mean": m, "lo": float(lo), "hi": float(hi), "n": int(x.size)}


def curve_ci(err: np.ndarray, window: int = 10) -> dict[str, list[float]]:
    """Learning curve: each seed's error rate over a trailing `window` of trials, then the
    mean over seeds with a 95 % percentile-bootstrap CI per trial."""
    from scipy.stats import bootstrap

    n = err.shape[1]
    cs = np.cumsum(err, axis=1)
    rates = np.empty_like(err, dtype=float)
    for t in range(n):
        lo = max(0, t - window + 1)
        rates[:, t] = (cs[:, t] - (cs[:, lo - 1] if lo > 0 else 0.0)) / (t - lo + 1)
    mean = rates.mean(axis=0)
    if err.shape[0] < 2:
        return {"mean": mean.tolist(), "lo": mean.tolist(), "hi": mean.tolist()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = bootstrap((rates,), np.mean, axis=0, confidence_level=0.95, n_resamples=2000,
                        method="percentile", rng=np.random.default_rng(12345))
    lo = np.where(np.isfinite(res.confidence_interval.low), res.confidence_interval.low, mean)
    hi = np.where(np.isfinite(res.confidence_interval.high), res.confidence_interval.high, mean)
    return {"mean": mean.tolist(), "lo": lo.tolist(), "hi": hi.tolist()}


def fmt_ci(c: dict[str, Any], nd: int = 3) -> str:
    if c.get("mean") is None:
        return "n/a"
    return f"{c['mean']:.{nd}f} [{c['lo']:.{nd}f}, {c['hi']:.{nd}f}]"


def censored_ci(ttc: list[int | None], trials: int) -> dict[str, Any]:
    """Trials to criterion over seeds; a seed that never gets there counts as `trials` + 1
    (so the mean is a lower bound when any did not), and the count of those is kept."""
    vals = [t if t is not None else trials + 1 for t in ttc]
    c = ci95(vals)
    c["not_reached"] = sum(1 for t in ttc if t is None)
    return c


def save_config(cfg: Config, out: Path) -> None:
    from elegant_mj.config import save_toml

    out.mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")


def write_results(out: Path, results: dict[str, Any]) -> None:
    write_text_atomic(out / "results.json", json.dumps(results, indent=2) + "\n")

