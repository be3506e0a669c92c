"""A second terrain kind written here, in a test module, runs through the grid, A*, the spline and the
refinement without touching any other module: the terrain interface is the only contract."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest
from numba import njit, types
from numba.extending import overload

import acoplan
from acoplan import Scenario
from acoplan.smoothing import spline_path
from acoplan.terrain import TerrainModel, t_foot, t_height, t_height_grad


class ConeData(NamedTuple):
    cx: float
    cy: float
    h: float       # apex height above the flat ground z = 0
    slope: float   # |dh/dr| on the flank


@njit
def _cone_height(d, x, y):
    r = math.hypot(x - d.cx, y - d.cy)
    return max(0.0, d.h - d.slope * r)


@njit
def _cone_grad(d, x, y):
    r = math.hypot(x - d.cx, y - d.cy)
    if r <= 0.0 or d.h - d.slope * r <= 0.0:
        return max(0.0, d.h - d.slope * r), 0.0, 0.0
    return d.h - d.slope * r, -d.slope * (x - d.cx) / r, -d.slope * (y - d.cy) / r


@njit
def _seg_dist(px, pz, ax, az, bx, bz):
    """Distance from (px, pz) to the segment a-b in the meridian plane, and the foot's rho."""
    vx = bx - ax
    vz = bz - az
    L2 = vx * vx + vz * vz
    t = 0.0 if L2 == 0.0 else min(1.0, max(0.0, ((px - ax) * vx + (pz - az) * vz) / L2))
    fx = ax + t * vx
    fz = az + t * vz
    return math.hypot(px - fx, pz - fz), fx


@njit
def _cone_foot(d, px, py, pz, radius, n):
    # by symmetry the nearest surface point lies in the meridian half-plane through p: the
    # profile there is the flank (0, h)-(R0, 0) and the ground from R0 outwards
    rho = math.hypot(px - d.cx, py - d.cy)
    r0 = d.h / d.slope
    d1, f1 = _seg_dist(rho, pz, 0.0, d.h, r0, 0.0)
    d2, f2 = _seg_dist(rho, pz, r0, 0.0, max(rho, r0) + abs(pz) + 1.0, 0.0)
    dist, frho = (d1, f1) if d1 <= d2 else (d2, f2)
    if rho > 0.0:
        ux = (px - d.cx) / rho
        uy = (py - d.cy) / rho
    else:
        ux, uy = 1.0, 0.0
    return d.cx + frho * ux, d.cy + frho * uy, dist


def _is_cone(data):
    return isinstance(data, types.BaseNamedTuple) and data.instance_class is ConeData


@overload(t_height)
def _ov_h(data, x, y):
    if _is_cone(data):
        return lambda data, x, y: _cone_height(data, x, y)


@overload(t_height_grad)
def _ov_g(data, x, y):
    if _is_cone(data):
        return lambda data, x, y: _cone_grad(data, x, y)


@overload(t_foot)
def _ov_f(data, px, py, pz, radius, n_stencil):
    if _is_cone(data):
        return lambda data, px, py, pz, radius, n_stencil: _cone_foot(data, px, py, pz, radius, n_stencil)


class ConeTerrain(TerrainModel):
    kind = "cone"

    def __init__(self, cx, cy, h, slope):
        self.data = ConeData(float(cx), float(cy), float(h), float(slope))

    @property
    def key(self):
        return ("cone",) + tuple(self.data)

    @property
    def feature_m(self):
        return self.data.h / self.data.slope

    def _r(self, x, y):
        return np.hypot(np.asarray(x, float) - self.data.cx, np.asarray(y, float) - self.data.cy)

    def height(self, x, y):
        return np.maximum(0.0, self.data.h - self.data.slope * self._r(x, y))

    def gradient(self, x, y):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        r = self._r(x, y)
        on = (r > 0) & (self.data.h - self.data.slope * r > 0)
        rr = np.where(r > 0, r, 1.0)
        return (np.where(on, -self.data.slope * (x - self.data.cx) / rr, 0.0),
                np.where(on, -self.data.slope * (y - self.data.cy) / rr, 0.0))

    def slope_upper_grid(self, xs, ys, radius_m):
        r = self._r(np.asarray(xs, float)[:, None], np.asarray(ys, float)[None, :])
        return np.where(r - radius_m < self.feature_m, self.data.slope, 0.0)

    def slope_bound(self):
        return self.data.slope

    def hessian_bound(self):
        return math.inf  # the apex and the rim are kinks


def exact_cone_clearance(cone: ConeTerrain, p) -> float:
    d = cone.data
    rho = math.hypot(p[0] - d.cx, p[1] - d.cy)
    r0 = d.h / d.slope
    a = np.array([0.0, d.h])
    b = np.array([r0, 0.0])
    q = np.array([rho, p[2]])
    t = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0, 1)
    d1 = np.linalg.norm(q - (a + t * (b - a)))
    d2 = abs(p[2]) if rho >= r0 else math.hypot(rho - r0, p[2])
    return min(d1, d2) * (1 if p[2] >= cone.height(p[0], p[1]) else -1)


@pytest.fixture(scope="module")
def cone_scenario():
    base = Scenario.from_dict({
        "name": "cone",
        "world": {"size_m": [2000.0, 2000.0, 800.0], "cell_m": 100.0},
        "terrain": {"base_m": 0.0, "peaks": []},
        "mission": {"start_m": [100.0, 100.0, 100.0], "goal_m": [1900.0, 1900.0, 120.0], "clearance_m": 30.0},
        "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 150.0},
    })
    return base.with_terrain(ConeTerrain(1000.0, 1000.0, 650.0, 1.2))


def test_cone_clearance_is_exact(cone_scenario):
    cone = cone_scenario.terrain
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(0, 2000, 300), rng.uniform(0, 2000, 300), rng.uniform(-50, 800, 300)])
    got = cone.clearance(p, cap_m=1e6)
    want = np.array([exact_cone_clearance(cone, q) for q in p])
    assert np.allclose(got, want, atol=1e-9)


def test_cone_world_plans_smooths_and_refines(cone_scenario):
    sc = cone_scenario
    cone = sc.terrain
    world = acoplan.world_for(sc)
    assert world.terrain is cone
    for planner in ("astar", "astar-layered", "aco-heuristic"):
        r = acoplan.plan(sc, planner, seed=0)
        assert r.success, (planner, r.message)
        # the straight line crosses the cone: the path must go around or over it
        assert len(r.path) > 2
        dense = acoplan.metrics.resample_polyline(r.path, 5.0)
        assert min(exact_cone_clearance(cone, q) for q in dense) >= sc.clearance_m - 1e-6
    spl = spline_path(acoplan.plan(sc, "astar").path, scenario=sc, repair=True)
    assert spl.collision_free
    assert min(exact_cone_clearance(cone, q) for q in spl.samples_m) >= sc.clearance_m - 1e-6
    from trajopt import refine

    traj = refine(sc, acoplan.plan(sc, "astar").path)
    assert traj.feasible, traj.message
    assert min(exact_cone_clearance(cone, q) for q in traj.positions_m) >= sc.clearance_m - 1e-6
    # a replan from another start reuses the cone world
    builds = dict(world.builds)
    again = world.plan("astar", start_m=[150.0, 80.0, 90.0])
    assert again.success and dict(world.builds) == builds


def test_the_generic_height_bounds_hold_on_another_kind(cone_scenario):
    """A kind that brings only the interface's primitives gets rigorous height ranges from its slope bound,
    so the GCS corridor works over it too."""
    cone = cone_scenario.terrain
    rng = np.random.default_rng(4)
    for _ in range(40):
        x0, y0 = rng.uniform(0, 1900, 2)
        x1, y1 = x0 + rng.uniform(1, 400), y0 + rng.uniform(1, 400)
        lo, hi = cone.height_range(x0, x1, y0, y1, tol_m=2.0)
        xs, ys = np.meshgrid(np.linspace(x0, x1, 60), np.linspace(y0, y1, 60))
        h = cone.height(xs.ravel(), ys.ravel())
        assert lo <= h.min() + 1e-9 and h.max() <= hi + 1e-9
        assert hi - lo <= (h.max() - h.min()) + 2 * 2.0 + 1e-6  # within the tolerance asked
    from trajopt import RefineOptions, refine

    traj = refine(cone_scenario, acoplan.plan(cone_scenario, "astar").path, options=RefineOptions(backend="gcs"))
    assert traj.feasible, traj.message
    assert min(exact_cone_clearance(cone, q) for q in traj.positions_m) >= cone_scenario.clearance_m - 1e-6
