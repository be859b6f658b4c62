"""The studies' conditions (MODEL.md §7) change what they must: gates, eligibility, faults."""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from elegant_mj.config import ConfigError, resolve
from elegant_mj.controllers import REFLEX, ElegantStepper
from elegant_mj.controllers import layout as L
from elegant_mj.controllers.encoder import range_to_strides
from elegant_mj.controllers.stepper import trial_noise

IN_SIGHT = 0.1025  # m: 2.05 S at stride 0.05 m, cell 20


def _params(**kw):
    from elegant_mj.config import Config
    from elegant_mj.sim.params import stepper_params

    cfg = Config()
    cfg.model.timestep = 0.002
    p = stepper_params(cfg, 0.7, 0.9, 1.1, 0.05, 0.0)
    for k, v in kw.items():
        setattr(p, k, v)
    return p


def _steps(st, n, foot_down, rng_m=IN_SIGHT):
    for _ in range(n):
        st.act({"range": rng_m, "foot_down": foot_down, "reflex": 0})


def test_continuous_gate_loads_stm_in_swing_and_stance_gate_does_not():
    stance = ElegantStepper(_params(gate=L.GATE.stance))
    cont = ElegantStepper(_params(gate=L.GATE.continuous))
    _steps(stance, 100, foot_down=0)
    _steps(cont, 100, foot_down=0)
    assert not stance.stm.any()
    assert cont.stm[20] == pytest.approx(1.0 - (1.0 - 0.002) ** 100)
    # In stance both load.
    _steps(stance, 100, foot_down=1)
    assert stance.stm[20] > 0.1


def test_swing_gate_is_the_mirror_of_stance():
    st = ElegantStepper(_params(gate=L.GATE.swing, gate_gain=2.0))
    _steps(st, 100, foot_down=1)
    assert not st.stm.any()
    _steps(st, 100, foot_down=0)
    assert st.stm[20] == pytest.approx(2.0 * (1.0 - (1.0 - 0.002) ** 100))


def test_phase_pulse_gate_loads_stm_only_during_the_pulse():
    gain = 30.0
    st = ElegantStepper(_params(gate=L.GATE.phase, gate_gain=gain, phase_pulse=0.02))
    loaded, decayed = [], []
    for _ in range(1200):  # 2.4 cycles, foot down throughout (a stance gate would load always)
        phi = st.s[L.STATE.phi]
        before = st.stm[20]
        _steps(st, 1, foot_down=1)
        (loaded if phi < 0.02 else decayed).append(st.stm[20] - before)
    assert len(loaded) == 30  # 10 steps of 2 ms per pulse, 3 pulses (phi 0 at the start)
    assert min(loaded) > 0.0
    assert max(decayed) <= 0.0
    # One pulse of gain g for 0.02 s: x = g (1 - (1 - dt/tau)^10), then decay until the next.
    assert st.stm[20] > 0.5
    assert sum(1 for x in decayed if x < 0.0) == len(decayed)


def test_scaled_gates_match_the_stance_gates_drive(cfg, calibration):
    from elegant_mj.sim.calibration import params_for
    from elegant_mj.sim.gating import stance_fraction

    duty = stance_fraction(cfg, calibration.amp)
    assert 0.5 < duty < 0.9  # the foot is down most of a nominal cycle (tonic bl 0.25)
    for gate, open_time in (("phase", cfg.controller.phase_pulse), ("swing", 1.0 - duty)):
        c = resolve(overrides=[f"controller.gate={gate}"])
        p = params_for(c, calibration)
        assert p.gate == L.GATE_NAMES.index(gate)
        assert p.gate_gain * open_time == pytest.approx(duty)
        c = resolve(overrides=[f"controller.gate={gate}", "controller.gate_scaled=false"])
        assert params_for(c, calibration).gate_gain == 1.0
    assert params_for(cfg, calibration).gate == L.GATE.stance


def test_no_eligibility_trace_credits_the_stm_at_the_reflex():
    runs = {}
    for none in (False, True):
        st = ElegantStepper(_params(eligibility_none=none, learning_rate=0.5, epsilon=0.1))
        _steps(st, 300, foot_down=1)  # load cell 20
        _steps(st, 300, foot_down=1, rng_m=0.0525)  # then cell 10
        stm, act = st.stm.copy(), st.act_trace.copy()
        st.act({"range": 0.0525, "foot_down": 0, "reflex": REFLEX.pp})
        runs[none] = (st.w.copy(), stm, act)
    w, stm, _ = runs[True]
    assert np.allclose(w, stm / np.linalg.norm(stm))
    w, _, act = runs[False]
    assert np.allclose(w, act / np.linalg.norm(act))
    # The trace lags: it still credits cell 20 more than STM does.
    assert runs[False][0][20] > runs[True][0][20]


def test_vision_faults_formula_and_dropout():
    d = range_to_strides(0.1, 0.0, 0.05, 0.0)
    assert d == 2.0
    assert range_to_strides(0.1, 0.0, 0.05, 0.0, -0.1) == pytest.approx(1.8)
    assert range_to_strides(0.1, 0.0, 0.05, 0.25, 0.1) == pytest.approx(2.45)
    assert range_to_strides(0.1, 0.0, 0.05, math.nan, 0.0) == -1.0  # dropped: nothing in sight
    assert range_to_strides(-1.0, 0.0, 0.05, 0.3, 0.0) == -1.0


def _noise(args):
    seed, trial, sigma, p = args
    out = np.zeros(5000)
    trial_noise(out, seed, trial, sigma, p)
    return out


def test_noise_is_seeded_deterministic_and_the_same_in_a_worker():
    a = _noise((3, 7, 0.1, 0.3))
    b = _noise((3, 7, 0.1, 0.3))
    assert np.array_equal(a, b, equal_nan=True)
    with ProcessPoolExecutor(1) as ex:
        there = ex.submit(_noise, (3, 7, 0.1, 0.3)).result()
    assert np.array_equal(a, there, equal_nan=True)
    assert not np.array_equal(a, _noise((3, 8, 0.1, 0.3)), equal_nan=True)
    assert not np.array_equal(a, _noise((4, 7, 0.1, 0.3)), equal_nan=True)
    drop = np.isnan(a)
    assert 0.27 < drop.mean() < 0.33
    assert np.std(a[~drop]) == pytest.approx(0.1, rel=0.05)
    # Dropout does not change the Gaussian draws of the readings that remain.
    g = _noise((3, 7, 0.1, 0.0))
    assert np.array_equal(g[~drop], a[~drop])
    assert not _noise((3, 7, 0.0, 0.0)).any()


def test_noisy_trials_repeat_bit_for_bit(cfg, calibration):
    from elegant_mj.sim.calibration import params_for
    from elegant_mj.sim.trial import TrialRunner

    c = resolve(overrides=["controller.range_noise=0.2", "controller.range_dropout=0.3",
                           "controller.range_bias=0.1"])
    w = np.linspace(-1.0, 1.0, 40) / np.linalg.norm(np.linspace(-1.0, 1.0, 40))

    def cells(conf):
        r = TrialRunner(conf, params_for(conf, calibration), weights=w, seed=5, log_every=1)
        return [r.run(6.5).frames for _ in range(2)]

    from elegant_mj.sim import kernel as K

    a, b, clean = cells(c), cells(c), cells(cfg)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert not np.array_equal(a[0], a[1])  # each trial draws its own faults
    n = min(len(a[0]), len(clean[0]))
    seen = clean[0][:n, K.FRAME.cell] >= 0
    assert np.mean(a[0][:n, K.FRAME.cell][seen] == -1) > 0.2  # dropouts among the readings


@pytest.mark.parametrize("setting", ["controller.gate=pulse", "controller.eligibility=off",
                                     "controller.range_dropout=1.5", "controller.range_bias=-1",
                                     "course.min_obstacles=11", "course.gap_min=9"])
def test_bad_conditions_are_rejected(setting):
    with pytest.raises(ConfigError):
        resolve(overrides=[setting])
