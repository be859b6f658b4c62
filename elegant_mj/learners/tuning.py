"""The hyperparameter search of `elegant-mj compare --tune`: four configurations per baseline,
run on tuning seeds (from `TUNE_SEED0` = 1000, disjoint from the reported seeds 0, 1, ...).

The search is small by design and stated with the results: each configuration changes the
knobs that matter most for that method (CMA-ES: step size and trials per evaluation; ES:
perturbation size and step; PPO: learning rate and the discount's horizon). The BLN is not
searched: its parameters are the model's (its learning rate was calibrated once,
experiments/calibrate_learning.py, on the batch runner's seeds). A configuration's score is
its mean error rate over the whole run (the area under its learning curve: fast and final
learning both count), averaged over the tuning seeds; the lowest wins, the first on ties.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

TUNE_SEED0 = 1000

TUNING: dict[str, tuple[tuple[str, ...], ...]] = {
    "cmaes": (
        ("compare.cmaes_sigma0=0.1", "compare.cmaes_trials_per_eval=5"),
        ("compare.cmaes_sigma0=0.3", "compare.cmaes_trials_per_eval=5"),
        ("compare.cmaes_sigma0=0.1", "compare.cmaes_trials_per_eval=2"),
        ("compare.cmaes_sigma0=0.3", "compare.cmaes_trials_per_eval=2"),
    ),
    "es": (
        ("compare.es_sigma=0.1", "compare.es_learning_rate=0.1"),
        ("compare.es_sigma=0.3", "compare.es_learning_rate=0.1"),
        ("compare.es_sigma=0.1", "compare.es_learning_rate=0.3"),
        ("compare.es_sigma=0.3", "compare.es_learning_rate=0.3"),
    ),
    "ppo": (
        ("compare.ppo_learning_rate=0.0003", "compare.ppo_gamma=0.998"),
        ("compare.ppo_learning_rate=0.001", "compare.ppo_gamma=0.998"),
        ("compare.ppo_learning_rate=0.0003", "compare.ppo_gamma=0.99"),
        ("compare.ppo_learning_rate=0.001", "compare.ppo_gamma=0.99"),
    ),
    "ppo_bl": (
        ("compare.ppo_learning_rate=0.0003", "compare.ppo_bl_gamma=0.95"),
        ("compare.ppo_learning_rate=0.001", "compare.ppo_bl_gamma=0.95"),
        ("compare.ppo_learning_rate=0.0003", "compare.ppo_bl_gamma=0.8"),
        ("compare.ppo_learning_rate=0.001", "compare.ppo_bl_gamma=0.8"),
    ),
}


def score(rec: dict[str, Any]) -> float:
    """Mean error rate over the run (lower is better)."""
    return float(np.mean(rec["errors"])) if rec["errors"] else 1.0


def best_config(tuning: Sequence[dict[str, Any]], learner: str) -> int:
    """Index of `learner`'s configuration with the lowest mean score over its tuning seeds."""
    n = len(TUNING[learner])
    scores = [np.mean([score(r) for r in tuning
                       if r["learner"] == learner and r["config_index"] == k] or [1.0])
              for k in range(n)]
    return int(np.argmin(scores))


def search_table(tuning: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (learner, configuration): its overrides, score, trials and wall time."""
    rows = []
    for learner, configs in TUNING.items():
        for k, ov in enumerate(configs):
            recs = [r for r in tuning if r["learner"] == learner and r["config_index"] == k]
            if not recs:
                continue
            rows.append({"learner": learner, "config": k, "overrides": list(ov),
                         "score": round(float(np.mean([score(r) for r in recs])), 4),
                         "trials": sum(r["trials_run"] for r in recs),
                         "physics_steps": sum(sum(r["physics_steps"]) for r in recs),
                         "wall_s": round(sum(r["wall_s"] for r in recs), 1),
                         "chosen": best_config(tuning, learner) == k})
    return rows
