"""Each default that departs from the paper (docs/MODEL_DEVIATIONS.md), shown by a test."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from elegant_mj.controllers import REFLEX_PP, ElegantStepper

from elegant_mj.config import Config, paper_preset
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.params import stepper_params
from elegant_mj.sim.runner import learn
from elegant_mj.sim.trial import TrialRunner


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
        st.act({"range": 0.1, "foot_down": 0, "reflex": REFLEX_PP})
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


def test_range_cells_cover_four_strides(cfg):
    assert cfg.controller.n_cells * cfg.controller.cell_width == pytest.approx(4.0)


def test_results_do_not_depend_on_the_physics_step(cfg):
    """dt = 2 ms against 1 ms: the same stride (within 1 %), the same footfalls up to the first
    contact (within 0.05 S), and the same error rate over a grid of starts (within 0.2).
    Single trials near a window edge can flip; the statistics do not."""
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
        assert a.footfalls[0] == pytest.approx(b.footfalls[0], abs=0.05)
        assert a.footfalls[1] == pytest.approx(b.footfalls[1], abs=0.05)
    rate2 = np.mean([r.error for r in r2])
    rate1 = np.mean([r.error for r in r1])
    assert abs(rate2 - rate1) <= 0.2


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
    t = f[:, K.F_TIME]
    if kinematic:  # the paper: foot height follows Flex with no further dynamics
        x, final = f[:, K.F_FLEX], 0.7
    else:
        x, final = f[:, K.F_Q], 0.7 - c.model.stance_preload
    return float(t[np.argmax(x >= 0.632 * final)])


def test_muscle_default_matches_the_papers_lift_to_foot_lag():
    """The paper's foot follows Flex (tau 0.05 s) instantly. Ours goes through a servo and a
    stance preload too; tau_FLEX = 0.03 s brings the whole lag back to the paper's."""
    paper = _lag_63(0.05, kinematic=True)
    ours = _lag_63(0.03, kinematic=False)
    literal = _lag_63(0.05, kinematic=False)
    assert abs(ours - paper) < 0.015
    assert literal - paper > 0.025
