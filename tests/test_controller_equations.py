"""Each controller equation against hand-computed values."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from elegant_mj.config import Config, ControllerConfig, physics_key
from elegant_mj.config.validate import DECLARED
from elegant_mj.controllers import REFLEX, ElegantStepper, StepperParams
from elegant_mj.controllers import layout as L
from elegant_mj.controllers.bln import bl_update, bln_drive, stm_update, trace_update
from elegant_mj.controllers.cpg import advance_phase, burst_shape, phase_pulse
from elegant_mj.controllers.encoder import encode_cell, range_to_strides
from elegant_mj.controllers.learning import learn
from elegant_mj.sim.params import NOT_FROM_CONTROLLER, stepper_params


def test_burst_half_amplitude_points_and_plateau():
    assert burst_shape(0.0, 0.25, 0.05) == pytest.approx(0.5)
    assert burst_shape(0.25, 0.25, 0.05) == pytest.approx(0.5)
    assert burst_shape(0.1, 0.25, 0.05) == 1.0
    assert burst_shape(0.5, 0.25, 0.05) == 0.0
    # The rising ramp starts in the previous cycle: at phi = 1 - s/4 it is a quarter up.
    assert burst_shape(1.0 - 0.0125, 0.25, 0.05) == pytest.approx(0.25)
    assert burst_shape(0.26, 0.25, 0.05) == pytest.approx(0.3)
    # Without softness, a rectangle.
    assert burst_shape(0.2, 0.25, 0.0) == 1.0
    assert burst_shape(0.3, 0.25, 0.0) == 0.0


def test_phase_pulse_and_clock():
    assert phase_pulse(0.01, 0.02) == 1.0
    assert phase_pulse(0.03, 0.02) == 0.0
    phi, wrapped = advance_phase(0.995, 0.01, 1.0)
    assert wrapped and phi == pytest.approx(0.005)
    phi, wrapped = advance_phase(0.5, 0.01, 2.0)
    assert not wrapped and phi == pytest.approx(0.505)


def test_range_encoder():
    # (0.1025 m reading + 0.01 m offset) / 0.05 m stride = 2.25 S -> cell 22 of width 0.1 S.
    d = range_to_strides(0.1025, 0.01, 0.05, 0.0)
    assert d == pytest.approx(2.25)
    assert encode_cell(d, 0.1, 40) == 22
    assert encode_cell(0.0, 0.1, 40) == 0
    assert encode_cell(0.0999, 0.1, 40) == 0
    assert encode_cell(3.99, 0.1, 40) == 39
    assert encode_cell(4.0, 0.1, 40) == -1  # beyond the last cell: none is on
    assert range_to_strides(-1.0, 0.01, 0.05, 0.0) == -1.0  # nothing in sight
    assert encode_cell(-1.0, 0.1, 40) == -1
    assert range_to_strides(0.1, 0.01, 0.05, 0.3) == pytest.approx(2.5)  # additive noise


def test_stm_eq2():
    x = np.zeros(5)
    stm_update(x, 3, 1.0, 0.01, 1.0)
    assert x[3] == pytest.approx(0.01) and x.sum() == pytest.approx(0.01)
    x[:] = 0.5
    stm_update(x, 3, 0.0, 0.01, 1.0)  # gate closed (foot in the air): pure decay
    assert np.allclose(x, 0.5 * 0.99)
    x[:] = 0.0
    stm_update(x, -1, 1.0, 0.01, 1.0)  # nothing in range
    assert not x.any()


def test_traces_eq4_follow_stm_or_synapse():
    stm = np.array([0.0, 0.4, 0.2])
    w = np.zeros(3)
    act = np.zeros(3)
    trace_update(act, stm, w, 0.1, 1.0, False)
    assert np.allclose(act, [0.0, 0.04, 0.02])
    act[:] = 0.0
    trace_update(act, stm, w, 0.1, 1.0, True)  # literal eq. 4 with w = 0: stays 0
    assert not act.any()
    w[:] = [0.0, 0.5, -1.0]
    trace_update(act, stm, w, 0.1, 1.0, True)
    assert np.allclose(act, [0.0, 0.02, -0.02])


def test_bln_eqs_3_5_6():
    w = np.array([0.5, -0.25, 0.0])
    stm = np.array([0.4, 0.4, 1.0])
    assert bln_drive(w, stm) == pytest.approx(0.1)
    # bl + dt/tau (-bl - a dbl + T) = 0.25 + 0.03 (-0.25 - 0.1 + 0.25) = 0.247
    assert bl_update(0.25, 0.2, 0.01, 1 / 3, 0.5, 0.25, 0.05, 0.55) == pytest.approx(0.247)
    # Larger w gives a shorter burst: the sign of eq. 6.
    assert bl_update(0.25, 0.5, 0.01, 1 / 3, 0.5, 0.25, 0.05, 0.55) < 0.25
    assert bl_update(0.25, -0.5, 0.01, 1 / 3, 0.5, 0.25, 0.05, 0.55) > 0.25
    # Hard clip.
    assert bl_update(0.06, 100.0, 0.01, 1 / 3, 0.5, 0.25, 0.05, 0.55) == 0.05
    assert bl_update(0.54, -100.0, 0.01, 1 / 3, 0.5, 0.25, 0.05, 0.55) == 0.55


def test_learning_eq7_and_renormalisation():
    w = np.zeros(3)
    act = np.array([0.5, 0.0, 0.2])
    learn(w, act, 1.0, 0.5, 0.1)  # dw = [0.025, 0, 0.01], then ||w|| = 1
    n = math.hypot(0.025, 0.01)
    assert np.allclose(w, [0.025 / n, 0.0, 0.01 / n])
    assert np.linalg.norm(w) == pytest.approx(1.0)
    w2 = w.copy()
    learn(w2, act, -1.0, 0.5, 0.1)  # paw extension lowers the eligible weights
    assert w2[0] < w[0]
    z = np.zeros(3)
    learn(z, np.zeros(3), 1.0, 0.5, 0.1)  # w = 0 and no eligibility: no renormalisation
    assert not z.any()


def _params(**kw):
    """The default controller (from Config) on a 0.01 s step, with round test amplitudes."""
    p = stepper_params(Config(), amp=0.7, amp_reflex=0.9, amp_pp=1.1, stride_m=0.05,
                       range_offset_m=0.0)
    return dataclasses.replace(p, dt=0.01, **kw)


def test_stepper_lift_reflex_at_burst_onset():
    st = ElegantStepper(_params())
    obs_far = {"range": 0.5, "foot_down": 1, "reflex": 0}  # 10 S ahead
    obs_near = {"range": 0.02, "foot_down": 1, "reflex": 0}  # 0.4 S ahead
    lifts = [st.act(obs_far)[0] for _ in range(90)]
    assert max(lifts) == pytest.approx(0.7)
    lifts = [st.act(obs_near)[0] for _ in range(100)]  # the onset of cycle 2 (phi 0.975)
    assert max(lifts) == pytest.approx(0.9)
    assert st.s[L.STATE.lift_reflex] == 1.0
    st.reset()
    lifts = [st.act(obs_near)[0] for _ in range(20)]  # the first swing starts at reset
    assert max(lifts) == pytest.approx(0.7)


def test_stepper_pp_response_and_learning_signs():
    st = ElegantStepper(_params(learning_rate=0.5, epsilon=0.1))
    obs = {"range": 0.1025, "foot_down": 1, "reflex": 0}
    for _ in range(50):
        st.act(obs)
    cell = int(st.s[L.STATE.cell])
    assert cell == 20  # 0.1025 m / 0.05 m = 2.05 S
    lift = st.act({"range": 0.1025, "foot_down": 0, "reflex": REFLEX.pp})[0]
    assert lift >= 1.1  # paw placement lifts the paw higher
    assert st.w[cell] > 0  # pp: weights up -> shorter strides
    st2 = ElegantStepper(_params(learning_rate=0.5, epsilon=0.1))
    for _ in range(50):
        st2.act(obs)
    st2.act({"range": 0.1025, "foot_down": 1, "reflex": REFLEX.pe})
    assert st2.w[cell] < 0  # pe: weights down -> longer strides


def test_stepper_reset_keeps_weights_clears_state():
    st = ElegantStepper(_params(), weights=np.full(40, 0.1))
    for _ in range(30):
        st.act({"range": 0.1, "foot_down": 1, "reflex": 0})
    assert st.stm.any()
    st.reset()
    assert not st.stm.any() and not st.act_trace.any()
    assert st.bl == pytest.approx(0.25)
    assert np.allclose(st.w, 0.1)


def test_stepper_params_have_no_defaults_of_their_own():
    for f in dataclasses.fields(StepperParams):
        assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING, f.name


def test_vector_packs_every_field_at_its_index():
    unpacked = ("range_noise", "range_dropout")
    names = [f.name for f in dataclasses.fields(StepperParams) if f.name not in unpacked]
    p = StepperParams(**{n: 10.0 + k for k, n in enumerate(names)},
                      **{n: 0.0 for n in unpacked})
    v = p.vector()
    assert sorted(L.PARAM_INDEX.values()) == list(range(L.N_PARAMS))
    for k, n in enumerate(names):
        assert v[L.PARAM_INDEX[n]] == 10.0 + k, n


def test_every_controller_setting_reaches_the_controller_or_the_calibration():
    """One source: changing any ControllerConfig field changes the packed vector (or range
    noise), or, for the calibration targets, the calibration key."""
    base_cfg = Config()
    base = stepper_params(base_cfg, 0.7, 0.9, 1.1, 0.05, 0.0)
    for f in dataclasses.fields(ControllerConfig):
        cfg = Config()
        old = getattr(cfg.controller, f.name)
        if f.name == "gate_scaled":
            continue  # acts through the measured gate gain: tests/test_study_conditions.py
        if isinstance(old, str):
            new = next(v for v in DECLARED[f"controller.{f.name}"][1].choices if v != old)
        else:
            new = old + 1 if isinstance(old, int) else old * 1.5 + 0.01
        setattr(cfg.controller, f.name, new)
        p = stepper_params(cfg, 0.7, 0.9, 1.1, 0.05, 0.0)
        moved = (not np.array_equal(p.vector(), base.vector())
                 or p.range_noise != base.range_noise
                 or p.range_dropout != base.range_dropout)
        recalibrated = physics_key(cfg) != physics_key(base_cfg)
        assert moved or recalibrated, f.name
    # The non-controller fields come from the model section and the calibration.
    cfg = Config()
    cfg.model.timestep = 0.001
    p = stepper_params(cfg, 0.7, 0.9, 1.1, 0.05, 0.01, learn=False)
    assert (p.dt, p.amp, p.amp_reflex, p.amp_pp, p.stride_m, p.range_offset_m, p.learn) == (
        0.001, 0.7, 0.9, 1.1, 0.05, 0.01, False)
    assert "dt" in NOT_FROM_CONTROLLER


def test_default_controller_uses_the_config_defaults():
    p = stepper_params(Config(), 0.7, 0.9, 1.1, 0.05, 0.0)
    c = ControllerConfig()
    assert (p.learning_rate, p.epsilon, p.n_cells) == (c.learning_rate, c.epsilon, c.n_cells)


def test_controllers_do_not_import_mujoco():
    code = ("import sys, controllers, controllers.stepper; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'dm_control', "
            "'elegant_mj')]; print(bad); sys.exit(1 if bad else 0)")
    # The folder is imported on its own (as `controllers`, from the checkout's root) so that any
    # import of elegant_mj or MuJoCo from inside it shows, whatever the working directory.
    root = Path(__file__).resolve().parent.parent
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root)
    assert r.returncode == 0, r.stdout + r.stderr
