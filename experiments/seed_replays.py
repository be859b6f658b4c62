"""Experiment 1's replays for every seed: what the Fig. 3 and Fig. 4 claims are graded on.

Fig. 3 and Fig. 4 draw seed 0; a claim about "a typical encounter" needs every seed, so each
seed's learned weights are replayed (learning off) from its first trial's start (Fig. 3: with
w = 0 and with the learned w) and from four starts across 6-7 S (Fig. 4: bl per cycle, and a
walk-on past the obstacle for the relaxation).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config

FIG4_STARTS = (0.1, 0.35, 0.6, 0.85)
"""Fig. 4's starts as fractions of [d0_min, d0_max]: a quarter stride apart (d0 and d0 + 1 S
would approach identically)."""


def _min_stride(ff: list[float]) -> float | None:
    # Strides between consecutive touchdowns that are both before the near face.
    f = np.array([x for x in ff if x > 0.0])
    return round(float(np.min(-np.diff(f))), 6) if f.size >= 2 else None


def seed_replay(cfg: Config, run_dir: Path, seed: int) -> dict[str, Any]:
    from elegant_mj.experiments import quick_learning as E1

    w = np.load(run_dir / "weights.npy")
    first = json.loads((run_dir / "trials.jsonl").read_text().splitlines()[0])
    d0 = float(first["d0"])
    before = E1.replay(cfg, np.zeros_like(w), d0, log_every=0)
    after = E1.replay(cfg, w, d0, log_every=0)
    tonic = cfg.controller.tonic_bl
    lo, hi = cfg.trial.d0_min, cfg.trial.d0_max
    fig4 = []
    for k in FIG4_STARTS:
        x0 = float(lo + (hi - lo) * k)
        rel = np.abs(np.array(E1.replay(cfg, w, x0, log_every=0).bl) - tonic) / tonic
        walk_on = E1.replay(cfg, w, x0, log_every=10, after_cycles=E1.AFTER_CYCLES)
        peak, later = E1.relaxation(cfg, walk_on)
        fig4.append({"d0": round(x0, 6), "rel_bl": [round(float(x), 6) for x in rel],
                     "peak": round(peak, 6), "left": round(later, 6)})
    return {"seed": seed, "d0": d0,
            "before_reflexes": len(before.reflexes), "after_reflexes": len(after.reflexes),
            "before_outcome": before.outcome, "after_outcome": after.outcome,
            "footfalls_before": [round(x, 4) for x in before.footfalls],
            "footfalls_after": [round(x, 4) for x in after.footfalls],
            "min_stride_before": _min_stride(before.footfalls),
            "min_stride_after": _min_stride(after.footfalls),
            "fig4": fig4}


def seed_dirs(d: Path, seeds: int) -> list[Path]:
    return [d / f"seed-{s:03d}" for s in range(seeds)]


def submit_replays(cfg: Config, d: Path, seeds: int, executor: Any) -> list[Any]:
    """Every seed's replays (ten trials each, for the §4.1 claims), submitted to `executor`
    so that the caller can do other work meanwhile: their futures. Each replay is
    deterministic, so the results do not depend on where they ran."""
    return [executor.submit(seed_replay, cfg, dd, s) for s, dd in enumerate(seed_dirs(d, seeds))]


def finish_extras(cfg: Config, d: Path, seeds: int, replays: list[Any]) -> dict[str, Any]:
    """Every seed's error trials and replays, and the pooled error rate."""
    from elegant_mj.experiments import quick_learning as E1

    err = E1.error_matrix(seed_dirs(d, seeds), cfg.run.trials)
    after40 = float(err[:, 40:].mean()) if err.shape[1] > 40 else None
    per_seed = [r.result() for r in replays]
    return {"error_rate_after_40": None if after40 is None else round(after40, 6),
            "error_trials": [[int(t) + 1 for t in np.flatnonzero(row)] for row in err],
            "per_seed": per_seed}
