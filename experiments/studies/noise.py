"""Study 3 (Exp 6): learning with noisy vision.

The paper's vision is a perfect range. Here every reading is d' = (1 + b) d + sigma S xi with
probability 1 - p, and "nothing in sight" with probability p (MODEL.md §7; draws from (seed,
trial)). One factor at a time from the clean reading: Gaussian sigma in {0.05, 0.1, 0.2, 0.4}
S, dropout p in {0.1, 0.3}, bias b = -10 % and +10 %. Measures: learning speed and final error
rate while learning, and after training the footstep SD near the obstacle (Fig. 6's measure:
footfalls quantised to 0.1 S, SD per 1 S bin) over trials with learning off, under the same
noise.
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
from elegant_mj.experiments import footstep_variance as E2
from elegant_mj.experiments import report as R
from elegant_mj.experiments.studies import common as U
from elegant_mj.experiments.units import Unit
from elegant_mj.files import save_figure

CONDITIONS: dict[str, dict[str, Any]] = {
    "clean": {},
    "sigma0.05": {"controller.range_noise": 0.05},
    "sigma0.1": {"controller.range_noise": 0.1},
    "sigma0.2": {"controller.range_noise": 0.2},
    "sigma0.4": {"controller.range_noise": 0.4},
    "dropout0.1": {"controller.range_dropout": 0.1},
    "dropout0.3": {"controller.range_dropout": 0.3},
    "bias-0.1": {"controller.range_bias": -0.1},
    "bias+0.1": {"controller.range_bias": 0.1},
}
SIGMAS = [("clean", 0.0), ("sigma0.05", 0.05), ("sigma0.1", 0.1), ("sigma0.2", 0.2),
          ("sigma0.4", 0.4)]


@dataclass(frozen=True)
class Sizes:
    seeds: int = param(2, unit="seeds", range=U.SEEDS)
    trials: int = param(100, unit="trials", range=COUNT)
    post_trials: int = param(40, unit="trials", range=COUNT)
    scale: float = param(1.2, range=SCALE)


PRESETS = {"quick": Sizes(), "full": Sizes(seeds=10, trials=300, post_trials=200)}
SIZES = {k: asdict(v) for k, v in PRESETS.items()}


def _name(cond: str, seed: int) -> str:
    return f"{cond}-seed-{seed:03d}"


def plan(cfg: Config, out: Path, sz: dict[str, Any]) -> list[Unit]:
    specs = []
    for cond, changes in CONDITIONS.items():
        for s in range(sz["seeds"]):
            # The frozen phase runs under the same noise (its own seed, unseen in training).
            specs.append(U.study_spec(
                cfg, out / "runs", _name(cond, s),
                {**changes, "trial.scale": float(sz["scale"]), "run.seed": s,
                 "run.trials": sz["trials"]},
                post_trials=sz["post_trials"], post_changes=changes))
    return specs


def analyse(cfg: Config, out: Path, sz: dict[str, Any]) -> dict[str, Any]:
    per: dict[str, Any] = {}
    trials = sz["trials"]
    for cond in CONDITIONS:
        dirs = [out / "runs" / _name(cond, s) for s in range(sz["seeds"])]
        err = U.error_matrix(dirs, trials)
        m = U.seed_measures(err)
        sd_bins, post_err = [], []
        for d in dirs:
            recs = U.records(d / "post.jsonl")
            sds, _counts = E2.bin_sds([f for r in recs for f in r["footfalls"]])
            sd_bins.append(sds)
            post_err.append(float(np.mean([r["error"] for r in recs])) if recs else float("nan"))
        sd = np.array(sd_bins)
        per[cond] = {
            **m,
            "trials_to_criterion_ci": U.censored_ci(m["trials_to_criterion"], trials),
            "errors_ci": U.ci95(m["errors"]),
            "errors_minus_clean": None,
            "final_error_rate_ci": U.ci95(m["final_error_rate"]),
            "footstep_sd": sd.tolist(),
            "footstep_sd_ci": [U.ci95(sd[:, i]) for i in range(sd.shape[1])],
            "frozen_error_rate": post_err,
            "frozen_error_rate_ci": U.ci95(post_err),
            "curve": U.curve_ci(err),
        }
    for cond in CONDITIONS:
        per[cond]["errors_minus_clean"] = U.ci95(per[cond]["errors"], per["clean"]["errors"])
        per[cond]["sd01_minus_clean"] = U.ci95(
            np.array(per[cond]["footstep_sd"])[:, 0], np.array(per["clean"]["footstep_sd"])[:, 0])
    results = {"study": "noise", "sizes": sz, "bins": [list(b) for b in E2.BINS],
               "per_condition": per, "uniform_sd": float(E2.UNIFORM_SD)}
    results["findings"] = findings(per)
    _fig(per, sz, out / "noise_vs_sigma.png")
    _fig_curves(per, sz, out / "noise_learning_curves.png")
    return results


def findings(per: dict[str, Any]) -> dict[str, Any]:
    """Where learning first suffers: the smallest sigma whose paired CI of extra errors (vs
    clean) lies above 0, and the same for the near-obstacle footstep SD."""
    worse_err = [c for c, _ in SIGMAS[1:] if (per[c]["errors_minus_clean"]["lo"] or 0) > 0]
    worse_sd = [c for c, _ in SIGMAS[1:] if (per[c]["sd01_minus_clean"]["lo"] or 0) > 0]
    other = {c: {"more_errors": (per[c]["errors_minus_clean"]["lo"] or 0) > 0,
                 "fewer_errors": (per[c]["errors_minus_clean"]["hi"] or 0) < 0}
             for c in CONDITIONS if not c.startswith("sigma") and c != "clean"}
    return {"sigma_with_more_errors": worse_err, "sigma_with_higher_sd_near": worse_sd,
            "other": other}


def _fig(per: dict[str, Any], sz: dict[str, Any], path: Path) -> None:
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    xs = [s for _, s in SIGMAS]
    for key, lab, ax in (("errors_ci", "errors while learning (per seed)", a1),):
        cis = [per[c][key] for c, _ in SIGMAS]
        ax.errorbar(xs, [c["mean"] for c in cis],
                    yerr=[[c["mean"] - c["lo"] for c in cis], [c["hi"] - c["mean"] for c in cis]],
                    marker="o", capsize=3)
        ax.set_xlabel("range noise sigma (S)")
        ax.set_ylabel(lab)
    for i, (lo, hi) in enumerate(E2.BINS):
        cis = [per[c]["footstep_sd_ci"][i] for c, _ in SIGMAS]
        ok = [c["mean"] is not None for c in cis]
        a2.errorbar(np.array(xs)[ok], [c["mean"] for c, k in zip(cis, ok, strict=True) if k],
                    yerr=[[c["mean"] - c["lo"] for c, k in zip(cis, ok, strict=True) if k],
                          [c["hi"] - c["mean"] for c, k in zip(cis, ok, strict=True) if k]],
                    marker="o", capsize=3, label=f"({lo},{hi}] S")
    a2.axhline(E2.UNIFORM_SD, color="0.5", ls=":", label="unadapted 1/sqrt(12)")
    a2.set_xlabel("range noise sigma (S)")
    a2.set_ylabel("footstep SD (S), learning off")
    a2.legend(fontsize=7)
    fig.suptitle(f"Noisy vision: mean and 95 % CI over {sz['seeds']} seeds", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def _fig_curves(per: dict[str, Any], sz: dict[str, Any], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4))
    x = np.arange(1, sz["trials"] + 1)
    for i, cond in enumerate(CONDITIONS):
        c = per[cond]["curve"]
        ax.plot(x, c["mean"], color=f"C{i}", lw=1.2, label=cond)
        ax.fill_between(x, c["lo"], c["hi"], color=f"C{i}", alpha=0.08)
    ax.set_xlabel("trial")
    ax.set_ylabel("error rate (10-trial window)")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7, ncol=3)
    ax.set_title(f"Learning under vision faults, mean and 95 % CI over {sz['seeds']} seeds",
                 fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def blocks(res: dict[str, Any], prefix: str = "", level: int = 2) -> list[R.Block]:
    sz = res["sizes"]
    per = res["per_condition"]
    f = res["findings"]
    b: list[R.Block] = [R.heading("Noisy vision (Exp 6)", level)]
    first = f["sigma_with_more_errors"][0] if f["sigma_with_more_errors"] else None
    first_sd = f["sigma_with_higher_sd_near"][0] if f["sigma_with_higher_sd_near"] else None
    b.append(R.para(
        f"Scale {sz['scale']}, {sz['seeds']} seeds x {sz['trials']} learning trials per "
        f"condition, then {sz['post_trials']} trials with learning off under the same noise. "
        f"Gaussian noise first makes learning significantly worse (paired 95 % CI of extra "
        f"errors above 0) at "
        f"{'sigma = ' + first[5:] + ' S' if first else 'none of the tested sigmas'}; the "
        f"footstep SD just before the obstacle, (0,1] S, rises significantly at "
        f"{'sigma = ' + first_sd[5:] + ' S' if first_sd else 'none of them'}."))
    head = ["condition", "trials to criterion", "never", "errors per seed",
            "errors - clean (paired)", "final error rate", "error rate, learning off"] + [
        f"SD ({lo},{hi}] S" for lo, hi in res["bins"]]
    rows = []
    for cond, q in per.items():
        t = q["trials_to_criterion_ci"]
        rows.append([cond, U.fmt_ci(t, 1), f"{t['not_reached']} of {sz['seeds']}",
                     U.fmt_ci(q["errors_ci"], 1), U.fmt_ci(q["errors_minus_clean"], 1),
                     U.fmt_ci(q["final_error_rate_ci"], 3),
                     U.fmt_ci(q["frozen_error_rate_ci"], 3)]
                    + [U.fmt_ci(c, 3) for c in q["footstep_sd_ci"]])
    b.append(R.table(head, rows))
    b.append(R.image(f"{prefix}noise_vs_sigma.png", "noise: errors and footstep SD vs sigma"))
    b.append(R.image(f"{prefix}noise_learning_curves.png", "noise: learning curves"))
    b.append(R.bullets([
        "Noise is drawn per reading (every 2 ms physics step) from (seed, trial); STM "
        "(tau = 1 s) averages it, the lift reflex's single look at burst onset does not.",
        f"Footstep SD: Fig. 6's measure (footfalls before the obstacle quantised to 0.1 S, "
        f"sample SD per bin per seed); an unadapted gait gives about {res['uniform_sd']:.2f} S.",
        f"--full sizes: {SIZES['full']['seeds']} seeds x {SIZES['full']['trials']} trials + "
        f"{SIZES['full']['post_trials']} frozen; --quick: {SIZES['quick']['seeds']} x "
        f"{SIZES['quick']['trials']} + {SIZES['quick']['post_trials']}.",
    ]))
    return b
