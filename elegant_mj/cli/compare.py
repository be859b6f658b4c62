"""`elegant-mj compare`: arguments to `learners.compare.run_compare`, then the report."""

from __future__ import annotations

import argparse
from pathlib import Path

from elegant_mj.config import Config
from elegant_mj.learners.compare import QUICK, parse_learners, run_compare
from elegant_mj.learners.report import write_report

DEFAULT_SEEDS = 3
DEFAULT_BUDGET = 500


def compare_command(cfg: Config, args: argparse.Namespace, out: Path) -> None:
    learners = parse_learners(args.learners)
    seeds = args.seeds if args.seeds is not None else (
        QUICK["seeds"] if args.quick else DEFAULT_SEEDS)
    budget = args.budget_trials if args.budget_trials is not None else (
        QUICK["budget_trials"] if args.quick else DEFAULT_BUDGET)
    if args.quick:
        cfg.trial.timeout_cycles = QUICK["timeout_cycles"]
    results = run_compare(cfg, learners, seeds, budget, out)
    report = write_report(results, cfg, out)
    for r in results:
        reached = "not reached" if r["trials"] is None else f"{r['trials']} trials"
        print(f"{r['learner']:5s} seed {r['seed']}: criterion {reached}, "
              f"{r['errors_on_the_way']} errors on the way, {r['wall_s']:.1f} s")
    print(f"report: {report}")
