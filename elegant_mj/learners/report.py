"""The comparison's summary (bootstrap CIs over seeds), its figure and REPORT.md."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.files import save_figure, write_text_atomic
from elegant_mj.learners.criterion import window_rates
from elegant_mj.learners.tuning import search_table

COLOURS = {"bln": "tab:blue", "cmaes": "tab:orange", "es": "tab:red", "ppo": "tab:green",
           "ppo_bl": "tab:purple"}
LABELS = {"bln": "BLN rule (signed pp/pe)", "cmaes": "CMA-ES on the 40 weights",
          "es": "ES on the 40 weights (scalar return)", "ppo": "PPO, Stepping-v0 (raw Lift)",
          "ppo_bl": "PPO, SteppingBL-v0 (Delta bl)"}


def ci(values: Sequence[float], seed: int = 0) -> tuple[float, float] | None:
    """95 % bootstrap CI of the median over seeds (scipy, percentile method); None for fewer
    than 2 values or no spread."""
    from scipy.stats import bootstrap

    x = np.asarray(values, dtype=float)
    if x.size < 2 or np.all(x == x[0]):
        return None if x.size < 2 else (float(x[0]), float(x[0]))
    res = bootstrap((x,), np.median, confidence_level=0.95, n_resamples=9999,
                    method="percentile", rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _to_criterion(runs: list[dict[str, Any]], key: str, budget: int) -> dict[str, Any]:
    reached = [r[key] for r in runs if r["trials"] is not None]
    out: dict[str, Any] = {"reached": len(reached), "seeds": len(runs)}
    if len(reached) < len(runs):
        out["text"] = f"not reached within {budget} trials ({len(reached)} of {len(runs)} seeds)"
        return out
    med = float(np.median(reached))
    interval = ci(reached)
    out.update(median=med, ci95=interval, values=reached)
    out["text"] = f"{med:,.0f}" + ("" if interval is None else
                                   f" [{interval[0]:,.0f}, {interval[1]:,.0f}]")
    return out


def summarise(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per learner: trials and physics steps to the criterion (median, 95 % CI, or
    not reached), errors on the way, wall time."""
    rows = []
    for learner in dict.fromkeys(r["learner"] for r in results):
        runs = [r for r in results if r["learner"] == learner]
        budget = runs[0]["budget_trials"]
        err = [r["errors_on_the_way"] for r in runs]
        rows.append({
            "learner": learner, "seeds": len(runs), "budget_trials": budget,
            "overrides": runs[0].get("overrides", []),
            "trials_to_criterion": _to_criterion(runs, "trials", budget),
            "physics_steps_to_criterion": _to_criterion(runs, "physics_steps_to_criterion",
                                                        budget),
            "errors_on_the_way_median": float(np.median(err)),
            "errors_on_the_way_range": [int(min(err)), int(max(err))],
            "final_error_rate_median": float(np.median(
                [np.mean(r["errors"][-50:]) for r in runs])),
            "eval_trials": len(runs[0].get("eval", {}).get("errors", [])),
            "eval_error_rate_median": float(np.median(
                [np.mean(r["eval"]["errors"]) if r.get("eval", {}).get("errors") else np.nan
                 for r in runs])),
            "physics_steps_total": int(sum(sum(r["physics_steps"]) for r in runs)),
            "wall_s_total": round(sum(r["wall_s"] for r in runs), 1),
            "cpu_s_total": round(sum(r.get("cpu_s", 0.0) for r in runs), 1),
        })
    return rows


def write_figure(results: Sequence[dict[str, Any]], cfg: Config, path: Path) -> None:
    """Windowed error rate against trials: per learner the median over seeds and the band
    from the lowest to the highest seed."""
    from elegant_mj.experiments.figures import pyplot

    plt = pyplot()
    window = cfg.compare.window
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for learner in dict.fromkeys(r["learner"] for r in results):
        curves = [window_rates(r["errors"], window) for r in results if r["learner"] == learner]
        n = min(len(c) for c in curves)
        if n == 0:
            continue
        m = np.stack([c[:n] for c in curves])
        x = np.arange(window, window + n)
        colour = COLOURS.get(learner, "k")
        ax.plot(x, np.median(m, axis=0), color=colour, lw=1.5,
                label=f"{LABELS.get(learner, learner)} (n={len(curves)})")
        if len(curves) > 1:
            ax.fill_between(x, m.min(axis=0), m.max(axis=0), color=colour, alpha=0.15, lw=0)
    ax.axhline(cfg.compare.max_error_rate, color="k", ls="--", lw=0.8,
               label=f"criterion {cfg.compare.max_error_rate:g}")
    ax.set_xscale("log")
    ax.set_xlabel("trial (episode), log scale")
    ax.set_ylabel(f"error rate over the last {window} trials")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"Sample efficiency at scale {cfg.trial.scale:g}: median over seeds, "
                 "band = lowest to highest seed", fontsize=10)
    ax.legend(fontsize=8, loc="center left")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def report_text(run: dict[str, Any], cfg: Config, figure: str) -> str:
    c = cfg.compare
    rows = summarise(run["results"])
    lines = [
        f"Obstacle scale {cfg.trial.scale:g}, trials time out after "
        f"{cfg.trial.timeout_cycles} cycles. A trial is an error if the leg touched the "
        "obstacle or did not end cleared. Criterion: the error rate over a "
        f"{c.window}-trial window is at most {c.max_error_rate:g} and stays there to the end "
        "of the run. The final policy runs frozen, after the budget, from starts of seed "
        "99999 that no learner trains on. Medians over seeds with 95 % bootstrap CIs "
        "(percentile, 9,999 resamples); a learner with any seed that did not reach the "
        "criterion is reported as not reached. Environment steps are physics steps (0.002 s).",
        "",
        "| learner | seeds | trials to criterion | env steps to criterion | errors on the "
        "way, median (range) | error rate, last 50 trials | final policy's error rate on "
        f"{c.eval_trials} held-out starts | wall s / CPU s (all seeds) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lo, hi = r["errors_on_the_way_range"]
        lines.append(
            f"| {LABELS.get(r['learner'], r['learner'])} | {r['seeds']} | "
            f"{r['trials_to_criterion']['text']} | "
            f"{r['physics_steps_to_criterion']['text']} | "
            f"{r['errors_on_the_way_median']:.0f} ({lo}-{hi}) | "
            f"{r['final_error_rate_median']:.2f} | {r['eval_error_rate_median']:.2f} | "
            f"{r['wall_s_total']:.0f} / {r['cpu_s_total']:.0f} |")
    table = search_table(run["tuning"])
    if table:
        lines += ["", "Hyperparameter search (tuning seeds "
                  f"{', '.join(map(str, run['settings']['tune_seeds']))}, disjoint from the "
                  f"reported ones; {run['settings']['tune_budget']} trials per run; score = "
                  "mean error rate over the run):", "",
                  "| learner | configuration | score | trials | env steps | wall s | chosen |",
                  "|---|---|---|---|---|---|---|"]
        for t in table:
            lines.append(f"| {t['learner']} | {' '.join(t['overrides'])} | {t['score']:.3f} | "
                         f"{t['trials']} | {t['physics_steps']:,} | {t['wall_s']:.0f} | "
                         f"{'yes' if t['chosen'] else ''} |")
        lines += ["", f"Search budget: {sum(t['trials'] for t in table):,} trials, "
                  f"{sum(t['physics_steps'] for t in table):,} env steps, "
                  f"{sum(t['wall_s'] for t in table):,.0f} s of worker time."]
    lines += ["", f"![sample-efficiency curves]({figure})", ""]
    return "\n".join(lines)


def write_report(run: dict[str, Any], cfg: Config, out: Path) -> Path:
    write_figure(run["results"], cfg, out / "curves.png")
    # Wall times differ from run to run: they go to timing.json, so that results.json is
    # reproduced byte for byte by the same command.
    rows = summarise(run["results"])
    search = search_table(run["tuning"])
    timing = {"runs": {f"{r['learner']}-seed{r['seed']}": {"wall_s": r["wall_s"],
                                                            "cpu_s": r.get("cpu_s")}
                       for r in run["results"]},
              "search": {f"{t['learner']}-c{t['config']}": t["wall_s"] for t in search}}
    write_text_atomic(out / "timing.json", json.dumps(timing, indent=1) + "\n")
    summary = {"settings": run["settings"], "chosen": run["chosen"],
               "summary": [{k: v for k, v in r.items() if k not in ("wall_s_total", "cpu_s_total")}
                           for r in rows],
               "search": [{k: v for k, v in t.items() if k != "wall_s"} for t in search],
               "runs": [{k: v for k, v in r.items() if k not in ("path", "wall_s", "cpu_s")}
                        for r in run["results"]]}
    write_text_atomic(out / "results.json", json.dumps(summary, indent=1) + "\n")
    path = out / "REPORT.md"
    write_text_atomic(path, "# Comparison of learners\n\n" + report_text(run, cfg, "curves.png"))
    return path
