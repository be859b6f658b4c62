"""Study 1 (Exp 4): does gating vision into STM once per step make learning quick?

The paper's central claim (§2.3, §5) is that the gate of eq. 2 "simplifies the credit
assignment problem. This results in quick learning"; it never tested it. Conditions (MODEL.md
§7): the default stance gate; the Phase pulse; continuous STM (no gate); a gate at the wrong
phase (swing); no eligibility trace; the pulse and swing gates are scaled to the stance gate's
drive, and also run unscaled; the untrained leg is the reference. Every condition starts from
w = 0 on the same seeds (the same starts), so conditions are compared seed by seed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from elegant_mj.config import Config
from elegant_mj.config.declare import COUNT, SCALE, param
from elegant_mj.experiments import report as R
from elegant_mj.experiments.studies import common as U
from elegant_mj.experiments.units import Unit
from elegant_mj.files import save_figure

CONDITIONS: dict[str, dict[str, Any]] = {
    "stance": {"controller.gate": "stance"},
    "phase": {"controller.gate": "phase"},
    "continuous": {"controller.gate": "continuous"},
    "swing": {"controller.gate": "swing"},
    "no_trace": {"controller.eligibility": "none"},
    "phase_unscaled": {"controller.gate": "phase", "controller.gate_scaled": False},
    "swing_unscaled": {"controller.gate": "swing", "controller.gate_scaled": False},
    # The reference: learning rate 0 keeps w = 0, the leg that never learns.
    "untrained": {"controller.learning_rate": 0.0},
}
LABELS = {
    "stance": "stance gate (default)", "phase": "Phase pulse (scaled)",
    "continuous": "continuous (no gate)", "swing": "swing gate (scaled)",
    "no_trace": "stance gate, no eligibility trace", "phase_unscaled": "Phase pulse, unscaled",
    "swing_unscaled": "swing gate, unscaled", "untrained": "untrained (no learning)",
}


@dataclass(frozen=True)
class Sizes:
    seeds: int = param(3, unit="seeds", range=U.SEEDS)
    trials: int = param(100, unit="trials", range=COUNT)
    scales: list[float] = param([1.2], range=SCALE, min_items=1, decimals=1)
    """Obstacle scales; each names its runs `...-scale1.2-...`."""


PRESETS = {"quick": Sizes(), "full": Sizes(seeds=10, trials=300, scales=[0.8, 1.2, 1.4])}
SIZES = {k: asdict(v) for k, v in PRESETS.items()}


def _name(cond: str, scale: float, seed: int) -> str:
    return f"{cond}-scale{scale:.1f}-seed-{seed:03d}"


def plan(cfg: Config, out: Path, sz: dict[str, Any]) -> list[Unit]:
    specs = []
    for scale in sz["scales"]:
        for cond, changes in CONDITIONS.items():
            for s in range(sz["seeds"]):
                specs.append(U.study_spec(cfg, out / "runs", _name(cond, scale, s), {
                    **changes, "trial.scale": float(scale), "run.seed": s,
                    "run.trials": sz["trials"]}))
    return specs


def analyse(cfg: Config, out: Path, sz: dict[str, Any]) -> dict[str, Any]:
    from elegant_mj.sim.calibration import calibrate, params_for

    trials = sz["trials"]
    per: dict[str, dict[str, Any]] = {}
    for scale in sz["scales"]:
        key = f"{scale:.1f}"
        per[key] = {}
        for cond in CONDITIONS:
            dirs = [out / "runs" / _name(cond, scale, s) for s in range(sz["seeds"])]
            err = U.error_matrix(dirs, trials)
            m = U.seed_measures(err)
            per[key][cond] = {
                **m,
                "trials_to_criterion_ci": U.censored_ci(m["trials_to_criterion"], trials),
                "errors_ci": U.ci95(m["errors"]),
                "final_error_rate_ci": U.ci95(m["final_error_rate"]),
                "curve": U.curve_ci(err),
            }
        base = per[key]["stance"]["errors"]
        for cond in CONDITIONS:
            per[key][cond]["errors_minus_stance_ci"] = U.ci95(per[key][cond]["errors"], base)
    cal = calibrate(cfg)
    gains = {c: params_for(U.config_with(cfg, ch), cal).gate_gain for c, ch in CONDITIONS.items()}
    from elegant_mj.sim.gating import stance_fraction
    from elegant_mj.sim.world import world_record

    results = {"study": "gating", "sizes": sz, "per_scale": per, "gate_gain": gains,
               "stance_fraction": stance_fraction(cfg, cal.amp), **world_record(cfg)}
    results["verdict"] = verdict(per)
    _fig_curves(per, sz, out / "gating_learning_curves.png")
    _fig_errors(per, sz, out / "gating_errors_per_seed.png")
    return results


def verdict(per: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The hypothesis: a gated STM (stance or Phase pulse) learns with fewer errors than an
    ungated one (continuous). Per scale, the paired CI of errors(continuous) - errors(gated).
    yes: the CI is above 0 for both gates at every scale; partly: for some gate and scale;
    no: nowhere (including where the gate is worse)."""
    rows = []
    for key, p in per.items():
        cont = p["continuous"]["errors"]
        for gated in ("stance", "phase"):
            d = U.ci95(cont, p[gated]["errors"])
            ratio = (np.mean(cont) / np.mean(p[gated]["errors"])
                     if np.mean(p[gated]["errors"]) > 0 else None)
            rows.append({"scale": key, "gate": gated, "continuous_minus_gated": d,
                         "errors_ratio_continuous_to_gated":
                             None if ratio is None else float(ratio),
                         "supports": d["lo"] is not None and d["lo"] > 0,
                         "contradicts": d["hi"] is not None and d["hi"] < 0})
    n_sup = sum(r["supports"] for r in rows)
    v = "yes" if n_sup == len(rows) else ("partly" if n_sup > 0 else "no")
    return {"rows": rows, "verdict": v, "supporting": n_sup, "comparisons": len(rows),
            "contradicting": sum(r["contradicts"] for r in rows)}


def _fig_curves(per: dict[str, Any], sz: dict[str, Any], path: Path) -> None:
    scales = list(per)
    fig, axes = plt.subplots(1, len(scales), figsize=(5.5 * len(scales), 4), squeeze=False)
    x = np.arange(1, sz["trials"] + 1)
    for ax, key in zip(axes[0], scales, strict=True):
        for i, cond in enumerate(CONDITIONS):
            c = per[key][cond]["curve"]
            ls = "--" if cond.endswith("unscaled") else "-"
            ax.plot(x, c["mean"], ls, color=f"C{i}", lw=1.3, label=LABELS[cond])
            ax.fill_between(x, c["lo"], c["hi"], color=f"C{i}", alpha=0.12)
        ax.set_title(f"scale {key}: error rate (10-trial window), mean and 95 % CI over "
                     f"{sz['seeds']} seeds", fontsize=8)
        ax.set_xlabel("trial")
        ax.set_ylabel("error rate")
        ax.set_ylim(0, 1.02)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def _fig_errors(per: dict[str, Any], sz: dict[str, Any], path: Path) -> None:
    scales = list(per)
    fig, ax = plt.subplots(figsize=(9, 4))
    n = len(CONDITIONS)
    width = 0.8 / n
    for i, cond in enumerate(CONDITIONS):
        xs = np.arange(len(scales)) + (i - n / 2 + 0.5) * width
        cis = [per[k][cond]["errors_ci"] for k in scales]
        means = [c["mean"] for c in cis]
        err = [[c["mean"] - c["lo"] for c in cis], [c["hi"] - c["mean"] for c in cis]]
        ax.bar(xs, means, width, yerr=err, capsize=2, color=f"C{i}", label=LABELS[cond])
        for x, k in zip(xs, scales, strict=True):
            ax.plot([x] * sz["seeds"], per[k][cond]["errors"], ".", color="k", ms=2)
    ax.set_xticks(np.arange(len(scales)), [f"scale {k}" for k in scales])
    ax.set_ylabel(f"errors in {sz['trials']} trials (per seed)")
    ax.set_title("Errors per seed: mean, 95 % CI over seeds, and each seed", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def blocks(res: dict[str, Any], prefix: str = "", level: int = 2) -> list[R.Block]:
    sz = res["sizes"]
    v = res["verdict"]
    b: list[R.Block] = [R.heading("Gating ablation (Exp 4): is the gate what makes learning "
                                  "quick?", level)]
    words = {"yes": "holds", "partly": "holds only in part", "no": "does not hold"}
    strongest = [r for r in v["rows"] if r["errors_ratio_continuous_to_gated"] is not None]
    ratios = ", ".join(f"scale {r['scale']} {r['gate']}: "
                       f"{r['errors_ratio_continuous_to_gated']:.2f}x" for r in strongest)
    b.append(R.para(
        f"**The temporal-gating hypothesis {words[v['verdict']]} "
        f"{'in the kinematic world' if res.get('world') == 'kinematic' else 'on the physical leg'}"
        f"**: an "
        f"ungated (continuous) STM made more errors than a gated one, with a paired 95 % CI "
        f"over seeds above zero, in {v['supporting']} of {v['comparisons']} comparisons "
        f"(stance and Phase-pulse gates x scales); in {v['contradicting']} the gated STM was "
        f"significantly worse. Errors of continuous STM relative to the gated: {ratios or 'n/a'}."
        f" {sz['seeds']} seeds x {sz['trials']} trials per condition and scale, from w = 0."))
    rel = []
    for key, p in res["per_scale"].items():
        base = float(np.mean(p["stance"]["errors"]))
        parts = [f"{LABELS[c]} {np.mean(p[c]['errors']) / base:.2f}x" for c in CONDITIONS
                 if c != "stance" and base > 0]
        rel.append(f"scale {key}: " + ", ".join(parts))
    b.append(R.para(
        "Errors per seed relative to the default stance gate (same seeds, same starts): "
        + "; ".join(rel) + ". Whether each difference is significant is in the tables "
        "(paired CIs)."))
    b.append(R.para(
        f"Drive: the stance gate is open {res['stance_fraction']:.3f} of a nominal cycle; the "
        f"scaled Phase pulse opens at g = {res['gate_gain']['phase']:.2f} and the scaled swing "
        f"gate at g = {res['gate_gain']['swing']:.2f}, so that each integrates to the stance "
        f"gate's drive per cycle; the unscaled ones open at g = 1."))
    head = ["condition", "trials to criterion (mean [95 % CI])", "seeds never at criterion",
            "errors per seed", "errors - stance (paired)", "final error rate (last 50)"]
    for key, p in res["per_scale"].items():
        b.append(R.heading(f"Scale {key}", level + 1))
        rows = []
        for cond in CONDITIONS:
            q = p[cond]
            t = q["trials_to_criterion_ci"]
            rows.append([LABELS[cond], U.fmt_ci(t, 1), f"{t['not_reached']} of {sz['seeds']}",
                         U.fmt_ci(q["errors_ci"], 1), U.fmt_ci(q["errors_minus_stance_ci"], 1),
                         U.fmt_ci(q["final_error_rate_ci"], 3)])
        b.append(R.table(head, rows))
    b.append(R.image(f"{prefix}gating_learning_curves.png", "gating: learning curves"))
    b.append(R.image(f"{prefix}gating_errors_per_seed.png", "gating: errors per seed"))
    b.append(R.bullets([
        f"Criterion: the first trial T at which the error rate over trials T-49..T is at most "
        f"{U.CRITERION_RATE} (at most 2 errors in 50); a seed that never gets there counts as "
        f"{sz['trials'] + 1}, so that mean is a lower bound.",
        "CIs: 95 % percentile bootstrap over seeds (scipy.stats.bootstrap, 2000 resamples, "
        "seeded); 'paired' CIs are of the "
        "per-seed differences (every condition runs the same seeds, i.e. the same starts).",
        "An error is a trial with at least one reflex; final error rate: the last 50 trials.",
        f"--full sizes: {SIZES['full']['seeds']} seeds x {SIZES['full']['trials']} trials, "
        f"scales {SIZES['full']['scales']}; --quick: {SIZES['quick']['seeds']} seeds x "
        f"{SIZES['quick']['trials']} trials, scale {SIZES['quick']['scales']}.",
    ]))
    return b
