"""`elegant-mj reproduce`: run the paper's three experiments and write REPORT.md/.html.

Sizes: `--quick` (default) is small, a smoke test of every claim; `--full` is sized to decide
each claim (below): the paper's 200 recorded trials per height over heights 0.2-1.4 u, 20
seeds for Experiment 1, and 10 seeds per scale for Experiment 3 trained for 600 trials with
snapshots after 150 and 300, so one run gives Experiment 3's verdicts at all three lengths.

Every unit of work (one learning run) of all three experiments is submitted at once, so one
pool or one Dask cluster serves the whole reproduction and no core idles between experiments;
then each experiment's analysis reads the saved runs.

A physical reproduction first runs the same experiments, at the same sizes, in the paper's
own kinematic world with the paper's constants, with them at this configuration's learning
speed, and with this configuration (experiments/columns.py), each a whole reproduction in its
own subdirectory, and grades every claim in all four columns with the same functions
(experiments/attribution.py).

Outputs in `--out`: `results.json` (every number the report states, the claims, and the
columns), `REPORT.md`, `REPORT.html`, one directory per experiment with its figures and runs,
one per kinematic column, and `timing.json` (wall time; kept apart so that a resumed run's
results equal an uninterrupted run's byte for byte).
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from elegant_mj.config import Config, save_toml
from elegant_mj.experiments.analysis_pool import analysis_pool
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.reproduce_sizes import (
    DIRS,
    EXP1_SCALE,
    FULL,
    QUICK,
    SIZES_ENV,
    SIZES_FILE,
    check_resume,
    resolve_sizes,
)
from elegant_mj.experiments.seed_replays import finish_extras, submit_replays
from elegant_mj.experiments.units import Unit, by_cost
from elegant_mj.files import write_text_atomic

__all__ = ["FULL", "QUICK", "SIZES_ENV", "WorldPlan", "by_cost", "check_resume", "grade_world",
           "plan_world", "reproduce", "resolve_sizes"]


def _with(cfg: Config, trials: int, scale: float | None = None) -> Config:
    c = copy.deepcopy(cfg)
    c.run.trials = int(trials)
    if scale is not None:
        c.trial.scale = float(scale)
    return c


def reproduce(cfg: Config, out: Path, full: bool = False, backend: Backend = Backend(),
              sizes: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    from elegant_mj.experiments import columns as C
    from elegant_mj.sim.run_files import check_tree, refuse_overwrite
    from elegant_mj.sim.world import prepare_loops

    t0 = time.perf_counter()
    sz = resolve_sizes(full, sizes)
    check_tree(out)
    resume = backend.resume
    if not resume:
        refuse_overwrite(out, "reproduction")
    worlds = C.world_columns(cfg)
    if resume:
        check_resume(cfg, out, sz)
        for key, c in worlds:
            if (out / C.DIRS[key]).exists():
                check_resume(c, out / C.DIRS[key], sz)
    worlds.append(("physical", cfg))
    dirs = {key: out / C.DIRS[key] for key, _ in worlds[:-1]} | {"physical": out}
    loops_s = prepare_loops([c for _, c in worlds])  # both worlds' compiles at once
    plans = [(key, plan_world(c, dirs[key], sz)) for key, c in worlds]
    batch = _batch([p for _, p in plans], backend)
    graded, analysis = {}, {}
    for key, plan in plans:
        t = time.perf_counter()
        graded[key], _ = grade_world(plan, full=full, backend=backend, label=key)
        analysis[key] = round(time.perf_counter() - t, 2)
        if key != "physical":  # a kinematic column: a whole reproduction of its own
            _write(graded[key], plan.out)
            _write_timing(plan, batch, analysis[key])
    results = graded["physical"]
    if len(worlds) > 1:
        results.update(C.combine(results, cfg, [(k, c, graded[k]) for k, c in worlds[:-1]]))
    _write(results, out)
    wall = time.perf_counter() - t0
    write_text_atomic(out / "timing.json", json.dumps(
        {**batch, "wall_s": round(wall, 2), "analysis_s": analysis,
         "calibration_s": round(sum(p.calibration_s for _, p in plans), 3),
         "warm_up_s": round(loops_s + sum(p.warm_up_s for _, p in plans), 3)}, indent=2)
        + "\n")
    if backend.progress:
        print(f"reproduce: {batch['runs']} learning runs ({batch['run_now']} run now) in "
              f"{len(worlds)} world(s), {wall:.0f} s; report in {out / 'REPORT.md'}")
    return results


def _write(results: dict[str, Any], out: Path) -> None:
    """results.json and the report rendered from it."""
    from elegant_mj.experiments import report as R
    from elegant_mj.experiments.reproduce_report import report_blocks

    claims = [R.Claim(**c) for c in results["claims"]]
    write_text_atomic(out / "results.json", json.dumps(results, indent=2) + "\n")
    blocks = report_blocks(results, claims, (out / "config.toml").read_text())
    write_text_atomic(out / "REPORT.md", R.to_markdown(blocks))
    write_text_atomic(out / "REPORT.html", R.to_html(blocks, "elegant_mj reproduction report"))


def _batch(plans: list[WorldPlan], backend: Backend) -> dict[str, Any]:
    """Every learning run of every world's plan in one batch (one pool, the longest first,
    the kinematic world's short runs filling the last gaps); the batch's timing."""
    from elegant_mj.experiments.batch import run_units
    from elegant_mj.experiments.units import is_finished

    specs = [s for p in plans for s in p.specs]
    n_todo = sum(1 for u in specs if not (backend.resume and is_finished(u)))
    timings: list[dict[str, Any]] = []
    batch_start, t = time.time(), time.perf_counter()
    run_units(by_cost(specs), backend, desc="reproduce: learning runs", timings=timings)
    batch_end = time.time()
    return {"backend": backend.kind, "workers": backend.workers, "resumed": backend.resume,
            "batch_start": batch_start, "batch_end": batch_end,
            "learning_runs_s": round(time.perf_counter() - t, 2), "units": timings,
            "runs": len(specs), "run_now": n_todo}


def _write_timing(plan: WorldPlan, batch: dict[str, Any], analysis_s: float) -> None:
    """A world's own timing.json: its units of the shared batch, its planning and analysis."""
    dirs = {s.dir for s in plan.specs}
    units = [u for u in batch["units"] if u.get("dir") in dirs]
    write_text_atomic(plan.out / "timing.json", json.dumps(
        {**batch, "units": units, "runs": len(plan.specs), "analysis_s": analysis_s,
         "calibration_s": round(plan.calibration_s, 3), "warm_up_s": round(plan.warm_up_s, 3),
         "shared_batch": True}, indent=2) + "\n")


@dataclass
class WorldPlan:
    """One world's learning runs (`specs`, for any batch) and what grading them needs once
    they are finished (`grade_world`). `elegant-mj sweep` plans many of these and runs all
    their specs in one batch."""

    cfg: Config
    out: Path
    sizes: dict[str, Any]
    configs: tuple[Config, Config, Config]
    """Experiments 1, 2 and 3's configurations."""
    dirs: tuple[Path, Path, Path]
    plans: tuple[dict[str, Any], dict[str, Any]]
    """Experiments 2 and 3's plans."""
    specs: list[Unit]
    warm_up_s: float = 0.0
    calibration_s: float = 0.0


def plan_world(cfg: Config, out: Path, sz: dict[str, Any]) -> WorldPlan:
    """Write `out`'s config.toml and sizes, prepare the loop and calibrate here (once, before
    any worker forks), and list every learning run of the three experiments at sizes `sz`."""
    from elegant_mj.experiments import footstep_variance as E2
    from elegant_mj.experiments import quick_learning as E1
    from elegant_mj.experiments import weights_size as E3
    from elegant_mj.sim.calibration import calibrate
    from elegant_mj.sim.world import prepare_loop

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
    p3 = E3.plan(c3, d3, z3["seeds"], z3["scales"], z3.get("snapshots", []),
                 z3.get("frozen_trials", 0))
    specs = E1.seed_specs(c1, d1, z1["seeds"]) + E2.all_specs(p2) + E3.all_specs(p3)
    return WorldPlan(cfg, out, sz, (c1, c2, c3), (d1, d2, d3), (p2, p3), specs, t_warm, t_cal)


def grade_world(plan: WorldPlan, *, full: bool, backend: Backend = Backend(),
                label: str = "physical", figures: bool = True
                ) -> tuple[dict[str, Any], list[Any]]:
    """Analyse a plan whose learning runs are all finished and grade every claim: its results
    and the graded claims. Without `figures` the experiments' figures are not drawn (the
    sweep's points: drawing is most of a point's analysis); every number is the same."""
    from tqdm import tqdm

    from elegant_mj.experiments import footstep_variance as E2
    from elegant_mj.experiments import quick_learning as E1
    from elegant_mj.experiments import weights_size as E3
    from elegant_mj.experiments.claims_weights import training_length
    from elegant_mj.sim.world import world_record

    (c1, c2, c3), (d1, d2, d3), (p2, p3) = plan.configs, plan.dirs, plan.plans
    n1 = plan.sizes["quick_learning"]["seeds"]
    where = "" if label == "physical" else f" ({label})"
    # Every unit is finished now: the experiments' own `run` only analyses (resume=True).
    steps = tqdm(total=4, desc=f"reproduce{where}: analysis", unit="step",
                 disable=not backend.progress, dynamic_ncols=True)
    try:
        for d, c in ((d2, c2), (d3, c3)):
            d.mkdir(parents=True, exist_ok=True)
            save_toml(c, d / "config.toml")
        # Experiments 2 and 3 (tables, bootstraps, figures) and then each seed's replays run
        # in two forked processes while this one draws Experiment 1's figures: seconds of
        # serial work that would otherwise leave the other core idle. What they all import
        # (the claims report with scipy.stats, pyplot) is imported here first, once, so that
        # the forks inherit it instead of each importing it again.
        from elegant_mj.experiments import report  # noqa: F401
        from elegant_mj.experiments.figures import pyplot

        if figures:
            pyplot()
        with analysis_pool(backend.workers) as ex:
            f2 = ex.submit(E2.analyse, c2, d2, p2, figures)
            f3 = ex.submit(E3.analyse, c3, d3, p3, figures)
            replays = submit_replays(c1, d1, n1, ex)
            s1 = E1.run(c1, d1, seeds=n1, backend=backend.with_(resume=True, progress=False),
                        figures=figures)
            s1["extra"] = finish_extras(c1, d1, n1, replays)  # every seed's replays
            write_text_atomic(d1 / "summary.json", json.dumps(s1, indent=2) + "\n")
            steps.update(1)
            s2 = f2.result()
            steps.update(1)
            s3 = f3.result()
            steps.update(1)
        results: dict[str, Any] = {
            "preset": "full" if full else "quick", "sizes": plan.sizes,
            **world_record(plan.cfg),
            "quick_learning": s1, "footstep_variance": s2, "weights_size": s3}
        from elegant_mj.experiments import report as R

        claims = R.all_claims(results)
        results["claims"] = [c.to_dict() for c in claims]
        results["training_length"] = training_length(results)
        steps.update(1)
    finally:
        steps.close()
    return results, claims
