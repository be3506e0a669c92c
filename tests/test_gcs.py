"""The GCS backend (trajopt.gcs): corridor GCS from a seed, the SCP polish, and the seed-free reference."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pydrake")

import acoplan  # noqa: E402
import trajopt  # noqa: E402
from trajopt.gcs import reference  # noqa: E402


@pytest.fixture(scope="module")
def simple_sc():
    return acoplan.Scenario.load("simple")


def _inside(points, cor, tol=1e-3):
    """Per point: inside some region {A p <= b} of the corridor the trajectory reports."""
    p = np.asarray(points)
    out = np.zeros(len(p), dtype=bool)
    for A, b in zip(cor["A"], cor["b_m"]):
        out |= np.all(p @ np.asarray(A).T <= np.asarray(b) + tol, axis=1)
    return out


def test_options_accept_gcs_and_validate():
    assert trajopt.RefineOptions(backend="gcs").backend == "gcs"
    with pytest.raises(ValueError, match="gcs_polish"):
        trajopt.RefineOptions(backend="gcs", gcs_polish="sometimes")
    with pytest.raises(ValueError, match="gcs_continuity"):
        trajopt.RefineOptions(gcs_order=3, gcs_continuity=3)


@pytest.mark.parametrize("shape", ["box", "sloped"])
def test_gcs_curve_stays_in_the_certified_regions(simple_sc, shape):
    sc = simple_sc
    seed = np.array([sc.start, [1500.0, 7500.0, 200.0], sc.goal])
    traj = trajopt.refine(sc, seed, options=trajopt.RefineOptions(backend="gcs", gcs_polish="never",
                                                                  gcs_corridor=shape))
    assert traj.backend == "gcs"
    cor = traj.info["corridor"]
    assert cor["shape"] == shape
    # the samples are the GCS curve itself: every one inside a region of the corridor
    assert _inside(traj.positions_m, cor).all()
    # and so free: the independent check's certified clearance verdict
    assert traj.check.path.collision_free
    assert traj.metrics.min_clearance_m >= sc.clearance_m
    g = traj.info["gcs"]
    assert g["solver"] == "Clarabel" and "polish" not in g
    assert g["meets_curvature"] == (traj.status != "infeasible_curvature")


def test_gcs_refine_is_feasible_with_the_reported_polish(simple_sc):
    sc = simple_sc
    seed = np.vstack([sc.start, sc.goal])  # through three peaks
    traj = trajopt.refine(sc, seed, options=trajopt.RefineOptions(backend="gcs"))
    assert traj.feasible and traj.status == "success"
    g = traj.info["gcs"]
    assert g["n_boxes"] >= 2 and g["solve_time_s"] < 5.0
    stages = [h["stage"] for h in traj.info["history"]]
    assert stages[0] == "gcs"
    if not g["meets_curvature"]:
        assert "polish" in g and "scp_polish" in stages and "polish" in traj.message
    else:
        assert "polish" not in g


def test_seed_free_reference_is_feasible(simple_sc):
    traj = reference(simple_sc, time_budget_s=30)
    assert traj.feasible, traj.message
    assert traj.backend == "gcs" and traj.info["gcs"]["seed_free"]
    assert traj.solve_time_s < 30.0
    assert np.allclose(traj.positions_m[0], simple_sc.start) and np.allclose(traj.positions_m[-1], simple_sc.goal)


def test_gcs_with_a_start_velocity_is_polished_and_meets_it(simple_sc):
    sc = simple_sc
    v0 = np.array([10.0, 10.0, 0.0])
    traj = trajopt.refine(sc, np.vstack([sc.start, sc.goal]), options=trajopt.RefineOptions(backend="gcs"),
                          start_velocity_mps=v0)
    assert traj.feasible, traj.message
    assert "polish" in traj.info["gcs"]
    assert np.allclose(traj(0.0, 1), v0)


def test_gcs_without_a_corridor_is_a_status_not_an_exception(simple_sc):
    import dataclasses

    # under a 260 m ceiling, boxes certified 100 m inside it cannot hold the start (200 m above ground)
    sc = simple_sc.replace(vehicle=dataclasses.replace(simple_sc.vehicle, max_agl_m=260.0))
    traj = trajopt.refine(sc, np.vstack([sc.start, sc.goal]),
                          options=trajopt.RefineOptions(backend="gcs", gcs_box_margin_m=100.0))
    assert not traj.feasible and traj.status == "solver_failed"
    assert "no certified corridor" in traj.message


def test_gcs_honours_the_limits_clearance(simple_sc):
    sc = simple_sc
    lim = trajopt.Limits.from_scenario(sc).replace(clearance_m=90.0)
    traj = trajopt.refine(sc, np.vstack([sc.start, sc.goal]), limits=lim,
                          options=trajopt.RefineOptions(backend="gcs", gcs_polish="never"))
    # the corridor is certified for the limits' clearance, so the GCS curve keeps it
    assert traj.check.path.collision_free and traj.metrics.min_clearance_m >= 90.0 - 1e-6


def test_seed_free_reference_on_jacksboro_says_why_it_fails():
    sc = acoplan.Scenario.load("jacksboro")
    traj = reference(sc, time_budget_s=30)
    assert not traj.feasible and traj.status == "solver_failed"
    assert "do not connect" in traj.message or "no certified box" in traj.message


def test_gcs_passes_leave_the_seed_track_and_match_the_scp_length():
    """Issue #16: from the A* seed on complex the corridor passes (wide, then narrow) give a GCS curve no
    longer than the SCP's from the same seed, inside the last pass's certified regions and feasible."""
    sc = acoplan.Scenario.load("complex")
    seed = acoplan.plan(sc, "astar", seed=0).path
    lim = trajopt.Limits.from_scenario(sc)
    scp = trajopt.refine(sc, seed, limits=lim)
    g = trajopt.refine(sc, seed, limits=lim, options=trajopt.RefineOptions(backend="gcs", gcs_polish="never"))
    gi = g.info["gcs"]
    assert g.feasible, g.message
    assert [p.get("widen_m") for p in gi["passes"]] == [w for w, *_ in trajopt.gcs.CORRIDOR_PASSES]
    assert all("error" not in p for p in gi["passes"])
    assert gi["meets_curvature"] and gi["length_m"] <= scp.metrics.length_m
    assert _inside(g.positions_m, g.info["corridor"]).all()
    assert g.metrics.min_clearance_m >= sc.clearance_m


def test_a_ceiling_given_in_the_limits_is_the_corridors(simple_sc):
    """The corridor is certified under the ceiling of the Limits the refinement is given, as the final
    check decides (an outside sweep: a ceiling in Limits only was left out of the corridor, and GCS
    returned a curve over it, reported infeasible, where SCP found a feasible one)."""
    lim = trajopt.Limits.from_scenario(simple_sc).replace(max_agl_m=400.0)
    assert simple_sc.vehicle.max_agl_m is None
    seed = acoplan.plan(simple_sc, "astar").path
    tr = trajopt.refine(simple_sc, seed, limits=lim, options=trajopt.RefineOptions(backend="gcs"))
    assert tr.feasible, tr.message
    t = np.linspace(0.0, tr.duration_s, 20001)
    p = tr(t)
    agl = p[:, 2] - np.asarray(simple_sc.terrain.height(p[:, 0], p[:, 1]))
    assert agl.max() <= 400.0


CEILING_WORLD = """
name = "ceiling"
[world]
size_m = [2000.0, 2000.0, 800.0]
cell_m = 40.0
[terrain]
base_m = 20.0
peaks = [ { x_m = 700.0, y_m = 800.0, h_m = 300.0, sx_m = 200.0, sy_m = 250.0 },
          { x_m = 1300.0, y_m = 1200.0, h_m = 250.0, sx_m = 180.0, sy_m = 150.0 },
          { x_m = 1000.0, y_m = 300.0, h_m = -15.0, sx_m = 150.0, sy_m = 150.0 } ]
[mission]
start_m = [150.0, 150.0, 70.0]
goal_m = [1850.0, 1850.0, 80.0]
clearance_m = 30.0
[vehicle]
v_max_mps = 15.0
a_max_mps2 = 3.0
min_turn_radius_m = 80.0
max_agl_m = 70.0
max_climb_mps = 4.0
max_sink_mps = 3.0
"""


def test_a_gcs_curve_whose_flown_curve_turns_too_tight_is_polished(tmp_path):
    """The GCS curve's samples met the turn radius, the flown curve (the Hermite through them) turned at
    76 m against 80 m, and gcs_polish="auto" returned infeasible_curvature without polishing (an outside
    sweep, a BIT* seed); the polish now runs on that verdict too, and the result is feasible."""
    import tomllib

    sc = acoplan.Scenario.from_dict(tomllib.loads(CEILING_WORLD))
    seed = np.array([[150.0, 150.0, 70.0], [543.8980664464302, 406.17557274723634, 98.84500690029489], [690.8707428793692, 468.67723846142553, 125.49738003726942], [812.2190640808602, 530.0188480892176, 126.66113704417315], [880.85712155702, 570.1354110645154, 120.45508439414998], [1157.0398073980657, 841.7362422254511, 86.48423627162109], [1430.6145626893635, 1034.2375276929424, 107.91541794944443], [1489.207389453955, 1095.460521714355, 120.06787631452887], [1604.5841685703801, 1344.3136970513083, 91.71754574536799], [1850.0, 1850.0, 80.0]])
    tr = trajopt.refine(sc, seed, limits=trajopt.Limits.from_scenario(sc),
                        options=trajopt.RefineOptions(backend="gcs"))
    assert tr.feasible, tr.message
    assert tr.info["gcs"]["meets_curvature"]  # the samples met it: only the flown curve did not
    assert tr.info["gcs"]["polish"]["reason"] == "the flown curve's curvature"
