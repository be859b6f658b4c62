"""The batch backend every experiment takes (experiments/backend.py): checked when it is made,
frozen, and the one value the command line builds from its flags."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from elegant_mj.errors import ConfigError
from elegant_mj.experiments.backend import Backend


def test_defaults_and_a_numpy_worker_count():
    b = Backend()
    assert (b.kind, b.workers, b.address, b.resume, b.progress) == (
        "process", None, None, False, True)
    assert Backend(workers=np.int64(2)).workers == 2
    assert type(Backend(workers=np.int64(2)).workers) is int
    d = Backend("dask", workers=3, address="tcp://10.0.0.1:8786")
    assert (d.kind, d.workers, d.address) == ("dask", 3, "tcp://10.0.0.1:8786")
    assert Backend("dask", address="[::1]:8786").address == "[::1]:8786"


@pytest.mark.parametrize(("kw", "msg"), [
    ({"kind": "threads"}, "unknown backend 'threads'"),
    ({"workers": 0}, "--workers must be an integer of at least 1, got 0"),
    ({"workers": True}, "--workers"),
    ({"workers": 2.0}, "--workers"),
    ({"workers": "2"}, "--workers"),
    ({"resume": 1}, "Backend.resume must be True or False"),
    ({"progress": None}, "Backend.progress"),
    ({"address": "tcp://h:8786"}, "needs --backend dask"),
    ({"kind": "dask", "address": "tls://h:8786"}, "other schemes"),
    ({"kind": "dask", "address": "tcp://h:70000"}, "not a tcp://"),
    ({"kind": "dask", "address": 8786}, "not a tcp://"),
])
def test_bad_values_are_refused_when_made(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        Backend(**kw)


def test_frozen_and_changed_copies_are_checked_again():
    b = Backend(workers=2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.workers = 3  # type: ignore[misc]
    r = b.with_(resume=True)
    assert (r.workers, r.resume, b.resume) == (2, True, False)
    with pytest.raises(ConfigError, match="--workers"):
        b.with_(workers=-1)


def test_the_command_line_builds_one_backend_per_command(tmp_path, monkeypatch):
    from elegant_mj.cli import main
    from elegant_mj.experiments.studies import run as study_run

    seen: list[Backend] = []
    monkeypatch.setattr(study_run, "run_study", lambda *a, **kw: seen.append(kw["backend"]))
    assert main(["study", "gating", "--out", str(tmp_path / "s"), "--workers", "3",
                 "--quiet"]) == 0
    assert seen == [Backend(workers=3, progress=False)]
