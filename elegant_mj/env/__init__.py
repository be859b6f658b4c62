"""Environments for other learners: the dm_control task, the Gymnasium environment
`elegant_mj/Stepping-v0`, and the built-in controller as a policy (docs/ENV.md).

`elegant_mj.env.load(...)` and `elegant_mj.env.elegant_policy(...)` are public API.
"""

from elegant_mj.env.dm_task import ElegantSteppingTask
from elegant_mj.env.episode import OUTCOMES, REWARD_TERMS
from elegant_mj.env.loading import load
from elegant_mj.env.physics import OBSERVATION_KEYS, ElegantPhysics
from elegant_mj.env.policy import StepperPolicy, elegant_policy, max_steps

__all__ = [
    "OBSERVATION_KEYS",
    "OUTCOMES",
    "REWARD_TERMS",
    "ElegantPhysics",
    "ElegantSteppingTask",
    "StepperPolicy",
    "elegant_policy",
    "load",
    "max_steps",
]
