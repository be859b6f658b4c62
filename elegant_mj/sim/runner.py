"""A learning run: trials in sequence, weights carried over, every result on disk as it comes.

Outputs in the run directory:
- `config.toml`: the resolved configuration (re-run with `elegant-mj learn --config`);
- `calibration.json`: amplitudes and the measured nominal stride S;
- `trials.jsonl`: one line per trial, flushed as the trial ends;
- `weights.npy`: the weights after the last finished trial, replaced atomically together with
  the checkpoint;
- `summary.json`: totals, written at the end (and after an interruption).
- `checkpoint.npz`: weights and the number of trials they follow, replaced atomically after a
  trial's line is flushed: at the start, at most every `CHECKPOINT_EVERY_S` seconds, after the
  last trial, and when the run stops on an error or an interrupt; resume trusts it over the
  other two files.
A run directory can be resumed: finished trials are kept and the run continues from the next
one with the same result as an uninterrupted run, whenever it was killed (a line written after
the last checkpoint is dropped and its trial re-run; it comes out the same).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config, save_toml
from elegant_mj.files import open_append, signals_held, truncate, write_text_atomic
from elegant_mj.sim.calibration import Calibration, calibrate, params_for
from elegant_mj.sim.run_files import (
    RUN_FILES,
    check_run_dir,
    load_weights,
    save_checkpoint,
    save_weights,
)
from elegant_mj.sim.trial import TrialResult, d0_for_trial
from elegant_mj.sim.world import make_runner


@dataclass
class RunSummary:
    errors_total: int
    last_error_trial: int
    trials: int
    stride_length_m: float
    physics_steps: int
    wall_s: float
    outcomes: dict[str, int]
    seed: int
    scale: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _write_json(path: Path, data: Any) -> None:
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")


def _save(out: Path, w: np.ndarray, trials: int) -> None:
    """The checkpoint, then weights.npy: a kill between the two leaves weights.npy behind,
    never ahead of, the checkpoint that resume trusts."""
    save_checkpoint(out / "checkpoint.npz", w, trials)
    save_weights(out / "weights.npy", w)


def summarize(records: list[dict[str, Any]], cal: Calibration, cfg: Config,
              wall_s: float) -> RunSummary:
    errors = [r["trial"] for r in records if r["error"]]
    outcomes: dict[str, int] = {}
    for r in records:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    return RunSummary(
        errors_total=len(errors), last_error_trial=max(errors) if errors else 0,
        trials=len(records), stride_length_m=cal.stride_m,
        physics_steps=int(sum(r["physics_steps"] for r in records)), wall_s=round(wall_s, 3),
        outcomes=outcomes, seed=cfg.run.seed, scale=cfg.trial.scale)


__all__ = ["RUN_FILES", "RunSummary", "learn", "load_weights", "save_weights", "summarize"]

TrialHook = Callable[[int, TrialResult, np.ndarray], None]

CHECKPOINT_EVERY_S = 1.0
"""Seconds of trials a hard kill can lose (they are re-run on resume, with the same result).
Saving the weights after every trial cost 1.5-5 ms per trial, 12-35 % of a 120-trial run's
time on this project's machines, for a few ms of trials saved."""


def learn(cfg: Config, out: str | Path | None = None, weights: np.ndarray | None = None,
          resume: bool = False, progress: bool = False, on_trial: TrialHook | None = None,
          log_every: int = 0, calibration: Calibration | None = None,
          logger: Any = None) -> RunSummary:
    """Run `cfg.run.trials` trials. With `out`, write the run directory as described above.

    `logger`, if given, has `log_every` (physics steps per frame) and
    `trial(trial, result, weights)`, called with each trial's frames.
    """
    t0 = time.perf_counter()
    initial_weights = weights  # trial 1's, before a resume replaces them with the checkpoint's
    if logger is not None:
        log_every = logger.log_every
    out_dir = Path(out) if out is not None else None
    records: list[dict[str, Any]] = []
    # Everything on disk is read and checked before anything is simulated or written.
    if out_dir is not None:
        state = check_run_dir(cfg, out_dir, resume, weights)
        records, weights = state.records, state.weights
    cal = calibration or calibrate(cfg)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        save_toml(cfg, out_dir / "config.toml")
        _write_json(out_dir / "calibration.json", cal.to_dict())
        trials_path = out_dir / "trials.jsonl"
        # Keep the checked prefix: drop a torn line, or one written after the last checkpoint.
        if trials_path.exists():
            if trials_path.stat().st_size > state.keep_bytes:
                truncate(trials_path, state.keep_bytes)
        else:
            write_text_atomic(trials_path, "")
    runner = make_runner(cfg, params_for(cfg, cal), weights=weights, seed=cfg.run.seed,
                         log_every=log_every)
    start = len(records)
    if logger is not None and hasattr(logger, "catch_up"):
        # A resumed run's log gets every trial of trials.jsonl, re-simulated where it lacks one.
        logger.catch_up(records, calibration=cal, initial_weights=initial_weights)
    runner.stepper.trials_started = start
    # What the saved checkpoint follows, and the weights after the last flushed line: a run
    # that stops for any reason saves them, so only a hard kill loses trials.
    saved = pending = start
    pending_w = runner.weights.copy()
    last_save = time.perf_counter()
    if out_dir is not None:
        _save(out_dir, pending_w, start)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.run.trials, initial=start, unit="trial", desc="learn",
                   dynamic_ncols=True)
    fh = open_append(out_dir / "trials.jsonl") if out_dir else None
    try:
        for i in range(start, cfg.run.trials):
            d0 = d0_for_trial(cfg, cfg.run.seed, i)
            res = runner.run(d0)
            rec = res.record(i + 1)
            line = json.dumps(rec) + "\n"
            # A signal here waits for the line: the trial is in trials.jsonl, the summary
            # and the pending checkpoint together, or in none of them.
            with signals_held():
                if fh is not None:
                    fh.write(line)
                    fh.flush()
                    pending_w, pending = runner.weights.copy(), i + 1
                records.append(rec)
            if out_dir is not None:
                now = time.perf_counter()
                if now - last_save >= CHECKPOINT_EVERY_S or pending == cfg.run.trials:
                    _save(out_dir, pending_w, pending)
                    saved, last_save = pending, now
            if logger is not None:
                logger.trial(i + 1, res, runner.weights)
            if on_trial is not None:
                on_trial(i + 1, res, runner.weights)
            if bar is not None:
                errs = sum(1 for r in records if r["error"])
                bar.set_postfix(errors=errs, last=res.outcome)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if fh is not None:
            fh.close()
        summary = summarize(records, cal, cfg, time.perf_counter() - t0)
        if out_dir is not None:
            if pending > saved:
                _save(out_dir, pending_w, pending)
            _write_json(out_dir / "summary.json", summary.to_dict())
    return summary
