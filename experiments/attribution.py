"""Three columns per claim, and which one first says "no".

`reproduce` grades every claim in three worlds with the same functions (report.all_claims):
the paper's own kinematic world with the paper's constants, the kinematic world with this
project's defaults, and the physical MuJoCo leg. Read left to right, each column changes one
thing: the constants, then the world. A "no" in the physical column is therefore attributed
to the first column that says "no":
- the paper's world: the paper's own model, constants and all, already fails the criterion;
- the defaults: the paper's world passes with its constants but not with ours;
- the physics: both kinematic columns pass; only the physical leg fails.
A column that cannot decide a claim ("n/a") is passed over.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("kinematic_paper", "the paper's world", "kinematic, paper's constants"),
    ("kinematic_default", "the defaults", "kinematic, our defaults"),
    ("physical", "the physics", "physical (MuJoCo)"),
)
"""(key, what a first "no" there is attributed to, column heading), in attribution order."""
KEYS = tuple(k for k, _, _ in COLUMNS)
BLAME = {k: b for k, b, _ in COLUMNS}
HEADING = {k: h for k, _, h in COLUMNS}


def first_no(verdicts: dict[str, str]) -> str | None:
    """The column key that first says "no", in COLUMNS order, if the physical one does."""
    if verdicts.get("physical") != "no":
        return None
    return next(k for k in KEYS if verdicts.get(k) == "no")


def attribute(columns: dict[str, Sequence[dict[str, Any]]]) -> list[dict[str, Any]]:
    """One row per claim of the physical column (Claim.to_dict() rows, in its order): its
    verdict in each column present, and for a physical "no" the column it is attributed to.
    Claims are matched by their text, which no world changes."""
    by_text = {k: {c["claim"]: c for c in rows} for k, rows in columns.items()}
    out = []
    for c in columns["physical"]:
        verdicts = {k: by_text[k][c["claim"]]["verdict"] if c["claim"] in by_text[k] else "n/a"
                    for k in KEYS if k in columns}
        first = first_no(verdicts)
        out.append({"section": c["section"], "claim": c["claim"], "kind": c.get("kind"),
                    "setup": bool(c.get("setup")), "verdicts": verdicts,
                    "first_no": first, "attributed_to": BLAME[first] if first else None})
    return out
