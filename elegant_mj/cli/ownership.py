"""An output directory belongs to the command that made it, and one command writes it at a time.

`claim(text, maker)` is how every command that takes `--out` opens its directory:
1. the path is checked (`paths.check_out_dir`) and must not lie inside another command's
   directory;
2. the directory is made if missing and locked with `fcntl.flock` on its own descriptor: a
   second process on it ends in one line and touches nothing. The kernel drops the lock with
   the last descriptor, so a lock left by `kill -9` never blocks the next run (forked pool
   workers inherit it and hold it until they are gone too). No lock file is made: nothing can
   be left behind, and no user's file of that name can be truncated;
3. its marker `MARKER` says which command made it ("study gating", "learn", ...); another
   command refuses it, and so does any non-empty directory without one, unless its layout is
   one this project wrote before markers existed (`legacy_maker`: the committed docs/ results
   and older runs), which is then adopted by the command whose layout it has;
4. on the way out the lock goes, and a refused command removes what it added (the marker and
   any directory it made), so that refusing leaves the disk as it was.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
from collections.abc import Iterator
from pathlib import Path

from elegant_mj.cli.paths import check_out_dir
from elegant_mj.errors import OutputPathError
from elegant_mj.files import remove, write_text_atomic

MARKER = ".elegant-mj.json"
"""{"made_by": "<command>"} in every directory a command made."""


def _read_marker(d: Path) -> str | None:
    p = d / MARKER
    if not os.path.lexists(p):
        return None
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        maker = data["made_by"]
        if not isinstance(maker, str) or not maker:
            raise TypeError(maker)
    except (OSError, ValueError, TypeError, KeyError, RecursionError):
        raise OutputPathError(f"{p} is not elegant-mj's directory marker (unreadable); "
                              f"choose another --out") from None
    return maker


def _is_dir(p: Path) -> bool:
    return p.is_dir() and not p.is_symlink()


def _study_of(results: Path) -> str | None:
    try:
        data = json.loads(results.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return data.get("study") if isinstance(data, dict) and isinstance(
        data.get("study"), str) else None


def legacy_maker(d: Path) -> str | None:
    """The command that wrote `d` before directories carried a marker, told by its layout:
    its config.toml and the files only that command writes. None: not this project's.

    - compare: compare.json;
    - sweep: sweep.json;
    - reproduce: sizes.json, exp1_quick_learning/, or a results.json with "claims";
    - study NAME: results.json with "study": NAME ("study" alone: its runs/, no results yet);
    - learn: trials.jsonl, checkpoint.npz or calibration.json;
    - rollout: rollouts.jsonl;
    - experiment: summary.json, or run subdirectories (each with config.toml and trials).
    """
    if not (d / "config.toml").is_file():
        return None
    if (d / "compare.json").is_file():
        return "compare"
    if (d / "sweep.json").is_file():
        return "sweep"
    results = d / "results.json"
    if (d / "sizes.json").is_file() or _is_dir(d / "exp1_quick_learning"):
        return "reproduce"
    if results.is_file():
        study = _study_of(results)
        if study is not None:
            return f"study {study}"
        with contextlib.suppress(OSError, ValueError, RecursionError):
            if "claims" in json.loads(results.read_text(encoding="utf-8")):
                return "reproduce"
        return None
    if _is_dir(d / "runs"):
        return "study"
    if any((d / n).is_file() for n in ("trials.jsonl", "checkpoint.npz", "calibration.json")):
        return "learn"
    if (d / "rollouts.jsonl").is_file():
        return "rollout"
    if (d / "summary.json").is_file():
        return "experiment"
    for sub in d.iterdir():
        if _is_dir(sub) and (sub / "config.toml").is_file() and (
                (sub / "trials.jsonl").exists() or (sub / "unit.json").exists()):
            return "experiment"
    return None


def _fits(legacy: str, maker: str) -> bool:
    """A legacy layout that names only the kind ("study", "experiment") fits any of that kind."""
    return legacy == maker or maker.split(" ", 1)[0] == legacy


def _inside_another(p: Path) -> None:
    for anc in p.resolve().parents:
        if os.path.lexists(anc / MARKER):
            maker = _read_marker(anc)
            raise OutputPathError(f"--out {p} lies inside {anc}, which `elegant-mj {maker}` "
                                  f"made; choose a directory outside it")


def _make(p: Path) -> list[Path]:
    """Make `p` and its missing parents; the ones made here, deepest first."""
    made = []
    for anc in (p, *p.parents):
        if os.path.lexists(anc):
            break
        made.append(anc)
    for d in reversed(made):
        with contextlib.suppress(FileExistsError):  # another process made it just now
            d.mkdir()
    return made


def _lock(p: Path) -> int:
    fd = os.open(p, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise OutputPathError(f"--out {p} is in use by another elegant-mj command "
                                  f"(locked); wait for it to end or choose another --out"
                                  ) from None
        raise
    return fd


def _listing(p: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for e in os.scandir(p):
        if e.name != MARKER:
            st = e.stat(follow_symlinks=False)
            out[e.name] = (st.st_mtime_ns, st.st_size)
    return out


def _check_owner(p: Path, maker: str) -> bool:
    """Whether `p` may be written by `maker`; True if the marker must be written."""
    saved = _read_marker(p)
    if saved is not None:
        if saved != maker:
            raise OutputPathError(f"--out {p} was made by `elegant-mj {saved}`; "
                                  f"`elegant-mj {maker}` does not write there (choose "
                                  f"another --out)")
        return False
    if not any(True for _ in os.scandir(p)):
        return True
    legacy = legacy_maker(p)
    if legacy is None:
        raise OutputPathError(f"--out {p} is not empty and was not made by elegant-mj; "
                              f"choose a new or empty directory")
    if not _fits(legacy, maker):
        raise OutputPathError(f"--out {p} holds the files of `elegant-mj {legacy}`; "
                              f"`elegant-mj {maker}` does not write there (choose another "
                              f"--out)")
    return True


@contextlib.contextmanager
def claim(text: str, maker: str, flag: str = "--out") -> Iterator[Path]:
    """The checked, locked output directory of `maker` (e.g. "study gating") for the block."""
    p = check_out_dir(text, flag)
    _inside_another(p)
    made = _make(p)
    fd = None
    marked = False
    before: dict[str, tuple[int, int]] = {}
    try:
        fd = _lock(p)
        if _check_owner(p, maker):
            before = _listing(p)
            write_text_atomic(p / MARKER, json.dumps({"made_by": maker}) + "\n")
            marked = True
        yield p
    except BaseException:
        # Refused or failed before writing anything: leave the disk as it was found.
        if fd is not None:
            with contextlib.suppress(OSError):
                if marked and _listing(p) == before:
                    remove(p / MARKER)
                for d in made:
                    d.rmdir()  # only if empty: what a failed command wrote stays
        raise
    finally:
        if fd is not None:
            os.close(fd)
