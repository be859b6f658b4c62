"""The sizes of `elegant-mj reproduce`: the quick and full presets, their overrides, and the
check that a resumed reproduction keeps the sizes it was started with."""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path
from typing import Any

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError, ResumeError

QUICK: dict[str, dict[str, Any]] = {
    "quick_learning": {"seeds": 4, "trials": 120},
    # Four of the seven heights and 40 recorded trials: Experiment 2 was 69 % of the quick
    # run's physics (8.4 of 12.25 M steps) and is 4.1 M now, so that the whole quick run fits
    # its time budget (issue 13: 22 s warm on two cores); it still grades every claim, at
    # smoke-test power (>= 3 heights for the height-trend claim).
    "footstep_variance": {"seeds": 2, "trials": 100, "post_trials": 40,
                          "heights": [0.2, 0.6, 1.0, 1.4],
                          "baseline_trials": 40, "baseline_seeds": 1},
    # 40 frozen test trials: fewer than the 200 the "no perfect solution" claim needs, so
    # the quick run shows its numbers but grades it n/a (200 would add a quarter to its
    # physics).
    "weights_size": {"seeds": 2, "trials": 120, "scales": [0.6, 1.1, 1.4], "snapshots": [60],
                     "frozen_trials": 40},
}
FULL: dict[str, dict[str, Any]] = {
    # 20 seeds: one seed is a 5% step in a share of seeds, so that the claims about every run
    # ("no more mistakes after about 100 trials") can tell "a few seeds" from "many".
    "quick_learning": {"seeds": 20, "trials": 150},
    # The paper records (Exp. 2) and snapshots (Exp. 3) "after learning had converged" without
    # a trial count; 300 training trials leave room for our learning, whose last error in
    # Experiment 1 comes around trial 80-130, to converge before that.
    "footstep_variance": {"seeds": 5, "trials": 300, "post_trials": 200,
                          "heights": [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4],
                          "baseline_trials": 200, "baseline_seeds": 2},
    # 10 seeds per scale; 600 trials with snapshots after 150 and 300: the 1.1 and 1.4 verdicts
    # disagree with the paper, and the snapshots say whether that depends on training length.
    # After each length, every 1.4 run takes 200 frozen test trials (learning off) for "no
    # solution with perfect performance".
    "weights_size": {"seeds": 10, "trials": 600, "scales": [0.6, 1.1, 1.4],
                     "snapshots": [150, 300], "frozen_trials": 200},
}
SIZES_ENV = "ELEGANT_MJ_REPRODUCE_SIZES"
"""JSON overrides of the sizes, e.g. '{"quick_learning": {"seeds": 2}}' (for tests and for
trying other sizes from the command line; they are recorded in results.json and the report)."""

EXP1_SCALE = 1.2
DIRS = {"quick_learning": "exp1_quick_learning", "footstep_variance": "exp2_footstep_variance",
        "weights_size": "exp3_weights_vs_size"}
_INT_KEYS = ("seeds", "trials", "post_trials", "baseline_trials", "baseline_seeds",
             "frozen_trials")


def resolve_sizes(full: bool, sizes: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """The preset's sizes, overridden by $ELEGANT_MJ_REPRODUCE_SIZES, then by `sizes`."""
    out = copy.deepcopy(FULL if full else QUICK)
    layers: list[dict[str, Any]] = []
    env = os.environ.get(SIZES_ENV)
    if env:
        try:
            layers.append(json.loads(env))
        except ValueError as exc:
            raise ConfigError(f"${SIZES_ENV} is not valid JSON: {exc}") from None
    if sizes:
        layers.append(sizes)
    for layer in layers:
        if not isinstance(layer, dict):
            raise ConfigError("sizes must map experiment names to dicts")
        for exp, values in layer.items():
            if exp not in out or not isinstance(values, dict):
                raise ConfigError(f"unknown experiment in sizes: {exp!r} "
                                  f"(choose from {', '.join(out)})")
            for k, v in values.items():
                if k not in out[exp]:
                    raise ConfigError(f"unknown size {exp}.{k} (choose from "
                                      f"{', '.join(out[exp])})")
                out[exp][k] = v
    for exp, values in out.items():
        for k in _INT_KEYS:
            if k in values and (not isinstance(values[k], int) or values[k] < 1):
                raise ConfigError(f"size {exp}.{k} must be a positive integer, got {values[k]!r}")
        snaps = values.get("snapshots", [])
        if not isinstance(snaps, list) or not all(isinstance(t, int) and t > 0 for t in snaps):
            raise ConfigError(f"size {exp}.snapshots must list positive trial counts, got "
                              f"{snaps!r}")
        for k in ("heights", "scales"):
            v = values.get(k, [0.2])
            if not (isinstance(v, list) and v and all(
                    isinstance(x, int | float) and not isinstance(x, bool) and 0.2 <= x <= 1.5
                    for x in v)):
                raise ConfigError(f"size {exp}.{k} must list numbers in [0.2, 1.5], got {v!r}")
    return out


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
