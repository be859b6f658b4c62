"""The comparison's figure (learning curves) and REPORT.md section."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.files import save_figure, write_text_atomic
from elegant_mj.learners.criterion import window_rates


def write_figure(results: Sequence[dict[str, Any]], cfg: Config, path: Path) -> None:
    """Windowed error rate against trials, one line per run, one colour per learner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    window = cfg.compare.window
    fig, ax = plt.subplots(figsize=(7, 4))
    colours = {"bln": "tab:blue", "cmaes": "tab:orange", "ppo": "tab:green"}
    seen: set[str] = set()
    for r in results:
        rates = window_rates(r["errors"], window)
        x = np.arange(window, window + len(rates))
        label = r["learner"] if r["learner"] not in seen else None
        seen.add(r["learner"])
        ax.plot(x, rates, color=colours.get(r["learner"], "k"), lw=1.2, label=label)
    ax.axhline(cfg.compare.max_error_rate, color="k", ls="--", lw=0.8,
               label=f"criterion {cfg.compare.max_error_rate:g}")
    ax.set_xlabel("trial (episode)")
    ax.set_ylabel(f"error rate over the last {window} trials")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"Learners on the same task (scale {cfg.trial.scale:g})")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def report_section(results: Sequence[dict[str, Any]], cfg: Config, figure: str) -> str:
    c = cfg.compare
    lines = [
        "## Learners compared on the same task",
        "",
        f"Obstacle scale {cfg.trial.scale:g}. A trial is an error if the leg touched the "
        "obstacle or the trial did not end cleared. Criterion: the error rate over a "
        f"{c.window}-trial window is at most {c.max_error_rate:g} and stays there to the end "
        "of the run.",
        "",
        "| learner | seed | trials run | trials to criterion | errors on the way | "
        "errors in all | wall s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        reached = "not reached" if r["trials"] is None else str(r["trials"])
        lines.append(f"| {r['learner']} | {r['seed']} | {r['trials_run']} | {reached} | "
                     f"{r['errors_on_the_way']} | {r['errors_total']} | {r['wall_s']:.1f} |")
    lines += ["", f"![learning curves]({figure})", ""]
    return "\n".join(lines)


def write_report(results: Sequence[dict[str, Any]], cfg: Config, out: Path) -> Path:
    write_figure(results, cfg, out / "curves.png")
    path = out / "REPORT.md"
    write_text_atomic(path, "# Comparison of learners\n\n"
                      + report_section(results, cfg, "curves.png"))
    return path
