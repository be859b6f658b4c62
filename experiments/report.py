"""The claims table and the report (Markdown and HTML), computed from experiment summaries.

Every verdict is a function of the summaries' numbers; nothing here knows what the answer
"should" be. A claim's `criterion` says how we read the paper's words as a test; verdicts are
"yes", "partly", "no", or "n/a" (the data cannot decide, e.g. too few trials).
"""

from __future__ import annotations

import html
import math
import re
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

UNIFORM_SD = 1.0 / math.sqrt(12.0)


@dataclass
class Claim:
    section: str
    claim: str
    criterion: str
    measured: str
    verdict: str

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


def _grade(yes: bool, partly: bool) -> str:
    return "yes" if yes else ("partly" if partly else "no")


def _f(x: float | None, nd: int = 2) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def rankdata(a: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties averaged (as scipy.stats.rankdata, without the dependency)."""
    a = np.asarray(a, dtype=float)
    order = np.argsort(a, kind="mergesort")
    ranks = np.empty(len(a))
    ranks[order] = np.arange(1, len(a) + 1)
    for v in np.unique(a):
        tie = a == v
        ranks[tie] = ranks[tie].mean()
    return ranks


def spearman(x: Any, y: Any) -> float:
    """Spearman rank correlation of the finite pairs; NaN if fewer than 2 or no variation."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    rx, ry = rankdata(x[ok]), rankdata(y[ok])
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


# ---- §4.1, Experiment 1 -------------------------------------------------------------------

def claims_quick_learning(s: dict[str, Any]) -> list[Claim]:
    out = []
    f3 = s.get("fig3", {})
    b, a = f3.get("before_reflexes"), f3.get("after_reflexes")
    if b is None or a is None:
        v = "n/a"
    elif b == 0:
        v = "n/a"  # this start needed no adaptation: it shows nothing either way
    else:
        v = _grade(a == 0 and f3.get("after_outcome") == "cleared", a < b)
    out.append(Claim(
        "§4.1, Fig. 3", "The gait adapts successfully to clear the obstacle (a typical "
        "encounter before and after training).",
        "Fig. 3 replay (seed 0's first start, learning off): reflexes with w = 0, none with the "
        "learned w, and the trial clears (partly: fewer reflexes).",
        f"before: {b} reflex(es), {f3.get('before_outcome')}; after: {a} reflex(es), "
        f"{f3.get('after_outcome')}", v))

    ex = s.get("extra", {})
    sb, sa = ex.get("fig3_min_stride_before"), ex.get("fig3_min_stride_after")
    if sb is None or sa is None:
        v = "n/a"
    else:
        v = _grade(sa < 0.95 and sb >= 0.95, sa < sb)
    out.append(Claim(
        "§4.1, Fig. 3", "In this instance, the stride length is reduced before stepping over "
        "the obstacle.",
        "Shortest approach stride (between footfalls before the near face) on the Fig. 3 "
        "replay: < 0.95 S after learning, >= 0.95 S before (partly: shorter than before).",
        f"shortest stride before learning {_f(sb)} S, after {_f(sa)} S", v))

    peak, cyc = ex.get("fig4_peak_modulation"), ex.get("fig4_modulated_cycles")
    relax = ex.get("fig4_relaxed_fraction")
    if peak is None or cyc is None:
        v = "n/a"
    else:
        gradual = peak >= 0.05 and cyc >= 2
        relaxed = relax is not None and relax <= 0.5
        v = _grade(gradual and relaxed, peak >= 0.05)
    out.append(Claim(
        "§4.1, Fig. 4", "As the robot moves toward the obstacle, the burst length is gradually "
        "altered, and after passing it relaxes back to its former value.",
        "Fig. 4 replays with seed 0's weights: peak |bl - T_bl| / T_bl >= 0.05, spread over >= 2 "
        "cycles with > 0.02, and 3 cycles past the obstacle (the leg walks on after the trial's "
        "end) at most half the peak left (medians over starts; partly: modulated only).",
        f"peak modulation {_f(peak)}, modulated cycles {_f(cyc, 1)}, left 3 cycles after "
        f"the obstacle {_f(relax)} of the peak", v))

    trials = int(s.get("trials", 0))
    med = s.get("median_last_error_trial")
    if med is None or trials < 100:
        v = "n/a"
    else:
        v = _grade(med <= 100, med <= 150 and med < trials)
    out.append(Claim(
        "§4.1", "After about 100 trials, no more mistakes are made in the gait.",
        "Median (over seeds) last trial with a reflex <= 100 (partly: <= 150 and before the "
        "run's end); needs >= 100 trials.",
        f"median last-error trial {_f(med, 1)} of {trials} "
        f"(per seed: {s.get('last_error_trial')})", v))

    r40 = ex.get("error_rate_after_40")
    if r40 is None or trials <= 40:
        v = "n/a"
    else:
        v = _grade(r40 <= 0.05, r40 <= 0.15)
    out.append(Claim(
        "§4.1, Fig. 5 caption", "The algorithm performs well after about 40 training cycles.",
        "Fraction of trials after trial 40 with a reflex, over all seeds, <= 0.05 "
        "(partly: <= 0.15).", f"error rate after trial 40: {_f(r40, 3)}", v))

    errs = s.get("errors_per_seed")
    if not errs:
        v, med_e = "n/a", None
    else:
        med_e = float(np.median(errs))
        v = _grade(med_e <= 15, med_e <= 30)
    out.append(Claim(
        "§4.1", "Remarkably few errors occur before the performance becomes perfect.",
        "Median errors (trials with a reflex) per seed <= 15 (partly: <= 30).",
        f"median errors per seed {_f(med_e, 1)} (per seed: {errs})", v))
    return out


# ---- §4.2, Experiment 2 -------------------------------------------------------------------

def _arr(x: Any) -> np.ndarray:
    return np.array(x, dtype=float)


def claims_footstep_variance(s: dict[str, Any]) -> list[Claim]:
    out = []
    sd = _arr(s["sd"])  # [height, bin], mean over seeds
    heights = _arr(s["heights"])
    base = s.get("baseline", {})

    tail = _arr(s.get("training_errors_last_50", []))
    conv = float(np.mean(tail == 0)) if tail.size else float("nan")
    per = s.get("post_error_rate", [])
    post = float(np.mean(per)) if per else float("nan")
    v = _grade(conv == 1.0, conv >= 0.5) if math.isfinite(conv) else "n/a"
    out.append(Claim(
        "§4.2 (premise)", "Footsteps are recorded over 200 trials after learning has converged.",
        "Share of training runs with no error in their last 50 training trials = 1 (partly: "
        ">= 0.5). The recording trials run with learning off.",
        f"{_f(conv)} of runs converged; {s.get('post_trials')} recorded trials per run, error "
        f"rate while recording {_f(post, 3)}", v))

    near, far = sd[:, 0], sd[:, -1]
    ok = np.isfinite(near) & np.isfinite(far) & (far > 0)
    if ok.any():
        ratio = float(np.mean(near[ok] / far[ok]))
        frac = float(np.mean(near[ok] < far[ok]))
        v = _grade(frac >= 0.75 and ratio <= 0.7, ratio < 1.0)
    else:
        ratio = frac = float("nan")
        v = "n/a"
    slope = [spearman(np.arange(sd.shape[1]), row) for row in sd]
    out.append(Claim(
        "§4.2, Fig. 6", "The SD of the footsteps decreases dramatically during the run-up to "
        "the obstacle.",
        "SD in (0,1] S below SD in (3,4] S at >= 75% of heights, and their mean ratio <= 0.7 "
        "(partly: mean ratio < 1).",
        f"SD(0,1]/SD(3,4] mean {_f(ratio)}; lower near the obstacle at {_f(frac)} of heights; "
        f"Spearman(bin, SD) per height {[_f(x) for x in slope]}", v))

    b_near = (base.get("sd_per_bin") or [None])[0]
    if b_near is None or not np.isfinite(near).any() or b_near <= 0:
        v, rb = "n/a", float("nan")
    else:
        rb = float(np.nanmean(near) / b_near)
        v = _grade(rb <= 0.8, rb < 1.0)
    out.append(Claim(
        "§4.2", "Burst-length modulation reduces the uncertainty of the foot position as the "
        "robot nears the obstacle.",
        "Learned gait's SD in (0,1] S (mean over heights) / the unadapted gait's <= 0.8 "
        "(partly: < 1).",
        f"learned {_f(float(np.nanmean(near)) if np.isfinite(near).any() else None, 3)} S vs "
        f"unadapted {_f(b_near, 3)} S: ratio {_f(rb)}", v))

    mean_sd = np.array([np.nanmean(r) if np.isfinite(r).any() else np.nan for r in sd])
    rho = spearman(heights, mean_sd)
    rho_near = spearman(heights, near)
    if not math.isfinite(rho):
        v = "n/a"
    else:
        v = _grade(rho <= -0.5 and len(heights) >= 3, rho < 0)
    out.append(Claim(
        "§4.2, Fig. 6", "The uncertainty reduces with increasing object size.",
        "Spearman correlation of height with the SD averaged over the bins <= -0.5 over >= 3 "
        "heights (partly: < 0).",
        f"Spearman(height, mean SD) {_f(rho)}; in (0,1] S alone {_f(rho_near)}; mean SD per "
        f"height {[_f(x, 3) for x in mean_sd]}", v))

    b = base.get("sd_mean")
    if b is None:
        v = "n/a"
    else:
        v = _grade(abs(b - UNIFORM_SD) <= 0.03, abs(b - UNIFORM_SD) <= 0.06)
    out.append(Claim(
        "MODEL.md §6 (Fig. 6 scale)", "An unadapted gait gives an SD of about 1/sqrt(12) = "
        "0.29 S.",
        "Unadapted (w = 0) SD, averaged over bins and heights, within 0.03 S of 0.289 "
        "(partly: 0.06).",
        f"unadapted SD {_f(b, 3)} S; per bin {[_f(x, 3) for x in base.get('sd_per_bin', [])]}",
        v))
    return out


# ---- §4.3, Experiment 3 -------------------------------------------------------------------

def _by_scale(s: dict[str, Any], scale: float) -> dict[str, Any] | None:
    for ps in s["per_scale"]:
        if abs(ps["scale"] - scale) < 1e-9:
            return ps
    return None


def claims_weights_size(s: dict[str, Any]) -> list[Claim]:
    out = []
    crit = s.get("criterion", {})
    thr, run = crit.get("zero_w", 0.05), crit.get("broad_run", 3)
    hw = crit.get("half_window", 3)
    a, b, c = _by_scale(s, 0.6), _by_scale(s, 1.1), _by_scale(s, 1.4)
    defs = (f"near zero: |w| < {thr}; window: centre ± {hw} cells; broad area: >= {run} "
            "consecutive near-zero cells in a window; medians over seeds")

    if a is None or a["seeds_all_zero"] == len(a["zones_per_seed"]):
        v = "n/a"
    else:
        v = _grade(a["median_broad_areas"] >= 3 and a["median_concentration"] > 0,
                   a["median_broad_areas"] >= 1 and a["median_concentration"] > 0)
    out.append(Claim(
        "§4.3, Fig. 7A", "Scale 0.6: fairly broad areas with no correction, centred about "
        "weight indices 5, 15 and 25.",
        f"Broad areas in all 3 windows (5, 15, 25) and near-zero cells more frequent inside the "
        f"windows than outside (partly: >= 1 window). {defs}.",
        "n/a" if a is None else
        f"broad areas {a['median_broad_areas']:.1f} of 3; near-zero share inside - outside "
        f"{_f(a['median_concentration'])}", v))

    if a is None or b is None:
        v = "n/a"
    else:
        na, nb = a["median_near_zero_in_windows"], b["median_near_zero_in_windows"]
        v = _grade(nb < na and b["median_broad_areas"] >= 1, nb <= na)
    out.append(Claim(
        "§4.3, Fig. 7B", "Scale 1.1: these areas have decreased slightly.",
        "Near-zero cells in the three windows fewer at 1.1 than at 0.6, with a broad area left "
        "(partly: fewer but none broad left, i.e. more than slightly, or equal).",
        "n/a" if a is None or b is None else
        f"near-zero cells in windows: 0.6 -> {a['median_near_zero_in_windows']:.1f}, 1.1 -> "
        f"{b['median_near_zero_in_windows']:.1f}; broad areas at 1.1: "
        f"{b['median_broad_areas']:.1f}", v))

    if a is None or c is None:
        v = "n/a"
    else:
        v = _grade(c["median_broad_areas"] == 0 and c["median_near_zero_in_windows"]
                   < a["median_near_zero_in_windows"],
                   c["median_near_zero_in_windows"] < a["median_near_zero_in_windows"])
    out.append(Claim(
        "§4.3, Fig. 7C", "Scale 1.4: these areas have disappeared.",
        "No broad area at 1.4 and fewer near-zero cells in the windows than at 0.6 (partly: "
        "only fewer).",
        "n/a" if c is None else
        f"1.4: broad areas {c['median_broad_areas']:.1f}, near-zero cells in windows "
        f"{c['median_near_zero_in_windows']:.1f}", v))

    if c is None:
        v = "n/a"
    else:
        share = c["seeds_with_errors_last_50"] / len(c["errors_last_50"])
        v = _grade(share == 1.0, share > 0)
    out.append(Claim(
        "§4.3", "At scale 1.4 no solution with perfect performance is found.",
        "Every 1.4 seed still errs in its last 50 trials (partly: some seeds).",
        "n/a" if c is None else
        f"1.4: {c['seeds_with_errors_last_50']} of {len(c['errors_last_50'])} seeds err in the "
        f"last {c['tail']} trials (errors {c['errors_last_50']}, rate "
        f"{_f(c['error_rate_last_50'], 3)})", v))

    small = [x for x in (a, b) if x is not None]
    if not small:
        v, txt = "n/a", "n/a"
    else:
        clean = sum(len(x["errors_last_50"]) - x["seeds_with_errors_last_50"] for x in small)
        total = sum(len(x["errors_last_50"]) for x in small)
        v = _grade(clean == total, clean >= total / 2)
        txt = "; ".join(f"{x['scale']}: {len(x['errors_last_50']) - x['seeds_with_errors_last_50']}"
                        f" of {len(x['errors_last_50'])} seeds error-free in the last "
                        f"{x['tail']} (rate {_f(x['error_rate_last_50'], 3)})" for x in small)
    out.append(Claim(
        "§4.3 (implied)", "Smaller obstacles (0.6, 1.1) are learned with perfect performance.",
        "All 0.6 and 1.1 seeds error-free in their last 50 trials (partly: at least half).",
        txt, v))
    return out


def all_claims(results: dict[str, Any]) -> list[Claim]:
    claims: list[Claim] = []
    if "quick_learning" in results:
        claims += claims_quick_learning(results["quick_learning"])
    if "footstep_variance" in results:
        claims += claims_footstep_variance(results["footstep_variance"])
    if "weights_size" in results:
        claims += claims_weights_size(results["weights_size"])
    return claims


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
                    f"<td class='{c}'>{_inline_html(c)}</td>" if c in ("yes", "no", "partly")
                    else f"<td>{_inline_html(c)}</td>" for c in r)
                parts.append(f"<tr>{cells}</tr>")
            parts.append("</table>")
        elif kind == "code":
            parts.append(f"<pre>{html.escape(v[1])}</pre>")
        elif kind == "ul":
            parts.append("<ul>" + "".join(f"<li>{_inline_html(x)}</li>" for x in v) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def claims_table(claims: list[Claim]) -> Block:
    return table(["section", "claim (paper)", "our criterion", "measured here", "holds"],
                 [[c.section, c.claim, c.criterion, c.measured, c.verdict] for c in claims])
