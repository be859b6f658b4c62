"""`elegant-mj reproduce`: run the paper's three experiments and write REPORT.md/.html.

Sizes: `--quick` (default) is small, a smoke test of every claim; `--full` is sized to decide
each claim (below): the paper's 200 recorded trials per height over heights 0.2-1.4 u, 20
seeds for Experiment 1, and 10 seeds per scale for Experiment 3 trained for 600 trials with
snapshots after 150 and 300, so one run gives Experiment 3's verdicts at all three lengths.

Every unit of work (one learning run) of all three experiments is submitted at once, so one
pool or one Dask cluster serves the whole reproduction and no core idles between experiments;
then each experiment's analysis reads the saved runs.

Outputs in `--out`: `results.json` (every number the report states, and the claims),
`REPORT.md`, `REPORT.html`, one directory per experiment with its figures and runs, and
`timing.json` (wall time; kept apart so that a resumed run's results equal an uninterrupted
run's byte for byte).
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from elegant_mj.experiments.seed_replays import finish_extras, submit_replays

if TYPE_CHECKING:
    from elegant_mj.experiments import report as R
else:
    from elegant_mj.experiments.lazy import report as R

from elegant_mj.config import Config, save_toml
from elegant_mj.errors import ConfigError, ResumeError
from elegant_mj.files import write_text_atomic

QUICK: dict[str, dict[str, Any]] = {
    "quick_learning": {"seeds": 4, "trials": 120},
    # Four of the seven heights and 40 recorded trials: Experiment 2 was 69 % of the quick
    # run's physics (8.4 of 12.25 M steps) and is 4.1 M now, so that the whole quick run fits
    # its time budget (issue 13: 22 s warm on two cores); it still grades every claim, at
    # smoke-test power (>= 3 heights for the height-trend claim).
    "footstep_variance": {"seeds": 2, "trials": 100, "post_trials": 40,
                          "heights": [0.2, 0.6, 1.0, 1.4],
                          "baseline_trials": 40, "baseline_seeds": 1},
    "weights_size": {"seeds": 2, "trials": 120, "scales": [0.6, 1.1, 1.4], "snapshots": [60]},
}
FULL: dict[str, dict[str, Any]] = {
    # 20 seeds: one seed is a 5% step in a share of seeds, so that the claims about every run
    # ("no more mistakes after about 100 trials") can tell "a few seeds" from "many".
    "quick_learning": {"seeds": 20, "trials": 150},
    # The paper records (Exp. 2) and snapshots (Exp. 3) "after learning had converged" without
    # a trial count; 300 training trials leave room for our learning, whose last error in
    # Experiment 1 comes around trial 80-130, to converge before that.
    "footstep_variance": {"seeds": 5, "trials": 300, "post_trials": 200,
                          "heights": [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4],
                          "baseline_trials": 200, "baseline_seeds": 2},
    # 10 seeds per scale; 600 trials with snapshots after 150 and 300: the 1.1 and 1.4 verdicts
    # disagree with the paper, and the snapshots say whether that depends on training length.
    "weights_size": {"seeds": 10, "trials": 600, "scales": [0.6, 1.1, 1.4],
                     "snapshots": [150, 300]},
}
SIZES_ENV = "ELEGANT_MJ_REPRODUCE_SIZES"
"""JSON overrides of the sizes, e.g. '{"quick_learning": {"seeds": 2}}' (for tests and for
trying other sizes from the command line; they are recorded in results.json and the report)."""

EXP1_SCALE = 1.2
DIRS = {"quick_learning": "exp1_quick_learning", "footstep_variance": "exp2_footstep_variance",
        "weights_size": "exp3_weights_vs_size"}
_INT_KEYS = ("seeds", "trials", "post_trials", "baseline_trials", "baseline_seeds")


def resolve_sizes(full: bool, sizes: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """The preset's sizes, overridden by $ELEGANT_MJ_REPRODUCE_SIZES, then by `sizes`."""
    out = copy.deepcopy(FULL if full else QUICK)
    layers: list[dict[str, Any]] = []
    env = os.environ.get(SIZES_ENV)
    if env:
        try:
            layers.append(json.loads(env))
        except ValueError as exc:
            raise ConfigError(f"${SIZES_ENV} is not valid JSON: {exc}") from None
    if sizes:
        layers.append(sizes)
    for layer in layers:
        if not isinstance(layer, dict):
            raise ConfigError("sizes must map experiment names to dicts")
        for exp, values in layer.items():
            if exp not in out or not isinstance(values, dict):
                raise ConfigError(f"unknown experiment in sizes: {exp!r} "
                                  f"(choose from {', '.join(out)})")
            for k, v in values.items():
                if k not in out[exp]:
                    raise ConfigError(f"unknown size {exp}.{k} (choose from "
                                      f"{', '.join(out[exp])})")
                out[exp][k] = v
    for exp, values in out.items():
        for k in _INT_KEYS:
            if k in values and (not isinstance(values[k], int) or values[k] < 1):
                raise ConfigError(f"size {exp}.{k} must be a positive integer, got {values[k]!r}")
        snaps = values.get("snapshots", [])
        if not isinstance(snaps, list) or not all(isinstance(t, int) and t > 0 for t in snaps):
            raise ConfigError(f"size {exp}.snapshots must list positive trial counts, got "
                              f"{snaps!r}")
        for k in ("heights", "scales"):
            v = values.get(k, [0.2])
            if not (isinstance(v, list) and v and all(
                    isinstance(x, int | float) and not isinstance(x, bool) and 0.2 <= x <= 1.5
                    for x in v)):
                raise ConfigError(f"size {exp}.{k} must list numbers in [0.2, 1.5], got {v!r}")
    return out


SIZES_FILE = "sizes.json"
"""The sizes a reproduction was started with, so that `--resume` can refuse other ones."""


def check_resume(cfg: Config, out: Path, sizes: dict[str, Any]) -> None:
    """Refuse to resume `out` with another base configuration or other sizes (`--full` on a
    `--quick` run, other $ELEGANT_MJ_REPRODUCE_SIZES): its finished runs would be mixed with
    runs of another reproduction. The base `run.trials` is not compared: every experiment
    sets its own from the sizes."""
    from elegant_mj.sim.run_files import check_same_run

    check_same_run(cfg, out, done=None, what="reproduction")
    p = out / SIZES_FILE
    saved: Any = None
    if p.exists() and not p.is_file():
        raise ResumeError(f"cannot resume {out}: {p} is not a regular file")
    try:
        if p.is_file():
            saved = json.loads(p.read_text(encoding="utf-8"))
        elif (out / "results.json").is_file():  # a reproduction from before sizes.json
            saved = json.loads((out / "results.json").read_text(encoding="utf-8")).get("sizes")
    except (OSError, ValueError, AttributeError) as exc:
        raise ResumeError(f"cannot resume {out}: {p.name} is unreadable ({exc})") from None
    if saved is None or saved == sizes:
        return
    if not isinstance(saved, dict):
        raise ResumeError(f"cannot resume {out}: {p.name} does not hold sizes")
    diffs = [f"{exp}.{k} (saved {saved.get(exp, {}).get(k)!r}, given {v!r})"
             for exp, values in sizes.items() for k, v in values.items()
             if not isinstance(saved.get(exp), dict) or saved[exp].get(k) != v]
    raise ResumeError(f"cannot resume {out}: sizes {', '.join(diffs) or 'differ'} differ from "
                      f"its {p.name} (--quick/--full or ${SIZES_ENV}); nothing was written")


def _with(cfg: Config, trials: int, scale: float | None = None) -> Config:
    c = copy.deepcopy(cfg)
    c.run.trials = int(trials)
    if scale is not None:
        c.trial.scale = float(scale)
    return c


def reproduce(cfg: Config, out: Path, full: bool = False, workers: int | None = None,
              backend: str = "process", address: str | None = None,
              resume: bool = False, sizes: dict[str, dict[str, Any]] | None = None,
              progress: bool = True) -> dict[str, Any]:
    from elegant_mj.experiments import footstep_variance as E2
    from elegant_mj.experiments import quick_learning as E1
    from elegant_mj.experiments import weights_size as E3
    from elegant_mj.experiments.batch import run_units
    from elegant_mj.experiments.units import is_finished
    from tqdm import tqdm

    from elegant_mj.sim.calibration import calibrate
    from elegant_mj.sim.warm_up import prepare_loop

    t0 = time.perf_counter()
    sz = resolve_sizes(full, sizes)
    from elegant_mj.sim.run_files import check_tree, refuse_overwrite

    check_tree(out)
    if not resume:
        refuse_overwrite(out, "reproduction")
    if resume:
        check_resume(cfg, out, sz)
    out.mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")
    write_text_atomic(out / SIZES_FILE, json.dumps(sz, indent=2, sort_keys=True) + "\n")
    t_c = time.perf_counter()
    # The compiled loop, here, once: forked pool workers inherit it instead of each compiling
    # it again (seconds apiece), and the analysis' replays need it anyway.
    prepare_loop(cfg)
    t_warm = time.perf_counter() - t_c
    calibrate(cfg)  # once, before the workers; each unit carries it to its worker
    t_cal = time.perf_counter() - t_c - t_warm

    z1, z2, z3 = sz["quick_learning"], sz["footstep_variance"], sz["weights_size"]
    c1 = _with(cfg, z1["trials"], EXP1_SCALE)
    c2 = _with(cfg, z2["trials"])
    c3 = _with(cfg, z3["trials"])
    d1, d2, d3 = (out / DIRS[k] for k in ("quick_learning", "footstep_variance",
                                          "weights_size"))
    p2 = E2.plan(c2, d2, z2["seeds"], z2["heights"], z2["post_trials"], z2["baseline_trials"],
                 z2["baseline_seeds"])
    p3 = E3.plan(c3, d3, z3["seeds"], z3["scales"], z3.get("snapshots", []))
    specs = E1.seed_specs(c1, d1, z1["seeds"]) + E2.all_specs(p2) + E3.all_specs(p3)
    n_todo = sum(1 for u in specs if not (resume and is_finished(u)))
    # Longest runs first, so that the pool does not end waiting on one long straggler.
    by_cost = sorted(specs, key=lambda u: u["config"]["run"]["trials"] + u["post_trials"],
                     reverse=True)
    timings: list[dict[str, Any]] = []
    batch_start = time.time()
    prefetch = _Prefetch()
    run_units(by_cost, workers=workers, resume=resume, backend=backend, address=address,
              desc="reproduce: learning runs", progress=progress, timings=timings,
              on_started=prefetch.start)
    batch_end = time.time()
    prefetch.join()
    from elegant_mj.experiments.claims_weights import training_length

    t_units = time.perf_counter() - t0

    # Every unit is finished now: the experiments' own `run` only analyses (resume=True).
    steps = tqdm(total=4, desc="reproduce: analysis", unit="step", disable=not progress,
                 dynamic_ncols=True)
    try:
        for d, c in ((d2, c2), (d3, c3)):
            d.mkdir(parents=True, exist_ok=True)
            save_toml(c, d / "config.toml")
        # Experiments 2 and 3 (tables, bootstraps, figures) and then each seed's replays run
        # in two forked processes while this one draws Experiment 1's figures: seconds of
        # serial work that would otherwise leave the other core idle.
        with _analysis_pool(workers) as ex:
            f2 = ex.submit(E2.analyse, c2, d2, p2)
            f3 = ex.submit(E3.analyse, c3, d3, p3)
            replays = submit_replays(c1, d1, z1["seeds"], ex)
            s1 = E1.run(c1, d1, seeds=z1["seeds"], workers=workers, resume=True,
                        backend=backend, address=address, progress=False)
            s1["extra"] = finish_extras(c1, d1, z1["seeds"], replays)  # every seed's replays
            (d1 / "summary.json").write_text(json.dumps(s1, indent=2) + "\n")
            steps.update(1)
            s2 = f2.result()
            steps.update(1)
            s3 = f3.result()
            steps.update(1)
        results: dict[str, Any] = {
            "preset": "full" if full else "quick", "sizes": sz,
            "quick_learning": s1, "footstep_variance": s2, "weights_size": s3}
        claims = R.all_claims(results)
        results["claims"] = [c.to_dict() for c in claims]
        results["training_length"] = training_length(results)
        (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
        blocks = report_blocks(results, claims, (out / "config.toml").read_text())
        (out / "REPORT.md").write_text(R.to_markdown(blocks))
        (out / "REPORT.html").write_text(R.to_html(blocks, "elegant_mj reproduction report"))
        steps.update(1)
    finally:
        steps.close()
    wall = time.perf_counter() - t0
    (out / "timing.json").write_text(json.dumps(
        {"wall_s": round(wall, 2), "learning_runs_s": round(t_units, 2), "backend": backend,
         "workers": workers, "resumed": resume, "calibration_s": round(t_cal, 3),
         "warm_up_s": round(t_warm, 3), "batch_start": batch_start, "batch_end": batch_end,
         "units": timings}, indent=2) + "\n")
    if progress:
        print(f"reproduce: {len(specs)} learning runs ({n_todo} run now), {wall:.0f} s; "
              f"report in {out / 'REPORT.md'}")
    return results


class _Prefetch:
    """Imports `lazy.ANALYSIS` on a thread while the workers run, instead of serially after
    them. Started only once the pool's workers are forked (`run_units(on_started=...)`), so
    that no worker inherits a module half-imported."""

    def __init__(self) -> None:
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="prefetch", daemon=True)
        self._thread.start()

    @staticmethod
    def _run() -> None:
        from elegant_mj.experiments.lazy import ANALYSIS

        for module in ANALYSIS:
            with contextlib.suppress(Exception):  # the analysis imports it again, and reports
                module.load()

    def join(self) -> None:
        if self._thread is not None:
            self._thread.join()


class _Inline:
    """An executor that runs each call when submitted (`--workers 1`)."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Any, *args: Any) -> Any:
        from concurrent.futures import Future

        f: Future[Any] = Future()
        f.set_result(fn(*args))
        return f


def _analysis_pool(workers: int | None) -> Any:
    """Two forked processes for the analyses and replays, or inline ones with `--workers 1`."""
    if workers == 1 or (os.cpu_count() or 1) < 2:
        return _Inline()
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from elegant_mj.experiments.lifeline import die_with_parent

    return ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("fork"),
                               initializer=die_with_parent, initargs=(os.getpid(),))


def _pm(m: float | None, e: float | None) -> str:
    if m is None:
        return "n/a"
    return f"{m:.3f}" if e is None else f"{m:.3f} ± {e:.3f}"


def report_blocks(results: dict[str, Any], claims: list[R.Claim],
                  config_toml: str) -> list[R.Block]:
    s1, s2, s3 = (results[k] for k in ("quick_learning", "footstep_variance", "weights_size"))
    sz = results["sizes"]
    verdicts = [c.verdict for c in claims]
    counts = R.tally(verdicts, sum(c.fragile for c in claims))
    e1, e2, e3 = DIRS["quick_learning"], DIRS["footstep_variance"], DIRS["weights_size"]
    lengths = results.get("training_length", [])
    b: list[R.Block] = [
        R.heading("elegant_mj reproduction report", 1),
        R.para(f"Lewis & Simó (1999), *Elegant Stepping*, reproduced on a physical MuJoCo leg. "
               f"Preset: **{results['preset']}**. Every number and verdict below is computed "
               f"from the runs in this directory (`results.json`)."),
        R.heading("Claims table"),
        R.para(f"Each claim of the paper's §4.1-4.3, how we test it, what we measured, and "
               f"whether it holds: **{counts}**. The criteria are our reading of the paper's "
               f"words and are graded on seeds: a claim about every run (\"no more mistakes\", "
               f"\"no perfect solution\") is contradicted by each seed that breaks it, a claim "
               f"about typical behaviour needs most seeds. Intervals are 95% percentile-"
               f"bootstrap CIs over seeds (scipy.stats.bootstrap, 2000 resamples). The last "
               f"column says whether the verdict survives every value of each threshold's "
               f"range (tables below); \"fragile\" names the values at which it changes."),
        R.claims_table(claims),
        R.heading("Summary"),
        R.para(f"The claims table in short ({counts}); the README quotes it."),
        R.summary_table(claims),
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
        R.table(["experiment", "sizes"],
                [[k, ", ".join(f"{kk} = {vv}" for kk, vv in v.items())] for k, v in sz.items()]),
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
