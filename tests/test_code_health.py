"""Small modules and no dead code: no module of the package over 400 lines, and vulture finds
nothing unused outside its whitelist (tests/dead_code_whitelist.py, names used dynamically)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ("elegant_mj", "experiments", "controllers", "models")
MAX_LINES = 400


def test_no_module_over_400_lines():
    long = {p.relative_to(ROOT).as_posix(): n for d in PACKAGE for p in (ROOT / d).rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines (split them by job): {long}"


def test_no_dead_code():
    pytest.importorskip("vulture")
    # The tests count as users (the environments' helpers are public API they exercise);
    # reports inside tests/ are not judged (pytest finds fixtures and mixins by name).
    r = subprocess.run([sys.executable, "-m", "vulture", *PACKAGE, "tests",
                        "tests/dead_code_whitelist.py", "--min-confidence", "60"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    dead = [line for line in r.stdout.splitlines()
            if line.strip() and not line.startswith("tests/")]
    assert r.returncode in (0, 3), r.stderr
    assert not dead, "unused code (remove it, or whitelist a dynamic use):\n" + "\n".join(dead)
