"""The worlds `reproduce` grades each claim in, and the columns results.json keeps of them.

A physical reproduction runs the same three experiments, at the same sizes, in two more
worlds first (experiments/attribution.py says why these three and in this order):
- `kinematic_paper`: the paper's own kinematic world with its constants (`--preset paper`);
  the literals that cannot run even there are replaced by the readings declared in
  `elegant_mj.sim.literals`, and `experiments.literal_evidence` measures why, in this run;
- `kinematic_paper_rate`: the same, with this reproduction's learning speed (the fields in
  LEARNING_SPEED, from the configuration being reproduced), and nothing else changed;
- `kinematic_default`: the kinematic world with this reproduction's own configuration;
- `physical`: the MuJoCo leg (this directory).
Each kinematic column is a whole reproduction in its own subdirectory (its results.json,
REPORT.md, runs and config.toml), graded by the same functions (report.all_claims).
"""

from __future__ import annotations

import copy
from typing import Any

from elegant_mj.config import Config
from elegant_mj.experiments.attribution import HEADING, attribute

DIRS = {"kinematic_paper": "world-kinematic-paper",
        "kinematic_paper_rate": "world-kinematic-paper-rate",
        "kinematic_default": "world-kinematic-default"}
"""Each kinematic column's subdirectory of the reproduction."""

LEARNING_SPEED = (("controller", "learning_rate"), ("controller", "epsilon"))
"""The fields of eq. 7 that set how fast the weights move (a_act and epsilon): what the
`kinematic_paper_rate` column takes from the configuration being reproduced."""


def world_columns(cfg: Config) -> list[tuple[str, Config]]:
    """The kinematic columns to run beside a physical reproduction of `cfg`: none when `cfg`
    is itself kinematic (a reproduction of that one world) or no kinematic world exists."""
    if cfg.world.kind != "physical":
        return []
    from elegant_mj.config import paper_preset

    paper = paper_preset()
    paper.world.kind = "kinematic"
    rate = copy.deepcopy(paper)
    for section, name in LEARNING_SPEED:
        setattr(getattr(rate, section), name, getattr(getattr(cfg, section), name))
    mine = copy.deepcopy(cfg)
    mine.world.kind = "kinematic"
    return [("kinematic_paper", paper), ("kinematic_paper_rate", rate),
            ("kinematic_default", mine)]


def readings(cfg: Config) -> list[dict[str, Any]]:
    """The literal constants of `cfg` that its world cannot run, each with the reading used
    instead and the evidence measured now (`experiments.literal_evidence`)."""
    from elegant_mj.experiments.literal_evidence import measure
    from elegant_mj.sim.literals import describe

    applied = {r["name"] for r in describe(cfg)}
    if not applied:
        return []
    return [r for r in measure(cfg) if r["name"] in applied]


def column(key: str, cfg: Config, results: dict[str, Any], path: str) -> dict[str, Any]:
    """One column of results.json: where it ran, at what sizes, and its graded claims."""
    return {"key": key, "heading": HEADING[key], "world": cfg.world.kind, "preset": cfg.preset,
            "dir": path, "sizes": results["sizes"], "claims": results["claims"],
            "readings": readings(cfg) if key == "kinematic_paper" else []}


def combine(physical: dict[str, Any], cfg: Config,
            others: list[tuple[str, Config, dict[str, Any]]]) -> dict[str, Any]:
    """The columns and the attribution of each physical "no", from each world's results."""
    cols = [column(k, c, r, DIRS[k]) for k, c, r in others]
    cols.append(column("physical", cfg, physical, "."))
    return {"columns": cols, "attribution": attribute({c["key"]: c["claims"] for c in cols})}
