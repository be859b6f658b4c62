"""The blocks of the reproduction's REPORT.md/.html, built from its results.json."""

from __future__ import annotations

from typing import Any

from elegant_mj.experiments import report as R
from elegant_mj.experiments import report_columns as RC
from elegant_mj.experiments.reproduce_sizes import DIRS
from elegant_mj.sim.world import ON_WORLD


def _pm(m: float | None, e: float | None) -> str:
    if m is None:
        return "n/a"
    return f"{m:.3f}" if e is None else f"{m:.3f} ± {e:.3f}"


def report_blocks(results: dict[str, Any], claims: list[R.Claim],
                  config_toml: str) -> list[R.Block]:
    s1, s2, s3 = (results[k] for k in ("quick_learning", "footstep_variance", "weights_size"))
    paper = R.paper_claims(claims)
    counts = R.tally([c.verdict for c in paper], sum(c.fragile for c in paper))
    e1, e2, e3 = DIRS["quick_learning"], DIRS["footstep_variance"], DIRS["weights_size"]
    lengths = results.get("training_length", [])
    b: list[R.Block] = [
        R.heading("elegant_mj reproduction report", 1),
        R.para(f"Lewis & Simó (1999), *Elegant Stepping*, reproduced "
               f"{ON_WORLD[results.get('world', 'physical')]}{RC.beside(results)}. Preset: "
               f"**{results['preset']}**. Every number and verdict below is computed from the "
               f"runs in this directory (`results.json`)."),
        R.heading("Claims table"),
        R.para(f"Each claim of the paper's §4.1-4.3, how we test it, what we measured, and "
               f"whether it holds: **{counts}**. The criteria are our reading of the paper's "
               f"words and are graded on seeds, by the claim's kind: a *universal* claim (\"no "
               f"perfect solution\") is contradicted by each seed that breaks it; a *typical* "
               f"one (\"a typical encounter\") needs most seeds; an *instance* claim, about "
               f"the single run a figure shows (Figs 3, 5 and 7), needs a share of the seeds "
               f"that can show it, and its criterion says how those seeds were chosen. "
               f"Intervals are 95% percentile-bootstrap CIs over seeds (scipy.stats.bootstrap, "
               f"2000 resamples); a verdict that rests on one (the size trend) is corrected "
               f"for the number of such verdicts among the paper's claims (Holm's step-down, "
               f"family-wise 0.05). The last column says whether the verdict survives every "
               f"value of each threshold's range (tables below); \"fragile\" names the "
               f"values at which it changes."),
        R.claims_table(claims),
        R.heading("Checks of the set-up"),
        R.para("Rows that are not claims of the paper, graded the same way and not counted in "
               "the tally: a premise of its protocol (§4.2's recording after convergence), a "
               "check of this project's set-up (MODEL.md §6's unadapted SD) and an "
               "implication the paper does not state."),
        R.setup_table(claims),
        *RC.summary_blocks(results, claims, counts),
        R.heading("Thresholds"),
        R.para("Every free constant a verdict compares with, its default and the range tried "
               "(one constant at a time, the others at their defaults)."),
        R.thresholds_table(),
        R.heading("Sensitivity"),
        R.sensitivity_table(claims),
        R.heading("Experiment 3 against training length"),
        R.para("The same weights-vs-size claims graded on the weights after each number of "
               "trials of the same runs (snapshots kept during one run per seed, not separate "
               "runs), errors counted up to that trial."
               if len(lengths) > 1 else
               "This run kept no earlier snapshot: only the final weights are graded."),
        R.training_length_table(lengths),
        R.heading("Sizes"),
        RC.sizes_table(results),
        R.heading("Experiment 1: quick learning (§4.1)"),
        R.para(f"Scale {s1['scale']}, start 6-7 S, {s1['seeds']} seeds x {s1['trials']} "
               f"trials, learning on throughout."),
        R.bullets([
            f"last-error trial per seed: {s1['last_error_trial']} "
            f"(median {s1['median_last_error_trial']})",
            f"errors per seed: {s1['errors_per_seed']}; timeouts {s1['timeouts_total']}, "
            f"failed {s1['failed_total']}",
            f"error rate: first 20 trials {s1['error_rate_first_20']:.2f}, last 50 trials "
            f"{s1['error_rate_last_50']:.2f}; seeds error-free in their last 50: "
            f"{s1['seeds_without_errors_in_last_50']} of {s1['seeds']}",
            f"nominal stride S = {s1['stride_length_m'] * 1000:.1f} mm"]),
        R.image(f"{e1}/fig3_trajectories.png", "Fig. 3"),
        R.image(f"{e1}/fig4_burst_modulation.png", "Fig. 4"),
        R.image(f"{e1}/fig5_errors.png", "Fig. 5"),
        R.heading("Experiment 2: footstep variance (§4.2)"),
        R.para(f"Per height, {s2['seeds']} seeds each trained for {s2['trials']} trials, then "
               f"{s2['post_trials']} more trials recorded with learning off (frozen weights). "
               f"Footfalls before the obstacle quantised to {s2['quantum']} S, then binned; "
               f"sample SD per bin and seed, mean ± SD over seeds. Baseline: the unadapted "
               f"gait (learning rate 0, w = 0), {s2['baseline']['seeds']} seed(s) x "
               f"{s2['baseline']['trials']} trials per height."),
        _exp2_table(s2),
        R.image(f"{e2}/fig6_footstep_sd_surface.png", "Fig. 6"),
        R.image(f"{e2}/fig6_footstep_sd_lines.png", "Fig. 6, lines"),
        R.heading("Experiment 3: weights against obstacle size (§4.3)"),
        R.para(f"{s3['seeds']} seeds x {s3['trials']} trials per scale; the weights after the "
               f"last trial. Near zero: |w| < {s3['criterion']['zero_w']} (unit-norm weights); "
               f"windows: cells {s3['criterion']['centres']} ± "
               f"{s3['criterion']['half_window']}; broad area: >= "
               f"{s3['criterion']['broad_run']} consecutive near-zero cells in a window."),
        R.table(["scale", "broad areas (of 3)", "near-zero cells in windows",
                 "near-zero share inside - outside", "errors in last 50 (per seed)",
                 "last-error trial (per seed)"],
                [[f"{ps['scale']}", f"{ps['median_broad_areas']:.1f}",
                  f"{ps['median_near_zero_in_windows']:.1f}",
                  f"{ps['median_concentration']:.2f}", str(ps["errors_last_50"]),
                  str(ps["last_error_trial"])] for ps in s3["per_scale"]]),
        R.image(f"{e3}/fig7_weights_vs_size.png", "Fig. 7"),
        R.heading("Method notes"),
        R.bullets([
            "A unit of work is one whole learning run (experiment, height or scale, seed); "
            "all units of the three experiments run as one batch, then each experiment is "
            "analysed from the saved runs. `--resume` skips finished units and gives this "
            "same report.",
            "Experiment 1's figures draw seed 0: Fig. 3 from the start of its first trial, "
            "Fig. 4 from four starts across 6-7 S. Their claims are graded on every seed, each "
            "replayed the same way with its own learned weights (learning off).",
            "Experiment 2 records with learning off, so the recorded gait is the trained one "
            "and not a moving target; the premise row of the claims table says whether "
            "training had converged. Footfalls are quantised to 0.1 S before binning, as the "
            "paper measured them; the baseline is the same protocol with the learning rate "
            "at 0 (w = 0).",
            "Experiment 3's weights are those after the last training trial; earlier "
            "snapshots (weights-at-NNNN.npy in each run) give the training-length table. The "
            "zero-area criterion (thresholds above) is ours: the paper names the areas but no "
            "test.",
            "Verdicts: yes / partly / no against the stated criterion; n/a where the data "
            "cannot decide (e.g. a run shorter than the trial count the claim names). A claim "
            "about every run is judged seed by seed (one contradicting seed is evidence "
            "against it), never on a median. Sensitivity varies one threshold at a time over "
            "its stated range, the others at their defaults; a verdict that changes anywhere "
            "in a range is fragile.",
        ]),
        R.heading("Configuration"),
        R.para("The base configuration; each experiment sets `trial.scale`, `run.trials` and "
               "`run.seed` per run (its directory's `config.toml`, and each run's own)."),
        R.code(config_toml, "toml"),
    ]
    return b


def _exp2_table(s2: dict[str, Any]) -> R.Block:
    header = (["height (u)"] + [f"SD ({lo},{hi}] S" for lo, hi in s2["bins"]]
              + ["unadapted SD (0,1] S", "errors in last 50 training trials (per seed)",
                 "error rate while recording"])
    rows = []
    for i, h in enumerate(s2["heights"]):
        sds = [_pm(m, e) for m, e in zip(s2["sd"][i], s2["sd_spread"][i], strict=True)]
        rows.append([f"{h:.1f}", *sds, _pm(s2["baseline"]["sd"][i][0], None),
                     str(s2["training_errors_last_50"][i]), f"{s2['post_error_rate'][i]:.3f}"])
    return R.table(header, rows)
