"""One trial (a "learning cycle", MODEL.md §4) on the physical leg, and its result."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.controllers import REFLEX_NAMES, ElegantStepper, StepperParams
from elegant_mj.errors import SimulationError
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S
from elegant_mj.sim.model import Obstacle
from elegant_mj.sim.native import MJ_STEP
from elegant_mj.sim.physics import LegPhysics


@dataclass
class TrialResult:
    d0: float
    outcome: str
    footfalls: list[float]
    reflexes: list[dict[str, Any]]
    bl: list[float]
    dbl: list[float]
    physics_steps: int
    frames: np.ndarray | None = field(default=None, repr=False)

    @property
    def error(self) -> bool:
        return len(self.reflexes) > 0

    def record(self, trial: int) -> dict[str, Any]:
        """The trial's line in trials.jsonl."""
        return {
            "trial": trial,
            "d0": self.d0,
            "error": self.error,
            "reflexes": self.reflexes,
            "footfalls": self.footfalls,
            "bl": self.bl,
            "dbl": self.dbl,
            "outcome": self.outcome,
            "physics_steps": self.physics_steps,
        }


def d0_for_trial(cfg: Config, seed: int, trial_index: int) -> float:
    """Start distance of trial `trial_index` (0-based), S. Depends only on (seed, index), so a
    resumed run and a dm_control rollout draw the same starts."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xD0, trial_index]))
    return float(rng.uniform(cfg.trial.d0_min, cfg.trial.d0_max))


class TrialRunner:
    """The leg, its controller and the compiled loop, reused trial after trial."""

    def __init__(self, cfg: Config, params: StepperParams, obstacles: list[Obstacle] | None = None,
                 weights: np.ndarray | None = None, seed: int = 0, log_every: int = 0) -> None:
        self.cfg = cfg
        self.physics = LegPhysics.build(cfg, obstacles, stride_m=params.stride_m)
        self.max_steps = round(cfg.trial.timeout_cycles * cfg.controller.period
                                   / cfg.model.timestep) + 2
        self.stepper = ElegantStepper(params, weights=weights, seed=seed,
                                      max_steps=self.max_steps)
        self.log_every = int(log_every)
        self.context: str | None = None
        """Where a divergence happened, for its error message (default: the trial's start)."""
        n_frames = self.max_steps // self.log_every + 2 if self.log_every > 0 else 1
        self._frames = np.zeros((n_frames, K.N_FIELDS))
        self._footfalls = np.zeros(S.MAX_FOOTFALLS)
        self._reflexes = np.zeros((S.MAX_REFLEXES, 3))
        self._cycles = np.zeros((cfg.trial.timeout_cycles + 8, K.N_CYCLE_FIELDS))
        self._ts = np.zeros(S.N_TS)

    @property
    def weights(self) -> np.ndarray:
        return self.stepper.w

    def run(self, d0: float, max_steps: int | None = None, extra_steps: int = 0) -> TrialResult:
        """One trial from d0. `extra_steps` > 0 walks on after the trial's end, for figures:
        frames and the per-cycle lists then include what follows; outcome, footfalls, reflexes
        and physics_steps are those at the end."""
        ph = self.physics
        ph.reset_trial(d0)
        st = self.stepper
        st.reset()
        d = ph.data.ptr
        m = ph.model.ptr
        _steps, n_cycles, n_frames, n_ff, n_rf, end = K.run_trial(
            MJ_STEP, m._address, d._address, d.sensordata, d.ctrl, d.act_dot, d.qpos, d.qvel, d.act,
            ph.idx, ph.tp, self._ts, st.p, st.s, st.stm, st.act_trace, st.w, st.noise,
            self._footfalls, self._reflexes, self._cycles, self._frames, self.log_every,
            self.max_steps if max_steps is None else max_steps, ph.muscle_id, ph.belt_id,
            ph.knee_qpos, int(extra_steps))
        bad = ph.diverged()
        code = int(self._ts[S.TS_OUTCOME])
        if bad is not None or code < 0:
            where = self.context or f"of a trial starting {d0:.3f} S from the obstacle"
            raise SimulationError(
                f"physics diverged ({bad or 'non-finite state'}) at t = {self._ts[S.TS_T]:.3f} s "
                f"{where}")
        n_ff = min(n_ff, S.MAX_FOOTFALLS)
        n_rf = min(n_rf, S.MAX_REFLEXES)
        reflexes = [{"kind": REFLEX_NAMES[int(r[0])], "t": round(float(r[1]), 6),
                     "cycle": int(r[2])} for r in self._reflexes[:n_rf]]
        cyc = self._cycles[:n_cycles]
        return TrialResult(
            d0=d0,
            outcome=S.OUTCOME_NAMES[code] if code else "running",
            footfalls=[float(x) for x in self._footfalls[:n_ff]],
            reflexes=reflexes,
            bl=[float(x) for x in cyc[:, K.C_BL]],
            dbl=[float(x) for x in cyc[:, K.C_DBL]],
            physics_steps=int(end),
            frames=self._frames[:n_frames].copy() if self.log_every > 0 else None,
        )
