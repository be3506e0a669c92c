"""Rigorous terrain bounds (acoplan.terrain.bounds) and the certified box corridor (acoplan.corridor)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import acoplan
from acoplan.corridor import BoxCertifier, box_overlaps, corridor, free_space_boxes
from acoplan.terrain import RasterTerrain


def _dense(lo, hi, n=9):
    g = [np.linspace(lo[a], hi[a], n) for a in range(3)]
    X, Y, Z = np.meshgrid(*g, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


@pytest.fixture(scope="module")
def complex_sc():
    return acoplan.Scenario.load("complex")


def test_peak_height_range_contains_dense_samples_and_is_tight(complex_sc):
    t = complex_sc.terrain
    rng = np.random.default_rng(1)
    gaps = []
    for _ in range(25):
        x0, y0 = rng.uniform(-100, 9800, 2)
        w, h = rng.uniform(0.5, 2000, 2)
        lo, hi = t.height_range(x0, x0 + w, y0, y0 + h)
        H = t.height_grid(np.linspace(x0, x0 + w, 301), np.linspace(y0, y0 + h, 301))
        assert lo <= H.min() and H.max() <= hi
        gaps.append((hi - H.max(), H.min() - lo))
    gaps = np.array(gaps)
    # within the branch and bound's tolerance (0.5 m) plus the sampling's own error
    assert np.median(gaps) < 1.0 and gaps.max() < 12.0


def test_peak_cell_bounds_contain_samples(complex_sc):
    t = complex_sc.terrain
    xe = np.linspace(2000, 2200, 21)  # 10 m cells, as the corridor's bound grid
    ye = np.linspace(2500, 2660, 17)
    lo, hi = t.cell_bounds(xe, ye)
    for i in range(0, 20, 3):
        for j in range(0, 16, 3):
            H = t.height_grid(np.linspace(xe[i], xe[i + 1], 25), np.linspace(ye[j], ye[j + 1], 25))
            assert lo[i, j] <= H.min() and H.max() <= hi[i, j]
            assert hi[i, j] - H.max() < 15.0  # a steep flank: the peaks' extremes lie apart


@pytest.mark.parametrize("sea", [False, True])
def test_raster_height_range_against_scipy(sea):
    from scipy.interpolate import RectBivariateSpline

    rng = np.random.default_rng(2)
    z = np.cumsum(np.cumsum(rng.normal(0, 8, (18, 15)), axis=0), axis=1) - 20.0
    t = RasterTerrain(z, 100.0, 50.0, 40.0, 50.0, sea_surface=sea)
    ref = RectBivariateSpline(t.posts_x, t.posts_y, z, kx=3, ky=3, s=0)
    gaps = []
    for _ in range(30):
        x0 = rng.uniform(0, 800)
        y0 = rng.uniform(0, 800)
        w, h = rng.uniform(0.1, 400, 2)
        lo, hi = t.height_range(x0, x0 + w, y0, y0 + h)
        xs = np.clip(np.linspace(x0, x0 + w, 120), t.posts_x[0], t.posts_x[-1])
        ys = np.clip(np.linspace(y0, y0 + h, 120), t.posts_y[0], t.posts_y[-1])
        H = ref(xs, ys)
        if sea:
            H = np.maximum(H, 0.0)
        assert lo <= H.min() + 1e-9 and H.max() <= hi + 1e-9
        gaps.append((hi - H.max(), H.min() - lo))
    assert np.max(gaps) < 2.0


def test_raster_cell_bounds_contain_samples():
    rng = np.random.default_rng(3)
    z = rng.normal(100, 30, (10, 10))
    t = RasterTerrain(z, 0.0, 0.0, 30.0, 30.0)
    xe = np.linspace(-20, 300, 9)
    ye = np.linspace(10, 280, 7)
    lo, hi = t.cell_bounds(xe, ye)
    for i in range(8):
        for j in range(6):
            H = t.height_grid(np.linspace(xe[i], xe[i + 1], 30), np.linspace(ye[j], ye[j + 1], 30))
            assert lo[i, j] <= H.min() and H.max() <= hi[i, j]


def _assert_boxes_free(sc, lo, hi, agl=None):
    t = sc.terrain
    for a, b in zip(lo, hi):
        assert np.all(a >= -1e-9) and np.all(b <= np.asarray(sc.size) + 1e-9) and np.all(b > a)
        p = _dense(a, b)
        d = t.clearance(p)  # the exact Euclidean clearance, independent of the bounds
        assert d.min() >= sc.clearance_m, (a, b, d.min())
        if agl is not None:
            assert np.max(p[:, 2] - t.height(p[:, 0], p[:, 1])) <= agl


@pytest.mark.parametrize("seed_kind", ["straight", "zigzag"])
def test_corridor_boxes_free_chained_and_covering(complex_sc, seed_kind):
    sc = complex_sc
    if seed_kind == "straight":
        seed = np.vstack([sc.start, sc.goal])  # through the terrain: the corridor goes over it
    else:
        seed = np.array([sc.start, [2000.0, 6000.0, 400.0], [6000.0, 4000.0, 100.0], sc.goal])
    C = corridor(sc, seed)
    assert C.n_boxes >= 2
    _assert_boxes_free(sc, C.lo, C.hi)
    assert C.contains(sc.start)[0] and C.contains(sc.goal)[0]
    assert np.all(C.overlap_hi - C.overlap_lo >= 2.0 - 1e-9)  # consecutive boxes overlap in a solid box
    # every point of the seed's ground track lies in the footprint of the box covering it
    for (a, b), lo, hi in zip(C.covers, C.lo, C.hi):
        xy = C.seed_m[a:b + 1, :2]
        assert np.all(xy >= lo[:2] - 1e-6) and np.all(xy <= hi[:2] + 1e-6)
    assert C.covers[0, 0] == 0 and C.covers[-1, 1] == len(C.seed_m) - 1
    # the boxes grew: far larger than the initial runs
    assert np.median(np.min((C.hi - C.lo)[:, :2], axis=1)) > 200.0


def test_corridor_under_a_ceiling():
    sc = acoplan.Scenario.load("simple")
    sc = sc.replace(vehicle=dataclasses.replace(sc.vehicle, max_agl_m=600.0))
    C = corridor(sc, np.vstack([sc.start, [1000.0, 8000.0, 300.0], sc.goal]))
    _assert_boxes_free(sc, C.lo, C.hi, agl=600.0)


def test_free_space_boxes_and_overlaps(complex_sc):
    sc = complex_sc
    cert = BoxCertifier(sc)
    lo, hi, sb, gb = free_space_boxes(sc, cell_m=1000.0, levels=2, certifier=cert)
    assert sb is not None and gb is not None
    _assert_boxes_free(sc, lo, hi)
    pairs = box_overlaps(lo, hi, min_thickness_m=1.0, min_face_m=10.0)
    assert pairs
    ext = np.minimum(hi[[i for i, _ in pairs]], hi[[j for _, j in pairs]]) - \
        np.maximum(lo[[i for i, _ in pairs]], lo[[j for _, j in pairs]])
    # never a corner or edge contact: at least two sides of every intersection have length
    assert np.all(np.sort(ext, axis=1)[:, 1] >= 10.0 - 1e-9)


def _assert_regions_free(sc, C, agl=None, n=12):
    """Dense points of every region {A p <= b} (not just its bounding box): exact clearance, ceiling."""
    t = sc.terrain
    total = 0
    for i in range(C.n_boxes):
        A, b = C.halfspaces(i)
        p = _dense(C.lo[i], C.hi[i], n)
        p = p[np.all(p @ A.T <= b + 1e-9, axis=1)]
        total += len(p)
        if len(p) == 0:
            continue
        assert t.clearance(p).min() >= sc.clearance_m
        if agl is not None:
            assert np.max(p[:, 2] - t.height(p[:, 0], p[:, 1])) <= agl
    assert total > 100 * C.n_boxes


@pytest.mark.parametrize("name", ["complex", "jacksboro"])
def test_sloped_corridor_regions_free_and_chained(name):
    sc = acoplan.Scenario.load(name)
    C = corridor(sc, np.vstack([sc.start, sc.goal]), run_m=100.0, shape="sloped")
    assert C.floor_planes is not None and C.floor_planes.shape == (C.n_boxes, 3)
    agl = getattr(sc.vehicle, "max_agl_m", None)
    if agl is not None:
        assert C.ceil_planes is not None
    _assert_regions_free(sc, C, agl)
    assert C.contains(sc.start)[0] and C.contains(sc.goal)[0]
    # consecutive regions share a solid: the largest ball in both (an LP, scipy) has radius >= 0.5 m
    from scipy.optimize import linprog

    for k in range(C.n_boxes - 1):
        A = np.vstack([C.halfspaces(k)[0], C.halfspaces(k + 1)[0]])
        b = np.concatenate([C.halfspaces(k)[1], C.halfspaces(k + 1)[1]])
        res = linprog([0, 0, 0, -1], A_ub=np.column_stack([A, np.linalg.norm(A, axis=1)]), b_ub=b,
                      bounds=[(None, None)] * 3 + [(0, 50)], method="highs")
        assert res.status == 0 and -res.fun >= 0.5, (k, res.fun)
    # the sloped floors follow the terrain: far fewer regions than boxes under jacksboro's ceiling
    if name == "jacksboro":
        assert C.n_boxes < corridor(sc, np.vstack([sc.start, sc.goal]), run_m=100.0).n_boxes


# -- the first-order plane bounds, the ring relief and the GCS passes' corridors (issue #16) -------------
def test_slope_tables_and_plane_excess_contain_samples(complex_sc):
    from acoplan.terrain.bounds import BoundGrid, peak_cell_slope_tables, raster_subbox_bounds, \
        raster_subbox_slope_tables

    rng = np.random.default_rng(4)
    z = np.cumsum(np.cumsum(rng.normal(0, 8, (14, 12)), axis=0), axis=1) - 20.0
    cases = []
    t = complex_sc.terrain
    xe = np.linspace(1500, 1800, 31)
    ye = np.linspace(2400, 2700, 31)
    lo, hi = t.cell_bounds(xe, ye)
    cases.append((t, BoundGrid(xe, ye, lo, hi, slopes=peak_cell_slope_tables(t.base_m, t.peaks, xe, ye))))
    for sea in (False, True):
        r = RasterTerrain(z, 100.0, 50.0, 40.0, 50.0, sea_surface=sea)
        cases.append((r, BoundGrid(*raster_subbox_bounds(r, 3), slopes=raster_subbox_slope_tables(r, 3))))
    for terrain, g in cases:
        nx, ny = g.hi.shape
        for _ in range(300):
            i, j = int(rng.integers(nx)), int(rng.integers(ny))
            a, b = rng.uniform(-1.5, 1.5, 2)
            xs = np.linspace(g.xe[i], g.xe[i + 1], 9)
            ys = np.linspace(g.ye[j], g.ye[j + 1], 9)
            X, Y = np.meshgrid(xs, ys, indexing="ij")
            H = terrain.height(X, Y)
            F = H - a * X - b * Y
            assert g.plane_excess(i, i, j, j, a, b, True)[0, 0] >= F.max() - 1e-9
            assert g.plane_excess(i, i, j, j, a, b, False)[0, 0] <= F.min() + 1e-9
            assert g.lo[i, j] <= H.min() + 1e-9 and H.max() <= g.hi[i, j] + 1e-9
            if not getattr(terrain.data, "sea", False):
                gx, gy = terrain.gradient(X, Y)
                ml, mh, gxl, gxh, gyl, gyh = (s[i, j] for s in g.slopes)
                assert gxl <= gx.min() + 1e-9 and gx.max() <= gxh + 1e-9
                assert gyl <= gy.min() + 1e-9 and gy.max() <= gyh + 1e-9
    # and tight: on the 10 m cells of complex, within a metre of the sampled extreme for planes near the slope
    t, g = cases[0]
    gaps = []
    for i in range(0, 30, 3):
        for j in range(0, 30, 3):
            xc, yc = 0.5 * (g.xe[i] + g.xe[i + 1]), 0.5 * (g.ye[j] + g.ye[j + 1])
            a, b = (float(v) for v in t.gradient(xc, yc))
            X, Y = np.meshgrid(np.linspace(g.xe[i], g.xe[i + 1], 15), np.linspace(g.ye[j], g.ye[j + 1], 15),
                               indexing="ij")
            gaps.append(g.plane_excess(i, i, j, j, a, b, True)[0, 0] - (t.height(X, Y) - a * X - b * Y).max())
    assert max(gaps) < 1.0


@pytest.mark.parametrize("slope", [0.0, 0.3, 1.0, 2.0])
def test_depth_needed_keeps_the_clearance_from_the_region(complex_sc, slope):
    """A surface point at depth_needed(dist) below the plane, dist from the footprint, is >= c from every
    point of {footprint} x {z >= plane} (checked numerically: the footprint sampled finely, the region's
    nearest height above each ground point), in several directions of the plane's slope."""
    cert = BoxCertifier(complex_sc)
    c = cert.c
    x0, x1, y0, y1 = 0.0, 300.0, 0.0, 300.0
    xs = np.linspace(x0, x1, 601)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    for ang in np.linspace(0, 2 * np.pi, 7)[:-1]:
        a, b = slope * np.cos(ang), slope * np.sin(ang)
        plane = a * X + b * Y
        for dist in (0.0, 5.0, 20.0, 35.0, 45.0, 49.0):
            D = float(cert.depth_needed(dist, a, b))
            assert math_isclose_or_less(D, c * np.sqrt(1 + slope ** 2))
            q = np.array([x0 - dist, 150.0])
            qz = a * q[0] + b * q[1] - D
            Z = np.maximum(plane, qz)  # the region's point above (x, y) nearest q
            d2 = (X - q[0]) ** 2 + (Y - q[1]) ** 2 + (Z - qz) ** 2
            assert np.sqrt(d2.min()) >= c - 1e-6, (slope, ang, dist, np.sqrt(d2.min()))
            # the inverse
            if D > slope * c:
                assert float(cert.dist_needed(D, a, b)) <= dist + 1e-6


def math_isclose_or_less(x, y):
    return x <= y + 1e-9


def _assert_region_boundaries_free(sc, C, n=40):
    """The exact clearance on every region's floor facet (n x n points of the footprint on the floor plane,
    and 5 and 20 m above it) and on its side walls from the floor 150 m up: where a region is nearest the
    terrain. Returns the smallest clearance minus the certified one."""
    t = sc.terrain
    worst = np.inf
    for i in range(C.n_boxes):
        lo, hi = C.lo[i], C.hi[i]
        A, b = C.halfspaces(i)
        a_, b_, d_ = C.floor_planes[i]
        xs, ys = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        F = np.maximum(a_ * X + b_ * Y + d_, lo[2])
        pts = [np.column_stack([X.ravel(), Y.ravel(), (F + dz).ravel()]) for dz in (0.0, 5.0, 20.0)]
        zs = np.linspace(0.0, 150.0, 11)
        for xy in (np.column_stack([xs, np.full(n, lo[1])]), np.column_stack([xs, np.full(n, hi[1])]),
                   np.column_stack([np.full(n, lo[0]), ys]), np.column_stack([np.full(n, hi[0]), ys])):
            f = np.maximum(a_ * xy[:, 0] + b_ * xy[:, 1] + d_, lo[2])
            pts.append(np.column_stack([np.repeat(xy, len(zs), axis=0), (f[:, None] + zs[None, :]).ravel()]))
        p = np.vstack(pts)
        p = p[np.all(p @ A.T <= b + 1e-6, axis=1)]
        if len(p):
            worst = min(worst, float(t.clearance(p).min()) - sc.clearance_m)
    return worst


@pytest.mark.parametrize("name", ["complex", "jacksboro"])
@pytest.mark.parametrize("widen", [None, 150.0])
def test_corridor_passes_regions_free_on_their_boundaries(name, widen):
    """The corridors the GCS passes build (A* seed; widened initial footprints, 70 m runs): every region's
    floor and walls keep the exact clearance, and the regions lie under the ceiling."""
    sc = acoplan.Scenario.load(name)
    seed = acoplan.plan(sc, "astar", seed=0).path
    C = corridor(sc, seed, run_m=70.0 if widen is None else 100.0, shape="sloped", widen_m=widen,
                 max_side_m=1000.0)
    worst = _assert_region_boundaries_free(sc, C)
    assert worst >= 0.0, worst
    _assert_regions_free(sc, C, getattr(sc.vehicle, "max_agl_m", None), n=8)


@pytest.mark.parametrize("shape", ["box", "sloped"])
def test_a_corridor_for_clearance_0_stays_out_of_the_terrain(complex_sc, shape):
    """With clearance_m = 0 no terrain cell was 'closer than the clearance', and the corridor (and the
    free-space boxes) certified the whole world, the terrain included; the sloped floor plane was -inf and
    Drake aborted the process (an outside sweep). Now the regions are above the terrain."""
    from trajopt import straight_line_seed

    seed = straight_line_seed(complex_sc, 20)
    C = corridor(complex_sc, seed, shape=shape, clearance_m=0.0)
    assert C.n_boxes > 1
    for i in range(C.n_boxes):
        A, b = C.halfspaces(i)
        assert np.all(np.isfinite(b))
        p = _dense(C.lo[i], C.hi[i], 12)
        p = p[np.all(p @ A.T <= b + 1e-9, axis=1)]
        assert len(p) == 0 or np.all(p[:, 2] > complex_sc.terrain.height(p[:, 0], p[:, 1]))
    lo, hi, _, _ = free_space_boxes(complex_sc, certifier=BoxCertifier(complex_sc, clearance_m=0.0))
    for a, z in zip(lo, hi):
        p = _dense(a, z, 9)
        assert np.all(p[:, 2] > complex_sc.terrain.height(p[:, 0], p[:, 1]))


def test_a_start_within_the_box_margin_of_the_clearance_is_named():
    """No region can hold a start within margin_m of the clearance; the message says so (it named the seed
    point only; an outside sweep)."""
    from trajopt import straight_line_seed

    sc = acoplan.Scenario.from_dict({
        "name": "flat", "world": {"size_m": [1500.0, 1000.0, 300.0], "cell_m": 50.0},
        "terrain": {"base_m": 10.0, "peaks": [{"x_m": 750.0, "y_m": 900.0, "h_m": 40.0, "sx_m": 100.0,
                                               "sy_m": 100.0}]},
        "mission": {"start_m": [100.0, 500.0, 40.5], "goal_m": [1400.0, 500.0, 60.0], "clearance_m": 30.0}})
    for shape in ("box", "sloped"):
        with pytest.raises(ValueError, match=r"the start is 30\.50 m from the terrain, within margin_m = 2 m"):
            corridor(sc, straight_line_seed(sc, 20), shape=shape)
