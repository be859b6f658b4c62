"""One writer: every file the project writes goes through elegant_mj/files.py.

ruff's banned-api rule (pyproject.toml) refuses the module-level calls (os.replace, numpy.save,
tempfile.mkstemp, ...). What it cannot resolve, methods on a path or figure and the `open`
builtin, is checked here on the syntax tree of every module of the package.
"""

from __future__ import annotations

import ast
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from elegant_mj import files

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("elegant_mj", "controllers", "experiments", "models")
WRITER = ROOT / "elegant_mj" / "files.py"
METHODS = {"write_text", "write_bytes", "touch", "savefig", "unlink", "rename"}
"""Path and Figure methods that write or delete; `.replace(x)` with one argument (Path's,
not str's two) too."""


def _sources() -> list[Path]:
    return sorted(p for d in PACKAGE_DIRS for p in (ROOT / d).rglob("*.py") if p != WRITER)


def _mode(call: ast.Call) -> str:
    args = call.args[1:2] + [k.value for k in call.keywords if k.arg == "mode"]
    if args and isinstance(args[0], ast.Constant) and isinstance(args[0].value, str):
        return args[0].value
    return "r" if not args else "?"  # a computed mode is refused


def raw_writes(source: str) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id == "open" and set(_mode(node)) & set("wax+?"):
            found.append(f"line {node.lineno}: open(..., {_mode(node)!r})")
        elif isinstance(f, ast.Attribute) and (f.attr in METHODS or (
                f.attr == "replace" and len(node.args) == 1 and not node.keywords)):
            found.append(f"line {node.lineno}: .{f.attr}(...)")
    return found


def test_no_module_writes_a_file_but_files_py():
    bad = {str(p.relative_to(ROOT)): w for p in _sources() if (w := raw_writes(p.read_text()))}
    assert not bad, f"write through elegant_mj/files.py instead: {bad}"


def test_the_check_sees_each_kind_of_raw_write():
    for src in ("p.write_text('x')", "p.write_bytes(b'')", "open(p, 'w')", "open(p, mode='ab')",
                "open(p, m)", "tmp.replace(p)", "fig.savefig(p)", "p.unlink()", "p.touch()"):
        assert raw_writes(src), src
    for src in ("open(p)", "open(p, 'rb')", "s.replace('a', 'b')", "p.read_text()"):
        assert not raw_writes(src), src


def test_ruff_bans_the_raw_apis(tmp_path):
    mod = ROOT / "elegant_mj" / "_ban_probe.py"
    mod.write_text("import os\nimport numpy as np\nos.replace('a', 'b')\nnp.save('a', 1)\n")
    try:
        r = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--select",
                            "TID251", str(mod)], cwd=ROOT, capture_output=True, text=True)
    finally:
        mod.unlink()
    assert r.returncode == 1, r.stdout + r.stderr
    assert "`os.replace` is banned" in r.stdout and "`numpy.save` is banned" in r.stdout


# ---- what the writer does --------------------------------------------------------------------
def test_a_users_file_named_like_an_old_temporary_is_left_alone(tmp_path):
    # The old writers used fixed names beside the target (NAME.tmp, unit.json.tmp, ...).
    for name in ("results.json.tmp", ".results.json.tmp", "results.tmp"):
        (tmp_path / name).write_text("the user's")
    files.write_text_atomic(tmp_path / "results.json", "{}\n")
    for name in ("results.json.tmp", ".results.json.tmp", "results.tmp"):
        assert (tmp_path / name).read_text() == "the user's"
    assert sorted(os.listdir(tmp_path)) == sorted(
        ["results.json", "results.json.tmp", ".results.json.tmp", "results.tmp"])


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "w.npy"
    files.write_bytes_atomic(p, b"old")

    def fail(fh):
        fh.write(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        files.write_atomic(p, fail)
    assert p.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["w.npy"]


def test_new_files_get_the_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        files.write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o666 & ~old


def test_atomic_path_keeps_the_suffix_and_renames_only_on_success(tmp_path):
    target = tmp_path / "v.mp4"
    with files.atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4" and tmp != target
        tmp.write_bytes(b"video")
    assert target.read_bytes() == b"video"
    with pytest.raises(RuntimeError), files.atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError
    assert target.read_bytes() == b"video"
    assert os.listdir(tmp_path) == ["v.mp4"]
