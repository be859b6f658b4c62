"""Headless rollouts through the dm_control environment: `elegant-mj rollout`.

Policies (`rollout_loop`):
- `elegant`: the learning `ElegantStepper` (CPG + BLN), optionally from `--weights`;
- `cpg`: the same controller with zero weights and learning off: the plain CPG gait;
- `random`: uniform random Lift in the action spec, from a generator seeded by `--seed`.

Outputs in `--out DIR`: `rollouts.jsonl` (one line per episode, flushed as it ends: return,
its reward terms, outcome, steps, reflexes, footfalls), `config.toml`, and `weights.npy` for
the controller policies. `--video FILE.mp4` renders the side camera offscreen at about 30
frames per simulated second (`rollout_video`). `--mcap` writes `DIR/log.mcap`
(`rollout_mcap`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from elegant_mj.cli.rollout_loop import POLICIES, Policy, make_policy, rollout
from elegant_mj.cli.rollout_mcap import FrameRecorder, log_episode, mcap_logger
from elegant_mj.cli.rollout_video import VideoRecorder
from elegant_mj.config import Config, save_toml
from elegant_mj.env import load, max_steps
from elegant_mj.errors import ConfigError
from elegant_mj.files import open_stream
from elegant_mj.sim.runner import load_weights, save_weights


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


def rollout_command(cfg: Config, args: argparse.Namespace, out: Path | None) -> None:
    """`elegant-mj rollout`: see the module docstring. `out`: the claimed --out, or None."""
    _check_args(args)
    env = load(config=cfg, seed=args.seed)
    cfg = env.task.cfg
    weights = load_weights(args.weights, cfg.controller.n_cells) if args.weights else None
    policy = make_policy(args.policy, env, weights=weights, seed=args.seed)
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
            save_toml(cfg, out / "config.toml")
            fh = stack.enter_context(open_stream(out / "rollouts.jsonl"))
        records = rollout(env, policy, args.episodes, video=video, frames=frames,
                          on_episode=_episode_sink(args.policy, policy, out, fh, logger, frames))
    print(summary_line(records, args.policy, out))
    if video is not None:
        print(f"video: {video.frames} frames at {video.fps:.2f} fps in {video.path}")
