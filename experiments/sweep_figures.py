"""The sweep's figures: a heat map of claims x parameter values (yes/partly/no, each cell's
per-seed share written in) and the learning numbers against each parameter."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.experiments.figures import pyplot
from elegant_mj.files import save_figure

COLOURS = {"yes": "#4caf50", "partly": "#ffc107", "no": "#e53935", "n/a": "#bdbdbd"}
LEVEL = {"no": 0, "partly": 1, "yes": 2, "n/a": 3}


def claim_label(c: dict[str, Any], width: int = 58) -> str:
    text = f"{c['section']}: {c['claim']}"
    return text if len(text) <= width else text[: width - 1] + "…"


def columns(results: dict[str, Any], world: str) -> list[tuple[dict[str, Any], Any, Any]]:
    """(axis, value, point row) for every grid value of every axis, in grid order; a value
    equal to the base's is the base point's row."""
    by_name = {r["point"]: r for r in results["points"] if r["world"] == world}
    default = by_name["default"]
    return [(axis, v, by_name.get(f"{axis['key'].rsplit('.', 1)[-1]}={v:g}", default))
            for axis in results["grid"] for v in axis["values"]]


def heatmap(results: dict[str, Any], world: str, path: Path) -> None:
    plt = pyplot()
    from matplotlib.colors import ListedColormap

    cols = columns(results, world)
    claims = cols[0][2]["claims"]
    m = np.array([[LEVEL[row["claims"][i]["verdict"]] for _, _, row in cols]
                  for i in range(len(claims))])
    fig, ax = plt.subplots(figsize=(4.0 + 0.62 * len(cols), 1.4 + 0.42 * len(claims)))
    cmap = ListedColormap([COLOURS[k] for k in ("no", "partly", "yes", "n/a")])
    ax.imshow(m, cmap=cmap, vmin=-0.5, vmax=3.5, aspect="auto")
    for j, (_, _, row) in enumerate(cols):
        for i, c in enumerate(row["claims"]):
            s = c.get("seeds")
            ax.text(j, i, f"{s[0]}/{s[1]}" if s else "–", ha="center", va="center",
                    fontsize=7)
    ax.set_yticks(range(len(claims)), [claim_label(c) for c in claims], fontsize=7)
    ax.set_xticks(range(len(cols)), [f"{v:g}" for _, v, _ in cols], fontsize=7)
    start = 0
    for axis in results["grid"]:
        n = len(axis["values"])
        ax.text(start + (n - 1) / 2, -0.9, f"{axis['name']} ({axis['unit']})", ha="center",
                va="bottom", fontsize=8)
        if start:
            ax.axvline(start - 0.5, color="k", lw=1.5)
        start += n
    fig.suptitle(f"Claims against each parameter, one at a time ({world} world): green yes, "
                 f"amber partly, red no, grey n/a; in each cell: seeds that show it / graded",
                 fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def lines(results: dict[str, Any], world: str, path: Path) -> None:
    plt = pyplot()

    cols = columns(results, world)
    grid = results["grid"]
    fig, axes = plt.subplots(2, len(grid), figsize=(3.0 * len(grid), 5.2), sharey="row",
                             squeeze=False)
    for k, axis in enumerate(grid):
        sub = [(v, row) for a, v, row in cols if a["key"] == axis["key"]]
        x = [v for v, _ in sub]
        a1, a2 = axes[0][k], axes[1][k]
        a1.plot(x, [row["median_last_error_trial"] for _, row in sub], "o-", color="C0")
        for v, row in sub:
            a1.plot([v] * len(row["last_error_trial"]), row["last_error_trial"], ".",
                    color="C0", alpha=0.35)
            a2.plot([v] * len(row["errors_per_seed"]), row["errors_per_seed"], ".",
                    color="C3", alpha=0.35)
        a2.plot(x, [float(np.median(row["errors_per_seed"])) for _, row in sub], "o-",
                color="C3")
        a2.set_xlabel(f"{axis['name']} ({axis['unit']})")
        if k == 0:
            a1.set_ylabel("last-error trial\n(median line, seeds dots)")
            a2.set_ylabel("errors per seed\n(median line, seeds dots)")
    fig.suptitle(f"Experiment 1 (scale 1.2) against each parameter, one at a time "
                 f"({world} world)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
