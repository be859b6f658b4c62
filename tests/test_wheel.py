"""The built wheel, installed in a fresh virtual environment and run from another directory.

An editable install reads models/ and foxglove/ from the source tree and puts the repository on
sys.path; the wheel has only what pyproject packs. This builds it from a copy of the sources,
installs it (dependencies from pip's cache and the local wheel directory) in a venv that sees
neither the repository nor this test's environment, and runs the commands from an empty folder.
One module-scoped fixture does the build and install once (about 40-60 s on two busy cores).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_SKIP = (".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
         ".ruff_cache", "runs", "out")


class Installed:
    wheel: Path

    def __init__(self, root: Path) -> None:
        self.root = root
        self.bin = root / "venv" / "bin"
        self.work = root / "work"
        self.work.mkdir()
        self.env = {k: v for k, v in os.environ.items()
                    if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
        self.env["PATH"] = f"{self.bin}{os.pathsep}{self.env.get('PATH', '')}"

    def run(self, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        r = subprocess.run(list(args), cwd=self.work, env=self.env, capture_output=True,
                           text=True, timeout=300)
        if check:
            assert r.returncode == 0, f"{args}: {r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        return r

    def python(self, code: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        return self.run(str(self.bin / "python"), "-c", code, check=check)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    root = tmp_path_factory.mktemp("wheel")
    # A copy, so the build's build/ and egg-info never touch (or go stale in) the working tree.
    src = root / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(*_SKIP))
    pip = [sys.executable, "-m", "pip"]
    subprocess.run([*pip, "wheel", "-q", "--no-deps", "-w", str(root / "dist"), str(src)],
                   check=True, capture_output=True)
    (wheel,) = (root / "dist").glob("elegant_mj-*.whl")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root / "venv")],
                   check=True, capture_output=True)
    subprocess.run([*pip, "--python", str(root / "venv" / "bin" / "python"), "install", "-q",
                    "--no-compile", str(wheel)], check=True, capture_output=True)
    inst = Installed(root)
    inst.wheel = wheel
    return inst


# Source folder -> where its files land in the wheel (pyproject's package-dir).
_MAPPED = {"elegant_mj": "elegant_mj", "controllers": "elegant_mj/controllers",
           "experiments": "elegant_mj/experiments", "models": "elegant_mj/models",
           "foxglove": "elegant_mj/foxglove"}


def test_wheel_holds_every_module_and_data_file(installed):
    """A subpackage left out of pyproject's package list installs nothing, and an editable
    install never notices."""
    with zipfile.ZipFile(installed.wheel) as z:
        packed = set(z.namelist())
    expected = set()
    for src, dst in _MAPPED.items():
        for f in (REPO / src).rglob("*"):
            if f.suffix in (".py", ".xml", ".json") and "__pycache__" not in f.parts:
                expected.add(f"{dst}/{f.relative_to(REPO / src).as_posix()}")
    assert "elegant_mj/models/scene.xml" in expected
    assert sorted(expected - packed) == []


def test_installed_package_is_the_wheel_not_the_source_tree(installed):
    r = installed.python("import elegant_mj, sys; print(elegant_mj.__file__); print(sys.path)")
    where = r.stdout.splitlines()[0]
    assert where.startswith(str(installed.root / "venv")), where
    assert str(REPO) not in r.stdout
    assert installed.run("elegant-mj", "--version").stdout.strip().endswith("0.1.0")


@pytest.mark.parametrize("name", ["controllers", "experiments", "models"])
def test_no_generic_top_level_import_names(installed, name):
    r = installed.python(f"import {name}", check=False)
    assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr, r.stderr
    installed.python(f"import elegant_mj.{name}")


def test_top_level_foxglove_is_the_sdk_and_the_layout_is_package_data(installed):
    # `foxglove` is foxglove-sdk's module (a dependency); our layout is elegant_mj's data.
    r = installed.python(
        "import foxglove, pathlib; from importlib.resources import files; "
        "print(foxglove.__file__); "
        "print(files('elegant_mj').joinpath('foxglove', 'layout.json').is_file()); "
        "print((pathlib.Path(foxglove.__file__).parent / 'layout.json').exists())")
    sdk, ours, stray = r.stdout.splitlines()
    assert "elegant_mj" not in sdk and (ours, stray) == ("True", "False")


def test_learn_with_mcap_and_log_info_from_the_wheel(installed):
    installed.run("elegant-mj", "learn", "--trials", "2", "--mcap", "--out", "run")
    run = installed.work / "run"
    lines = (run / "trials.jsonl").read_text().splitlines()
    assert [json.loads(x)["trial"] for x in lines] == [1, 2]
    assert (run / "log.mcap").stat().st_size > 10_000
    info = installed.run("elegant-mj", "log", "info", str(run / "log.mcap")).stdout
    assert "/tf" in info
    # The wheel's models are the source tree's: the same trials as this checkout gives.
    here = subprocess.run([sys.executable, "-m", "elegant_mj", "learn", "--trials", "2",
                           "--out", str(installed.root / "here")], capture_output=True,
                          text=True, cwd=installed.root)
    assert here.returncode == 0, here.stderr[-2000:]
    assert (installed.root / "here" / "trials.jsonl").read_text().splitlines() == lines


def test_model_export_from_the_wheel(installed):
    installed.run("elegant-mj", "model", "export", "--scale", "1.2", "scene.xml")
    installed.python("import mujoco; m = mujoco.MjModel.from_xml_path('scene.xml'); "
                     "assert m.nbody > 4, m.nbody")
