"""Courses (MODEL.md §7): several obstacles on the belt, a new course every trial.

A course is drawn from (seed, trial) only: the number of obstacles, each one's height and the
gap before it (far face of the previous one to its near face, in strides S). The first near
face starts d0 S ahead of the foot, as for one obstacle.

The model is built once, with `course.max_obstacles` boxes on a belt long enough for the
longest course; each trial moves and resizes the boxes through the model's fields
(`geom_pos`, `geom_size` and the bounds MuJoCo prunes collisions and rays with, `geom_rbound`
and `geom_aabb`) and parks the unused ones beside the belt, out of the rangefinder's ray and
out of the leg's reach, transparent. Rebuilding and recompiling the model per trial costs
tens of milliseconds (`elegant-mj study course` measures both and reports them).

What the leg sees: the rangefinder is a horizontal ray 0.1 u over the belt, below every
obstacle's top, so it reads the nearest near face ahead; a nearer obstacle always hides the
next one, however close the two are. While the eye (2.5 mm ahead of the foot) is inside an
obstacle, i.e. while the foot passes over that box's 0.2 scale u, the ray starts inside the
box and reads that box's own far face, a few mm away; past the far face it reads the next
obstacle's near face (or nothing). Gaps are at least `course.gap_min` S, so between obstacles
there is always a clear stretch of ground to step on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from elegant_mj.config import Config
from elegant_mj.sim import sensing as S
from elegant_mj.sim.model import (
    FIRST_OBSTACLE_LOCAL_M,
    OBSTACLE_DEPTH_M,
    OBSTACLE_HEIGHT_U,
    XML_UNIT,
    Obstacle,
)

PARK_Y_M = 5.0
"""Sideways offset of a parked box, m (the belt is 0.1 m wide, the ray runs along x)."""


@dataclass(frozen=True)
class Course:
    """One trial's obstacles and where they sit, in strides S from the first near face."""

    obstacles: tuple[Obstacle, ...]
    gaps_s: tuple[float, ...]
    """Gap before each obstacle, S (0 for the first)."""
    near_s: tuple[float, ...]
    far_s: tuple[float, ...]

    @property
    def length_s(self) -> float:
        """First near face to last far face, S."""
        return self.far_s[-1]

    def describe(self) -> list[dict[str, float]]:
        return [{"height": round(ob.height_u, 6), "gap": round(g, 6),
                 "near": round(a, 6), "far": round(b, 6)}
                for ob, g, a, b in zip(self.obstacles, self.gaps_s, self.near_s, self.far_s,
                                       strict=True)]


def make_course(heights_u: list[float], gaps_s: list[float], stride_m: float,
                unit_m: float) -> Course:
    """A course of boxes `heights_u` high (u) with `gaps_s` (S) before each but the first."""
    if len(gaps_s) != len(heights_u) - 1:
        raise ValueError("a course needs one gap fewer than obstacles")
    obstacles, near, far, gaps = [], [], [], []
    x = 0.0
    for j, h in enumerate(heights_u):
        g = 0.0 if j == 0 else float(gaps_s[j - 1])
        ob = Obstacle(scale=float(h) / OBSTACLE_HEIGHT_U, gap_u=g * stride_m / unit_m)
        x += g
        near.append(x)
        x += ob.width_u * unit_m / stride_m
        far.append(x)
        gaps.append(g)
        obstacles.append(ob)
    return Course(tuple(obstacles), tuple(gaps), tuple(near), tuple(far))


def draw_course(cfg: Config, seed: int, trial: int, stride_m: float) -> Course:
    """Trial `trial`'s course (0-based), from (seed, trial) only, like its d0 and its noise."""
    co = cfg.course
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC0C0, trial]))
    n = int(rng.integers(co.min_obstacles, co.max_obstacles + 1))
    heights = rng.uniform(co.height_min, co.height_max, n)
    gaps = rng.uniform(co.gap_min, co.gap_max, n - 1)
    return make_course([float(h) for h in heights], [float(g) for g in gaps], stride_m,
                       cfg.model.unit_length)


def longest_course_m(cfg: Config, stride_m: float) -> float:
    """Belt length the longest possible course covers, first near face to last far face, m."""
    co = cfg.course
    width = 0.2 * co.height_max / OBSTACLE_HEIGHT_U * cfg.model.unit_length
    return co.max_obstacles * width + (co.max_obstacles - 1) * co.gap_max * stride_m


def timeout_s(cfg: Config, length_s: float) -> float:
    """A course trial's timeout: trial.timeout_cycles plus timeout_per_stride per S."""
    cycles = cfg.trial.timeout_cycles + math.ceil(cfg.course.timeout_per_stride * length_s)
    return cycles * cfg.controller.period


def max_timeout_s(cfg: Config, stride_m: float) -> float:
    return timeout_s(cfg, longest_course_m(cfg, stride_m) / stride_m)


def first_near_m(cfg: Config) -> float:
    """Belt-frame x of a course's first near face, m: where `build_model` puts the first box."""
    return FIRST_OBSTACLE_LOCAL_M * (cfg.model.unit_length / XML_UNIT)


def belt_end_m(cfg: Config, stride_m: float) -> float:
    """Belt-frame x the belt must reach: the longest course, plus the ground walked past it."""
    walk_past = max_timeout_s(cfg, stride_m) * cfg.model.belt_speed * cfg.model.unit_length
    return first_near_m(cfg) + longest_course_m(cfg, stride_m) + min(walk_past, 3.0)


def boxes(cfg: Config, course: Course, stride_m: float,
          n_boxes: int) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """(half sizes, position in the belt frame, in the course?) of each of the model's
    `n_boxes` boxes for `course`, m: what `place` puts into the model and what the MCAP
    /scene draws. Unused boxes are parked beside the belt."""
    if len(course.obstacles) > n_boxes:
        raise ValueError(f"a course of {len(course.obstacles)} obstacles does not fit the "
                         f"model's {n_boxes} boxes")
    k = cfg.model.unit_length / XML_UNIT
    x0 = first_near_m(cfg)
    u = cfg.model.unit_length
    depth = OBSTACLE_DEPTH_M * k
    out = []
    for j in range(n_boxes):
        if j < len(course.obstacles):
            ob = course.obstacles[j]
            half = np.array([ob.width_u * u / 2, depth / 2, ob.height_u * u / 2])
            out.append((half, np.array([x0 + course.near_s[j] * stride_m + half[0], 0.0,
                                        half[2]]), True))
        else:
            half = np.array([0.2 * u / 2, depth / 2, u / 2])
            out.append((half, np.array([x0, PARK_Y_M, half[2]]), False))
    return out


def place(physics: Any, course: Course) -> None:
    """Move the model's boxes to `course` (parking the rest) and set the trial's bounds: the
    first near face, the last far face and the timeout. Call before `reset_trial`."""
    m = physics.model
    cfg = physics.cfg
    n_boxes = int(physics.idx[S.SENSOR.n_obs])
    stride = physics.stride_m
    placed = boxes(cfg, course, stride, n_boxes)
    for j, (half, pos, shown) in enumerate(placed):
        gid = m.ptr.geom(f"obstacle{j}").id
        m.geom_size[gid] = half
        m.geom_pos[gid] = pos
        m.geom_rgba[gid, 3] = 1.0 if shown else 0.0
        m.geom_rbound[gid] = float(np.linalg.norm(half))
        m.geom_aabb[gid, :3] = 0.0
        m.geom_aabb[gid, 3:] = half
    x0 = first_near_m(cfg)
    physics.obstacles = list(course.obstacles)
    physics.near_local_m = x0
    physics.far_local_m = x0 + course.far_s[-1] * stride
    physics.set_stride(stride)
    physics.tp[S.TRIAL_PARAM.timeout_s] = timeout_s(cfg, course.length_s)


def per_obstacle(course: Course, footfalls: list[float],
                 reflexes: list[dict[str, Any]], outcome: str) -> list[dict[str, Any]]:
    """Each obstacle's reflexes and footfalls, and whether it was passed and cleared.

    A footfall (S before the first near face) belongs to the first obstacle whose far face is
    still ahead of it and is given as the distance to that obstacle's near face (negative: on
    its top). A reflex belongs to the obstacle whose contact sensor fired. An obstacle is
    passed once a footfall lands beyond its far face; cleared = passed without a reflex on it.
    """
    out: list[dict[str, Any]] = [
        {"obstacle": j, "reflexes": [], "footfalls": [], "passed": False}
        for j in range(len(course.obstacles))]
    furthest = -math.inf
    for f in footfalls:
        x = -f  # the foot's position past the first near face, S
        furthest = max(furthest, x)
        for j, b in enumerate(course.far_s):
            if x < b:
                out[j]["footfalls"].append(round(course.near_s[j] - x, 6))
                break
    for j, b in enumerate(course.far_s):
        out[j]["passed"] = bool(furthest > b)
    for r in reflexes:
        j = r.get("obstacle", -1)
        if 0 <= j < len(out):
            out[j]["reflexes"].append(r["kind"])
    for o in out:
        o["error"] = bool(o["reflexes"])
        o["cleared"] = o["passed"] and not o["error"]
    if outcome == "failed":
        # The trial ended stalled against the obstacle of the last reflex.
        last = [r.get("obstacle", -1) for r in reflexes]
        if last and 0 <= last[-1] < len(out):
            out[last[-1]]["stalled"] = True
    return out
