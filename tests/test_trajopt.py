"""trajopt: Drake refinement of seed paths (SCP/OSQP and KTO backends).

The assertions here recompute everything from ``(times_s, positions_m)`` with
acoplan's terrain and plain numpy, independently of trajopt.check.
"""

import math

import numpy as np
import pytest

import acoplan
from acoplan.metrics import discrete_curvature, resample_polyline
from acoplan.scenario import Scenario
from acoplan.smoothing import spline_path

import trajopt
from trajopt import Limits, RefineOptions, check_trajectory, refine, straight_line_seed, time_parametrize

SMALL = {
    "name": "trajopt-small",
    "world": {"size_m": [4000.0, 4000.0, 1200.0], "cell_m": 100.0},
    "terrain": {"base_m": 0.0, "peaks": [
        {"x_m": 2000.0, "y_m": 2000.0, "h_m": 700.0, "sx_m": 450.0, "sy_m": 450.0},
        {"x_m": 1100.0, "y_m": 2900.0, "h_m": 550.0, "sx_m": 350.0, "sy_m": 400.0},
        {"x_m": 2900.0, "y_m": 1200.0, "h_m": 500.0, "sx_m": 400.0, "sy_m": 350.0}]},
    "mission": {"start_m": [200.0, 200.0, 100.0], "goal_m": [3800.0, 3800.0, 120.0], "clearance_m": 30.0},
    "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0},
}


@pytest.fixture(scope="module")
def sc():
    return Scenario.from_dict(SMALL)


@pytest.fixture(scope="module")
def astar_seed(sc):
    res = acoplan.plan(sc, "astar")
    assert res.success
    return res.path


@pytest.fixture(scope="module")
def astar_traj(sc, astar_seed):
    return refine(sc, astar_seed, limits=Limits.from_scenario(sc))


def independent_check(sc, traj, tol=0.01):
    """Everything from the samples alone, with acoplan's terrain and numpy."""
    t, p = traj.times_s, traj.positions_m
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    np.testing.assert_array_equal(p[0], sc.start)
    np.testing.assert_array_equal(p[-1], sc.goal)
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() <= 10.0 + 1e-9
    # terrain: every <= 5 m along the sample polyline
    dense = resample_polyline(p, 5.0)
    assert (dense[:, 2] - sc.terrain.height(dense[:, 0], dense[:, 1])).min() >= sc.clearance_m
    assert sc.terrain.clearance(dense).min() >= sc.clearance_m
    assert acoplan.check_path(sc, p).collision_free
    assert (dense >= 0).all() and (dense <= sc.size).all()
    # kinematics by finite differences
    dt = np.diff(t)
    u = np.diff(p, axis=0) / dt[:, None]
    assert np.linalg.norm(u, axis=1).max() <= sc.vehicle.v_max_mps * (1 + tol)
    acc = 2 * (u[1:] - u[:-1]) / (dt[1:] + dt[:-1])[:, None]
    assert np.linalg.norm(acc, axis=1).max() <= sc.vehicle.a_max_mps2 * (1 + tol)
    assert discrete_curvature(p).max() <= 1.002 / sc.vehicle.min_turn_radius_m
    # the reported arrays agree with the samples
    assert np.linalg.norm(traj.velocities_mps, axis=1).max() <= sc.vehicle.v_max_mps * (1 + tol)
    np.testing.assert_allclose(traj.velocities_mps[[0, -1]], 0.0, atol=1e-9)


def test_limits_and_options():
    lim = Limits(20.0, 4.0, 200.0, 50.0)
    assert lim.replace(v_max_mps=5.0).v_max_mps == 5.0
    with pytest.raises(ValueError):
        Limits(-1.0, 4.0, 200.0, 50.0)
    with pytest.raises(ValueError):
        Limits(20.0, 4.0, float("nan"), 50.0)
    with pytest.raises(ValueError):
        RefineOptions(backend="foo")
    with pytest.raises(ValueError):
        RefineOptions(sample_spacing_m=20.0)
    o = RefineOptions()
    assert o.backend == "scp" and o.solver == "osqp" and o.margin_m > 0
    with pytest.raises(Exception):
        o.margin_m = 1.0  # frozen


def test_straight_line_seed(sc):
    s = straight_line_seed(sc, n=7)
    assert s.shape == (7, 3)
    np.testing.assert_array_equal(s[0], sc.start)
    np.testing.assert_array_equal(s[-1], sc.goal)


def test_astar_seed_refines_to_feasible(sc, astar_traj):
    tr = astar_traj
    assert tr.feasible, tr.message
    assert tr.status == "success"
    assert tr.backend == "scp"
    independent_check(sc, tr)
    m = tr.metrics
    assert m.min_clearance_m >= sc.clearance_m
    assert m.max_speed_mps <= 20.0 * 1.01 and m.max_accel_mps2 <= 4.0 * 1.01
    assert m["length_m"] == m.length_m > np.linalg.norm(sc.goal - sc.start)
    assert tr.iterations >= 1 and tr.solve_time_s > 0
    # the vehicle starts and stops at rest: duration exceeds length / v_max
    assert tr.duration_s > m.length_m / 20.0


def test_refined_path_is_smoother_than_seed(sc, astar_seed, astar_traj):
    seed_dense = resample_polyline(astar_seed, 5.0)
    assert discrete_curvature(astar_traj.positions_m).max() < discrete_curvature(seed_dense).max()


def test_sample_interpolation(astar_traj):
    tr = astar_traj
    np.testing.assert_allclose(tr.sample(tr.times_s), tr.positions_m, atol=1e-9)
    # between samples: the flown curve, within the certified deviation of the sample polyline
    mid = 0.5 * (tr.times_s[:-1] + tr.times_s[1:])
    np.testing.assert_allclose(tr.sample(mid), tr(mid), atol=1e-12)
    a, b, q = tr.positions_m[:-1], tr.positions_m[1:], tr.sample(mid)
    u = np.clip(np.sum((q - a) * (b - a), axis=1) / np.maximum(np.sum((b - a) ** 2, axis=1), 1e-300), 0, 1)
    off_chord = np.linalg.norm(q - (a + u[:, None] * (b - a)), axis=1)
    assert off_chord.max() <= tr.check.curve["max_deviation_m"] + 1e-9
    assert tr.sample(0.0).shape == (1, 3)
    np.testing.assert_array_equal(tr.sample([-5.0, tr.duration_s + 5.0]), tr.positions_m[[0, -1]])
    with pytest.raises(ValueError):
        tr.sample([np.nan])


def test_straight_seed_through_terrain(sc):
    seed = straight_line_seed(sc, 40)
    assert (sc.terrain.vertical_gap(seed) < 0).any()  # it really is buried
    tr = refine(sc, seed)
    assert isinstance(tr.status, str) and tr.message
    if tr.feasible:
        independent_check(sc, tr)
    else:
        assert tr.status.startswith("infeasible_") or tr.status in ("max_iterations", "solver_failed")


def test_spline_and_partial_seeds(sc, astar_seed):
    sp = spline_path(astar_seed, spacing_m=20.0).samples_m
    tr = refine(sc, sp)
    assert tr.feasible, tr.message
    # a seed without its endpoints gets them added; the result still ends exactly
    tr = refine(sc, astar_seed[3:-3])
    np.testing.assert_array_equal(tr.positions_m[0], sc.start)
    np.testing.assert_array_equal(tr.positions_m[-1], sc.goal)


def test_a_seed_along_the_top_of_a_thin_world_refines_inside_the_box():
    """A 300 m tall world whose A* path runs along the box's top face: OSQP holds the waypoints' box only to
    its tolerance, and a waypoint 0.07 mm above the top made the final check refuse the trajectory ("0.00 m
    outside", an outside sweep). Each step's waypoints are projected onto the box now."""
    d = {"name": "thin", "world": {"size_m": [10000.0, 10000.0, 300.0], "cell_m": 100.0},
         "terrain": {"base_m": 0.0, "peaks": [
             {"x_m": 5000.0, "y_m": 5000.0, "h_m": 280.0, "sx_m": 1500.0, "sy_m": 1500.0},
             {"x_m": 2500.0, "y_m": 7000.0, "h_m": 260.0, "sx_m": 900.0, "sy_m": 900.0},
             {"x_m": 7500.0, "y_m": 2500.0, "h_m": 270.0, "sx_m": 900.0, "sy_m": 900.0}]},
         "mission": {"start_m": [300.0, 300.0, 150.0], "goal_m": [9700.0, 9700.0, 150.0], "clearance_m": 50.0},
         "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0}}
    thin = Scenario.from_dict(d)
    r = acoplan.plan(thin, "astar")
    assert r.success and r.path[:, 2].max() == 300.0  # the seed touches the top face
    tr = refine(thin, r.path)
    assert tr.feasible, tr.message
    t = np.linspace(0.0, tr.duration_s, 20001)
    p = tr(t)
    assert p.min() >= 0.0 and (p <= np.asarray(thin.world.size_m)).all()


def test_curvature_bound_of_cubic_pieces_holds_and_is_tight():
    """curvature_bound is above the curvature |r' x r''| / |r'|^3 sampled densely on random cubic pieces (wild
    ones: radii down to centimetres); on pieces that fly a quarter turn of radius 100 m at constant speed it
    is 1 / 100 to 1 %."""
    from trajopt.check import curvature_bound
    from trajopt.result import hermite_coefficients

    rng = np.random.default_rng(7)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.2, 0.6, 40)])
    p = np.cumsum(rng.normal(0.0, 5.0, (41, 3)), axis=0)
    v = rng.normal(0.0, 12.0, (41, 3))
    c = hermite_coefficients(t, p, v)
    h = np.diff(t)
    for parts in (1, 16):
        kb, slow = curvature_bound(c, h, pieces=parts)
        for k in range(len(h)):
            x = np.linspace(0.0, h[k], 4001)
            r1 = (3 * c[0, k] * x[:, None] + 2 * c[1, k]) * x[:, None] + c[2, k]
            r2 = 6 * c[0, k] * x[:, None] + 2 * c[1, k]
            sp = np.linalg.norm(r1, axis=1)
            kap = np.linalg.norm(np.cross(r1, r2), axis=1) / sp ** 3
            assert kap.max() <= kb[k] and slow[k] <= sp.min() + 1e-9
    # a quarter circle of radius 100 m flown at 10 m/s, in eight Hermite pieces
    th = np.linspace(0.0, np.pi / 2, 9)
    tt = th * 100.0 / 10.0
    pos = np.stack([100 * np.cos(th), 100 * np.sin(th), np.zeros(9)], axis=1)
    vel = np.stack([-10 * np.sin(th), 10 * np.cos(th), np.zeros(9)], axis=1)
    kb, _ = curvature_bound(hermite_coefficients(tt, pos, vel), np.diff(tt), pieces=16)
    assert np.allclose(kb, 0.01, rtol=0.01)


def test_the_check_certifies_the_flown_curves_curvature_between_samples(sc):
    """Samples on a straight line (Menger curvature 0) with velocities tilted to and fro: the flown curve,
    the Hermite through them that traj(t) evaluates, turns tighter than the minimum radius between the
    samples, and the check says so (an outside sweep found a refined trajectory turning at 194 m against
    200 m between its 5 m samples, reported feasible)."""
    t = np.arange(0.0, 21.0)
    p = np.stack([np.linspace(1000.0, 1100.0, 21), np.full(21, 1000.0), np.full(21, 900.0)], axis=1)
    tilt = np.where(np.arange(21) % 2 == 0, 1.0, -1.0) * 1.5
    v = np.stack([np.full(21, 5.0), tilt, np.zeros(21)], axis=1)
    res = check_trajectory(sc, t, p, velocities_mps=v, v_start=v[0], v_end=v[-1])
    kinds = [f[0] for f in res.failures]
    assert "infeasible_curvature" in kinds, res.failures
    assert any("curvature of the flown curve" in f[1] for f in res.failures)
    # the same samples with velocities along the line: nothing to say about the curvature
    v[:, 1] = 0.0
    res = check_trajectory(sc, t, p, velocities_mps=v, v_start=v[0], v_end=v[-1])
    assert "infeasible_curvature" not in [f[0] for f in res.failures]


def test_a_piece_from_rest_is_checked_where_it_moves(sc):
    """A piece from hover is slow only at its start: where its speed reaches 5 % of v_max its curvature is
    bounded and checked (an outside sweep found a KTO trajectory from rest turning at 1018 m against 1500 m
    at 7.5 % of v_max reported feasible: the whole piece had been skipped for its slow start)."""
    from trajopt.check import curvature_bound
    from trajopt.result import hermite_coefficients

    lim = Limits.from_scenario(sc)
    v_min = 0.05 * lim.v_max_mps
    rng = np.random.default_rng(11)
    for _ in range(30):  # the bound holds wherever the speed reaches v_min, from rest or not
        t = np.array([0.0, rng.uniform(0.5, 6.0)])
        p = np.array([[1000.0, 1000.0, 900.0], [1000.0, 1000.0, 900.0] + rng.normal(0.0, 15.0, 3)])
        v = np.stack([np.zeros(3) if rng.random() < 0.5 else rng.normal(0.0, 3.0, 3), rng.normal(0.0, 10.0, 3)])
        c = hermite_coefficients(t, p, v)
        x = np.linspace(0.0, t[1], 20001)
        r1 = (3 * c[0, 0] * x[:, None] + 2 * c[1, 0]) * x[:, None] + c[2, 0]
        r2 = 6 * c[0, 0] * x[:, None] + 2 * c[1, 0]
        sp = np.linalg.norm(r1, axis=1)
        fast = sp >= v_min
        kap = np.linalg.norm(np.cross(r1[fast], r2[fast]), axis=1) / sp[fast] ** 3
        for parts in (1, 16, 256):
            kb, _ = curvature_bound(c, np.diff(t), pieces=parts, min_speed=v_min)
            assert kap.max(initial=0.0) <= kb[0]
    # from rest to 12 m/s along x, 4 m aside: it turns at ~4 m once it moves; a 10 m limit is broken
    t = np.array([0.0, 4.0])
    p = np.array([[1000.0, 1000.0, 900.0], [1020.0, 1004.0, 900.0]])
    v = np.array([[0.0, 0.0, 0.0], [12.0, 0.0, 0.0]])
    loose = lim.replace(min_turn_radius_m=10.0, a_max_mps2=100.0)
    res = check_trajectory(sc, t, p, limits=loose, velocities_mps=v, v_start=v[0], v_end=v[-1])
    assert "infeasible_curvature" in [f[0] for f in res.failures], res.failures
    # straight from rest: nothing to say about the curvature
    p[1, 1] = 1000.0
    res = check_trajectory(sc, t, p, limits=loose, velocities_mps=v, v_start=v[0], v_end=v[-1])
    assert "infeasible_curvature" not in [f[0] for f in res.failures], res.failures


def test_the_ceiling_margin_of_the_flown_curve_is_the_local_slopes():
    """A 1 m wide mast 5 km away makes the terrain's slope bound 51: the flown curve's margin under the
    ceiling, dev sqrt(1 + G^2), takes the slope near the curve instead (flat ground there), and a curve
    0.15 m off its samples 4 m under the ceiling is feasible (an outside sweep: a 10 m margin from a slope
    bound 25x what the curve saw refused good trajectories)."""
    d = {"name": "mast-far", "world": {"size_m": [5000.0, 5000.0, 600.0], "cell_m": 100.0},
         "terrain": {"base_m": 0.0, "peaks": [{"x_m": 4500.0, "y_m": 4500.0, "h_m": 60.0, "sx_m": 1.0,
                                               "sy_m": 1.0}]},
         "mission": {"start_m": [500.0, 1000.0, 96.0], "goal_m": [1500.0, 1000.0, 96.0], "clearance_m": 20.0},
         "vehicle": {"v_max_mps": 25.0, "a_max_mps2": 4.0, "min_turn_radius_m": 100.0, "max_agl_m": 100.0}}
    mast = Scenario.from_dict(d)
    assert mast.terrain.slope_bound() > 50.0
    t = np.arange(0.0, 50.5, 0.5)
    p = np.stack([np.linspace(500.0, 1500.0, len(t)), np.full(len(t), 1000.0), np.full(len(t), 96.0)], axis=1)
    v = np.stack([np.full(len(t), 20.0), np.zeros(len(t)), np.where(np.arange(len(t)) % 2 == 0, 0.6, -0.6)],
                 axis=1)
    v[0] = v[-1] = [20.0, 0.0, 0.0]
    res = check_trajectory(mast, t, p, limits=Limits.from_scenario(mast), velocities_mps=v, v_start=v[0],
                           v_end=v[-1])
    assert "infeasible_ceiling" not in [f[0] for f in res.failures], res.failures
    assert res.curve["ceiling_margin_m"] < 1.0 and res.curve["max_deviation_m"] > 0.01
    # 0.2 m under the ceiling the same curve is not certified under it
    p[:, 2] = 99.9
    res = check_trajectory(mast, t, p, limits=Limits.from_scenario(mast), velocities_mps=v, v_start=v[0],
                           v_end=v[-1])
    assert "infeasible_ceiling" in [f[0] for f in res.failures], res.failures


def test_clearance_and_ceiling_failing_together_are_both_named(sc):
    """A polyline through the hill whose other end is 300 m above flat ground under a 100 m ceiling: both
    failures, each under its own label (the clearance's message was given under the ceiling's)."""
    x = np.linspace(2000.0, 3800.0, 361)
    p = np.stack([x, np.full_like(x, 2000.0), np.linspace(400.0, 300.0, len(x))], axis=1)
    t = np.arange(len(x)) * 0.5
    res = check_trajectory(sc, t, p, limits=Limits.from_scenario(sc).replace(max_agl_m=100.0))
    kinds = dict(res.failures)
    assert "infeasible_clearance" in kinds and "infeasible_ceiling" in kinds, res.failures
    assert kinds["infeasible_ceiling"].startswith("ceiling: ") and "above ground" in kinds["infeasible_ceiling"]
    assert kinds["infeasible_clearance"].startswith("clearance: ")


def test_impossible_turn_radius_is_a_status(sc, astar_seed):
    lim = Limits.from_scenario(sc).replace(min_turn_radius_m=1e6)
    tr = refine(sc, astar_seed, limits=lim, options=RefineOptions(max_iterations=8))
    assert not tr.feasible
    assert tr.status in ("infeasible_curvature", "max_iterations")
    assert "curvature" in tr.message and "radius" in tr.message


def test_impossible_clearance_is_a_status(sc, astar_seed):
    start_clr = float(sc.terrain.clearance(sc.start)[0])
    lim = Limits.from_scenario(sc).replace(clearance_m=start_clr + 20.0)
    tr = refine(sc, astar_seed, limits=lim, options=RefineOptions(max_iterations=8))
    assert not tr.feasible
    assert tr.status in ("infeasible_clearance", "max_iterations")
    assert "clearance" in tr.message


def test_solver_failure_is_a_status(sc, astar_seed, monkeypatch):
    import pydrake.solvers as ps

    def boom(self, *a, **k):
        raise RuntimeError("simulated solver crash")

    monkeypatch.setattr(ps.OsqpSolver, "Solve", boom)
    monkeypatch.setattr(ps.ClarabelSolver, "Solve", boom)
    tr = refine(sc, astar_seed)
    assert tr.status == "solver_failed"
    assert not tr.feasible
    assert "simulated solver crash" in tr.message


def test_invalid_seed_is_a_status(sc):
    for bad in (np.full((4, 3), np.nan), np.zeros((4, 2)), "nonsense"):
        tr = refine(sc, bad)
        assert tr.status == "invalid_seed" and not tr.feasible


def test_fcl_distance_option(sc, astar_seed):
    tr = refine(sc, astar_seed, options=RefineOptions(distance="fcl"))
    assert tr.info["distance"] == "fcl"
    assert tr.info["chord_error_m"] > 0
    assert tr.feasible, tr.message
    independent_check(sc, tr)


def test_clarabel_solver_option(sc, astar_seed):
    tr = refine(sc, astar_seed, options=RefineOptions(solver="clarabel"))
    assert tr.feasible, tr.message
    assert set(tr.info["solvers"]) == {"clarabel"}


def test_kto_backend_small(sc, astar_seed):
    tr = refine(sc, astar_seed, options=RefineOptions(backend="kto"))
    assert tr.backend == "kto"
    assert isinstance(tr.status, str) and tr.message
    np.testing.assert_array_equal(tr.positions_m[0], sc.start)
    np.testing.assert_array_equal(tr.positions_m[-1], sc.goal)
    assert tr.feasible, tr.message
    independent_check(sc, tr)


def test_time_parametrize_straight_line():
    L, v, a = 1000.0, 20.0, 4.0
    p = np.column_stack([np.linspace(0.0, L, 201), np.zeros(201), np.zeros(201)])
    t, speed, vel, acc = time_parametrize(p, v_max=v, a_max=a, safety=1.0)
    assert speed[0] == 0.0 and speed[-1] == 0.0
    assert speed.max() == pytest.approx(v)
    # trapezoid: accelerate over v^2/(2a), cruise, decelerate
    assert t[-1] == pytest.approx(L / v + v / a, rel=1e-9)
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), speed)


def test_time_parametrize_respects_lateral_limit():
    r = 100.0
    th = np.linspace(0.0, 3 * np.pi, 2000)
    p = np.column_stack([r * np.cos(th), r * np.sin(th), np.zeros_like(th)])
    t, speed, _, _ = time_parametrize(p, v_max=50.0, a_max=4.0, safety=1.0)
    # lateral budget: 80 % of a_max -> v = sqrt(0.8 * 4 * 100)
    assert speed.max() <= math.sqrt(0.8 * 4.0 * r) * 1.001
    lim = Limits(v_max_mps=50.0, a_max_mps2=4.0, min_turn_radius_m=50.0, clearance_m=0.0)
    sc = Scenario.from_dict({
        "name": "flat", "world": {"size_m": [1000.0, 1000.0, 500.0], "cell_m": 100.0},
        "terrain": {"base_m": 0.0, "peaks": []},
        "mission": {"start_m": [500.0 + r, 500.0, 100.0], "goal_m": [500.0 - r, 500.0, 100.0], "clearance_m": 0.0},
    })
    th = np.linspace(0.0, np.pi, 700)
    p = np.column_stack([r * np.cos(th), r * np.sin(th), np.zeros_like(th)]) + [500.0, 500.0, 100.0]
    p[-1] = sc.goal  # exactly (cos(pi) is -1 only to round-off)
    t, _, _, _ = time_parametrize(p, v_max=50.0, a_max=4.0)
    chk = check_trajectory(sc, t, p, lim)
    assert chk.feasible, chk.message


def test_check_trajectory_reports_violations(sc):
    p = resample_polyline(straight_line_seed(sc), 5.0)  # buried in the middle peak
    t = np.linspace(0.0, 10.0, len(p))  # and far too fast
    chk = check_trajectory(sc, t, p)
    assert not chk.feasible
    kinds = [f[0] for f in chk.failures]
    assert kinds[0] == "infeasible_clearance"
    assert "infeasible_speed" in kinds and "infeasible_acceleration" in kinds
    assert "clearance" in chk.message and "speed" in chk.message


def test_public_api():
    for name in ("refine", "Limits", "RefineOptions", "Trajectory", "straight_line_seed", "check_trajectory"):
        assert hasattr(trajopt, name)
