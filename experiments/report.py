"""The claims table and the report (Markdown and HTML), computed from experiment summaries.

Every verdict is a function of the summaries' numbers; nothing here knows what the answer
"should" be. The claims live in claims_learning.py (§4.1), claims_footsteps.py (§4.2) and
claims_weights.py (§4.3); experiments/verdicts.py grades them on seeds, gives 95% bootstrap
CIs and varies every free threshold. Verdicts are "yes", "partly", "no", or "n/a" (the data
cannot decide, e.g. too few trials); a verdict that changes within a threshold's stated range
is "fragile".
"""

from __future__ import annotations

import html
import re
from typing import Any

from elegant_mj.experiments import claims_footsteps, claims_learning, claims_weights
from elegant_mj.experiments.verdicts import THRESHOLDS, Claim, evaluate

__all__ = ["Claim", "all_claims", "claims_table", "paper_claims", "sensitivity_table",
           "setup_table", "summary_table", "tally", "thresholds_table", "to_html",
           "to_markdown", "training_length_table"]


def all_claims(results: dict[str, Any], sensitivity: bool = True) -> list[Claim]:
    fns = []
    if "quick_learning" in results:
        fns += claims_learning.CLAIMS
    if "footstep_variance" in results:
        fns += claims_footsteps.CLAIMS
    if "weights_size" in results:
        fns += claims_weights.CLAIMS
    return evaluate(fns, results, sensitivity=sensitivity)


def tally(verdicts: list[str], fragile: int | None = None) -> str:
    """'9 yes, 4 partly, 3 no; 5 fragile'."""
    t = ", ".join(f"{verdicts.count(v)} {v}" for v in ("yes", "partly", "no", "n/a")
                  if v in verdicts or v != "n/a")
    return t if fragile is None else f"{t}; {fragile} fragile"


# ---- rendering ---------------------------------------------------------------------------
# A report is a list of blocks, rendered once as Markdown and once as HTML, so both say the
# same thing.

Block = tuple[str, Any]


def heading(text: str, level: int = 2) -> Block:
    return ("h", (level, text))


def para(text: str) -> Block:
    return ("p", text)


def image(path: str, alt: str) -> Block:
    return ("img", (path, alt))


def table(header: list[str], rows: list[list[str]]) -> Block:
    return ("table", (header, rows))


def code(text: str, lang: str = "") -> Block:
    return ("code", (lang, text))


def bullets(items: list[str]) -> Block:
    return ("ul", items)


def _md_cell(x: str) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks: list[Block]) -> str:
    lines: list[str] = []
    for kind, v in blocks:
        if kind == "h":
            lines += ["#" * v[0] + " " + v[1], ""]
        elif kind == "p":
            lines += [v, ""]
        elif kind == "img":
            lines += [f"![{v[1]}]({v[0]})", ""]
        elif kind == "table":
            header, rows = v
            lines.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
            lines.append("|" + "---|" * len(header))
            lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
            lines.append("")
        elif kind == "code":
            lines += [f"```{v[0]}", v[1].rstrip("\n"), "```", ""]
        elif kind == "ul":
            lines += [f"- {x}" for x in v] + [""]
    return "\n".join(lines)


def _inline_html(text: str) -> str:
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


_CSS = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:.2em .5em;"
        "vertical-align:top}th{background:#eee}img{max-width:100%}pre{background:#f6f6f6;"
        "padding:.5em;overflow:auto}.yes{background:#dfd}.no{background:#fdd}"
        ".partly{background:#ffd}")


_VERDICT_CELL = re.compile(r"^(yes|partly|no)( \(fragile\))?$")


def to_html(blocks: list[Block], title: str) -> str:
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
             f"</title><style>{_CSS}</style></head><body>"]
    for kind, v in blocks:
        if kind == "h":
            parts.append(f"<h{v[0]}>{_inline_html(v[1])}</h{v[0]}>")
        elif kind == "p":
            parts.append(f"<p>{_inline_html(v)}</p>")
        elif kind == "img":
            parts.append(f"<p><img src='{html.escape(v[0])}' alt='{html.escape(v[1])}'></p>")
        elif kind == "table":
            header, rows = v
            parts.append("<table><tr>" + "".join(f"<th>{_inline_html(h)}</th>" for h in header)
                         + "</tr>")
            for r in rows:
                cells = "".join(
                    f"<td class='{c.split()[0]}'>{_inline_html(c)}</td>"
                    if _VERDICT_CELL.match(c)
                    else f"<td>{_inline_html(c)}</td>" for c in r)
                parts.append(f"<tr>{cells}</tr>")
            parts.append("</table>")
        elif kind == "code":
            parts.append(f"<pre>{html.escape(v[1])}</pre>")
        elif kind == "ul":
            parts.append("<ul>" + "".join(f"<li>{_inline_html(x)}</li>" for x in v) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _short(claim: str, n: int = 60) -> str:
    return claim if len(claim) <= n else claim[: n - 1].rstrip() + "…"


def paper_claims(claims: list[Claim]) -> list[Claim]:
    """The paper's own claims, the ones a tally counts (not the checks of the set-up)."""
    return [c for c in claims if not c.setup]


def claims_table(claims: list[Claim]) -> Block:
    """The paper's claims (the checks of the set-up are in `setup_table`)."""
    return table(["section", "claim (paper)", "kind", "our criterion",
                  "measured here (per seed; [95% bootstrap CI over seeds])", "holds",
                  "thresholds varied"],
                 [[c.section, c.claim, c.kind, c.criterion, c.measured, c.verdict,
                   c.robustness()] for c in paper_claims(claims)])


def setup_table(claims: list[Claim]) -> Block:
    """Rows that are not the paper's claims: a premise of its protocol, a check of this
    project's set-up, an implication. Graded like the claims, never counted with them."""
    return table(["section", "check", "kind", "our criterion", "measured here", "holds",
                  "thresholds varied"],
                 [[c.section, c.claim, c.kind, c.criterion, c.measured, c.verdict,
                   c.robustness()] for c in claims if c.setup])


def summary_table(claims: list[Claim]) -> Block:
    """The claims table in short: each paper claim, the first clause of what was measured
    (the per-seed evidence), the verdict and whether it is fragile."""
    return table(["paper claim", "measured (per seed)", "holds", "thresholds varied"],
                 [[f"{c.section}: {c.claim}", c.measured.split("; ")[0], c.verdict,
                   c.robustness().split(":")[0]] for c in paper_claims(claims)])


def thresholds_table() -> Block:
    return table(["threshold", "default", "range tried", "what it is"],
                 [[k, f"{d:g}", ", ".join(f"{x:g}" for x in rng), what]
                  for k, (d, rng, what) in THRESHOLDS.items()])


def sensitivity_table(claims: list[Claim]) -> Block:
    """One row per (claim, threshold it reads): the verdict at each value of the range."""
    rows = []
    for c in claims:
        for key, vals in c.sensitivity.items():
            cells = ", ".join(f"{x:g}: {v}" for x, v in vals)
            flips = any(v != c.verdict and v != "n/a" for _, v in vals)
            rows.append([f"{c.section}: {_short(c.claim)}", key, cells,
                         "fragile" if flips else "stable"])
    return table(["claim", "threshold", "verdict at each value", "verdict"], rows)


def training_length_table(lengths: list[dict[str, Any]]) -> Block:
    """Exp. 3's verdicts after each training length (claims_weights.training_length)."""
    if not lengths:
        return table(["claim"], [])
    header = ["claim"] + [f"after {x['trials']} trials" for x in lengths]
    rows = []
    for i, c in enumerate(lengths[0]["claims"]):
        row = [f"{c['section']}: {c['claim']}"]
        for x in lengths:
            ci = x["claims"][i]
            row.append(f"**{ci['verdict']}**" + (" (fragile)" if ci["fragile"] else "")
                       + f": {ci['measured'].split('; ')[0]}")
        rows.append(row)
    return table(header, rows)
