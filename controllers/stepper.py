"""The elegant-stepping controller: CPG + range encoder + STM + BLN + learning, one step at a time.

`controller_step` is the whole controller for one time step on flat arrays; the batch runner's
compiled loop calls it inline, and `ElegantStepper.act` calls the very same function, so a
policy rollout and a batch run compute the same numbers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from . import layout as L
from ._jit import njit
from .bln import bl_update, bln_drive, stm_update, trace_update
from .cpg import advance_phase, burst_shape, phase_pulse
from .encoder import encode_cell, range_to_strides
from .learning import learn


@dataclass
class StepperParams:
    """Numbers the controller needs, in the controller's own units (s, fractions of P, S, m).

    Every field is required: the defaults live in one place, `elegant_mj.config`
    (`ControllerConfig`), and `elegant_mj.sim.params.stepper_params(cfg, calibration)` builds
    this from a configuration. Fields named as in `ControllerConfig` mean the same thing there.
    """

    dt: float
    """Controller step, s: the physics step (`model.timestep`)."""
    stride_m: float
    """Nominal stride S, m (measured by calibration): converts the range reading to strides."""
    amp: float
    """Lift amplitude that gives the nominal peak foot height (calibrated)."""
    amp_reflex: float
    """Lift amplitude of a swing under the lift reflex (calibrated)."""
    amp_pp: float
    """Lift of the paw-placement response (calibrated)."""
    range_offset_m: float
    """Distance from the foot to the rangefinder site, m (measured on the model)."""
    period: float
    softness: float
    pp_hold: float
    tonic_bl: float
    bl_min: float
    bl_max: float
    authority: float
    tau_bl: float
    tau_stm: float
    tau_act: float
    cell_width: float
    n_cells: int
    learning_rate: float
    epsilon: float
    lift_reflex_range: float
    phase_pulse: float
    trace_synapse: bool
    """The literal eq. 4 trace source s_i = w_i x_STM (`controller.trace_source = "synapse"`)."""
    learn: bool
    """Apply eq. 7 on reflexes; False freezes the weights."""
    range_noise: float
    """Standard deviation of the range noise, S. Drawn per trial, not part of the vector."""
    range_dropout: float
    """Probability that a reading says "nothing in sight". Drawn per trial, not packed."""
    range_bias: float
    """Relative range bias b: d' = (1 + b) d + noise."""
    gate: int
    """Gate of eq. 2, a `layout.GATE` code (`controller.gate`)."""
    gate_gain: float
    """g while the "phase" or "swing" gate is open: scaled to the stance gate's drive
    (`elegant_mj.sim.gating`), or 1."""
    eligibility_none: bool
    """x_act = x_STM at the reflex instead of the trace of eq. 4 (`controller.eligibility`)."""

    def vector(self) -> np.ndarray:
        """The packed parameter vector p of the compiled loop (indices in `layout`)."""
        p = np.zeros(L.N_PARAMS)
        for name, i in L.PARAM_INDEX.items():
            p[i] = float(getattr(self, name))
        return p

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class ControllerArrays(NamedTuple):
    """The controller's arrays as the compiled loops take them (`ElegantStepper.arrays`):
    parameters (`layout.PARAM`), state (`layout.STATE`), STM, eligibility traces, weights and
    the trial's range noise per step."""

    p: np.ndarray
    s: np.ndarray
    stm: np.ndarray
    trace: np.ndarray
    w: np.ndarray
    noise: np.ndarray


_UNPACKED = {"range_noise", "range_dropout"}
if {f.name for f in fields(StepperParams)} - _UNPACKED != set(L.PARAM_INDEX):
    raise ImportError("StepperParams and layout.PARAM_INDEX disagree")  # pragma: no cover


@njit
def controller_reset(p: np.ndarray, s: np.ndarray, stm: np.ndarray, act: np.ndarray) -> None:
    """Start of a trial: phase 0, bl = T_bl, STM and traces cleared. Weights are kept."""
    s[:] = 0.0
    s[L.STATE.bl] = min(max(p[L.PARAM.tonic_bl], p[L.PARAM.bl_min]), p[L.PARAM.bl_max])
    s[L.STATE.amp] = p[L.PARAM.amp]
    s[L.STATE.cell] = -1.0
    s[L.STATE.burst_on] = 1.0
    s[L.STATE.burst_len] = -1.0
    stm[:] = 0.0
    act[:] = 0.0


@njit
def stm_gate(p: np.ndarray, phi: float, foot_down: float) -> float:
    """g(t) of eq. 2 for this step (MODEL.md §7): stance (default), the Phase pulse,
    continuous, or swing; the pulse and swing gates are open at `PARAM.gate_gain`."""
    mode = int(p[L.PARAM.gate])
    if mode == L.GATE.stance:
        return 1.0 if foot_down > 0.5 else 0.0
    if mode == L.GATE.phase:
        return p[L.PARAM.gate_gain] if phi < p[L.PARAM.phase_pulse] else 0.0
    if mode == L.GATE.continuous:
        return 1.0
    return p[L.PARAM.gate_gain] if foot_down <= 0.5 else 0.0


def dbl_bound(p: np.ndarray) -> float:
    """The largest |Delta bl| the BLN can output (eq. 5), from the parameters p.

    STM starts at 0 and each step of eq. 2 is a convex mix (dt <= tau_STM) of x and a one-hot
    drive of height g, so x_i >= 0 and sum_i x_i <= g_max throughout. Eq. 7 renormalises w to
    ||w|| = 1 (w = 0 before the first reflex), so |w_i| <= 1, and |Delta bl| = |sum_i w_i x_i|
    <= max_i |w_i| sum_i x_i <= g_max. (Cauchy-Schwarz gives the same: ||x||_2 <= sum_i x_i.)
    The bound is reached by w = e_i with x_i -> g_max (a long stance in cell i). g_max is 1 for
    the stance and continuous gates, `PARAM.gate_gain` for the phase and swing gates."""
    mode = int(p[L.PARAM.gate])
    if mode in (L.GATE.phase, L.GATE.swing):
        return float(p[L.PARAM.gate_gain])
    return 1.0


@njit
def controller_sense(p: np.ndarray, s: np.ndarray, stm: np.ndarray, act: np.ndarray,
                     w: np.ndarray, range_m: float, foot_down: float, reflex: int,
                     noise: float) -> float:
    """The first half of a step, up to the BLN's input: learning on this step's reflex
    (eq. 7) and the paw-placement trigger, encoding (§3.2), STM (eq. 2) and traces (eq. 4).
    Returns the range d in strides (-1: nothing in sight), which `controller_drive` needs."""
    t = s[L.STATE.time]
    if reflex != 0:
        if p[L.PARAM.learn] > 0.0:
            delta = 1.0 if reflex == L.REFLEX.pp else -1.0
            # No eligibility trace: credit goes to the cells in STM at the reflex itself.
            elig = stm if p[L.PARAM.eligibility_none] > 0.0 else act
            learn(w, elig, delta, p[L.PARAM.learning_rate], p[L.PARAM.epsilon])
        if reflex == L.REFLEX.pp:
            s[L.STATE.pp_active] = 1.0
            s[L.STATE.pp_until] = t + p[L.PARAM.pp_hold]

    d = range_to_strides(range_m, p[L.PARAM.range_offset_m], p[L.PARAM.stride_m], noise,
                         p[L.PARAM.range_bias])
    cell = encode_cell(d, p[L.PARAM.cell_width], int(p[L.PARAM.n_cells]))
    s[L.STATE.cell] = cell

    stm_update(stm, cell, stm_gate(p, s[L.STATE.phi], foot_down), p[L.PARAM.dt], p[L.PARAM.tau_stm])
    trace_update(act, stm, w, p[L.PARAM.dt], p[L.PARAM.tau_act], p[L.PARAM.trace_synapse] > 0.0)
    return d


@njit
def controller_drive(p: np.ndarray, s: np.ndarray, dbl: float, d: float) -> float:
    """The second half of a step, from the BLN's input Delta bl (eq. 5) on: bl (eq. 6), the
    CPG (Fig. 2) with the lift reflex (which looks at `d`, the range in strides) and the
    paw-placement response. Returns Lift. `controller_step` feeds it sum_i w_i x_i^STM; the
    task `elegant_mj/SteppingBL-v0` feeds it a learner's action instead."""
    dt = p[L.PARAM.dt]
    t = s[L.STATE.time]
    s[L.STATE.dbl] = dbl
    bl = bl_update(s[L.STATE.bl], dbl, dt, p[L.PARAM.tau_bl], p[L.PARAM.authority],
                   p[L.PARAM.tonic_bl], p[L.PARAM.bl_min], p[L.PARAM.bl_max])
    s[L.STATE.bl] = bl

    soft = p[L.PARAM.softness]
    phi_old = s[L.STATE.phi]
    phi, wrapped = advance_phase(phi_old, dt, p[L.PARAM.period])
    if wrapped:
        s[L.STATE.cycle] += 1.0
    onset = 1.0 - 0.5 * soft
    if phi_old < onset <= phi:
        # Burst onset: the lift reflex looks once, for the whole coming swing.
        reflex_on = 0.0 <= d < p[L.PARAM.lift_reflex_range]
        s[L.STATE.lift_reflex] = 1.0 if reflex_on else 0.0
        s[L.STATE.amp] = p[L.PARAM.amp_reflex] if reflex_on else p[L.PARAM.amp]
        s[L.STATE.burst_on] = 1.0
        s[L.STATE.burst_len] = -1.0
    if s[L.STATE.burst_on] > 0.0 and bl <= phi < onset:
        # The burst's half-amplitude point: this cycle's effective burst length.
        s[L.STATE.burst_on] = 0.0
        s[L.STATE.burst_len] = bl
        s[L.STATE.burst_dbl] = dbl
    s[L.STATE.phi] = phi

    lift = s[L.STATE.amp] * burst_shape(phi, bl, soft)
    if s[L.STATE.pp_active] > 0.0:
        if t >= s[L.STATE.pp_until] and s[L.STATE.burst_on] == 0.0:
            s[L.STATE.pp_active] = 0.0
        elif lift < p[L.PARAM.amp_pp]:
            lift = p[L.PARAM.amp_pp]
    s[L.STATE.lift] = lift
    s[L.STATE.phase] = phase_pulse(phi, p[L.PARAM.phase_pulse])
    s[L.STATE.time] = t + dt
    s[L.STATE.step] += 1.0
    return lift


@njit
def controller_step(p: np.ndarray, s: np.ndarray, stm: np.ndarray, act: np.ndarray,
                    w: np.ndarray, range_m: float, foot_down: float, reflex: int,
                    noise: float) -> float:
    """Advance the controller by one step of p[PARAM.dt] and return Lift (the muscle command).

    Order within the step: learning on this step's reflex (eq. 7), encoding (§3.2), STM (eq. 2),
    traces (eq. 4) (`controller_sense`), then the BLN (eqs. 3, 5, 6), the CPG (Fig. 2) with the
    lift reflex and the paw-placement response (`controller_drive`).
    """
    d = controller_sense(p, s, stm, act, w, range_m, foot_down, reflex, noise)
    return controller_drive(p, s, bln_drive(w, stm), d)


def trial_noise(out: np.ndarray, seed: int, trial: int, sigma: float, dropout: float) -> None:
    """Fill `out` with one trial's per-reading vision faults, drawn from (seed, trial) only.

    out[k] is the additive range error of reading k, S (sigma xi, xi ~ N(0, 1)), or NaN where
    the reading drops out ("nothing in sight", probability `dropout`). The Gaussian draws come
    first, so adding dropout leaves the noise of the readings that remain unchanged. Without
    faults `out` is left as it is (zeros).
    """
    if sigma <= 0.0 and dropout <= 0.0:
        return
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED, trial]))
    n = out.shape[0]
    if sigma > 0.0:
        out[:] = rng.normal(0.0, sigma, n)
    else:
        out[:] = 0.0
    if dropout > 0.0:
        out[rng.random(n) < dropout] = np.nan


class ElegantStepper:
    """The elegant-stepping controller as a policy: `reset()`, then `act(observation) -> Lift`.

    The observation is a mapping with at least `range` (rangefinder reading, m; negative when
    nothing is in sight), `foot_down` (0 or 1) and `reflex` (0 none, 1 pp, 2 pe), as the
    dm_control environment gives it. Weights persist across `reset()`: learning carries over
    from trial to trial. Range noise, if any, is drawn from a generator seeded by `seed`.
    """

    def __init__(self, params: StepperParams, weights: np.ndarray | None = None,
                 seed: int = 0, max_steps: int = 1 << 16) -> None:
        self.params = params
        self.p = params.vector()
        n = params.n_cells
        if weights is None:
            self.w = np.zeros(n)
        else:
            w = np.asarray(weights, dtype=np.float64)
            if w.shape != (n,):
                raise ValueError(f"weights have shape {w.shape}, expected ({n},)")
            self.w = w.copy()
        self.s = np.zeros(L.N_STATE)
        self.stm = np.zeros(n)
        self.act_trace = np.zeros(n)
        self.max_steps = max_steps
        self.seed = seed
        self.trials_started = 0
        """Trials begun so far; trial k's range noise depends only on (seed, k)."""
        self.noise = np.zeros(max_steps)
        self._k = 0
        controller_reset(self.p, self.s, self.stm, self.act_trace)

    def reset(self) -> None:
        """Start a trial. Draws this trial's range noise, clears STM, traces and the CPG."""
        controller_reset(self.p, self.s, self.stm, self.act_trace)
        trial_noise(self.noise, self.seed, self.trials_started, self.params.range_noise,
                    self.params.range_dropout)
        self.trials_started += 1
        self._k = 0

    def act(self, observation: Any) -> np.ndarray:
        """One control step. Returns the Lift command as a 1-element array (the action)."""
        k = self._k
        noise = self.noise[k] if k < self.max_steps else 0.0
        self._k = k + 1
        lift = controller_step(
            self.p, self.s, self.stm, self.act_trace, self.w,
            float(np.asarray(observation["range"]).reshape(-1)[0]),
            float(np.asarray(observation["foot_down"]).reshape(-1)[0]),
            int(np.asarray(observation["reflex"]).reshape(-1)[0]), noise)
        return np.array([lift])

    @property
    def arrays(self) -> ControllerArrays:
        return ControllerArrays(self.p, self.s, self.stm, self.act_trace, self.w, self.noise)

    @property
    def bl(self) -> float:
        return float(self.s[L.STATE.bl])

    @property
    def weights(self) -> np.ndarray:
        return self.w
