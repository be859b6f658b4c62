"""The report's blocks that set the worlds side by side: the claims table in every column with
its attribution, the checks of the set-up, the paper's constants that cannot run even in
its own world, and the sizes each column ran at.

Works from results.json alone (`columns`, `attribution`, and the physical world's `claims`),
so a resumed or re-rendered report says the same.
"""

from __future__ import annotations

from typing import Any

from elegant_mj.experiments import report as R
from elegant_mj.experiments.attribution import HEADING, KEYS


def paper(claims: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The paper's own claims: what the tally counts."""
    return [c for c in claims if not c.get("setup")]


def setup(claims: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows that are not the paper's claims: a premise, a check of the set-up, an implication."""
    return [c for c in claims if c.get("setup")]


def tally(claims: list[dict[str, Any]]) -> str:
    """'9 yes, 4 partly, 3 no; 5 fragile' over the paper's claims only."""
    p = paper(claims)
    return R.tally([c["verdict"] for c in p], sum(bool(c.get("fragile")) for c in p))


def _cell(c: dict[str, Any] | None) -> str:
    if c is None:
        return "n/a"
    return c["verdict"] + (" (fragile)" if c.get("fragile") else "")


def three_columns(results: dict[str, Any]) -> R.Block:
    """Each paper claim's verdict in every column, and a physical "no"'s attribution."""
    cols = results.get("columns", [])
    by = {col["key"]: {c["claim"]: c for c in col["claims"]} for col in cols}
    keys = [k for k in KEYS if k in by]
    rows = []
    for a in results.get("attribution", []):
        if a["setup"]:
            continue
        cells = [_cell(by[k].get(a["claim"])) for k in keys]
        rows.append([f"{a['section']}: {a['claim']}", a.get("kind") or "", *cells,
                     a["attributed_to"] or "", a.get("lost_to") or ""])
    rows.append(["**tally** (the paper's claims)", "",
                 *[tally(next(c for c in cols if c["key"] == k)["claims"]) for k in keys],
                 "", ""])
    return R.table(["paper claim", "kind", *[HEADING[k] for k in keys],
                    "a physical no: first said by", "no from here on: lost to"], rows)


def setup_columns(results: dict[str, Any]) -> R.Block:
    """The set-up checks' verdicts in every column (not counted in any tally)."""
    cols = results.get("columns", [])
    by = {col["key"]: {c["claim"]: c for c in col["claims"]} for col in cols}
    keys = [k for k in KEYS if k in by]
    rows = [[f"{a['section']}: {a['claim']}", *[_cell(by[k].get(a["claim"])) for k in keys]]
            for a in results.get("attribution", []) if a["setup"]]
    return R.table(["check of the set-up", *[HEADING[k] for k in keys]], rows)


def readings_table(results: dict[str, Any]) -> R.Block:
    """The paper's literal constants that cannot run even in its own world: the evidence
    measured in this run and the reading used instead."""
    rows = []
    for col in results.get("columns", []):
        for r in col.get("readings", []):
            ev = r.get("evidence")
            rows.append([r["name"], _keys(r["keys"], r["literal"]),
                         f"{r['why']}: {ev['shows']}" if isinstance(ev, dict) else r["why"],
                         f"{r['read_as']} ({_keys(r['keys'], r['reading'])})"])
    return R.table(["paper constant", "literal", "why it cannot run (measured in its world)",
                    "reading used instead"], rows)


def _keys(keys: list[str], values: list[Any]) -> str:
    return ", ".join(f"{k} = {v}" for k, v in zip(keys, values, strict=True))


def sizes_table(results: dict[str, Any]) -> R.Block:
    """What sizes each column ran at (the one world's, without columns)."""
    cols = results.get("columns") or [{"key": "physical", "sizes": results["sizes"]}]
    rows = [[HEADING.get(col["key"], col["key"]), exp,
             ", ".join(f"{k} = {v}" for k, v in values.items())]
            for col in cols for exp, values in col["sizes"].items()]
    return R.table(["column", "experiment", "sizes"], rows)


def beside(results: dict[str, Any]) -> str:
    """The intro's words for the other columns, if any."""
    if not results.get("columns"):
        return ""
    return (", beside the paper's own kinematic world (its foot passes through the obstacle) "
            "run with the paper's constants, with them at our learning speed, and with ours")


def summary_blocks(results: dict[str, Any], claims: list[R.Claim], counts: str
                   ) -> list[R.Block]:
    """The Summary section the README quotes: with columns, every paper claim in every
    world with the attribution of each physical "no"; then the set-up checks in each world
    and the paper's constants that cannot run even in its own world."""
    if not results.get("columns"):
        return [R.heading("Summary"),
                R.para(f"The claims table in short ({counts}); the checks of the set-up are "
                       f"not counted; the README quotes it."),
                R.summary_table(claims)]
    return [
        R.heading("Summary"),
        R.para(f"The claims table in short ({counts}); the checks of the set-up are not "
               f"counted; the README quotes it. Every claim is graded by the same functions "
               f"in four worlds, each changing one thing from the one before it: the paper's "
               f"own kinematic world with the paper's constants; the same with this "
               f"reproduction's learning speed (a_act and epsilon of eq. 7, nothing else); "
               f"the kinematic world with this reproduction's configuration (the remaining "
               f"departures); and the physical leg (the tables above). A physical \"no\" is "
               f"attributed twice: to the first column that says \"no\", and to the column "
               f"from which every column says \"no\" (the change that loses the claim for "
               f"good): the paper's world (its own model fails our reading of the claim), "
               f"our learning speed, our other defaults, or the physics. Each kinematic "
               f"column is a whole reproduction in its own subdirectory, with its report."),
        three_columns(results),
        R.para("The checks of the set-up in each world (not counted):"),
        setup_columns(results),
        R.heading("The paper's constants in its own world"),
        R.para("The paper's world runs every literal constant of its Appendix except these, "
               "which cannot run even there; each is replaced by the reading named, and the "
               "evidence is measured in this run (experiments/literal_evidence.py, learning "
               "runs in the kinematic world with that one literal)."),
        readings_table(results),
    ]
