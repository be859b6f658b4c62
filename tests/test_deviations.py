"""Each default that departs from the paper (docs/MODEL_DEVIATIONS.md), shown by a test."""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest

from elegant_mj.config import Config, paper_preset
from elegant_mj.controllers import REFLEX, ElegantStepper
from elegant_mj.controllers import layout as L
from elegant_mj.controllers.learning import learn as eq7
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.model import build_model
from elegant_mj.sim.params import stepper_params
from elegant_mj.sim.physics import LegPhysics
from elegant_mj.sim.runner import learn
from elegant_mj.sim.trial import TrialRunner, d0_for_trial


def test_paper_tau_flex_never_lets_the_foot_down():
    """tau_FLEX = 5 s: the foot does not come back to the belt within a trial."""
    cfg = paper_preset()
    cfg.run.trials = 2
    recs = []
    learn(cfg, on_trial=lambda i, r, w: recs.append(r))
    for r in recs:
        assert r.outcome == "timeout"
        assert len(r.footfalls) <= 1  # at most the touchdown right after the first lift-off


def _params(**kw):
    """The default controller (from Config) on a 0.01 s step, with round test amplitudes."""
    p = stepper_params(Config(), amp=0.7, amp_reflex=0.9, amp_pp=1.1, stride_m=0.05,
                       range_offset_m=0.0)
    return dataclasses.replace(p, dt=0.01, **kw)


def test_equal_paper_bounds_freeze_bl():
    st = ElegantStepper(_params(bl_min=0.3, bl_max=0.3), weights=np.ones(40) / np.sqrt(40))
    for _ in range(300):
        st.act({"range": 0.1, "foot_down": 1, "reflex": 0})
        assert st.bl == 0.3
    st = ElegantStepper(_params(), weights=np.ones(40) / np.sqrt(40))
    for _ in range(100):
        st.act({"range": 0.1, "foot_down": 1, "reflex": 0})
    assert st.bl < 0.25  # the default window lets the BLN act


def test_literal_eq4_never_starts_learning():
    for source, learns in (("synapse", False), ("stm", True)):
        st = ElegantStepper(_params(trace_synapse=source == "synapse"))
        for _ in range(60):
            st.act({"range": 0.1, "foot_down": 1, "reflex": 0})
        st.act({"range": 0.1, "foot_down": 0, "reflex": REFLEX.pp})
        assert bool(np.any(st.w)) is learns


def test_paper_learning_rate_freezes_the_weights(cfg, calibration):
    """a_act = 0.0005: after the first event normalises w, later events barely move it."""
    changes = {}
    for rate in (0.0005, cfg.controller.learning_rate):
        c = copy.deepcopy(cfg)
        c.controller.learning_rate = rate
        c.run.trials = 25
        ws: list[np.ndarray] = []
        learn(c, calibration=calibration, on_trial=lambda i, r, w, ws=ws: ws.append(w.copy()))
        first = next(i for i, w in enumerate(ws) if np.any(w))
        changes[rate] = float(np.linalg.norm(ws[-1] - ws[first]))
    assert changes[0.0005] < 0.01
    assert changes[cfg.controller.learning_rate] > 0.3


def test_results_do_not_depend_on_the_physics_step(cfg):
    """dt = 2 ms against 1 ms, over a grid of 11 starts. Measured: strides 61.60 and 62.20 mm
    (0.96 % apart), the first two footfalls within 0.0022 S, and 1 start of 11 whose error
    flips (0.64 against 0.73). At 4 ms the footfalls move by 0.23 S, far outside these bounds.
    """
    out = {}
    for dt in (0.002, 0.001):
        c = copy.deepcopy(cfg)
        c.model.timestep = dt
        cal = calibrate(c)
        runner = TrialRunner(c, params_for(c, cal))
        out[dt] = (cal.stride_m, [runner.run(float(d0)) for d0 in np.linspace(6, 7, 11)])
    (s2, r2), (s1, r1) = out[0.002], out[0.001]
    assert s2 == pytest.approx(s1, rel=0.01)
    for a, b in zip(r2, r1, strict=True):
        assert a.footfalls[0] == pytest.approx(b.footfalls[0], abs=0.005)
        assert a.footfalls[1] == pytest.approx(b.footfalls[1], abs=0.005)
    assert sum(a.error != b.error for a, b in zip(r2, r1, strict=True)) <= 1


def test_lift_reflex_default_widens_the_clearance_window(cfg):
    from elegant_mj.experiments.clearance_window import clearance_window

    widths = {}
    for h in (1.5, cfg.controller.lift_reflex_height):
        c = copy.deepcopy(cfg)
        c.controller.lift_reflex_height = h
        widths[h] = clearance_window(c, n=41)["window_width_S"]
    assert widths[cfg.controller.lift_reflex_height] > widths[1.5] + 0.04


def _lag_63(tau: float, kinematic: bool) -> float:
    """Seconds from burst onset (half-amplitude point) until 63 % of the swing's rise."""
    from elegant_mj.config import Config
    from elegant_mj.sim import kernel as K
    from elegant_mj.sim.calibration import _free_runner

    c = Config()
    c.model.tau_flex = tau
    f = _free_runner(c, 0.7, 0.5, 1).run(0.0).frames
    assert f is not None
    t = f[:, K.FRAME.time]
    if kinematic:  # the paper: foot height follows Flex with no further dynamics
        x, final = f[:, K.FRAME.flex], 0.7
    else:
        x, final = f[:, K.FRAME.q], 0.7 - c.model.stance_preload
    return float(t[np.argmax(x >= 0.632 * final)])


def test_muscle_default_matches_the_papers_lift_to_foot_lag():
    """The paper's foot follows Flex (tau 0.05 s) instantly. Ours goes through a servo and a
    stance preload too; tau_FLEX = 0.03 s brings the whole lag back to the paper's."""
    paper = _lag_63(0.05, kinematic=True)
    ours = _lag_63(0.03, kinematic=False)
    literal = _lag_63(0.05, kinematic=False)
    assert abs(ours - paper) < 0.015
    assert literal - paper > 0.025


def test_default_range_cells_cover_zero_to_four_strides():
    """N = 40 cells of 0.1 S (the defaults): the encoder sees the obstacle from 4 S in."""
    st = ElegantStepper(stepper_params(Config(), 0.7, 0.9, 1.1, stride_m=0.05,
                                       range_offset_m=0.0))
    cells = {}
    for d in (0.05, 2.05, 3.95, 4.05, 6.5):
        st.act({"range": d * 0.05, "foot_down": 1, "reflex": 0})
        cells[d] = int(st.s[L.STATE.cell])
    assert cells == {0.05: 0, 2.05: 20, 3.95: 39, 4.05: -1, 6.5: -1}


def test_larger_epsilon_spreads_the_change_over_eligible_cells():
    """Eq. 7's factor (|w_i| + eps): after the first event has set w to one cell, ten pp events
    with four equally eligible cells leave the other three with a share of the unit norm that
    eps sets: tiny at the paper's 0.1 (the large weight soaks it up), large at 2.5."""
    share = {}
    for eps in (0.1, 2.5):
        w = np.array([1.0, 0.0, 0.0, 0.0])
        for _ in range(10):
            eq7(w, np.full(4, 0.25), 1.0, 0.3, eps)
        share[eps] = float(np.sum(w[1:] ** 2))
    assert share[0.1] < 0.05
    assert share[2.5] > 0.5


def test_pp_response_targets_2_5_u_and_holds(calibration):
    """The calibrated paw-placement Lift peaks at 2.5 u (above the largest box, 1.5 u), and the
    response lasts 0.15 s, or to the end of the burst if that is later."""
    assert calibration.pp_height_u == pytest.approx(2.5, abs=0.005)
    st = ElegantStepper(_params())  # dt 0.01 s, bl = T_bl = 0.25, amp_pp 1.1
    far = {"range": 1.0, "foot_down": 1, "reflex": 0}
    for _ in range(50):  # to phi = 0.5: the burst is over
        st.act(far)
    held = [st.act({**far, "reflex": REFLEX.pp})[0]] + [st.act(far)[0] for _ in range(30)]
    assert sum(x >= 1.1 for x in held) == 15  # 0.15 s of 0.01 s steps
    assert held[15] == 0.0
    st.reset()
    for _ in range(5):  # phi = 0.05, in the burst
        st.act(far)
    held = [st.act({**far, "reflex": REFLEX.pp})[0]] + [st.act(far)[0] for _ in range(30)]
    # Held to the burst's end (phi = bl = 0.25): 0.19 s from the pp at t = 0.05 s, not 0.15 s.
    assert sum(x >= 1.1 for x in held) == 19


def test_foot_is_a_sphere_of_0_04_u(cfg):
    for unit in (cfg.model.unit_length, 0.1):
        c = copy.deepcopy(cfg)
        c.model.unit_length = unit
        m = build_model(c)
        g = m.geom("foot")
        assert int(g.type[0]) == int(mujoco.mjtGeom.mjGEOM_SPHERE)
        assert g.size[0] == pytest.approx(0.04 * unit)


def test_stance_gate_is_foot_belt_or_foot_on_an_obstacle_top(cfg):
    """g = 1 when the foot-belt sensor finds contact, or the foot's obstacle sensor finds one
    whose normal is vertical (the top face); not against a face, not for the shank."""
    ph = LegPhysics.build(cfg)
    idx, top = ph.idx, ph.tp[S.TRIAL_PARAM.top_nz]
    sd = np.zeros_like(ph.data.sensordata)
    foot, shank = idx[S.SENSOR.obs0], idx[S.SENSOR.obs0 + 1]

    def down(**set_):
        sd[:] = 0.0
        for adr, v in set_.items():
            sd[{"belt": idx[S.SENSOR.foot_belt], "foot": foot, "shank": shank,
                "foot_nz": foot + S.CONTACT.normal_z,
                "shank_nz": shank + S.CONTACT.normal_z}[adr]] = v
        return S.foot_down(sd, idx, top)

    assert down() == 0.0
    assert down(belt=1.0) == 1.0
    assert down(foot=1.0, foot_nz=1.0) == 1.0
    assert down(foot=1.0, foot_nz=0.2) == 0.0  # the near face: a paw-placement, not stance
    assert down(shank=1.0, shank_nz=1.0) == 0.0


def test_stance_is_held_by_the_joint_limit_not_the_foot_belt_pair(cfg, calibration):
    """Standing with Flex = 0 for 0.5 s: the foot-belt pair finds the contact but pushes with
    about 0.1 N (measured 0.117 N), while the hip's joint limit carries the servo's preload
    torque (measured 5.9 N m); a stiff pair would push with about 1e4 N."""
    ph = LegPhysics.build(cfg, stride_m=calibration.stride_m)
    ph.reset_trial(6.0)
    m, d = ph.model.ptr, ph.data.ptr
    force = []
    for _ in range(250):
        mujoco.mj_step(m, d)
        force.append(d.sensordata[ph.idx[S.SENSOR.foot_belt] + S.CONTACT.force_n])
    assert d.sensordata[ph.idx[S.SENSOR.foot_belt] + S.CONTACT.found] > 0
    assert max(force) < 0.2
    limit_torque = abs(d.qfrc_constraint[m.jnt_dofadr[m.joint("hip").id]])
    assert 4.0 < limit_torque < 8.0
    assert abs(d.qpos[ph.hip_qpos]) < 0.005


def test_stalled_trial_ends_as_failed_after_three_cycles(cfg, calibration):
    """Seed 0's trial 21 (the default run) stalls against the box: with stall_cycles = 3 it
    ends "failed" after 3 cycles of unbroken obstacle contact (measured: 1501 contact steps).
    Without the rule the same trial is not "failed": it frees itself 64 steps later and clears.
    """
    c = copy.deepcopy(cfg)
    c.run.trials, c.run.seed = 20, 0
    ws: list[np.ndarray] = []
    learn(c, calibration=calibration, on_trial=lambda i, r, w: ws.append(w.copy()))
    d0 = d0_for_trial(c, 0, 20)
    out = {}
    for stall in (c.trial.stall_cycles, 1000.0):
        c2 = copy.deepcopy(c)
        c2.trial.stall_cycles = stall
        runner = TrialRunner(c2, params_for(c2, calibration), weights=ws[-1], log_every=1)
        out[stall] = runner.run(d0)
    failed, free = out[c.trial.stall_cycles], out[1000.0]
    assert failed.outcome == "failed"
    n = round(c.trial.stall_cycles * c.controller.period / c.model.timestep)
    f = failed.frames
    assert f is not None and f[-n:, K.FRAME.obs_found].min() == 1.0
    assert free.outcome != "failed" and free.physics_steps > failed.physics_steps
