"""The paper's own world (MODEL.md §8): its laws against hand-computed cases, the controller
it shares with the physical world, the ground tolerance's measurement, and the CLI."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from elegant_mj.config import Config, paper_preset
from elegant_mj.controllers import REFLEX, ElegantStepper
from elegant_mj.controllers import layout as L
from elegant_mj.errors import ConfigError, ResumeError
from elegant_mj.sim import kernel as K
from elegant_mj.sim import kinematic as KW
from elegant_mj.sim import sensing as S
from elegant_mj.sim.calibration import _free_runner, calibrate, params_for
from elegant_mj.sim.kinematic_runner import HIP_HEIGHT_U, KinematicRunner, world_params
from elegant_mj.sim.literals import READINGS, readings_applied, world_config
from elegant_mj.sim.trial import TrialRunner, d0_for_trial
from elegant_mj.sim.world import make_runner, step_s

U = 0.05  # m per u (model.unit_length)


def kin(base: Config | None = None, **world: object) -> Config:
    cfg = copy.deepcopy(base) if base is not None else Config()
    cfg.world.kind = "kinematic"
    for k, v in world.items():
        setattr(cfg.world, k, v)
    return cfg


def wp(tau: float = 0.05, tol_u: float = 1e-3, stride_m: float = 0.07) -> np.ndarray:
    cfg = kin(ground_tolerance=tol_u)
    cfg.model.tau_flex = tau
    return world_params(cfg, stride_m, 25.0)


# -- the laws, by hand ----------------------------------------------------------------------------
def test_foot_height_is_a_one_minus_cos_flex():
    a = HIP_HEIGHT_U * U
    assert KW.foot_height(0.0, a) == 0.0
    assert KW.foot_height(math.pi / 3, a) == pytest.approx(3.0 * U)  # cos = 1/2: H = A/2
    assert KW.foot_height(math.acos(5 / 6), a) == pytest.approx(1.0 * U)  # the 1.0 u step
    assert KW.foot_height(math.pi / 2, a) == pytest.approx(6.0 * U)


def test_muscle_is_one_euler_step_of_eq_1():
    p = wp(tau=0.05)
    ws = np.zeros(KW.N_WS)
    KW.world_step(ws, p, 1.0, 1.0)  # Flex += 0.01/0.05 (1 - 0) = 0.2
    assert ws[KW.WORLD.flex] == pytest.approx(0.2)
    assert ws[KW.WORLD.dflex] == pytest.approx(20.0)
    KW.world_step(ws, p, 1.0, 1.0)  # 0.2 + 0.2 (1 - 0.2) = 0.36
    assert ws[KW.WORLD.flex] == pytest.approx(0.36)
    KW.world_step(ws, p, 0.0, 1.0)  # 0.36 - 0.2 0.36 = 0.288, extending
    assert ws[KW.WORLD.flex] == pytest.approx(0.288)
    assert ws[KW.WORLD.dflex] == pytest.approx(-7.2)
    assert ws[KW.WORLD.h] == pytest.approx(6.0 * U * (1 - math.cos(0.288)))


def test_ground_moves_at_4_u_per_s_only_while_the_foot_is_up():
    p = wp()
    ws = np.zeros(KW.N_WS)
    ws[KW.WORLD.belt_x] = 1.0
    KW.world_step(ws, p, 0.5, 0.0)  # up: 4 u/s for 0.01 s
    assert ws[KW.WORLD.belt_x] == pytest.approx(1.0 - 4.0 * U * 0.01)
    assert ws[KW.WORLD.belt_v] == pytest.approx(-4.0 * U)
    KW.world_step(ws, p, 0.5, 1.0)  # down: still
    assert ws[KW.WORLD.belt_x] == pytest.approx(1.0 - 4.0 * U * 0.01)
    assert ws[KW.WORLD.belt_v] == 0.0


def test_down_is_at_most_the_ground_tolerance():
    tol = 1e-3 * U
    assert KW.is_down(0.0, tol) == 1.0
    assert KW.is_down(tol, tol) == 1.0
    assert KW.is_down(1.0001 * tol, tol) == 0.0


def _rect(near_u: float, width_u: float, height_u: float) -> np.ndarray:
    obs = np.zeros((1, KW.N_O))
    obs[0] = (near_u * U, (near_u + width_u) * U, height_u * U)
    return obs


def _monitor(ws: np.ndarray, obs: np.ndarray, h_u: float, dflex: float, belt_x_u: float,
             rf: np.ndarray, ts: np.ndarray | None = None) -> int:
    ws[KW.WORLD.h] = h_u * U
    ws[KW.WORLD.dflex] = dflex
    ws[KW.WORLD.belt_x] = belt_x_u * U
    ts = np.zeros(S.N_TS) if ts is None else ts
    return KW.monitor(ws, ts, wp(), obs, np.zeros(8), rf)


def test_reflexes_inferred_from_the_foot_point_in_the_rectangle():
    obs = _rect(near_u=2.0, width_u=0.24, height_u=1.2)  # scale 1.2: 0.24 u x 1.2 u
    rf = np.zeros((8, 4))
    ws = np.zeros(KW.N_WS)
    ts = np.zeros(S.N_TS)
    # Near face 0.01 u ahead: outside, no event.
    assert _monitor(ws, obs, 0.5, 1.0, -1.99, rf, ts) == REFLEX.none
    # The near face reaches the foot (edge included) while flexing: pp, once.
    assert _monitor(ws, obs, 0.5, 1.0, -2.0, rf, ts) == REFLEX.pp
    assert _monitor(ws, obs, 0.9, 1.0, -2.1, rf, ts) == REFLEX.none  # same episode
    assert ts[S.MONITOR.n_reflex] == 1
    assert rf[0, 1] == pytest.approx(0.02)  # at the monitor's clock: the second step's end
    # Up through the top edge (H = 1.2 u is inside), then above it: the episode ends.
    assert _monitor(ws, obs, 1.2, -1.0, -2.12, rf, ts) == REFLEX.none
    assert _monitor(ws, obs, 1.3, -1.0, -2.14, rf, ts) == REFLEX.none
    # Coming down onto it while extending: a new episode, pe.
    assert _monitor(ws, obs, 1.1, -1.0, -2.16, rf, ts) == REFLEX.pe
    # dFlex/dt = 0 at onset is not flexing: pe. The far face (x = far) is inside too.
    ws2 = np.zeros(KW.N_WS)
    assert _monitor(ws2, obs, 0.2, 0.0, -2.24, np.zeros((8, 4))) == REFLEX.pe
    assert _monitor(np.zeros(KW.N_WS), obs, 0.2, 1.0, -2.2401, np.zeros((8, 4))) == REFLEX.none
    assert list(rf[:2, 0]) == [REFLEX.pp, REFLEX.pe]
    assert rf[0, 3] == 0  # obstacle index


def test_touchdowns_clearing_and_timeout_are_the_monitors_one_rule():
    # sensing.note_footing, which both worlds' monitors call: a touchdown is down now and up
    # the step before; it records the distance, clears once past the far face, and a trial
    # still running at the timeout (within half a step) times out.
    ts, ff = np.zeros(S.N_TS), np.zeros(2)
    ts[S.MONITOR.down] = 1.0
    S.note_footing(ts, ff, 1.0, 0.5, True, 1.0, 0.01)  # still down: no touchdown
    assert ts[S.MONITOR.touchdown] == 0.0 and ts[S.MONITOR.n_footfalls] == 0
    S.note_footing(ts, ff, 0.0, 0.4, True, 1.0, 0.01)  # lift-off
    S.note_footing(ts, ff, 1.0, 0.3, False, 1.0, 0.01)  # down short of the far face
    assert ts[S.MONITOR.touchdown] == 1.0 and list(ff[:1]) == [0.3]
    assert ts[S.MONITOR.outcome] == S.OUTCOME.running
    S.note_footing(ts, ff, 0.0, -0.5, True, 1.0, 0.01)
    S.note_footing(ts, ff, 1.0, -0.6, True, 1.0, 0.01)  # down past it: cleared
    assert ts[S.MONITOR.outcome] == S.OUTCOME.cleared and list(ff) == [0.3, -0.6]
    S.note_footing(ts, ff, 0.0, -0.7, True, 1.0, 0.01)
    S.note_footing(ts, ff, 1.0, -0.8, True, 1.0, 0.01)  # a third, beyond the buffer: counted
    assert ts[S.MONITOR.n_footfalls] == 3 and list(ff) == [0.3, -0.6]
    late = np.zeros(S.N_TS)
    late[S.MONITOR.t] = 0.995
    S.note_footing(late, ff, 0.0, 0.0, False, 1.0, 0.01)
    assert late[S.MONITOR.outcome] == S.OUTCOME.timeout
    # The kinematic world's monitor goes through it: a touchdown there is recorded so too.
    ws, kts, kff = np.zeros(KW.N_WS), np.zeros(S.N_TS), np.zeros(4)
    ws[KW.WORLD.belt_x] = -1.0 * U
    KW.monitor(ws, kts, wp(), _rect(2.0, 0.24, 1.2), kff, np.zeros((4, 4)))
    assert kts[S.MONITOR.touchdown] == 1.0 and kts[S.MONITOR.n_footfalls] == 1
    assert kff[0] == pytest.approx(1.0 * U / 0.07)  # (belt_x + near) / stride


def test_range_reads_the_near_face_ahead_then_nothing():
    obs = _rect(near_u=2.0, width_u=0.24, height_u=1.2)
    assert KW.range_reading(-0.5 * U, obs) == pytest.approx(1.5 * U)
    assert KW.range_reading(-2.0 * U, obs) == 0.0
    # Passed: the physical rangefinder's "nothing in sight" (-1), which the encoder reads so.
    assert KW.range_reading(-2.01 * U, obs) == -1.0
    assert KW.range_reading(0.0, np.zeros((0, KW.N_O))) == -1.0


# -- the controller both worlds share -----------------------------------------------------------
def _inputs(f: np.ndarray, first: tuple[float, float, int], noise: np.ndarray
            ) -> list[tuple[float, float, int, float]]:
    """The (range, foot_down, reflex, noise) the loop fed `controller_step` at each step:
    frame k holds what the world sensed after step k, i.e. step k+1's inputs."""
    rows = [(*first, float(noise[0]))]
    for k in range(len(f) - 1):
        rows.append((float(f[k, K.FRAME.range]), float(f[k, K.FRAME.down]),
                     int(f[k, K.FRAME.reflex]), float(noise[k + 1])))
    return rows


def _replay(params, w0: np.ndarray, seed: int, trial: int,
            rows: list[tuple[float, float, int, float]]) -> tuple[list[float], list[float],
                                                                   np.ndarray]:
    """The same inputs through the policy path (`ElegantStepper.act`, the dm_control one)."""
    st = ElegantStepper(params, weights=w0, seed=seed, max_steps=len(rows) + 2)
    st.trials_started = trial
    st.reset()
    lifts, bls = [], []
    for k, (rng, down, reflex, nz) in enumerate(rows):
        assert st.noise[k] == nz or (math.isnan(nz) and math.isnan(st.noise[k]))
        lifts.append(float(st.act({"range": rng, "foot_down": down, "reflex": reflex})[0]))
        bls.append(st.bl)
    return lifts, bls, st.w.copy()


@pytest.mark.parametrize("world", ["kinematic", "physical"])
def test_same_inputs_give_the_same_controller_outputs_in_either_world(world):
    """A learning trial with reflexes and range noise: the inputs one world's compiled loop fed
    the controller, fed again to the shared controller, give the same Lift, bl and weights,
    bit for bit. Together the two cases show both loops run one controller."""
    cfg = Config() if world == "physical" else kin()
    cfg.controller.range_noise = 0.05
    cal = calibrate(cfg)
    params = params_for(cfg, cal)
    runner = make_runner(cfg, params, seed=3, log_every=1)
    assert isinstance(runner, KinematicRunner if world == "kinematic" else TrialRunner)
    # Learn until a trial with a reflex, then check that trial.
    for i in range(60):
        w0 = runner.weights.copy()
        res = runner.run(d0_for_trial(cfg, 3, i))
        if res.error and np.linalg.norm(w0) > 0:
            break
    assert res.error and res.frames is not None
    f = res.frames[: res.physics_steps]
    first_range = d0_for_trial(cfg, 3, i) * cal.stride_m - cal.range_offset_m
    rows = _inputs(f, (first_range, 1.0, REFLEX.none), runner.stepper.noise)
    lifts, bls, w = _replay(params, w0, 3, i, rows)
    assert np.array_equal(np.array(lifts), f[:, K.FRAME.lift])
    assert np.array_equal(np.array(bls), f[:, K.FRAME.bl])
    assert np.array_equal(w, runner.weights)
    assert not np.array_equal(w, w0)  # the trial's reflex changed them


# -- the ground tolerance ---------------------------------------------------------------------
def _touchdown_phase(cfg: Config) -> float:
    cal = calibrate(cfg)
    f = _free_runner(cfg, cal.amp, cfg.controller.tonic_bl, 8).run(0.0).frames
    late = f[f[:, K.FRAME.time] > 3 * cfg.controller.period]
    down, t = late[:, K.FRAME.down], late[:, K.FRAME.time]
    td = t[1:][(down[1:] > 0) & (down[:-1] == 0)]
    return float(np.mean(td % cfg.controller.period))


def test_ground_tolerance_default_lands_the_foot_when_the_leg_does():
    """A literal H = 0 is no law for this world: at the paper's muscle (0.05 s) H bottoms out
    near 1e-14 u, and touchdown never converges as the tolerance shrinks (each factor of 10
    lands the foot 1-3 Euler steps later). The default is the tolerance, on a grid of factors
    of about 3, that lands the kinematic foot at the physical leg's touchdown phase (0.326 P
    here) within half an Euler step; its neighbours miss by more."""
    paper = kin(paper_preset())
    cal = calibrate(paper)
    f = _free_runner(world_config(paper), cal.amp, 0.25, 8).run(0.0).frames
    h_min = f[f[:, K.FRAME.time] > 3, K.FRAME.foot_z].min() / U
    assert 0.0 < h_min < 1e-10

    physical = _touchdown_phase(Config())
    default = Config().world.ground_tolerance
    phases = {}
    for tol in (default / 3.0, default, default * 10 / 3):
        phases[tol] = _touchdown_phase(kin(ground_tolerance=tol))
    miss = {tol: abs(ph - physical) for tol, ph in phases.items()}
    assert miss[default] <= 0.5 * Config().world.timestep
    assert all(m > miss[default] for tol, m in miss.items() if tol != default)
    ordered = [phases[t] for t in sorted(phases)]
    assert ordered[0] > ordered[1] > ordered[2]  # smaller tolerance, later touchdown


# -- literals, configuration, refusals ------------------------------------------------------------
def test_paper_preset_in_the_kinematic_world_reads_only_the_literals_that_cannot_run():
    cfg = kin(paper_preset())
    assert {r.name for r in readings_applied(cfg)} == {r.name for r in READINGS}
    run = world_config(cfg)
    assert run.model.tau_flex == 0.05 and (run.controller.bl_min, run.controller.bl_max) == (
        0.05, 0.55) and run.controller.trace_source == "stm"
    # The literals that do run are kept as the paper wrote them.
    assert run.controller.learning_rate == 0.0005 and run.controller.epsilon == 0.1
    assert world_config(paper_preset()) is not None
    assert readings_applied(paper_preset()) == []  # the physical world runs what it is given
    assert readings_applied(kin(paper_preset(), literal_readings=False)) == []
    assert params_for(cfg, calibrate(cfg)).bl_max == 0.55


def test_literal_evidence_shows_each_literal_cannot_run():
    from elegant_mj.experiments.literal_evidence import measure

    ev = {r["name"]: r["evidence"] for r in measure()}
    tau = ev["tau_FLEX"]
    assert tau["touchdowns_per_trial"] == 0 and tau["outcomes"] == {"timeout": 3}
    assert tau["min_foot_height_u"] > 10 * Config().world.ground_tolerance
    bl = ev["bl+ = bl-"]
    assert bl["bl_values"] == [0.3] and bl["weight_norm"] == pytest.approx(1.0)
    assert ev["x_act traces s_i (eq. 4)"]["weight_norm"] == 0.0


def test_world_step_drives_the_controller_and_pp_response_is_an_option():
    cfg = kin()
    assert step_s(cfg) == 0.01 and step_s(Config()) == Config().model.timestep
    assert params_for(cfg, calibrate(cfg)).amp_pp == 0.0
    on = kin(pp_response=True)
    assert params_for(on, calibrate(on)).amp_pp == calibrate(on).amp_pp > 0.0
    with pytest.raises(ValueError, match="steps"):
        KinematicRunner(cfg, params_for(Config(), calibrate(Config())))


def test_kinematic_calibration_is_measured_and_cached_apart(tmp_path, monkeypatch):
    monkeypatch.setenv("ELEGANT_MJ_CACHE", str(tmp_path))
    cal = calibrate(kin())
    assert cal.peak_height_u == pytest.approx(1.0, abs=1e-4)
    assert cal.reflex_height_u == pytest.approx(2.0, abs=1e-4)
    assert cal.range_offset_m == 0.0
    assert cal.amp == pytest.approx(math.acos(5 / 6), abs=2e-3)  # Flex reaches its Lift
    # S is the ground travel per cycle, a whole number of 0.04 u Euler steps.
    steps = cal.stride_m / U / (4.0 * 0.01)
    assert steps == pytest.approx(round(steps), abs=1e-6)
    assert cal.key != calibrate(Config()).key
    assert len(list(tmp_path.glob("calibration-*.json"))) == 2


def test_course_trials_run_in_the_kinematic_world():
    cfg = kin()
    cfg.course.enabled = True
    runner = make_runner(cfg, params_for(cfg, calibrate(cfg)), seed=1)
    res = runner.run(6.5)
    assert res.course is not None and res.outcome in ("cleared", "timeout")
    rec = res.record(1)
    assert len(rec["obstacles"]) == len(res.course.obstacles)


def test_environments_refuse_the_kinematic_world():
    from elegant_mj.env import load

    with pytest.raises(ConfigError, match="physical world only"):
        load(config=kin())


def test_resume_of_the_other_world_is_refused(tmp_path, capsys):
    from elegant_mj.cli.main import main

    out = tmp_path / "run"
    assert main(["learn", "--world", "kinematic", "--trials", "3", "--out", str(out),
                 "--quiet"]) == 0
    before = (out / "trials.jsonl").read_bytes()
    capsys.readouterr()
    assert main(["learn", "--resume", "--world", "physical", "--trials", "5", "--out",
                 str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "kinematic world, not the physical one" in err[0]
    assert (out / "trials.jsonl").read_bytes() == before
    # The same run resumed as it was started continues it.
    assert main(["learn", "--resume", "--trials", "5", "--out", str(out), "--quiet"]) == 0
    assert len((out / "trials.jsonl").read_text().splitlines()) == 5
    from elegant_mj.sim.run_files import check_same_run

    with pytest.raises(ResumeError, match="kinematic world"):
        check_same_run(Config(), out, done=None)


def test_outcomes_and_no_stall_in_the_kinematic_world():
    cfg = kin()
    cfg.run.trials = 20
    runner = make_runner(cfg, params_for(cfg, calibrate(cfg)), seed=0)
    outcomes = {runner.run(d0_for_trial(cfg, 0, i)).outcome for i in range(20)}
    assert outcomes <= {"cleared", "timeout"}  # the foot passes through: never "failed"
    assert S.OUTCOME_NAMES[S.OUTCOME.cleared] in outcomes
    assert L.REFLEX_NAMES[REFLEX.pp] == "pp"


def test_bench_times_both_worlds_on_the_same_trials():
    from elegant_mj.bench.kinematic_bench import KINEMATIC_TRIALS_PER_PHYSICAL, world_rates

    r = world_rates(Config(), trials=1, repeats=1)
    assert r["trials_timed"] == {"physical": 1, "kinematic": KINEMATIC_TRIALS_PER_PHYSICAL}
    assert r["physical_trials_per_s"] > 0 and r["kinematic_trials_per_s"] > 0
    assert r["kinematic_to_physical_trials_ratio"] == pytest.approx(
        r["kinematic_trials_per_s"] / r["physical_trials_per_s"], rel=0.02)


def test_mcap_log_of_the_kinematic_world_has_the_same_topics(tmp_path):
    from elegant_mj.cli.main import main
    from elegant_mj.logs.info import info
    from elegant_mj.logs.run_logger import TOPICS

    out = tmp_path / "run"
    assert main(["learn", "--world", "kinematic", "--trials", "3", "--out", str(out), "--quiet",
                 "--mcap"]) == 0
    li = info(out / "log.mcap")
    topics = {t["topic"] for t in li.topics}
    assert li.complete and set(TOPICS) - {"/reflex"} <= topics <= set(TOPICS)  # /reflex: events
    run = li.metadata["run"]
    assert run["world"] == "kinematic" and run["timestep_s"] == "0.01"
    assert run["frame_rate_hz"] == "50" and run["log_every"] == "2"
    assert len(li.trials) == 3


def test_the_kinematic_world_never_imports_mujoco_nor_a_logs_modules(tmp_path):
    """A kinematic run steps no MuJoCo model and writes no log: MuJoCo, dm_control and the
    MCAP modules stay unimported (0.3 s of start-up, and as much in every worker, before)."""
    import subprocess
    import sys

    code = ("import sys; from elegant_mj.cli.main import main; "
            f"rc = main(['learn', '--world', 'kinematic', '--trials', '3', '--out', "
            f"{str(tmp_path / 'k')!r}]); "
            "print(rc, *(m in sys.modules for m in ('mujoco', 'dm_control', 'mcap')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert r.stdout.split()[-4:] == ["0", "False", "False", "False"], r.stderr[-2000:]
