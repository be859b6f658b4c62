"""Every figure a document quotes from committed results is checked against them, so that the
numbers cannot drift from the data.

A document marks a figure with an HTML comment right after it, invisible when rendered:

    median 76.5<!--= reproduction/results.json:quick_learning.median_last_error_trial -->

The path is relative to docs/; the expression walks the JSON: `a.b.0.c` (keys, also keys
with dots such as "0.8", and list indices); `list[key=value,key~text|text]` keeps the
items whose key equals the value (with `~`: contains one of the texts); `list[=0]` keeps
the items equal to 0; a trailing `#` counts what is left. The quoted figure must equal the
value at its own precision (76.5 matches 76.49; 0.288 matches 0.28796). Add a row to any
document by adding a marker.

Between `<!-- results -->` and `<!-- /results -->` in README.md, every number must carry a
marker, except quotes of the paper ("about 40-100") and section and figure references.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MARKED = re.compile(r"(-?\d+(?:\.\d+)?)\**\s*<!--=\s*([^:\s]+):(\S+)\s*-->")
NUMBER = re.compile(r"(?<![\w.§])-?\d+(?:\.\d+)?(?![\w.])")


def _filter(items: list[Any], spec: str) -> list[Any]:
    out = items
    for cond in spec.split(","):
        if cond.startswith("="):
            out = [x for x in out if _same(x, cond[1:])]
            continue
        if "~" in cond:
            key, texts = cond.split("~", 1)
            out = [x for x in out if any(t in str(x[key]) for t in texts.split("|"))]
        else:
            key, value = cond.split("=", 1)
            out = [x for x in out if _same(x[key], value)]
    return out


def _same(x: Any, text: str) -> bool:
    if isinstance(x, bool):
        return str(x).lower() == text
    if isinstance(x, int | float):
        return float(x) == float(text)
    return str(x) == text


def evaluate(data: Any, expr: str) -> Any:
    """The value `expr` names in `data` (the grammar in the module docstring)."""
    count = expr.endswith("#")
    expr = expr.removesuffix("#")
    parts = re.split(r"\.(?![^\[]*\])", expr)  # dots inside [...] are the filter's
    i = 0
    while i < len(parts):
        part, i = parts[i], i + 1
        # A key may hold dots itself ("0.8"): join segments until one is a key.
        while isinstance(data, dict) and part.split("[")[0] not in data and i < len(parts):
            part, i = f"{part}.{parts[i]}", i + 1
        m = re.fullmatch(r"([^\[]*)(?:\[(.*)\])?", part)
        assert m, part
        key, cond = m.groups()
        if key:
            data = data[int(key)] if isinstance(data, list) else data[key]
        if cond is not None:
            data = _filter(data, cond)
    return len(data) if count else data


def matches(quoted: str, value: Any) -> bool:
    decimals = len(quoted.split(".")[1]) if "." in quoted else 0
    return isinstance(value, int | float) and not isinstance(value, bool) and (
        abs(float(quoted) - float(value)) <= 0.5 * 10.0 ** -decimals + 1e-12)


def _documents() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md")), ROOT / "models" / "README.md"]


def _marks() -> list[tuple[str, str, str, str]]:
    out = []
    for doc in _documents():
        if doc.exists():
            for m in MARKED.finditer(doc.read_text(encoding="utf-8")):
                out.append((doc.relative_to(ROOT).as_posix(), *m.groups()))
    return out


def test_documents_mark_their_figures():
    assert len(_marks()) >= 20  # the README's results table alone marks more


@pytest.mark.parametrize(("doc", "quoted", "source", "expr"), _marks(),
                         ids=[f"{d}:{e}" for d, _q, _s, e in _marks()])
def test_each_marked_figure_equals_the_committed_result(doc, quoted, source, expr):
    data = json.loads((DOCS / source).read_text(encoding="utf-8"))
    value = evaluate(data, expr)
    assert matches(quoted, value), f"{doc} quotes {quoted}, {source}:{expr} is {value!r}"


def test_every_number_of_the_readme_results_is_marked():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("<!-- results -->", 1)[1].split("<!-- /results -->", 1)[0]
    bare = MARKED.sub("", block)
    bare = re.sub(r'"[^"]*"', "", bare)  # the paper's own words
    bare = re.sub(r"(§|Fig\. )\d+(\.\d+)?", "", bare)
    assert not NUMBER.findall(bare), f"unmarked figures in the README's results: {bare!r}"


def test_the_evaluator_and_the_comparison_can_fail():
    data = {"claims": [{"verdict": "yes", "section": "§4.1", "fragile": True},
                       {"verdict": "no", "section": "§4.2", "fragile": False}],
            "x": {"v": [0, 3, 0]}}
    assert evaluate(data, "claims[verdict=yes]#") == 1
    assert evaluate(data, "claims[section~4.1|4.2,fragile=false]#") == 1
    assert evaluate(data, "x.v[=0]#") == 2 and evaluate(data, "x.v.1") == 3
    assert evaluate({"s": {"0.8": {"a": 5}}}, "s.0.8.a") == 5
    assert matches("76.5", 76.49) and not matches("76.5", 76.6)
    assert matches("0.288", 0.28796) and not matches("8", 7)
