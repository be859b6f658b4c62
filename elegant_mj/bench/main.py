"""`elegant-mj bench`: throughput figures, measured as ratios within one run.

- bare: MuJoCo stepping the same model, timestep and trajectory: the controls that the closed
  loop produced are recorded and replayed open-loop (`kernel.replay_controls`), so that contacts
  and solver work are the same; `mujoco.mj_step(model, data, nstep)` at constant controls is
  reported too (`bare_constant_ctrl_*`);
- closed loop: whole learning trials (physics, sensing, reflexes, controller and learning;
  logging off), the controller stepped every physics step;
- env: the dm_control environment driven by `ElegantStepper`;
- gym / gym_async2: the Gymnasium environment at its default control timestep (0.01 s), alone
  and in an `AsyncVectorEnv` of 2 (bench/env_path.py; its ratio is summed over 2 worker
  processes, so per core used it is half that or less);
- vector8_lift / vector8_bl: `SteppingVectorEnv`, 8 legs of Stepping-v0 / SteppingBL-v0
  stepped by one compiled call in this process (one core);
- logging: closed loop with MCAP logging at the default rate, if available;
- worlds: learning trials per second in the kinematic world against the physical one
  (bench/kinematic_bench.py; `bench --kinematic` also times its reproductions).
Repeats are interleaved and the median of each is reported, so that load from other processes
affects all of them alike.
"""

from __future__ import annotations

import json
import statistics
import time
from typing import Any, NamedTuple

import mujoco
import numpy as np

from elegant_mj.bench.studies_bench import STUDIES
from elegant_mj.config import Config
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.native import MJ_STEP
from elegant_mj.sim.trial import TrialRunner, d0_for_trial


class Recorded(NamedTuple):
    """A closed-loop trial's start, its actuator controls step by step, and its course (None
    on the one-obstacle model): what a bare replay steps through."""

    d0: float
    controls: np.ndarray
    course: Any = None


def recorded_controls(cfg: Config, cal: Any, trials: int, first: int) -> list[Recorded]:
    """Closed-loop trials with the default weights-at-zero controller (`cfg`'s model: on
    courses with `course.enabled`)."""
    from elegant_mj.sim import kernel as K

    rec = TrialRunner(cfg, params_for(cfg, cal), log_every=1)
    out = []
    v = cfg.model.belt_speed * cfg.model.unit_length
    for i in range(first, first + trials):
        d0 = d0_for_trial(cfg, 0, i)
        res = rec.run(d0)
        f = res.frames
        assert f is not None
        down_before = np.concatenate([[1.0], f[:-1, K.FRAME.down]])
        controls = np.zeros((len(f), rec.physics.model.nu))
        controls[:, rec.physics.muscle_id] = f[:, K.FRAME.lift]
        controls[:, rec.physics.belt_id] = np.where(down_before > 0, 0.0, -v)
        out.append(Recorded(d0, controls, res.course))
    return out


def bare_replay_rate(runner: TrialRunner, recorded: list[Recorded]) -> float:
    """Bare `mj_step`s per second through `recorded`, each trial's course (if any) placed as
    its closed loop had it."""
    from elegant_mj.sim import course as C
    from elegant_mj.sim import kernel as K

    ph = runner.physics
    m, d = ph.model.ptr, ph.data.ptr
    steps = 0
    elapsed = 0.0
    for r in recorded:
        if r.course is not None:
            C.place(ph, r.course)
        ph.reset_trial(r.d0)
        t = time.perf_counter()
        steps += K.replay_controls(MJ_STEP, m._address, d._address, d.ctrl, r.controls)
        elapsed += time.perf_counter() - t
    return steps / elapsed


def _bare_with_timer(runner: TrialRunner, recorded: list[Recorded]) -> float:
    from elegant_mj.sim.native import profiling_timer

    profiling_timer(True)
    try:
        return bare_replay_rate(runner, recorded)
    finally:
        profiling_timer(False)


def _bare(runner: TrialRunner, steps: int) -> float:
    ph = runner.physics
    ph.reset_trial(6.5)
    m, d = ph.model.ptr, ph.data.ptr
    d.ctrl[ph.muscle_id] = runner.stepper.params.amp * 0.5
    d.ctrl[ph.belt_id] = -runner.cfg.model.belt_speed * runner.cfg.model.unit_length
    t = time.perf_counter()
    mujoco.mj_step(m, d, steps)
    return steps / (time.perf_counter() - t)


def _closed(runner: TrialRunner, trials: int, first: int) -> float:
    steps = 0
    t = time.perf_counter()
    for i in range(first, first + trials):
        steps += runner.run(d0_for_trial(runner.cfg, 0, i)).physics_steps
    return steps / (time.perf_counter() - t)


def run_bench(cfg: Config | None = None, repeats: int = 5, trials: int = 10) -> dict[str, Any]:
    cfg = cfg or Config()
    cal = calibrate(cfg)
    runner = TrialRunner(cfg, params_for(cfg, cal))
    runner.run(6.5)  # compile
    recorded = recorded_controls(cfg, cal, trials, 0)
    steps = int(sum(len(r.controls) for r in recorded))
    bare, bare_const, closed, timed = [], [], [], []
    extra: dict[str, list[float]] = {}
    extras = _extra_paths(cfg, cal, trials)
    for _ in range(repeats):
        bare.append(bare_replay_rate(runner, recorded))
        timed.append(_bare_with_timer(runner, recorded))
        bare_const.append(_bare(runner, steps))
        # A fresh controller each repeat: the very trajectory whose controls `bare` replays.
        closed.append(_closed(TrialRunner(cfg, params_for(cfg, cal)), trials, 0))
        for name, fn in extras.items():
            extra.setdefault(name, []).append(fn())
    for fn in extras.values():
        getattr(fn, "close", lambda: None)()  # worker processes of the vector env
    from elegant_mj.bench.kinematic_bench import world_rates

    worlds = world_rates(cfg, trials, repeats)
    b = statistics.median(bare)
    c = statistics.median(closed)

    def ratio(xs: list[float]) -> float:
        # Each repeat measures every path within a few seconds of its own bare figure; the
        # median of those paired ratios moves far less with the machine's drift than a ratio
        # of medians taken minutes apart.
        return round(statistics.median(x / y for x, y in zip(xs, bare, strict=True)), 3)

    out: dict[str, Any] = {
        "model": {"timestep_s": cfg.model.timestep, "nq": runner.physics.model.nq,
                  "scale": cfg.trial.scale},
        "bare_mj_step_steps_per_s": round(b),
        "bare_constant_ctrl_steps_per_s": round(statistics.median(bare_const)),
        "closed_loop_steps_per_s": round(c),
        "closed_loop_ratio_to_bare": ratio(closed),
        "closed_loop_realtime_factor": round(c * cfg.model.timestep, 1),
        # What `LegPhysics` saves by turning off the clock mujoco's bindings install
        # (`native.profiling_timer`): bare steps with it on, as a share of bare steps without.
        "bare_with_mujoco_timer_ratio": ratio(timed),
        "repeats": repeats,
        "bare_spread": [round(min(bare)), round(max(bare))],
        "closed_spread": [round(min(closed)), round(max(closed))],
        # The paper's own world against this one (bench/kinematic_bench.py).
        **worlds,
    }
    for name, vals in extra.items():
        v = statistics.median(vals)
        if name.endswith(("_bytes_per_sim_s", "_messages_per_run")):
            out[name] = round(v)
            continue
        if name.endswith("_fraction"):
            out[name] = round(v, 3)
            continue
        out[f"{name}_steps_per_s"] = round(v)
        out[f"{name}_ratio_to_bare"] = ratio(vals)
    return out


def _extra_paths(cfg: Config, cal: Any, trials: int) -> dict[str, Any]:
    from elegant_mj.bench.env_path import (
        bench_async_path,
        bench_env_path,
        bench_gym_path,
        bench_vector_path,
    )
    from elegant_mj.bench.logging_path import bench_logging_paths

    # env: dm_control, one physics step per action; gym: Gymnasium at env.control_timestep;
    # gym_async2: AsyncVectorEnv of 2 (physics steps summed over both).
    paths: dict[str, Any] = {"env": bench_env_path(cfg, cal), "gym": bench_gym_path(cfg, cal),
                             "gym_async2": bench_async_path(cfg, cal),
                             # vector8_*: SteppingVectorEnv, 8 legs stepped by one compiled call
                             # in this process (one core), for Stepping-v0 and SteppingBL-v0.
                             "vector8_lift": bench_vector_path(cfg, cal, "lift"),
                             "vector8_bl": bench_vector_path(cfg, cal, "bl")}
    paths.update(bench_logging_paths(cfg, cal, trials=trials))
    return paths


LOGGING_GOAL = 0.10
"""Issue 9's and 22's goal: MCAP logging at most this share of the closed loop's time."""


def summary(res: dict[str, Any]) -> dict[str, Any]:
    """Each figure of `bench --all` beside its goal (issue 22): logging at most 0.10 of the
    closed loop's time, the quick reproduction at >= 0.85 of its physics-limited time warm and
    >= 0.75 cold, each study's --quick at >= 0.7."""
    from elegant_mj.bench.reproduce_bench import GOAL_RATIO
    from elegant_mj.bench.studies_bench import GOAL_RATIO as STUDY_GOAL

    t, r, s = res["throughput"], res["reproduce"], res["studies"]
    rows = {"logging_overhead_fraction": (t["logging_overhead_fraction"], "<=", LOGGING_GOAL),
            "logging_cpu_overhead_fraction": (t["logging_cpu_overhead_fraction"], "<=",
                                              LOGGING_GOAL),
            "reproduce_quick_warm_ratio": (r["warm"]["ratio"], ">=", GOAL_RATIO["warm"]),
            "reproduce_quick_cold_ratio": (r["cold"]["ratio"], ">=", GOAL_RATIO["cold"])}
    for name in STUDIES:
        if name in s:
            rows[f"study_{name}_quick_ratio"] = (s[name]["ratio"], ">=", STUDY_GOAL)
    return {k: {"value": v, "goal": f"{op} {g}", "met": v <= g if op == "<=" else v >= g}
            for k, (v, op, g) in rows.items()}


def main_bench(cfg: Config, repeats: int, trials: int, reproduce: bool = False,
               soak_trials: int | None = None, workers: int | None = None,
               scaling: bool = False, kinematic: bool = False, studies: bool = False,
               everything: bool = False) -> None:
    if everything:
        from elegant_mj.bench.reproduce_bench import bench_reproduce
        from elegant_mj.bench.studies_bench import bench_studies

        res = {"throughput": run_bench(cfg, repeats=repeats, trials=trials),
               "reproduce": bench_reproduce(cfg, workers=workers),
               "studies": bench_studies(cfg, workers=workers)}
        res["summary"] = summary(res)
    elif studies:
        from elegant_mj.bench.studies_bench import bench_studies

        res = bench_studies(cfg, workers=workers)
    elif kinematic:
        from elegant_mj.bench.kinematic_bench import bench_kinematic

        res = bench_kinematic(cfg, workers=workers, trials=trials)
    elif scaling:
        from elegant_mj.bench.scaling import bench_scaling

        res = bench_scaling()
    elif reproduce:
        from elegant_mj.bench.reproduce_bench import bench_reproduce

        res = bench_reproduce(cfg, workers=workers)
    elif soak_trials is not None:
        from elegant_mj.bench.soak import soak

        res = soak(cfg, trials=soak_trials, settle=min(1_000, soak_trials // 10))
    else:
        res = run_bench(cfg, repeats=repeats, trials=trials)
    res["numpy"] = np.__version__
    res["mujoco"] = mujoco.__version__
    print(json.dumps(res, indent=2))
