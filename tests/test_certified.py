"""Certified means certified: clearance and segment verdicts against a brute-force minimisation,
on random worlds that include needles (masts 1-10 m wide), tall and far peaks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

import acoplan
from acoplan import ClearanceModel, Scenario
from acoplan.terrain import PeakTerrain

SIZE = np.array([2000.0, 2000.0, 1500.0])


def brute_clearance(terrain, q) -> float:
    """Signed distance from q to the surface: the best of a dense multi-start local minimisation.

    Starts: a lattice over the disc that must hold the nearest point, and a lattice at each
    peak's own scale around it (so a 1 m mast is seen), the best 25 polished by L-BFGS."""
    gap = float(q[2] - terrain.height(q[0], q[1]))
    R = abs(gap)
    if R == 0.0:
        return 0.0
    g = np.linspace(-R, R, 61)
    U, V = np.meshgrid(q[0] + g, q[1] + g, indexing="ij")
    starts = [np.column_stack([U.ravel(), V.ravel()])]
    for px, py, _h, sx, sy in terrain.peaks:
        a = np.linspace(-6 * sx, 6 * sx, 121)
        b = np.linspace(-6 * sy, 6 * sy, 121)
        U, V = np.meshgrid(px + a, py + b, indexing="ij")
        starts.append(np.column_stack([U.ravel(), V.ravel()]))
    S = np.vstack(starts)
    S = S[np.hypot(S[:, 0] - q[0], S[:, 1] - q[1]) <= R]
    H = terrain.height(S[:, 0], S[:, 1])
    f0 = (S[:, 0] - q[0]) ** 2 + (S[:, 1] - q[1]) ** 2 + (H - q[2]) ** 2

    def f(z):
        h = float(terrain.height(z[0], z[1]))
        hx, hy = terrain.gradient(z[0], z[1])
        r = h - q[2]
        return ((z[0] - q[0]) ** 2 + (z[1] - q[1]) ** 2 + r * r,
                np.array([2 * (z[0] - q[0]) + 2 * r * float(hx), 2 * (z[1] - q[1]) + 2 * r * float(hy)]))

    best = float(f0.min()) if len(f0) else np.inf
    for i in np.argsort(f0)[:25]:
        res = minimize(f, S[i], jac=True, method="L-BFGS-B", options=dict(ftol=1e-15, gtol=1e-10, maxiter=400))
        best = min(best, float(res.fun))
    return float(np.sign(gap) * min(np.sqrt(best), R))


peak = st.one_of(
    # ordinary relief
    st.tuples(st.floats(0, 2000), st.floats(0, 2000), st.floats(-300, 1200), st.floats(80, 800), st.floats(80, 800)),
    # needles: masts and antennas, up to 10 km tall
    st.tuples(st.floats(0, 2000), st.floats(0, 2000), st.floats(50, 10000), st.floats(1, 10), st.floats(1, 10)),
    # far and huge
    st.tuples(st.floats(-5000, 7000), st.floats(-5000, 7000), st.floats(-5e3, 5e4), st.floats(200, 3000),
              st.floats(200, 3000)),
)


def _terrain(peaks) -> PeakTerrain:
    return PeakTerrain(0.0, np.array(peaks, dtype=float).reshape(-1, 5))


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(peaks=st.lists(peak, min_size=1, max_size=4), data=st.data())
def test_clearance_matches_brute_force(peaks, data):
    t = _terrain(peaks)
    pts = []
    for _ in range(3):
        # near a random peak (needles are the hard case) or anywhere
        if data.draw(st.booleans()):
            px, py, _h, sx, sy = peaks[data.draw(st.integers(0, len(peaks) - 1))]
            x = px + data.draw(st.floats(-30, 30)) * max(sx, 1.0) / 10
            y = py + data.draw(st.floats(-30, 30)) * max(sy, 1.0) / 10
        else:
            x, y = data.draw(st.floats(0, 2000)), data.draw(st.floats(0, 2000))
        z = float(t.height(x, y)) + data.draw(st.floats(-60, 400))
        pts.append([x, y, z])
    pts = np.array(pts)
    ours = t.clearance(pts, cap_m=1e9)
    for q, c in zip(pts, ours):
        bf = brute_clearance(t, q)
        # never more than the truth (a certified check rests on it), and not below it either
        assert c <= bf + 1e-3 + 1e-7 * abs(bf), (q, c, bf)
        assert c >= bf - 2e-2 - 1e-6 * abs(bf), (q, c, bf)


@settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(peaks=st.lists(peak, min_size=1, max_size=3), data=st.data())
def test_certified_segments_are_free(peaks, data):
    t = _terrain(peaks)
    clearance = 20.0
    model = ClearanceModel(t, SIZE, clearance)
    a = np.array([data.draw(st.floats(0, 2000)), data.draw(st.floats(0, 2000)), 0.0])
    b = np.array([data.draw(st.floats(0, 2000)), data.draw(st.floats(0, 2000)), 0.0])
    a[2] = float(t.height(a[0], a[1])) + data.draw(st.floats(0, 200))
    b[2] = float(t.height(b[0], b[1])) + data.draw(st.floats(0, 200))
    if not model.segments_free(a, b)[0]:
        return
    # certified free: the closest of dense samples (by the vertical gap, then brute force) keeps the clearance
    s = np.linspace(0.0, 1.0, 4001)[:, None]
    pts = a + s * (b - a)
    gap = pts[:, 2] - t.height(pts[:, 0], pts[:, 1])
    assert gap.min() >= clearance - 1e-6
    for q in pts[np.argsort(gap)[:4]]:
        assert brute_clearance(t, q) >= clearance - 1e-3


def test_reported_needle_is_refused_or_avoided():
    """The report's case: simple.toml plus a 1-3 m mast near the start: every certified path clears it."""
    base = Scenario.load("simple").to_dict()
    for s in (1.0, 2.0, 3.0):
        d = {**base, "terrain": {**base["terrain"], "peaks": base["terrain"]["peaks"] + [
            {"x_m": 350.0, "y_m": 350.0, "h_m": 1990.0, "sx_m": s, "sy_m": s}]}}
        sc = Scenario.from_dict(d)
        t = sc.terrain
        for planner in ("astar", "astar-layered"):
            r = acoplan.plan(sc, planner)
            assert r.success
            chk = acoplan.check_path(sc, r.path)
            assert chk.collision_free and chk.min_clearance_m >= sc.clearance_m
            # independently: the path's samples nearest the mast, by brute force
            p = acoplan.metrics.resample_polyline(r.path, 2.0)
            near = p[np.argsort(np.hypot(p[:, 0] - 350.0, p[:, 1] - 350.0))[:6]]
            for q in near:
                assert brute_clearance(t, q) >= sc.clearance_m - 1e-3


def test_start_next_to_a_tall_mast_is_refused():
    base = Scenario.load("simple").to_dict()
    d = {**base, "terrain": {**base["terrain"], "peaks": base["terrain"]["peaks"] + [
        {"x_m": 310.0, "y_m": 300.0, "h_m": 1e4, "sx_m": 1.0, "sy_m": 1.0}]}}
    with pytest.raises(acoplan.ScenarioError, match="mission.start_m"):
        Scenario.from_dict(d)


def _third_derivatives_fd(t, x, y, h):
    """The 8 entries of the third-derivative tensor by central differences of the analytic gradient."""
    def hess(u, v):
        gxp, gyp = t.gradient(u + h, v)
        gxm, gym = t.gradient(u - h, v)
        gxq, gyq = t.gradient(u, v + h)
        gxr, gyr = t.gradient(u, v - h)
        return (gxp - gxm) / (2 * h), (gyq - gyr) / (2 * h), (gxq - gxr) / (2 * h)  # hxx, hyy, hxy
    xxp, yyp, xyp = hess(x + h, y)
    xxm, yym, xym = hess(x - h, y)
    xxq, yyq, xyq = hess(x, y + h)
    xxr, yyr, xyr = hess(x, y - h)
    hxxx = (xxp - xxm) / (2 * h)
    hxxy = (xxq - xxr) / (2 * h)
    hxyy = (yyp - yym) / (2 * h)
    hyyy = (yyq - yyr) / (2 * h)
    return np.sqrt(hxxx ** 2 + 3 * hxxy ** 2 + 3 * hxyy ** 2 + hyyy ** 2)


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(peaks=st.lists(peak, min_size=1, max_size=4), radius=st.floats(0.5, 120.0), data=st.data())
def test_peak_slope_bounds_hold_near_needles_and_far_from_them(peaks, radius, data):
    """The slope raster's bound (|grad h| + r (|Hessian| + r T3), T3 local to the node) is above
    |grad h| anywhere on the disc of radius r around the node, and T3 above the third derivatives
    there (finite differences of the analytic gradient)."""
    t = _terrain(peaks)
    px, py = np.array(peaks)[data.draw(st.integers(0, len(peaks) - 1)), :2]
    # nodes near a peak (a needle's flank is where the bound is tight) and anywhere
    xs = np.concatenate([px + np.linspace(-3, 3, 7) * max(radius, 1.0), np.linspace(-500, 2500, 5)])
    ys = np.concatenate([py + np.linspace(-3, 3, 7) * max(radius, 1.0), np.linspace(-500, 2500, 5)])
    up = t.slope_upper_grid(xs, ys, radius)
    t3 = t._third_derivative_grid(t.peaks, xs, ys, radius)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**31)))
    s_min = float(np.array(peaks)[:, 3:5].min())
    for i in range(len(xs)):
        for j in range(len(ys)):
            # the disc's rim, then random points inside it
            ang = np.concatenate([np.linspace(0, 2 * np.pi, 36, endpoint=False), rng.uniform(0, 2 * np.pi, 60)])
            rad = np.concatenate([np.full(36, radius), radius * np.sqrt(rng.uniform(0, 1, 60))])
            u = xs[i] + rad * np.cos(ang)
            v = ys[j] + rad * np.sin(ang)
            gx, gy = t.gradient(u, v)
            assert np.hypot(gx, gy).max() <= up[i, j] * (1 + 1e-9) + 1e-12, (xs[i], ys[j], radius)
            fd = _third_derivatives_fd(t, u[::7], v[::7], 1e-3 * s_min)
            assert fd.max() <= t3[i, j] * (1 + 1e-3) + 1e-9 * (1 + t3[i, j]), (xs[i], ys[j], radius)


def test_peak_slope_raster_in_row_blocks_is_thread_independent_and_restores_blas():
    """A slope raster taller than a block is computed in fixed blocks of rows shared out on threads, with
    BLAS on one thread meanwhile: the same bits with one thread or two, each block what that block gives
    alone, the bound above |grad h| on the discs, and BLAS's own thread setting back afterwards (also when
    two threads hold the limit at once)."""
    import threading

    import numba
    from threadpoolctl import threadpool_info

    from acoplan._threads import blas_single_thread, thread_map
    from acoplan.terrain import peaks as P

    t = _terrain([(400.0, 300.0, 900.0, 350.0, 500.0), (1200.0, 900.0, -300.0, 250.0, 200.0),
                  (700.0, 700.0, 40.0, 6.0, 6.0)])
    xs = np.linspace(-300.0, 1700.0, 3 * P._SLOPE_ROWS + 17)
    ys = np.linspace(-300.0, 1500.0, 90)
    before = [(i["internal_api"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = t.slope_upper_grid(xs, ys, 7.0)
    finally:
        numba.set_num_threads(threads)
    both = t.slope_upper_grid(xs, ys, 7.0)
    assert np.array_equal(one, both)
    blk = slice(P._SLOPE_ROWS, 2 * P._SLOPE_ROWS)
    assert np.array_equal(both[blk], t.slope_upper_grid(xs[blk], ys, 7.0))
    rng = np.random.default_rng(3)
    for i in rng.integers(0, len(xs), 12):
        for j in rng.integers(0, len(ys), 6):
            ang = rng.uniform(0, 2 * np.pi, 40)
            rad = 7.0 * np.sqrt(rng.uniform(0, 1, 40))
            gx, gy = t.gradient(xs[i] + rad * np.cos(ang), ys[j] + rad * np.sin(ang))
            assert np.hypot(gx, gy).max() <= both[i, j] * (1 + 1e-9) + 1e-12
    # from inside the pool (runs there, does not wait for itself) and from two threads at once
    nested = thread_map(lambda _: t.slope_upper_grid(xs, ys[:20], 3.0), range(4))
    assert all(np.array_equal(nested[0], n) for n in nested[1:])
    workers = [threading.Thread(target=t.slope_upper_grid, args=(xs, ys[:20], 3.0)) for _ in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    with blas_single_thread():
        with blas_single_thread():
            inside = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    assert all(n == 1 for n in inside)
    after = [(i["internal_api"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]
    assert after == before


def test_a_needle_far_away_leaves_the_ceiling_certifiable():
    """A 3 m pit or mast 1.4 km from the route raised the slope bound everywhere (its third
    derivatives counted at every node), so no segment could be certified under a ceiling and
    every planner reported the world infeasible. Far from it the bound is the flat ground's."""
    for h in (-480.0, 300.0):
        data = {"name": "needle-ceiling",
                "world": {"size_m": [4000.0, 4000.0, 1200.0], "cell_m": [50.0, 50.0, 25.0]},
                "terrain": {"base_m": 500.0, "peaks": [{"x_m": 3000.0, "y_m": 1000.0, "h_m": h,
                                                        "sx_m": 3.0, "sy_m": 3.0}]},
                "mission": {"start_m": [100.0, 100.0, 600.0], "goal_m": [3900.0, 3900.0, 600.0],
                            "clearance_m": 50.0},
                "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0, "max_agl_m": 110.0}}
        sc = Scenario.from_dict(data, source="needle-ceiling.toml")
        far = sc.terrain.slope_upper_grid(np.array([100.0, 2000.0]), np.array([100.0, 3000.0]), 5.0)
        assert far.max() < 1e-9
        chk = acoplan.check_path(sc, np.array([sc.start_m, sc.goal_m]))
        assert chk.collision_free and chk.under_ceiling, chk.message
        r = acoplan.plan(sc, "astar")
        assert r.success, r.message


def test_a_segment_next_to_a_thin_mast_is_certified_under_the_ceiling():
    """A 2 m wide, 70 m mast: its Taylor terms (Hessian, third derivatives) at the slope raster's
    radius exceeded its steepest slope (30) three times, so a segment 10-40 m away and 11 m under the
    ceiling could not be certified; the mast's own slope bound on the disc (radial profile) can."""
    d = {"name": "mast", "world": {"size_m": [1000.0, 1000.0, 300.0], "cell_m": 20.0},
         "terrain": {"base_m": 0.0, "peaks": [{"x_m": 500.0, "y_m": 500.0, "h_m": 70.0, "sx_m": 2.0, "sy_m": 2.0}]},
         "mission": {"start_m": [100.0, 100.0, 40.0], "goal_m": [900.0, 900.0, 40.0], "clearance_m": 12.0},
         "vehicle": {"v_max_mps": 10.0, "a_max_mps2": 3.0, "min_turn_radius_m": 50.0, "max_agl_m": 70.0}}
    sc = Scenario.from_dict(d, source="mast.toml")
    for r in (10.0, 20.0, 40.0):
        chk = acoplan.check_path(sc, np.array([[500.0 - r, 480.0, 59.0], [500.0 - r, 484.0, 59.0]]))
        assert chk.collision_free and chk.under_ceiling, (r, chk.message)
    # and the bound still holds at the mast's flank
    xs = 500.0 + np.linspace(-6.0, 6.0, 25)
    up = sc.terrain.slope_upper_grid(xs, np.array([500.0]), 0.7)
    gx, gy = sc.terrain.gradient(xs, np.full_like(xs, 500.0))
    assert (np.hypot(gx, gy) <= up[:, 0]).all() and up.max() < 31.0
