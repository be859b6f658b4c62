"""A learning run: trials in sequence, weights carried over, every result on disk as it comes.

Outputs in the run directory:
- `config.toml`: the resolved configuration (re-run with `elegant-mj learn --config`);
- `calibration.json`: amplitudes and the measured nominal stride S;
- `trials.jsonl`: one line per trial, flushed as the trial ends;
- `weights.npy`: the weights after the last finished trial, replaced atomically;
- `summary.json`: totals, written at the end (and after an interruption).
- `checkpoint.npz`: weights and the number of trials they follow, replaced atomically after the
  trial's line is flushed; resume trusts it over the other two files.
A run directory can be resumed: finished trials are kept and the run continues from the next
one with the same result as an uninterrupted run, whenever it was killed (a line written after
the last checkpoint is dropped and its trial re-run; it comes out the same).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config, save_toml
from elegant_mj.errors import WeightsError
from elegant_mj.sim.calibration import Calibration, calibrate, params_for
from elegant_mj.sim.trial import TrialResult, TrialRunner, d0_for_trial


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


def load_weights(path: str | Path, n_cells: int) -> np.ndarray:
    """Load a weights file, checking that it is a finite float vector of n_cells entries."""
    p = Path(path)
    try:
        w = np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise WeightsError(f"weights file {p} does not exist") from None
    except (ValueError, OSError, EOFError) as exc:
        raise WeightsError(f"weights file {p} is not a valid .npy array ({exc})") from None
    if w.dtype.kind not in "fiu":
        raise WeightsError(f"weights file {p} holds {w.dtype}, expected floats")
    if w.shape != (n_cells,):
        raise WeightsError(f"weights file {p} has shape {w.shape}, expected ({n_cells},) "
                           f"(controller.n_cells = {n_cells})")
    w = w.astype(np.float64)
    if not np.all(np.isfinite(w)):
        raise WeightsError(f"weights file {p} contains non-finite values")
    return w


RUN_FILES = ("trials.jsonl", "weights.npy", "checkpoint.npz", "summary.json")
"""The files that make a run directory's result (what a fresh start must clear)."""


def save_checkpoint(path: Path, w: np.ndarray, trials: int) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, weights=w, trials=np.int64(trials))
    os.replace(tmp, path)


def load_checkpoint(path: Path, n_cells: int) -> tuple[np.ndarray, int] | None:
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            w = np.asarray(z["weights"], dtype=np.float64)
            n = int(z["trials"])
    except (ValueError, OSError, KeyError, EOFError) as exc:
        raise WeightsError(f"checkpoint {path} is corrupt ({exc}); cannot resume") from None
    if w.shape != (n_cells,) or not np.all(np.isfinite(w)):
        raise WeightsError(f"checkpoint {path} holds weights of shape {w.shape}, expected "
                           f"({n_cells},) finite values; cannot resume")
    return w, n


def save_weights(path: Path, w: np.ndarray) -> None:
    tmp = path.with_name(path.name + ".tmp.npy")
    np.save(tmp, w)
    os.replace(tmp, path)


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _read_finished(path: Path) -> list[dict[str, Any]]:
    """Finished trial records; a torn last line (from a kill mid-write) is dropped."""
    if not path.exists():
        return []
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return records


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


TrialHook = Callable[[int, TrialResult, np.ndarray], None]


def learn(cfg: Config, out: str | Path | None = None, weights: np.ndarray | None = None,
          resume: bool = False, progress: bool = False, on_trial: TrialHook | None = None,
          log_every: int = 0, calibration: Calibration | None = None,
          logger: Any = None) -> RunSummary:
    """Run `cfg.run.trials` trials. With `out`, write the run directory as described above.

    `logger`, if given, has `log_every` (physics steps per frame) and
    `trial(trial, result, weights)`, called with each trial's frames.
    """
    t0 = time.perf_counter()
    if logger is not None:
        log_every = logger.log_every
    cal = calibration or calibrate(cfg)
    out_dir = Path(out) if out is not None else None
    records: list[dict[str, Any]] = []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        save_toml(cfg, out_dir / "config.toml")
        _write_json(out_dir / "calibration.json", cal.to_dict())
        trials_path = out_dir / "trials.jsonl"
        weights_path = out_dir / "weights.npy"
        if not resume:
            (out_dir / "checkpoint.npz").unlink(missing_ok=True)
        else:
            records = _read_finished(trials_path)
            ckpt = load_checkpoint(out_dir / "checkpoint.npz", cfg.controller.n_cells)
            if ckpt is not None:
                weights, done = ckpt
                if done > len(records):
                    raise WeightsError(f"{trials_path} has {len(records)} trials but the "
                                       f"checkpoint follows {done}; cannot resume")
                records = records[:done]
            elif records:
                weights = load_weights(weights_path, cfg.controller.n_cells)
            if records and records[-1]["trial"] != len(records):
                raise WeightsError(f"{trials_path} is not a contiguous run; cannot resume")
        # Rewrite the finished prefix, dropping any torn line.
        with open(trials_path, "w", encoding="utf-8") as fh:
            for r in records:
                fh.write(json.dumps(r) + "\n")
    runner = TrialRunner(cfg, params_for(cfg, cal), weights=weights, seed=cfg.run.seed,
                         log_every=log_every)
    start = len(records)
    runner.stepper.trials_started = start
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.run.trials, initial=start, unit="trial", desc="learn",
                   dynamic_ncols=True)
    fh = open(out_dir / "trials.jsonl", "a", encoding="utf-8") if out_dir else None
    try:
        for i in range(start, cfg.run.trials):
            d0 = d0_for_trial(cfg, cfg.run.seed, i)
            res = runner.run(d0)
            rec = res.record(i + 1)
            records.append(rec)
            if fh is not None and out_dir is not None:
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                save_checkpoint(out_dir / "checkpoint.npz", runner.weights, i + 1)
                save_weights(out_dir / "weights.npy", runner.weights)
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
            if not records:
                save_weights(out_dir / "weights.npy", runner.weights)
            _write_json(out_dir / "summary.json", summary.to_dict())
    return summary
