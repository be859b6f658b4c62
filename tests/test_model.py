"""The MJCF model: it compiles, its sensors read what they should, and it is stable."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from elegant_mj.sim import kernel as K
from elegant_mj.sim.calibration import params_for
from elegant_mj.sim.model import SCENE_XML, Obstacle, build_model, export_xml
from elegant_mj.sim.physics import LegPhysics
from elegant_mj.sim.trial import TrialRunner


def test_scene_xml_loads_on_its_own():
    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    assert m.nq == 3 and m.nu == 2 and m.na == 1
    assert m.actuator_dyntype[m.actuator("muscle").id] == mujoco.mjtDyn.mjDYN_FILTER


def test_knee_coupling_keeps_foot_under_hip(cfg):
    ph = LegPhysics.build(cfg)
    ph.reset_trial(6.0)
    d = ph.data.ptr
    for q in (0.2, 0.5, 0.7):
        d.qpos[ph.hip_qpos] = q
        d.qpos[ph.knee_qpos] = -2 * q
        mujoco.mj_forward(ph.model.ptr, d)
        foot = d.site("foot").xpos
        assert foot[0] == pytest.approx(0.0, abs=1e-9)
        foot_z = ph.named.data.sensordata["foot_pos"][2]  # the MJCF sensor, by name
        assert foot_z == pytest.approx(6 * 0.05 * (1 - np.cos(q)), abs=1e-9)


def test_rangefinder_measures_distance_to_near_face(cfg, calibration):
    ph = LegPhysics.build(cfg, stride_m=calibration.stride_m)
    for d0 in (0.5, 2.0, 6.5):
        ph.reset_trial(d0)
        got = (ph.range() + ph.range_offset_m) / calibration.stride_m
        assert got == pytest.approx(d0, abs=1e-6)
        truth = (ph.data.qpos[ph.belt_qpos] + ph.near_local_m) / calibration.stride_m
        assert truth == pytest.approx(d0, abs=1e-9)
    # The trial starts in stance: the foot-belt contact sensor finds the contact.
    assert ph.named.data.sensordata["foot_belt"][0] > 0


def test_obstacle_geometry_follows_scale(cfg):
    m = build_model(cfg, [Obstacle(0.5), Obstacle(1.5, gap_u=10.0)])
    s0 = m.geom_size[m.geom("obstacle0").id]
    s1 = m.geom_size[m.geom("obstacle1").id]
    u = cfg.model.unit_length
    assert 2 * s0[0] == pytest.approx(0.2 * 0.5 * u) and 2 * s0[2] == pytest.approx(0.5 * u)
    assert 2 * s1[0] == pytest.approx(0.2 * 1.5 * u) and 2 * s1[2] == pytest.approx(1.5 * u)
    names = {m.sensor(i).name for i in range(m.nsensor)}
    assert {"foot_obstacle0", "shank_obstacle0", "foot_obstacle1", "shank_obstacle1",
            "foot_belt", "range"} <= names
    for i in range(m.nsensor):
        assert m.sensor_type[i] != mujoco.mjtSensor.mjSENS_TOUCH  # touch on sites reads 0


def test_export_is_standalone(cfg, tmp_path):
    path = tmp_path / "scene.xml"
    export_xml(cfg, path)
    m = mujoco.MjModel.from_xml_path(str(path))
    ref = build_model(cfg)
    assert (m.nq, m.nu, m.nsensor, m.ngeom) == (ref.nq, ref.nu, ref.nsensor, ref.ngeom)
    assert "obstacle0" in {m.geom(i).name for i in range(m.ngeom)}


@pytest.mark.parametrize("scale", [0.2, 0.6, 1.2, 1.5])
def test_stability_across_scales(cfg, calibration, scale):
    """Closed-loop trials at several scales: no MuJoCo warning, no NaN, no foot in the belt."""
    c = copy.deepcopy(cfg)
    c.trial.scale = scale
    runner = TrialRunner(c, params_for(c, calibration), log_every=1)
    for d0 in (6.0, 6.37, 6.81):
        res = runner.run(d0)
        f = res.frames
        assert f is not None and np.all(np.isfinite(f))
        assert res.outcome in ("cleared", "timeout", "failed")
        warn = runner.physics.data.ptr.warning
        assert sum(int(warn[i].number) for i in range(len(warn))) == 0
        # Foot point never more than 1 mm into the belt or the obstacle top.
        assert f[:, K.FRAME.foot_z].min() > -1e-3
        assert np.all(f[:, K.FRAME.q] > -0.01)
