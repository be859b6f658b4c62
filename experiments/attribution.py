"""Four columns per claim, and what a physical "no" is attributed to.

`reproduce` grades every claim in four worlds with the same functions (report.all_claims),
each changing one thing from the one before it:
1. the paper's own kinematic world with the paper's constants;
2. the same, with this project's learning speed (a_act and epsilon of eq. 7): the paper's
   a_act 0.0005 with epsilon 0.1 makes a first weight change 15,000 times smaller than ours,
   and learns little in 150 trials, so this column tells "the paper's model fails" from
   "the paper's learning is slow";
3. the kinematic world with this project's defaults (the remaining departures: tau_FLEX,
   the burst-length bounds, the lift reflex);
4. the physical MuJoCo leg.
A physical "no" is attributed twice:
- `first_no`, the first column that says "no" (what the issue asked for);
- `no_from`, the column from which every column to the right says "no": the change that
  column makes turns the claim into a "no" that stays. That is the step to look at: a claim
  that fails with the paper's constants, holds at our learning speed and fails again
  physically is first said "no" by the paper's world, but lost to the physics.
A column that cannot decide a claim ("n/a") is passed over by both.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("kinematic_paper", "the paper's world", "kinematic, paper's constants"),
    ("kinematic_paper_rate", "our learning speed",
     "kinematic, paper's constants, our learning speed"),
    ("kinematic_default", "our other defaults", "kinematic, our defaults"),
    ("physical", "the physics", "physical (MuJoCo)"),
)
"""(key, what a "no" that starts there is attributed to, column heading), in order."""
KEYS = tuple(k for k, _, _ in COLUMNS)
BLAME = {k: b for k, b, _ in COLUMNS}
HEADING = {k: h for k, _, h in COLUMNS}


def first_no(verdicts: dict[str, str]) -> str | None:
    """The column key that first says "no", in COLUMNS order, if the physical one does."""
    if verdicts.get("physical") != "no":
        return None
    return next(k for k in KEYS if verdicts.get(k) == "no")


def no_from(verdicts: dict[str, str]) -> str | None:
    """The column key from which every deciding column up to the physical one says "no",
    if the physical one does: the change that column makes is the one that loses the claim."""
    if verdicts.get("physical") != "no":
        return None
    start = "physical"
    for k in reversed(KEYS):
        v = verdicts.get(k, "n/a")
        if v == "n/a":
            continue
        if v != "no":
            break
        start = k
    return start


def attribute(columns: dict[str, Sequence[dict[str, Any]]]) -> list[dict[str, Any]]:
    """One row per claim of the physical column (Claim.to_dict() rows, in its order): its
    verdict in each column present, and for a physical "no" the column it is attributed to.
    Claims are matched by their text, which no world changes."""
    by_text = {k: {c["claim"]: c for c in rows} for k, rows in columns.items()}
    out = []
    for c in columns["physical"]:
        verdicts = {k: by_text[k][c["claim"]]["verdict"] if c["claim"] in by_text[k] else "n/a"
                    for k in KEYS if k in columns}
        first, start = first_no(verdicts), no_from(verdicts)
        out.append({"section": c["section"], "claim": c["claim"], "kind": c.get("kind"),
                    "setup": bool(c.get("setup")), "verdicts": verdicts,
                    "first_no": first, "attributed_to": BLAME[first] if first else None,
                    "no_from": start, "lost_to": BLAME[start] if start else None})
    return out
