"""`elegant-mj reproduce`: run the paper's experiments and write REPORT.md.

Presets: `--quick` (default) uses small sizes that finish in minutes on two cores;
`--full` uses the paper's sizes.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

from elegant_mj.config import Config, save_toml

QUICK = {"quick_learning": {"seeds": 4, "trials": 120}}
FULL = {"quick_learning": {"seeds": 10, "trials": 150}}


def reproduce(cfg: Config, out: Path, full: bool = False, workers: int | None = None,
              backend: str = "process", address: str | None = None,
              resume: bool = False) -> dict[str, Any]:
    from experiments import quick_learning

    sizes = FULL if full else QUICK
    out.mkdir(parents=True, exist_ok=True)
    save_toml(cfg, out / "config.toml")
    c1 = copy.deepcopy(cfg)
    c1.trial.scale = 1.2
    c1.run.trials = sizes["quick_learning"]["trials"]
    s1 = quick_learning.run(c1, out / "exp1_quick_learning",
                            seeds=sizes["quick_learning"]["seeds"], workers=workers,
                            resume=resume, backend=backend, address=address)
    results = {"quick_learning": s1, "preset": "full" if full else "quick"}
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    _write_report(out, cfg, results)
    return results


def _write_report(out: Path, cfg: Config, results: dict[str, Any]) -> None:
    s1 = results["quick_learning"]
    median = s1["median_last_error_trial"]
    lines = [
        "# elegant_mj reproduction report",
        "",
        f"Preset: **{results['preset']}**. Configuration: `config.toml` in this directory.",
        "",
        "## Experiment 1: quick learning (§4.1)",
        "",
        f"Scale {s1['scale']}, {s1['seeds']} seeds x {s1['trials']} trials.",
        "",
        f"- last-error trial per seed: {s1['last_error_trial']}",
        f"- median last-error trial: {median}",
        f"- total errors: {s1['errors_total']} (timeouts {s1['timeouts_total']}, "
        f"failed {s1['failed_total']})",
        f"- error rate, first 20 trials: {s1['error_rate_first_20']:.2f}; "
        f"last 50 trials: {s1['error_rate_last_50']:.2f}",
        "",
        "![Fig. 3](exp1_quick_learning/fig3_trajectories.png)",
        "![Fig. 4](exp1_quick_learning/fig4_burst_modulation.png)",
        "![Fig. 5](exp1_quick_learning/fig5_errors.png)",
        "",
        "## Claims",
        "",
        "| claim (paper) | measured here | holds |",
        "|---|---|---|",
        f"| §4.1: after some tens of trials (about 40-100), no more errors | median last-error "
        f"trial {median} of {s1['trials']} | {'yes' if median <= 100 else 'no'} |",
        "",
    ]
    (out / "REPORT.md").write_text("\n".join(lines))
