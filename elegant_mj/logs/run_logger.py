"""The MCAP log of a run, written by the mcap library's writer (`writer.BlockWriter`;
docs/FOXGLOVE.md).

One file per run (`<run dir>/log.mcap`): trials are laid end to end on one timeline. Log time is
simulation time in ns: trial k starts at the first whole second at least `gap_s` after trial
k-1 ended (trial 1 at 1 s); inside a trial it is the start plus the simulated time.

Per logged frame (every `log_every`-th physics step, `log.rate_hz`): `/tf`, `/leg/state` and
`/controller`, encoded a trial at a time (`encode.FrameEncoder`) and added to the file as one
block of records between two other messages (`writer.message_rows`). Sent on change only:
`/scene` (the whole scene, at the trial's start and whenever stance, sight or obstacle contact
changes; `scene.SceneStates`), `/reflex` (one foxglove.Log per event), `/weights` (at a trial's
end, when they differ from the last logged) and `/trial` (start marker and end summary). Each
trial starts with a /tf and a /scene at its start time, so every frame exists from the first
message of the file on.

Crash safety: a trial is handed to the writer with SIGINT and SIGTERM held, then the writer is
flushed (the chunk is finished and written), so `kill -9` loses at most the running trial and
`close()` after an interrupt or exception writes a valid summary and footer.
"""

from __future__ import annotations

import atexit
import contextlib
import json
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType

from elegant_mj import __version__
from elegant_mj.config import Config
from elegant_mj.files import open_binary_stream, remove, signals_held
from elegant_mj.logs import metadata as meta
from elegant_mj.logs import resume as R
from elegant_mj.logs.channels import channel_specs
from elegant_mj.logs.encode import FRAME_TOPICS, frame_encoder
from elegant_mj.logs.messages import (
    reflex_log,
    reflexes_from_frames,
    to_json,
    weights_message,
)
from elegant_mj.logs.read import LogFileError
from elegant_mj.logs.scene import LegGeometry, SceneStates, changes, scene_keys
from elegant_mj.logs.writer import Block, BlockWriter, message_rows
from elegant_mj.sim import kernel as K
from elegant_mj.sim.world import step_s

GAP_S = 1.0
"""Simulated seconds of silence between two trials on the log's timeline (at least)."""
CHUNK_SIZE = 1024 * 1024
"""Target uncompressed chunk size; a trial's end flushes its chunk anyway."""
TOPICS = ("/scene", "/tf", "/leg/state", "/controller", "/reflex", "/weights", "/trial")


def log_every_for(cfg: Config) -> int:
    """World steps per logged frame for `log.rate_hz` (at least 1)."""
    return max(1, round(1.0 / (cfg.log.rate_hz * step_s(cfg))))


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


class McapRunLogger:
    """One MCAP log for a run of trials or episodes; see the module docstring.

    `learn(cfg, out, logger=...)` calls `trial()` after every trial. Rollouts call `episode()`
    with frames in the kernel's layout. Always `close()` (or use `with`): the file is valid
    once closed, and closing is what `log recover` redoes for a file that was not.

    resume: if `path` already holds a log (an interrupted run being resumed), its trials before
    the first trial logged now are copied into the new file first, so that a resumed run has one
    continuous log (`catch_up` fills in trials it lacks). The old file is kept as
    `<path>.prev` until the copy is complete.
    """

    def __init__(self, path: str | Path, cfg: Config, *, log_every: int | None = None,
                 geometry: LegGeometry | None = None, calibration: Any = None,
                 seed: int | None = None, source: str = "learn", gap_s: float = GAP_S,
                 chunk_size: int = CHUNK_SIZE, resume: bool = True) -> None:
        self.path = Path(path)
        self.cfg = cfg
        self.log_every = log_every_for(cfg) if log_every is None else int(log_every)
        self.calibration = calibration
        self._stride_m: float | None = None
        """S, which places a course run's boxes; None without `course.enabled`."""
        if cfg.course.enabled:
            if calibration is None:
                from elegant_mj.sim.calibration import calibrate

                calibration = calibrate(cfg)  # cached on disk
            self._stride_m = float(meta.calibration_dict(calibration)["stride_m"])
            self.geometry = geometry or LegGeometry.for_course(cfg, self._stride_m)
        else:
            self.geometry = geometry or LegGeometry.from_config(cfg)
        self._gap_ns = _ns(gap_s)
        self._dt = step_s(cfg)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._prev = R.set_aside_previous(self.path) if resume else None
        except OSError as exc:
            raise LogFileError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        self._prev_info: R.PreviousLog | None = None
        try:
            self._file = open_binary_stream(self.path)
            if not self._file.seekable():  # a tty or pipe: the writer needs positions
                self._file.close()
                raise LogFileError(f"cannot log to {self.path}: not a regular file")
        except OSError as exc:
            raise LogFileError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        # Uncompressed chunks: zstd would cost more per frame than the rest of the logging
        # together (docs/FOXGLOVE.md, Cost). `log recover` writes a zstd copy, 4 times smaller.
        self._w = BlockWriter(self._file, chunk_size=chunk_size,
                              compression=CompressionType.NONE)
        self._w.start(library=f"elegant-mj/{__version__} {LIBRARY_IDENTIFIER}")
        self._ids: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        """Each channel's next sequence number (from 1)."""
        for topic, name, encoding, data, msg_encoding, metadata in channel_specs(
                cfg.controller.n_cells):
            schema_id = self._w.register_schema(name, encoding, data)
            self._ids[topic] = self._w.register_channel(topic, msg_encoding, schema_id, metadata)
            self._seq[topic] = 1
        self._encoder = frame_encoder(self.geometry, cfg.controller.period)
        self._scenes = SceneStates(self.geometry)
        self._write_metadata(seed if seed is not None else cfg.run.seed, source)
        self._next_ns = self._gap_ns
        self._errors = 0
        self._last_weights: np.ndarray | None = None
        self._trials: dict[int, tuple[int, int, str]] = {}
        self._closed = False
        self._failed = False
        """A write failed (reported then); `close` then finishes what it can."""
        atexit.register(self.close)

    # -- setup ----------------------------------------------------------------------------------
    def _write_metadata(self, seed: int, source: str) -> None:
        cfg = self.cfg
        cal = meta.calibration_dict(self.calibration)
        run = {"source": source, "seed": str(seed), "scale": str(cfg.trial.scale),
               "preset": cfg.preset, "world": cfg.world.kind,
               "timestep_s": str(self._dt), "log_every": str(self.log_every),
               "frame_rate_hz": f"{1.0 / (self.log_every * self._dt):g}",
               "gap_s": f"{self._gap_ns / 1e9:g}",
               "obstacles": ("course" if self.cfg.course.enabled
                             else str(len(self.geometry.obstacles))),
               "time": "log time = simulation time in ns; trial k starts at the first whole "
                       "second >= gap_s after trial k-1 ends; never wall-clock"}
        if source == "learn":
            run["trials"] = str(cfg.run.trials)
        if cal is not None:
            run["stride_m"] = str(cal.get("stride_m"))
        self._w.add_metadata("run", run)
        self._w.add_metadata("config", meta.flat_config(cfg))
        self._w.add_metadata("versions", meta.package_versions())
        self._w.add_attachment(log_time=0, create_time=0, name="config.toml",
                               media_type="application/toml", data=meta.config_toml(cfg))
        if cal is not None:
            self._w.add_attachment(log_time=0, create_time=0, name="calibration.json",
                                   media_type="application/json",
                                   data=json.dumps(cal, indent=2).encode())
        self._w.flush()

    # -- resume ---------------------------------------------------------------------------------
    def previous(self) -> R.PreviousLog | None:
        """The old log being continued (read once), or None."""
        if self._prev is not None and self._prev_info is None:
            self._prev_info = R.PreviousLog(self._prev)
        return self._prev_info

    def catch_up(self, records: list[dict[str, Any]], calibration: Any = None,
                 initial_weights: np.ndarray | None = None) -> int:
        """Rebuild the trials of `records` that the old log lacks (see `resume.catch_up`)."""
        return R.catch_up(self, records, calibration or self.calibration, initial_weights)

    def _adopt_previous(self, first: int | None) -> None:
        prev, self._prev = self._prev, None
        if prev is None:
            return
        with signals_held():
            last = R.copy_before(prev, self._add, first, self._note_copied)
            self._w.flush()
        if last:
            self._next_ns = self._start_after(last)
        remove(prev)

    def _note_copied(self, msg: dict[str, Any], log_time: int) -> None:
        k = int(msg["trial"])
        start = self._trials.get(k, (log_time, log_time, ""))[0]
        if msg.get("event") == "start":
            self._trials[k] = (log_time, log_time, "unfinished")
        else:
            self._trials[k] = (start, log_time, str(msg.get("outcome")))
            self._errors = int(msg.get("errors_total", self._errors))

    def _start_after(self, end_ns: int) -> int:
        return -(-(end_ns + self._gap_ns) // 1_000_000_000) * 1_000_000_000

    # -- logging --------------------------------------------------------------------------------
    def trial(self, index: int, result: Any, weights: np.ndarray | None = None) -> None:
        """Log one finished trial: a `TrialResult` (frames, reflexes, record()) and the weights
        after it. This is the `logger` hook of `elegant_mj.sim.runner.learn`."""
        summary = result.record(index) if hasattr(result, "record") else {}
        steps = getattr(result, "physics_steps", None)
        self.episode(index, result.frames, reflexes=list(result.reflexes), weights=weights,
                     summary=summary, duration_s=steps * self._dt if steps else None,
                     course=getattr(result, "course", None))

    def episode(self, index: int, frames: np.ndarray | None, *,
                reflexes: list[dict[str, Any]] | None = None, weights: np.ndarray | None = None,
                summary: dict[str, Any] | None = None, duration_s: float | None = None,
                kind: str = "trial", course: Any = None) -> None:
        """Log one trial or episode.

        frames: (n, kernel.N_FIELDS) float array in the kernel's frame layout, times (FRAME.time)
            in s since the episode started; None or empty logs only the markers.
        reflexes: [{"kind": "pp"|"pe", "t": s, "cycle": int}]; None reads them from the
            frames' FRAME.reflex column (complete only if every physics step is a frame).
        weights: logged on /weights at the episode's end if they changed.
        summary: extra fields for the /trial end message (e.g. `TrialResult.record()`).
        duration_s: the episode's simulated length; default: the last frame's time.
        course: the trial's `sim.course.Course` in a course run; /scene draws its obstacles
            (and none of the model's other boxes) for this trial.
        """
        if self._closed:
            raise LogFileError(f"MCAP log {self.path} is already closed")
        self._adopt_previous(index)
        f = np.zeros((0, K.N_FIELDS)) if frames is None else np.asarray(frames, np.float64)
        if f.ndim != 2 or f.shape[1] != K.N_FIELDS:
            raise ValueError(f"frames must have shape (n, {K.N_FIELDS}), got {f.shape}")
        if reflexes is None:
            reflexes = reflexes_from_frames(f, self._encoder.period)
        start = self._next_ns
        frame_ns = start + np.round(f[:, K.FRAME.time] * 1e9).astype(np.int64)
        length = duration_s if duration_s is not None else (f[-1, K.FRAME.time] if len(f) else 0.0)
        end = max(start + _ns(length), int(frame_ns[-1]) if len(f) else start)
        errors = self._errors + int(bool(reflexes))
        record = self._end_record(index, kind, summary or {}, reflexes, start, end, errors)
        w = None if weights is None else np.asarray(weights, np.float64).ravel().copy()
        changed = w is not None and (self._last_weights is None
                                     or not np.array_equal(w, self._last_weights))
        head: dict[str, Any] = {"trial": index, "event": "start", "kind": kind,
                                "start_s": start / 1e9}
        if summary and "d0" in summary:
            head["d0"] = summary["d0"]
        rows = opening = None
        if len(f):
            # One encoding call: the trial's opening /tf (its first frame's pose at the start
            # time) is row 0, the frames follow.
            both = self._encoder.encode(index, np.concatenate([f[:1], f]),
                                        np.concatenate([[start], frame_ns]))
            opening, rows = both[:1], both[1:]
        # before: (time, topic, data) at or before the first frame; after: after the frames of
        # the same time.
        before = [(start, "/trial", to_json(head))]
        after: list[tuple[int, str, bytes]] = []
        if rows is not None and opening is not None:
            a, b = self._encoder.bounds[0]
            before.append((start, "/tf", opening[0, a:b].tobytes()))
            geom, scenes = self.geometry, self._scenes
            if course is not None:
                if self._stride_m is None:
                    raise ValueError("a course trial needs a logger of a course.enabled run")
                geom = self.geometry.with_course(self.cfg, course, self._stride_m)
                scenes = SceneStates(geom)
            keys = scene_keys(geom, f)
            before.append((start, "/scene", scenes.message(int(keys[0]), start)))
            for i in changes(keys)[1:]:
                t = int(frame_ns[i])
                after.append((t, "/scene", scenes.message(int(keys[i]), t)))
        for r in sorted(reflexes, key=lambda r: r["t"]):
            t_ns = min(start + _ns(float(r["t"])), end)
            after.append((t_ns, "/reflex", reflex_log(str(r["kind"]), index, int(r["cycle"]),
                                                      float(r["t"]), t_ns)))
        if changed and w is not None:
            after.append((end, "/weights", to_json(weights_message(index, w))))
        after.append((end, "/trial", to_json(record)))
        after.sort(key=lambda m: m[0])  # stable: same-time messages keep their order
        # Ctrl-C waits the few ms until the trial is in the file: all of it or none.
        with signals_held():
            try:
                self._write(before, rows, frame_ns, after)
                self._w.flush()
            except OSError as exc:  # a full disk, a file too large: named, in one line
                self._failed = True
                raise OSError(exc.errno, exc.strerror or str(exc), str(self.path)) from None
        self._errors = errors
        if changed:
            self._last_weights = w
        self._trials[index] = (start, end, str(record["outcome"]))
        self._next_ns = self._start_after(end)

    def _add(self, topic: str, data: bytes, log_ns: int) -> None:
        """One message, published at its log time, numbered per channel from 1."""
        seq = self._seq[topic]
        self._w.add_message(self._ids[topic], log_ns, data, log_ns, seq)
        self._seq[topic] = seq + 1

    def _write(self, before: list[tuple[int, str, bytes]], rows: np.ndarray | None,
               frame_ns: np.ndarray, after: list[tuple[int, str, bytes]]) -> None:
        """The trial's messages as one block: `before`, then the frames, each of `after`
        right after the frames of its time or before it."""
        block = Block()
        seq, ids = self._seq, self._ids

        def one(topic: str, data: bytes, t: int) -> None:
            block.message(ids[topic], seq[topic], t, data)
            seq[topic] += 1

        for t, topic, data in before:
            one(topic, data, t)
        if rows is not None:
            channels = [ids[t] for t in FRAME_TOPICS]
            records, starts = message_rows(rows, self._encoder.bounds, channels,
                                           [seq[t] for t in FRAME_TOPICS], frame_ns)
            cuts = np.searchsorted(frame_ns, [t for t, _, _ in after], side="right").tolist()
            inserts = []
            for k, (t, topic, body) in zip(cuts, after, strict=True):
                inserts.append((k, ids[topic], seq[topic], t, body))
                seq[topic] += 1
            block.rows(records, starts, channels, frame_ns, inserts)
            for topic in FRAME_TOPICS:
                seq[topic] += len(rows)
        else:
            for t, topic, body in after:
                one(topic, body, t)
        self._w.add_block(block)

    def _end_record(self, index: int, kind: str, summary: dict[str, Any],
                    reflexes: list[dict[str, Any]], start: int, end: int,
                    errors: int) -> dict[str, Any]:
        kinds = [r["kind"] for r in reflexes]
        rec: dict[str, Any] = {k: v for k, v in summary.items() if k != "trial"}
        rec.update({"trial": index, "event": "end", "kind": kind,
                    "outcome": summary.get("outcome", "ended"), "error": bool(reflexes),
                    "n_reflexes": len(reflexes), "pp": kinds.count("pp"),
                    "pe": kinds.count("pe"), "errors_total": errors,
                    "reflexes": reflexes, "start_s": start / 1e9, "end_s": end / 1e9,
                    "duration_s": (end - start) / 1e9})
        return rec

    def close(self) -> None:
        """Finish the file (summary, footer). Safe to call twice, and after any error."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)
        with contextlib.suppress(Exception):
            self._adopt_previous(None)  # a resumed run with no new trial keeps the old ones
        with contextlib.suppress(Exception):
            self._w.add_metadata("trials", {
                str(k): f"{s / 1e9:.3f} {e / 1e9:.3f} {o}"
                for k, (s, e, o) in sorted(self._trials.items())})
        with signals_held():
            try:
                self._w.finish()
            except OSError:
                if not self._failed:
                    raise  # else reported already; the file is recoverable
            finally:
                self._file.close()

    def __enter__(self) -> McapRunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- entry points for learn / experiment / rollout --------------------------------------------
def run_logger(cfg: Config, path: str | Path, **kwargs: Any) -> McapRunLogger:
    """The logger of one learning run, writing `path` (the CLI's `learn --mcap`)."""
    if "calibration" not in kwargs:
        from elegant_mj.sim.calibration import calibrate

        kwargs["calibration"] = calibrate(cfg)  # cached: learn() reuses it
    return McapRunLogger(path, cfg, **kwargs)
