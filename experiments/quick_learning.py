"""Experiment 1, quick learning (§4.1): scale 1.2, start 6-7 S, many seeds.

Figures:
- Fig. 3: foot height against distance to the obstacle, before and after learning (same d0);
- Fig. 4: |bl - bl_nonadaptive| / bl_nominal against distance, for several starts;
- Fig. 5: errors (trials with a reflex) against trial: seed 0 as impulses, and over all seeds
  the fraction of seeds in error (10-trial window) with the median and quartiles of the
  cumulative error count.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config, save_toml
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.batch import run_units
from elegant_mj.experiments.figures import pyplot
from elegant_mj.experiments.units import Unit, unit_spec
from elegant_mj.files import save_figure, write_text_atomic
from elegant_mj.sim import kernel as K
from elegant_mj.sim.calibration import calibrate, params_for
from elegant_mj.sim.model import OBSTACLE_HEIGHT_U, OBSTACLE_WIDTH_U
from elegant_mj.sim.trial import TrialResult
from elegant_mj.sim.world import make_runner, step_s


def seed_specs(cfg: Config, out: Path, seeds: int, prefix: str = "seed") -> list[Unit]:
    """Seeds run.seed, run.seed + 1, ... (directories `seed-000`, ... by position)."""
    return [unit_spec(cfg, out, f"{prefix}-{s:03d}", changes={"run.seed": cfg.run.seed + s})
            for s in range(seeds)]


AFTER_CYCLES = 3
"""Fig. 4 walks on this many CPG periods past the trial's end, to show bl relaxing."""


def replay(cfg: Config, weights: np.ndarray, d0: float, log_every: int = 5,
           after_cycles: float = 0.0) -> TrialResult:
    """One trial from d0 with fixed weights (learning off), with frames for plotting; with
    `after_cycles` the leg walks on past the trial's end."""
    params = params_for(cfg, calibrate(cfg))
    params.learn = False
    runner = make_runner(cfg, params, weights=weights, log_every=log_every)
    extra = round(after_cycles * cfg.controller.period / step_s(cfg))
    return runner.run(d0, extra_steps=extra)


def relaxation(cfg: Config, res: TrialResult) -> tuple[float, float]:
    """(peak |bl - T_bl| / T_bl up to the trial's end, the same at the last frame after it)."""
    f = res.frames
    assert f is not None and len(f)
    nominal = cfg.controller.tonic_bl
    rel = np.abs(f[:, K.FRAME.bl] - nominal) / nominal
    before = f[:, K.FRAME.time] <= res.physics_steps * step_s(cfg) + 1e-9
    return float(rel[before].max()), float(rel[-1])


def _obstacle_patch(ax: Any, scale: float, stride_u: float) -> None:
    plt = pyplot()
    w = OBSTACLE_WIDTH_U * scale / stride_u
    ax.add_patch(plt.Rectangle((-w, 0), w, OBSTACLE_HEIGHT_U * scale, color="0.6", alpha=0.6,
                               label=f"obstacle (scale {scale})"))


def fig3(cfg: Config, w: np.ndarray, d0: float, path: Path | None) -> dict[str, Any]:
    """Fig. 3's replays before and after learning, drawn into `path` (None: not drawn)."""
    u = cfg.model.unit_length
    stride_u = calibrate(cfg).stride_m / u
    before = replay(cfg, np.zeros_like(w), d0)
    after = replay(cfg, w, d0)
    out = {"d0": d0, "before_reflexes": len(before.reflexes),
           "after_reflexes": len(after.reflexes), "before_outcome": before.outcome,
           "after_outcome": after.outcome}
    if path is None:
        return out
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for res, style, label in ((before, "-", "before learning"), (after, "-", "after learning")):
        f = res.frames
        assert f is not None
        lw = 1.0 if label.startswith("before") else 2.5
        ax.plot(f[:, K.FRAME.dist], f[:, K.FRAME.foot_z] / u, style, lw=lw,
                label=f"{label}: {len(res.reflexes)} reflex(es), {res.outcome}")
    _obstacle_patch(ax, cfg.trial.scale, stride_u)
    ax.set_xlabel("distance of the foot before the obstacle's near face (S)")
    ax.set_ylabel("foot height (u)")
    ax.invert_xaxis()
    ax.set_title(f"Fig. 3: foot trajectory, d0 = {d0:.2f} S, scale {cfg.trial.scale}")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return out


def fig4(cfg: Config, w: np.ndarray, d0s: list[float], path: Path | None) -> dict[str, Any]:
    """Fig. 4's replays from `d0s`, drawn into `path` (None: not drawn)."""
    nominal = cfg.controller.tonic_bl
    plt = pyplot() if path is not None else None
    fig, ax = plt.subplots(figsize=(8, 3.5)) if plt is not None else (None, None)
    peak, after = [], []
    for d0 in d0s:
        res = replay(cfg, w, d0, after_cycles=AFTER_CYCLES)
        f = res.frames
        assert f is not None
        rel = np.abs(f[:, K.FRAME.bl] - nominal) / nominal
        p, a = relaxation(cfg, res)
        peak.append(p)
        after.append(a)
        if ax is None:
            continue
        ax.plot(f[:, K.FRAME.dist], rel, lw=1.2, label=f"d0 = {d0:.2f} S ({res.outcome}, "
                                                     f"{len(res.reflexes)} reflexes)")
    result = {"peak_relative_modulation": peak, "modulation_after": after}
    if ax is None:
        return result
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.text(0.0, ax.get_ylim()[1] * 0.95, f" obstacle; {AFTER_CYCLES} cycles walked past it",
            fontsize=7, va="top")
    ax.set_xlabel("distance of the foot before the obstacle's near face (S)")
    ax.set_ylabel("|bl - bl_nonadaptive| / bl_nominal")
    ax.invert_xaxis()
    ax.set_title("Fig. 4: burst-length modulation against distance (trained weights)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return result


def error_matrix(run_dirs: list[Path], trials: int) -> np.ndarray:
    """errors[seed, trial-1] = 1 where that trial had a reflex."""
    m = np.zeros((len(run_dirs), trials), dtype=np.int8)
    for i, d in enumerate(run_dirs):
        for line in (d / "trials.jsonl").read_text().splitlines():
            r = json.loads(line)
            if r["trial"] <= trials and r["error"]:
                m[i, r["trial"] - 1] = 1
    return m


def fig5(err: np.ndarray, path: Path, title: str = "Fig. 5") -> None:
    plt = pyplot()
    seeds, trials = err.shape
    x = np.arange(1, trials + 1)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    a1.vlines(x[err[0] > 0], 0, 1, color="k", lw=1.0)
    a1.set_ylim(0, 1.2)
    a1.set_yticks([])
    a1.set_title(f"{title}: errors (trials with a reflex) against trial, seed 0")
    win = 10
    kernel = np.ones(win) / win
    frac = err.mean(axis=0)
    smooth = np.convolve(frac, kernel, mode="full")[:trials]
    head = min(win - 1, trials)  # runs shorter than the window: a running mean
    smooth[:head] = np.cumsum(frac)[:head] / np.arange(1, head + 1)
    cum = np.cumsum(err, axis=1)
    a2.plot(x, smooth, color="C3", label=f"fraction of {seeds} seeds in error (10-trial mean)")
    a2.set_ylabel("error rate")
    a2.set_ylim(0, 1.05)
    a3 = a2.twinx()
    q25, q50, q75 = np.percentile(cum, [25, 50, 75], axis=0)
    a3.plot(x, q50, color="C0", label="cumulative errors: median")
    a3.fill_between(x, q25, q75, color="C0", alpha=0.25, label="cumulative errors: quartiles")
    a3.set_ylabel("cumulative errors")
    a2.set_xlabel("trial (learning cycle)")
    h1, l1 = a2.get_legend_handles_labels()
    h2, l2 = a3.get_legend_handles_labels()
    a2.legend(h1 + h2, l1 + l2, fontsize=7, loc="center right")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def run(cfg: Config, out: Path, seeds: int = 10, backend: Backend = Backend(),
        figures: bool = True) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")
    calibrate(cfg)  # once, before the workers, so that they share the cached calibration
    specs = seed_specs(cfg, out, seeds)
    results = run_units(specs, backend, desc="quick-learning")
    dirs = [Path(u.dir) for u in specs]
    last = [int(r["summary"]["last_error_trial"]) for r in results]
    errs = [int(r["summary"]["errors_total"]) for r in results]
    timeouts = [int(r["summary"]["outcomes"].get("timeout", 0)) for r in results]
    failed = [int(r["summary"]["outcomes"].get("failed", 0)) for r in results]
    err = error_matrix(dirs, cfg.run.trials)
    names = ["fig3_trajectories.png", "fig4_burst_modulation.png", "fig5_errors.png"]
    if figures:
        fig5(err, out / names[2])
    w0 = np.load(dirs[0] / "weights.npy")
    first = json.loads((dirs[0] / "trials.jsonl").read_text().splitlines()[0])
    f3 = fig3(cfg, w0, float(first["d0"]), out / names[0] if figures else None)
    lo, hi = cfg.trial.d0_min, cfg.trial.d0_max
    # Starts a quarter stride apart: d0 and d0 + 1 S would approach identically.
    starts = [lo + (hi - lo) * k for k in (0.1, 0.35, 0.6, 0.85)]
    f4 = fig4(cfg, w0, starts, out / names[1] if figures else None)
    tail = min(50, cfg.run.trials)
    summary = {
        "experiment": "quick-learning",
        "scale": cfg.trial.scale,
        "seeds": seeds,
        "trials": cfg.run.trials,
        "last_error_trial": last,
        "median_last_error_trial": float(np.median(last)),
        "errors_per_seed": errs,
        "errors_total": int(sum(errs)),
        "timeouts_total": int(sum(timeouts)),
        "failed_total": int(sum(failed)),
        "seeds_without_errors_in_last_50": int(sum(1 for row in err if row[-tail:].sum() == 0)),
        "error_rate_first_20": float(err[:, :20].mean()),
        "error_rate_last_50": float(err[:, -tail:].mean()),
        "stride_length_m": calibrate(cfg).stride_m,
        "fig3": f3,
        "fig4": f4,
        "figures": names if figures else [],
    }
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
