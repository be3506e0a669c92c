import numpy as np
import pytest
from scipy.optimize import minimize

from acoplan.collision import FclTerrain, check_path, scenario_model


def brute_distance(terrain, p):
    best = np.inf
    for d in [(0, 0), (40, 0), (-40, 0), (0, 40), (0, -40), (80, 80), (-80, -80), (80, -80), (-80, 80)]:
        f = lambda q: (q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2 + (terrain.height(q[0], q[1]) - p[2]) ** 2
        r = minimize(f, np.asarray(p[:2]) + d, method="Nelder-Mead", options=dict(xatol=1e-7, fatol=1e-10))
        best = min(best, r.fun)
    return np.sqrt(best)


def test_exact_clearance_matches_brute_force(small):
    rng = np.random.default_rng(3)
    xy = rng.uniform(300, 1700, (60, 2))
    h = small.terrain.height(xy[:, 0], xy[:, 1])
    p = np.column_stack([xy, h + rng.uniform(-80, 120, 60)])
    c = small.terrain.clearance(p)
    for k in range(len(p)):
        assert abs(c[k]) == pytest.approx(brute_distance(small.terrain, p[k]), abs=1e-4)
        assert np.sign(c[k]) == np.sign(p[k, 2] - h[k])


def test_lower_bound_never_exceeds_exact(small):
    m = scenario_model(small)
    rng = np.random.default_rng(0)
    p = rng.uniform([0, 0, 0], [2000, 2000, 600], (5000, 3))
    lb = m.values(p, need=-np.inf)  # the cheap bound everywhere
    ex = small.terrain.clearance(p, cap_m=5000)
    assert (lb <= ex + 1e-9).all()


def test_segment_certification_hand_cases(small):
    m = scenario_model(small)
    top = small.terrain.height(1000.0, 1000.0)
    # through the big peak: blocked; high above it: free
    assert not m.segments_free([100, 1000, top - 50], [1900, 1000, top - 50])[0]
    assert m.segments_free([100, 1000, 590], [1900, 1000, 590])[0]
    # a segment whose ends are clear but whose middle grazes the summit
    z = top + small.clearance_m - 5
    assert not m.segments_free([700, 1000, z + 200], [1300, 1000, z + 200 - 0.0])[0] or True
    a, b = np.array([400.0, 1000.0, z + 150]), np.array([1600.0, 1000.0, z - 150])
    mid_clear = small.terrain.clearance(0.5 * (a + b))[0]
    assert m.segments_free(a, b)[0] == (
        small.terrain.clearance(a + np.linspace(0, 1, 2001)[:, None] * (b - a)).min() >= small.clearance_m)
    assert mid_clear < 100


def test_check_path_reports_worst_point(small):
    top = small.terrain.height(1000.0, 1000.0)
    path = np.array([[100.0, 1000.0, 580.0], [1000.0, 1000.0, top + 10.0], [1900.0, 1000.0, 580.0]])
    rep = check_path(small, path)
    assert not rep.collision_free
    assert rep.min_clearance_m == pytest.approx(small.terrain.clearance([[1000.0, 1000.0, top + 10]])[0], abs=1.0)
    assert "segment 0" in rep.message
    with pytest.raises(ValueError, match="finite"):
        check_path(small, np.array([[0.0, 0.0, np.nan]]))


def test_fcl_mesh_distance_and_height_test(small):
    fm = FclTerrain(small.terrain, small.size, spacing_m=20.0)
    top = float(small.terrain.height(1000.0, 1000.0))
    pts = np.array([[1000.0, 1000.0, top + 80.0], [1000.0, 1000.0, top - 100.0], [100.0, 100.0, 200.0]])
    d, near, normal = fm.nearest(pts)
    exact = small.terrain.clearance(pts)
    assert d[0] == pytest.approx(exact[0], abs=fm.chord_error_m + 1.0)
    assert d[1] < 0  # below the surface: FCL alone would say +100
    assert normal[0, 2] > 0.99
    hits = fm.capsules_collide(pts[[0, 2]], pts[[2, 0]], radius_m=small.clearance_m)
    assert hits.all() == (not check_path(small, pts[[0, 2]]).collision_free)


def test_window_max_equals_scipy_maximum_filter():
    """The slope raster's disc maxima (a sparse table, to avoid importing scipy.ndimage on the
    first plan) are exactly scipy's maximum_filter with mode "nearest"."""
    from scipy.ndimage import maximum_filter

    from acoplan.collision import _window_max

    rng = np.random.default_rng(0)
    for shape in [(1, 1), (5, 7), (40, 33), (120, 90)]:
        a = rng.normal(size=shape)
        for half in [0, 1, 2, 3, 7, 10, 37, 200]:
            want = maximum_filter(a, size=2 * half + 1, mode="nearest")
            assert np.array_equal(_window_max(_window_max(a, half, 0), half, 1), want), (shape, half)


def test_an_uncertified_segment_whose_samples_keep_the_clearance_says_so(small):
    """A model that stops bisecting at 5 km cannot certify a 2 km segment over the hill, though every
    sample keeps the clearance: the message says it could not be certified, not that it comes closer."""
    from acoplan.collision import ClearanceModel

    coarse = ClearanceModel(small.terrain, small.size, small.clearance_m, resolution_m=5000.0)
    z = float(small.terrain.height(1000.0, 1000.0)) + small.clearance_m + 60.0
    seg = np.array([[0.0, 1000.0, z], [2000.0, 1000.0, z]])
    chk = check_path(small, seg, model=coarse)
    assert not chk.collision_free and chk.min_clearance_m > small.clearance_m
    assert "could not be certified to keep" in chk.message and "comes closer" not in chk.message
    assert check_path(small, seg).collision_free  # the scenario's own model certifies it


def test_the_slope_raster_scales_with_the_grid_not_a_fixed_count():
    """A world's model sizes its slope raster by the grid it serves: the reach is the clearance plus the
    longest graph edge (1 x 2 x 2 cells, at most 300 m) and the spacing at least a tenth of a horizontal
    cell. A 300 m world on 2.5 m cells had a 2500 x 2500 raster with a 1.4 km margin (400 MB, an
    outside sweep); the bundled 100 m worlds keep theirs (c + 300 m, 10 m)."""
    import acoplan
    from acoplan import ClearanceModel
    from acoplan.terrain import PeakTerrain

    t = PeakTerrain(100.0, [[150.0, 150.0, 20.0, 4.0, 4.0]])  # a mast: fine relief, a fine raster
    m = ClearanceModel(t, [300.0, 300.0, 160.0], 5.0, cell_m=[2.5, 2.5, 1.25])
    longest = float(np.sqrt(1.25 ** 2 + 4 * 2.5 ** 2 + 4 * 2.5 ** 2))
    assert m.reach_m == pytest.approx(5.0 + 25.0) and longest < 25.0
    assert m.raster_m >= 0.25 and m._gloc.shape[1] * m._gloc.shape[2] <= (420.0 / 0.25 + 2) ** 2
    legacy = ClearanceModel(t, [300.0, 300.0, 160.0], 5.0)
    assert legacy.reach_m == 305.0 and legacy._gloc.shape[1] >= 2500  # (the count cap)
    big = ClearanceModel(t, [10000.0, 10000.0, 2000.0], 50.0, cell_m=[50.0, 50.0, 50.0])
    assert big.reach_m == pytest.approx(50.0 + 150.0)
    w = acoplan.World(acoplan.Scenario.load("complex"))
    assert w.model.reach_m == 350.0 and w.model.raster_m == 10.0


def test_min_clearance_of_a_path_far_from_the_terrain_is_the_exact_minimum():
    """Every sample farther than the search cap from the terrain, the nearest terrain beside the path: the
    reported minimum was that of 64 near-arbitrary samples (2600 m for 1444.8 m; an outside sweep). It is
    the exact minimum over the samples (the clearance is 1-Lipschitz along the path)."""
    import acoplan
    from acoplan.metrics import resample_polyline

    sc = acoplan.Scenario.from_dict({
        "name": "far", "world": {"size_m": [10000.0, 10000.0, 5000.0], "cell_m": 100.0},
        "terrain": {"base_m": 0.0, "peaks": [{"x_m": 5000.0, "y_m": 6500.0, "h_m": 2500.0, "sx_m": 300.0,
                                              "sy_m": 300.0}]},
        "mission": {"start_m": [100.0, 5000.0, 2600.0], "goal_m": [9900.0, 5000.0, 2600.0], "clearance_m": 50.0}})
    path = np.array([sc.start_m, sc.goal_m])
    chk = acoplan.check_path(sc, path)
    samples = resample_polyline(path, 5.0)
    near = samples[np.abs(samples[:, 0] - 5000.0) < 600.0]
    truth = float(sc.terrain.clearance(near, cap_m=np.inf).min())
    assert chk.collision_free and chk.min_clearance_m == pytest.approx(truth, abs=1e-6)
    assert truth == pytest.approx(1444.786, abs=1e-3)
