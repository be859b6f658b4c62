"""`elegant-mj reproduce`: both backends, crashes, resume, and claims computed from the data.

Sizes are tiny (2 seeds x 5 trials, two heights, 4 recorded trials) so that the file runs in
well under a minute on two cores; the numbers mean nothing, only the machinery is tested.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from elegant_mj.errors import ConfigError, SimulationError
from elegant_mj.experiments import report as R
from elegant_mj.experiments.backend import Backend
from elegant_mj.experiments.batch import run_units
from elegant_mj.experiments.footstep_variance import bin_sds
from elegant_mj.experiments.reproduce import SIZES_ENV, resolve_sizes
from elegant_mj.experiments.units import Unit, is_finished

TINY = {"quick_learning": {"seeds": 2, "trials": 5},
        "footstep_variance": {"seeds": 2, "trials": 5, "post_trials": 4, "heights": [0.6, 1.2],
                              "baseline_trials": 4, "baseline_seeds": 1},
        "weights_size": {"seeds": 2, "trials": 5, "snapshots": [3], "frozen_trials": 2}}


@pytest.fixture(scope="module")
def process_run(tmp_path_factory) -> Path:
    """A tiny reproduction through the command line, process backend, 2 workers."""
    from elegant_mj.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "process"
    old = os.environ.get(SIZES_ENV)
    os.environ[SIZES_ENV] = json.dumps(TINY)
    try:
        code = main(["reproduce", "--quick", "--out", str(out), "--workers", "2"])
    finally:
        if old is None:
            os.environ.pop(SIZES_ENV, None)
        else:
            os.environ[SIZES_ENV] = old
    assert code == 0
    return out


def _unit_dirs(root: Path) -> list[Path]:
    return sorted(p.parent for p in root.glob("*/*/unit.json"))


def test_process_reproduce_writes_the_report(process_run):
    out = process_run
    results = json.loads((out / "results.json").read_text())
    assert results["sizes"]["footstep_variance"]["heights"] == [0.6, 1.2]
    assert len(_unit_dirs(out)) == 2 + 2 * 2 + 2 + 3 * 2
    md = (out / "REPORT.md").read_text()
    html = (out / "REPORT.html").read_text()
    # Every figure the report shows exists, in both formats.
    figures = [line.split("(")[1].rstrip(")") for line in md.splitlines()
               if line.startswith("![")]
    assert len(figures) == 6
    for f in figures:
        assert (out / f).stat().st_size > 1000, f
        assert f"src='{f}'" in html
    # One table row per claim, with the verdict that results.json holds.
    claims = results["claims"]
    assert len(claims) >= 12
    table = md.split("## Claims table")[1].split("## Summary")[0]
    assert "## Sensitivity" in md and "## Experiment 3 against training length" in md
    for c in claims:
        assert c["verdict"] in ("yes", "partly", "no", "n/a")
        rows = [ln for ln in table.splitlines()
                if ln.startswith("| §") or ln.startswith("| MODEL")]
        row = [ln for ln in rows if c["claim"] in ln]
        assert len(row) == 1 and f"| {c['verdict']} | " in row[0], c
    assert "[model]" in md  # the configuration
    assert json.loads((out / "timing.json").read_text())["wall_s"] > 0
    s2 = results["footstep_variance"]
    assert s2["learning_during_recording"] is False and s2["post_trials"] == 4


def test_reproduce_grades_every_claim_in_four_worlds(process_run):
    """The kinematic columns are whole reproductions of their own, graded by the same
    functions; each physical "no" names the first column that says "no"."""
    import tomllib

    from elegant_mj.experiments.attribution import BLAME, first_no, no_from

    out = process_run
    results = json.loads((out / "results.json").read_text())
    cols = results["columns"]
    assert [c["key"] for c in cols] == ["kinematic_paper", "kinematic_paper_rate",
                                        "kinematic_default", "physical"]
    texts = [c["claim"] for c in results["claims"]]
    for col in cols:
        assert [c["claim"] for c in col["claims"]] == texts
        assert col["sizes"] == results["sizes"]
        if col["key"] == "physical":
            assert col["claims"] == results["claims"]
            continue
        own = json.loads((out / col["dir"] / "results.json").read_text())
        assert own["claims"] == col["claims"]  # the column is its world's own grading
        cfg = tomllib.loads((out / col["dir"] / "config.toml").read_text())
        assert cfg["world"]["kind"] == "kinematic"
        assert cfg["preset"] == ("default" if col["key"] == "kinematic_default" else "paper")
        if col["key"] == "kinematic_paper_rate":  # the paper's, but our learning speed
            assert cfg["controller"]["learning_rate"] == 0.3
            assert cfg["controller"]["epsilon"] == 2.5
            assert cfg["model"]["tau_flex"] == 5.0
        assert (out / col["dir"] / "REPORT.md").is_file()
    paper_col = cols[0]
    assert {r["name"] for r in paper_col["readings"]} == {
        "tau_FLEX", "bl+ = bl-", "x_act traces s_i (eq. 4)"}
    assert all(r["evidence"]["shows"] for r in paper_col["readings"])
    for row in results["attribution"]:
        first = first_no(row["verdicts"])
        assert row["attributed_to"] == (BLAME[first] if first else None)
        assert (row["attributed_to"] is not None) == (row["verdicts"]["physical"] == "no")
        start = no_from(row["verdicts"])
        assert row["lost_to"] == (BLAME[start] if start else None)
    md = (out / "REPORT.md").read_text()
    summary = md.split("## Summary")[1].split("\n## ")[0]
    for heading in ("kinematic, paper's constants", "kinematic, our defaults",
                    "kinematic, paper's constants, our learning speed",
                    "physical (MuJoCo)", "a physical no: first said by", "lost to"):
        assert heading in summary
    tally_row = next(ln for ln in summary.splitlines() if ln.startswith("| **tally**"))
    n_paper = sum(1 for c in results["claims"] if not c["setup"])
    cells = [x.strip() for x in tally_row.strip().strip("|").split("|")]
    physical_tally = cells[2 + [c["key"] for c in cols].index("physical")]
    counted = sum(int(x.split()[0]) for x in physical_tally.split(";")[0].split(", "))
    assert counted == n_paper < len(results["claims"])  # the set-up checks are not counted
    assert "| tau_FLEX | model.tau_flex = 5.0 |" in md
    assert "## The paper's constants in its own world" in md


def test_dask_reproduce_matches_process(process_run, tmp_path):
    pytest.importorskip("distributed")
    from elegant_mj.config import Config
    from elegant_mj.experiments.reproduce import reproduce

    out = tmp_path / "dask"
    reproduce(Config(), out, backend=Backend("dask", workers=2, progress=False), sizes=TINY)
    assert (out / "results.json").read_text() == (process_run / "results.json").read_text()
    assert (out / "REPORT.md").read_text() == (process_run / "REPORT.md").read_text()


def test_interrupted_run_resumes_to_identical_results(process_run, tmp_path):
    from elegant_mj.config import Config, load_toml
    from elegant_mj.experiments.reproduce import reproduce
    from elegant_mj.sim.runner import learn

    out = tmp_path / "resumed"
    shutil.copytree(process_run, out)
    for name in ("results.json", "REPORT.md", "REPORT.html"):
        (out / name).unlink()
    units = _unit_dirs(out)
    # As after a kill: one unit never started, one stopped mid-run with a torn last line, one
    # finished training but not its recording trials; the rest finished.
    shutil.rmtree(units[0])
    mid = next(u for u in units if u.name.startswith("h"))
    full_config = (mid / "config.toml").read_text()
    shutil.rmtree(mid)
    c = load_toml(process_run / mid.relative_to(out) / "config.toml")
    c.run.trials = 2  # the state a kill during trial 3 leaves: 2 trials and their weights
    learn(c, mid)
    (mid / "config.toml").write_text(full_config)
    with open(mid / "trials.jsonl", "a") as fh:
        fh.write('{"trial": 3, "d0"')  # torn by the kill
    (mid / "summary.json").unlink()
    rec = next(u for u in units if u.name.startswith("h") and u != mid)
    (rec / "unit.json").unlink()
    (rec / "post.jsonl").unlink()
    untouched = units[-1]
    stamp = (untouched / "unit.json").stat().st_mtime_ns

    reproduce(Config(), out, backend=Backend(workers=2, resume=True, progress=False), sizes=TINY)
    assert (out / "results.json").read_text() == (process_run / "results.json").read_text()
    assert (out / "REPORT.md").read_text() == (process_run / "REPORT.md").read_text()
    assert (untouched / "unit.json").stat().st_mtime_ns == stamp  # finished units not re-run


# ---- crashes ------------------------------------------------------------------------------

def _fake_specs(root: Path, n: int) -> list[Unit]:
    """Real units (the batch calibrates them), run by the stand-ins below instead of learning."""
    from elegant_mj.config import Config
    from elegant_mj.experiments.units import unit_spec

    return [unit_spec(Config(), root, f"u{i}", changes={"run.seed": i}) for i in range(n)]


def _finish(spec: Unit) -> dict[str, Any]:
    d = Path(spec.dir)
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "attempts", "a") as fh:
        fh.write("x")
    result = {"name": spec.name, "config": spec.config, "post_trials": 0}
    (d / "unit.json").write_text(json.dumps(result))
    return result


def _die_on_u0(spec: Unit) -> dict[str, Any]:
    if spec.name == "u0":
        os._exit(1)  # a worker process dies: no exception, no cleanup
    return _finish(spec)


def _die_or_raise_once(spec: dict[str, Any]) -> dict[str, Any]:
    """On the Dask worker, which is handed a unit's wire form (`Unit.to_dict()`)."""
    d = Path(spec["dir"])
    d.mkdir(parents=True, exist_ok=True)
    marker = d / "tried"
    if not marker.exists():
        marker.write_text("1")
        if spec["name"] == "u0":
            os._exit(1)
        raise RuntimeError("transient failure")
    return _finish(Unit.from_dict(spec))


def test_process_worker_death_is_a_clear_error_then_resume_continues(tmp_path):
    specs = _fake_specs(tmp_path, 4)
    with pytest.raises(SimulationError, match=r"worker process died.*--resume"):
        run_units(specs, Backend(workers=2, progress=False), fn=_die_on_u0)
    done_before = [s.name for s in specs if is_finished(s)]
    assert "u0" not in done_before
    results = run_units(specs, Backend(workers=2, resume=True, progress=False), fn=_finish)
    assert [r["name"] for r in results] == ["u0", "u1", "u2", "u3"]
    assert all(is_finished(s) for s in specs)
    for s in specs:  # units finished before the crash were not run again
        if s.name in done_before:
            assert (Path(s.dir) / "attempts").read_text() == "x"


def test_dask_retries_dead_workers_and_failed_tasks(tmp_path):
    pytest.importorskip("distributed")
    import cloudpickle

    from elegant_mj.experiments.dask_backend import run_on_dask

    # The test module is not importable on the workers: ship its functions by value.
    cloudpickle.register_pickle_by_value(__import__(__name__))
    try:
        specs = _fake_specs(tmp_path, 3)
        run_on_dask([s.to_dict() for s in specs], workers=2, progress=False,
                    fn=_die_or_raise_once)
    finally:
        cloudpickle.unregister_pickle_by_value(__import__(__name__))
    assert all(is_finished(s) for s in specs)


def test_dask_missing_is_a_config_error(monkeypatch, tmp_path):
    import sys

    from elegant_mj.experiments.dask_backend import run_on_dask

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ConfigError, match=r"elegant-mj\[dask\]"):
        run_on_dask([s.to_dict() for s in _fake_specs(tmp_path, 1)], progress=False)


def test_run_without_resume_drops_stale_trials(tmp_path):
    specs = _fake_specs(tmp_path, 1)
    d = Path(specs[0].dir)
    d.mkdir()
    (d / "trials.jsonl").write_text('{"trial": 1}\n')  # from some earlier, other run
    (d / "checkpoint.npz").write_bytes(b"stale")  # its checkpoint would stop a resume
    run_units(specs, Backend(workers=1, progress=False), fn=_finish)
    assert not (d / "trials.jsonl").exists()
    assert not (d / "checkpoint.npz").exists()


# ---- sizes and measurement ----------------------------------------------------------------

def test_sizes_resolve_and_validate(monkeypatch):
    assert resolve_sizes(True)["footstep_variance"]["post_trials"] == 200
    monkeypatch.setenv(SIZES_ENV, json.dumps({"weights_size": {"seeds": 3}}))
    sz = resolve_sizes(False, {"quick_learning": {"trials": 7}})
    assert sz["weights_size"]["seeds"] == 3 and sz["quick_learning"]["trials"] == 7
    for bad in ({"nope": {}}, {"quick_learning": {"nope": 1}}, {"quick_learning": {"seeds": 0}},
                {"footstep_variance": {"heights": [3.0]}}):
        with pytest.raises(ConfigError):
            resolve_sizes(False, bad)


def test_footfalls_are_quantised_then_binned():
    # 0.04 -> 0.0 (in no bin), 0.06 -> 0.1, 0.96 and 1.04 -> 1.0 (both in (0,1]), 1.06 -> 1.1.
    sds, counts = bin_sds([0.04, 0.06, 0.96, 1.04, 1.06, 1.2, -0.3])
    assert counts == [3, 2, 0, 0]
    assert sds[0] == pytest.approx(np.std([0.1, 1.0, 1.0], ddof=1))
    assert np.isnan(sds[2])
    # A uniform phase gives 1/sqrt(12) = 0.29 S per bin.
    rng = np.random.default_rng(0)
    sds, _ = bin_sds(rng.uniform(0, 5, 20000))
    assert np.allclose(sds, 1 / np.sqrt(12), atol=0.01)


# ---- the claims follow the data (fabricated results with known answers: test_claims.py) ----

def test_report_table_changes_with_the_data(process_run):
    """Edit the real run's results toward a known answer; the table's row must give it."""
    results = json.loads((process_run / "results.json").read_text())

    def verdict_of(res: dict[str, Any], marker: str) -> tuple[str, str]:
        claims = R.all_claims(res)
        md = R.to_markdown([R.claims_table(claims), R.setup_table(claims)])
        row = next(ln for ln in md.splitlines() if marker in ln)
        return tuple(row.rstrip(" |").split(" | ")[-2:])  # type: ignore[return-value]

    changed = copy.deepcopy(results)
    base = np.array(changed["footstep_variance"]["baseline"]["sd_per_seed"], dtype=float)
    changed["footstep_variance"]["baseline"]["sd_per_seed"] = np.full(base.shape,
                                                                      0.289).tolist()
    assert verdict_of(changed, "1/sqrt(12)") == ("yes", "stable")
    changed["footstep_variance"]["baseline"]["sd_per_seed"] = np.full(base.shape,
                                                                      0.40).tolist()
    assert verdict_of(changed, "1/sqrt(12)") == ("no", "stable")
    # Every seed errs at its run's last trial: "no more mistakes after ~100" is contradicted.
    q = changed["quick_learning"]
    q["trials"] = 150
    q["extra"]["error_trials"] = [[1, 150] for _ in q["extra"]["error_trials"]]
    assert verdict_of(changed, "no more mistakes") == ("no", "stable")
    q["extra"]["error_trials"] = [[1, 60] for _ in q["extra"]["error_trials"]]
    assert verdict_of(changed, "no more mistakes") == ("yes", "stable")


def test_snapshots_equal_shorter_runs(tmp_path):
    """A run's weights after trial 3 (kept as a snapshot of a 5-trial run) are those of a
    3-trial run, bit for bit; a lost snapshot makes the unit run again whole."""
    from elegant_mj.config import Config
    from elegant_mj.experiments.units import run_unit, unit_spec
    from elegant_mj.sim.runner import learn

    cfg = Config()
    cfg.run.trials = 5
    spec = unit_spec(cfg, tmp_path, "long", changes={"trial.scale": 1.4}, snapshots=(3,))
    run_unit(spec)
    short = copy.deepcopy(cfg)
    short.run.trials = 3
    short.trial.scale = 1.4
    learn(short, tmp_path / "short")
    snap = np.load(tmp_path / "long" / "weights-at-0003.npy")
    assert np.array_equal(snap, np.load(tmp_path / "short" / "weights.npy"))
    assert not np.array_equal(snap, np.load(tmp_path / "long" / "weights.npy"))
    assert is_finished(spec)
    (tmp_path / "long" / "weights-at-0003.npy").unlink()
    assert not is_finished(spec)
    run_unit(spec)
    assert np.array_equal(np.load(tmp_path / "long" / "weights-at-0003.npy"), snap)
