"""The sizes of `elegant-mj reproduce`: the quick and full presets, their overrides, and the
check that a resumed reproduction keeps the sizes it was started with."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from elegant_mj.config import Config
from elegant_mj.config.declare import COUNT, SCALE, param
from elegant_mj.errors import ResumeError
from elegant_mj.experiments.sizes import env_layer, resolve


@dataclass(frozen=True)
class QuickLearningSizes:
    """Experiment 1 (§4.1)."""

    seeds: int = param(4, unit="seeds", range=COUNT)
    trials: int = param(120, unit="trials", range=COUNT)


@dataclass(frozen=True)
class FootstepVarianceSizes:
    """Experiment 2 (§4.2): per height, seeds trained, then `post_trials` recorded frozen;
    the unadapted baseline's trials and seeds per height."""

    seeds: int = param(2, unit="seeds", range=COUNT)
    trials: int = param(100, unit="trials", range=COUNT)
    post_trials: int = param(40, unit="trials", range=COUNT)
    heights: list[float] = param([0.2, 0.6, 1.0, 1.4], unit="u", range=SCALE, min_items=1,
                                 decimals=1)
    """Obstacle heights (scale = height / 1.0 u); each names its runs `h0.2-...`."""
    baseline_trials: int = param(40, unit="trials", range=COUNT)
    baseline_seeds: int = param(1, unit="seeds", range=COUNT)


@dataclass(frozen=True)
class WeightsSizeSizes:
    """Experiment 3 (§4.3): per scale, seeds trained; weights kept after `snapshots` trials."""

    seeds: int = param(2, unit="seeds", range=COUNT)
    trials: int = param(120, unit="trials", range=COUNT)
    scales: list[float] = param([0.6, 1.1, 1.4], range=SCALE, min_items=1, decimals=1)
    """Obstacle scales; each names its runs `s0.6-...`."""
    snapshots: list[int] = param([60], unit="trials", range=COUNT)
    frozen_trials: int = param(40, unit="trials", range=COUNT)
    """Frozen test trials (learning off) of every 1.4 run after each length, for "no solution
    with perfect performance"; the quick run's 40 are fewer than the 200 that claim needs, so
    it shows the numbers but grades it n/a (200 would add a quarter to its physics)."""


PRESETS: dict[str, dict[str, Any]] = {
    # Four of the seven heights and 40 recorded trials: Experiment 2 was 69 % of the quick
    # run's physics (8.4 of 12.25 M steps) and is 4.1 M now, so that the whole quick run fits
    # its time budget (issue 13: 22 s warm on two cores); it still grades every claim, at
    # smoke-test power (>= 3 heights for the height-trend claim).
    "quick": {"quick_learning": QuickLearningSizes(),
              "footstep_variance": FootstepVarianceSizes(),
              "weights_size": WeightsSizeSizes()},
    "full": {
        # 20 seeds: one seed is a 5% step in a share of seeds, so that the claims about every
        # run ("no more mistakes after about 100 trials") can tell "a few seeds" from "many".
        "quick_learning": QuickLearningSizes(seeds=20, trials=150),
        # The paper records (Exp. 2) and snapshots (Exp. 3) "after learning had converged"
        # without a trial count; 300 training trials leave room for our learning, whose last
        # error in Experiment 1 comes around trial 80-130, to converge before that.
        "footstep_variance": FootstepVarianceSizes(
            seeds=5, trials=300, post_trials=200, heights=[0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4],
            baseline_trials=200, baseline_seeds=2),
        # 10 seeds per scale; 600 trials with snapshots after 150 and 300: the 1.1 and 1.4
        # verdicts disagree with the paper, and the snapshots say whether that depends on
        # training length.
        "weights_size": WeightsSizeSizes(seeds=10, trials=600, snapshots=[150, 300],
                                         frozen_trials=200),
    },
}
# `elegant-mj sweep` grades every claim with reproduce's own code at each grid point, at
# these sizes: the same experiments, fewer seeds, heights and recorded trials.
PRESETS["sweep-quick"] = {
    # A smoke test of the whole map: 660 trials a point, 740 with the frozen tests, so that the
    # 17 distinct points of the grid fit the 3-minute budget of `sweep --quick`; claims that
    # need more trials (e.g. "after about 100 trials") grade n/a here.
    "quick_learning": QuickLearningSizes(seeds=2, trials=60),
    "footstep_variance": FootstepVarianceSizes(seeds=1, trials=60, post_trials=20,
                                               heights=[0.2, 0.8, 1.4], baseline_trials=20),
    "weights_size": WeightsSizeSizes(seeds=1, trials=80, snapshots=[40], frozen_trials=40),
}
PRESETS["sweep-full"] = {
    # Every claim decidable at every point: Exp. 1 at reproduce --full's length with half its
    # seeds; Exp. 2 at its full training length on four of its seven heights (>= 3 for the
    # height trend) with 100 recorded trials; Exp. 3 at its full length and snapshots with 4
    # seeds per scale. 12,300 trials a point (reproduce --full: 41,300), 14,700 with the
    # frozen tests of the 1.4 runs (200 trials after each of the three lengths).
    "quick_learning": QuickLearningSizes(seeds=10, trials=150),
    "footstep_variance": FootstepVarianceSizes(seeds=2, trials=300, post_trials=100,
                                               baseline_trials=100),
    "weights_size": WeightsSizeSizes(seeds=4, trials=600, snapshots=[150, 300],
                                     frozen_trials=200),
}
PRESETS["search-full"] = {
    # The search's candidates with `sweep --full` (sweep_search.py): SWEEP_FULL's lengths with
    # fewer seeds (Exp. 1: 4, Exp. 2: 1 per height, Exp. 3: 2 per scale) and 50 recorded
    # trials, 5,800 trials a candidate (7,000 with frozen tests); the best is graded by
    # reproduce --full itself. With `sweep --quick` they use sweep-quick.
    "quick_learning": QuickLearningSizes(seeds=4, trials=150),
    "footstep_variance": FootstepVarianceSizes(seeds=1, trials=300, post_trials=50,
                                               baseline_trials=50),
    "weights_size": WeightsSizeSizes(seeds=2, trials=600, snapshots=[150, 300],
                                     frozen_trials=200),
}
QUICK = {k: asdict(v) for k, v in PRESETS["quick"].items()}
FULL = {k: asdict(v) for k, v in PRESETS["full"].items()}
SIZES_ENV = "ELEGANT_MJ_REPRODUCE_SIZES"
"""JSON overrides of the sizes, e.g. '{"quick_learning": {"seeds": 2}}' (for tests and for
trying other sizes from the command line; they are recorded in results.json and the report)."""

EXP1_SCALE = 1.2
DIRS = {"quick_learning": "exp1_quick_learning", "footstep_variance": "exp2_footstep_variance",
        "weights_size": "exp3_weights_vs_size"}


def resolve_sizes(full: bool, sizes: dict[str, dict[str, Any]] | None = None,
                  presets_of: tuple[str, str] = ("quick", "full")) -> dict[str, Any]:
    """The preset's sizes (`presets_of`: the quick and full preset names, reproduce's by
    default, or the sweep's), overridden by $ELEGANT_MJ_REPRODUCE_SIZES, then by `sizes`;
    every value checked against its declaration."""
    presets = PRESETS[presets_of[1] if full else presets_of[0]]
    return resolve(presets, [env_layer(SIZES_ENV, list(presets)), sizes or {}])


SIZES_FILE = "sizes.json"
"""The sizes a reproduction was started with, so that `--resume` can refuse other ones."""


def check_resume(cfg: Config, out: Path, sizes: dict[str, Any]) -> None:
    """Refuse to resume `out` with another base configuration or other sizes (`--full` on a
    `--quick` run, other $ELEGANT_MJ_REPRODUCE_SIZES): its finished runs would be mixed with
    runs of another reproduction. The base `run.trials` is not compared: every experiment
    sets its own from the sizes."""
    from elegant_mj.sim.run_files import check_same_run

    check_same_run(cfg, out, done=None, what="reproduction")
    p = out / SIZES_FILE
    saved: Any = None
    if p.exists() and not p.is_file():
        raise ResumeError(f"cannot resume {out}: {p} is not a regular file")
    try:
        if p.is_file():
            saved = json.loads(p.read_text(encoding="utf-8"))
        elif (out / "results.json").is_file():  # a reproduction from before sizes.json
            saved = json.loads((out / "results.json").read_text(encoding="utf-8")).get("sizes")
    except (OSError, ValueError, AttributeError) as exc:
        raise ResumeError(f"cannot resume {out}: {p.name} is unreadable ({exc})") from None
    if saved is None or saved == sizes:
        return
    if not isinstance(saved, dict):
        raise ResumeError(f"cannot resume {out}: {p.name} does not hold sizes")
    diffs = [f"{exp}.{k} (saved {saved.get(exp, {}).get(k)!r}, given {v!r})"
             for exp, values in sizes.items() for k, v in values.items()
             if not isinstance(saved.get(exp), dict) or saved[exp].get(k) != v]
    raise ResumeError(f"cannot resume {out}: sizes {', '.join(diffs) or 'differ'} differ from "
                      f"its {p.name} (--quick/--full or ${SIZES_ENV}); nothing was written")
