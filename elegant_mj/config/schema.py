"""The configuration tree: one dataclass per section, every default documented with its unit and
where it comes from, and the valid range or choices of every field.

`docs/MODEL_DEVIATIONS.md` lists the defaults that differ from the paper and why.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from elegant_mj.config.declare import COUNT, SCALE, Range, param


@dataclass
class ModelConfig:
    """Mechanics (MODEL.md §2). Lengths are in paper units u unless a field says otherwise."""

    unit_length: float = param(0.05, unit="m/u", range=Range(0.005, 1.0), calibration=True)
    """Metres per paper unit u. 0.05 m makes the hip 0.30 m high: a cat-sized hindlimb."""
    timestep: float = param(0.002, unit="s", range=Range(1e-5, 0.01), calibration=True)
    """MuJoCo step, s. The controller is stepped every physics step with this dt."""
    tau_flex: float = param(0.03, unit="s", range=Range(0.001, 100.0), calibration=True)
    """Muscle time constant of eq. 1, s (paper: 5.0 = 5 Euler steps of 0.01 s = 0.05 s of lag
    from Lift to foot height). The servo and stance preload add about 0.03 s of their own, so
    0.03 s here gives the paper's total Lift-to-foot lag (docs/MODEL_DEVIATIONS.md)."""
    belt_speed: float = param(4.0,
                              unit="u/s", range=Range(0.0, 100.0, lo_open=True), calibration=True)
    """Belt speed toward the leg while the foot is in the air, u/s (the paper's dx/dt = 4 F)."""
    belt_force_limit: float = param(5.0,
                                    unit="N", range=Range(0.0, 1e4, lo_open=True),
                                    calibration=True)
    """Belt actuator force limit, N: an obstacle that hits the leg stalls the belt."""
    servo_kp: float = param(60.0,
                            unit="N m/rad", range=Range(0.0, 1e5, lo_open=True), calibration=True)
    """Hip position-servo stiffness, N m/rad: drives q to Flex."""
    servo_kv: float = param(1.2, unit="N m s/rad", range=Range(0.0, 1e4), calibration=True)
    """Hip position-servo damping, N m s/rad."""
    stance_preload: float = param(0.1, unit="rad", range=Range(0.0, 0.5), calibration=True)
    """Servo set-point offset, rad: at Flex = 0 the servo holds the leg on its q = 0 stop, as
    body weight would; the foot lifts once Flex exceeds it."""


@dataclass
class WorldConfig:
    """Which simulator runs the trials (MODEL.md §8; docs/KINEMATIC.md). The controller, the
    trial protocol and every analysis are the same in both."""

    kind: str = param("physical", choices=("physical", "kinematic"), calibration=True)
    """"physical": the MuJoCo leg on its treadmill (`model.*`); "kinematic": the paper's own
    world, a kinematic leg whose foot passes through the obstacle."""
    timestep: float = param(0.01, range=Range(0.0001, 0.05), calibration=True)
    """Kinematic world: the Euler step, s (the paper's Appendix: dt = 0.01). The controller
    runs once per step. The physical world steps at model.timestep instead."""
    ground_tolerance: float = param(3e-3, range=Range(0.0, 1.0, lo_open=True), calibration=True)
    """Kinematic world: the foot is down when its height is at most this, u. Flex decays
    exponentially in stance, so touchdown never converges as the tolerance shrinks (each
    decade delays it by 1-3 Euler steps); 3e-3 u lands the foot at the physical leg's
    touchdown phase at the defaults (docs/KINEMATIC.md; tests/test_kinematic.py measures it)."""
    pp_response: bool = param(False, calibration=True)
    """Kinematic world: a paw-placement reflex also lifts the paw (`controller.pp_*`), as the
    physical leg's does. Off: the reflex is only the teaching signal, as in the paper."""
    literal_readings: bool = param(True, calibration=True)
    """Kinematic world: run a literal constant of the paper that cannot run even there under
    its declared reading (`elegant_mj.sim.literals`). False runs it as it is."""


@dataclass
class ControllerConfig:
    """CPG, range encoder, STM, BLN and learning (MODEL.md §3)."""

    period: float = param(1.0, unit="s", range=Range(0.05, 100.0), calibration=True)
    """CPG period P, s."""
    softness: float = param(0.05, unit="P", range=Range(0.0, 0.3), calibration=True)
    """Width of the Lift ramps, fraction of P."""
    tonic_bl: float = param(0.25, unit="P", range=Range(0.0, 0.9, lo_open=True), calibration=True)
    """Tonic burst length T_bl, fraction of P (paper: 0.25)."""
    bl_min: float = param(0.05, unit="P", range=Range(0.0, 0.9))
    """Lower clip of bl (paper: bl- = 0.3; see deviations)."""
    bl_max: float = param(0.55, unit="P", range=Range(0.0, 0.9, lo_open=True), calibration=True)
    """Upper clip of bl (paper: bl+ = 0.3; see deviations)."""
    authority: float = param(0.5, unit="1", range=Range(0.0, 100.0))
    """BLN authority a_bl of eq. 6 (paper: 0.5)."""
    tau_bl: float = param(1.0 / 3.0, unit="s", range=Range(0.001, 100.0))
    """BLN time constant, s (paper: 1/3)."""
    tau_stm: float = param(1.0, unit="s", range=Range(0.001, 100.0))
    """STM time constant of eq. 2, s (paper: 1.0)."""
    tau_act: float = param(1.0, unit="s", range=Range(0.001, 100.0))
    """Eligibility-trace time constant of eq. 4, s (paper: 1.0)."""
    n_cells: int = param(40, unit="cells", range=Range(1, 1000))
    """Range-encoder cells N (paper: not given; Fig. 7 shows indices up to about 30)."""
    cell_width: float = param(0.1, unit="S", range=Range(0.001, 10.0))
    """Width of one range cell, nominal strides S (paper: 0.1)."""
    learning_rate: float = param(0.3, unit="1", range=Range(0.0, 1000.0))
    """a_act of eq. 7 (paper: 0.0005). Calibrated by `experiments/calibrate_learning.py`."""
    epsilon: float = param(2.5, unit="1", range=Range(0.0, 100.0))
    """epsilon of eq. 7 (paper: 0.1). Calibrated by `experiments/calibrate_learning.py`:
    a larger epsilon keeps the rule from feeding only the weights that are already large."""
    trace_source: str = param("stm", choices=("stm", "synapse"))
    """What the eligibility trace of eq. 4 follows: "stm" (x_STM, default) or "synapse"
    (s_i = w_i x_STM, the paper's literal eq. 4, which never leaves 0 from w = 0)."""
    peak_height: float = param(1.0, unit="u", range=Range(0.05, 5.0), calibration=True)
    """Peak foot height at the largest bl without the lift reflex, u. Sets the Lift amplitude."""
    lift_reflex_height: float = param(2.0, unit="u", range=Range(0.05, 5.5), calibration=True)
    """Peak foot height of a swing started within `lift_reflex_range` of the obstacle, u
    (MODEL.md: 1.5). 2.0 widens the physical leg's clearance window at scale 1.2 from about
    0.17 S to 0.23 S, near the kinematic model's (experiments/clearance_window.py)."""
    lift_reflex_range: float = param(1.0, unit="S", range=Range(0.0, 100.0))
    """Range below which the lift reflex fires at burst onset, S."""
    pp_lift_height: float = param(2.5, unit="u", range=Range(0.05, 5.9), calibration=True)
    """Paw-placement response: the extra flexion targets this foot height, u."""
    pp_hold: float = param(0.15, unit="s", range=Range(0.0, 10.0))
    """Paw-placement response lasts at least this long, s (or to the burst end if later)."""
    phase_pulse: float = param(0.02, unit="P", range=Range(0.0001, 0.5))
    """Width of the CPG's Phase pulse at cycle start, fraction of P."""
    range_noise: float = param(0.0, unit="S", range=Range(0.0, 10.0))
    """Vision fault: SD sigma of Gaussian noise added to every range reading, S. Per reading
    d' = (1 + range_bias) d + sigma xi, xi ~ N(0, 1), drawn from (run.seed, trial) (MODEL.md §7)."""
    range_dropout: float = param(0.0, unit="1", range=Range(0.0, 1.0))
    """Vision fault: probability p that a reading says "nothing in sight", per reading, drawn
    from (run.seed, trial) like the noise."""
    range_bias: float = param(0.0, unit="1", range=Range(-0.9, 10.0))
    """Vision fault: relative distance bias b, d' = (1 + b) d (e.g. -0.1: obstacles look 10 %
    nearer)."""
    gate: str = param("stance", choices=("stance", "phase", "continuous", "swing"))
    """Gate g(t) of eq. 2 (MODEL.md §7): "stance" (g = 1 while the foot is down; the paper's
    convention), "phase" (the CPG's Phase pulse at the start of each cycle), "continuous"
    (g = 1 always: STM follows the current range) or "swing" (the foot in the air)."""
    gate_scaled: bool = param(True)
    """Scale the "phase" and "swing" gates so that their integral over a nominal cycle equals
    the stance gate's (measured on the obstacle-free belt), so that a gate ablation tests the
    timing of the gate and not the drive. No effect on "stance" and "continuous"."""
    eligibility: str = param("trace", choices=("trace", "none"))
    """Eligibility of eq. 7: "trace" (x_act of eq. 4) or "none" (x_act = x_STM at the instant
    of the reflex, the limit tau_act -> 0)."""


@dataclass
class TrialConfig:
    """The trial protocol (MODEL.md §4)."""

    scale: float = param(1.2, unit="1", range=SCALE)
    """Obstacle scale: the box is 0.2 scale u wide and 1.0 scale u high (paper: 0.2-1.5)."""
    d0_min: float = param(6.0, unit="S", range=Range(0.0, 20.0, lo_open=True))
    """Nearest start distance of the foot from the obstacle's near face, S."""
    d0_max: float = param(7.0, unit="S", range=Range(0.0, 20.0, lo_open=True))
    """Farthest start distance, S."""
    timeout_cycles: int = param(25, unit="cycles", range=Range(1, 1000))
    """A trial that has not ended after this many CPG cycles is a timeout."""
    debounce: float = param(0.03, unit="s", range=Range(0.0, 1.0))
    """A contact must be absent this long, s, before a new contact episode (and reflex) starts."""
    stall_cycles: float = param(3.0, unit="cycles", range=Range(0.1, 1000.0))
    """Continuous obstacle contact this long, in cycles, ends the trial as "failed"."""


@dataclass
class CourseConfig:
    """Cluttered terrain (MODEL.md §7): a course of several obstacles, new every trial.

    With `enabled`, trial.scale is not used: each trial draws the number of obstacles, their
    heights and the gaps between them from (run.seed, trial). The first near face starts
    trial.d0_min-d0_max S ahead, as for one obstacle; the trial ends at the first touchdown past
    the last obstacle's far face."""

    enabled: bool = param(False)
    """Run courses instead of the single obstacle of trial.scale."""
    min_obstacles: int = param(5, unit="obstacles", range=Range(1, 64))
    """Fewest obstacles in a course."""
    max_obstacles: int = param(10, unit="obstacles", range=Range(1, 64))
    """Most obstacles in a course (the model holds this many boxes; unused ones are parked)."""
    height_min: float = param(0.4, unit="u", range=SCALE)
    """Lowest obstacle, u (scale = height / 1.0 u; the box is 0.2 scale u wide)."""
    height_max: float = param(1.4, unit="u", range=SCALE)
    """Highest obstacle, u."""
    gap_min: float = param(2.0, unit="S", range=Range(0.0, 100.0))
    """Shortest gap from one obstacle's far face to the next one's near face, S."""
    gap_max: float = param(8.0, unit="S", range=Range(0.0, 100.0))
    """Longest gap, S."""
    timeout_per_stride: float = param(1.5, unit="cycles/S", range=Range(0.0, 100.0))
    """Extra cycles before a timeout per stride S of course length (first near face to last far
    face), on top of trial.timeout_cycles: the leg covers about 1 S per cycle."""


@dataclass
class RunConfig:
    """One learning run."""

    trials: int = param(150, unit="trials", range=COUNT)
    """Learning cycles (trials) in the run."""
    seed: int = param(0, range=Range(0, 2**63 - 1))
    """Seed of start distances and range noise."""


@dataclass
class LogConfig:
    """MCAP logging."""

    mcap: bool = param(False)
    """Write an MCAP log of the run."""
    rate_hz: float = param(50.0, unit="Hz", range=Range(0.1, 1e5))
    """Logged frames per simulated second (every k-th physics step, k = 1/(rate dt)). 50 Hz:
    Lichtblick warns about topics above 60 Hz, a screen shows at most 60 frames a second, and
    at 100 Hz logging costs about 0.28 of the closed loop's CPU time, 0.16-0.18 at 50 Hz
    (docs/FOXGLOVE.md, Cost)."""


@dataclass
class EnvConfig:
    """The RL task of `elegant_mj.env` (docs/ENV.md): control timestep, swing limits and the
    weights of the reward terms. The batch runner and `learn` do not read this section."""

    control_timestep: float = param(0.01, unit="s", range=Range(1e-5, 1.0))
    """Seconds per action of the Gymnasium environment (the paper's dt = 0.01 s); a multiple
    of model.timestep. The dm_control environment always acts every physics step."""
    swing_free_cycles: float = param(0.5, unit="cycles", range=Range(0.0, 1000.0))
    """Unsupported time (foot off the belt and leg off the obstacle) longer than this, in CPG
    cycles, costs `reward_overswing` per second. The built-in controller is unsupported at
    most 0.42 cycles (600 learning trials at scales 0.6-1.5), so its gait never pays it."""
    fall_cycles: float = param(1.0, unit="cycles", range=Range(0.0, 1e6, lo_open=True))
    """Unsupported this long, in cycles, ends the episode as "fell": a real leg cannot hold
    its body up with the foot in the air."""
    reward_progress: float = param(1.0, unit="1/m", range=Range(0.0, 1e6))
    """Per metre of belt travel, paid when the foot touches down (a step counts when it lands)."""
    reward_touch: float = param(0.25, unit="1/touch", range=Range(0.0, 1e6))
    """Cost per obstacle touch (each reflex event, pp or pe: the paper's error)."""
    reward_contact: float = param(0.1, unit="1/(N s)", range=Range(0.0, 1e6))
    """Cost per newton-second of foot and shank force on the obstacle."""
    reward_clear: float = param(1.0, unit="1", range=Range(0.0, 1e6))
    """Paid once, on the touchdown beyond the obstacle's far face."""
    reward_fail: float = param(1.0, unit="1", range=Range(0.0, 1e6))
    """Cost once, when the leg stalls against the obstacle (trial.stall_cycles)."""
    reward_fall: float = param(1.0, unit="1", range=Range(0.0, 1e6))
    """Cost once, when the episode ends as "fell" (fall_cycles)."""
    reward_overswing: float = param(0.5, unit="1/s", range=Range(0.0, 1e6))
    """Cost per second of continuous swing beyond swing_free_cycles."""
    reward_time: float = param(0.02, unit="1/s", range=Range(0.0, 1e6))
    """Cost per simulated second: of two ways to clear, the quicker one pays more."""


@dataclass
class CompareConfig:
    """`elegant-mj compare`: learners on the same task (docs/ENV.md, "Learners compared")."""

    window: int = param(50, unit="trials", range=Range(1, 10**6))
    """Trials in the sliding window of the error rate."""
    max_error_rate: float = param(0.05, unit="1", range=Range(0.0, 1.0))
    """A learner has learned when the window's error rate is at most this and stays there."""
    cmaes_trials_per_eval: int = param(5, unit="trials", range=Range(1, 10**4))
    """Trials in one CMA-ES fitness evaluation; their starts are stratified over d0 and shared
    by the generation (learners/starts.py)."""
    cmaes_sigma0: float = param(0.1, unit="1", range=Range(0.0, 100.0, lo_open=True))
    """Initial CMA-ES step size on the 40 BLN weights (trained weights are of order 0.1-1)."""
    cmaes_popsize: int = param(0, range=Range(0, 10**4))
    """CMA-ES population per generation; 0: cma's default rule 4 + floor(3 ln n), 15 for the
    40 weights."""
    es_pairs: int = param(8, range=Range(1, 10**4))
    """ES: antithetic pairs of perturbations per iteration (2 trials each)."""
    es_sigma: float = param(0.1, range=Range(0.0, 100.0, lo_open=True))
    """ES: perturbation size on the weights."""
    es_learning_rate: float = param(0.1, range=Range(0.0, 100.0))
    """ES: step on the weights per iteration, times the rank-weighted mean direction / sigma."""
    ppo_envs: int = param(8, range=Range(1, 256))
    """PPO: legs of the in-process vector env (`env.vector.SteppingVectorEnv`)."""
    ppo_n_steps: int = param(512, unit="steps", range=Range(2, 10**7))
    """PPO on Stepping-v0: actions per leg per update (x ppo_envs per rollout)."""
    ppo_learning_rate: float = param(3e-4, unit="1", range=Range(0.0, 1.0))
    """PPO (Adam) learning rate, both tasks."""
    ppo_gamma: float = param(0.998, range=Range(0.0, 1.0, hi_open=True))
    """PPO on Stepping-v0 (0.01 s per action): the horizon 1 / (1 - gamma) is 500 actions =
    5 s, a trial's length (a clear takes about 6.4 s); the clearing bonus 640 actions ahead
    is weighted 0.998^640 = 0.28 (0.99 gave 0.002)."""
    ppo_bl_n_steps: int = param(64, range=Range(2, 10**7))
    """PPO on SteppingBL-v0: decisions per leg per update (about 8 episodes per leg)."""
    ppo_bl_gamma: float = param(0.95, range=Range(0.0, 1.0, hi_open=True))
    """PPO on SteppingBL-v0 (one decision per stance, about 1 s): horizon 20 decisions; a
    clear is 6-8 decisions after the start."""
    ppo_ent_coef: float = param(0.0, range=Range(0.0, 1.0))
    """PPO entropy bonus, both tasks."""
    eval_trials: int = param(50, range=Range(0, 10**5))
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
    preset: str = param("default", choices=("default", "paper"))
    """Name of the preset the configuration started from ("default" or "paper")."""
