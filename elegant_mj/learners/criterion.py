"""The learning criterion of `elegant-mj compare`, on a sequence of trials' error flags.

A trial is an error when the leg touched the obstacle (a reflex fired: the paper's error) or
the trial did not end cleared (it failed, fell or timed out), so that a learner cannot meet
the criterion by not walking.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


def is_error(reflexes: int, outcome: str) -> bool:
    return reflexes > 0 or outcome != "cleared"


@dataclass(frozen=True)
class Criterion:
    trials: int | None
    """Trials until the window's error rate is <= the limit and stays there to the end of the
    run; None: not reached within the run."""
    errors_on_the_way: int
    """Errors in those trials (in the whole run if the criterion was not reached)."""
    errors_total: int

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def window_rates(errors: Sequence[bool], window: int) -> np.ndarray:
    """Error rate over the `window` trials ending at each trial, from trial `window` on."""
    e = np.asarray(errors, dtype=float)
    if len(e) < window:
        return np.zeros(0)
    c = np.concatenate([[0.0], np.cumsum(e)])
    return (c[window:] - c[:-window]) / window


def criterion(errors: Sequence[bool], window: int, max_rate: float) -> Criterion:
    """Where the run meets the criterion (see `Criterion`)."""
    e = [bool(x) for x in errors]
    ok = window_rates(e, window) <= max_rate + 1e-12
    total = sum(e)
    if ok.size == 0 or not ok[-1]:
        return Criterion(None, total, total)
    bad = np.flatnonzero(~ok)
    first_good = int(bad[-1]) + 1 if bad.size else 0  # index into the windows
    trials = first_good + window
    return Criterion(trials, sum(e[:trials]), total)
