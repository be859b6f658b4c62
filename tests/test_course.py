"""Courses (MODEL.md §7): obstacles where the seed says, reflexes per obstacle, the trial's end."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from elegant_mj.config import resolve
from elegant_mj.sim import course as C
from elegant_mj.sim import kernel as K
from elegant_mj.sim.model import build_model


@pytest.fixture(scope="module")
def course_cfg():
    return resolve(overrides=["course.enabled=true"])


@pytest.fixture(scope="module")
def runner(course_cfg, calibration):
    from elegant_mj.sim.calibration import params_for
    from elegant_mj.sim.trial import TrialRunner

    return TrialRunner(course_cfg, params_for(course_cfg, calibration), seed=3, log_every=1)


def test_courses_are_drawn_from_the_seed_within_their_ranges(course_cfg, calibration):
    s = calibration.stride_m
    a = C.draw_course(course_cfg, 3, 5, s)
    assert a == C.draw_course(course_cfg, 3, 5, s)
    assert a != C.draw_course(course_cfg, 3, 6, s)
    assert a != C.draw_course(course_cfg, 4, 5, s)
    sizes = set()
    for trial in range(40):
        c = C.draw_course(course_cfg, 0, trial, s)
        sizes.add(len(c.obstacles))
        assert 5 <= len(c.obstacles) <= 10
        assert all(0.4 <= ob.height_u <= 1.4 for ob in c.obstacles)
        assert c.gaps_s[0] == 0.0 and all(2.0 <= g <= 8.0 for g in c.gaps_s[1:])
        # Gaps run from one far face to the next near face.
        assert np.allclose(np.array(c.near_s[1:]) - np.array(c.far_s[:-1]), c.gaps_s[1:])
    assert len(sizes) >= 4


def _range_at(ph, belt_local_x_of_eye):
    """Rangefinder reading with the eye at this belt-frame x."""
    d = ph.data
    d.qpos[ph.belt_qpos] = ph.range_offset_m - belt_local_x_of_eye
    mujoco.mj_forward(ph.model.ptr, d.ptr)
    return ph.range()


def test_placed_boxes_sit_where_the_course_says_and_the_eye_sees_the_nearest(runner):
    ph = runner.physics
    course = C.draw_course(runner.cfg, 3, 0, ph.stride_m)
    C.place(ph, course)
    m = ph.model.ptr
    x0 = ph.near_local_m
    n = len(course.obstacles)
    for j in range(runner.cfg.course.max_obstacles):
        g = m.geom(f"obstacle{j}")
        near = m.geom_pos[g.id][0] - m.geom_size[g.id][0]
        if j < n:
            assert near == pytest.approx(x0 + course.near_s[j] * ph.stride_m, abs=1e-12)
            assert 2 * m.geom_size[g.id][2] == pytest.approx(course.obstacles[j].height_u
                                                            * runner.cfg.model.unit_length)
        else:
            assert abs(m.geom_pos[g.id][1]) >= C.PARK_Y_M  # parked beside the belt
    # Standing 1 S before each near face, the ray reads that face; past the last, nothing.
    for j in range(n):
        eye = x0 + (course.near_s[j] - 1.0) * ph.stride_m
        assert _range_at(ph, eye) == pytest.approx(ph.stride_m, abs=1e-9)
        just_past = x0 + course.far_s[j] * ph.stride_m + 1e-4
        expect = (course.near_s[j + 1] - course.far_s[j]) * ph.stride_m - 1e-4 if j + 1 < n \
            else -1.0
        assert _range_at(ph, just_past) == pytest.approx(expect, abs=1e-9)


def test_moved_boxes_behave_as_a_model_built_for_the_course(runner, course_cfg):
    """Moving boxes through model fields gives the contacts and readings of a model compiled
    for that course (the reason the runner builds once)."""
    ph = runner.physics
    course = C.draw_course(course_cfg, 3, 1, ph.stride_m)
    C.place(ph, course)
    fresh = build_model(course_cfg, list(course.obstacles),
                        C.belt_end_m(course_cfg, ph.stride_m))
    fd = mujoco.MjData(fresh)
    m, d = ph.model.ptr, ph.data.ptr
    n_found = 0
    for x in np.linspace(-0.3, course.far_s[-1] * ph.stride_m + 0.3, 400):
        for q in (0.0, 0.3, 0.6):
            for mm, dd in ((m, d), (fresh, fd)):
                mujoco.mj_resetData(mm, dd)
                dd.qpos[mm.jnt_qposadr[mm.joint("belt").id]] = -ph.near_local_m - x
                dd.qpos[mm.jnt_qposadr[mm.joint("hip").id]] = q
                dd.qpos[mm.jnt_qposadr[mm.joint("knee").id]] = -2 * q
                mujoco.mj_forward(mm, dd)
            for j in range(len(course.obstacles)):
                for part in ("foot", "shank"):
                    a = d.sensor(f"{part}_obstacle{j}").data
                    b = fd.sensor(f"{part}_obstacle{j}").data
                    assert a[0] == b[0]
                    n_found += int(a[0] > 0)
            assert d.sensor("range").data[0] == pytest.approx(fd.sensor("range").data[0],
                                                              abs=1e-9)
    assert n_found > 20  # the sweep does hit obstacles


def test_each_obstacles_contacts_raise_reflexes_and_the_trial_ends_past_the_last(runner):
    runner.stepper.w[:] = 0.0  # the untrained leg hits obstacles
    touched: set[int] = set()
    ends = 0
    for trial in range(4):
        runner.stepper.trials_started = trial
        res = runner.run(6.5)
        course = res.course
        f = res.frames
        assert course is not None and f is not None
        rec = res.record(trial + 1)
        assert sum(len(o["reflexes"]) for o in rec["obstacles"]) == len(res.reflexes)
        for r in res.reflexes:
            j = r["obstacle"]
            assert 0 <= j < len(course.obstacles)
            touched.add(j)
            # The foot was at obstacle j when its sensor fired: within a stride of its faces.
            k = int(np.argmin(np.abs(f[:, K.FRAME.time] - r["t"])))
            x = -f[k, K.FRAME.dist]
            assert course.near_s[j] - 1.0 < x < course.far_s[j] + 1.0
        past = [ff for ff in res.footfalls if -ff > course.far_s[-1]]
        if res.outcome == "cleared":
            ends += 1
            assert len(past) == 1 and res.footfalls[-1] == past[0]
            assert all(o["passed"] for o in rec["obstacles"])
        else:
            assert not past
    assert ends >= 1
    assert len(touched) >= 3  # reflexes come from several obstacles, not just the first


def test_default_run_has_no_course_keys(cfg, params):
    from elegant_mj.sim.trial import TrialRunner

    rec = TrialRunner(cfg, params).run(6.5).record(1)
    assert "course" not in rec and "obstacles" not in rec
    assert all("obstacle" not in r for r in rec["reflexes"])


def test_mcap_scene_draws_each_trials_own_course(course_cfg, calibration, tmp_path):
    # Each trial's /scene shows that trial's boxes where `place` put them in the model, deletes
    # the model's parked boxes (an earlier trial may have drawn them), and turns yellow only
    # obstacles whose contact sensors raised a reflex.
    import dataclasses
    import json

    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.reader import make_reader

    from elegant_mj.logs.run_logger import McapRunLogger
    from elegant_mj.logs.scene import TOUCHED_RGBA
    from elegant_mj.sim.physics import LegPhysics
    from elegant_mj.sim.runner import learn

    cfg = dataclasses.replace(course_cfg, run=dataclasses.replace(course_cfg.run, trials=3,
                                                                  seed=3))
    path = tmp_path / "log.mcap"
    # Every physics step a frame, so that no contact falls between two frames.
    with McapRunLogger(path, cfg, calibration=calibration, seed=3, log_every=1) as logger:
        learn(cfg, out=tmp_path, calibration=calibration, logger=logger)
    recs = [json.loads(line) for line in (tmp_path / "trials.jsonl").read_text().splitlines()]
    scenes: dict[int, list[SceneUpdate]] = {}
    with path.open("rb") as f:
        trial = None
        for _, ch, msg in make_reader(f).iter_messages(topics=["/trial", "/scene"]):
            if ch.topic == "/trial":
                trial = json.loads(msg.data)["trial"]
                continue
            u = SceneUpdate()
            u.ParseFromString(msg.data)
            scenes.setdefault(trial, []).append(u)
    ph = LegPhysics.build(cfg, [C.Obstacle(0.2, gap_u=1.0)] * cfg.course.max_obstacles,
                          stride_m=calibration.stride_m,
                          belt_end_m=C.belt_end_m(cfg, calibration.stride_m))
    m = ph.model.ptr
    counts, yellow_trials = set(), 0
    for rec in recs:
        k = rec["trial"]
        course = C.draw_course(cfg, 3, k - 1, calibration.stride_m)
        assert [round(ob.height_u, 6) for ob in course.obstacles] == \
            [c["height"] for c in rec["course"]]
        C.place(ph, course)
        n = len(course.obstacles)
        counts.add(n)
        hit = {o["obstacle"] for o in rec["obstacles"] if o["reflexes"]}
        touched = set()
        for u in scenes[k]:
            boxes = {e.id: e for e in u.entities if e.id.startswith("obstacle")}
            assert sorted(boxes) == sorted(f"obstacle{j}" for j in range(n))
            assert sorted(d.id for d in u.deletions if d.id.startswith("obstacle")) == \
                sorted(f"obstacle{j}" for j in range(n, cfg.course.max_obstacles))
            for j in range(n):
                e = boxes[f"obstacle{j}"]
                assert e.frame_id == "belt"
                cube = e.cubes[0]
                g = m.geom(f"obstacle{j}")
                p = cube.pose.position
                assert np.allclose([p.x, p.y, p.z], m.geom_pos[g.id], atol=1e-12)
                assert np.allclose([cube.size.x, cube.size.y, cube.size.z],
                                   2 * m.geom_size[g.id], atol=1e-12)
                c = cube.color
                if np.allclose([c.r, c.g, c.b, c.a], TOUCHED_RGBA):
                    touched.add(j)
        assert touched <= hit and bool(touched) == bool(hit), (k, touched, hit)
        yellow_trials += bool(touched)
    assert len(counts) >= 2 and yellow_trials >= 1
