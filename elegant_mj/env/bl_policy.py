"""The BLN (eqs. 3-5 and its learning rule, eq. 7) as a policy of `SteppingBL-v0`.

With one physics step per action (`decision="step"`, the default control timestep) the
policy answers each observation's STM with Delta bl = sum_i w_i x_i^STM, after applying eq. 7
on the reflex the last step reported, to traces it keeps itself (eq. 4). That is the batch
runner's controller step split at the action, so an episode of the policy is a learning
trial of `elegant-mj learn`, bit for bit (tests/test_bl_env.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from elegant_mj.controllers import REFLEX, REFLEX_NAMES
from elegant_mj.controllers import layout as L
from elegant_mj.controllers.bln import bln_drive, trace_update
from elegant_mj.controllers.learning import learn
from elegant_mj.env.bl_env import SteppingBLEnv


class BLNPolicy:
    """Weights w (kept across episodes) and eligibility traces (cleared by `start`)."""

    def __init__(self, env: SteppingBLEnv, weights: np.ndarray | None = None,
                 learn: bool = True) -> None:
        if env.n_max != 1:
            raise ValueError("the BLN acts every physics step: make the env with "
                             "decision='step' and the default control_timestep")
        self.p = env.controller.p.copy()
        n = env.controller.stm.shape[0]
        self.w = np.zeros(n) if weights is None else np.array(weights, dtype=np.float64)
        self.learn = bool(learn)
        self.trace = np.zeros(n)
        self._last_stm = np.zeros(n)

    def start(self) -> None:
        """A new episode: traces cleared (the controller's reset); weights kept."""
        self.trace[:] = 0.0
        self._last_stm[:] = 0.0

    def act(self, stm: np.ndarray, reflex: int) -> np.ndarray:
        """Delta bl for the STM the env exposes (`env.stm`, float64) after a step whose reflex
        event was `reflex` (0 at the episode's start)."""
        p = self.p
        if reflex != 0 and self.learn:
            delta = 1.0 if reflex == REFLEX.pp else -1.0
            elig = self._last_stm if p[L.PARAM.eligibility_none] > 0.0 else self.trace
            learn(self.w, elig, delta, p[L.PARAM.learning_rate], p[L.PARAM.epsilon])
        trace_update(self.trace, stm, self.w, p[L.PARAM.dt], p[L.PARAM.tau_act],
                     p[L.PARAM.trace_synapse] > 0.0)
        self._last_stm[:] = stm
        return np.array([bln_drive(self.w, stm)])

    @staticmethod
    def reflex_of(info: dict[str, Any]) -> int:
        return REFLEX_NAMES.index(info["reflex"])
