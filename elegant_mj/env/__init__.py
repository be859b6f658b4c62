"""Environments for other learners: the dm_control task, the Gymnasium environments
`elegant_mj/Stepping-v0` and `elegant_mj/SteppingBL-v0`, and the built-in controller as a
policy (docs/ENV.md).

`elegant_mj.env.load(...)` and `elegant_mj.env.elegant_policy(...)` are public API.

Importing this package registers the Gymnasium ids (`gymnasium.make("elegant_mj/Stepping-v0")`
after `import elegant_mj.env`, or `gymnasium.make("elegant_mj.env:elegant_mj/Stepping-v0")`,
which imports it): Gymnasium 1.x reads no `gymnasium.envs` entry points (its 1.0 release
removed the plugin loader; docs/ENV.md), so a package registers its ids when it is imported.
Each environment's module is imported only when `gymnasium.make` builds one. No
max_episode_steps: the task's own timeout (trial.timeout_cycles) truncates, at any control
timestep.
"""

import gymnasium

from elegant_mj import GYM_BL_ENV_ID, GYM_ENV_ID
from elegant_mj.env.dm_task import ElegantSteppingTask
from elegant_mj.env.episode import OUTCOMES, REWARD_TERMS
from elegant_mj.env.loading import load
from elegant_mj.env.physics import OBSERVATION_KEYS, ElegantPhysics
from elegant_mj.env.policy import StepperPolicy, elegant_policy, max_steps

if GYM_ENV_ID not in gymnasium.registry:
    gymnasium.register(GYM_ENV_ID, entry_point="elegant_mj.env.gym_env:SteppingEnv")
if GYM_BL_ENV_ID not in gymnasium.registry:
    gymnasium.register(GYM_BL_ENV_ID, entry_point="elegant_mj.env.bl_env:SteppingBLEnv")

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
