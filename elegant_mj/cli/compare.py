"""`elegant-mj compare`: arguments to `learners.compare.run_compare`, then the report."""

from __future__ import annotations

import argparse
from pathlib import Path

from elegant_mj.config import Config
from elegant_mj.experiments.backend import Backend
from elegant_mj.learners.compare import QUICK, parse_learners, run_compare
from elegant_mj.learners.report import summarise, write_report

DEFAULT_SEEDS = 5
DEFAULT_BUDGET = 5000


def compare_command(cfg: Config, args: argparse.Namespace, out: Path) -> None:
    learners = parse_learners(args.learners)
    seeds = args.seeds if args.seeds is not None else (
        QUICK["seeds"] if args.quick else DEFAULT_SEEDS)
    budget = args.budget_trials if args.budget_trials is not None else (
        QUICK["budget_trials"] if args.quick else DEFAULT_BUDGET)
    if args.quick:
        cfg.trial.timeout_cycles = QUICK["timeout_cycles"]
        cfg.compare.eval_trials = QUICK["eval_trials"]
    backend = Backend(workers=args.workers, resume=bool(args.resume))  # the process pool
    run = run_compare(cfg, learners, seeds, budget, out, backend=backend,
                      tune=args.tune and not args.quick, tune_budget=args.tune_budget,
                      tune_seeds=args.tune_seeds)
    report = write_report(run, cfg, out)
    for r in summarise(run["results"]):
        t = r["trials_to_criterion"]["text"]
        print(f"{r['learner']:6s} ({r['seeds']} seeds): trials to criterion {t}; errors on "
              f"the way {r['errors_on_the_way_median']:.0f}; {r['wall_s_total']:.1f} s")
    print(f"report: {report}")
