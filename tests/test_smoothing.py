import numpy as np
import pytest

from acoplan.scenario import Scenario
from acoplan.smoothing import spline_path

ZIGZAG = np.array([[0.0, 0, 0], [100, 20, 5], [180, 130, 10], [300, 150, 30], [420, 60, 20], [500, 100, 0]])


def _small_scenario(peaks, start=(100.0, 500.0, 100.0), goal=(1900.0, 500.0, 100.0), clearance=20.0):
    return Scenario.from_dict({
        "name": "smooth",
        "world": {"size_m": [2000.0, 1000.0, 1000.0], "cell_m": 50.0},
        "terrain": {"base_m": 0.0, "peaks": peaks},
        "mission": {"start_m": list(start), "goal_m": list(goal), "clearance_m": clearance},
    })


@pytest.mark.parametrize("param", ["chord", "centripetal", "uniform"])
@pytest.mark.parametrize("bc", ["not-a-knot", "natural"])
def test_interpolates_nodes_and_spacing(param, bc):
    res = spline_path(ZIGZAG, parametrization=param, bc_type=bc, spacing_m=3.0)
    # every node is a sample, bit-exact, in order
    idx = [int(np.flatnonzero((res.samples_m == p).all(axis=1))[0]) for p in ZIGZAG]
    assert idx == sorted(idx) and idx[0] == 0 and idx[-1] == len(res.samples_m) - 1
    np.testing.assert_allclose(res.spline(res.knots), ZIGZAG, atol=1e-9)
    gaps = np.linalg.norm(np.diff(res.samples_m, axis=0), axis=1)
    assert gaps.max() <= 3.0 + 1e-12
    assert res.length_m > np.linalg.norm(np.diff(ZIGZAG, axis=0), axis=1).sum() - 1e-9
    assert res.curvature_per_m.shape == (len(res.samples_m),)
    assert res.check is None and res.collision_free is None


def test_c2_continuity_numerically():
    res = spline_path(ZIGZAG)
    sp = res.spline
    eps = 1e-7
    for k in res.knots[1:-1]:
        for order in (0, 1, 2):
            left = sp(k - eps, order)
            right = sp(k + eps, order)
            scale = 1.0 + np.abs(sp(k, order)).max()
            assert np.abs(left - right).max() < 1e-4 * scale, (k, order)
    # the third derivative does jump (it is a cubic spline, not a single polynomial)
    jumps = [np.abs(sp(k + eps, 3) - sp(k - eps, 3)).max() for k in res.knots[1:-1]]
    assert max(jumps) > 1e-6


def test_chord_parameter_is_near_arclength():
    res = spline_path(ZIGZAG)
    speed = np.linalg.norm(res.spline(res.params, 1), axis=1)
    assert 0.5 < speed.min() and speed.max() < 2.0
    # between nodes the arc length is at least the chord, and not much more
    arc = np.linalg.norm(np.diff(res.samples_m, axis=0), axis=1).sum()
    chord = np.linalg.norm(np.diff(ZIGZAG, axis=0), axis=1).sum()
    assert chord <= arc < 1.2 * chord


def test_duplicates_removed():
    p = np.array([[0.0, 0, 0], [0, 0, 0], [50, 0, 0], [50, 0, 0], [50, 0, 0], [100, 40, 0], [100, 40, 0]])
    res = spline_path(p)
    np.testing.assert_array_equal(res.nodes_m, [[0, 0, 0], [50, 0, 0], [100, 40, 0]])
    assert np.all(np.diff(res.knots) > 0)
    np.testing.assert_array_equal(res.samples_m[0], p[0])
    np.testing.assert_array_equal(res.samples_m[-1], p[-1])
    assert np.isfinite(res.samples_m).all() and np.isfinite(res.curvature_per_m).all()


def test_two_point_path_is_the_segment():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([101.0, 52.0, 13.0])
    for bc in ("not-a-knot", "natural"):
        res = spline_path(np.vstack([a, b]), bc_type=bc, spacing_m=5.0)
        d = res.samples_m - a
        u = (b - a) / np.linalg.norm(b - a)
        off = d - np.outer(d @ u, u)
        assert np.abs(off).max() < 1e-9
        assert res.length_m == pytest.approx(np.linalg.norm(b - a))
        assert res.max_curvature_per_m < 1e-8  # round-off: the curve is a straight line


def test_collinear_path_is_straight():
    t = np.array([0.0, 10.0, 35.0, 37.0, 80.0, 200.0])
    p = np.outer(t, [0.6, 0.0, 0.8]) + [5.0, 5.0, 5.0]
    for param in ("chord", "centripetal"):
        res = spline_path(p, parametrization=param)
        d = res.samples_m - p[0]
        off = d - np.outer(d @ np.array([0.6, 0.0, 0.8]), [0.6, 0.0, 0.8])
        assert np.abs(off).max() < 1e-8
        assert res.max_curvature_per_m < 1e-8  # round-off: the curve is a straight line
    # reversing direction along the line is still a (degenerate) straight curve
    res = spline_path(np.array([[0.0, 0, 0], [10, 0, 0], [20, 0, 0]]))
    assert res.max_curvature_per_m < 1e-12


def test_single_node_rejected():
    with pytest.raises(ValueError):
        spline_path(np.array([[1.0, 1, 1], [1.0, 1, 1]]))
    with pytest.raises(ValueError):
        spline_path(np.zeros((4, 2)))
    with pytest.raises(ValueError):
        spline_path(ZIGZAG, parametrization="foo")


def test_curvature_of_circle():
    r = 250.0
    th = np.linspace(0.0, 1.5 * np.pi, 40)
    p = np.column_stack([r * np.cos(th), r * np.sin(th), np.full_like(th, 100.0)])
    res = spline_path(p, spacing_m=2.0)
    inner = slice(len(res.params) // 10, -len(res.params) // 10)
    np.testing.assert_allclose(res.curvature_per_m[inner], 1.0 / r, rtol=2e-3)
    # a helix: kappa = r / (r^2 + c^2)
    c = 60.0
    h = np.column_stack([r * np.cos(th), r * np.sin(th), c * th])
    res = spline_path(h, spacing_m=2.0)
    inner = slice(len(res.params) // 10, -len(res.params) // 10)
    np.testing.assert_allclose(res.curvature_per_m[inner], r / (r * r + c * c), rtol=3e-3)
    # analytic and discrete curvature agree on the dense samples
    from acoplan.metrics import discrete_curvature
    disc = discrete_curvature(res.samples_m)
    np.testing.assert_allclose(disc[100:-100], res.curvature_per_m[101:-101], rtol=1e-2)


def test_spline_checked_against_scenario_free():
    sc = _small_scenario([{"x_m": 1000.0, "y_m": 0.0, "h_m": 200.0, "sx_m": 200.0, "sy_m": 200.0}])
    p = np.array([[100.0, 500, 100], [700, 550, 120], [1300, 450, 120], [1900, 500, 100]])
    res = spline_path(p, scenario=sc)
    assert res.collision_free is True
    assert res.min_clearance_m >= 20.0
    assert "collision-free" in res.message


def _ridge_case():
    """A thin ridge on a raised plain, and a collision-free polyline stepping over it."""
    sc = Scenario.from_dict({
        "name": "cut",
        "world": {"size_m": [2000.0, 1000.0, 1500.0], "cell_m": 50.0},
        "terrain": {"base_m": 500.0, "peaks": [{"x_m": 1000.0, "y_m": 500.0, "h_m": 400.0, "sx_m": 60.0,
                                                 "sy_m": 400.0}]},
        "mission": {"start_m": [100.0, 500.0, 530.0], "goal_m": [1900.0, 500.0, 530.0], "clearance_m": 20.0},
    })
    poly = np.array([[100.0, 500, 530], [760, 500, 530], [800, 500, 960], [1200, 500, 960],
                     [1240, 500, 530], [1900, 500, 530]])
    return sc, poly


def test_spline_that_cuts_into_terrain_is_reported():
    # A thin ridge on a raised plain (base 500 m). The polyline steps over it
    # with long flat segments either side; the cubic through these nodes rings
    # and swings far below the plain before and after the ridge.
    sc, poly = _ridge_case()
    from acoplan.collision import check_path
    assert check_path(sc, poly).collision_free  # the polyline is fine
    res = spline_path(poly, scenario=sc)
    assert res.collision_free is False
    assert res.check.inside_world
    assert res.min_clearance_m < 0.0  # under the surface, not merely too close
    assert "NOT collision-free" in res.message and "segment" in res.message
    # the samples are reported as they are, not pushed out of the ground
    assert res.samples_m[:, 2].min() < 500.0


def test_repair_keeps_clearance_and_nodes():
    sc, poly = _ridge_case()
    plain = spline_path(poly, scenario=sc)
    fixed = spline_path(poly, scenario=sc, repair=True)
    assert plain.collision_free is False and plain.added_nodes == 0
    assert fixed.collision_free is True and fixed.added_nodes > 0
    # still through every original node, and independently clear of the terrain
    for node in poly:
        assert np.min(np.linalg.norm(fixed.samples_m - node, axis=1)) == 0.0
    gap = fixed.samples_m[:, 2] - sc.terrain.height(fixed.samples_m[:, 0], fixed.samples_m[:, 1])
    assert gap.min() >= sc.clearance_m
    with pytest.raises(ValueError, match="scenario"):
        spline_path(poly, repair=True)


def test_acoplan_never_imports_trajopt_or_drake():
    import subprocess
    import sys

    code = ("import sys, acoplan, acoplan.smoothing, acoplan.collision, acoplan.metrics; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('trajopt', 'pydrake')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(__import__("pathlib").Path(__file__).parents[1]))


def test_collision_free_verdict_holds_between_samples():
    # the verdict is for the curve: evaluate it 20x denser than its samples
    import acoplan

    sc = Scenario.load("simple")
    res = acoplan.plan(sc, "astar-layered")
    spl = spline_path(res.path, scenario=sc, repair=True)
    assert spl.collision_free
    s = np.linspace(spl.params[0], spl.params[-1], 20 * len(spl.params))
    pts = spl.spline(s)
    gap = pts[:, 2] - sc.terrain.height(pts[:, 0], pts[:, 1])
    assert gap.min() >= sc.clearance_m
    low = pts[np.argsort(gap)[:200]]
    assert sc.terrain.clearance(low).min() >= sc.clearance_m
