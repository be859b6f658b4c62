"""What a learner reports after each trial, and how it is collected.

Every learner calls `on_trial(TrialReport)` once per trial (episode), in the order it ran;
the comparison counts each one toward the budget and the learning curve.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from elegant_mj.learners.criterion import is_error


@dataclass(frozen=True)
class TrialReport:
    error: bool
    """The leg touched the obstacle, or the trial did not end cleared (`criterion.is_error`)."""
    physics_steps: int
    """Environment time of the trial, in physics steps (0.002 s): the common currency of
    environment steps, whatever rate the learner acts at."""
    decisions: int
    """The learner's own actions in the trial: physics steps for the controller-based
    learners (the controller acts every step), actions for PPO."""
    ret: float | None = None
    """The trial's return (docs/ENV.md reward) where the learner sees it (ES, PPO)."""


OnTrial = Callable[[TrialReport], None]


def report(reflexes: int, outcome: str, physics_steps: int, decisions: int | None = None,
           ret: float | None = None) -> TrialReport:
    return TrialReport(is_error(reflexes, outcome), int(physics_steps),
                       int(physics_steps if decisions is None else decisions),
                       None if ret is None else float(ret))
