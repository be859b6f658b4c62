"""The documented sweep behind the learning defaults that MODEL.md §5 leaves open.

Each grid point runs `--seeds` learning runs of `--trials` trials at scale 1.2 and reports the
median last-error trial and the total errors. Usage:

    python -m experiments.calibrate_learning --out runs/sweep --seeds 6 --trials 150 \
        --grid controller.learning_rate=0.1,0.5,2 --grid controller.epsilon=0.1,0.5

Results go to `sweep.json` and `sweep.md` in `--out`.
"""

from __future__ import annotations

import argparse
import itertools
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from elegant_mj.config import Config, apply_overrides, validate
from elegant_mj.files import write_text_atomic
from elegant_mj.sim.runner import learn


def _one(job: tuple[list[str], int, int]) -> dict[str, object]:
    overrides, seed, trials = job
    cfg = Config()
    apply_overrides(cfg, overrides)
    cfg.run.seed = seed
    cfg.run.trials = trials
    validate(cfg)
    s = learn(cfg)
    return {"overrides": overrides, "seed": seed, "errors": s.errors_total,
            "last_error": s.last_error_trial, "outcomes": s.outcomes}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--trials", type=int, default=150)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--seed-offset", type=int, default=100,
                    help="seeds are offset..offset+seeds-1: disjoint from the experiments' 0..9")
    ap.add_argument("--grid", action="append", default=[],
                    help="key=v1,v2,... (repeatable; the product is swept)")
    ap.add_argument("--set", action="append", default=[], help="fixed key=value overrides")
    args = ap.parse_args(argv)
    axes = []
    for g in args.grid:
        key, vals = g.split("=", 1)
        axes.append([f"{key}={v}" for v in vals.split(",")])
    points = [list(p) + args.set for p in itertools.product(*axes)] if axes else [args.set]
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    jobs = [(p, s, args.trials) for p in points for s in seeds]
    with ProcessPoolExecutor(args.workers) as ex:
        results = list(ex.map(_one, jobs))
    rows = []
    for p in points:
        rs = [r for r in results if r["overrides"] == p]
        last = [int(r["last_error"]) for r in rs]
        errs = [int(r["errors"]) for r in rs]
        rows.append({"point": p, "median_last_error": float(np.median(last)),
                     "last_errors": last, "errors_total": int(sum(errs)),
                     "errors_per_seed": errs})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "sweep.json", json.dumps(rows, indent=2))
    lines = [f"Sweep: seeds {seeds.start}..{seeds.stop - 1}, {args.trials} trials each, "
             "scale from config.", "",
             "| setting | median last-error trial | total errors | last-error trials |",
             "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {' '.join(r['point']) or 'defaults'} | {r['median_last_error']:.1f} | "
                     f"{r['errors_total']} | {r['last_errors']} |")
    write_text_atomic(out / "sweep.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
