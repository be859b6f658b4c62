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
from elegant_mj.experiments import report as R
from elegant_mj.experiments.footstep_variance import bin_sds
from elegant_mj.experiments.reproduce import SIZES_ENV, resolve_sizes
from elegant_mj.experiments.units import is_finished, run_units
from elegant_mj.experiments.weights_size import scale_summary, zero_zones

from elegant_mj.errors import ConfigError, SimulationError

TINY = {"quick_learning": {"seeds": 2, "trials": 5},
        "footstep_variance": {"seeds": 2, "trials": 5, "post_trials": 4, "heights": [0.6, 1.2],
                              "baseline_trials": 4, "baseline_seeds": 1},
        "weights_size": {"seeds": 2, "trials": 5}}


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
    for c in claims:
        assert c["verdict"] in ("yes", "partly", "no", "n/a")
        rows = [ln for ln in md.splitlines() if ln.startswith("| §") or ln.startswith("| MODEL")]
        row = [ln for ln in rows if c["claim"] in ln]
        assert len(row) == 1 and row[0].endswith(f"| {c['verdict']} |"), c
    assert "[model]" in md  # the configuration
    assert json.loads((out / "timing.json").read_text())["wall_s"] > 0
    s2 = results["footstep_variance"]
    assert s2["learning_during_recording"] is False and s2["post_trials"] == 4


def test_dask_reproduce_matches_process(process_run, tmp_path):
    pytest.importorskip("distributed")
    from elegant_mj.experiments.reproduce import reproduce

    from elegant_mj.config import Config

    out = tmp_path / "dask"
    reproduce(Config(), out, workers=2, backend="dask", sizes=TINY, progress=False)
    assert (out / "results.json").read_text() == (process_run / "results.json").read_text()
    assert (out / "REPORT.md").read_text() == (process_run / "REPORT.md").read_text()


def test_interrupted_run_resumes_to_identical_results(process_run, tmp_path):
    from elegant_mj.experiments.reproduce import reproduce

    from elegant_mj.config import Config, load_toml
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

    reproduce(Config(), out, workers=2, resume=True, sizes=TINY, progress=False)
    assert (out / "results.json").read_text() == (process_run / "results.json").read_text()
    assert (out / "REPORT.md").read_text() == (process_run / "REPORT.md").read_text()
    assert (untouched / "unit.json").stat().st_mtime_ns == stamp  # finished units not re-run


# ---- crashes ------------------------------------------------------------------------------

def _fake_specs(root: Path, n: int) -> list[dict[str, Any]]:
    return [{"config": {"k": i}, "dir": str(root / f"u{i}"), "name": f"u{i}", "post_trials": 0}
            for i in range(n)]


def _finish(spec: dict[str, Any]) -> dict[str, Any]:
    d = Path(spec["dir"])
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "attempts", "a") as fh:
        fh.write("x")
    result = {"name": spec["name"], "config": spec["config"], "post_trials": 0}
    (d / "unit.json").write_text(json.dumps(result))
    return result


def _die_on_u0(spec: dict[str, Any]) -> dict[str, Any]:
    if spec["name"] == "u0":
        os._exit(1)  # a worker process dies: no exception, no cleanup
    return _finish(spec)


def _die_or_raise_once(spec: dict[str, Any]) -> dict[str, Any]:
    d = Path(spec["dir"])
    d.mkdir(parents=True, exist_ok=True)
    marker = d / "tried"
    if not marker.exists():
        marker.write_text("1")
        if spec["name"] == "u0":
            os._exit(1)
        raise RuntimeError("transient failure")
    return _finish(spec)


def test_process_worker_death_is_a_clear_error_then_resume_continues(tmp_path):
    specs = _fake_specs(tmp_path, 4)
    with pytest.raises(SimulationError, match=r"worker process died.*--resume"):
        run_units(specs, workers=2, resume=False, progress=False, fn=_die_on_u0)
    done_before = [s["name"] for s in specs if is_finished(s)]
    assert "u0" not in done_before
    results = run_units(specs, workers=2, resume=True, progress=False, fn=_finish)
    assert [r["name"] for r in results] == ["u0", "u1", "u2", "u3"]
    assert all(is_finished(s) for s in specs)
    for s in specs:  # units finished before the crash were not run again
        if s["name"] in done_before:
            assert (Path(s["dir"]) / "attempts").read_text() == "x"


def test_dask_retries_dead_workers_and_failed_tasks(tmp_path):
    pytest.importorskip("distributed")
    import cloudpickle
    from elegant_mj.experiments.dask_backend import run_on_dask

    # The test module is not importable on the workers: ship its functions by value.
    cloudpickle.register_pickle_by_value(__import__(__name__))
    try:
        specs = _fake_specs(tmp_path, 3)
        run_on_dask(specs, workers=2, progress=False, fn=_die_or_raise_once)
    finally:
        cloudpickle.unregister_pickle_by_value(__import__(__name__))
    assert all(is_finished(s) for s in specs)


def test_dask_missing_is_a_config_error(monkeypatch, tmp_path):
    import sys

    from elegant_mj.experiments.dask_backend import run_on_dask

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ConfigError, match=r"elegant-mj\[dask\]"):
        run_on_dask(_fake_specs(tmp_path, 1), progress=False, fn=_finish)


def test_run_without_resume_drops_stale_trials(tmp_path):
    specs = _fake_specs(tmp_path, 1)
    d = Path(specs[0]["dir"])
    d.mkdir()
    (d / "trials.jsonl").write_text('{"trial": 1}\n')  # from some earlier, other run
    (d / "checkpoint.npz").write_bytes(b"stale")  # its checkpoint would stop a resume
    run_units(specs, workers=1, resume=False, progress=False, fn=_finish)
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


# ---- the claims follow the data -----------------------------------------------------------

def _verdicts(claims: list[R.Claim]) -> dict[str, str]:
    return {c.claim: c.verdict for c in claims}


def _s1(last: list[int], errs: list[int], after40: float = 0.0,
        strides: tuple[float, float] = (1.0, 0.8), relaxed: float = 0.1) -> dict[str, Any]:
    return {"trials": 150, "last_error_trial": last, "median_last_error_trial":
            float(np.median(last)), "errors_per_seed": errs,
            "fig3": {"before_reflexes": 2, "after_reflexes": 0, "before_outcome": "cleared",
                     "after_outcome": "cleared"},
            "extra": {"error_rate_after_40": after40, "fig3_min_stride_before": strides[0],
                      "fig3_min_stride_after": strides[1], "fig4_peak_modulation": 0.3,
                      "fig4_modulated_cycles": 3.0, "fig4_relaxed_fraction": relaxed}}


def test_quick_learning_claims_follow_the_data():
    good = _verdicts(R.claims_quick_learning(_s1([40, 60, 80], [5, 6, 7])))
    bad = _verdicts(R.claims_quick_learning(_s1([149, 150, 150], [40, 50, 60], after40=0.4,
                                                strides=(1.0, 1.2))))
    assert set(good.values()) == {"yes"}
    assert set(bad.values()) - {"yes"} and list(bad.values()).count("no") >= 4
    stuck = _verdicts(R.claims_quick_learning(_s1([40, 60, 80], [5, 6, 7], relaxed=0.9)))
    fig4 = [k for k in stuck if "relaxes back" in k]
    assert fig4 and stuck[fig4[0]] == "partly"  # modulated, but bl never relaxed


def _s2(sd: list[list[float]], base: float, heights: list[float] | None = None,
        tail: int = 0) -> dict[str, Any]:
    heights = heights or [0.2, 0.6, 1.0, 1.4][: len(sd)]
    return {"heights": heights, "sd": sd, "post_trials": 200, "post_error_rate": [0.0] * len(sd),
            "training_errors_last_50": [[tail, 0]] * len(sd),
            "baseline": {"sd_per_bin": [base] * 4, "sd_mean": base}}


def test_footstep_claims_follow_the_data():
    # SD falling toward the obstacle and with height, baseline at 1/sqrt(12).
    falling = [[0.10 - 0.02 * i, 0.18 - 0.02 * i, 0.25 - 0.02 * i, 0.29] for i in range(4)]
    good = _verdicts(R.claims_footstep_variance(_s2(falling, 0.29)))
    assert set(good.values()) == {"yes"}
    rising = [[0.30 + 0.02 * i, 0.25, 0.2, 0.15] for i in range(4)]
    bad = _verdicts(R.claims_footstep_variance(_s2(rising, 0.18, tail=3)))
    for claim, v in good.items():
        assert bad[claim] != v, claim


def _weights(zones: bool, rng: np.random.Generator) -> np.ndarray:
    w = rng.choice([-1.0, 1.0], 40) * rng.uniform(0.1, 0.3, 40)
    if zones:
        for c in (5, 15, 25):
            w[c - 2:c + 3] = 0.0
    return w / np.linalg.norm(w)


def test_weight_claims_follow_the_data():
    rng = np.random.default_rng(1)
    clean, dirty = [0] * 60, [0] * 50 + [1] * 10

    def summary(zoned: dict[float, bool], errs: dict[float, list[int]]) -> dict[str, Any]:
        per = [scale_summary(sc, [_weights(zoned[sc], rng) for _ in range(3)],
                             [errs[sc]] * 3) for sc in (0.6, 1.1, 1.4)]
        return {"per_scale": per, "criterion": {"zero_w": 0.05, "broad_run": 3,
                                                "half_window": 3}}

    paper = summary({0.6: True, 1.1: True, 1.4: False},
                    {0.6: clean, 1.1: clean, 1.4: dirty})
    v = _verdicts(R.claims_weights_size(paper))
    assert v["Scale 0.6: fairly broad areas with no correction, centred about weight indices "
             "5, 15 and 25."] == "yes"
    assert v["Scale 1.4: these areas have disappeared."] == "yes"
    assert v["At scale 1.4 no solution with perfect performance is found."] == "yes"
    assert v["Smaller obstacles (0.6, 1.1) are learned with perfect performance."] == "yes"
    other = summary({0.6: False, 1.1: True, 1.4: True},
                    {0.6: dirty, 1.1: dirty, 1.4: clean})
    w = _verdicts(R.claims_weights_size(other))
    for claim in v:
        assert w[claim] != v[claim] or claim.startswith("Scale 1.1"), claim
    assert zero_zones(np.zeros(40))["all_zero"]


def test_report_table_changes_with_the_data(process_run):
    results = json.loads((process_run / "results.json").read_text())
    table = R.to_markdown([R.claims_table(R.all_claims(results))])
    changed = copy.deepcopy(results)
    changed["footstep_variance"]["baseline"]["sd_mean"] = 0.289
    changed["quick_learning"]["median_last_error_trial"] = 42.0
    changed["quick_learning"]["trials"] = 150
    table2 = R.to_markdown([R.claims_table(R.all_claims(changed))])
    assert table != table2
    row = next(ln for ln in table2.splitlines() if "1/sqrt(12)" in ln and "MODEL.md" in ln)
    assert row.endswith("| yes |")
