"""PPO (stable-baselines3) on either task, with samples from the in-process vector env.

- "ppo" on Stepping-v0 (raw Lift every 0.01 s): it must discover walking itself;
- "ppo_bl" on SteppingBL-v0 (Delta bl once per stance, the CPG, lift reflex and pp response
  built in): the BLN's own action space.

Both run `compare.ppo_envs` legs of `env.vector.SteppingVectorEnv` (one compiled call per
step, no worker processes) behind SB3's `VecNormalize` (observations and rewards), with the
task's own gamma (`compare.ppo_gamma`, `ppo_bl_gamma`; their horizons are stated in the
configuration). Training stops at the budget's last episode; episodes are reported in the
order they end. torch runs on the CPU with one thread, so a run is reproducible.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.learners.evaluate import Evaluator, sb3_policy
from elegant_mj.learners.trials import OnTrial, report
from elegant_mj.sim.calibration import Calibration


def run_ppo(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial,
            learn: bool = True) -> Evaluator:
    return _run(cfg, cal, seed, budget, on_trial, "lift", learn)


def run_ppo_bl(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial,
               learn: bool = True) -> Evaluator:
    return _run(cfg, cal, seed, budget, on_trial, "bl", learn)


def _run(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial, task: str,
         learn: bool) -> Evaluator:
    """`learn=False`: learning rate 0, so the policy stays at its random initialisation.
    Returns the evaluator of the final deterministic policy."""
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.logger import Logger
        from stable_baselines3.common.vec_env import VecNormalize
    except ImportError:
        raise ConfigError("the ppo learners need stable-baselines3 "
                          "(pip install 'elegant-mj[rl]')") from None
    from elegant_mj.env.vector import SteppingVectorEnv
    from elegant_mj.learners.sb3_vec import SB3SteppingVecEnv

    torch.set_num_threads(1)
    c = cfg.compare
    gamma = c.ppo_gamma if task == "lift" else c.ppo_bl_gamma
    n_steps = c.ppo_n_steps if task == "lift" else c.ppo_bl_n_steps
    n = c.ppo_envs
    venv = VecNormalize(SB3SteppingVecEnv(SteppingVectorEnv(n, task=task, config=cfg,
                                                            calibration=cal)),
                        gamma=gamma)

    class Episodes(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.done = 0
            self.actions = np.zeros(n, dtype=np.int64)

        def _on_step(self) -> bool:
            self.actions += 1
            infos: list[dict[str, Any]] = self.locals["infos"]
            for i in np.flatnonzero(self.locals["dones"]):
                if self.done >= budget:
                    break
                info = infos[i]
                self.done += 1
                on_trial(report(int(info["reflexes"]), str(info["outcome"]),
                                int(info["physics_steps"]), int(self.actions[i]),
                                float(info["episode_return"])))
                self.actions[i] = 0
            return self.done < budget

    batch = min(64 if task == "lift" else 32, n * n_steps)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch,
                learning_rate=c.ppo_learning_rate if learn else 0.0, gamma=gamma,
                ent_coef=c.ppo_ent_coef, seed=seed, device="cpu", verbose=0)
    # SB3's default logger makes an empty /tmp/SB3-<time> directory at every learn(); ours
    # records nothing (the callback reports every episode), so it writes nothing anywhere.
    model.set_logger(Logger(folder=None, output_formats=[]))
    per_episode = round(cfg.trial.timeout_cycles * cfg.controller.period
                        / (cfg.env.control_timestep if task == "lift" else cfg.controller.period))
    # An upper bound (every episode a timeout); the callback stops at the budget's last one.
    model.learn(total_timesteps=(budget + n) * (per_episode + 2), callback=Episodes())
    venv.training = False  # the evaluation uses the final statistics, frozen
    venv.close()
    return sb3_policy(cfg, cal, task, model, venv)
