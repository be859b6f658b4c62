"""MCAP logs: read back with the mcap reader and protobuf decoders, and crash safety.

A few trials are logged once per module (in process, sharing the compiled loop); the files are
checked for schema names, message counts, per-channel increasing log times, field values against
the frames they came from, the scene against MuJoCo's own model and kinematics, and the trial
layout. The crash tests run `elegant-mj learn --mcap` in a subprocess and stop it with SIGTERM
or kill -9.
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

from elegant_mj.bench.logging_path import bench_logging_paths
from elegant_mj.config import Config
from elegant_mj.errors import ElegantError
from elegant_mj.logs import info as LI
from elegant_mj.logs import messages as MS
from elegant_mj.logs import recover as RC
from elegant_mj.logs import scene as SC
from elegant_mj.logs.encode import FrameEncoder
from elegant_mj.logs.layout import layout_json
from elegant_mj.logs.read import LogFileError
from elegant_mj.logs.run_logger import McapRunLogger, log_every_for
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S
from elegant_mj.sim.model import Obstacle, build_model
from elegant_mj.sim.trial import TrialRunner, d0_for_trial

N_TRIALS = 3
SCHEMAS = {"/scene": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransforms",
           "/leg/state": "elegant_mj.LegState", "/controller": "elegant_mj.ControllerState",
           "/reflex": "foxglove.Log", "/weights": "elegant_mj.Weights",
           "/trial": "elegant_mj.Trial"}


def read_all(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message by topic as (log time, payload; JSON decoded), read through the summary
    (chunk indexes), with chunk CRCs checked."""
    out: dict[str, list[tuple[int, object]]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            data = msg.data
            decoded: object = json.loads(data) if channel.message_encoding == "json" else data
            out.setdefault(channel.topic, []).append((msg.log_time, decoded))
    return out


def decoded(path: Path, topic: str) -> list[tuple[int, object]]:
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


@pytest.fixture(scope="module")
def logged(tmp_path_factory, cfg, params):
    """N_TRIALS learning trials, logged: (path, results, weights after each trial)."""
    path = tmp_path_factory.mktemp("mcap") / "log.mcap"
    runner = TrialRunner(cfg, params, log_every=log_every_for(cfg))
    results, weights = [], []
    with McapRunLogger(path, cfg, calibration={"stride_m": params.stride_m}, seed=7) as lg:
        for i in range(N_TRIALS):
            res = runner.run(d0_for_trial(cfg, 0, i))
            lg.trial(i + 1, res, runner.weights)
            results.append(res)
            weights.append(runner.weights.copy())
    assert any(r.reflexes for r in results), "the test needs a trial with a reflex"
    return path, results, weights


def _changed_weights(weights: list[np.ndarray]) -> list[int]:
    """Trials (1-based) whose weights differ from the last logged ones."""
    out, last = [], None
    for k, w in enumerate(weights):
        if last is None or not np.array_equal(w, last):
            out.append(k + 1)
            last = w
    return out


def test_schemas_counts_and_summary(logged, cfg):
    path, results, weights = logged
    with open(path, "rb") as fh:
        summary = make_reader(fh, validate_crcs=True).get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == SCHEMAS
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    frames = sum(len(r.frames) for r in results)
    assert frames > 0
    assert counts["/leg/state"] == counts["/controller"] == frames
    assert counts["/tf"] == frames + N_TRIALS  # each trial opens with a /tf at its start time
    geom = SC.LegGeometry.from_config(cfg)
    scenes = sum(len(SC.changes(SC.scene_keys(geom, r.frames))) for r in results)
    assert counts["/scene"] == scenes < frames / 10  # the opening scene and each change
    assert counts["/trial"] == 2 * N_TRIALS
    assert counts["/weights"] == len(_changed_weights(weights))
    assert counts["/reflex"] == sum(len(r.reflexes) for r in results)
    assert summary.statistics.message_count == sum(counts.values())
    assert summary.chunk_indexes and all(c.compression == "" for c in summary.chunk_indexes)


def test_stream_reader_and_message_indexes(logged):
    """Strict streaming read (magic, CRCs, footer), and every message index entry points at a
    message of its channel and time."""
    import struct

    from mcap.records import Chunk, Footer, MessageIndex

    path = logged[0]
    raw = b""
    checked = 0
    with open(path, "rb") as fh:
        records = list(StreamReader(fh, emit_chunks=True, validate_crcs=True).records)
    assert isinstance(records[-1], Footer)
    for rec in records:
        if isinstance(rec, Chunk):
            raw = rec.data  # chunks are written uncompressed (the writer's cost, FOXGLOVE.md)
            assert len(raw) == rec.uncompressed_size
        elif isinstance(rec, MessageIndex):
            for t, off in rec.records:
                op, _, ch, _, log_time, _ = struct.unpack_from("<BQHIQQ", raw, off)
                assert (op, ch, log_time) == (5, rec.channel_id, t)
                checked += 1
    assert checked > 100


def test_log_time_is_simulation_time_and_trials_do_not_overlap(logged, cfg):
    path, results, _ = logged
    msgs = read_all(path)
    for topic, items in msgs.items():
        times = [t for t, _ in items]
        assert all(b > a for a, b in itertools.pairwise(times)), topic
    marks = msgs["/trial"]
    starts = [t for t, m in marks if m["event"] == "start"]
    ends = [t for t, m in marks if m["event"] == "end"]
    assert len(starts) == len(ends) == N_TRIALS
    assert starts[0] == 1_000_000_000
    for k, res in enumerate(results):
        assert ends[k] - starts[k] == round(res.physics_steps * cfg.model.timestep * 1e9)
        if k:
            assert starts[k] >= ends[k - 1] + 1_000_000_000
            assert starts[k] % 1_000_000_000 == 0
    # Frames of trial k lie inside its [start, end] and carry its index.
    states = decoded(path, "/leg/state")
    for t, st in states:
        k = st.trial - 1
        assert starts[k] < t <= ends[k]
        assert t == starts[k] + round(st.t * 1e9)
    # Every frame of /tf exists from each trial's first message on ("Frame world not found").
    tf_times = {t for t, _ in msgs["/tf"]}
    scene_times = {t for t, _ in msgs["/scene"]}
    assert set(starts) <= tf_times and set(starts) <= scene_times
    assert min(tf_times) == min(t for items in msgs.values() for t, _ in items)
    assert ends[-1] < 200e9  # simulated seconds, not a wall-clock epoch


def test_flat_fields_match_frames(logged, cfg):
    path, results, _ = logged
    frames = np.concatenate([r.frames for r in results])
    st = [m for _, m in decoded(path, "/leg/state")]
    ctl = [m for _, m in decoded(path, "/controller")]
    col = {n: np.array([getattr(m, n) for m in st]) for n in
           ("q", "qdot", "knee", "flex", "H", "foot_z", "foot_down", "belt_x", "belt_v",
            "range", "distance", "obstacle_contact", "obstacle_force")}
    np.testing.assert_array_equal(col["q"], frames[:, K.FRAME.q])
    np.testing.assert_array_equal(col["qdot"], frames[:, K.FRAME.qdot])
    np.testing.assert_array_equal(col["flex"], frames[:, K.FRAME.flex])
    np.testing.assert_allclose(col["H"], frames[:, K.FRAME.foot_z] / cfg.model.unit_length)
    np.testing.assert_array_equal(col["foot_down"], frames[:, K.FRAME.down] > 0.5)
    np.testing.assert_array_equal(col["belt_v"], frames[:, K.FRAME.belt_v])
    np.testing.assert_array_equal(col["range"], frames[:, K.FRAME.range])
    np.testing.assert_array_equal(col["obstacle_contact"], frames[:, K.FRAME.obs_found] > 0.5)
    bl = np.array([m.bl for m in ctl])
    np.testing.assert_array_equal(bl, frames[:, K.FRAME.bl])
    np.testing.assert_array_equal([m.dbl for m in ctl], frames[:, K.FRAME.dbl])
    np.testing.assert_array_equal([m.lift for m in ctl], frames[:, K.FRAME.lift])
    np.testing.assert_array_equal([m.cell for m in ctl], frames[:, K.FRAME.cell].astype(int))
    np.testing.assert_array_equal([m.lift_reflex for m in ctl],
                                  frames[:, K.FRAME.lift_reflex] > 0.5)
    phi = np.array([m.phi for m in ctl])
    assert np.all((phi >= 0) & (phi < 1))
    assert col["obstacle_contact"].any() and col["foot_down"].any() and not col["foot_down"].all()


def _colour(prim) -> tuple[float, ...]:
    return tuple(getattr(prim.color, c) for c in "rgba")


def test_scene_is_sent_on_change_in_the_leg_frames(logged, cfg):
    """Every /scene holds the whole scene, frame-locked in the bodies' frames, and its colours
    and markers follow the frames: foot green and the stance marker on in stance, the obstacle
    yellow while touched, the range reading shown while something is in sight."""
    path, results, _ = logged
    frames = np.concatenate([r.frames for r in results])
    by_time = dict(zip([t for t, _ in decoded(path, "/leg/state")], frames, strict=True))
    starts = [t for t, m in read_all(path)["/trial"] if m["event"] == "start"]
    scenes = decoded(path, "/scene")
    seen = {"stance": 0, "touched": 0, "sight": 0}
    frame_times = sorted(by_time)
    for t, scene in scenes:
        # A trial's opening scene shows its first frame.
        f = by_time[t] if t in by_time else by_time[frame_times[np.searchsorted(frame_times, t)]]
        assert t in by_time or t in starts
        ent = {e.id: e for e in scene.entities}
        deleted = {d.id for d in scene.deletions}
        assert {"pelvis", "thigh", "shank", "foot", "belt", "obstacle0", "range"} <= set(ent)
        assert all(e.frame_locked for e in scene.entities)
        assert (ent["thigh"].frame_id, ent["shank"].frame_id, ent["foot"].frame_id,
                ent["belt"].frame_id, ent["obstacle0"].frame_id) == (
                    "thigh", "shank", "shank", "belt", "belt")
        assert ent["thigh"].timestamp.seconds * 10**9 + ent["thigh"].timestamp.nanos == t
        stance = f[K.FRAME.down] > 0.5
        assert ("stance" in ent) == stance and ("stance" in deleted) == (not stance)
        assert (_colour(ent["foot"].spheres[0]) == SC.STANCE_RGBA) == stance
        touched = f[K.FRAME.obs_found] > 0.5
        assert (_colour(ent["obstacle0"].cubes[0]) == SC.TOUCHED_RGBA) == touched
        sight = f[K.FRAME.range] >= 0
        assert ("range_hit" in ent) == sight
        seen["stance"] += stance
        seen["touched"] += touched
        seen["sight"] += sight
    assert all(n > 0 for n in seen.values()), seen  # each state occurs in these trials
    assert len(scenes) < len(frames) / 10


def _rotation(q) -> np.ndarray:
    """Rotation matrix of a foxglove.Quaternion."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _pose(translation, rotation) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = _rotation(rotation)
    out[:3, 3] = [translation.x, translation.y, translation.z]
    return out


def test_entity_sizes_are_the_models(cfg):
    """Every geom is drawn at its MJCF size: capsules as a cylinder of length 2 x half-length
    (geom_size[1]) and diameter 2 x radius (geom_size[0]) with a sphere at each end, boxes at
    2 x half-sizes, spheres at 2 x radius."""
    m = build_model(cfg)
    geom = SC.LegGeometry.from_model(m, cfg.model.unit_length)
    ent = {e.id: e for e in geom.entities}
    for name in ("thigh", "shank"):
        r, half = m.geom(name).size[:2]
        cyl, *caps = ent[name].shapes
        assert cyl.kind == "cylinder" and cyl.size == pytest.approx((2 * r, 2 * r, 2 * half))
        assert [c.kind for c in caps] == ["sphere", "sphere"]
        assert all(c.size == pytest.approx((2 * r,) * 3) for c in caps)
    assert ent["thigh"].shapes[0].size[2] == pytest.approx(0.15)  # 6 u / 2 at 5 cm a unit
    assert ent["shank"].shapes[0].size[2] == pytest.approx(0.1482)
    assert ent["foot"].shapes[0].size == pytest.approx((2 * m.geom("foot").size[0],) * 3)
    for name in ("pelvis", "belt", "obstacle0"):
        assert ent[name].shapes[0].kind == "cube"
        assert ent[name].shapes[0].size == pytest.approx(tuple(2 * m.geom(name).size))
    assert {e.id for e in geom.entities} == {m.geom(j).name for j in range(m.ngeom)} | {
        "stance", "range", "range_hit"}


def test_scene_matches_mujoco_kinematics(cfg, params):
    """Entities posed by /tf from one frame sit where MuJoCo puts the geoms."""
    from elegant_mj.sim.physics import LegPhysics

    ph = LegPhysics.build(cfg, stride_m=params.stride_m)
    ph.reset_trial(6.0)
    ph.data.qpos[ph.hip_qpos] = 0.6
    ph.data.qpos[ph.knee_qpos] = -1.1  # not exactly -2 q: the pose must use the real knee
    ph.data.qpos[ph.belt_qpos] = -0.27
    ph.forward()
    ts = np.zeros(S.N_TS)
    S.monitor_reset(ts, ph.data.sensordata, ph.idx, ph.tp)
    ts[S.MONITOR.t] = 0.5
    frame = np.zeros((1, K.N_FIELDS))
    K.write_frame(frame[0], ph.data.sensordata, ph.data.act, ph.data.qpos, ph.idx, ts,
                  ph.knee_qpos, 0.0)
    geom = SC.LegGeometry.from_physics(ph)
    enc = FrameEncoder(geom, cfg.controller.period)
    row = enc.encode(1, frame, np.array([2_500_000_000]))[0].tobytes()
    a, b = enc.bounds[0]
    tf = FrameTransforms.FromString(row[a:b])
    world = {"world": np.eye(4)}
    for x in tf.transforms:
        world[x.child_frame_id] = world[x.parent_frame_id] @ _pose(x.translation, x.rotation)
    np.testing.assert_allclose(world["shank"][:3, 3], ph.named.data.xpos["shank"], atol=1e-9)
    np.testing.assert_allclose(world["foot"][:3, 3], ph.named.data.site_xpos["foot"], atol=1e-9)
    hit = ph.named.data.site_xpos["eye"] + [ph.range(), 0, 0]
    np.testing.assert_allclose(world["range_hit"][:3, 3], hit, atol=1e-9)
    scene = SceneUpdate.FromString(SC.SceneStates(geom).message(0, 2_500_000_000))
    for e in scene.entities:
        if e.id in ("range", "range_hit", "stance"):
            continue
        prim = (list(e.cubes) + list(e.cylinders) + list(e.spheres))[0]
        pose = world[e.frame_id] @ _pose(prim.pose.position, prim.pose.orientation)
        np.testing.assert_allclose(pose[:3, 3], ph.named.data.geom_xpos[e.id], atol=1e-9,
                                   err_msg=e.id)
        mj = ph.named.data.geom_xmat[e.id].reshape(3, 3)
        np.testing.assert_allclose(pose[:3, :3], mj, atol=1e-9, err_msg=e.id)


def test_several_obstacles_each_turn_yellow_while_touched(cfg):
    """A course of three obstacles: the scene shows all three, and contact goes to the one
    under the foot."""
    course = [Obstacle(1.0), Obstacle(0.6, gap_u=3.0), Obstacle(1.2, gap_u=4.0)]
    m = build_model(cfg, course)
    geom = SC.LegGeometry.from_model(m, cfg.model.unit_length)
    assert [o[0] for o in geom.obstacles] == ["obstacle0", "obstacle1", "obstacle2"]
    d = mujoco.MjData(m)
    frames = np.zeros((3, K.N_FIELDS))
    frames[:, K.FRAME.obs_found] = 1.0
    for i, (name, lo, hi) in enumerate(geom.obstacles):
        # Slide the belt so that obstacle i's middle is under the foot (q = knee = 0).
        frames[i, K.FRAME.belt_x] = geom.hip[0] - geom.belt[0] - (lo + hi) / 2
        d.qpos[m.joint("belt").qposadr[0]] = frames[i, K.FRAME.belt_x]
        mujoco.mj_forward(m, d)
        assert abs(d.geom(name).xpos[0] - d.site("foot").xpos[0]) < 1e-9
    np.testing.assert_array_equal(SC.touched_obstacle(geom, frames), [0, 1, 2])
    states = SC.SceneStates(geom)
    keys = SC.scene_keys(geom, frames)
    for i, key in enumerate(keys):
        scene = SceneUpdate.FromString(states.message(int(key), 0))
        colours = {e.id: _colour(e.cubes[0]) for e in scene.entities
                   if e.id.startswith("obstacle")}
        assert set(colours) == {"obstacle0", "obstacle1", "obstacle2"}
        assert [c == SC.TOUCHED_RGBA for c in colours.values()] == [j == i for j in range(3)]
    frames[:, K.FRAME.obs_found] = 0.0
    assert (SC.touched_obstacle(geom, frames) == -1).all()


def test_reflex_weights_trial_and_metadata(logged):
    path, results, weights = logged
    logs = decoded(path, "/reflex")
    expected = [(k + 1, r) for k, res in enumerate(results) for r in res.reflexes]
    assert len(logs) == len(expected)
    for (_, log), (trial, r) in zip(logs, expected, strict=True):
        assert log.level == Log.Level.WARNING
        assert log.name == f"reflex.{r['kind']}"
        assert f"trial {trial}, cycle {r['cycle']}" in log.message
    msgs = read_all(path)
    logged_trials = [w["trial"] for _, w in msgs["/weights"]]
    assert logged_trials == _changed_weights(weights)  # only when they change
    for _, w in msgs["/weights"]:
        k = w["trial"] - 1
        flat = [w[f"w{i:02d}"] for i in range(len(weights[k]))]
        np.testing.assert_array_equal(flat, weights[k])
        np.testing.assert_array_equal(MS.weights_from_message(w), weights[k])
        assert not any(isinstance(v, list | dict) for v in w.values())
    ends = [m for _, m in msgs["/trial"] if m["event"] == "end"]
    for k, (m, res) in enumerate(zip(ends, results, strict=True)):
        assert (m["trial"], m["outcome"], m["error"]) == (k + 1, res.outcome, res.error)
        assert m["footfalls"] == res.footfalls and m["d0"] == res.d0
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name for a in reader.iter_attachments()}
    assert {"config", "run", "versions", "trials"} <= set(meta)
    assert meta["run"]["seed"] == "7" and meta["run"]["log_every"] == "10"
    assert meta["run"]["frame_rate_hz"] == "50"
    assert meta["config"]["trial.scale"] == json.dumps(Config().trial.scale)
    assert meta["versions"]["foxglove-sdk"] and meta["versions"]["numpy"] == np.__version__
    assert {"config.toml", "calibration.json"} <= attachments


def test_info_prints_topics_trials_and_reflexes(logged, capsys):
    path, results, _ = logged
    LI.print_info(path)
    out = capsys.readouterr().out
    assert "state: complete" in out and "mcap-python" in out
    for topic in SCHEMAS:
        assert topic in out
    assert f"trials: {N_TRIALS} ({N_TRIALS} complete)" in out
    assert "missing trials: none" in out
    n = sum(len(r.reflexes) for r in results)
    assert f"reflex events: {n}" in out
    li = LI.info(path)
    assert [r["kind"] for r in li.reflexes] == [r["kind"] for res in results
                                                for r in res.reflexes]


def test_info_names_missing_trials(logged, tmp_path, cfg, capsys):
    _, results, weights = logged
    out = tmp_path / "gap.mcap"
    with McapRunLogger(out, cfg) as lg:
        for k in (1, 3):
            lg.trial(k, results[k - 1], weights[k - 1])
    li = LI.info(out)
    assert li.missing == [2]
    LI.print_info(out)
    assert "MISSING trials: 2 (1 of 1..3)" in capsys.readouterr().out


def _no_partials(folder: Path) -> None:
    assert not list(folder.rglob("*.partial"))


@pytest.mark.parametrize(("content", "message"), [
    (None, "does not exist"), (b"", "is empty"), (b"\x89MCA", "shorter than the MCAP magic"),
    (b"not an mcap file at all", "not an MCAP file (bad magic)"),
    (bytes(range(256)) * 40, "not an MCAP file (bad magic)"),
    ("dir", "is a directory, not an MCAP file")])
def test_bad_files_give_one_line_errors(tmp_path, content, message):
    path = tmp_path / "bad.mcap"
    if content == "dir":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    before = path.read_bytes() if path.is_file() else None
    for call in (lambda: LI.info(path), lambda: RC.recover(path, tmp_path / "out.mcap")):
        with pytest.raises(LogFileError) as err:
            call()
        assert isinstance(err.value, ElegantError)  # the CLI prints it as one line, exit 2
        assert "\n" not in str(err.value) and str(path) in str(err.value)
        assert message in str(err.value)
    assert (path.read_bytes() if path.is_file() else None) == before
    assert not (tmp_path / "out.mcap").exists()
    _no_partials(tmp_path)


def test_recover_refuses_bad_outputs(logged, tmp_path):
    src = tmp_path / "in.mcap"
    shutil.copy(logged[0], src)
    data = src.read_bytes()
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = [(src, "OUT must differ from IN"), (tmp_path / "adir", "is a directory"),
             (tmp_path / "afile" / "out.mcap", "is not a folder"),
             (tmp_path / "nowhere" / "out.mcap", "does not exist"),
             (Path("/proc/self/out.mcap"), "cannot write /proc/self/out.mcap")]
    for out, message in cases:
        with pytest.raises(LogFileError, match=message) as err:
            RC.recover(src, out, quiet=True)
        assert "\n" not in str(err.value)
    assert src.read_bytes() == data and (tmp_path / "afile").read_text() == "x"
    assert list((tmp_path / "adir").iterdir()) == []
    _no_partials(tmp_path)


def test_cli_errors_are_one_line_and_exit_2(logged, tmp_path):
    """Through the command line, including a reader that closes the pipe early."""
    bad = tmp_path / "short.mcap"
    bad.write_bytes(b"\x89MC")
    for args in (["log", "info", str(bad)], ["log", "info", str(tmp_path)],
                 ["log", "recover", str(logged[0]), str(tmp_path)]):
        r = subprocess.run([sys.executable, "-m", "elegant_mj", *args], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and r.stdout == "", (args, r.stdout)
        assert r.stderr.count("\n") == 1 and r.stderr.startswith("elegant-mj: error: ")
    proc = subprocess.Popen([sys.executable, "-m", "elegant_mj", "log", "info",
                             str(logged[0])], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # like `| head` exiting before the output is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 2
    assert err.count("\n") == 1 and err.startswith("elegant-mj: error: ") and "pipe" in err


def test_recover_truncated_files(logged, tmp_path):
    """Cut anywhere, the file is rewritten into a valid one holding a prefix of the messages:
    every trial whose chunk is whole (a trial is flushed as its own chunk)."""
    path = logged[0]
    data = path.read_bytes()
    with open(path, "rb") as fh:
        chunks = sorted(make_reader(fh).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= N_TRIALS
    full = sum(len(v) for v in read_all(path).values())
    mid = [c.chunk_start_offset + c.chunk_length // 2 for c in chunks[1:3]]
    kept = []
    for cut in (*mid, len(data) - 100, len(data)):
        src = tmp_path / f"cut{cut}.mcap"
        src.write_bytes(data[:cut])
        dst = tmp_path / f"fixed{cut}.mcap"
        res = RC.recover(src, dst, quiet=True)
        msgs = read_all(dst)
        n = sum(len(v) for v in msgs.values())
        assert n == res["messages"] <= full
        kept.append(n)
        if cut in mid:  # the trials before the torn chunk, whole
            whole = mid.index(cut) + 1
            ends = [m["trial"] for _, m in msgs["/trial"] if m["event"] == "end"]
            assert ends == list(range(1, whole + 1))
            assert len(msgs["/leg/state"]) == sum(len(r.frames) for r in logged[1][:whole])
        if cut < len(data):  # read through, not by the (missing) summary
            li = LI.info(src)
            assert not li.complete and "recover" in LI.format_info(li)
            assert li.messages == n
    assert kept[0] > 0 and kept == sorted(kept) and kept[-1] == full
    # Both ways of reading agree on the trials of the file that only lacks its footer.
    whole, cut = LI.info(path), LI.info(tmp_path / f"cut{len(data) - 100}.mcap")
    assert whole.complete and whole.trials == cut.trials and whole.reflexes == cut.reflexes
    with open(tmp_path / f"fixed{len(data)}.mcap", "rb") as fh:
        meta = {m.name for m in make_reader(fh).iter_metadata()}
    assert {"config", "run", "versions", "trials", "recovery"} <= meta


def test_close_after_errors_leaves_a_valid_file(logged, tmp_path, cfg):
    """An exception inside `with`, and one in the middle of a trial's writing, both end in a
    valid file, and logging goes on after the second."""
    _path, results, weights = logged
    out = tmp_path / "err.mcap"
    with pytest.raises(RuntimeError, match="boom"), McapRunLogger(out, cfg) as lg:
        lg.trial(1, results[0], weights[0])
        raise RuntimeError("boom")
    assert len(read_all(out)["/trial"]) == 2

    out2 = tmp_path / "torn.mcap"
    lg = McapRunLogger(out2, cfg)
    lg.trial(1, results[0], weights[0])
    real = lg._w.add_block

    def failing(block):  # the writer fails on trial 2 (a full disk, say)
        raise OSError("disk full")

    lg._w.add_block = failing
    with pytest.raises(OSError, match="disk full"):
        lg.trial(2, results[1], weights[1])
    lg._w.add_block = real
    lg.trial(3, results[2], weights[2])
    lg.close()
    # A trial is one block: all of it is in the file or none.
    trials = [(m["trial"], m["event"]) for _, m in read_all(out2)["/trial"]]
    assert trials == [(1, "start"), (1, "end"), (3, "start"), (3, "end")]
    assert LI.info(out2).complete


def test_resume_continues_the_old_log(logged, tmp_path, cfg):
    path, results, weights = logged
    out = tmp_path / "log.mcap"
    with McapRunLogger(out, cfg) as lg:
        for k in range(2):
            lg.trial(k + 1, results[k], weights[k])
    # Cut the old log's footer off, as a kill would; the resumed run logs trial 3.
    out.write_bytes(out.read_bytes()[:-200])
    with McapRunLogger(out, cfg) as lg:
        lg.trial(3, results[2], weights[2])
    assert not out.with_name("log.mcap.prev").exists()
    trials = [(m["trial"], m["event"]) for _, m in read_all(out)["/trial"]]
    assert trials == [(1, "start"), (1, "end"), (2, "start"), (2, "end"), (3, "start"),
                      (3, "end")]
    direct = read_all(path)
    for topic in ("/weights", "/leg/state", "/trial"):
        assert read_all(out)[topic] == direct[topic], topic
    # A fresh run (trial 1 again) does not keep the old trials.
    with McapRunLogger(out, cfg) as lg:
        lg.trial(1, results[0], weights[0])
    assert [m["trial"] for _, m in read_all(out)["/trial"]] == [1, 1]


def _learn_run(cfg: Config, out: Path, trials: int, calibration, resume: bool = False,
               log: bool = True) -> None:
    from elegant_mj.sim.runner import learn

    c = Config()
    c.run.trials = trials
    lg = McapRunLogger(out / "log.mcap", c, calibration=calibration) if log else None
    try:
        learn(c, out, resume=resume, calibration=calibration, logger=lg)
    finally:
        if lg is not None:
            lg.close()


@pytest.mark.parametrize("case", ["log behind by one", "log never written"])
def test_resume_rebuilds_trials_the_log_lacks(tmp_path, cfg, calibration, case):
    """trials.jsonl has trials the log lacks (SIGTERM between the two writes, or a first
    `--mcap` on resume): the resumed log holds every trial of trials.jsonl, in order, exactly
    as an uninterrupted run's log does."""
    straight = tmp_path / "straight"
    _learn_run(cfg, straight, 4, calibration)
    run = tmp_path / "run"
    _learn_run(cfg, run, 3, calibration, log=case != "log never written")
    if case == "log behind by one":
        short = tmp_path / "short"
        _learn_run(cfg, short, 2, calibration)
        shutil.copy(short / "log.mcap", run / "log.mcap")  # the log stopped one trial short
    assert (run / "trials.jsonl").read_text().count("\n") == 3
    _learn_run(cfg, run, 4, calibration, resume=True)
    assert (run / "trials.jsonl").read_text() == (straight / "trials.jsonl").read_text()
    got, want = read_all(run / "log.mcap"), read_all(straight / "log.mcap")
    assert [m["trial"] for _, m in got["/trial"]] == [1, 1, 2, 2, 3, 3, 4, 4]
    for topic in ("/trial", "/leg/state", "/controller", "/tf", "/scene", "/weights",
                  "/reflex"):
        assert got.get(topic) == want.get(topic), topic
    assert LI.info(run / "log.mcap").missing == []


def test_layout_uses_logged_topics():
    layout = json.loads(layout_json())
    panels = layout["configById"]
    kinds = {key.split("!")[0] for key in panels}
    assert {"3D", "Plot", "RosOut", "RawMessages"} <= kinds
    for key, panel in panels.items():
        assert panel["lichtblickPanelTitle"] == panel["foxglovePanelTitle"], key
    paths = [p["value"] for cfg in panels.values() for p in cfg.get("paths", [])]
    for field in ("/leg/state.q", "/leg/state.H", "/controller.bl"):
        assert field in paths
    assert panels["RosOut!reflex"]["topicToRender"] == "/reflex"
    three = panels["3D!leg"]
    assert three["topics"]["/scene"]["visible"] and three["followTf"] == "world"
    assert three["scene"]["transforms"]["enablePreloading"] is True
    fields = {f[0] for f in MS.LEG_STATE_FIELDS} | {f[0] for f in MS.CONTROLLER_FIELDS}
    for path in paths:
        topic, _, field = path.rpartition(".")
        assert topic in SCHEMAS
        if topic in ("/leg/state", "/controller"):
            assert field in fields


def test_episode_api_with_a_stepped_physics(tmp_path, cfg, params):
    """A dm_control-style episode: frames written from the physics after each step."""
    from elegant_mj.sim.physics import LegPhysics

    ph = LegPhysics.build(cfg, stride_m=params.stride_m)
    ph.reset_trial(2.0)
    d = ph.data.ptr
    ts, ff, rf = np.zeros(S.N_TS), np.zeros(S.MAX_FOOTFALLS), np.zeros((S.MAX_REFLEXES, 3))
    S.monitor_reset(ts, d.sensordata, ph.idx, ph.tp)
    rows = []
    for k in range(400):
        d.ctrl[ph.muscle_id] = params.amp if (k // 150) % 2 else 0.0
        d.ctrl[ph.belt_id] = -cfg.model.belt_speed * cfg.model.unit_length
        mujoco.mj_step(ph.model.ptr, d)
        S.monitor_step(d.sensordata, d.act_dot, ph.idx, ph.tp, ts, ff, rf)
        if (k + 1) % 5 == 0:
            f = np.full(K.N_FIELDS, np.nan)  # no controller: its fields stay NaN
            K.write_frame(f, d.sensordata, d.act, d.qpos, ph.idx, ts, ph.knee_qpos,
                          float(d.ctrl[ph.muscle_id]))
            f[K.FRAME.cell] = -1.0
            rows.append(f)
    frames = np.array(rows)
    assert frames.shape == (80, K.N_FIELDS)
    reflexes = [{"kind": "pp", "t": 0.4, "cycle": 0}]
    out = tmp_path / "ep.mcap"
    with McapRunLogger(out, cfg, source="rollout") as lg:
        lg.episode(1, frames, reflexes=reflexes, summary={"return": float("nan")},
                   kind="episode")
        lg.episode(2, frames[:10])  # reflexes None: read from the frames' reflex column
    msgs = read_all(out)
    assert len(msgs["/leg/state"]) == 90 and len(msgs["/tf"]) == 92
    assert len(msgs["/reflex"]) == 1
    end = next(m for _, m in msgs["/trial"] if m["event"] == "end")
    assert end["kind"] == "episode" and end["return"] is None and end["pp"] == 1
    ctl = [m for _, m in decoded(out, "/controller")]
    assert np.isnan(ctl[0].bl) and ctl[0].cell == -1


def test_experiment_units_write_a_log_per_run(tmp_path, cfg, calibration):
    from elegant_mj.experiments import units

    c = Config()
    c.run.trials = 1
    c.log.mcap = True
    spec = units.unit_spec(c, tmp_path, "run0")
    units.run_unit(spec)
    assert len(read_all(tmp_path / "run0" / "log.mcap")["/trial"]) == 2


def test_bench_paths(cfg, calibration, params, tmp_path):
    """The bench logs what a learning run logs: its message count and bytes per simulated
    second are those of the same trials logged here (the file size to within the 2 % that
    metadata such as versions may vary)."""
    paths = bench_logging_paths(cfg, calibration, trials=2)
    assert set(paths) == {"logging", "logging_bytes_per_sim_s", "logging_messages_per_run",
                          "logging_overhead_fraction", "logging_cpu_overhead_fraction"}
    steps_per_s = paths["logging"]()
    runner = TrialRunner(cfg, params, log_every=log_every_for(cfg))
    out = tmp_path / "same.mcap"
    steps = 0
    with McapRunLogger(out, cfg, calibration=calibration, resume=False, source="bench") as lg:
        for i in range(2):
            res = runner.run(d0_for_trial(cfg, 0, i))
            lg.trial(i + 1, res, runner.weights)
            steps += res.physics_steps
    li = LI.info(out)
    assert paths["logging_messages_per_run"]() == li.messages
    per_s = li.size / (steps * cfg.model.timestep)
    assert paths["logging_bytes_per_sim_s"]() == pytest.approx(per_s, rel=0.02)
    assert 0.8 * 35.2e3 < per_s < 1.2 * 35.2e3  # measured 35.2 kB per simulated second
    assert np.isfinite(steps_per_s)
    for name in ("logging_overhead_fraction", "logging_cpu_overhead_fraction"):
        assert -1.0 < paths[name]() < 10.0, name  # a share of the unlogged runs' time


# ---- crash safety, in a subprocess -------------------------------------------------------------
def _learn(out: Path, trials: int = 50, resume: bool = False) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "elegant_mj", "learn", "--mcap", "--trials", str(trials),
         "--out", str(out), "--quiet", *(["--resume"] if resume else [])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))


def _wait_for_trials(proc: subprocess.Popen, out: Path, n: int, timeout: float = 120.0) -> int:
    """Wait until trials.jsonl has at least n lines; return how many it has."""
    path = out / "trials.jsonl"
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail(f"learn ended early: {proc.communicate()[1]}")
        if path.exists():
            lines = path.read_text().count("\n")
            if lines >= n:
                return lines
        time.sleep(0.02)
    proc.kill()
    pytest.fail("learn made no progress")


def _complete_trials(path: Path) -> list[int]:
    return [m["trial"] for _, m in read_all(path)["/trial"] if m["event"] == "end"]


def test_sigterm_leaves_a_valid_file_and_resume_completes_it(tmp_path, calibration):
    out = tmp_path / "run"
    proc = _learn(out)
    _wait_for_trials(proc, out, 3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err  # 128 + SIGTERM
    done = (out / "trials.jsonl").read_text().count("\n")
    # The log has every trial of trials.jsonl, but for one if the signal came between the two.
    assert 3 <= done < 50
    assert done - 1 <= len(_complete_trials(out / "log.mcap")) <= done
    proc = _learn(out, trials=done + 2, resume=True)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert _complete_trials(out / "log.mcap") == list(range(1, done + 3))
    r = subprocess.run([sys.executable, "-m", "elegant_mj", "log", "info",
                        str(out / "log.mcap")], capture_output=True, text=True, timeout=120)
    assert "missing trials: none" in r.stdout and f"trials: {done + 2} (" in r.stdout


def test_kill_9_then_recover(tmp_path, calibration):
    from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded

    out = tmp_path / "run"
    proc = _learn(out)
    _wait_for_trials(proc, out, 3)
    proc.kill()
    proc.communicate(timeout=60)
    done = (out / "trials.jsonl").read_text().count("\n")
    log = out / "log.mcap"
    data = log.read_bytes()
    assert data[-8:] != b"\x89MCAP0\r\n"  # no footer and closing magic
    # So the strict reader fails on the cut tail: at a record boundary it runs off the end of
    # the file; inside a record it reads a length the file cannot hold.
    with open(log, "rb") as fh:
        with pytest.raises((EndOfFile, RecordLengthLimitExceeded)):
            for _ in StreamReader(fh, validate_crcs=True).records:
                pass
    assert not LI.info(log).complete
    r = subprocess.run([sys.executable, "-m", "elegant_mj", "log", "recover", str(log),
                        str(tmp_path / "fixed.mcap")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    # Every trial whose line reached trials.jsonl before the kill is in the log, except at most
    # the one being written (trials.jsonl is written first).
    got = _complete_trials(tmp_path / "fixed.mcap")
    assert got == list(range(1, len(got) + 1)) and done - 1 <= len(got) <= done
    shutil.rmtree(out)


def test_a_log_on_a_terminal_is_refused_naming_it(cfg):
    # Through the Python API a log path can be a device; the writer needs a seekable file,
    # and a pty slave ended in "Illegal seek" from inside the writer, naming nothing.
    master, slave = os.openpty()
    try:
        name = os.ttyname(slave)
        with pytest.raises(LogFileError, match=f"cannot log to {name}: not a regular file"):
            McapRunLogger(name, cfg)
    finally:
        os.close(slave)
        os.close(master)
