import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

import acoplan
from acoplan import Scenario
from acoplan.grid import build_grid, grid26_graph, layered_graph
from conftest import DATA, dense_clearance_ok, small_dict


def test_grid_shape_and_traversability_match_exact_clearance(small):
    g = build_grid(small)
    assert g.shape == (21, 21, 7)
    pts = g.positions(np.arange(g.n_nodes))
    exact = small.terrain.clearance(pts)
    free = g.free.ravel()
    # free nodes really are clear; blocked ones really are not (up to the
    # certification resolution)
    assert (exact[free] >= small.clearance_m - 1e-9).all()
    assert (exact[~free] < small.clearance_m + 0.5).all()


@pytest.mark.parametrize("kind", ["grid26", "layered"])
def test_every_edge_is_collision_free(small, kind):
    graph = grid26_graph(small) if kind == "grid26" else layered_graph(small, k=2)
    rows, cols = np.nonzero(graph.edge_ok)
    a = graph.grid.positions(rows)
    b = graph.grid.positions(rows + graph.offsets[cols])
    t = np.linspace(0, 1, 41)
    samples = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3)
    assert small.terrain.clearance(samples).min() >= small.clearance_m - 1e-6
    # edges between free nodes that were refused really come close to the terrain somewhere
    n = graph.grid.n_nodes
    free = graph.grid.free.ravel()
    refused = []
    for m, off in enumerate(graph.directions):
        src = np.flatnonzero(free & ~graph.edge_ok[:, m])
        ijk = np.stack(np.unravel_index(src, graph.grid.shape), -1) + off
        inside = ((ijk >= 0) & (ijk < np.array(graph.grid.shape))).all(1)
        src, ijk = src[inside], ijk[inside]
        dst = graph.grid.flat(ijk)
        ok = free[dst]
        if kind == "layered":
            lay = graph.layer_of(src)
            ok &= (lay >= 0) & (lay < graph.n_layers - 1)
        for s, d in zip(src[ok], dst[ok]):
            refused.append((s, d))
    for s, d in refused[:200]:
        a, b = graph.grid.positions(s), graph.grid.positions(d)
        pts = a + np.linspace(0, 1, 401)[:, None] * (b - a)
        assert small.terrain.clearance(pts).min() < small.clearance_m + 0.5


@pytest.mark.parametrize("kind", ["grid26", "layered"])
def test_astar_is_optimal_on_its_graph(small, kind):
    planner = "astar" if kind == "grid26" else "astar-layered"
    res = acoplan.plan(small, planner)
    graph = grid26_graph(small) if kind == "grid26" else layered_graph(small, k=2)
    n = graph.n_nodes
    dist = dijkstra(graph.to_csgraph(), indices=n)
    assert res.status == "success"
    assert res.length_m == pytest.approx(dist[n + 1], rel=1e-9)
    assert np.array_equal(res.path[0], small.start) and np.array_equal(res.path[-1], small.goal)
    seg = np.linalg.norm(np.diff(res.path, axis=0), axis=1).sum()
    assert seg == pytest.approx(res.length_m, rel=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_astar_optimal_on_random_small_worlds(seed):
    rng = np.random.default_rng(seed)
    d = small_dict()
    d["terrain"]["peaks"] = [
        {"x_m": float(x), "y_m": float(y), "h_m": float(h), "sx_m": float(s), "sy_m": float(s)}
        for x, y, h, s in zip(rng.uniform(400, 1600, 4), rng.uniform(400, 1600, 4), rng.uniform(200, 700, 4),
                              rng.uniform(150, 400, 4))
    ]
    try:
        sc = Scenario.from_dict(d)
    except acoplan.ScenarioError:
        pytest.skip("random peaks cover the start or goal")
    for kind, planner in (("grid26", "astar"), ("layered", "astar-layered")):
        graph = grid26_graph(sc) if kind == "grid26" else layered_graph(sc)
        n = graph.n_nodes
        best = dijkstra(graph.to_csgraph(), indices=n)[n + 1]
        res = acoplan.plan(sc, planner)
        if np.isfinite(best):
            assert res.length_m == pytest.approx(best, rel=1e-9)
            assert dense_clearance_ok(sc, res.path)
        else:
            assert res.status == "infeasible"


@pytest.mark.parametrize("name", ["simple", "complex"])
def test_bundled_astar_paths_are_clear(name):
    sc = Scenario.load(name)
    for planner in ("astar", "astar-layered"):
        res = acoplan.plan(sc, planner)
        assert res.status == "success", res.message
        assert np.array_equal(res.path[0], sc.start) and np.array_equal(res.path[-1], sc.goal)
        assert acoplan.check_path(sc, res.path).collision_free
        assert dense_clearance_ok(sc, res.path)
        # any route is at least the straight line
        assert res.length_m >= np.linalg.norm(sc.goal - sc.start)


@pytest.mark.parametrize("fname", ["west.toml", "same_x.toml", "aniso.toml"])
def test_unseen_geometries(fname):
    sc = Scenario.load(DATA / fname)
    for planner in ("astar", "astar-layered"):
        res = acoplan.plan(sc, planner)
        assert res.status == "success", (fname, planner, res.message)
        assert np.array_equal(res.path[0], sc.start) and np.array_equal(res.path[-1], sc.goal)
        assert dense_clearance_ok(sc, res.path)


def test_layering_axis_and_direction():
    west = layered_graph(Scenario.load(DATA / "west.toml"))
    assert west.sign == -1 and west.axis in (0, 1)
    same_x = layered_graph(Scenario.load(DATA / "same_x.toml"))
    assert same_x.axis == 1


def test_fine_grid_50m():
    sc = Scenario.load(DATA / "fine50.toml")
    res = acoplan.plan(sc, "astar")
    assert acoplan.plan(sc, "astar").status == "success"
    g = acoplan.planning.graph_for(sc).grid
    assert g.shape == (201, 201, 41)
    assert dense_clearance_ok(sc, res.path)


def test_unreachable_goal_is_infeasible_not_a_hang():
    sc = Scenario.load(DATA / "unreachable.toml")
    for planner in ("astar", "astar-layered"):
        res = acoplan.plan(sc, planner)
        assert res.status == "infeasible"
        assert res.path.shape == (0, 3) and not np.isfinite(res.length_m)
        assert res.message


def test_free_straight_line_is_returned_directly():
    d = small_dict()
    d["terrain"]["peaks"] = [{"x_m": 1800.0, "y_m": 200.0, "h_m": 100.0, "sx_m": 100.0, "sy_m": 100.0}]
    sc = Scenario.from_dict(d)
    res = acoplan.plan(sc, "astar")
    assert res.path.shape == (2, 3)
    assert res.length_m == pytest.approx(np.linalg.norm(sc.goal - sc.start))


def test_plan_api_surface(small):
    names = acoplan.planners()
    assert {"astar", "astar-layered"} <= set(names)
    res = acoplan.plan(small, "astar", seed=0)
    assert res.iterations is None and res.history == ()
    assert res.planner == "astar" and res.time_s >= 0
    with pytest.raises(ValueError, match="unknown planner"):
        acoplan.plan(small, "dijkstra-9000")
