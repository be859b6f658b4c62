"""Experiment 2, footstep variance (§4.2, Fig. 6).

For each obstacle height (0.2-1.4 u; scale = height / 1.0 u) and seed, one unit trains for
`cfg.run.trials` trials and then records `post_trials` more trials with learning OFF (the
paper: "we recorded the footsteps over a period of 200 trials after learning had converged";
freezing the weights makes the recorded gait the converged one, not a moving target).

Each touchdown before the obstacle is a signed distance to its near face in strides S. It is
quantised to 0.1 S first (the paper "measured the position of the foot to within 0.1 stride
lengths"), then binned into (0,1], (1,2], (2,3], (3,4] S, and the sample SD per bin is taken
per seed; the figures show the mean over seeds and its spread.

The baseline is the unadapted gait: the same trials with the weights held at zero (learning
rate 0), whose footfall SD should be that of a uniform phase, about 1/sqrt(12) = 0.29 S.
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
from elegant_mj.sim.calibration import calibrate
from elegant_mj.sim.model import OBSTACLE_HEIGHT_U

HEIGHTS = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4)
"""Obstacle heights, paper units u (the paper: 0.2 to 1.4)."""
BINS = ((0, 1), (1, 2), (2, 3), (3, 4))
"""Distance bins (lo, hi], strides S before the obstacle's near face."""
QUANTUM = 0.1
"""Footfall resolution, S."""
UNIFORM_SD = 1.0 / np.sqrt(12.0)
"""SD of a uniform distribution over one stride: the unadapted gait's expectation."""
TAIL = 50
"""Training trials at the end of a run that say whether it had converged."""


def scale_for(height: float) -> float:
    return round(height / OBSTACLE_HEIGHT_U, 6)


def bin_sds(footfalls: list[float] | np.ndarray) -> tuple[list[float], list[int]]:
    """Sample SD (ddof 1) and count of the quantised footfalls in each bin; NaN below 2."""
    # Work in integer multiples of the quantum so that bin edges compare exactly.
    k = np.rint(np.asarray(footfalls, dtype=float) / QUANTUM).astype(np.int64)
    sds, counts = [], []
    for lo, hi in BINS:
        sel = k[(k > round(lo / QUANTUM)) & (k <= round(hi / QUANTUM))] * QUANTUM
        counts.append(int(sel.size))
        sds.append(float(np.std(sel, ddof=1)) if sel.size >= 2 else float("nan"))
    return sds, counts


def _records(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _footfalls(records: list[dict[str, Any]]) -> list[float]:
    return [f for r in records for f in r["footfalls"]]


def _height_name(h: float) -> str:
    return f"h{h:.1f}"


def plan(cfg: Config, out: Path, seeds: int, heights: list[float] | tuple[float, ...] = HEIGHTS,
         post_trials: int = 200, baseline_trials: int = 200,
         baseline_seeds: int = 1) -> dict[str, Any]:
    """The units of the experiment: trained (+ frozen recording) and baseline, per height."""
    trained: list[list[Unit]] = []
    baseline: list[list[Unit]] = []
    for h in heights:
        row = []
        for s in range(seeds):
            row.append(unit_spec(cfg, out, f"{_height_name(h)}-seed-{s:03d}",
                                 post_trials=post_trials,
                                 changes={"trial.scale": scale_for(h),
                                          "run.seed": cfg.run.seed + s}))
        trained.append(row)
        brow = []
        for s in range(baseline_seeds):
            # Learning rate 0: the weights stay 0, the unadapted gait.
            brow.append(unit_spec(cfg, out, f"baseline-{_height_name(h)}-seed-{s:03d}",
                                  changes={"trial.scale": scale_for(h),
                                           "run.seed": cfg.run.seed + s,
                                           "run.trials": baseline_trials,
                                           "controller.learning_rate": 0.0}))
        baseline.append(brow)
    return {"heights": [float(h) for h in heights], "trained": trained, "baseline": baseline,
            "post_trials": post_trials, "baseline_trials": baseline_trials}


def all_specs(p: dict[str, Any]) -> list[Unit]:
    return [s for row in p["trained"] + p["baseline"] for s in row]


def _quiet(f: Any, a: np.ndarray, **kw: Any) -> np.ndarray:
    """A nan-aware reduction without the warning for all-NaN slices (they stay NaN)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.asarray(f(a, **kw))


def _stats(per_seed: np.ndarray) -> dict[str, Any]:
    """Mean, SD (ddof 1; NaN with fewer than 2 seeds), min and max over seeds (axis 1) of
    [height, seed, bin], skipping seeds with fewer than 2 footfalls in a bin."""
    n = np.sum(np.isfinite(per_seed), axis=1)
    spread = _quiet(np.nanstd, per_seed, axis=1, ddof=1)
    spread = np.where(n >= 2, spread, np.nan)
    return {"mean": _jsonable(_quiet(np.nanmean, per_seed, axis=1)),
            "spread": _jsonable(spread),
            "min": _jsonable(_quiet(np.nanmin, per_seed, axis=1)),
            "max": _jsonable(_quiet(np.nanmax, per_seed, axis=1))}


def _jsonable(a: np.ndarray) -> Any:
    """Nested lists with NaN as None (JSON has no NaN), rounded so reports are stable."""
    if a.ndim == 0:
        v = float(a)
        return None if not np.isfinite(v) else round(v, 6)
    return [_jsonable(x) for x in a]


def _nan(a: Any) -> np.ndarray:
    return np.array(a, dtype=float)  # None -> nan


def analyse(cfg: Config, out: Path, p: dict[str, Any], figures: bool = True) -> dict[str, Any]:
    """The summary (and with `figures`, Fig. 6) of a planned experiment's finished runs."""
    heights = p["heights"]
    nb = len(BINS)
    seeds = len(p["trained"][0])
    sd = np.full((len(heights), seeds, nb), np.nan)
    counts = np.zeros((len(heights), seeds, nb), dtype=int)
    tail_errors = np.zeros((len(heights), seeds), dtype=int)
    post_errors = np.zeros((len(heights), seeds), dtype=int)
    post_outcomes: list[dict[str, int]] = []
    error_trials: list[list[list[int]]] = []  # [height][seed]: the claims vary the tail
    for i, row in enumerate(p["trained"]):
        error_trials.append([])
        outcomes: dict[str, int] = {}
        for j, spec in enumerate(row):
            d = Path(spec.dir)
            train = _records(d / "trials.jsonl")
            post = _records(d / "post.jsonl") if p["post_trials"] else []
            sds, cnt = bin_sds(_footfalls(post))
            sd[i, j], counts[i, j] = sds, cnt
            tail = train[-min(TAIL, len(train)):]
            tail_errors[i, j] = sum(1 for r in tail if r["error"])
            error_trials[i].append([int(r["trial"]) for r in train if r["error"]])
            post_errors[i, j] = sum(1 for r in post if r["error"])
            for r in post:
                outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        post_outcomes.append(outcomes)
    bseeds = len(p["baseline"][0])
    bsd = np.full((len(heights), max(bseeds, 1), nb), np.nan)
    bcounts = np.zeros((len(heights), max(bseeds, 1), nb), dtype=int)
    for i, row in enumerate(p["baseline"]):
        for j, spec in enumerate(row):
            sds, cnt = bin_sds(_footfalls(_records(Path(spec.dir) / "trials.jsonl")))
            bsd[i, j], bcounts[i, j] = sds, cnt
    st = _stats(sd)
    bst = _stats(bsd)
    b_per_bin = _quiet(np.nanmean, _nan(bst["mean"]), axis=0)
    b_all = float(_quiet(np.nanmean, _nan(bst["mean"])))
    summary: dict[str, Any] = {
        "experiment": "footstep-variance",
        "heights": heights,
        "scales": [scale_for(h) for h in heights],
        "bins": [list(b) for b in BINS],
        "quantum": QUANTUM,
        "seeds": seeds,
        "trials": cfg.run.trials,
        "post_trials": p["post_trials"],
        "learning_during_recording": False,
        "sd": st["mean"],
        "sd_spread": st["spread"],
        "sd_min": st["min"],
        "sd_max": st["max"],
        "sd_per_seed": _jsonable(sd),
        "footfalls_per_bin": counts.sum(axis=1).tolist(),
        "training_errors_last_50": tail_errors.tolist(),
        "training_error_trials": error_trials,
        "post_errors": post_errors.tolist(),
        "post_error_rate": [round(float(e.sum()) / max(1, seeds * p["post_trials"]), 6)
                            for e in post_errors],
        "post_outcomes": post_outcomes,
        "baseline": {
            "seeds": bseeds,
            "trials": p["baseline_trials"],
            "sd": bst["mean"],
            "sd_spread": bst["spread"],
            "sd_per_seed": _jsonable(bsd),
            "footfalls_per_bin": bcounts.sum(axis=1).tolist(),
            "sd_per_bin": _jsonable(b_per_bin),
            "sd_mean": None if not np.isfinite(b_all) else round(b_all, 6),
            "uniform_sd": round(float(UNIFORM_SD), 6),
        },
        "figures": ["fig6_footstep_sd_surface.png", "fig6_footstep_sd_lines.png"]
        if figures else [],
    }
    if figures:
        fig6_surface(summary, out / summary["figures"][0])
        fig6_lines(summary, out / summary["figures"][1])
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def _bin_centres() -> np.ndarray:
    return np.array([0.5 * (lo + hi) for lo, hi in BINS])


def fig6_surface(s: dict[str, Any], path: Path) -> None:
    """The paper's Fig. 6: SD over (distance bin, height) as a 3-D surface."""
    plt = pyplot()
    x = _bin_centres()
    y = np.array(s["heights"])
    z = _nan(s["sd"])
    fig = plt.figure(figsize=(7.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    X, Y = np.meshgrid(x, y)
    if len(y) >= 2:
        ax.plot_surface(X, Y, np.ma.masked_invalid(z), cmap="viridis", alpha=0.85,
                        edgecolor="k", linewidth=0.4)
    else:  # a surface needs two heights; one height is a line
        ax.plot(X[0], Y[0], z[0], "o-", color="C0")
    lo, hi = _nan(s["sd_min"]), _nan(s["sd_max"])
    for i in range(len(y)):
        for k in range(len(x)):
            if np.isfinite(lo[i, k]):
                ax.plot([x[k], x[k]], [y[i], y[i]], [lo[i, k], hi[i, k]], color="0.2", lw=0.8)
    b = s["baseline"]["sd_mean"]
    if b is not None:
        ax.plot_surface(X, Y, np.full_like(X, b, dtype=float), color="C3", alpha=0.15)
    ax.set_xlabel("distance to obstacle (S, bin centre)")
    ax.set_ylabel("obstacle height (u)")
    ax.set_zlabel("SD of footfall (S)")
    ax.set_xticks(x)
    ax.set_xticklabels([f"({lo},{hi}]" for lo, hi in BINS])
    ax.view_init(elev=25, azim=-50)
    ax.set_title(f"Fig. 6: footfall SD, mean of {s['seeds']} seeds (bars: min-max);\n"
                 f"red plane: unadapted gait ({b if b is None else round(b, 3)} S)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def fig6_lines(s: dict[str, Any], path: Path) -> None:
    """Fig. 6 flattened: SD against distance bin, one line per height, and the baseline."""
    plt = pyplot()
    x = _bin_centres()
    z, e = _nan(s["sd"]), _nan(s["sd_spread"])
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    cmap = plt.get_cmap("viridis")
    n = len(s["heights"])
    for i, h in enumerate(s["heights"]):
        ax.errorbar(x + 0.03 * (i - n / 2), z[i], yerr=e[i], marker="o", ms=4, capsize=2,
                    color=cmap(i / max(1, n - 1)), label=f"height {h:.1f} u")
    b = s["baseline"]
    bpb = _nan(b["sd_per_bin"])
    ax.plot(x, bpb, "k--", lw=1.5, label=f"unadapted gait (w = 0), {b['seeds']} seed(s)")
    ax.axhline(UNIFORM_SD, color="C3", lw=0.8, ls=":", label="1/sqrt(12) = 0.289 S")
    ax.set_xticks(x)
    ax.set_xticklabels([f"({lo},{hi}]" for lo, hi in BINS])
    ax.set_xlabel("distance of the footfall before the obstacle (S)")
    ax.set_ylabel("SD of footfall position (S)")
    ax.invert_xaxis()  # the leg walks left to right toward the obstacle
    ax.set_ylim(bottom=0)
    ax.set_title(f"Fig. 6 (lines): mean over {s['seeds']} seeds, error bars: SD over seeds; "
                 f"{s['post_trials']} frozen trials each", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def run(cfg: Config, out: Path, seeds: int = 5, backend: Backend = Backend(),
        heights: list[float] | tuple[float, ...] = HEIGHTS,
        post_trials: int = 200, baseline_trials: int = 200,
        baseline_seeds: int = 1) -> dict[str, Any]:
    """Train each height for `cfg.run.trials` trials, record `post_trials` frozen trials."""
    out.mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")
    calibrate(cfg)  # once, before the workers, so that they share the cached calibration
    p = plan(cfg, out, seeds, heights, post_trials, baseline_trials, baseline_seeds)
    run_units(all_specs(p), backend, desc="footstep-variance")
    return analyse(cfg, out, p)
