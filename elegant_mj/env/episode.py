"""One episode's bookkeeping and reward, shared by the dm_control and Gymnasium environments.

Per physics step, `episode_update` runs the batch runner's `sensing.monitor_step` (reflexes,
touchdowns, clear / fail / timeout) and then what only the RL task adds: the time the foot has
been in the air, the "fell" ending, and the reward terms of docs/ENV.md. `control_step` runs
k physics steps of one Gymnasium action in compiled code (the batch loop's order: set Lift,
gate the belt, `mj_step`, monitor), so that acting every 0.01 s costs little more than the
physics.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from elegant_mj.config import Config
from elegant_mj.controllers import REFLEX_NAMES
from elegant_mj.controllers._jit import njit
from elegant_mj.controllers.layout import numbered
from elegant_mj.sim import sensing as S
from elegant_mj.sim.native import MJ_STEP, call_model_data


class EpisodeSlots(NamedTuple):
    """Episode state es (beside the monitor's ts)."""

    air_s: int
    """Continuous time so far with the leg unsupported (foot off the belt, leg off the obstacle),
    s."""
    fell: int
    last_touchdown: int
    """Belt distance (S) at the last touchdown, or at the start."""
    swing_free_s: int
    fall_s: int


EPISODE = numbered(EpisodeSlots)
N_ES = len(EPISODE)


class RewardSlots(NamedTuple):
    """Reward terms; the weights w use the same order."""

    progress: int
    touch: int
    contact: int
    clear: int
    fail: int
    fall: int
    overswing: int
    time: int


REWARD = numbered(RewardSlots)
REWARD_TERMS = REWARD._fields
N_R = len(REWARD)

OUTCOMES = (*S.OUTCOME_NAMES, "fell")


def reward_weights(cfg: Config) -> np.ndarray:
    """The weights of REWARD_TERMS from `cfg.env` (all >= 0; costs are subtracted)."""
    e = cfg.env
    return np.array([e.reward_progress, e.reward_touch, e.reward_contact, e.reward_clear,
                     e.reward_fail, e.reward_fall, e.reward_overswing, e.reward_time])


@njit
def ended(ts: np.ndarray, es: np.ndarray) -> bool:
    return ts[S.MONITOR.outcome] != S.OUTCOME.running or es[EPISODE.fell] > 0.0


@njit
def episode_start(ts: np.ndarray, es: np.ndarray, sd: np.ndarray, idx: np.ndarray,
                  tp: np.ndarray) -> None:
    """After the reset's forward pass: the monitor's start and the RL task's own state."""
    S.monitor_reset(ts, sd, idx, tp)
    es[EPISODE.air_s] = 0.0
    es[EPISODE.fell] = 0.0
    es[EPISODE.last_touchdown] = ts[S.MONITOR.dist]


@njit
def episode_update(sd: np.ndarray, act_dot: np.ndarray, idx: np.ndarray, tp: np.ndarray,
                   ts: np.ndarray, footfalls: np.ndarray, reflexes: np.ndarray,
                   es: np.ndarray, w: np.ndarray, terms: np.ndarray) -> int:
    """Bookkeeping after one physics step; adds this step's reward terms to `terms` and
    returns the step's reflex event (0, pp or pe)."""
    reflex = S.monitor_step(sd, act_dot, idx, tp, ts, footfalls, reflexes)
    dt = tp[S.TRIAL_PARAM.dt]
    if ts[S.MONITOR.down] > 0.0 or ts[S.MONITOR.obs_found] > 0.0:
        # Supported: by the belt, or by the obstacle (the stall rule bounds that).
        es[EPISODE.air_s] = 0.0
    else:
        es[EPISODE.air_s] += dt
    if ts[S.MONITOR.touchdown] > 0.0:
        # The belt only moves in swing, so this is the length of the step that just landed.
        gain = es[EPISODE.last_touchdown] - ts[S.MONITOR.dist]
        terms[REWARD.progress] += w[REWARD.progress] * gain * tp[S.TRIAL_PARAM.stride_m]
        es[EPISODE.last_touchdown] = ts[S.MONITOR.dist]
    if reflex != 0:
        terms[REWARD.touch] -= w[REWARD.touch]
    terms[REWARD.contact] -= w[REWARD.contact] * ts[S.MONITOR.obs_force] * dt
    if es[EPISODE.air_s] > es[EPISODE.swing_free_s] + 0.5 * dt:
        terms[REWARD.overswing] -= w[REWARD.overswing] * dt
    terms[REWARD.time] -= w[REWARD.time] * dt
    outcome = ts[S.MONITOR.outcome]
    if outcome == S.OUTCOME.cleared:
        terms[REWARD.clear] += w[REWARD.clear]
    elif outcome == S.OUTCOME.failed:
        terms[REWARD.fail] -= w[REWARD.fail]
    elif outcome == S.OUTCOME.running and es[EPISODE.air_s] >= es[EPISODE.fall_s] - 0.5 * dt:
        es[EPISODE.fell] = 1.0
        terms[REWARD.fall] -= w[REWARD.fall]
    return reflex


@njit
def physics_step(step_fn: int, m_ptr: int, d_ptr: int, sd: np.ndarray, ctrl: np.ndarray,
                 act_dot: np.ndarray, idx: np.ndarray, tp: np.ndarray, ts: np.ndarray,
                 footfalls: np.ndarray, reflexes: np.ndarray, es: np.ndarray, w: np.ndarray,
                 terms: np.ndarray, lift: float, muscle: int, belt: int) -> int:
    """One physics step at `lift`, in the batch loop's order: set Lift, gate the belt,
    `mj_step`, then the monitor and reward (`episode_update`); returns the reflex event."""
    ctrl[muscle] = lift
    ctrl[belt] = S.belt_command(ts[S.MONITOR.down], tp)
    call_model_data(step_fn, m_ptr, d_ptr)
    return episode_update(sd, act_dot, idx, tp, ts, footfalls, reflexes, es, w, terms)


@njit
def control_step(step_fn: int, m_ptr: int, d_ptr: int, sd: np.ndarray, ctrl: np.ndarray,
                 act_dot: np.ndarray, idx: np.ndarray, tp: np.ndarray, ts: np.ndarray,
                 footfalls: np.ndarray, reflexes: np.ndarray, es: np.ndarray, w: np.ndarray,
                 terms: np.ndarray, lift: float, n_sub: int, muscle: int, belt: int) -> int:
    """Up to `n_sub` physics steps at constant Lift (fewer if the episode ends); returns the
    last reflex event among them (0 if none). `step_fn` is `native.MJ_STEP`: an argument, so
    that the compiled code caches across processes."""
    event = 0
    for _ in range(n_sub):
        r = physics_step(step_fn, m_ptr, d_ptr, sd, ctrl, act_dot, idx, tp, ts, footfalls,
                         reflexes, es, w, terms, lift, muscle, belt)
        if r != 0:
            event = r
        if ended(ts, es):
            break
    return event


class Episode:
    """The arrays of one environment's current episode and what they mean."""

    def __init__(self, cfg: Config, physics: Any) -> None:
        self.ts = np.zeros(S.N_TS)
        self.es = np.zeros(N_ES)
        period = cfg.controller.period
        self.es[EPISODE.swing_free_s] = cfg.env.swing_free_cycles * period
        self.es[EPISODE.fall_s] = cfg.env.fall_cycles * period
        self.limits = self.es[EPISODE.swing_free_s:].copy()
        self.footfalls = np.zeros(S.MAX_FOOTFALLS)
        self.reflexes = np.zeros((S.MAX_REFLEXES, 3))
        self.w = reward_weights(cfg)
        self.terms = np.zeros(N_R)
        """Reward terms of the current step (the caller zeroes them before each step)."""
        self.totals = np.zeros(N_R)
        """Reward terms summed over the episode so far."""
        self.d0 = float("nan")
        self.physics = physics

    def start(self, d0: float) -> None:
        """Call once the reset's forward pass has run (the sensors are valid)."""
        ph = self.physics
        self.d0 = float(d0)
        self.es[EPISODE.swing_free_s:] = self.limits
        episode_start(self.ts, self.es, ph.sd, ph.idx, ph.tp)
        self.terms[:] = 0.0
        self.totals[:] = 0.0

    def update(self) -> int:
        """After one physics step taken by someone else (dm_control's Environment)."""
        ph = self.physics
        self.terms[:] = 0.0
        r = episode_update(ph.sd, ph.act_dot, ph.idx, ph.tp, self.ts, self.footfalls,
                           self.reflexes, self.es, self.w, self.terms)
        self.totals += self.terms
        return r

    def step(self, lift: float, n_sub: int) -> int:
        """`n_sub` physics steps at `lift`, compiled."""
        ph = self.physics
        self.terms[:] = 0.0
        r = control_step(MJ_STEP, ph.model.ptr._address, ph.data.ptr._address, ph.sd, ph.ctrl,
                         ph.act_dot, ph.idx, ph.tp, self.ts, self.footfalls, self.reflexes,
                         self.es, self.w, self.terms, lift, n_sub, ph.muscle_id, ph.belt_id)
        self.totals += self.terms
        return r

    # ---- what the arrays say -------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return not ended(self.ts, self.es)

    @property
    def outcome(self) -> str:
        if self.es[EPISODE.fell] > 0.0:
            return "fell"
        return S.OUTCOME_NAMES[int(self.ts[S.MONITOR.outcome])]

    @property
    def truncated(self) -> bool:
        """A timeout says nothing about the value of the state it stopped in."""
        return self.outcome == "timeout"

    @property
    def steps(self) -> int:
        return int(self.ts[S.MONITOR.step])

    @property
    def episode_return(self) -> float:
        return float(self.totals.sum())

    def reward(self) -> float:
        """This step's reward: the sum of its terms."""
        return float(self.terms.sum())

    def step_terms(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(REWARD_TERMS, self.terms, strict=True)}

    def total_terms(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(REWARD_TERMS, self.totals, strict=True)}

    def footfalls_list(self) -> list[float]:
        """Touchdowns so far, signed distance from the foot to the near face, S."""
        n = min(int(self.ts[S.MONITOR.n_footfalls]), S.MAX_FOOTFALLS)
        return [float(x) for x in self.footfalls[:n]]

    def reflexes_list(self) -> list[dict[str, Any]]:
        """Reflex events so far, in the format of `trials.jsonl`."""
        n = min(int(self.ts[S.MONITOR.n_reflex]), S.MAX_REFLEXES)
        return [{"kind": REFLEX_NAMES[int(r[0])], "t": round(float(r[1]), 6),
                 "cycle": int(r[2])} for r in self.reflexes[:n]]

    def record(self, episode: int) -> dict[str, Any]:
        """The episode's summary: start, outcome, return, steps, reflexes, footfalls, terms."""
        reflexes = self.reflexes_list()
        return {"episode": episode, "d0": self.d0, "outcome": self.outcome,
                "return": self.episode_return, "steps": self.steps,
                "sim_time_s": round(float(self.ts[S.MONITOR.t]), 6), "error": bool(reflexes),
                "reflexes": reflexes, "footfalls": self.footfalls_list(),
                "reward_terms": self.total_terms()}
