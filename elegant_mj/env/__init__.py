"""Environments for other learners: the dm_control task (and its policies).

`elegant_mj.env.load(...)` and `elegant_mj.env.elegant_policy(...)` are public API.
"""

from elegant_mj.env.dm_task import (
    OBSERVATION_KEYS,
    ElegantPhysics,
    ElegantSteppingTask,
    RewardWeights,
    StepperPolicy,
    elegant_policy,
    load,
    max_steps,
)

__all__ = [
    "OBSERVATION_KEYS",
    "ElegantPhysics",
    "ElegantSteppingTask",
    "RewardWeights",
    "StepperPolicy",
    "elegant_policy",
    "load",
    "max_steps",
]
