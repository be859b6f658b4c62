"""The files of a run directory: reading them strictly, writing them atomically.

Every reader here checks what it reads (type, shape, keys, trial numbering) and raises a one-line
`RunFileError`/`WeightsError`, so that a damaged run directory is reported before any
simulation starts, never after new trials have run on top of it. `check_run_dir` reads the
whole directory, writes nothing, and is what `learn` calls first.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from elegant_mj.config import Config, load_toml
from elegant_mj.config.compare import describe, differences
from elegant_mj.errors import ElegantError, ResumeError, RunFileError, WeightsError
from elegant_mj.files import save_npy, save_npz

RUN_FILES = ("trials.jsonl", "weights.npy", "checkpoint.npz", "summary.json")
"""The files that make a run directory's result (what a fresh start must clear)."""
ALL_FILES = ("config.toml", "calibration.json", *RUN_FILES, "log.mcap")
"""Every file `learn` may write in a run directory."""

TRIAL_KEYS: dict[str, tuple[type, ...]] = {
    "trial": (int,), "d0": (int, float), "error": (bool,), "outcome": (str,),
    "physics_steps": (int,)}
"""Keys every trials.jsonl record must hold (and their JSON types): what summaries and
analyses read."""
_TORN_PREFIX = b'{"trial": '
"""How every record line starts; a torn last line (from a kill mid-write) is a prefix of one."""


def _is_file(p: Path, what: str, error: type[ElegantError] = RunFileError) -> bool:
    """True if `p` is a regular file, False if absent; anything else is an error."""
    try:
        if not os.path.lexists(p):
            return False
        if p.is_file():
            return True
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    kind = "a directory" if p.is_dir() else "not a regular file"
    raise error(f"{what} {p} is {kind}")


def load_weights(path: str | Path, n_cells: int, what: str = "weights file") -> np.ndarray:
    """Load a .npy weights file, checking that it is a finite float vector of n_cells entries."""
    p = Path(path)
    if not _is_file(p, what, WeightsError):
        raise WeightsError(f"{what} {p} does not exist")
    try:
        obj = np.load(p, allow_pickle=False)
    except Exception as exc:  # numpy raises many types for a malformed file; all mean "corrupt"
        raise WeightsError(f"{what} {p} is not a valid .npy array ({_why(exc)})") from None
    if isinstance(obj, np.lib.npyio.NpzFile):
        obj.close()
        raise WeightsError(f"{what} {p} is an .npz archive; expected one .npy array "
                           f"(numpy.save)")
    return _check_vector(obj, n_cells, f"{what} {p}", WeightsError)


def _check_vector(w: np.ndarray, n_cells: int, what: str,
                  error: type[ElegantError]) -> np.ndarray:
    if w.dtype.kind not in "fiu":
        raise error(f"{what} holds {w.dtype}, expected floats")
    if w.shape != (n_cells,):
        raise error(f"{what} has shape {w.shape}, expected ({n_cells},) "
                    f"(controller.n_cells = {n_cells})")
    w = w.astype(np.float64)
    if not np.all(np.isfinite(w)):
        raise error(f"{what} contains non-finite values")
    return w


def _why(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text[:120]}" if text else type(exc).__name__


def save_weights(path: Path, w: np.ndarray) -> None:
    save_npy(path, w)


def save_checkpoint(path: Path, w: np.ndarray, trials: int) -> None:
    save_npz(path, weights=w, trials=np.int64(trials))


def load_checkpoint(path: Path, n_cells: int) -> tuple[np.ndarray, int] | None:
    """(weights, trials they follow), or None without a checkpoint."""
    if not _is_file(path, "checkpoint"):
        return None
    bad = f"checkpoint {path} is corrupt"
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:  # a truncated zip, a bad header, ...
        raise RunFileError(f"{bad} ({_why(exc)}); cannot resume") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise RunFileError(f"{bad} (a bare array, not an .npz archive); cannot resume")
    with z:
        missing = {"weights", "trials"} - set(z.files)
        if missing:
            raise RunFileError(f"{bad} (no {', '.join(sorted(missing))}); cannot resume")
        try:
            w, n = z["weights"], z["trials"]
        except Exception as exc:
            raise RunFileError(f"{bad} ({_why(exc)}); cannot resume") from None
    if n.shape != () or n.dtype.kind not in "iu":
        raise RunFileError(f"{bad} (trial count is {n.dtype} of shape {n.shape}, expected one "
                           f"integer); cannot resume")
    if int(n) < 0:
        raise RunFileError(f"{bad} (trial count {int(n)} is negative); cannot resume")
    w = _check_vector(w, n_cells, f"checkpoint {path}", RunFileError)
    return w, int(n)


def _check_record(rec: Any, line: int, path: Path) -> dict[str, Any]:
    where = f"{path} line {line}"
    if not isinstance(rec, dict):
        raise RunFileError(f"{where} is not a trial record (a JSON {type(rec).__name__}, "
                           f"expected an object); cannot use this run")
    for key, types in TRIAL_KEYS.items():
        if key not in rec:
            raise RunFileError(f"{where} has no {key!r}; cannot use this run")
        v = rec[key]
        if not isinstance(v, types) or (bool not in types and isinstance(v, bool)):
            raise RunFileError(f"{where}: {key!r} is {v!r}, expected "
                               f"{' or '.join(t.__name__ for t in types)}")
    if rec["trial"] != line:
        raise RunFileError(f"{where} holds trial {rec['trial']}, expected {line} (trials "
                           f"must be numbered 1, 2, 3, ... without gaps); cannot use this run")
    return rec


def read_trials(path: Path) -> tuple[list[dict[str, Any]], list[int]]:
    """Finished trial records and the byte offset after each one's line.

    A last line without its newline is a write torn by a kill and is dropped (its trial is run
    again); any other line that is not a valid record is an error.
    """
    if not _is_file(path, "trials file"):
        return [], []
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RunFileError(f"cannot read {path}: {exc.strerror or exc}") from None
    records: list[dict[str, Any]] = []
    ends: list[int] = []
    pos = 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:
            tail = data[pos:]
            if not (_TORN_PREFIX.startswith(tail) or tail.startswith(_TORN_PREFIX)):
                raise RunFileError(f"{path} line {len(records) + 1} is not a trial record "
                                   f"(and not a torn one); cannot use this run")
            break
        raw = data[pos:nl]
        try:
            rec = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):
            raise RunFileError(f"{path} line {len(records) + 1} is not valid JSON; cannot use "
                               f"this run") from None
        records.append(_check_record(rec, len(records) + 1, path))
        pos = nl + 1
        ends.append(pos)
    return records, ends


@dataclass
class RunState:
    """What a run directory holds, checked: where `learn` continues from."""

    records: list[dict[str, Any]] = field(default_factory=list)
    weights: np.ndarray | None = None
    keep_bytes: int = 0
    """Length of trials.jsonl's valid prefix (the lines of `records`)."""


def check_run_files(out: Path, names: tuple[str, ...] = ALL_FILES) -> None:
    """Every run file that exists in `out` is a regular file (not a directory, device, ...)."""
    for name in names:
        _is_file(out / name, "run file")


_UNIT_FILES = (*ALL_FILES, "unit.json", "post.jsonl", "log.mcap.prev")


def check_tree(out: Path) -> None:
    """No directory anywhere under `out` has the name of a run file (an experiment's unit
    directories lie one or two levels down); checked before an experiment writes anything."""
    if not out.is_dir():
        return
    for dirpath, dirnames, _ in os.walk(out):
        for name in dirnames:
            if name in _UNIT_FILES:
                raise RunFileError(f"run file {Path(dirpath) / name} is a directory")


def refuse_overwrite(out: Path, what: str) -> None:
    """Without --resume, an output directory whose runs hold finished trials is not reused:
    starting again there would delete them."""
    if not out.is_dir():
        return
    held = [Path(dp) for dp, _, files in os.walk(out) if "trials.jsonl" in files
            and (Path(dp) / "trials.jsonl").stat().st_size > 0]
    if held:
        raise ResumeError(f"{out} already holds {len(held)} run(s) of a {what} with finished "
                          f"trials (e.g. {held[0]}); continue with --resume, or choose another "
                          f"--out")


def check_run_dir(cfg: Config, out: Path, resume: bool,
                  weights: np.ndarray | None = None) -> RunState:
    """Read and check the run directory `out` for a run of `cfg`; write nothing.

    Without `resume` the run starts fresh (the files will be replaced). With `resume` the
    directory's config.toml must equal `cfg` field by field, except `run.trials`, which may
    change as long as it does not drop finished trials.
    """
    check_run_files(out)
    if not resume:
        return RunState(weights=weights)
    if weights is not None:
        raise ResumeError("--resume continues the run's own weights; it cannot start from "
                          "--weights")
    records, ends = read_trials(out / "trials.jsonl")
    ckpt = load_checkpoint(out / "checkpoint.npz", cfg.controller.n_cells)
    if ckpt is not None:
        weights, done = ckpt
        if done > len(records):
            raise RunFileError(f"{out / 'trials.jsonl'} has {len(records)} trials but the "
                               f"checkpoint follows {done}; cannot resume")
        records = records[:done]
    elif records:
        weights = load_weights(out / "weights.npy", cfg.controller.n_cells,
                               what="the run's weights file")
    check_same_run(cfg, out, done=len(records))
    return RunState(records=records, weights=weights, keep_bytes=ends[len(records) - 1]
                    if records else 0)


def check_same_run(cfg: Config, out: Path, done: int | None, what: str = "run") -> None:
    """Refuse to resume `out` with a configuration other than the one saved there.

    `run.trials` may differ as long as it is at least `done` (the trials already finished);
    with `done=None` it is not compared at all (it does not decide any run's trials).
    """
    saved_path = out / "config.toml"
    if not _is_file(saved_path, "run file"):
        if done:
            raise ResumeError(f"{out} holds {done} trials but no config.toml, so --resume "
                              f"cannot check that it continues the same run")
        return
    saved = load_toml(saved_path, what=f"the {what}'s config file")
    if saved.world.kind != cfg.world.kind:
        raise ResumeError(f"cannot resume {out}: it holds a {what} of the {saved.world.kind} "
                          f"world, not the {cfg.world.kind} one (nothing was written; use "
                          f"another --out)")
    diffs = differences(saved, cfg)
    rest = [d for d in diffs if d[0] != "run.trials"]
    if rest:
        raise ResumeError(f"cannot resume {out}: {describe(rest)} {_verb(rest)} from its "
                          f"config.toml (nothing was written; use another --out for a new "
                          f"{what})")
    if done is not None and cfg.run.trials < done:
        raise ResumeError(f"cannot resume {out}: run.trials = {cfg.run.trials} is fewer than "
                          f"the {done} trials already run there (nothing was written)")


def saved_trials(out: Path) -> int:
    """run.trials of the configuration saved in `out` (0 without one)."""
    p = out / "config.toml"
    if not _is_file(p, "run file"):
        return 0
    return load_toml(p, what="the saved config file").run.trials


def _verb(items: list[object]) -> str:
    return "differs" if len(items) == 1 else "differ"
