"""Smoke test of benchmarks.perf: the quick mode's core functions on a tiny world.

Only correctness is asserted (equal lengths, the reference colony
reproducing the kernel, well-formed reports); never a timing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from benchmarks import perf
from benchmarks.perf_reference import heapq_astar


@pytest.fixture(scope="module")
def tiny():
    return perf.tiny_scenario()


@pytest.fixture(scope="module")
def astar_row(tiny):
    return perf.astar_compare(tiny, repeats=1)


def test_astar_ours_heapq_mcp_agree(astar_row):
    r = astar_row
    assert math.isfinite(r["len_ours"])
    assert r["len_ours"] == pytest.approx(r["len_heapq"], rel=1e-9)
    assert r["len_ours"] == pytest.approx(r["len_mcp"], rel=1e-6)
    assert r["expanded"] == r["heapq_expanded"]
    assert r["cert_status"] == "success" and math.isfinite(r["cert_len"])


def test_mcp_graph_has_mcp_semantics(tiny):
    from acoplan.planning import graph_for

    grid = graph_for(tiny).grid
    g = perf.mcp_graph(grid, perf.nearest_free(grid, tiny.start), perf.nearest_free(grid, tiny.goal))
    free = grid.free.ravel()
    shape = np.array(grid.shape)
    ijk = np.stack(np.unravel_index(np.arange(grid.n_nodes), grid.shape), axis=-1)
    for m, d in enumerate(g.directions):
        dst = ijk + d
        inside = ((dst >= 0) & (dst < shape)).all(axis=1)
        want = np.zeros(grid.n_nodes, dtype=bool)
        want[inside] = free[inside] & free[grid.flat(dst[inside])]
        np.testing.assert_array_equal(g.edge_ok[:, m], want)
    np.testing.assert_allclose(g.dir_len_m, np.linalg.norm(g.directions * grid.cell_m, axis=1))
    assert g.start_cost_m.tolist() == [0.0] and g.goal_cost_m.tolist() == [0.0]


@pytest.mark.parametrize("heuristic", ["auto", "euclid"])
def test_heapq_reference_is_optimal_on_the_certified_graph(tiny, heuristic):
    from acoplan.astar import astar_nodes
    from acoplan.planning import graph_for

    g = graph_for(tiny).get("grid26")
    n = g.n_nodes
    best = dijkstra(g.to_csgraph(), indices=n)[n + 1]
    _, ref_cost, _ = heapq_astar(g, heuristic=heuristic)
    _, cost, _ = astar_nodes(g, heuristic=heuristic)
    assert ref_cost == pytest.approx(best, rel=1e-9)
    assert cost == pytest.approx(ref_cost, rel=1e-9)


def test_length_check_raises():
    assert perf.check_close(1.0, 1.0 + 1e-12, 1e-9, "x") < 1e-9
    with pytest.raises(AssertionError, match="x"):
        perf.check_close(1.0, 1.1, 1e-9, "x")


def test_aco_reference_reproduces_the_kernel(tiny):
    rows = perf.aco_reference_check(tiny, n_ants=6, n_iterations=4)
    assert len(rows) == 8 and all(r["same_path"] for r in rows)
    assert any(r["finished"] > 0 for r in rows)


def test_aco_bench_rows(tiny):
    rows = perf.aco_bench(tiny, repeats=1, ref_iterations=1, ref_ants=4, config_over=dict(n_ants=6, n_iterations=6))
    assert [r["variant"] for r in rows] == ["aco-traditional", "aco-heuristic", "aco-heuristic-evaporation",
                                            "aco-proposed"]
    for r in rows:
        assert r["ref_same_path"] and r["ant_steps"] > 0 and r["ref_steps"] > 0
        assert r["rate"] > 0 and r["ref_rate"] > 0 and r["speedup_ref"] > 0


def test_slope():
    assert perf.slope([1, 10, 100], [3, 30, 300]) == pytest.approx(1.0)
    assert perf.slope([1, 10, 100], [5, 5, 5]) == pytest.approx(0.0)
    assert math.isnan(perf.slope([1, 10], [1, float("nan")]))


def test_workers_report_and_plot(tiny, astar_row, tmp_path):
    # the scaling workers' bodies, in-process on the tiny world
    cells = [perf.worker_scale_cell("tiny", c, aco_repeats=1, astar_repeats=1) for c in (200.0, 100.0)]
    ants = [perf.worker_scale_ants("tiny", 100.0, a, 3, repeats=1) for a in (4, 8)]
    for r in cells:
        assert r["nodes"] > 0 and r["astar"]["length_m"] > 0
        assert all(r[k]["peak_mb"] >= 0 for k in ("grid", "grid26", "layered", "astar", "aco"))
    nodes = [r["nodes"] for r in cells]
    fits = {k: dict(time_slope=perf.slope(nodes, [r[k]["s"] for r in cells]), mem_slope=float("nan"))
            for k in ("grid", "grid26", "layered", "astar", "aco")}
    fits["build"] = fits["grid"]
    fits["ants"] = dict(time_slope=1.0, mem_slope=float("nan"))
    build_s = [r["grid"]["s"] + r["grid26"]["s"] + r["layered"]["s"] for r in cells]
    data = dict(meta=dict(when="now", machine="m", python="3", numba="0", cpus=1, load_start="0", quick=True),
                astar=[astar_row], aco_check=perf.aco_reference_check(tiny, n_ants=3, n_iterations=2),
                scaling=dict(scenario="tiny", cells=cells, ants=ants, fits=fits, build_s=build_s,
                             build_mb=[1.0, 2.0]))
    md = perf.render(data)
    assert "## Goals" in md and "MCP_Geometric" in md and "Scaling" in md
    perf.plot(data, tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 0


def test_pipeline_and_refine_rows(tiny):
    row = perf.pipeline_bench("tiny", "astar", repeats=1)
    assert row["build_s"] > 0 and math.isfinite(row["length_m"])
    rows = perf.refine_bench(tiny, repeats=1, backends=("scp",))
    assert rows and rows[0]["backend"] == "scp" and "status" in rows[0]
