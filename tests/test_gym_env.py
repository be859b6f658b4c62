"""The native Gymnasium environment `elegant_mj/Stepping-v0`: registration, the checkers of
Gymnasium and SB3 (warnings are errors), seeding, spaces, info, copies, vector envs, and the
compiled control step against the dm_control task."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import elegant_mj
from elegant_mj import env as E
from elegant_mj.config import Config
from elegant_mj.env.gym_env import SteppingEnv
from elegant_mj.errors import ConfigError
from elegant_mj.sim.calibration import calibrate

SHORT = ["trial.timeout_cycles=2"]


@pytest.fixture(scope="module")
def cal():
    return calibrate(Config())


def _env(cal, **kw) -> SteppingEnv:
    kw.setdefault("overrides", SHORT)
    return SteppingEnv(calibration=cal, **kw)


def test_registered_on_import_and_made_with_options():
    assert elegant_mj.GYM_ENV_ID in gym.registry
    env = gym.make("elegant_mj/Stepping-v0", obstacle_scale=0.8)
    assert env.unwrapped.cfg.trial.scale == 0.8
    assert env.unwrapped.n_sub == 5  # 0.01 s per action at the 0.002 s physics step
    env.close()


def test_gymnasium_and_sb3_checkers_pass_without_warnings(cal):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Through gymnasium.make, so that the checker also tries the rgb_array render mode.
        check_env(gym.make("elegant_mj/Stepping-v0", overrides=SHORT, calibration=cal).unwrapped)
        sb3_check_env(_env(cal), warn=True)


def test_spaces_are_float32_with_physical_bounds(cal):
    env = _env(cal)
    a, o = env.action_space, env.observation_space
    assert a.dtype == np.float32 and a.shape == (1,) and (a.low[0], a.high[0]) == (-1.0, 1.0)
    assert o.dtype == np.float32 and o.shape == (len(E.OBSERVATION_KEYS),)
    assert np.all(np.isfinite(o.low)) and np.all(np.isfinite(o.high))
    keys = list(E.OBSERVATION_KEYS)
    assert o.low[keys.index("hip_angle")] == pytest.approx(-np.pi / 2)
    assert o.high[keys.index("hip_angle")] == pytest.approx(np.pi / 2)
    assert (o.low[keys.index("foot_down")], o.high[keys.index("foot_down")]) == (0.0, 1.0)
    # Action -1 presses the foot down; +1 is the servo set-point at the hip's 1.3 rad limit.
    assert env.lift_of(-1.0) == 0.0 and env.lift_of(1.0) == pytest.approx(1.4)


def test_reset_seed_draws_the_start(cal):
    env = _env(cal)
    o1, i1 = env.reset(seed=123)
    o2, i2 = env.reset(seed=123)
    assert i1["d0"] == i2["d0"] and np.array_equal(o1, o2)
    d5 = env.reset(seed=5)[1]["d0"]
    d99 = env.reset(seed=99)[1]["d0"]
    assert d5 != d99
    assert d5 == np.random.default_rng(5).uniform(6.0, 7.0)  # np_random draws d0
    assert env.reset(options={"d0": 6.25})[1]["d0"] == 6.25
    with pytest.raises(ConfigError, match="d0"):
        env.reset(options={"d0": 40.0})


def test_hovering_ends_as_fell_with_its_costs(cal):
    """A foot held up at the hip limit: unsupported for fall_cycles (1 s), then the episode
    ends; each cost is the documented weight times the physical quantity."""
    env = _env(cal, overrides=["trial.timeout_cycles=10"])
    env.reset(seed=0)
    totals: dict[str, float] = {}
    steps = 0
    while True:
        _, _r, term, trunc, info = env.step(np.ones(1, dtype=np.float32))
        steps += 1
        for k, v in info["reward_terms"].items():
            totals[k] = totals.get(k, 0.0) + v
        if term or trunc:
            break
    assert term and not trunc and info["outcome"] == "fell"
    t = info["physics_steps"] * 0.002
    assert 1.0 < t < 1.2  # lift-off takes a few steps, then 1 s unsupported
    assert totals["fall"] == -1.0 and totals["clear"] == 0.0
    assert totals["progress"] == 0.0  # the foot never landed: no step is paid
    assert totals["time"] == pytest.approx(-0.02 * t)
    assert totals["overswing"] == pytest.approx(-0.5 * 0.5, abs=0.5 * 0.01)
    assert not info["error"] and info["reflexes"] == 0


def test_a_step_is_paid_when_it_lands(cal):
    """Lift for 0.3 s, then down: the progress term is 0 in the air and, at touchdown, the
    belt's travel over the swing, read from the belt joint (to within the one physics step
    of travel, 0.4 mm, by which the contact sensor lags the joint)."""
    env = _env(cal, control_timestep=0.002)
    env.reset(seed=1)
    belt0 = env.physics.belt_position()
    paid_in_air = 0.0
    for _ in range(150):
        _, _, _, _, info = env.step(np.ones(1, dtype=np.float32))
        paid_in_air += info["reward_terms"]["progress"]
    paid = travel = 0.0
    for _ in range(200):
        _, _, _, _, info = env.step(-np.ones(1, dtype=np.float32))
        if info["reward_terms"]["progress"]:
            paid = info["reward_terms"]["progress"]
            travel = belt0 - float(env.physics.data.qpos[env.physics.belt_qpos])
            break
    assert paid_in_air == 0.0
    assert travel > 0.05  # the belt moved toward the leg during the swing
    assert abs(paid - travel) < 0.2 * 0.002


def test_one_physics_step_per_action_matches_the_dm_control_task(cal):
    """control_timestep = model.timestep: the compiled control step and dm_control's
    Environment give the same float64 observations, rewards and ends, bit for bit."""
    genv = _env(cal, control_timestep=0.002)
    denv = E.load(overrides=SHORT, calibration=cal, first_episode=0)
    assert genv.n_sub == 1
    ts = denv.reset()
    genv.reset(options={"d0": denv.task.d0})
    rng = np.random.default_rng(3)
    n = 0
    while not ts.last():
        # Lift up to 0.7: the foot lifts and lands. float32, as the action space has it.
        a = np.array([rng.uniform(-1.0, 0.0)], dtype=np.float32)
        ts = denv.step(np.array([genv.lift_of(float(a[0]))]))
        _, r, term, trunc, info = genv.step(a)
        g = genv.observation_dict()
        for k in E.OBSERVATION_KEYS:
            assert g[k][0] == ts.observation[k][0], (n, k)
        assert r == ts.reward
        n += 1
    assert (term or trunc) and info["outcome"] == denv.task.outcome
    assert n == denv.task.steps and genv.episode.footfalls_list() == denv.task.episode_footfalls()


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_continue_exactly_like_the_original(cal, how):
    env = _env(cal)
    env.reset(seed=2)
    for _ in range(20):
        env.step(np.ones(1, dtype=np.float32))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    for _ in range(40):
        a = np.full(1, -0.5, dtype=np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        assert np.array_equal(o1, o2) and r1 == r2


def test_async_vector_env_with_two_envs():
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("elegant_mj/Stepping-v0", overrides=SHORT)] * 2)
    try:
        obs, info = envs.reset(seed=[4, 4])
        assert obs.shape == (2, len(E.OBSERVATION_KEYS)) and obs.dtype == np.float32
        assert np.array_equal(obs[0], obs[1]) and info["d0"][0] == info["d0"][1]
        for _ in range(30):
            obs, rew, _term, _trunc, info = envs.step(np.full((2, 1), 0.3, dtype=np.float32))
        assert np.array_equal(obs[0], obs[1]) and rew[0] == rew[1]
    finally:
        envs.close()


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"control_timestep": 0.003}, "multiple of model.timestep"),
    ({"control_timestep": "fast"}, "control_timestep"),
    ({"render_mode": "human"}, "render_mode"),
    ({"frame_skip": 2}, "frame_skip"),
    ({"obstacle_scale": 4.0}, "trial.scale"),
])
def test_bad_options_are_config_errors(cal, kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        _env(cal, **kwargs)


def test_step_before_reset_is_refused(cal):
    with pytest.raises(RuntimeError, match="reset"):
        _env(cal).step(np.zeros(1, dtype=np.float32))


def test_bench_counts_the_physics_steps_it_times(cal):
    """The throughput figure divides the physics steps actually taken: 5 per action, and
    only up to each episode's end (a 1-cycle timeout is 500 steps = 100 actions)."""
    from elegant_mj.bench.env_path import gym_physics_steps

    env = _env(cal, overrides=["trial.timeout_cycles=1"])
    env.reset(seed=0)
    assert gym_physics_steps(env, 250, -np.ones(1, dtype=np.float32)) == 1250
    env = _env(cal, overrides=["trial.timeout_cycles=1"], control_timestep=0.006)
    env.reset(seed=0)
    # 3 steps per action; the episode's 500th step ends it inside the 167th action.
    assert gym_physics_steps(env, 167, -np.ones(1, dtype=np.float32)) == 500


@pytest.mark.parametrize("first", ["elegant_mj", "gymnasium"])
def test_registered_whichever_is_imported_first(first):
    """In a fresh process: `import elegant_mj.env` registers the id through Gymnasium's own
    `register` (Gymnasium 1.x has no entry-point plugins), before or after gymnasium, with no
    import hook in `sys.meta_path`; `import elegant_mj` alone imports no gymnasium (the command
    line's start-up), and the environment module waits for `make`."""
    import subprocess
    import sys

    first = "elegant_mj.env" if first == "elegant_mj" else first
    other = "gymnasium" if first == "elegant_mj.env" else "elegant_mj.env"
    code = ("import sys; import elegant_mj; alone = 'gymnasium' in sys.modules; "
            f"import {first}, {other}; import gymnasium; "
            "hooks = [f for f in sys.meta_path if type(f).__module__.startswith('elegant_mj')]; "
            "print(alone, not hooks, 'elegant_mj/Stepping-v0' in gymnasium.registry, "
            "'elegant_mj.env.gym_env' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "True", "True", "False"]


def test_make_with_the_module_prefix():
    """`gymnasium.make("elegant_mj.env:...")` imports the registering package itself."""
    import subprocess
    import sys

    code = ("import gymnasium; e = gymnasium.make('elegant_mj.env:elegant_mj/Stepping-v0'); "
            "print(type(e.unwrapped).__name__)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-1] == "SteppingEnv"


# ---- the Python API as Gymnasium users expect (issue 23) ----------------------------------------
def test_numpy_scalars_are_accepted_wherever_a_number_is(cal):
    env = gym.make("elegant_mj/Stepping-v0", obstacle_scale=np.float32(1.2),
                   control_timestep=np.float64(0.01), overrides=SHORT, calibration=cal)
    u = env.unwrapped
    assert u.cfg.trial.scale == pytest.approx(1.2) and u.n_sub == 5
    obs, _ = env.reset(seed=np.int64(3), options={"d0": np.float32(6.5)})
    assert u.episode.d0 == pytest.approx(6.5)
    ref, _ = _env(cal, obstacle_scale=float(np.float32(1.2))).reset(seed=3, options={"d0": 6.5})
    assert np.array_equal(obs, ref)
    env.step(np.float32(0.3))  # a scalar action, as a box of shape (1,) takes it
    env.close()
    assert E.load(obstacle_scale=np.float32(0.8), seed=np.int64(2), random=np.int32(4),
                  first_episode=np.uint8(1), flat_observation=np.bool_(True),
                  reward={"touch": np.float32(0.5)}).task.cfg.run.seed == 2


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"control_timestep": float("nan")}, "control_timestep"),
    ({"control_timestep": float("inf")}, "control_timestep"),
    ({"control_timestep": -0.01}, "control_timestep"),
    ({"control_timestep": True}, "control_timestep"),
    ({"obstacle_scale": "big"}, "obstacle_scale"),
    ({"obstacle_scale": np.bool_(True)}, "obstacle_scale"),
    ({"obstacle_scale": float("nan")}, "obstacle_scale"),
    ({"obstacle_scale": 4.0}, "obstacle_scale"),
    ({"render_mode": 3}, "render_mode"),
    ({"reward": {"touch": "x"}}, "reward weight touch"),
    ({"frame_skip": 2}, "frame_skip"),
])
def test_a_bad_keyword_is_a_value_and_type_error_naming_it(cal, kwargs, needle):
    for kind in (ValueError, TypeError):
        with pytest.raises(kind, match=needle):
            _env(cal, **kwargs)


@pytest.mark.parametrize(("options", "needle"), [
    ([("d0", 6.5)], "reset options must be a dict"),
    ("d0", "reset options must be a dict"),
    ({"d0": float("nan")}, "d0"),
    ({"d0": "far"}, "d0"),
    ({"d0": 99.0}, "d0"),
    ({"start": 6.5}, "start"),
    ({1: 2}, "unknown reset option"),
])
def test_bad_reset_options_name_themselves(cal, options, needle):
    env = _env(cal)
    with pytest.raises(ValueError, match=needle):
        env.reset(options=options)
    with pytest.raises(TypeError, match=needle):
        env.reset(options=options)


def test_step_and_reset_after_close_are_clear_errors(cal):
    env = _env(cal)
    env.reset(seed=0)
    env.close()
    env.close()  # twice is fine
    for call in (lambda: env.step(np.zeros(1, dtype=np.float32)), env.reset, env.render):
        with pytest.raises(RuntimeError, match="closed SteppingEnv"):
            call()
