"""The vehicle's altitude limits: a ceiling above ground and climb / sink rates.

The ceiling (``vehicle.max_agl_m``) binds the grid, every planner and every check; the
rates bind the refined trajectory. Cases are small enough to reason about by hand."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import acoplan
from acoplan import Scenario, ScenarioError
from acoplan.collision import ClearanceModel, check_path
from acoplan.world import World


def _scenario(peaks=(), ceiling=100.0, clearance=20.0, size=(2000.0, 1000.0, 400.0), cell=(100.0, 100.0, 25.0),
              start=(100.0, 500.0, 60.0), goal=(1900.0, 500.0, 60.0), **vehicle):
    data = {
        "name": "ceiling",
        "world": {"size_m": list(size), "cell_m": list(cell)},
        "terrain": {"base_m": 0.0, "peaks": [dict(p) for p in peaks]},
        "mission": {"start_m": list(start), "goal_m": list(goal), "clearance_m": clearance},
        "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0, **vehicle},
    }
    if ceiling is not None:
        data["vehicle"]["max_agl_m"] = ceiling
    return Scenario.from_dict(data, source="ceiling.toml")


PIT = {"x_m": 1000.0, "y_m": 500.0, "h_m": -150.0, "sx_m": 150.0, "sy_m": 150.0}
HILL = {"x_m": 1000.0, "y_m": 500.0, "h_m": 150.0, "sx_m": 250.0, "sy_m": 250.0}


def test_flat_world_nodes_are_free_exactly_in_the_band():
    sc = _scenario()
    grid = World(sc).grid
    # flat ground at 0: free where 20 <= z <= 100, i.e. the layers z = 25, 50, 75, 100
    zs = np.arange(grid.shape[2]) * sc.world.cell_m[2]
    want = (zs >= 20.0) & (zs <= 100.0)
    assert grid.free.all(axis=(0, 1)).tolist() == want.tolist()
    assert not grid.free[:, :, ~want].any()


def test_an_edge_across_a_pit_is_not_certified_though_its_ends_are_under_the_ceiling():
    sc = _scenario(peaks=[PIT])
    model = ClearanceModel(sc.terrain, sc.size, sc.clearance_m, max_agl_m=100.0)
    a = np.array([[700.0, 500.0, 60.0]])
    b = np.array([[1300.0, 500.0, 60.0]])
    # both ends ~60 m above ground; over the pit's floor the segment is 210 m above it
    assert model.points_under_ceiling(np.vstack([a, b])).all()
    assert not model.segments_under_ceiling(a, b)[0]
    assert not model.segments_free(a, b)[0]
    assert model.segments_free(a, b, ceiling=False)[0]
    # without a ceiling the same model class certifies it
    assert ClearanceModel(sc.terrain, sc.size, sc.clearance_m).segments_free(a, b)[0]


def test_the_ceiling_certificate_is_sound_against_dense_samples():
    sc = _scenario(peaks=[PIT, {**HILL, "x_m": 500.0}, {**HILL, "x_m": 1500.0, "h_m": 90.0}])
    model = ClearanceModel(sc.terrain, sc.size, sc.clearance_m, max_agl_m=100.0)
    rng = np.random.default_rng(3)
    n = 400
    a = np.column_stack([rng.uniform(0, 2000, n), rng.uniform(0, 1000, n), np.zeros(n)])
    b = np.column_stack([rng.uniform(0, 2000, n), rng.uniform(0, 1000, n), np.zeros(n)])
    # heights a little under the ceiling at both ends
    a[:, 2] = sc.terrain.height(a[:, 0], a[:, 1]) + rng.uniform(20, 100, n)
    b[:, 2] = sc.terrain.height(b[:, 0], b[:, 1]) + rng.uniform(20, 100, n)
    ok = model.segments_under_ceiling(a, b)
    t = np.linspace(0.0, 1.0, 2001)
    dense_max = np.array([np.max((a[i, 2] + t * (b[i, 2] - a[i, 2]))
                                 - sc.terrain.height(a[i, 0] + t * (b[i, 0] - a[i, 0]),
                                                     a[i, 1] + t * (b[i, 1] - a[i, 1])))
                          for i in range(n)])
    assert not np.any(ok & (dense_max > 100.0 + 1e-6)), "a segment over the ceiling was certified"
    # and not uselessly strict: segments clearly under it are certified
    clear = dense_max < 99.0
    assert clear.sum() > 20 and ok[clear].mean() > 0.95
    assert ok.any() and (~ok).any()


@pytest.mark.parametrize("planner", ["astar", "astar-layered", "aco-proposed"])
def test_every_grid_planner_stays_under_the_ceiling(planner):
    sc = _scenario(peaks=[PIT])
    res = acoplan.plan(sc, planner, seed=0)
    assert res.status == "success", res.message
    chk = check_path(sc, res.path)
    assert chk.collision_free and chk.under_ceiling, chk.message
    assert chk.max_agl_m <= 100.0
    # independently, densely
    p = acoplan.metrics.resample_polyline(res.path, 1.0)
    assert np.max(p[:, 2] - sc.terrain.height(p[:, 0], p[:, 1])) <= 100.0 + 1e-9
    # and the same world without a ceiling flies straight over the pit (the limit changed something)
    free = acoplan.plan(_scenario(peaks=[PIT], ceiling=None), planner, seed=0)
    assert not check_path(sc, free.path).under_ceiling


def test_ompl_honours_the_ceiling():
    pytest.importorskip("ompl")
    sc = _scenario(peaks=[PIT])
    res = acoplan.plan(sc, "ompl-rrtconnect", seed=1, time_s=2.0)
    assert res.status == "success", res.message
    p = acoplan.metrics.resample_polyline(res.path, 1.0)
    assert np.max(p[:, 2] - sc.terrain.height(p[:, 0], p[:, 1])) <= 100.0 + 1e-9
    # OMPL samples only where a valid state can be (flat ground at 0 but the 150 m pit: z in
    # [-150 + 20, 0 + 100] clipped to the box), with steps a few band thicknesses long
    lo, hi = res.info["z_band_m"]
    assert lo == pytest.approx(0.0) and hi == pytest.approx(100.0, abs=0.5)
    assert res.info["range_m"] == pytest.approx(4 * (100.0 - 20.0))


def test_check_path_says_which_limit_failed():
    sc = _scenario(peaks=[PIT])
    chk = check_path(sc, [sc.start_m, sc.goal_m])
    assert not chk.collision_free and not chk.under_ceiling
    assert "ceiling of 100 m above ground" in chk.message
    # the pit's floor, 150 m under the flat ground, passes under the segment at 60 m
    assert chk.max_agl_m == pytest.approx(210.0, abs=0.5)
    assert chk.min_agl_m == pytest.approx(60.0, abs=0.5)


def test_worlds_with_other_ceilings_are_other_worlds():
    a = _scenario(ceiling=100.0)
    b = _scenario(ceiling=150.0)
    assert acoplan.world_for(a) is not acoplan.world_for(b)
    assert acoplan.world_for(a) is acoplan.world_for(a.replace(start_m=(200.0, 500.0, 60.0)))


# -- scenario files -----------------------------------------------------------------------------------
def test_limits_load_round_trip_and_default_to_none():
    sc = _scenario(max_climb_mps=4.0, max_sink_mps=2.5)
    assert (sc.vehicle.max_agl_m, sc.vehicle.max_climb_mps, sc.vehicle.max_sink_mps) == (100.0, 4.0, 2.5)
    again = Scenario.from_dict(sc.to_dict())
    assert again.vehicle == sc.vehicle
    plain = _scenario(ceiling=None)
    assert plain.vehicle.max_agl_m is None and "max_agl_m" not in plain.to_dict()["vehicle"]


def test_a_ceiling_below_the_clearance_is_refused():
    with pytest.raises(ScenarioError) as exc:
        _scenario(ceiling=10.0, clearance=20.0)
    assert "ceiling.toml: vehicle.max_agl_m" in str(exc.value) and "below mission.clearance_m" in str(exc.value)


def test_start_above_the_ceiling_is_refused():
    with pytest.raises(ScenarioError) as exc:
        _scenario(start=(100.0, 500.0, 150.0))
    msg = str(exc.value)
    assert "mission.start_m" in msg and "over the ceiling vehicle.max_agl_m = 100 m by 50.0 m" in msg


@pytest.mark.parametrize("key,value,words", [
    ("max_agl_m", -5.0, "must be positive"),
    ("max_climb_mps", True, "expected a number"),
    ("max_sink_mps", 0.0, "must be positive"),
    ("max_climb_mps", 1e9, "must be at most"),
])
def test_bad_limit_values_name_the_key(key, value, words):
    with pytest.raises(ScenarioError) as exc:
        _scenario(**{key: value}) if key != "max_agl_m" else _scenario(ceiling=value)
    assert f"vehicle.{key}" in str(exc.value) and words in str(exc.value)


# -- the refinement -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def refined():
    from trajopt import refine

    sc = _scenario(peaks=[HILL], ceiling=100.0, max_climb_mps=2.0, max_sink_mps=1.5)
    seed = acoplan.plan(sc, "astar").path
    return sc, refine(sc, seed)


def test_refine_keeps_the_ceiling_and_the_rates(refined):
    sc, traj = refined
    assert traj.feasible, traj.message
    t = np.linspace(0.0, traj.duration_s, 20001)
    p = traj(t)
    agl = p[:, 2] - sc.terrain.height(p[:, 0], p[:, 1])
    assert agl.max() <= 100.0 + 1e-6
    vz = traj(t, 1)[:, 2]
    assert vz.max() <= 2.0 * 1.01 and -vz.min() <= 1.5 * 1.01
    # the rates bind: over a 150 m hill at 1.5-2 m/s vertical, the climb takes longer than at 20 m/s
    assert vz.max() > 1.5


def test_check_reports_ceiling_and_rates(refined):
    from trajopt import Limits, check_trajectory

    sc, traj = refined
    lim = Limits.from_scenario(sc)
    low = check_trajectory(sc, traj.times_s, traj.positions_m, lim.replace(max_agl_m=60.0),
                           velocities_mps=traj.velocities_mps)
    assert not low.feasible and low.status == "infeasible_ceiling"
    slow = check_trajectory(sc, traj.times_s, traj.positions_m, lim.replace(max_climb_mps=0.5),
                            velocities_mps=traj.velocities_mps)
    assert not slow.feasible and "infeasible_climb" in [f for f, _ in slow.failures]
    sink = check_trajectory(sc, traj.times_s, traj.positions_m, lim.replace(max_sink_mps=0.5),
                            velocities_mps=traj.velocities_mps)
    assert "infeasible_sink" in [f for f, _ in sink.failures]


def test_limits_refuse_a_ceiling_below_the_clearance():
    from trajopt import Limits

    with pytest.raises(ValueError, match="max_agl_m"):
        Limits(20.0, 4.0, 200.0, 50.0, max_agl_m=40.0)
    with pytest.raises(ValueError, match="max_climb_mps"):
        Limits(20.0, 4.0, 200.0, 50.0, max_climb_mps=-1.0)
    assert dataclasses.replace(Limits(20.0, 4.0, 200.0, 50.0), max_sink_mps=2).max_sink_mps == 2.0


def test_a_replaced_vehicle_is_checked_too():
    """Scenario.replace over a DEM or a user terrain keeps the loaded terrain and validates: the ceiling too."""
    from acoplan.scenario import Vehicle

    sc = Scenario.load("jacksboro")
    with pytest.raises(ScenarioError, match="vehicle.max_agl_m"):
        sc.replace(vehicle=Vehicle(max_agl_m=10.0))  # below the 50 m clearance
    with pytest.raises(ScenarioError, match="mission.start_m"):
        sc.replace(vehicle=Vehicle(max_agl_m=60.0))  # the start is 100 m above the ground
    assert sc.replace(vehicle=Vehicle(max_agl_m=150.0)).vehicle.max_agl_m == 150.0
