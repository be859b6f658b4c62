"""`elegant-mj bench`'s figures of issue 22: each set against its goal (`bench --all`), and
the quick reproduction's physics-limited time with its kinematic columns."""

from __future__ import annotations

import json


def test_bench_summary_sets_each_figure_against_its_goal(tmp_path):

    from elegant_mj.bench.main import summary
    from elegant_mj.bench.studies_bench import simulated_steps

    run = tmp_path / "runs" / "a"
    run.mkdir(parents=True)
    (run / "trials.jsonl").write_text("".join(json.dumps({"trial": k, "physics_steps": 100 * k})
                                              + "\n" for k in (1, 2, 3)))
    # The frozen tests after training are simulated too; a course trial names its course.
    (run / "post.jsonl").write_text("".join(json.dumps(
        {"trial": k, "physics_steps": 1000, "course": [{"height": 0.5}]}) + "\n"
        for k in (1, 2)) + json.dumps({"trial": 3, "physics_steps": 7, "course": None}) + "\n")
    (run / "unit.json").write_text("{}")
    assert simulated_steps(tmp_path / "runs") == {"single": 607, "course": 2000}
    res = {"throughput": {"logging_overhead_fraction": 0.11, "logging_cpu_overhead_fraction": 0.05},
           "reproduce": {"warm": {"ratio": 0.86}, "cold": {"ratio": 0.7}},
           "studies": {"gating": {"ratio": 0.7}, "noise": {"ratio": 0.69}}}
    s = summary(res)
    assert {k: v["met"] for k, v in s.items()} == {
        "logging_overhead_fraction": False, "logging_cpu_overhead_fraction": True,
        "reproduce_quick_warm_ratio": True, "reproduce_quick_cold_ratio": False,
        "study_gating_quick_ratio": True, "study_noise_quick_ratio": False}


def _units(start: float, spans: list[float], world: str, steps: int = 0) -> list[dict]:
    return [{"start": start, "end": start + s, "host": "h", "pid": k % 2, "calibration_s": 0.0,
             "compile_s": 0.0, "physics_steps": steps, "world": world}
            for k, s in enumerate(spans)]


def test_a_reproductions_limit_adds_the_kinematic_runs_compute():
    """Physical: 1e6 steps x 10 us / 2 workers = 5 s; the kinematic runs computed 1 + 3 s,
    which on 2 workers is 2 s of limit; 7 s against 10 s of wall is 0.7."""
    from elegant_mj.bench.reproduce_bench import breakdown

    timing = {"units": _units(100.0, [5.0, 5.0], "physical", steps=500_000)
              + _units(105.0, [1.0, 3.0], "kinematic"),
              "batch_start": 100.0, "batch_end": 108.0, "wall_s": 9.5,
              "learning_runs_s": 8.0, "calibration_s": 0.0, "warm_up_s": 0.0,
              "analysis_s": {"kinematic_default": 0.3, "physical": 1.0}}
    b = breakdown(timing, 10.0, 2, 1e-5)
    assert (b["physical_limited_s"], b["kinematic_limited_s"]) == (5.0, 2.0)
    assert (b["physics_limited_s"], b["ratio"]) == (7.0, 0.7)
    assert (b["startup_s"], b["planning_s"], b["idle_worker_s"]) == (0.5, 0.2, 2.0)


def test_one_batch_runs_the_long_physical_runs_first_and_kinematic_ones_last():
    """A physical reproduction's batch holds every world's runs; a kinematic run of ten times
    the trials still costs less than a physical one, so it fills the batch's last gaps."""
    from elegant_mj.experiments.reproduce import by_cost
    from elegant_mj.experiments.units import Unit

    def spec(name: str, world: str, trials: int) -> Unit:
        return Unit({"run": {"trials": trials}, "world": {"kind": world}}, name, name)

    specs = [spec("k600", "kinematic", 600), spec("p40", "physical", 40),
             spec("p60", "physical", 60), spec("k60", "kinematic", 60)]
    assert [s.name for s in by_cost(specs)] == ["p60", "p40", "k600", "k60"]


def test_a_wall_clock_step_during_the_batch_changes_no_figure():
    """Units' own durations and the batch's span are monotonic (busy_s, learning_runs_s):
    a clock stepped 20 s forward mid-batch moves end times, not the limit or the idle time."""
    from elegant_mj.bench.reproduce_bench import breakdown

    units = _units(100.0, [5.0, 5.0], "physical", steps=500_000) + \
        _units(105.0, [1.0, 3.0], "kinematic")
    for u in units:
        u["busy_s"] = u["end"] - u["start"]
    units[-1]["end"] += 20.0
    timing = {"units": units, "batch_start": 100.0, "batch_end": 128.0, "wall_s": 9.5,
              "learning_runs_s": 8.0, "calibration_s": 0.0, "warm_up_s": 0.0,
              "analysis_s": {"physical": 1.3}}
    b = breakdown(timing, 10.0, 2, 1e-5)
    assert (b["physics_limited_s"], b["idle_worker_s"], b["planning_s"]) == (7.0, 2.0, 0.2)


def test_the_bare_replay_steps_through_the_closed_loops_own_trajectory():
    """The physics-limited times price each trial at a bare `mj_step` replay of recorded
    controls: on both models (one obstacle; a course, placed as the trial had it) the replay
    ends where the closed loop ended, bit for bit."""
    import numpy as np

    from elegant_mj.bench.main import bare_replay_rate, recorded_controls
    from elegant_mj.bench.studies_bench import model_config
    from elegant_mj.config import Config
    from elegant_mj.sim.calibration import calibrate, params_for
    from elegant_mj.sim.trial import TrialRunner

    for model in ("single", "course"):
        cfg = model_config(Config(), model)
        cal = calibrate(cfg)
        (rec,) = recorded_controls(cfg, cal, 1, 0)
        assert (rec.course is not None) == (model == "course")
        closed = TrialRunner(cfg, params_for(cfg, cal))
        assert closed.run(rec.d0).physics_steps == len(rec.controls)
        bare = TrialRunner(cfg, params_for(cfg, cal))
        assert bare_replay_rate(bare, [rec]) > 0
        np.testing.assert_array_equal(bare.physics.data.qpos, closed.physics.data.qpos)
