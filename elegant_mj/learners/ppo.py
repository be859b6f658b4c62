"""PPO (stable-baselines3) on the Gymnasium environment, one episode per trial.

The environment acts every `env.control_timestep` (0.01 s); its starts come from the
environment's `np_random`, seeded by SB3 from the run's seed. Training stops after `budget`
episodes. torch runs on the CPU with one thread, so that a run is reproducible.
"""

from __future__ import annotations

from typing import Any

from elegant_mj.config import Config
from elegant_mj.errors import ConfigError
from elegant_mj.learners.bln import OnTrial
from elegant_mj.learners.criterion import is_error
from elegant_mj.sim.calibration import Calibration


def run_ppo(cfg: Config, cal: Calibration, seed: int, budget: int, on_trial: OnTrial) -> None:
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError:
        raise ConfigError("the ppo learner needs stable-baselines3 "
                          "(pip install 'elegant-mj[rl]')") from None
    from elegant_mj.env.gym_env import SteppingEnv

    torch.set_num_threads(1)
    env = SteppingEnv(config=cfg, calibration=cal)

    class Episodes(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.n = 0

        def _on_step(self) -> bool:
            infos: list[dict[str, Any]] = self.locals["infos"]
            for done, info in zip(self.locals["dones"], infos, strict=True):
                if done:
                    self.n += 1
                    on_trial(is_error(info["reflexes"], info["outcome"]))
            return self.n < budget

    c = cfg.compare
    model = PPO("MlpPolicy", env, n_steps=c.ppo_n_steps, batch_size=64,
                learning_rate=c.ppo_learning_rate, seed=seed, device="cpu", verbose=0)
    steps_per_episode = round(cfg.trial.timeout_cycles * cfg.controller.period
                              / cfg.env.control_timestep)
    # An upper bound: the callback stops training at the budget's last episode.
    model.learn(total_timesteps=budget * steps_per_episode, callback=Episodes())
    env.close()
