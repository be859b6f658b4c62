"""MCAP logs: read back with the mcap reader and protobuf decoders, and crash safety.

A few trials are logged once per module (in process, sharing the compiled loop); the files are
checked for schema names, message counts, per-channel increasing log times, field values against
the frames they came from, the scene against MuJoCo's own kinematics, and the trial layout. The
crash tests run `elegant-mj learn --mcap` in a subprocess and stop it with SIGTERM or kill -9.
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

import numpy as np
import pytest
from elegant_mj.foxglove import layout_json
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

from elegant_mj.bench.logging_path import bench_logging_paths
from elegant_mj.config import Config
from elegant_mj.errors import ElegantError
from elegant_mj.logs import mcap_log as ML
from elegant_mj.logs import mcap_tools as MT
from elegant_mj.sim import kernel as K
from elegant_mj.sim import sensing as S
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
    runner = TrialRunner(cfg, params, log_every=ML.log_every_for(cfg))
    results, weights = [], []
    with ML.McapRunLogger(path, cfg, calibration={"stride_m": params.stride_m}, seed=7) as lg:
        for i in range(N_TRIALS):
            res = runner.run(d0_for_trial(cfg, 0, i))
            lg.trial(i + 1, res, runner.weights)
            results.append(res)
            weights.append(runner.weights.copy())
    assert any(r.reflexes for r in results), "the test needs a trial with a reflex"
    return path, results, weights


def test_schemas_counts_and_summary(logged):
    path, results, _ = logged
    with open(path, "rb") as fh:
        summary = make_reader(fh, validate_crcs=True).get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == SCHEMAS
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    frames = sum(len(r.frames) for r in results)
    assert frames > 0
    for topic in ("/scene", "/tf", "/leg/state", "/controller"):
        assert counts[topic] == frames
    assert counts["/trial"] == 2 * N_TRIALS
    assert counts["/weights"] == N_TRIALS
    assert counts["/reflex"] == sum(len(r.reflexes) for r in results)
    assert summary.statistics.message_count == sum(counts.values())
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)


def test_stream_reader_and_message_indexes(logged):
    """Strict streaming read (magic, CRCs, footer), and every message index entry points at a
    message of its channel and time."""
    import struct

    import zstandard
    from mcap.records import Chunk, Footer, MessageIndex

    path = logged[0]
    raw = b""
    checked = 0
    with open(path, "rb") as fh:
        records = list(StreamReader(fh, emit_chunks=True, validate_crcs=True).records)
    assert isinstance(records[-1], Footer)
    for rec in records:
        if isinstance(rec, Chunk):
            raw = zstandard.decompress(rec.data, max_output_size=rec.uncompressed_size)
        elif isinstance(rec, MessageIndex):
            for t, off in rec.records:
                op, _, ch, _, log_time, _ = struct.unpack_from("<BQHIQQ", raw, off)
                assert (op, ch, log_time) == (5, rec.channel_id, t)
                checked += 1
    assert checked > 100


def test_log_time_is_simulation_time_and_trials_do_not_overlap(logged):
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
        assert ends[k] - starts[k] == round(res.physics_steps * Config().model.timestep * 1e9)
        if k:
            assert starts[k] >= ends[k - 1] + 1_000_000_000
            assert starts[k] % 1_000_000_000 == 0
    # Frames of trial k lie inside its [start, end] and carry its index.
    states = decoded(path, "/leg/state")
    for t, st in states:
        k = st.trial - 1
        assert starts[k] < t <= ends[k]
        assert t == starts[k] + round(st.t * 1e9)
    assert ends[-1] < 200e9  # simulated seconds, not a wall-clock epoch


def test_flat_fields_match_frames(logged, cfg):
    path, results, _ = logged
    frames = np.concatenate([r.frames for r in results])
    st = [m for _, m in decoded(path, "/leg/state")]
    ctl = [m for _, m in decoded(path, "/controller")]
    col = {n: np.array([getattr(m, n) for m in st]) for n in
           ("q", "qdot", "knee", "flex", "H", "foot_z", "foot_down", "belt_x", "belt_v",
            "range", "distance", "obstacle_contact", "obstacle_force")}
    np.testing.assert_array_equal(col["q"], frames[:, K.F_Q])
    np.testing.assert_array_equal(col["qdot"], frames[:, K.F_QDOT])
    np.testing.assert_array_equal(col["flex"], frames[:, K.F_FLEX])
    np.testing.assert_allclose(col["H"], frames[:, K.F_FOOT_Z] / cfg.model.unit_length)
    np.testing.assert_array_equal(col["foot_down"], frames[:, K.F_DOWN] > 0.5)
    np.testing.assert_array_equal(col["belt_v"], frames[:, K.F_BELT_V])
    np.testing.assert_array_equal(col["range"], frames[:, K.F_RANGE])
    np.testing.assert_array_equal(col["obstacle_contact"], frames[:, K.F_OBS_FOUND] > 0.5)
    bl = np.array([m.bl for m in ctl])
    np.testing.assert_array_equal(bl, frames[:, K.F_BL])
    np.testing.assert_array_equal([m.dbl for m in ctl], frames[:, K.F_DBL])
    np.testing.assert_array_equal([m.lift for m in ctl], frames[:, K.F_LIFT])
    np.testing.assert_array_equal([m.cell for m in ctl], frames[:, K.F_CELL].astype(int))
    np.testing.assert_array_equal([m.lift_reflex for m in ctl], frames[:, K.F_LIFT_REFLEX] > 0.5)
    phi = np.array([m.phi for m in ctl])
    assert np.all((phi >= 0) & (phi < 1))
    assert col["obstacle_contact"].any() and col["foot_down"].any() and not col["foot_down"].all()


def test_scene_tf_and_colours(logged):
    path, results, _ = logged
    frames = np.concatenate([r.frames for r in results])
    scenes = decoded(path, "/scene")
    ids = [e.id for e in scenes[0][1].entities]
    assert ids == ["pelvis", "thigh", "shank", "foot", "belt", "obstacle0", "range"]
    for (t, scene), f in zip(scenes, frames, strict=True):
        ent = {e.id: e for e in scene.entities}
        assert ent["thigh"].timestamp.seconds * 10**9 + ent["thigh"].timestamp.nanos == t
        assert ent["thigh"].frame_id == "world"
        touched = tuple(getattr(ent["obstacle0"].cubes[0].color, c) for c in "rgba")
        assert (touched == ML.TOUCHED_RGBA) == (f[K.F_OBS_FOUND] > 0.5)
        foot = tuple(getattr(ent["foot"].spheres[0].color, c) for c in "rgba")
        assert (foot == ML.STANCE_RGBA) == (f[K.F_DOWN] > 0.5)
        assert ent["thigh"].cylinders[0].top_scale == 1.0
    tfs = decoded(path, "/tf")
    pairs = [(x.parent_frame_id, x.child_frame_id) for x in tfs[0][1].transforms]
    assert pairs == [("world", "hip"), ("hip", "knee"), ("knee", "foot"), ("world", "belt")]
    q = np.array([2 * np.arctan2(-m.transforms[0].rotation.y, m.transforms[0].rotation.w)
                  for _, m in tfs])
    np.testing.assert_allclose(q, frames[:, K.F_Q], atol=1e-12)


def _rotation(q) -> np.ndarray:
    """Rotation matrix of a foxglove.Quaternion."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_scene_matches_mujoco_kinematics(cfg, params):
    """Entities and transforms posed from a frame agree with MuJoCo's own world poses."""
    from elegant_mj.sim.physics import LegPhysics

    ph = LegPhysics.build(cfg, stride_m=params.stride_m)
    ph.reset_trial(6.0)
    ph.data.qpos[ph.hip_qpos] = 0.6
    ph.data.qpos[ph.knee_qpos] = -1.1  # not exactly -2 q: the pose must use the real knee
    ph.data.qpos[ph.belt_qpos] = -0.27
    ph.forward()
    ts = np.zeros(S.N_TS)
    S.monitor_reset(ts, ph.data.sensordata, ph.idx, ph.tp)
    ts[S.TS_T] = 0.5
    frame = np.zeros((1, K.N_FIELDS))
    K.write_frame(frame[0], ph.data.sensordata, ph.data.act, ph.data.qpos, ph.idx, ts,
                  ph.knee_qpos, 0.0)
    geom = ML.LegGeometry.from_physics(ph)
    enc = ML._Encoder(geom, cfg.controller.period, {t: i + 1 for i, t in enumerate(ML.TOPICS)})
    block = enc.encode(1, frame, np.array([2_500_000_000]))
    row = block.rows[0].tobytes()
    payload = [row[o + MT.MESSAGE_HEADER:e] for o, e in
               zip(block.offsets, [*block.offsets[1:], len(row)], strict=True)]
    scene = ML.SceneUpdate.FromString(payload[0])
    xpos = ph.named.data.geom_xpos
    for e in scene.entities:
        prim = (list(e.cubes) + list(e.cylinders) + list(e.spheres) + list(e.arrows))[0]
        p = prim.pose.position
        if e.id == "range":
            want = ph.named.data.site_xpos["eye"]
            assert prim.shaft_length + prim.head_length == pytest.approx(ph.range(), abs=1e-12)
        else:
            want = xpos[e.id]
        np.testing.assert_allclose([p.x, p.y, p.z], want, atol=1e-9, err_msg=e.id)
        if e.id in ("thigh", "shank"):
            o = prim.pose.orientation
            axis = _rotation(o)[:, 2]
            mj_axis = ph.named.data.geom_xmat[e.id].reshape(3, 3)[:, 2]
            assert abs(np.dot(axis, mj_axis)) == pytest.approx(1.0, abs=1e-9)
    tf = ML.FrameTransforms.FromString(payload[1])
    pose = np.eye(4)
    for x in tf.transforms[:3]:
        step = np.eye(4)
        r = x.rotation
        step[:3, :3] = _rotation(r)
        step[:3, 3] = [x.translation.x, x.translation.y, x.translation.z]
        pose = pose @ step
        if x.child_frame_id == "knee":
            np.testing.assert_allclose(pose[:3, 3], ph.named.data.xpos["shank"], atol=1e-9)
    np.testing.assert_allclose(pose[:3, 3], ph.named.data.site_xpos["foot"], atol=1e-9)
    assert tf.transforms[3].translation.x == pytest.approx(-0.27)


def test_reflex_weights_trial_and_metadata(logged):
    path, results, weights = logged
    logs = decoded(path, "/reflex")
    expected = [(k + 1, r) for k, res in enumerate(results) for r in res.reflexes]
    assert len(logs) == len(expected)
    for (_, log), (trial, r) in zip(logs, expected, strict=True):
        assert log.level == ML.Log.Level.WARNING
        assert log.name == f"reflex.{r['kind']}"
        assert f"trial {trial}, cycle {r['cycle']}" in log.message
    msgs = read_all(path)
    for k, (_, w) in enumerate(msgs["/weights"]):
        assert w["trial"] == k + 1
        flat = [w[f"w{i:02d}"] for i in range(len(weights[k]))]
        np.testing.assert_array_equal(flat, weights[k])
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
    assert meta["run"]["seed"] == "7" and meta["run"]["log_every"] == "5"
    assert meta["config"]["trial.scale"] == json.dumps(Config().trial.scale)
    assert meta["versions"]["mcap"] and meta["versions"]["numpy"] == np.__version__
    assert {"config.toml", "calibration.json"} <= attachments


def test_info_prints_topics_trials_and_reflexes(logged, capsys):
    path, results, _ = logged
    MT.print_info(path)
    out = capsys.readouterr().out
    assert "state: complete" in out
    for topic in SCHEMAS:
        assert topic in out
    assert f"trials: {N_TRIALS} ({N_TRIALS} complete)" in out
    n = sum(len(r.reflexes) for r in results)
    assert f"reflex events: {n}" in out
    li = MT.info(path)
    assert [r["kind"] for r in li.reflexes] == [r["kind"] for res in results
                                                for r in res.reflexes]


@pytest.mark.parametrize("content", [None, b"", b"not an mcap file at all"])
def test_bad_files_give_one_line_errors(tmp_path, content):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    for call in (lambda: MT.info(path), lambda: MT.recover(path, tmp_path / "out.mcap")):
        with pytest.raises(ElegantError) as err:
            call()
        assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_recover_truncated_files(logged, tmp_path):
    """Cut anywhere, the file is rewritten into a valid one holding a prefix of the messages."""
    path = logged[0]
    data = path.read_bytes()
    full = sum(len(v) for v in read_all(path).values())
    kept = []
    for cut in (len(data) // 3, len(data) // 2, len(data) - 100, len(data)):
        src = tmp_path / f"cut{cut}.mcap"
        src.write_bytes(data[:cut])
        dst = tmp_path / f"fixed{cut}.mcap"
        res = MT.recover(src, dst, quiet=True)
        msgs = read_all(dst)
        n = sum(len(v) for v in msgs.values())
        assert n == res["messages"] <= full
        kept.append(n)
        if cut < len(data):  # read through, not by the (missing) summary
            li = MT.info(src)
            assert not li.complete and "recover" in MT.format_info(li)
            assert li.messages == n
    assert kept[0] > 0 and kept == sorted(kept) and kept[-1] == full
    # Both ways of reading agree on the trials of the file that only lacks its footer.
    whole, cut = MT.info(path), MT.info(tmp_path / f"cut{len(data) - 100}.mcap")
    assert whole.complete and whole.trials == cut.trials and whole.reflexes == cut.reflexes


def test_close_after_errors_leaves_a_valid_file(logged, tmp_path, cfg):
    """An exception inside `with`, and a batch torn by a failing write, both end valid."""
    _path, results, weights = logged
    out = tmp_path / "err.mcap"
    with pytest.raises(RuntimeError), ML.McapRunLogger(out, cfg) as lg:
        lg.trial(1, results[0], weights[0])
        raise RuntimeError("boom")
    assert len(read_all(out)["/trial"]) == 2

    out2 = tmp_path / "torn.mcap"
    lg = ML.McapRunLogger(out2, cfg)
    lg.trial(1, results[0], weights[0])
    commit = lg._w._commit

    def half(data):  # the OS takes half the batch, then the write fails
        lg._w._f.write(bytes(data[: len(data) // 2]))
        raise KeyboardInterrupt

    lg._w._commit = half
    with pytest.raises(KeyboardInterrupt):
        lg.trial(2, results[1], weights[1])
    lg._w._commit = commit
    lg.trial(3, results[2], weights[2])  # logging goes on after the torn batch
    lg.close()
    msgs = read_all(out2)
    assert [m["trial"] for _, m in msgs["/trial"]] == [1, 1, 3, 3]


def test_resume_continues_the_old_log(logged, tmp_path, cfg):
    path, results, weights = logged
    out = tmp_path / "log.mcap"
    with ML.McapRunLogger(out, cfg) as lg:
        for k in range(2):
            lg.trial(k + 1, results[k], weights[k])
    # Cut the old log's footer off, as a kill would; the resumed run logs trial 3.
    out.write_bytes(out.read_bytes()[:-200])
    with ML.McapRunLogger(out, cfg) as lg:
        lg.trial(3, results[2], weights[2])
    assert not out.with_name("log.mcap.prev").exists()
    trials = [(m["trial"], m["event"]) for _, m in read_all(out)["/trial"]]
    assert trials == [(1, "start"), (1, "end"), (2, "start"), (2, "end"), (3, "start"),
                      (3, "end")]
    direct = read_all(path)
    assert [w for _, w in read_all(out)["/weights"]] == [w for _, w in direct["/weights"]]
    # A fresh run (trial 1 again) does not keep the old trials.
    with ML.McapRunLogger(out, cfg) as lg:
        lg.trial(1, results[0], weights[0])
    assert [m["trial"] for _, m in read_all(out)["/trial"]] == [1, 1]


def test_layout_uses_logged_topics():
    layout = json.loads(layout_json())
    panels = layout["configById"]
    kinds = {key.split("!")[0] for key in panels}
    assert {"3D", "Plot", "RosOut", "RawMessages"} <= kinds
    paths = [p["value"] for cfg in panels.values() for p in cfg.get("paths", [])]
    for field in ("/leg/state.q", "/leg/state.H", "/controller.bl"):
        assert field in paths
    assert panels["RosOut!reflex"]["topicToRender"] == "/reflex"
    assert "/scene" in panels["3D!leg"]["topics"]
    fields = {f[0] for f in ML.LEG_STATE_FIELDS} | {f[0] for f in ML.CONTROLLER_FIELDS}
    for path in paths:
        topic, _, field = path.rpartition(".")
        assert topic in SCHEMAS
        if topic in ("/leg/state", "/controller"):
            assert field in fields


def test_episode_api_with_a_stepped_physics(tmp_path, cfg, params):
    """A dm_control-style episode: frames written from the physics after each step."""
    import mujoco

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
            f[K.F_CELL] = -1.0
            rows.append(f)
    frames = np.array(rows)
    assert frames.shape == (80, K.N_FIELDS)
    reflexes = [{"kind": "pp", "t": 0.4, "cycle": 0}]
    out = tmp_path / "ep.mcap"
    with ML.McapRunLogger(out, cfg, source="rollout") as lg:
        lg.episode(1, frames, reflexes=reflexes, summary={"return": float("nan")},
                   kind="episode")
        lg.episode(2, frames[:10])  # reflexes None: read from the frames' reflex column
    msgs = read_all(out)
    assert len(msgs["/scene"]) == 90 and len(msgs["/reflex"]) == 1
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


def test_bench_paths(cfg, calibration):
    paths = bench_logging_paths(cfg, calibration, trials=1)
    assert set(paths) == {"logging", "logging_bytes_per_sim_s"}
    assert paths["logging"]() > 0
    assert 1e3 < paths["logging_bytes_per_sim_s"]() < 1e6


# ---- crash safety, in a subprocess -------------------------------------------------------------
def _learn(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "elegant_mj.cli", "learn", "--mcap", "--trials", "50", "--out",
         str(out), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ))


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


def _complete_trials(path: Path) -> int:
    return sum(1 for _, m in read_all(path)["/trial"] if m["event"] == "end")


def test_sigterm_leaves_a_valid_file(tmp_path, calibration):
    out = tmp_path / "run"
    proc = _learn(out)
    _wait_for_trials(proc, out, 3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err  # 128 + SIGTERM
    done = (out / "trials.jsonl").read_text().count("\n")
    # The log has every trial of trials.jsonl, but for one if the signal came between the two.
    assert 3 <= done < 50
    assert done - 1 <= _complete_trials(out / "log.mcap") <= done


def test_kill_9_then_recover(tmp_path, calibration):
    out = tmp_path / "run"
    proc = _learn(out)
    _wait_for_trials(proc, out, 3)
    proc.kill()
    proc.communicate(timeout=60)
    done = (out / "trials.jsonl").read_text().count("\n")
    log = out / "log.mcap"
    with open(log, "rb") as fh:  # no footer: a strict reader refuses the file
        with pytest.raises(Exception):  # noqa: B017
            make_reader(fh).get_summary()
    r = subprocess.run([sys.executable, "-m", "elegant_mj.cli", "log", "recover", str(log),
                        str(tmp_path / "fixed.mcap")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    # Every trial whose line reached trials.jsonl before the kill is in the log, except at most
    # the one being written (trials.jsonl is written first).
    assert done - 1 <= _complete_trials(tmp_path / "fixed.mcap") <= done
    shutil.rmtree(out)
