"""The stepping task in the BLN's own action space: `elegant_mj/SteppingBL-v0`.

    import gymnasium as gym
    import elegant_mj.env  # registers the id
    env = gym.make("elegant_mj/SteppingBL-v0", obstacle_scale=1.2)

The built-in controller runs as in the batch runner (CPG, lift reflex, paw-placement response;
`controllers.controller_sense` and `controller_drive`), but the BLN's input Delta bl of eq. 5
is the action instead of sum_i w_i x_i^STM. The action is bounded as the BLN's own output is:
|Delta bl| <= g_max (`controllers.dbl_bound`: 1 with the stance gate), and that range moves
bl's set-point T_bl - a_bl Delta bl over [-0.25, 0.75], beyond both clips [0.05, 0.55].

Decisions (`decision`): "stance" (default) takes one action per stance, at the touchdown that
starts it (and at the episode's start), held until the next touchdown, or for at most two CPG
periods if none comes; "step" takes one every `control_timestep` (default one physics step).
Observation: the STM vector x^STM (n_cells), the rangefinder reading (m, -1: nothing in
sight) and the CPG phase. The reward is docs/ENV.md's, summed over the action's span. The
episode, spaces and info are tabled in docs/ENV.md.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from elegant_mj.controllers import ElegantStepper, dbl_bound
from elegant_mj.controllers import layout as L
from elegant_mj.env.bl_span import bl_span, sense_now
from elegant_mj.env.gym_env import SteppingEnv
from elegant_mj.env.policy import max_steps
from elegant_mj.errors import ConfigError, SimulationError
from elegant_mj.sim import sensing as S
from elegant_mj.sim.calibration import params_for
from elegant_mj.sim.native import MJ_STEP

DECISIONS = ("stance", "step")
STANCE_SPAN_CYCLES = 2.0
"""With decision="stance", an action without a touchdown ends after this many CPG periods (a
foot that never lifts). Touchdown to touchdown is one period on the belt (500 steps at
0.002 s) and a few steps more over the obstacle, so one period would cut real spans."""

class SteppingBLEnv(SteppingEnv):
    """One trial per episode; the action is Delta bl in [-g_max, g_max] (float32, (1,))."""

    RESET_OPTIONS: ClassVar[tuple[str, ...]] = ("d0", "trial")

    def __init__(self, obstacle_scale: float | None = None, decision: str = "stance",
                 control_timestep: float | None = None, render_mode: str | None = None,
                 **options: Any) -> None:
        if decision not in DECISIONS:
            raise ConfigError(f"decision must be one of {', '.join(DECISIONS)}, got "
                              f"{decision!r}")
        if decision == "stance" and control_timestep is not None:
            raise ConfigError("control_timestep applies to decision='step' only; with "
                              "'stance' an action lasts from one touchdown to the next")
        super().__init__(obstacle_scale, control_timestep=control_timestep,
                         render_mode=render_mode, **options)
        if decision == "step" and control_timestep is None:
            # One physics step per action: the BLN's own rate.
            self.n_sub = 1
            self.cfg.env.control_timestep = self.cfg.model.timestep
        self.decision = decision
        self.until_touchdown = decision == "stance"
        self.n_max = self.n_sub if decision == "step" else \
            round(STANCE_SPAN_CYCLES * self.cfg.controller.period / self.cfg.model.timestep)
        """Physics steps an action lasts at most."""
        params = params_for(self.cfg, self.calibration)
        params.learn = False  # the action replaces the BLN; its weights are not used
        self.controller = ElegantStepper(params, seed=self.cfg.run.seed,
                                         max_steps=max_steps(self.cfg))
        self.dbl_max = dbl_bound(self.controller.p)
        n = params.n_cells
        self._sense = np.zeros(1)
        self.action_space = gym.spaces.Box(-self.dbl_max, self.dbl_max, (1,),
                                           dtype=np.float32)
        lo, hi = self.physics.observation_bounds()
        low = np.concatenate([np.zeros(n), [lo[0], 0.0]]).astype(np.float32)
        high = np.concatenate([np.full(n, self.dbl_max), [hi[0], 1.0]]).astype(np.float32)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    # ---- Gymnasium API -----------------------------------------------------------------------
    def _on_reset(self, options: dict[str, Any]) -> None:
        """The controller's start (phase 0, bl = T_bl, STM cleared) and its first sense.
        Range noise, if configured, is the batch runner's for trial `options["trial"]` (with
        seed run.seed), else drawn from `np_random`."""
        c = self.controller
        if "trial" in options:
            k = options["trial"]
            if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0:
                raise ConfigError(f"reset option trial must be an integer >= 0, got {k!r}")
            c.seed, c.trials_started = self.cfg.run.seed, int(k)
        else:
            c.seed, c.trials_started = int(self.np_random.integers(2**62)), 0
        c.reset()
        ph = self.physics
        sense_now(c.p, c.s, c.stm, c.act_trace, c.w, c.noise, ph.sd, ph.idx, self.episode.ts,
                  0, self._sense)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return self._span(self._checked_action(action), self.n_max, self.until_touchdown, None)

    def run_frozen_bln(self, weights: np.ndarray) -> tuple[float, dict[str, Any]]:
        """The rest of the episode (after `reset`) with the built-in controller's own Delta bl
        = sum_i w_i x_i^STM and frozen `weights`, in one compiled call: the batch runner's
        trial with `learn=False`, plus the reward. Returns the episode's return and record."""
        if not self._ready:
            raise RuntimeError("call reset() before run_frozen_bln()")
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != self.controller.stm.shape or not np.all(np.isfinite(w)):
            raise ValueError(f"weights must be {self.controller.stm.shape[0]} finite numbers")
        self._span(0.0, self.controller.max_steps, False, np.ascontiguousarray(w))
        return self.episode.episode_return, self.episode.record(0)

    def _span(self, dbl: float, n_max: int, until_touchdown: bool,
              frozen: np.ndarray | None) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One action's span (`bl_span`) at `dbl`, or with the frozen BLN's own Delta bl."""
        ep, ph, c = self.episode, self.physics, self.controller
        before = ep.steps
        ep.terms[:] = 0.0
        event = bl_span(MJ_STEP, ph.model.ptr._address, ph.data.ptr._address, ph.sd, ph.ctrl,
                        ph.act_dot, ph.idx, ph.tp, ep.ts, ep.footfalls, ep.reflexes, ep.es,
                        ep.w, ep.terms, c.p, c.s, c.stm, c.act_trace, c.w, c.noise,
                        self._sense, dbl, n_max, until_touchdown, ph.muscle_id, ph.belt_id,
                        c.w if frozen is None else frozen, frozen is not None)
        return self._finish(event, before)

    def _finish(self, event: int, before: int
                ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ep, ph = self.episode, self.physics
        ep.totals += ep.terms
        self._last_steps = ep.steps - before
        problem = ph.diverged()
        if problem is not None:
            self._ready = False
            raise SimulationError(f"physics diverged ({problem}) at t = {ph.data.time:.3f} s "
                                  f"(d0 = {ep.d0:.3f} S)")
        truncated = ep.truncated
        terminated = not ep.running and not truncated
        if terminated or truncated:
            self._ready = False
        return self._observation(), ep.reward(), terminated, truncated, self._info(event)

    # ---- helpers ---------------------------------------------------------------------------
    @property
    def stm(self) -> np.ndarray:
        """x^STM as the next action meets it (float64, the controller's own array)."""
        return self.controller.stm

    def _observation(self) -> np.ndarray:
        c = self.controller
        n = c.stm.shape[0]
        out = np.empty(n + 2, dtype=np.float32)
        out[:n] = c.stm
        out[n] = self.physics.sd[self.physics.idx[S.SENSOR.range]]
        out[n + 1] = c.s[L.STATE.phi]
        return out

    def _info(self, event: int) -> dict[str, Any]:
        info = super()._info(event)
        s = self.controller.s
        info["bl"] = float(s[L.STATE.bl])
        info["cycle"] = int(s[L.STATE.cycle])
        return info
