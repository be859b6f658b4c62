"""Study 2 (Exp 5): cluttered terrain.

The paper is motivated by terrain "cluttered with obstacles" but ran one. Here a trial is a
course of 5-10 boxes, 0.4-1.4 u high, 2-8 S apart, new every trial (`elegant_mj.sim.course`).
Three legs are tested on the same unseen courses with learning off:
- trained on courses (learning on, a new course every trial);
- trained on the single obstacle (trial.scale), i.e. transfer;
- untrained (w = 0), the baseline.
Measures: obstacles cleared without contact per 100 obstacles, stalls (a trial that ends
pushing against an obstacle for trial.stall_cycles), the clearing rate by obstacle height,
and how the course-trained weights differ from the single-obstacle ones.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from elegant_mj.config import Config
from elegant_mj.config.declare import COUNT, param
from elegant_mj.experiments import report as R
from elegant_mj.experiments.studies import common as U
from elegant_mj.experiments.units import Unit
from elegant_mj.files import save_figure

GROUPS = {"course": "trained on courses", "single": "trained on one obstacle (transfer)",
          "untrained": "untrained (w = 0)"}


@dataclass(frozen=True)
class Sizes:
    seeds: int = param(2, unit="seeds", range=U.SEEDS)
    course_trials: int = param(30, unit="trials", range=COUNT)
    single_trials: int = param(100, unit="trials", range=COUNT)
    test_trials: int = param(10, unit="trials", range=COUNT)


PRESETS = {"quick": Sizes(),
           "full": Sizes(seeds=10, course_trials=150, single_trials=300, test_trials=50)}
SIZES = {k: asdict(v) for k, v in PRESETS.items()}
HEIGHT_BINS = ((0.4, 0.6), (0.6, 0.8), (0.8, 1.0), (1.0, 1.2), (1.2, 1.4))


def _name(group: str, seed: int) -> str:
    return f"{group}-seed-{seed:03d}"


def plan(cfg: Config, out: Path, sz: dict[str, Any]) -> list[Unit]:
    on = {"course.enabled": True}
    specs = []
    for s in range(sz["seeds"]):
        common = {"run.seed": s}
        specs.append(U.study_spec(cfg, out / "runs", _name("course", s),
                                  {**on, **common, "run.trials": sz["course_trials"]},
                                  post_trials=sz["test_trials"], post_changes=on))
        specs.append(U.study_spec(cfg, out / "runs", _name("single", s),
                                  {"course.enabled": False, **common,
                                   "run.trials": sz["single_trials"]},
                                  post_trials=sz["test_trials"], post_changes=on))
        # Learning rate 0 keeps w = 0; one training trial, then the same test.
        specs.append(U.study_spec(cfg, out / "runs", _name("untrained", s),
                                  {**on, **common, "run.trials": 1,
                                   "controller.learning_rate": 0.0},
                                  post_trials=sz["test_trials"], post_changes=on))
    return specs


def _test_measures(recs: list[dict[str, Any]]) -> dict[str, Any]:
    obs = [o for r in recs for o in r["obstacles"]]
    heights = [c["height"] for r in recs for c in r["course"]]
    n = len(obs)
    passed = sum(o["passed"] for o in obs)
    cleared = sum(o["cleared"] for o in obs)
    by_h = []
    for lo, hi in HEIGHT_BINS:
        sel = [o for o, h in zip(obs, heights, strict=True) if lo <= h < hi or (hi == 1.4
                                                                              and h == hi)]
        by_h.append(100.0 * sum(o["cleared"] for o in sel) / len(sel) if sel else float("nan"))
    return {"obstacles": n, "cleared_per_100": 100.0 * cleared / n if n else float("nan"),
            "cleared_per_100_passed": 100.0 * cleared / passed if passed else float("nan"),
            "passed_per_100": 100.0 * passed / n if n else float("nan"),
            "stalls_per_100_trials": 100.0 * sum(r["outcome"] == "failed" for r in recs)
            / max(1, len(recs)),
            "timeouts": sum(r["outcome"] == "timeout" for r in recs),
            "reflexes_per_100": 100.0 * sum(len(o["reflexes"]) for o in obs) / n if n else 0.0,
            "cleared_per_100_by_height": by_h}


def analyse(cfg: Config, out: Path, sz: dict[str, Any]) -> dict[str, Any]:
    groups: dict[str, Any] = {}
    weights: dict[str, np.ndarray] = {}
    for g in GROUPS:
        dirs = [out / "runs" / _name(g, s) for s in range(sz["seeds"])]
        per_seed = [_test_measures(U.records(d / "post.jsonl")) for d in dirs]
        keys = [k for k in per_seed[0] if k not in ("cleared_per_100_by_height", "obstacles")]
        groups[g] = {"per_seed": per_seed,
                     **{f"{k}_ci": U.ci95([p[k] for p in per_seed]) for k in keys},
                     "by_height_ci": [U.ci95([p["cleared_per_100_by_height"][i]
                                              for p in per_seed])
                                      for i in range(len(HEIGHT_BINS))]}
        weights[g] = np.array([np.load(d / "weights.npy") for d in dirs])
    for g in ("course", "single"):
        groups[g]["cleared_minus_untrained_ci"] = U.ci95(
            [p["cleared_per_100"] for p in groups[g]["per_seed"]],
            [p["cleared_per_100"] for p in groups["untrained"]["per_seed"]])
    groups["course"]["cleared_minus_single_ci"] = U.ci95(
        [p["cleared_per_100"] for p in groups["course"]["per_seed"]],
        [p["cleared_per_100"] for p in groups["single"]["per_seed"]])
    training = _training_curve(out, sz)
    wcmp = _weights_compare(weights["course"], weights["single"])
    results = {"study": "course", "sizes": sz, "groups": groups, "training": training,
               "weights": wcmp, "height_bins": [list(b) for b in HEIGHT_BINS],
               "single_scale": cfg.trial.scale}
    _fig_weights(weights, out / "course_weights.png", cfg)
    _fig_clearing(groups, training, sz, out / "course_clearing.png")
    return results


def _training_curve(out: Path, sz: dict[str, Any]) -> dict[str, Any]:
    """Obstacle errors (obstacles with a reflex) per obstacle, per training trial on courses."""
    rates = np.zeros((sz["seeds"], sz["course_trials"]))
    stalls, seen = [], []
    for s in range(sz["seeds"]):
        recs = U.records(out / "runs" / _name("course", s) / "trials.jsonl")
        for r in recs:
            rates[s, r["trial"] - 1] = r["obstacle_errors"] / len(r["obstacles"])
        stalls.append(sum(r["outcome"] == "failed" for r in recs))
        seen.append(sum(sum(o["passed"] or o["error"] for o in r["obstacles"]) for r in recs))
    tail = min(20, sz["course_trials"])
    return {"curve": U.curve_ci(rates), "stalls_per_seed": stalls,
            "obstacles_met_per_seed": seen,
            "obstacle_error_rate_first_ci": U.ci95(rates[:, :tail].mean(axis=1)),
            "obstacle_error_rate_last_ci": U.ci95(rates[:, -tail:].mean(axis=1)),
            "window": tail}


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(a @ b / (na * nb)) if na > 0 and nb > 0 else float("nan")


def _weights_compare(wc: np.ndarray, ws: np.ndarray) -> dict[str, Any]:
    """Cosine similarity of course-trained and single-trained weights, seed against seed
    (across groups) beside the same within each group; where the mass of |w| lies."""
    def pairs(a: np.ndarray, b: np.ndarray, same: bool) -> list[float]:
        return [_cos(a[i], b[j]) for i in range(len(a)) for j in range(len(b))
                if not (same and j <= i)]

    cells = np.arange(wc.shape[1])

    def centre(w: np.ndarray) -> list[float]:
        return [float((np.abs(x) * cells).sum() / np.abs(x).sum()) if np.abs(x).sum() > 0
                else float("nan") for x in w]

    return {"cos_between": U.ci95(pairs(wc, ws, False)),
            "cos_within_course": U.ci95(pairs(wc, wc, True)),
            "cos_within_single": U.ci95(pairs(ws, ws, True)),
            "mean_course": wc.mean(axis=0).tolist(), "mean_single": ws.mean(axis=0).tolist(),
            "abs_centre_course_ci": U.ci95(centre(wc)),
            "abs_centre_single_ci": U.ci95(centre(ws)),
            "positive_share_course_ci": U.ci95([(x > 0).mean() for x in wc]),
            "positive_share_single_ci": U.ci95([(x > 0).mean() for x in ws])}


def _fig_weights(weights: dict[str, np.ndarray], path: Path, cfg: Config) -> None:
    fig, ax = plt.subplots(figsize=(8, 3.6))
    x = np.arange(weights["course"].shape[1]) * cfg.controller.cell_width
    for i, g in enumerate(("course", "single")):
        w = weights[g]
        ax.plot(x, w.mean(axis=0), color=f"C{i}", lw=1.8, label=f"{GROUPS[g]}: mean")
        for row in w:
            ax.plot(x, row, color=f"C{i}", lw=0.5, alpha=0.35)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlabel("range cell (distance, S)")
    ax.set_ylabel("learned w")
    ax.set_title("Learned weights: courses vs one obstacle (thin: each seed)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def _fig_clearing(groups: dict[str, Any], training: dict[str, Any], sz: dict[str, Any],
                  path: Path) -> None:
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    x = np.arange(1, sz["course_trials"] + 1)
    c = training["curve"]
    a1.plot(x, c["mean"], color="C0")
    a1.fill_between(x, c["lo"], c["hi"], color="C0", alpha=0.2)
    a1.set_xlabel("training trial (a new course each)")
    a1.set_ylabel("share of obstacles touched (10-trial window)")
    a1.set_title("Learning on courses: mean, 95 % CI over seeds", fontsize=9)
    a1.set_ylim(0, 1.02)
    mids = [(lo + hi) / 2 for lo, hi in HEIGHT_BINS]
    for i, g in enumerate(GROUPS):
        cis = groups[g]["by_height_ci"]
        ok = [q["mean"] is not None for q in cis]
        xs = np.array(mids)[ok] + (i - 1) * 0.03
        a2.errorbar(xs, [q["mean"] for q, k in zip(cis, ok, strict=True) if k],
                    yerr=[[q["mean"] - q["lo"] for q, k in zip(cis, ok, strict=True) if k],
                          [q["hi"] - q["mean"] for q, k in zip(cis, ok, strict=True) if k]],
                    marker="o", capsize=3, label=GROUPS[g], color=f"C{i}")
    a2.set_xlabel("obstacle height (u)")
    a2.set_ylabel("cleared without contact, per 100")
    a2.set_title("Test courses, learning off", fontsize=9)
    a2.set_ylim(0, 102)
    a2.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def placement_cost(cfg: Config, repeats: int = 5) -> dict[str, float]:
    """Seconds to give the model a new course: rebuild and recompile it, or move its boxes."""
    import copy

    from elegant_mj.sim import course as C
    from elegant_mj.sim.calibration import calibrate
    from elegant_mj.sim.model import build_model
    from elegant_mj.sim.physics import LegPhysics

    c = copy.deepcopy(cfg)
    c.course.enabled = True
    stride = calibrate(c).stride_m
    courses = [C.draw_course(c, 0, i, stride) for i in range(repeats)]
    end = C.belt_end_m(c, stride)
    t0 = time.perf_counter()
    for co in courses:
        build_model(c, list(co.obstacles), end)
    rebuild = (time.perf_counter() - t0) / repeats
    from elegant_mj.sim.model import Obstacle

    ph = LegPhysics.build(c, [Obstacle(0.2, 1.0)] * c.course.max_obstacles, stride, end)
    t0 = time.perf_counter()
    for co in courses:
        C.place(ph, co)
    move = (time.perf_counter() - t0) / repeats
    return {"rebuild_s": rebuild, "move_s": move, "ratio": rebuild / move if move > 0 else 0}


def blocks(res: dict[str, Any], prefix: str = "", level: int = 2) -> list[R.Block]:
    sz = res["sizes"]
    g = res["groups"]
    w = res["weights"]
    tr = res["training"]
    b: list[R.Block] = [R.heading("Cluttered terrain (Exp 5)", level)]
    b.append(R.para(
        f"Courses of 5-10 obstacles, 0.4-1.4 u high, 2-8 S apart, new every trial. "
        f"{sz['seeds']} seeds; training: {sz['course_trials']} course trials, or "
        f"{sz['single_trials']} trials on the single obstacle (scale {res['single_scale']}); "
        f"then every leg runs the same {sz['test_trials']} unseen courses per seed with "
        f"learning off. Course-trained legs clear "
        f"{U.fmt_ci(g['course']['cleared_per_100_ci'], 1)} obstacles per 100 without contact, "
        f"single-obstacle legs {U.fmt_ci(g['single']['cleared_per_100_ci'], 1)}, the "
        f"untrained leg {U.fmt_ci(g['untrained']['cleared_per_100_ci'], 1)} (mean [95 % CI] "
        f"over seeds)."))
    head = ["leg", "cleared / 100 obstacles", "cleared / 100 passed", "passed / 100",
            "reflexes / 100 obstacles", "stalls / 100 trials", "vs untrained (paired)"]
    rows = []
    for k, lab in GROUPS.items():
        q = g[k]
        rows.append([lab, U.fmt_ci(q["cleared_per_100_ci"], 1),
                     U.fmt_ci(q["cleared_per_100_passed_ci"], 1),
                     U.fmt_ci(q["passed_per_100_ci"], 1), U.fmt_ci(q["reflexes_per_100_ci"], 1),
                     U.fmt_ci(q["stalls_per_100_trials_ci"], 1),
                     U.fmt_ci(q["cleared_minus_untrained_ci"], 1) if "cleared_minus_untrained_ci"
                     in q else "-"])
    b.append(R.table(head, rows))
    b.append(R.para(
        f"Courses vs single obstacle, paired by seed: "
        f"{U.fmt_ci(g['course']['cleared_minus_single_ci'], 1)} more obstacles cleared per "
        f"100. While training on courses the share of obstacles touched went from "
        f"{U.fmt_ci(tr['obstacle_error_rate_first_ci'])} (first {tr['window']} trials) to "
        f"{U.fmt_ci(tr['obstacle_error_rate_last_ci'])} (last {tr['window']}); stalls per "
        f"seed while training: {tr['stalls_per_seed']}. Obstacles met while training (passed "
        f"or touched), per seed: {tr['obstacles_met_per_seed']} on courses against "
        f"{sz['single_trials']} (one per trial) on the single obstacle."))
    hb = res["height_bins"]
    b.append(R.table(["leg"] + [f"{lo}-{hi} u" for lo, hi in hb],
                     [[lab] + [U.fmt_ci(c, 1) for c in g[k]["by_height_ci"]]
                      for k, lab in GROUPS.items()]))
    b.append(R.para(
        f"Weights: cosine similarity between course-trained and single-obstacle weights "
        f"{U.fmt_ci(w['cos_between'])} (seed against seed), within course-trained "
        f"{U.fmt_ci(w['cos_within_course'])}, within single-obstacle "
        f"{U.fmt_ci(w['cos_within_single'])}. The centre of |w| lies at cell "
        f"{U.fmt_ci(w['abs_centre_course_ci'], 1)} (courses) and "
        f"{U.fmt_ci(w['abs_centre_single_ci'], 1)} (one obstacle); share of positive "
        f"(stride-shortening) weights {U.fmt_ci(w['positive_share_course_ci'], 2)} vs "
        f"{U.fmt_ci(w['positive_share_single_ci'], 2)}."))
    b.append(R.image(f"{prefix}course_clearing.png", "course: training and clearing by height"))
    b.append(R.image(f"{prefix}course_weights.png", "course: learned weights"))
    notes = [
        "Cleared: the foot landed past the obstacle's far face with no reflex on it. Passed: "
        "landed past it at all. An obstacle never reached (a stall or timeout ended the trial "
        "first) counts as neither.",
        "A stall is a trial that ended with the leg pushing against an obstacle for "
        "trial.stall_cycles (outcome failed); the obstacles after it are not reached.",
        "What the leg sees: the nearest near face ahead (a horizontal ray 0.1 u over the belt, "
        "under every top); while the foot passes over a box, that box's own far face; the next "
        "obstacle only once the eye is past the nearer one.",
        "The model is built once with every box; a trial's course moves and resizes them "
        "through the model's fields (`timing.json`: placement_cost, against rebuilding).",
        f"--full sizes: {SIZES['full']}; --quick: {SIZES['quick']}.",
    ]
    b.append(R.bullets(notes))
    return b
