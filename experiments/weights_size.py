"""Experiment 3, learned weights against obstacle size (§4.3, Fig. 7).

One learning run per (scale, seed) at scales 0.6, 1.1 and 1.4; the weights after the last
trial are the paper's "snapshot of the learned weights". Runs may also keep snapshots of their
weights after earlier trials (`snapshots`, e.g. 150 and 300 of a 600-trial run: one run gives
the verdicts at every training length, as an uninterrupted run would).

The zero-correction areas are measured by experiments/zones.py; each scale's summary keeps
every seed's weights and error trials, so the claims table can recompute them under other
thresholds.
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
from elegant_mj.experiments.units import Unit, frozen_name, unit_spec
from elegant_mj.experiments.zones import BROAD_RUN, CENTRES, HALF_WINDOW, ZERO_W, zero_zones
from elegant_mj.files import save_figure, write_text_atomic
from elegant_mj.sim.calibration import calibrate

SCALES = (0.6, 1.1, 1.4)
TAIL = 50
"""Trials at the end of a run in which "perfect performance" (no error) is judged."""
FROZEN_SCALES = (1.4,)
"""The scales whose runs take the frozen test after each training length: the one the
paper's "no solution with perfect performance" is about."""
CRITERION = {"zero_w": ZERO_W, "centres": list(CENTRES), "half_window": HALF_WINDOW,
             "broad_run": BROAD_RUN, "tail": TAIL}
__all__ = ["BROAD_RUN", "CENTRES", "HALF_WINDOW", "ZERO_W", "analyse", "plan", "run",
           "scale_summary", "zero_zones"]


def snapshot_name(trials: int) -> str:
    return f"weights-at-{trials:04d}.npy"


def plan(cfg: Config, out: Path, seeds: int,
         scales: list[float] | tuple[float, ...] = SCALES,
         snapshots: list[int] | tuple[int, ...] = (), frozen_trials: int = 0
         ) -> dict[str, Any]:
    """The runs, per scale and seed; with `frozen_trials`, each run at a FROZEN_SCALES scale
    also takes the frozen test (that many trials, learning off) after every snapshot and at
    the end (experiments/units.py)."""
    snaps = sorted({int(t) for t in snapshots if 0 < int(t) < cfg.run.trials})
    rows = []
    for sc in scales:
        row = []
        for s in range(seeds):
            tested = frozen_trials and any(abs(sc - f) < 1e-9 for f in FROZEN_SCALES)
            row.append(unit_spec(cfg, out, f"s{sc:.1f}-seed-{s:03d}", changes={
                "trial.scale": float(sc), "run.seed": cfg.run.seed + s}, snapshots=tuple(snaps),
                frozen_trials=int(frozen_trials) if tested else 0))
        rows.append(row)
    return {"scales": [float(s) for s in scales], "runs": rows, "snapshots": snaps,
            "frozen_trials": int(frozen_trials)}


def all_specs(p: dict[str, Any]) -> list[Unit]:
    return [s for row in p["runs"] for s in row]


def _errors(path: Path) -> list[int]:
    return [int(json.loads(line)["error"]) for line in path.read_text().splitlines()
            if line.strip()]


def scale_summary(scale: float, weights: list[np.ndarray], errors: list[list[int]],
                  tail: int = TAIL, frozen: list[list[int]] | None = None) -> dict[str, Any]:
    """One scale's numbers from its seeds' weights and per-trial error flags (0/1), and the
    error flags of each seed's frozen test (`frozen`), if it took one."""
    W = np.array(weights, dtype=float)
    zones = [zero_zones(w) for w in W]
    tail_err = [int(sum(e[-min(tail, len(e)):])) for e in errors]
    last_err = [max((i + 1 for i, v in enumerate(e) if v), default=0) for e in errors]
    tail_n = min(tail, max(len(e) for e in errors))
    return {
        "scale": scale,
        "trials": int(max(len(e) for e in errors)),
        "w_mean": [round(float(x), 6) for x in W.mean(axis=0)],
        "w_sd": [round(float(x), 6) for x in (W.std(axis=0, ddof=1) if len(W) > 1
                                              else np.zeros(W.shape[1]))],
        # Every seed's weights and error trials: what the claims recompute under other
        # thresholds (experiments/verdicts.py).
        "w_per_seed": [[round(float(x), 6) for x in w] for w in W],
        "error_trials": [[i + 1 for i, v in enumerate(e) if v] for e in errors],
        "zones_per_seed": zones,
        "median_near_zero_in_windows": float(np.median(
            [z["near_zero_in_windows"] for z in zones])),
        "median_broad_areas": float(np.median([z["broad_areas"] for z in zones])),
        "median_concentration": float(np.median([z["concentration"] for z in zones])),
        "seeds_all_zero": int(sum(z["all_zero"] for z in zones)),
        "errors_last_50": tail_err,
        "tail": tail_n,
        "error_rate_last_50": round(float(np.sum(tail_err)) / (tail_n * len(errors)), 6),
        "seeds_with_errors_last_50": int(sum(1 for x in tail_err if x > 0)),
        "last_error_trial": last_err,
        "errors_total": [int(sum(e)) for e in errors],
        **({} if not frozen else {"frozen": {
            "trials": int(min(len(f) for f in frozen)),
            "errors_per_seed": [int(sum(f)) for f in frozen],
            "error_rate": round(float(np.mean([np.mean(f) for f in frozen])), 6)}}),
    }


def analyse(cfg: Config, out: Path, p: dict[str, Any], figures: bool = True) -> dict[str, Any]:
    """Summaries of the final weights (`per_scale`) and of every snapshot (`by_trials`, the
    final one last), the errors cut at the snapshot's trial."""
    lengths = [*p.get("snapshots", []), cfg.run.trials]
    by_trials: list[dict[str, Any]] = []
    weights: list[np.ndarray] = []
    for t in lengths:
        per_scale = []
        for sc, row in zip(p["scales"], p["runs"], strict=True):
            name = "weights.npy" if t == cfg.run.trials else snapshot_name(t)
            ws = [np.load(Path(u.dir) / name) for u in row]
            errs = [_errors(Path(u.dir) / "trials.jsonl")[:t] for u in row]
            frozen = [_errors(Path(u.dir) / frozen_name(t)) for u in row if u.frozen_trials]
            per_scale.append(scale_summary(sc, ws, errs, frozen=frozen or None))
            if t == cfg.run.trials:
                weights.append(np.array(ws))
        by_trials.append({"trials": t, "per_scale": per_scale})
    summary: dict[str, Any] = {
        "experiment": "weights-vs-size",
        "scales": p["scales"],
        "seeds": len(p["runs"][0]),
        "trials": cfg.run.trials,
        "snapshots": list(p.get("snapshots", [])),
        "frozen_trials": p.get("frozen_trials", 0),
        "frozen_scales": list(FROZEN_SCALES) if p.get("frozen_trials") else [],
        "criterion": CRITERION,
        "per_scale": by_trials[-1]["per_scale"],
        "by_trials": by_trials,
        "figures": ["fig7_weights_vs_size.png"] if figures else [],
    }
    if figures:
        fig7(summary, weights, out / summary["figures"][0])
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def fig7(s: dict[str, Any], weights: list[np.ndarray], path: Path) -> None:
    plt = pyplot()
    n = len(s["per_scale"])
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n + 0.6), sharex=True, squeeze=False)
    for ax, ps, W, letter in zip(axes[:, 0], s["per_scale"], weights, "ABCDEFG", strict=False):
        idx = np.arange(W.shape[1])
        for c in CENTRES:
            ax.axvspan(c - HALF_WINDOW - 0.5, c + HALF_WINDOW + 0.5, color="C2", alpha=0.08)
        for w in W:
            ax.plot(idx, w, color="0.6", lw=0.6)
        m, e = np.array(ps["w_mean"]), np.array(ps["w_sd"])
        ax.fill_between(idx, m - e, m + e, color="C0", alpha=0.25, step="mid")
        ax.step(idx, m, where="mid", color="C0", lw=1.8, label=f"mean of {len(W)} seeds (± SD)")
        ax.axhspan(-ZERO_W, ZERO_W, color="k", alpha=0.07)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylabel("w")
        ax.set_title(f"({letter}) scale {ps['scale']}: median {ps['median_broad_areas']:.0f} "
                     f"broad zero areas, {ps['median_near_zero_in_windows']:.0f} near-zero "
                     f"cells in windows; errors in last {ps['tail']}: {ps['errors_last_50']}",
                     fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("weight (range cell) index; cell i = distance [0.1 i, 0.1 (i+1)) S")
    fig.suptitle("Fig. 7: learned weights against obstacle size (grey: seeds; green: windows "
                 f"around {', '.join(map(str, CENTRES))}; band: |w| < {ZERO_W})", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def run(cfg: Config, out: Path, seeds: int = 5, backend: Backend = Backend(),
        scales: list[float] | tuple[float, ...] = SCALES,
        snapshots: list[int] | tuple[int, ...] = (), frozen_trials: int = 0) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")
    calibrate(cfg)
    p = plan(cfg, out, seeds, scales, snapshots, frozen_trials)
    run_units(all_specs(p), backend, desc="weights-vs-size")
    return analyse(cfg, out, p)
