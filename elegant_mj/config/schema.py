"""The configuration tree: one dataclass per section, every default documented with its unit and
where it comes from, and the valid range or choices of every field.

`docs/MODEL_DEVIATIONS.md` lists the defaults that differ from the paper and why.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ModelConfig:
    """Mechanics (MODEL.md §2). Lengths are in paper units u unless a field says otherwise."""

    unit_length: float = 0.05
    """Metres per paper unit u. 0.05 m makes the hip 0.30 m high: a cat-sized hindlimb."""
    timestep: float = 0.002
    """MuJoCo step, s. The controller is stepped every physics step with this dt."""
    tau_flex: float = 0.03
    """Muscle time constant of eq. 1, s (paper: 5.0 = 5 Euler steps of 0.01 s = 0.05 s of lag
    from Lift to foot height). The servo and stance preload add about 0.03 s of their own, so
    0.03 s here gives the paper's total Lift-to-foot lag (docs/MODEL_DEVIATIONS.md)."""
    belt_speed: float = 4.0
    """Belt speed toward the leg while the foot is in the air, u/s (the paper's dx/dt = 4 F)."""
    belt_force_limit: float = 5.0
    """Belt actuator force limit, N: an obstacle that hits the leg stalls the belt."""
    servo_kp: float = 60.0
    """Hip position-servo stiffness, N m/rad: drives q to Flex."""
    servo_kv: float = 1.2
    """Hip position-servo damping, N m s/rad."""
    stance_preload: float = 0.1
    """Servo set-point offset, rad: at Flex = 0 the servo holds the leg on its q = 0 stop, as
    body weight would; the foot lifts once Flex exceeds it."""


@dataclass
class WorldConfig:
    """Which simulator runs the trials (MODEL.md §8; docs/KINEMATIC.md). The controller, the
    trial protocol and every analysis are the same in both."""

    kind: str = "physical"
    """"physical": the MuJoCo leg on its treadmill (`model.*`); "kinematic": the paper's own
    world, a kinematic leg whose foot passes through the obstacle."""
    timestep: float = 0.01
    """Kinematic world: the Euler step, s (the paper's Appendix: dt = 0.01). The controller
    runs once per step. The physical world steps at model.timestep instead."""
    ground_tolerance: float = 3e-3
    """Kinematic world: the foot is down when its height is at most this, u. Flex decays
    exponentially in stance, so touchdown never converges as the tolerance shrinks (each
    decade delays it by 1-3 Euler steps); 3e-3 u lands the foot at the physical leg's
    touchdown phase at the defaults (docs/KINEMATIC.md; tests/test_kinematic.py measures it)."""
    pp_response: bool = False
    """Kinematic world: a paw-placement reflex also lifts the paw (`controller.pp_*`), as the
    physical leg's does. Off: the reflex is only the teaching signal, as in the paper."""
    literal_readings: bool = True
    """Kinematic world: run a literal constant of the paper that cannot run even there under
    its declared reading (`elegant_mj.sim.literals`). False runs it as it is."""


@dataclass
class ControllerConfig:
    """CPG, range encoder, STM, BLN and learning (MODEL.md §3)."""

    period: float = 1.0
    """CPG period P, s."""
    softness: float = 0.05
    """Width of the Lift ramps, fraction of P."""
    tonic_bl: float = 0.25
    """Tonic burst length T_bl, fraction of P (paper: 0.25)."""
    bl_min: float = 0.05
    """Lower clip of bl (paper: bl- = 0.3; see deviations)."""
    bl_max: float = 0.55
    """Upper clip of bl (paper: bl+ = 0.3; see deviations)."""
    authority: float = 0.5
    """BLN authority a_bl of eq. 6 (paper: 0.5)."""
    tau_bl: float = 1.0 / 3.0
    """BLN time constant, s (paper: 1/3)."""
    tau_stm: float = 1.0
    """STM time constant of eq. 2, s (paper: 1.0)."""
    tau_act: float = 1.0
    """Eligibility-trace time constant of eq. 4, s (paper: 1.0)."""
    n_cells: int = 40
    """Range-encoder cells N (paper: not given; Fig. 7 shows indices up to about 30)."""
    cell_width: float = 0.1
    """Width of one range cell, nominal strides S (paper: 0.1)."""
    learning_rate: float = 0.3
    """a_act of eq. 7 (paper: 0.0005). Calibrated by `experiments/calibrate_learning.py`."""
    epsilon: float = 2.5
    """epsilon of eq. 7 (paper: 0.1). Calibrated by `experiments/calibrate_learning.py`:
    a larger epsilon keeps the rule from feeding only the weights that are already large."""
    trace_source: str = "stm"
    """What the eligibility trace of eq. 4 follows: "stm" (x_STM, default) or "synapse"
    (s_i = w_i x_STM, the paper's literal eq. 4, which never leaves 0 from w = 0)."""
    peak_height: float = 1.0
    """Peak foot height at the largest bl without the lift reflex, u. Sets the Lift amplitude."""
    lift_reflex_height: float = 2.0
    """Peak foot height of a swing started within `lift_reflex_range` of the obstacle, u
    (MODEL.md: 1.5). 2.0 widens the physical leg's clearance window at scale 1.2 from about
    0.17 S to 0.23 S, near the kinematic model's (experiments/clearance_window.py)."""
    lift_reflex_range: float = 1.0
    """Range below which the lift reflex fires at burst onset, S."""
    pp_lift_height: float = 2.5
    """Paw-placement response: the extra flexion targets this foot height, u."""
    pp_hold: float = 0.15
    """Paw-placement response lasts at least this long, s (or to the burst end if later)."""
    phase_pulse: float = 0.02
    """Width of the CPG's Phase pulse at cycle start, fraction of P."""
    range_noise: float = 0.0
    """Vision fault: SD sigma of Gaussian noise added to every range reading, S. Per reading
    d' = (1 + range_bias) d + sigma xi, xi ~ N(0, 1), drawn from (run.seed, trial) (MODEL.md §7)."""
    range_dropout: float = 0.0
    """Vision fault: probability p that a reading says "nothing in sight", per reading, drawn
    from (run.seed, trial) like the noise."""
    range_bias: float = 0.0
    """Vision fault: relative distance bias b, d' = (1 + b) d (e.g. -0.1: obstacles look 10 %
    nearer)."""
    gate: str = "stance"
    """Gate g(t) of eq. 2 (MODEL.md §7): "stance" (g = 1 while the foot is down; the paper's
    convention), "phase" (the CPG's Phase pulse at the start of each cycle), "continuous"
    (g = 1 always: STM follows the current range) or "swing" (the foot in the air)."""
    gate_scaled: bool = True
    """Scale the "phase" and "swing" gates so that their integral over a nominal cycle equals
    the stance gate's (measured on the obstacle-free belt), so that a gate ablation tests the
    timing of the gate and not the drive. No effect on "stance" and "continuous"."""
    eligibility: str = "trace"
    """Eligibility of eq. 7: "trace" (x_act of eq. 4) or "none" (x_act = x_STM at the instant
    of the reflex, the limit tau_act -> 0)."""


@dataclass
class TrialConfig:
    """The trial protocol (MODEL.md §4)."""

    scale: float = 1.2
    """Obstacle scale: the box is 0.2 scale u wide and 1.0 scale u high (paper: 0.2-1.5)."""
    d0_min: float = 6.0
    """Nearest start distance of the foot from the obstacle's near face, S."""
    d0_max: float = 7.0
    """Farthest start distance, S."""
    timeout_cycles: int = 25
    """A trial that has not ended after this many CPG cycles is a timeout."""
    debounce: float = 0.03
    """A contact must be absent this long, s, before a new contact episode (and reflex) starts."""
    stall_cycles: float = 3.0
    """Continuous obstacle contact this long, in cycles, ends the trial as "failed"."""


@dataclass
class CourseConfig:
    """Cluttered terrain (MODEL.md §7): a course of several obstacles, new every trial.

    With `enabled`, trial.scale is not used: each trial draws the number of obstacles, their
    heights and the gaps between them from (run.seed, trial). The first near face starts
    trial.d0_min-d0_max S ahead, as for one obstacle; the trial ends at the first touchdown past
    the last obstacle's far face."""

    enabled: bool = False
    """Run courses instead of the single obstacle of trial.scale."""
    min_obstacles: int = 5
    """Fewest obstacles in a course."""
    max_obstacles: int = 10
    """Most obstacles in a course (the model holds this many boxes; unused ones are parked)."""
    height_min: float = 0.4
    """Lowest obstacle, u (scale = height / 1.0 u; the box is 0.2 scale u wide)."""
    height_max: float = 1.4
    """Highest obstacle, u."""
    gap_min: float = 2.0
    """Shortest gap from one obstacle's far face to the next one's near face, S."""
    gap_max: float = 8.0
    """Longest gap, S."""
    timeout_per_stride: float = 1.5
    """Extra cycles before a timeout per stride S of course length (first near face to last far
    face), on top of trial.timeout_cycles: the leg covers about 1 S per cycle."""


@dataclass
class RunConfig:
    """One learning run."""

    trials: int = 150
    """Learning cycles (trials) in the run."""
    seed: int = 0
    """Seed of start distances and range noise."""


@dataclass
class LogConfig:
    """MCAP logging."""

    mcap: bool = False
    """Write an MCAP log of the run."""
    rate_hz: float = 50.0
    """Logged frames per simulated second (every k-th physics step, k = 1/(rate dt)). 50 Hz:
    Lichtblick warns about topics above 60 Hz, a screen shows at most 60 frames a second, and
    at 100 Hz logging costs about 0.28 of the closed loop's CPU time, 0.16-0.18 at 50 Hz
    (docs/FOXGLOVE.md, Cost)."""


@dataclass
class EnvConfig:
    """The RL task of `elegant_mj.env` (docs/ENV.md): control timestep, swing limits and the
    weights of the reward terms. The batch runner and `learn` do not read this section."""

    control_timestep: float = 0.01
    """Seconds per action of the Gymnasium environment (the paper's dt = 0.01 s); a multiple
    of model.timestep. The dm_control environment always acts every physics step."""
    swing_free_cycles: float = 0.5
    """Unsupported time (foot off the belt and leg off the obstacle) longer than this, in CPG
    cycles, costs `reward_overswing` per second. The built-in controller is unsupported at
    most 0.42 cycles (600 learning trials at scales 0.6-1.5), so its gait never pays it."""
    fall_cycles: float = 1.0
    """Unsupported this long, in cycles, ends the episode as "fell": a real leg cannot hold
    its body up with the foot in the air."""
    reward_progress: float = 1.0
    """Per metre of belt travel, paid when the foot touches down (a step counts when it lands)."""
    reward_touch: float = 0.25
    """Cost per obstacle touch (each reflex event, pp or pe: the paper's error)."""
    reward_contact: float = 0.1
    """Cost per newton-second of foot and shank force on the obstacle."""
    reward_clear: float = 1.0
    """Paid once, on the touchdown beyond the obstacle's far face."""
    reward_fail: float = 1.0
    """Cost once, when the leg stalls against the obstacle (trial.stall_cycles)."""
    reward_fall: float = 1.0
    """Cost once, when the episode ends as "fell" (fall_cycles)."""
    reward_overswing: float = 0.5
    """Cost per second of continuous swing beyond swing_free_cycles."""
    reward_time: float = 0.02
    """Cost per simulated second: of two ways to clear, the quicker one pays more."""


@dataclass
class CompareConfig:
    """`elegant-mj compare`: learners on the same task (docs/ENV.md, "Learners compared")."""

    window: int = 50
    """Trials in the sliding window of the error rate."""
    max_error_rate: float = 0.05
    """A learner has learned when the window's error rate is at most this and stays there."""
    cmaes_trials_per_eval: int = 5
    """Trials in one CMA-ES fitness evaluation; their starts are stratified over d0 and shared
    by the generation (learners/starts.py)."""
    cmaes_sigma0: float = 0.1
    """Initial CMA-ES step size on the 40 BLN weights (trained weights are of order 0.1-1)."""
    cmaes_popsize: int = 0
    """CMA-ES population per generation; 0: cma's default rule 4 + floor(3 ln n), 15 for the
    40 weights."""
    es_pairs: int = 8
    """ES: antithetic pairs of perturbations per iteration (2 trials each)."""
    es_sigma: float = 0.1
    """ES: perturbation size on the weights."""
    es_learning_rate: float = 0.1
    """ES: step on the weights per iteration, times the rank-weighted mean direction / sigma."""
    ppo_envs: int = 8
    """PPO: legs of the in-process vector env (`env.vector.SteppingVectorEnv`)."""
    ppo_n_steps: int = 512
    """PPO on Stepping-v0: actions per leg per update (x ppo_envs per rollout)."""
    ppo_learning_rate: float = 3e-4
    """PPO (Adam) learning rate, both tasks."""
    ppo_gamma: float = 0.998
    """PPO on Stepping-v0 (0.01 s per action): the horizon 1 / (1 - gamma) is 500 actions =
    5 s, a trial's length (a clear takes about 6.4 s); the clearing bonus 640 actions ahead
    is weighted 0.998^640 = 0.28 (0.99 gave 0.002)."""
    ppo_bl_n_steps: int = 64
    """PPO on SteppingBL-v0: decisions per leg per update (about 8 episodes per leg)."""
    ppo_bl_gamma: float = 0.95
    """PPO on SteppingBL-v0 (one decision per stance, about 1 s): horizon 20 decisions; a
    clear is 6-8 decisions after the start."""
    ppo_ent_coef: float = 0.0
    """PPO entropy bonus, both tasks."""
    eval_trials: int = 50
    """After its budget, each run's final policy (frozen) runs this many fixed starts that no
    learner trains on (learners/evaluate.py): what it learned, apart from its exploration."""


@dataclass
class Config:
    model: ModelConfig = field(default_factory=ModelConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)
    course: CourseConfig = field(default_factory=CourseConfig)
    run: RunConfig = field(default_factory=RunConfig)
    log: LogConfig = field(default_factory=LogConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    compare: CompareConfig = field(default_factory=CompareConfig)
    preset: str = "default"
    """Name of the preset the configuration started from ("default" or "paper")."""


# (low, high, low_inclusive, high_inclusive) for every numeric field.
_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "model.unit_length": (0.005, 1.0, True, True),
    "model.timestep": (1e-5, 0.01, True, True),
    "model.tau_flex": (1e-3, 100.0, True, True),
    "model.belt_speed": (0.0, 100.0, False, True),
    "model.belt_force_limit": (0.0, 1e4, False, True),
    "model.servo_kp": (0.0, 1e5, False, True),
    "model.servo_kv": (0.0, 1e4, True, True),
    "model.stance_preload": (0.0, 0.5, True, True),
    "world.timestep": (1e-4, 0.05, True, True),
    "world.ground_tolerance": (0.0, 1.0, False, True),
    "controller.period": (0.05, 100.0, True, True),
    "controller.softness": (0.0, 0.3, True, True),
    "controller.tonic_bl": (0.0, 0.9, False, True),
    "controller.bl_min": (0.0, 0.9, True, True),
    "controller.bl_max": (0.0, 0.9, False, True),
    "controller.authority": (0.0, 100.0, True, True),
    "controller.tau_bl": (1e-3, 100.0, True, True),
    "controller.tau_stm": (1e-3, 100.0, True, True),
    "controller.tau_act": (1e-3, 100.0, True, True),
    "controller.n_cells": (1, 1000, True, True),
    "controller.cell_width": (1e-3, 10.0, True, True),
    "controller.learning_rate": (0.0, 1e3, True, True),
    "controller.epsilon": (0.0, 100.0, True, True),
    "controller.peak_height": (0.05, 5.0, True, True),
    "controller.lift_reflex_height": (0.05, 5.5, True, True),
    "controller.lift_reflex_range": (0.0, 100.0, True, True),
    "controller.pp_lift_height": (0.05, 5.9, True, True),
    "controller.pp_hold": (0.0, 10.0, True, True),
    "controller.phase_pulse": (1e-4, 0.5, True, True),
    "controller.range_noise": (0.0, 10.0, True, True),
    "controller.range_dropout": (0.0, 1.0, True, True),
    "controller.range_bias": (-0.9, 10.0, True, True),
    "trial.scale": (0.2, 1.5, True, True),
    "trial.d0_min": (0.0, 20.0, False, True),
    "trial.d0_max": (0.0, 20.0, False, True),
    "trial.timeout_cycles": (1, 1000, True, True),
    "trial.debounce": (0.0, 1.0, True, True),
    "trial.stall_cycles": (0.1, 1000.0, True, True),
    "course.min_obstacles": (1, 64, True, True),
    "course.max_obstacles": (1, 64, True, True),
    "course.height_min": (0.2, 1.5, True, True),
    "course.height_max": (0.2, 1.5, True, True),
    "course.gap_min": (0.0, 100.0, True, True),
    "course.gap_max": (0.0, 100.0, True, True),
    "course.timeout_per_stride": (0.0, 100.0, True, True),
    "run.trials": (1, 10**7, True, True),
    "run.seed": (0, 2**63 - 1, True, True),
    "log.rate_hz": (0.1, 1e5, True, True),
    "env.control_timestep": (1e-5, 1.0, True, True),
    "env.swing_free_cycles": (0.0, 1000.0, True, True),
    "env.fall_cycles": (0.0, 1e6, False, True),
    "env.reward_progress": (0.0, 1e6, True, True),
    "env.reward_touch": (0.0, 1e6, True, True),
    "env.reward_contact": (0.0, 1e6, True, True),
    "env.reward_clear": (0.0, 1e6, True, True),
    "env.reward_fail": (0.0, 1e6, True, True),
    "env.reward_fall": (0.0, 1e6, True, True),
    "env.reward_overswing": (0.0, 1e6, True, True),
    "env.reward_time": (0.0, 1e6, True, True),
    "compare.window": (1, 10**6, True, True),
    "compare.max_error_rate": (0.0, 1.0, True, True),
    "compare.cmaes_trials_per_eval": (1, 10**4, True, True),
    "compare.cmaes_sigma0": (0.0, 100.0, False, True),
    "compare.cmaes_popsize": (0, 10**4, True, True),
    "compare.es_pairs": (1, 10**4, True, True),
    "compare.es_sigma": (0.0, 100.0, False, True),
    "compare.es_learning_rate": (0.0, 100.0, True, True),
    "compare.ppo_envs": (1, 256, True, True),
    "compare.ppo_n_steps": (2, 10**7, True, True),
    "compare.ppo_learning_rate": (0.0, 1.0, True, True),
    "compare.ppo_gamma": (0.0, 1.0, True, False),
    "compare.ppo_bl_n_steps": (2, 10**7, True, True),
    "compare.ppo_bl_gamma": (0.0, 1.0, True, False),
    "compare.ppo_ent_coef": (0.0, 1.0, True, True),
    "compare.eval_trials": (0, 10**5, True, True),
}
_CHOICES: dict[str, tuple[str, ...]] = {
    "world.kind": ("physical", "kinematic"),
    "controller.trace_source": ("stm", "synapse"),
    "controller.gate": ("stance", "phase", "continuous", "swing"),
    "controller.eligibility": ("trace", "none"),
    "preset": ("default", "paper"),
}
