"""Raster terrain: the bicubic spline through elevation posts, its certified checks, and DEM scenarios.

The reference everywhere is scipy's ``RectBivariateSpline(kx=3, ky=3, s=0)`` over the terrain's posts
(clamped outside them, as FITPACK evaluates), clipped at 0 m with the sea surface: the brute-force
checks below build it themselves and never call our kernels.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.interpolate import RectBivariateSpline
from scipy.optimize import minimize

import acoplan
import acoplan.metrics
from acoplan import ClearanceModel, Scenario, ScenarioError
from acoplan.paths import data_dir
from acoplan.terrain import RasterTerrain
from acoplan.terrain import raster as R

rasterio = pytest.importorskip("rasterio")
from rasterio.transform import from_origin  # noqa: E402

DEM = data_dir() / "dem" / "jacksboro_fault_dem.tif"


# -- an independent reference: scipy's spline, clamped, clipped ---------------------------------------
class Reference:
    """h(x, y) = max(RectBivariateSpline(posts)(clamp(x), clamp(y)), 0 if sea) and its gradient."""

    def __init__(self, terrain: RasterTerrain):
        self.xs = np.asarray(terrain.posts_x, dtype=float)
        self.ys = np.asarray(terrain.posts_y, dtype=float)
        self.spl = RectBivariateSpline(self.xs, self.ys, np.asarray(terrain.posts_z, dtype=float), kx=3, ky=3, s=0)
        self.sea = terrain.sea_surface

    def raw(self, x, y):
        return self.spl.ev(np.clip(x, self.xs[0], self.xs[-1]), np.clip(y, self.ys[0], self.ys[-1]))

    def h(self, x, y):
        h = self.raw(x, y)
        return np.maximum(h, 0.0) if self.sea else h

    def grad(self, x, y):
        cx = np.clip(x, self.xs[0], self.xs[-1])
        cy = np.clip(y, self.ys[0], self.ys[-1])
        inx = (np.asarray(x) >= self.xs[0]) & (np.asarray(x) <= self.xs[-1])
        iny = (np.asarray(y) >= self.ys[0]) & (np.asarray(y) <= self.ys[-1])
        gx = self.spl.ev(cx, cy, dx=1) * inx
        gy = self.spl.ev(cx, cy, dy=1) * iny
        if self.sea:
            wet = self.spl.ev(cx, cy) < 0
            gx = np.where(wet, 0.0, gx)
            gy = np.where(wet, 0.0, gy)
        return gx, gy


def brute_clearance(ref: Reference, q, n=161, polish=12) -> float:
    """Signed distance from q to the reference surface: a dense lattice over the disc that must hold
    the nearest point, the best samples polished by L-BFGS (an achieved value: never below the truth
    by more than the polish leaves)."""
    gap = float(q[2] - ref.h(q[0], q[1]))
    r = abs(gap)
    if r == 0.0:
        return 0.0
    g = np.linspace(-r, r, n)
    U, V = np.meshgrid(q[0] + g, q[1] + g, indexing="ij")
    U, V = U.ravel(), V.ravel()
    keep = np.hypot(U - q[0], V - q[1]) <= r
    U, V = U[keep], V[keep]
    f0 = (U - q[0]) ** 2 + (V - q[1]) ** 2 + (ref.h(U, V) - q[2]) ** 2

    def f(z):
        h = float(ref.h(z[0], z[1]))
        gx, gy = ref.grad(z[0], z[1])
        rr = h - q[2]
        return ((z[0] - q[0]) ** 2 + (z[1] - q[1]) ** 2 + rr * rr,
                np.array([2 * (z[0] - q[0]) + 2 * rr * float(gx), 2 * (z[1] - q[1]) + 2 * rr * float(gy)]))

    best = float(f0.min())
    for i in np.argsort(f0)[:polish]:
        res = minimize(f, [U[i], V[i]], jac=True, method="L-BFGS-B",
                       options=dict(ftol=1e-16, gtol=1e-12, maxiter=500))
        best = min(best, float(res.fun))
    if ref.sea and q[2] >= 0 and (ref.raw(U, V) <= 0).any():
        # the sea plane: the nearest wet sample, at sea level
        wet = ref.raw(U, V) <= 0
        best = min(best, float(((U[wet] - q[0]) ** 2 + (V[wet] - q[1]) ** 2).min() + q[2] ** 2))
    return math.copysign(min(math.sqrt(best), r), gap)


def random_terrain(seed: int, nx: int, ny: int, spacing: float, relief: float, offset: float, sea: bool,
                   rough: float = 0.3) -> RasterTerrain:
    rng = np.random.default_rng(seed)
    X, Y = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    z = relief * (np.sin(X / rng.uniform(1.5, 4.0) + rng.uniform(0, 6)) * np.cos(Y / rng.uniform(1.5, 4.0)))
    z += rough * relief * rng.normal(size=(nx, ny)) + offset
    return RasterTerrain(z, float(rng.uniform(-200, 0)), float(rng.uniform(-200, 0)), spacing,
                         spacing * float(rng.uniform(0.7, 1.3)), sea_surface=sea)


# -- the spline: ours against scipy's ------------------------------------------------------------------
def test_heights_match_rectbivariatespline_to_rounding(capsys):
    worst = 0.0
    for seed, (nx, ny) in enumerate([(4, 4), (5, 9), (17, 11), (40, 33)]):
        t = random_terrain(seed, nx, ny, 90.0, 300.0, 400.0, sea=False)
        ref = Reference(t)
        X, Y = np.meshgrid(t.posts_x, t.posts_y, indexing="ij")
        at_posts = np.abs(t.height(X, Y) - t.posts_z).max()
        rng = np.random.default_rng(seed)
        x0, x1, y0, y1 = t.extent_m
        px = rng.uniform(x0 - 300, x1 + 300, 20000)
        py = rng.uniform(y0 - 300, y1 + 300, 20000)
        anywhere = np.abs(t.height(px, py) - ref.raw(px, py)).max()
        # gradient inside the posts (outside, ours is that of the clamped surface: 0 across the border)
        inside = (px > x0) & (px < x1) & (py > y0) & (py < y1)
        gx, gy = t.gradient(px[inside], py[inside])
        grad = max(np.abs(gx - ref.spl.ev(px[inside], py[inside], dx=1)).max(),
                   np.abs(gy - ref.spl.ev(px[inside], py[inside], dy=1)).max())
        scale = np.abs(t.posts_z).max()
        assert at_posts <= 1e-12 * scale and anywhere <= 1e-12 * scale and grad <= 1e-12 * scale / 10.0
        worst = max(worst, at_posts, anywhere)
    with capsys.disabled():
        print(f"\nmax |ours - RectBivariateSpline| over posts and 80 000 points: {worst:.3g} m")


def test_sea_surface_clips_at_zero_and_the_switch_keeps_the_seabed():
    z = np.full((8, 8), -40.0)
    z[5:, 5:] = 120.0  # an island corner
    sea = RasterTerrain(z, 0.0, 0.0, 50.0, 50.0)
    raw = RasterTerrain(z, 0.0, 0.0, 50.0, 50.0, sea_surface=False)
    x, y = np.meshgrid(np.linspace(0, 350, 60), np.linspace(0, 350, 60))
    assert np.array_equal(sea.height(x, y), np.maximum(raw.height(x, y), 0.0))
    assert raw.height(20.0, 20.0) < 0 and sea.height(20.0, 20.0) == 0.0
    assert sea.gradient(20.0, 20.0) == (0.0, 0.0)
    assert sea.key != raw.key
    # over the sea, the sea surface is what is cleared
    assert float(sea.clearance([20.0, 20.0, 30.0])[0]) == pytest.approx(30.0)
    assert float(raw.clearance([20.0, 20.0, 30.0])[0]) > 60.0


def test_key_identifies_the_surface():
    a = random_terrain(3, 9, 9, 80.0, 200.0, 300.0, sea=True)
    b = random_terrain(3, 9, 9, 80.0, 200.0, 300.0, sea=True)
    c = RasterTerrain(a.posts_z + 1e-9, a.x0, a.y0, a.dx, a.dy)
    assert a.key == b.key and a == b and hash(a) == hash(b)
    assert a.key != c.key


# -- clearance: ours against a brute-force minimisation on scipy's spline -----------------------------
def _point(data, t: RasterTerrain):
    """A query point: near a ridge (the highest post), near the coast, outside the posts, or anywhere."""
    x0, x1, y0, y1 = t.extent_m
    kind = data.draw(st.sampled_from(["ridge", "coast", "outside", "anywhere"]))
    if kind == "ridge":
        i, j = np.unravel_index(np.argmax(t.posts_z), t.posts_z.shape)
        x = t.posts_x[i] + data.draw(st.floats(-1.5, 1.5)) * t.dx
        y = t.posts_y[j] + data.draw(st.floats(-1.5, 1.5)) * t.dy
    elif kind == "coast":
        k = int(np.argmin(np.abs(t.posts_z.ravel())))
        i, j = np.unravel_index(k, t.posts_z.shape)
        x = t.posts_x[i] + data.draw(st.floats(-1.0, 1.0)) * t.dx
        y = t.posts_y[j] + data.draw(st.floats(-1.0, 1.0)) * t.dy
    elif kind == "outside":
        x = data.draw(st.sampled_from([x0 - 1, x1 + 1])) + data.draw(st.floats(-150, 150))
        y = data.draw(st.floats(y0 - 150, y1 + 150))
    else:
        x = data.draw(st.floats(x0, x1))
        y = data.draw(st.floats(y0, y1))
    z = float(t.height(x, y)) + data.draw(st.one_of(st.floats(-60, 300), st.floats(-3, 3)))
    return np.array([x, y, z])


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), nx=st.integers(5, 9), ny=st.integers(5, 9), spacing=st.floats(30, 120),
       relief=st.floats(20, 400), offset=st.floats(-150, 600), sea=st.booleans(), data=st.data())
def test_clearance_matches_brute_force(seed, nx, ny, spacing, relief, offset, sea, data):
    t = random_terrain(seed, nx, ny, spacing, relief, offset, sea)
    ref = Reference(t)
    pts = np.array([_point(data, t) for _ in range(3)])
    ours = t.clearance(pts, cap_m=1e9)
    for q, c in zip(pts, ours):
        check_against_brute_force(ref, q, float(c))


def check_against_brute_force(ref: Reference, q, c: float) -> None:
    """Ours is never farther from the surface than the truth (every certified verdict rests on
    that), and equal to it: the brute force gives an achieved distance, never below the truth, so
    above the surface ours <= brute, below it |ours| <= |brute|; a disagreement beyond the tolerance
    is looked at again with a denser brute force (the coarse one can miss a narrow basin)."""
    tol = 1e-5 + 1e-7 * abs(c)
    bf = brute_clearance(ref, q, n=121, polish=8)
    if abs(c - bf) > tol:
        bf = brute_clearance(ref, q, n=401, polish=40)
    slack = 1e-7 + 1e-9 * abs(bf)
    if bf > 0:
        assert c <= bf + slack, (q, c, bf)
    else:
        assert c >= bf - slack, (q, c, bf)
    # under the clipped surface the depth near a coast is a lower bound, within 1 cm
    exact = tol if (c > 0 or not ref.sea) else 1e-2
    assert abs(c - bf) <= exact, (q, c, bf)


def test_points_straight_over_a_ridge_and_a_valley_floor():
    """A rigid check on a surface with a known answer: a plane (the spline reproduces it)."""
    xs = np.arange(10) * 50.0
    ys = np.arange(8) * 50.0
    z = 100.0 + 0.3 * xs[:, None] - 0.1 * ys[None, :]
    t = RasterTerrain(z, 0.0, 0.0, 50.0, 50.0)
    n = np.array([-0.3, 0.1, 1.0]) / math.sqrt(1.1)
    for p in ([200.0, 150.0, 300.0], [120.0, 210.0, 190.0], [300.0, 100.0, 150.0]):
        p = np.array(p)
        want = float(np.dot(p - [0, 0, 100.0], n))
        assert float(t.clearance(p)[0]) == pytest.approx(want, abs=1e-9)


def test_nearest_point_speed_is_microseconds():
    sc = Scenario.load("jacksboro")
    t = sc.terrain
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(0, 10000, 20000), rng.uniform(0, 10000, 20000), np.zeros(20000)])
    p[:, 2] = t.height(p[:, 0], p[:, 1]) + rng.uniform(5, 150, len(p))
    model = acoplan.world_for(sc).model
    model.values(p[:10], need=140.0)
    import time

    t0 = time.perf_counter()
    model.values(p, need=140.0)
    per = (time.perf_counter() - t0) / len(p)
    assert per < 200e-6  # about 10 us here; generous for a loaded CI machine


# -- rigorous bounds ------------------------------------------------------------------------------------
@settings(max_examples=12, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), sea=st.booleans(), radius=st.floats(1.0, 200.0))
def test_slope_bounds_hold(seed, sea, radius):
    t = random_terrain(seed, 12, 10, 60.0, 250.0, 50.0 if sea else 300.0, sea, rough=0.5)
    x0, x1, y0, y1 = t.extent_m
    xs = np.linspace(x0 - 300, x1 + 300, 23)
    ys = np.linspace(y0 - 300, y1 + 300, 19)
    up = t.slope_upper_grid(xs, ys, radius)
    ref = Reference(t)
    rng = np.random.default_rng(seed)
    for i in rng.integers(0, len(xs), 6):
        for j in rng.integers(0, len(ys), 6):
            # |grad h| at many points of the square of half-width radius around the node
            u = xs[i] + rng.uniform(-radius, radius, 400)
            v = ys[j] + rng.uniform(-radius, radius, 400)
            gx, gy = ref.grad(u, v)
            assert np.hypot(gx, gy).max() <= up[i, j] + 1e-9
    X, Y = np.meshgrid(np.linspace(x0, x1, 200), np.linspace(y0, y1, 200))
    gx, gy = ref.grad(X, Y)
    assert np.hypot(gx, gy).max() <= t.slope_bound() + 1e-9
    assert t.hessian_bound() == math.inf and t.spline_hessian_bound() > 0


@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), data=st.data())
def test_certified_segments_are_free(seed, data):
    t = random_terrain(seed, 14, 14, 70.0, 250.0, 200.0, sea=True, rough=0.4)
    ref = Reference(t)
    clearance = 20.0
    model = ClearanceModel(t, np.array([800.0, 800.0, 1200.0]), clearance)
    a = np.array([data.draw(st.floats(0, 800)), data.draw(st.floats(0, 800)), 0.0])
    b = np.array([data.draw(st.floats(0, 800)), data.draw(st.floats(0, 800)), 0.0])
    a[2] = float(t.height(a[0], a[1])) + data.draw(st.floats(15, 150))
    b[2] = float(t.height(b[0], b[1])) + data.draw(st.floats(15, 150))
    if not model.segments_free(a, b)[0]:
        return
    s = np.linspace(0.0, 1.0, 2001)[:, None]
    pts = a + s * (b - a)
    gap = pts[:, 2] - ref.h(pts[:, 0], pts[:, 1])
    assert gap.min() >= clearance - 1e-6
    for q in pts[np.argsort(gap)[:3]]:
        assert brute_clearance(ref, q, n=101, polish=6) >= clearance - 1e-6


# -- the bundled real scenario --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def jacksboro():
    return Scenario.load("jacksboro")


def test_jacksboro_loads_as_documented(jacksboro):
    sc = jacksboro
    t = sc.terrain
    assert isinstance(t, RasterTerrain) and sc.dem is not None and sc.is_dem
    assert sc.world.size_m == (10000.0, 10000.0, 1400.0) and sc.world.cell_m == (100.0, 100.0, 25.0)
    assert 300 < t.posts_z.min() < 400 and 1000 < t.posts_z.max() < 1077  # the window of a 236-1076 m DEM
    assert sc.geo is not None and sc.geo.crs == "EPSG:32616"
    # the mission was given in lon/lat/alt: it is where the file says
    lon, lat, alt = sc.geo.to_lonlat_alt(sc.start_m)
    assert (lon, lat, alt) == pytest.approx((-84.31598, 36.51791, 567.0), abs=1e-9)
    # the straight line crosses the ridges
    s = np.linspace(0, 1, 400)[:, None]
    line = sc.start + s * (sc.goal - sc.start)
    assert (line[:, 2] - t.height(line[:, 0], line[:, 1])).min() < -300


def _independent_path_check(sc, path, spacing=2.0):
    """The path against scipy's spline directly: every sample's vertical gap, and the brute-force
    Euclidean clearance of the lowest samples."""
    ref = Reference(sc.terrain)
    p = acoplan.metrics.resample_polyline(np.asarray(path, dtype=float), spacing)
    gap = p[:, 2] - ref.h(p[:, 0], p[:, 1])
    assert gap.min() >= sc.clearance_m - 1e-6
    for q in p[np.argsort(gap)[:8]]:
        assert brute_clearance(ref, q, n=121, polish=8) >= sc.clearance_m - 1e-6
    return float(gap.min())


def test_jacksboro_astar_is_certified_and_independently_checked(jacksboro):
    sc = jacksboro
    r = acoplan.plan(sc, "astar")
    assert r.success, r.message
    assert len(r.path) > 2
    chk = acoplan.check_path(sc, r.path)
    assert chk.collision_free and chk.min_clearance_m >= sc.clearance_m
    _independent_path_check(sc, r.path)


def test_jacksboro_round_trips_and_replans(jacksboro, tmp_path, monkeypatch):
    sc = jacksboro
    d = sc.to_dict()
    assert Path(d["terrain"]["dem"]).is_absolute() and "size_m" not in d["world"] and "geo" not in d
    assert Scenario.from_dict(copy.deepcopy(d), source=sc.source) == sc
    # from another directory the absolute path still finds the raster
    monkeypatch.chdir(tmp_path)
    again = Scenario.from_dict(copy.deepcopy(d), source="elsewhere")
    assert dataclasses.replace(again, source=sc.source) == sc and again.terrain.key == sc.terrain.key
    moved = sc.replace(start_m=(1500.0, 2000.0, 700.0))
    assert moved.start_m == (1500.0, 2000.0, 700.0) and moved.terrain is sc.terrain
    assert acoplan.world_for(moved) is acoplan.world_for(sc)
    assert sc.with_cell((200.0, 200.0, 50.0)).world.size_m == sc.world.size_m
    with pytest.raises(ScenarioError, match="mission.start_m"):
        sc.replace(start_m=(1500.0, 2000.0, 1500.0))  # above the flight volume


# -- a GeoTIFF in another CRS ----------------------------------------------------------------------------
def _write_tif(path: Path, z: np.ndarray, transform, crs, nodata=None, dtype="float32", **kw):
    profile = dict(driver="GTiff", width=z.shape[1], height=z.shape[0], count=z.shape[0] and 1, dtype=dtype,
                   transform=transform, **kw)
    if crs is not None:
        profile["crs"] = crs
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.Env(GDAL_PAM_ENABLED="NO"):
        with rasterio.open(path, "w", **profile) as dst:
            dst.write(z.astype(dtype), 1)
    return path


def _hills(n=120, m=100, base=200.0):
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")  # rows, columns
    return base + 300.0 * np.exp(-((i - 50) ** 2 + (j - 45) ** 2) / 300.0) + 20.0 * np.sin(j / 7.0)


def _dem_dict(path, **terrain):
    return {
        "name": "dem-test",
        "world": {"cell_m": [100.0, 100.0, 50.0], "top_m": 900.0},
        "terrain": {"dem": str(path), **terrain},
        "mission": {"start_m": [300.0, 300.0, 450.0], "goal_m": [2500.0, 2500.0, 450.0], "clearance_m": 40.0},
    }


def test_web_mercator_geotiff_loads_and_plans(tmp_path):
    # a 120 x 100 raster of 50 m Web Mercator pixels at 36.5 N (about 40 m on the ground) with a hill
    from pyproj import Transformer

    x0, y0 = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True).transform(-84.3, 36.55)
    z = _hills()
    path = _write_tif(tmp_path / "merc.tif", z, from_origin(x0, y0, 50.0, 50.0), "EPSG:3857")
    sc = Scenario.from_dict(_dem_dict(path, resample_m=40.0), source=str(tmp_path / "s.toml"))
    t = sc.terrain
    assert sc.geo.crs.startswith("EPSG:326")  # reprojected to UTM: Web Mercator is no metric frame
    assert "UTM" in t.info["frame_crs"]
    # the world spans the raster's ground extent (50 m Mercator pixels are 50 cos(lat) m), less what the
    # rectangle inscribed in the raster's outline loses to the UTM grid's rotation there (1.6 degrees)
    k = math.cos(math.radians(36.5))
    assert 0.93 * 99 * 50 * k < sc.world.size_m[0] <= 99 * 50 * k
    assert 0.95 * 119 * 50 * k < sc.world.size_m[1] <= 119 * 50 * k
    # the hill is where the raster has it
    i, j = np.unravel_index(np.argmax(z), z.shape)
    hx, hy = Transformer.from_crs("EPSG:3857", "EPSG:4326", always_xy=True).transform(x0 + (j + 0.5) * 50,
                                                                                      y0 - (i + 0.5) * 50)
    top = sc.geo.from_lonlat_alt(hx, hy, 0.0)
    assert float(t.height(top[0], top[1])) == pytest.approx(z.max(), abs=5.0)
    r = acoplan.plan(sc, "astar")
    assert r.success, r.message
    assert acoplan.check_path(sc, r.path).collision_free
    _independent_path_check(sc, r.path, spacing=5.0)


def test_projected_raster_in_metres_is_planned_on_its_own_posts(tmp_path):
    # UTM 16N, 30 m posts: no resampling, the posts are the raster's
    z = _hills()
    path = _write_tif(tmp_path / "utm.tif", z, from_origin(740000.0, 4050000.0, 30.0, 30.0), "EPSG:32616")
    sc = Scenario.from_dict(_dem_dict(path, bounds=[740100.0, 4047100.0, 742900.0, 4049800.0]),
                            source=str(tmp_path / "s.toml"))
    t = sc.terrain
    assert sc.world.size_m[:2] == (2800.0, 2700.0) and t.dx == 30.0 and t.info["resampling"].startswith("none")
    assert (sc.geo.origin_x, sc.geo.origin_y) == (740100.0, 4047100.0)
    # post (row i, col j) of the file is at world (740000 + 15 + 30 j - 740100, 4050000 - 15 - 30 i - 4047100)
    for i, j in [(10, 10), (40, 60), (80, 90)]:
        x = 740015.0 + 30 * j - 740100.0
        y = 4049985.0 - 30 * i - 4047100.0
        assert float(t.height(x, y)) == pytest.approx(float(np.float32(z[i, j])), abs=1e-3)


# -- bad input: a clear ScenarioError naming the file and key, before anything is read -------------------
def refused(d, source="bad.toml"):
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(d, source=source)
    assert all(p.startswith(f"{source}: ") for p in exc.value.problems), exc.value.problems
    return str(exc.value)


@pytest.fixture()
def hills_tif(tmp_path):
    return _write_tif(tmp_path / "utm.tif", _hills(), from_origin(740000.0, 4050000.0, 30.0, 30.0), "EPSG:32616")


def test_missing_raster(tmp_path):
    msg = refused(_dem_dict(tmp_path / "nope.tif"))
    assert "terrain.dem: no such file" in msg and "nope.tif" in msg


def test_relative_path_is_relative_to_the_scenario_file(tmp_path, hills_tif):
    (tmp_path / "sub").mkdir()
    toml = tmp_path / "sub" / "s.toml"
    toml.write_text(f"""
[world]
cell_m = [100.0, 100.0, 50.0]
top_m = 900.0
[terrain]
dem = "../{hills_tif.name}"
[mission]
start_m = [300.0, 300.0, 450.0]
goal_m = [2500.0, 2500.0, 450.0]
clearance_m = 40.0
""")
    sc = Scenario.load(toml)
    assert sc.dem.path == str(hills_tif.resolve())
    msg = refused(_dem_dict("no/such/dir.tif"), source=str(toml))
    assert str(tmp_path / "sub" / "no" / "such" / "dir.tif") in msg


def test_not_a_raster_and_unreadable(tmp_path, hills_tif):
    text = tmp_path / "notes.tif"
    text.write_text("this is not a GeoTIFF\n" * 20)
    assert "terrain.dem:" in refused(_dem_dict(text)) and "not a raster" in refused(_dem_dict(text))
    head = tmp_path / "head.tif"  # the header's tags cut off: no georeferencing left
    head.write_bytes(hills_tif.read_bytes()[:300])
    assert "terrain.dem:" in refused(_dem_dict(head))
    data = hills_tif.read_bytes()
    broken = tmp_path / "truncated.tif"  # the tags intact, the posts cut off
    broken.write_bytes(data[: len(data) * 6 // 10])
    msg = refused(_dem_dict(broken))
    assert "terrain.dem: cannot read the posts of" in msg
    assert "is a directory" in refused(_dem_dict(tmp_path))


def test_raster_without_crs_needs_terrain_crs(tmp_path):
    path = _write_tif(tmp_path / "nocrs.tif", _hills(), from_origin(740000.0, 4050000.0, 30.0, 30.0), None)
    msg = refused(_dem_dict(path))
    assert "terrain.dem:" in msg and "no coordinate reference system" in msg and "terrain.crs" in msg
    sc = Scenario.from_dict(_dem_dict(path, crs="EPSG:32616"), source="ok.toml")
    assert sc.geo.crs == "EPSG:32616" and sc.terrain.dx == 30.0
    # terrain.crs must be a metric frame
    assert "terrain.crs:" in refused(_dem_dict(path, crs="EPSG:4326"))
    assert "terrain.crs:" in refused(_dem_dict(path, crs="not a crs"))


def test_window_outside_the_raster(hills_tif):
    msg = refused(_dem_dict(hills_tif, bounds=[730000.0, 4040000.0, 735000.0, 4045000.0]))
    assert "terrain.bounds:" in msg and "not inside the raster" in msg
    msg = refused(_dem_dict(hills_tif, bounds_lonlat=[-100.0, 10.0, -99.9, 10.1]))
    assert "terrain.bounds_lonlat:" in msg
    assert "terrain.bounds:" in refused(_dem_dict(hills_tif, bounds=[741000.0, 4047000.0, 740000.0, 4049000.0]))


def test_nodata_posts_are_refused_naming_how_many_and_where_or_filled(tmp_path):
    z = _hills().astype(np.float32)
    z[60:63, 40:42] = -9999.0
    path = _write_tif(tmp_path / "holes.tif", z, from_origin(740000.0, 4050000.0, 30.0, 30.0), "EPSG:32616",
                      nodata=-9999.0)
    msg = refused(_dem_dict(path))
    assert "terrain.dem: 6 nodata posts inside the window" in msg and "(lon, lat)" in msg
    assert "fill_nodata" in msg
    # a window beside the holes is fine
    d = _dem_dict(path, bounds=[740000.0, 4048500.0, 743000.0, 4050000.0])
    d["mission"]["goal_m"] = [2500.0, 1200.0, 450.0]
    ok = Scenario.from_dict(d, source="ok.toml")
    assert np.isfinite(ok.terrain.posts_z).all()
    filled = Scenario.from_dict(_dem_dict(path, fill_nodata=True), source="ok.toml")
    t = filled.terrain
    assert t.info["filled_posts"] == 6
    assert 100.0 < float(t.posts_z.min()) and float(t.posts_z.max()) < 600.0
    # NaN holes in a float raster without a nodata value count too
    z2 = _hills().astype(np.float32)
    z2[5, 5] = np.nan
    path2 = _write_tif(tmp_path / "nan.tif", z2, from_origin(740000.0, 4050000.0, 30.0, 30.0), "EPSG:32616")
    assert "terrain.dem: 1 nodata post inside the window" in refused(_dem_dict(path2))


def test_nodata_in_a_geographic_raster_is_found_before_reprojection(tmp_path):
    z = _hills().astype(np.float32)
    z[70, 30] = -32768.0
    # 1 arc-second posts (about 25 m x 31 m here): reprojected to UTM
    path = _write_tif(tmp_path / "geo.tif", z, from_origin(-84.30, 36.55, 1 / 3600, 1 / 3600), "EPSG:4326",
                      nodata=-32768.0)
    d = _dem_dict(path)
    d["mission"]["goal_m"] = [2000.0, 2500.0, 450.0]
    msg = refused(d)
    assert "terrain.dem: 1 nodata post inside the window" in msg and "(lon, lat) (-84.29153, 36.53042)" in msg
    sc = Scenario.from_dict(_dem_dict(path, fill_nodata=True) | {"mission": d["mission"]}, source="ok.toml")
    assert sc.terrain.info["filled_posts"] == 1 and "UTM zone 16N" in sc.terrain.info["frame_crs"]


def test_unreadable_file_is_refused(hills_tif, monkeypatch):
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(hills_tif) else real(p, mode))
    assert "terrain.dem: cannot read" in refused(_dem_dict(hills_tif))


def test_window_too_large_for_the_grid_is_refused_before_reading(hills_tif, monkeypatch):
    def no_read(*a, **k):
        raise AssertionError("posts were read before the size check")

    monkeypatch.setattr(rasterio.io.DatasetReader, "read", no_read)
    msg = refused({**_dem_dict(hills_tif), "world": {"cell_m": [1.0, 1.0, 1.0], "top_m": 900.0}})
    assert "world.cell_m:" in msg and "nodes, more than the limit" in msg and "would fit" in msg
    monkeypatch.setattr(R, "MAX_POSTS", 1000)
    msg = refused(_dem_dict(hills_tif))
    assert "terrain.resample_m:" in msg and "posts, more than the limit of 1,000" in msg
    assert "resample_m = " in msg
    # the suggested resample_m does fit
    fit = float(msg.split("resample_m = ")[1].split(" ")[0])
    monkeypatch.undo()
    monkeypatch.setattr(R, "MAX_POSTS", 1000)
    sc = Scenario.from_dict(_dem_dict(hills_tif, resample_m=fit), source="ok.toml")
    assert sc.terrain.posts_z.size <= 1000


def test_start_or_goal_outside_the_window(hills_tif):
    d = _dem_dict(hills_tif)
    d["mission"]["start_m"] = [-50.0, 300.0, 450.0]
    msg = refused(d)
    assert "mission.start_m:" in msg and "outside the DEM window" in msg
    d = _dem_dict(hills_tif)
    del d["mission"]["goal_m"]
    d["mission"]["goal_lonlat_alt"] = [-80.0, 36.0, 400.0]
    msg = refused(d)
    assert "mission.goal_lonlat_alt:" in msg and "outside the DEM window" in msg


def test_other_bad_keys_name_the_key(hills_tif, tmp_path):
    cases = [
        (dict(band=2), "terrain.band"),
        (dict(band=True), "terrain.band"),
        (dict(bounds=[1, 2, 3]), "terrain.bounds"),
        (dict(bounds=[740100.0, 4047100.0, 742900.0, 4049800.0], bounds_lonlat=[-84.3, 36.5, -84.2, 36.6]),
         "terrain.bounds_lonlat"),
        (dict(bounds_lonlat=[-84.3, 36.5, -84.2, 95.0]), "terrain.bounds_lonlat"),
        (dict(resample_m=-5.0), "terrain.resample_m"),
        (dict(fill_nodata="yes"), "terrain.fill_nodata"),
        (dict(sea_surface=1), "terrain.sea_surface"),
        (dict(peaks=[]), "terrain.peaks"),
    ]
    for extra, key in cases:
        assert f"bad.toml: {key}:" in refused(_dem_dict(hills_tif, **extra)), (extra, key)
    d = _dem_dict(hills_tif)
    d["world"]["size_m"] = [1000.0, 1000.0, 500.0]
    assert "world.size_m: a DEM world's x/y extent is its window's" in refused(d)
    d = _dem_dict(hills_tif)
    del d["world"]["top_m"]
    assert "world.top_m: missing key" in refused(d)
    d = _dem_dict(hills_tif)
    d["geo"] = {"origin_lat_deg": 36.5, "origin_lon_deg": -84.0}
    assert "bad.toml: geo: a DEM world's geographic frame comes from its raster" in refused(d)
    d = _dem_dict(hills_tif)
    d["mission"]["start_lonlat_alt"] = [-84.3, 36.5, 400.0]
    assert "give mission.start_m or mission.start_lonlat_alt, not both" in refused(d)
    d = _dem_dict(hills_tif)
    d["terrain"]["dem"] = 12
    assert "terrain.dem: expected the path" in refused(d)
    # a DEM key in a peak world
    from conftest import small_dict

    d = small_dict()
    d["terrain"]["bounds"] = [0, 0, 1, 1]
    d["world"]["top_m"] = 500.0
    msg = refused(d)
    assert "terrain.bounds: only with terrain.dem" in msg and "world.top_m: only for a DEM terrain" in msg


def test_errors_are_fast_and_allocate_nothing_when_the_file_is_wrong(tmp_path, monkeypatch):
    import time

    opened = []
    real = rasterio.open
    monkeypatch.setattr(rasterio, "open", lambda *a, **k: opened.append(a) or real(*a, **k))
    d = _dem_dict(tmp_path / "nope.tif")
    d["mission"]["clearance_m"] = -1.0
    t0 = time.perf_counter()
    msg = refused(d)
    assert time.perf_counter() - t0 < 1.0
    assert "mission.clearance_m" in msg and not opened  # the cheap problems first: no raster opened


def test_bundled_names_list_the_dem_world():
    with pytest.raises(ScenarioError) as exc:
        Scenario.load("no-such-world")
    assert "known names: complex, simple; over real terrain (a DEM): jacksboro" in str(exc.value)


def test_bundled_geotiff_is_what_the_tool_makes(tmp_path):
    """The tool remakes the bundled file from matplotlib's sample: the same posts, georeferencing and
    tags (the compressed bytes may differ with another zlib), and --check agrees."""
    import subprocess
    import sys

    tool = Path(__file__).resolve().parent.parent / "tools" / "make_jacksboro_dem.py"
    out = tmp_path / "j.tif"
    subprocess.run([sys.executable, str(tool), "--out", str(out)], check=True, capture_output=True)
    with rasterio.open(out) as a, rasterio.open(DEM) as b:
        assert np.array_equal(a.read(1), b.read(1)) and a.read(1).shape == (344, 403)
        assert a.transform == b.transform and a.crs == b.crs and a.tags() == b.tags()
        assert (int(b.read(1).min()), int(b.read(1).max())) == (236, 1076)
    done = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True)
    assert done.returncode == 0 and "matches" in done.stdout
    assert os.path.getsize(DEM) < 300_000


# -- rasters from the outside world (an outside sweep found these) ------------------------------------------
def test_utm_rasters_of_either_datum_are_read_on_their_own_posts(tmp_path):
    """pyproj's angular distortion of transverse Mercator is ~1e-6 degrees of noise: a WGS 84 or an
    ETRS89 UTM raster is conformal, read on its own posts, not resampled into WGS 84 UTM."""
    for crs, x0 in (("EPSG:32633", 520000.0), ("EPSG:25832", 480000.0)):
        z = _hills()
        path = _write_tif(tmp_path / f"{crs[5:]}.tif", z, from_origin(x0, 5600000.0, 30.0, 30.0), crs)
        sc = Scenario.from_dict(_dem_dict(path), source="ok.toml")
        t = sc.terrain
        assert t.info["resampling"].startswith("none"), (crs, t.info)
        assert t.info["frame_crs"] == t.info["source_crs"] and t.info["frame"].startswith("the raster's own CRS")
        assert sc.geo.crs == crs


def test_nodata_beyond_the_posts_is_left_out_of_the_resampling_not_filled_into_it(tmp_path):
    """Two nodata columns just west of the window: the 90 m posts average the valid 30 m pixels
    under them (a ramp, so the value is known), not an interpolated fill of the nodata ones."""
    z = 300.0 + 60.0 * np.arange(120)[None, :] + 0.0 * np.arange(110)[:, None]
    z[:, :2] = -9999.0
    e0, n0 = 400000.0, 5500000.0
    path = _write_tif(tmp_path / "edge.tif", z, from_origin(e0, n0, 30.0, 30.0), "EPSG:32633", nodata=-9999.0)
    d = _dem_dict(path, bounds=[e0 + 90.0, n0 - 3000.0, e0 + 3400.0, n0 - 100.0], resample_m=90.0)
    d["world"] = {"cell_m": [90.0, 90.0, 100.0], "top_m": 9000.0}
    d["mission"] = {"start_m": [100.0, 100.0, 8500.0], "goal_m": [3000.0, 2700.0, 8500.0], "clearance_m": 40.0}
    t = Scenario.from_dict(d, source="ok.toml").terrain
    assert t.info["filled_posts"] == 0 and t.info["resampling"].startswith("average")
    # the west posts' 90 m footprint [e0 + 45, e0 + 135] holds half of pixel 1 (nodata) and pixels 2, 3:
    # the valid ones' mean (420 + 480 weighted 1 : 1, half of pixel 1 left out) -> 468 as GDAL weights them
    assert t.posts_z[0, :3] == pytest.approx([468.0] * 3)
    assert t.posts_z[1, :3] == pytest.approx([630.0] * 3)


def test_a_rotated_or_sheared_raster_without_a_window_gets_the_rectangle_inside_its_posts(tmp_path):
    from affine import Affine

    e0, n0, res = 400000.0, 5500000.0, 30.0
    th = math.radians(20.0)
    cols, rows = np.meshgrid(np.arange(120) + 0.5, np.arange(110) + 0.5)
    for name, tf in (("rot", Affine(res * math.cos(th), res * math.sin(th), e0, res * math.sin(th),
                                     -res * math.cos(th), n0)),
                     ("shear", Affine(res, 5.0, e0, 0.0, -res, n0))):
        east = tf.a * cols + tf.b * rows + tf.c
        north = tf.d * cols + tf.e * rows + tf.f
        z = 300.0 + 0.02 * (east - e0) - 0.01 * (north - n0)  # a plane: known everywhere
        path = _write_tif(tmp_path / f"{name}.tif", z, tf, "EPSG:32633")
        d = _dem_dict(path)
        d["world"] = {"cell_m": [60.0, 60.0, 20.0], "top_m": 900.0}
        d["mission"] = {"start_m": [300.0, 300.0, 850.0], "goal_m": [1200.0, 1000.0, 850.0], "clearance_m": 40.0}
        sc = Scenario.from_dict(d, source="ok.toml")
        w, h = sc.world.size_m[:2]
        assert w > 1500.0 and h > 1500.0, (name, w, h)
        xs = np.linspace(0.0, w, 7)
        ys = np.linspace(0.0, h, 7)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        ex, ny_ = X + sc.geo.origin_x, Y + sc.geo.origin_y
        want = 300.0 + 0.02 * (ex - e0) - 0.01 * (ny_ - n0)
        # (GDAL's warper places source pixels to 0.125 pixel, 3.75 m here, on a slope of 0.022: <= 0.09 m)
        assert np.abs(sc.terrain.height(X, Y) - want).max() < 0.1, name


def test_a_geographic_raster_across_the_antimeridian_loads_whole_or_in_part(tmp_path):
    from affine import Affine

    w_, h_, dl, dp = 130, 120, 0.0003, 0.00027
    z = 300.0 + 50.0 * np.sin(np.arange(w_)[None, :] / 10.0) + 0.0 * np.arange(h_)[:, None]
    path = _write_tif(tmp_path / "anti.tif", z, Affine(dl, 0, 179.98, 0, -dp, -17.0 + h_ * dp), "EPSG:4326")

    def truth(lon):
        lon = np.where(lon < 0.0, lon + 360.0, lon)
        return 300.0 + 50.0 * np.sin(((lon - 179.98) / dl - 0.5) / 10.0)

    for window, west_of_180 in (({}, True), ({"bounds": [180.0005, -16.9995, 180.018, -16.971]}, False),
                                ({"bounds_lonlat": [-179.9995, -16.9995, -179.982, -16.971]}, False)):
        d = _dem_dict(path, **window)
        d["world"] = {"cell_m": [60.0, 60.0, 20.0], "top_m": 900.0}
        d["mission"] = {"start_m": [100.0, 100.0, 450.0], "goal_m": [1000.0, 1000.0, 450.0], "clearance_m": 40.0}
        sc = Scenario.from_dict(d, source="ok.toml")
        sx, sy = sc.world.size_m[:2]
        rng = np.random.default_rng(0)
        p = np.column_stack([rng.uniform(0, sx, 500), rng.uniform(0, sy, 500), np.zeros(500)])
        lla = sc.geo.to_lonlat_alt(p)
        assert np.abs(sc.terrain.height(p[:, 0], p[:, 1]) - truth(lla[:, 0])).max() < 0.1, window
        if not window:  # the whole raster: both sides of the antimeridian
            assert lla[:, 0].min() < -179.99 and lla[:, 0].max() > 179.99 and sx > 3500.0
        else:
            assert (lla[:, 0] < 0.0).all()


def test_tiny_and_truncated_rasters_say_what_is_wrong_with_the_file(tmp_path, hills_tif):
    one = _write_tif(tmp_path / "one.tif", np.array([[5.0]]), from_origin(400000.0, 5500000.0, 100.0, 100.0),
                     "EPSG:32633")
    msg = refused(_dem_dict(one))
    assert "terrain.dem:" in msg and "1 x 1 posts" in msg and "at least 4" in msg
    head = tmp_path / "head.tif"
    head.write_bytes(hills_tif.read_bytes()[:200])
    for extra in ({}, {"crs": "EPSG:32616"}):
        msg = refused(_dem_dict(head, **extra))
        assert "damaged or truncated" in msg, msg


def test_the_validation_heights_are_the_kernels_surface():
    """height_light (numpy, what loading a scenario uses) and height (compiled) are one surface, inside
    the posts, outside them (clamped) and under the sea clip."""
    for seed, sea in ((1, True), (2, False)):
        t = random_terrain(seed, 9, 11, 40.0, 200.0, 30.0, sea, rough=0.5)
        x0, x1, y0, y1 = t.extent_m
        rng = np.random.default_rng(seed)
        x = rng.uniform(x0 - 200.0, x1 + 200.0, 3000)
        y = rng.uniform(y0 - 200.0, y1 + 200.0, 3000)
        x[:9] = np.asarray(t.posts_x)[:9]  # on post and cell edges too
        assert np.abs(t.height_light(x, y) - t.height(x, y)).max() < 1e-9
        assert t.height_light(x[:6].reshape(2, 3), y[:6].reshape(2, 3)).shape == (2, 3)


def _write_scaled(path, raw, transform, crs, dtype, scale=None, offset=None, unit=None, nodata=None):
    profile = dict(driver="GTiff", width=raw.shape[1], height=raw.shape[0], count=1, dtype=dtype,
                   transform=transform, crs=crs)
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.Env(GDAL_PAM_ENABLED="NO"):
        with rasterio.open(path, "w", **profile) as dst:
            dst.write(raw.astype(dtype), 1)
            if scale is not None:
                dst.scales = (scale,)
            if offset is not None:
                dst.offsets = (offset,)
            if unit is not None:
                dst.units = (unit,)
    return path


@pytest.mark.parametrize("how", ["offset", "decimetres", "feet", "us-feet", "resampled"])
def test_band_scale_offset_and_unit_give_the_elevations(tmp_path, how):
    """GDAL's elevation = raw x scale + offset, in the band's unit: a DEM stored as h - 1000 m with
    offset 1000 was planned 1000 m too low, and a straight path through the hill reported
    collision-free (an outside sweep). Every encoding gives the same surface, and A* clears it."""
    h = _hills()
    tf = from_origin(740000.0, 4050000.0, 30.0, 30.0)
    crs = "EPSG:32616"
    if how == "offset":
        path = _write_scaled(tmp_path / "o.tif", h - 1000.0, tf, crs, "float32", offset=1000.0)
    elif how == "decimetres":
        path = _write_scaled(tmp_path / "d.tif", np.round((h - 300.0) * 10.0), tf, crs, "int16", scale=0.1,
                             offset=300.0)
    elif how == "feet":
        path = _write_scaled(tmp_path / "f.tif", h / 0.3048, tf, crs, "float32", unit="ft")
    elif how == "us-feet":
        path = _write_scaled(tmp_path / "u.tif", h * 3937.0 / 1200.0, tf, crs, "float32", unit="US survey foot")
    else:  # Web Mercator: reprojected, and the offset applied before the warper sees the pixels
        from pyproj import Transformer

        x0, y0 = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True).transform(-84.3, 36.55)
        tf = from_origin(x0, y0, 40.0, 40.0)
        path = _write_scaled(tmp_path / "m.tif", h - 1000.0, tf, "EPSG:3857", "float32", offset=1000.0)
    sc = Scenario.from_dict(_dem_dict(path), source=str(tmp_path / "s.toml"))
    z = sc.terrain.posts_z
    if how == "resampled":
        assert z.min() > h.min() - 5.0 and z.max() == pytest.approx(h.max(), abs=5.0)
        assert "raw x 1 + 1000" in sc.terrain.info["elevations"]
    else:
        ref = h.T[:, ::-1]  # rows -> y northwards
        assert np.allclose(z, ref, atol=0.051), float(np.abs(z - ref).max())
        assert sc.terrain.info["elevations"]
    r = acoplan.plan(sc, "astar")
    assert r.success, r.message
    _independent_path_check(sc, r.path, spacing=5.0)


def test_unknown_units_implausible_elevations_and_bad_georeferencing_are_refused(tmp_path):
    h = _hills()
    tf = from_origin(740000.0, 4050000.0, 30.0, 30.0)
    msg = refused(_dem_dict(_write_scaled(tmp_path / "c.tif", h, tf, "EPSG:32616", "float32", unit="furlong")))
    assert "terrain.band" in msg and "'furlong'" in msg
    # an untagged SRTM void, and one float32 post at 3.4e38: named with where they are
    raw = h.copy()
    raw[10, 20] = -32768.0
    msg = refused(_dem_dict(_write_scaled(tmp_path / "v.tif", raw, tf, "EPSG:32616", "int16")))
    assert "1 post" in msg and "-32768 m at (" in msg and "untagged nodata" in msg
    raw = h.copy()
    raw[3, 4] = 3.4e38
    assert "3.4e+38 m at (" in refused(_dem_dict(_write_scaled(tmp_path / "b.tif", raw, tf, "EPSG:32616",
                                                                 "float32")))
    # the same void tagged as nodata is nodata (refused as such, or filled)
    tagged = _write_scaled(tmp_path / "t.tif", np.where(np.arange(h.size).reshape(h.shape) == 220, -32768, h), tf,
                           "EPSG:32616", "int16", nodata=-32768)
    assert "nodata post" in refused(_dem_dict(tagged))
    Scenario.from_dict(_dem_dict(tagged, fill_nodata=True), source=str(tmp_path / "s.toml"))
    # a CRS in the file but no geotransform (rasterio's identity stand-in): no coordinates, whatever the CRS
    assert "not georeferenced" in refused(_dem_dict(_write_scaled(tmp_path / "g.tif", h, None, "EPSG:32633",
                                                                    "float32")))
    # a geographic tag on coordinates in metres
    msg = refused(_dem_dict(_write_scaled(tmp_path / "w.tif", h, tf, "EPSG:4326", "float32")))
    assert "wrong CRS tag" in msg and "terrain.dem" in msg


def test_a_lonlat_window_on_a_conic_raster_keeps_its_size(tmp_path):
    """A 4 km longitude/latitude box on a Lambert conformal conic raster, 9 degrees from its central
    meridian (the raster's grid turned by ~5.7 degrees against north), planned in UTM: the rectangle is
    inscribed once, in the frame; inscribing the raster-CRS rectangle again made a 3.2 km world."""
    from pyproj import Geod, Transformer

    crs = "+proj=lcc +lat_1=33 +lat_2=45 +lat_0=39 +lon_0=-96 +datum=WGS84 +units=m +no_defs"
    x, y = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(-105.0, 39.5)
    path = _write_tif(tmp_path / "lcc.tif", np.full((240, 240), 500.0), from_origin(x - 3600, y + 3600, 30, 30), crs)
    dl = 2000 / 111000.0
    dL = 2000 / (111000.0 * math.cos(math.radians(39.5)))
    box = [-105 - dL, 39.5 - dl, -105 + dL, 39.5 + dl]
    d = _dem_dict(path, bounds_lonlat=box)
    d["world"] = {"cell_m": [50.0, 50.0, 25.0], "top_m": 1200.0}
    d["mission"] = {"start_m": [100.0, 100.0, 600.0], "goal_m": [3800.0, 3800.0, 600.0], "clearance_m": 30.0}
    sc = Scenario.from_dict(d, source=str(tmp_path / "s.toml"))
    g = Geod(ellps="WGS84")
    width = g.inv(box[0], 39.5, box[2], 39.5)[2]
    height = g.inv(-105.0, box[1], -105.0, box[3])[2]
    assert 0.99 * width < sc.world.size_m[0] <= width and 0.99 * height < sc.world.size_m[1] <= height


def test_a_ceiling_over_land_below_sea_level_warns_that_the_sea_surface_is_its_ground(tmp_path):
    path = _write_tif(tmp_path / "dead.tif", _hills(base=-480.0) - 300.0, from_origin(740000.0, 4050000.0, 30.0, 30.0),
                      "EPSG:32616")
    d = _dem_dict(path)
    d["mission"] = {"start_m": [300.0, 300.0, 60.0], "goal_m": [2500.0, 2500.0, 60.0], "clearance_m": 40.0}
    d["vehicle"] = {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0, "max_agl_m": 120.0}
    with pytest.warns(UserWarning, match="sea_surface = true: .* posts lie below 0 m .* ceiling"):
        Scenario.from_dict(d, source=str(tmp_path / "s.toml"))
    del d["vehicle"]["max_agl_m"]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Scenario.from_dict(d, source=str(tmp_path / "s.toml"))  # without a ceiling the clip is only conservative
    d["terrain"]["sea_surface"] = False
    d["mission"]["start_m"] = [300.0, 300.0, -400.0]
    assert "flight volume starts at sea level" in refused(d)


def test_a_reload_sees_changed_sidecars_and_vrt_sources(tmp_path):
    """Loading a DEM again in the same process reads it again when any file GDAL reads for it changed, not
    only the named one (an outside sweep: a VRT's source rewritten with a hill 300 m higher, and an offset
    added in an .aux.xml, were ignored by a reload, and A* planned through the hill)."""
    z = _hills()
    t = from_origin(740000.0, 4050000.0, 30.0, 30.0)
    src = _write_tif(tmp_path / "src.tif", z, t, "EPSG:32616")
    vrt = tmp_path / "dem.vrt"
    vrt.write_text(f"""<VRTDataset rasterXSize="{z.shape[1]}" rasterYSize="{z.shape[0]}">
  <SRS>EPSG:32616</SRS><GeoTransform>{t.c}, {t.a}, 0, {t.f}, 0, {t.e}</GeoTransform>
  <VRTRasterBand dataType="Float32" band="1"><SimpleSource>
    <SourceFilename relativeToVRT="1">src.tif</SourceFilename><SourceBand>1</SourceBand>
  </SimpleSource></VRTRasterBand></VRTDataset>""")
    d = _dem_dict(vrt)
    first = Scenario.from_dict(d, source=str(tmp_path / "s.toml"))
    assert Scenario.from_dict(d, source=str(tmp_path / "s.toml")).terrain is first.terrain  # cached
    _write_tif(src, z + 100.0, t, "EPSG:32616")  # the source re-surveyed, the VRT unchanged
    again = Scenario.from_dict(d, source=str(tmp_path / "s.toml"))
    assert again.terrain.posts_z.max() == pytest.approx(first.terrain.posts_z.max() + 100.0, abs=1e-3)
    # an offset given in a sidecar GDAL reads
    tif = _write_tif(tmp_path / "plain.tif", z, t, "EPSG:32616")
    d = _dem_dict(tif)
    before = Scenario.from_dict(d, source=str(tmp_path / "s.toml")).terrain.posts_z.max()
    Path(str(tif) + ".aux.xml").write_text('<PAMDataset><PAMRasterBand band="1"><Offset>100</Offset><Scale>1</Scale>'
                                          '</PAMRasterBand></PAMDataset>')
    after = Scenario.from_dict(d, source=str(tmp_path / "s.toml")).terrain.posts_z.max()
    assert after == pytest.approx(before + 100.0, abs=1e-3)


def test_a_frame_not_true_to_scale_is_refused(tmp_path):
    """terrain.crs as the world's frame must have ground metres over the window: Web Mercator at 60 N (a frame
    metre is half a ground metre) is refused naming the key and the scale (an outside sweep: a path certified
    30 m from the terrain passed 17 m from it); the raster's UTM zone is accepted; a raster without a CRS
    described by terrain.crs = Web Mercator is planned in its UTM zone instead."""
    from pyproj import Transformer

    x0, y0 = Transformer.from_crs("EPSG:4326", "EPSG:32633", always_xy=True).transform(15.0, 60.0)
    path = _write_tif(tmp_path / "utm33.tif", _hills(), from_origin(x0, y0, 30.0, 30.0), "EPSG:32633")
    msg = refused(_dem_dict(path, crs="EPSG:3857"))
    assert "terrain.crs:" in msg and "Mercator" in msg and "ground metres" in msg
    assert "scale there is 1.99" in msg or "scale there is 2.0" in msg  # 1 / cos(60 deg)
    assert "terrain.crs:" in refused(_dem_dict(path, crs="EPSG:3035"))  # equal-area: not conformal
    # UTM 33N's formulas on an ellipsoid 0.6 % too large: pyproj calls its scale 0.9996, the ground 1.006
    big = "+proj=tmerc +lon_0=15 +k=0.9996 +x_0=500000 +a=6416406 +rf=298.257223563 +units=m +no_defs"
    msg = refused(_dem_dict(path, crs=big))
    assert "terrain.crs:" in msg and "scale there is 1.005" in msg and "+a=6416406" in msg
    sc = Scenario.from_dict(_dem_dict(path, crs="EPSG:32633"), source=str(tmp_path / "s.toml"))
    assert sc.geo.crs == "EPSG:32633"
    mx, my = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True).transform(15.0, 60.0)
    bare = _write_tif(tmp_path / "nocrs.tif", _hills(), from_origin(mx, my, 60.0, 60.0), None)
    sc = Scenario.from_dict(_dem_dict(bare, crs="EPSG:3857"), source=str(tmp_path / "s.toml"))
    assert sc.geo.crs.startswith("EPSG:326") and "UTM" in sc.terrain.info["frame_crs"]
    # 60 m Mercator pixels are 30 m on the ground there: the world is ~30 m x 99 posts wide, not 60 m x 99
    assert 0.9 * 99 * 30 < sc.world.size_m[0] <= 1.001 * 99 * 30


def test_a_window_with_no_place_on_earth_or_far_away_is_refused_by_key(tmp_path):
    """An outside sweep: 1e7 m pixels put the window's centre outside UTM's domain (a bare ValueError from
    deep inside), and a lon/lat window on another continent was called 'empty'."""
    z = _hills(20, 20)
    huge = _write_tif(tmp_path / "huge.tif", z, from_origin(0.0, 0.0, 1e7, 1e7), "EPSG:32633")
    msg = refused(_dem_dict(huge))
    assert "terrain.dem:" in msg and "no longitude and latitude" in msg
    tif = _write_tif(tmp_path / "norway.tif", z, from_origin(500000.0, 6650000.0, 30.0, 30.0), "EPSG:32633")
    msg = refused(_dem_dict(tif, bounds_lonlat=[-84.3, 36.5, -84.2, 36.6]))
    assert "terrain.bounds_lonlat:" in msg and "inside the raster" in msg


def test_a_reload_sees_a_source_two_vrts_down_and_a_rewrite_that_kept_its_stamp(tmp_path):
    """GDAL lists a VRT's direct sources only: a VRT's VRT source's own source is followed too; a raster
    rewritten in place with its size and modification time restored (cp -p, rsync -t) is read again (its
    change time moved): both were missed by a reload (an outside sweep)."""
    z = _hills()
    t = from_origin(740000.0, 4050000.0, 30.0, 30.0)
    base = _write_tif(tmp_path / "base.tif", z, t, "EPSG:32616")
    for name, src in (("mid.vrt", "base.tif"), ("top.vrt", "mid.vrt")):
        (tmp_path / name).write_text(f"""<VRTDataset rasterXSize="{z.shape[1]}" rasterYSize="{z.shape[0]}">
  <SRS>EPSG:32616</SRS><GeoTransform>{t.c}, {t.a}, 0, {t.f}, 0, {t.e}</GeoTransform>
  <VRTRasterBand dataType="Float32" band="1"><SimpleSource>
    <SourceFilename relativeToVRT="1">{src}</SourceFilename><SourceBand>1</SourceBand>
  </SimpleSource></VRTRasterBand></VRTDataset>""")
    d = _dem_dict(tmp_path / "top.vrt")
    first = Scenario.from_dict(d, source=str(tmp_path / "s.toml")).terrain.posts_z.max()
    _write_tif(base, z + 100.0, t, "EPSG:32616")
    again = Scenario.from_dict(d, source=str(tmp_path / "s.toml")).terrain.posts_z.max()
    assert again == pytest.approx(first + 100.0, abs=1e-3)
    tif = _write_tif(tmp_path / "same.tif", z, t, "EPSG:32616")
    d = _dem_dict(tif)
    before = Scenario.from_dict(d, source=str(tmp_path / "s.toml")).terrain.posts_z.max()
    st = os.stat(tif)
    _write_tif(tif, z + 50.0, t, "EPSG:32616")
    os.utime(tif, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert os.stat(tif).st_size == st.st_size and os.stat(tif).st_mtime_ns == st.st_mtime_ns
    after = Scenario.from_dict(d, source=str(tmp_path / "s.toml")).terrain.posts_z.max()
    assert after == pytest.approx(before + 50.0, abs=1e-3)


def test_a_window_wider_than_a_utm_zone_gets_a_frame_true_to_scale(tmp_path):
    """The UTM zone of the window's centre is off by 0.16 % on a window across two zones at the equator (an
    outside sweep; a frame given in terrain.crs was refused for it): such a window gets a transverse Mercator
    on its own central meridian, true to scale within 0.1 % (measured here with WGS 84 geodesics); a window
    inside one zone keeps the zone."""
    from pyproj import Geod

    from acoplan.geo import frame_of

    lon = np.arange(-0.7, 1.6, 0.01)
    lat = np.arange(0.5, -0.5, -0.01)
    z = 100.0 + 50.0 * np.sin(lon[None, :] * 3.0) * np.cos(lat[:, None] * 5.0)
    tif = _write_tif(tmp_path / "equator.tif", z, from_origin(-0.705, 0.505, 0.01, 0.01), "EPSG:4326")

    def load(box):
        d = _dem_dict(tif, bounds_lonlat=box, resample_m=500.0)
        d["world"]["cell_m"] = [1000.0, 1000.0, 50.0]
        d["mission"].update(start_m=[5000.0, 5000.0, 450.0], goal_m=[20000.0, 20000.0, 450.0])
        return Scenario.from_dict(d, source=str(tmp_path / "s.toml"))

    wide = load([-0.6, -0.4, 0.6, 0.4])
    assert "transverse Mercator" in wide.terrain.info["frame"], wide.terrain.info["frame"]
    fr, g = frame_of(wide), Geod(ellps="WGS84")
    for x in np.linspace(0.0, wide.size[0], 7):
        for y in np.linspace(0.0, wide.size[1], 5):
            ll = fr.to_lonlat_alt(np.array([[x - 5.0, y, 0.0], [x + 5.0, y, 0.0]]))
            d = g.inv(ll[0, 0], ll[0, 1], ll[1, 0], ll[1, 1])[2]
            assert abs(d / 10.0 - 1.0) <= 1e-3
    inside = load([0.5, -0.4, 1.5, 0.4])
    assert inside.geo.crs == "EPSG:32631"
