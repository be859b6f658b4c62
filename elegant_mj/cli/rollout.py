"""Headless rollouts through the dm_control environment: `elegant-mj rollout`.

Policies:
- `elegant`: the learning `ElegantStepper` (CPG + BLN), optionally from `--weights`;
- `cpg`: the same controller with zero weights and learning off: the plain CPG gait;
- `random`: uniform random Lift in the action spec, from a generator seeded by `--seed`.

Outputs in `--out DIR`: `rollouts.jsonl` (one line per episode, flushed as it ends: return,
outcome, steps, reflexes, footfalls), `config.toml`, and `weights.npy` for the controller
policies. `--video FILE.mp4` renders the side camera offscreen at about 30 frames per simulated
second. `--mcap` writes `DIR/log.mcap` through `elegant_mj.logs.run_logger`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np
from dm_control.rl import control

from elegant_mj.config import Config, save_toml
from elegant_mj.env import ElegantSteppingTask, StepperPolicy, elegant_policy, load, max_steps
from elegant_mj.errors import ConfigError, SimulationError
from elegant_mj.sim import kernel as K
from elegant_mj.sim.runner import load_weights, save_weights
from elegant_mj.sim.trial import TrialResult

POLICIES = ("elegant", "cpg", "random")
VIDEO_FPS = 30.0
VIDEO_SIZE = (360, 640)
"""(height, width) of video frames; both multiples of 8, within the model's offscreen buffer."""
VIDEO_CAMERA = "side"


class Policy(Protocol):
    def act(self, observation: Mapping[str, Any]) -> np.ndarray: ...


class RandomPolicy:
    """Uniform random actions within the action spec, from a seeded generator."""

    def __init__(self, env: control.Environment, seed: int = 0) -> None:
        spec = env.action_spec()
        self.low = np.broadcast_to(spec.minimum, spec.shape).astype(np.float64)
        self.high = np.broadcast_to(spec.maximum, spec.shape).astype(np.float64)
        # A stream of its own, so that it never shares draws with the start distances.
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xAC7]))

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        return self.rng.uniform(self.low, self.high)


def make_policy(kind: str, env: control.Environment, weights: np.ndarray | None = None,
                seed: int = 0) -> Policy:
    """One of POLICIES for `env`. `weights` only apply to `elegant`."""
    if kind == "elegant":
        return elegant_policy(env, weights=weights)
    if weights is not None:
        raise ConfigError(f"--weights applies to the elegant policy, not to {kind!r}")
    if kind == "cpg":
        return elegant_policy(env, weights=None, learn=False)
    if kind == "random":
        return RandomPolicy(env, seed)
    raise ConfigError(f"unknown policy {kind!r} (choose from {', '.join(POLICIES)})")


# ---- video ---------------------------------------------------------------------------------------
class VideoRecorder:
    """Offscreen frames of the side camera every k physics steps, written as mp4 (H.264).

    k = round(1 / (30 fps * dt)); the file's frame rate is 1 / (k dt), so it plays in real time.
    """

    def __init__(self, env: control.Environment, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ConfigError(f"--video expects a .mp4 file name, got {str(path)!r}")
        try:
            import imageio.v2 as imageio
        except ImportError:
            raise ConfigError("--video needs imageio and imageio-ffmpeg "
                              "(pip install 'elegant-mj[video]')") from None
        self.physics = env.physics
        dt = self.physics.timestep()
        self.every = max(1, round(1.0 / (VIDEO_FPS * dt)))
        self.fps = 1.0 / (self.every * dt)
        self.frames = 0
        self._render()  # fail before the file exists if rendering is unavailable
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            # macro_block_size 8: 640 x 360 goes in as is instead of being resized to 368.
            self._writer = imageio.get_writer(str(self.path), fps=self.fps, codec="libx264",
                                              macro_block_size=8, quality=7)
        except (ImportError, RuntimeError, OSError) as exc:
            raise ConfigError(f"cannot write video {self.path}: {exc}") from None

    def _render(self) -> np.ndarray:
        h, w = VIDEO_SIZE
        try:
            return self.physics.render(height=h, width=w, camera_id=VIDEO_CAMERA)
        except Exception as exc:  # the GL stack raises many kinds; all mean "cannot render"
            backend = os.environ.get("MUJOCO_GL", "")
            raise ConfigError(
                f"offscreen rendering failed with MUJOCO_GL={backend} ({exc}); install the "
                "packages in .ci/apt-packages.txt, or try MUJOCO_GL=osmesa") from None

    def capture(self, step: int) -> None:
        """Call after reset (step 0) and after every physics step of the episode."""
        if step % self.every:
            return
        self._writer.append_data(self._render())
        self.frames += 1

    def close(self) -> None:
        self._writer.close()


# ---- MCAP ----------------------------------------------------------------------------------------
def mcap_logger(env: control.Environment, out: Path | None) -> Any:
    """`run_logger` writing DIR/log.mcap."""
    from elegant_mj.logs.run_logger import run_logger as make

    if out is None:
        raise ConfigError("--mcap needs --out DIR (the log is written to DIR/log.mcap)")
    task: ElegantSteppingTask = env.task
    # resume=False: rollouts.jsonl is rewritten, so the log starts afresh too.
    return make(task.cfg, out / "log.mcap", calibration=task.calibration, seed=task.seed,
                source="rollout", resume=False)


def log_episode(logger: Any, record: dict[str, Any], frames: FrameRecorder,
                weights: np.ndarray | None) -> None:
    """One episode into the MCAP log, through `episode()` if the logger has it."""
    episode = getattr(logger, "episode", None)
    index = record["episode"] + 1  # 1-based, like the trials of `learn`
    if callable(episode):
        episode(index, frames.frames[:frames.n].copy(), reflexes=record["reflexes"],
                weights=weights, summary=record, duration_s=record["sim_time_s"],
                kind="episode")
    else:
        logger.trial(index, frames.result(record), weights)


class FrameRecorder:
    """Frames in the batch loop's layout (`kernel.FIELD_NAMES`), every `log_every` steps, so
    that a rollout can be logged like a learning trial. Controller fields are filled when the
    policy is the built-in controller, and are 0 otherwise."""

    def __init__(self, env: control.Environment, policy: Policy, log_every: int,
                 max_frames: int) -> None:
        self.physics = env.physics
        self.task: ElegantSteppingTask = env.task
        self.state = policy.stepper.s if isinstance(policy, StepperPolicy) else None
        self.log_every = max(1, int(log_every))
        self.frames = np.zeros((max_frames // self.log_every + 2, K.N_FIELDS))
        self.n = 0

    def start(self) -> None:
        self.n = 0

    def record(self, step: int, lift: float) -> None:
        if step % self.log_every or self.n >= self.frames.shape[0]:
            return
        ph, f = self.physics, self.frames[self.n]
        K.write_frame(f, ph.sd, ph.act, ph.data.qpos, ph.idx, self.task.ts, ph.knee_qpos, lift)
        if self.state is not None:
            K.write_controller_fields(f, self.state)
        self.n += 1

    def result(self, record: dict[str, Any]) -> TrialResult:
        return TrialResult(d0=record["d0"], outcome=record["outcome"],
                           footfalls=record["footfalls"], reflexes=record["reflexes"], bl=[],
                           dbl=[], physics_steps=record["steps"],
                           frames=self.frames[:self.n].copy())


# ---- rollouts ------------------------------------------------------------------------------------
def run_episode(env: control.Environment, policy: Policy, video: VideoRecorder | None = None,
                frames: FrameRecorder | None = None,
                step_limit: int | None = None) -> dict[str, Any]:
    """One episode from `env.reset()` to LAST (or `step_limit` steps, outcome "running")."""
    ts = env.reset()
    if frames is not None:
        frames.start()
    step = 0
    if video is not None:
        video.capture(step)
    while not ts.last() and (step_limit is None or step < step_limit):
        action = policy.act(ts.observation)
        ts = env.step(action)
        step += 1
        if video is not None:
            video.capture(step)
        if frames is not None:
            frames.record(step, float(np.asarray(action).reshape(-1)[0]))
    record = env.task.episode_record()
    record["discount"] = None if not ts.last() else float(ts.discount)
    return record


def rollout(env: control.Environment, policy: Policy, episodes: int,
            on_episode: Callable[[dict[str, Any]], None] | None = None,
            video: VideoRecorder | None = None, frames: FrameRecorder | None = None,
            step_limit: int | None = None) -> list[dict[str, Any]]:
    """`episodes` episodes in sequence; `on_episode(record)` after each."""
    records = []
    for _ in range(episodes):
        try:
            rec = run_episode(env, policy, video=video, frames=frames, step_limit=step_limit)
        except control.PhysicsError as exc:
            task: ElegantSteppingTask = env.task
            raise SimulationError(f"physics diverged in episode {task.episode} "
                                  f"(d0 = {task.d0:.3f} S): {exc}") from None
        records.append(rec)
        if on_episode is not None:
            on_episode(rec)
    return records


def summary_line(records: list[dict[str, Any]], policy: str, out: Path | None) -> str:
    counts: dict[str, int] = {}
    for r in records:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    mean = sum(r["return"] for r in records) / max(1, len(records))
    errors = sum(1 for r in records if r["error"])
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    where = f"; results in {out}" if out is not None else ""
    return (f"{len(records)} episodes ({policy}): {outcomes}; {errors} with reflexes; "
            f"mean return {mean:.4f}{where}")


def _check_args(args: argparse.Namespace) -> None:
    if args.policy not in POLICIES:
        raise ConfigError(f"unknown policy {args.policy!r} (choose from {', '.join(POLICIES)})")
    if not isinstance(args.episodes, int) or args.episodes < 1:
        raise ConfigError(f"--episodes must be at least 1, got {args.episodes}")
    if args.seed is None or args.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        raise ConfigError(f"--out {args.out} exists and is not a directory")


def _episode_sink(name: str, policy: Policy, out: Path | None, fh: IO[str] | None,
                  logger: Any, frames: FrameRecorder | None) -> Callable[[dict[str, Any]], None]:
    """What happens as each episode ends: MCAP, a JSONL line (flushed), the weights so far."""

    def on_episode(rec: dict[str, Any]) -> None:
        rec = {"policy": name, **rec}
        w = getattr(policy, "weights", None)
        if logger is not None and frames is not None:
            log_episode(logger, rec, frames, w)
        if fh is not None and out is not None:
            fh.write(json.dumps(rec, allow_nan=False) + "\n")
            fh.flush()
            if w is not None:
                save_weights(out / "weights.npy", w)

    return on_episode


def rollout_command(cfg: Config, args: argparse.Namespace) -> None:
    """`elegant-mj rollout`: see the module docstring."""
    _check_args(args)
    env = load(config=cfg, seed=args.seed)
    cfg = env.task.cfg
    weights = load_weights(args.weights, cfg.controller.n_cells) if args.weights else None
    policy = make_policy(args.policy, env, weights=weights, seed=args.seed)
    out = Path(args.out) if args.out is not None else None
    # Everything opened is closed in reverse order, also on an error or Ctrl-C, so that the
    # video, the log and the JSONL stay valid.
    with contextlib.ExitStack() as stack:
        video = None
        if args.video:
            video = VideoRecorder(env, args.video)
            # Free the GL context before exit: freed at interpreter exit, OSMesa's makes noise.
            stack.callback(env.physics.free)
            stack.callback(video.close)
        logger = frames = None
        if getattr(args, "mcap", False):
            logger = mcap_logger(env, out)
            stack.callback(logger.close)
            frames = FrameRecorder(env, policy, logger.log_every, max_steps(cfg))
        fh = None
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            save_toml(cfg, out / "config.toml")
            fh = stack.enter_context(open(out / "rollouts.jsonl", "w", encoding="utf-8"))
        records = rollout(env, policy, args.episodes, video=video, frames=frames,
                          on_episode=_episode_sink(args.policy, policy, out, fh, logger, frames))
    print(summary_line(records, args.policy, out))
    if video is not None:
        print(f"video: {video.frames} frames at {video.fps:.2f} fps in {video.path}")
