"""A* on a :class:`~acoplan.grid.SearchGraph`, compiled.

The start and the goal are virtual nodes N and N+1 joined to the grid by the
graph's certified link segments. Heuristics (both admissible and consistent,
so the first time the goal is popped its cost is optimal on the graph; tested
against scipy.sparse.csgraph):

* ``euclid``: the Euclidean distance to the goal; valid on any graph whose
  edge costs are Euclidean lengths (the layered graph, anisotropic cells).
* ``octile``: on the 26-grid with cubic cells, the 3D octile norm of
  goal - n (with |a| >= |b| >= |c| in cells: (a-b) + sqrt2 (b-c) + sqrt3 c),
  the exact obstacle-free grid distance. Every grid move costs exactly its
  octile norm, so h(n) - h(n') <= cost(n, n') (consistency); the last link to
  the goal is a straight segment that can be shorter than its octile norm, so
  the heuristic is lowered by kappa = max over goal links of
  (octile - Euclidean) of that link, which keeps it admissible and the sink
  edge consistent. It is much tighter than the Euclidean distance on a grid. Ties in f are broken towards
larger g (deeper nodes), which expands far fewer nodes on open terrain
without affecting optimality.

Data layout (chosen for speed; see benchmarks/perf.py):

* an *indexed* binary heap with decrease-key (``hpos[node]`` is the node's
  slot): every node is in the heap at most once, so a pop never meets a stale
  entry (lazy deletion popped ~4 entries per expanded node on the 26-grid);
  heap keys (f, g) live in the heap's own arrays, sifts move a hole instead of
  swapping;
* per-node state is allocated zeroed by numpy (calloc: large arrays get the
  operating system's lazily zeroed pages, so mostly only the pages of nodes
  the search touches are ever written; the kernel never sweeps all N nodes)
  and read through a state byte (bit 0: g known, bit 1: closed, bit 2:
  joined to the goal), so g needs no inf fill; node ids are int32 where
  they fit (13 bytes of state per node instead of 18);
* neighbour coordinates come from the expanded node's (i, j, k) plus the
  direction, not from divisions;
* the edge mask ``edge_ok[node, direction]`` is walked by offset arithmetic.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from .grid import SearchGraph, no_link_message
from .planning import PlanResult, PlanStatus, _no_path, register_planner

__all__ = ["astar_nodes"]


@njit(cache=True)
def _before(fa, ga, fb, gb):
    """Heap order: smaller f first, ties towards larger g."""
    return fa < fb or (fa == fb and ga > gb)


@njit(cache=True)
def _sift_up(hf, hg, hn, hpos, p, f, g, v):
    """Place (f, g, v) at slot p or above (p is a hole: the heap's end or v's old slot)."""
    while p > 0:
        q = (p - 1) >> 1
        if _before(f, g, hf[q], hg[q]):
            hf[p] = hf[q]
            hg[p] = hg[q]
            w = hn[q]
            hn[p] = w
            hpos[w] = p
            p = q
        else:
            break
    hf[p] = f
    hg[p] = g
    hn[p] = v
    hpos[v] = p


@njit(cache=True)
def _sift_down(hf, hg, hn, hpos, size, p, f, g, v):
    """Place (f, g, v) at hole p or below, in a heap of ``size`` entries."""
    while True:
        c = 2 * p + 1
        if c >= size:
            break
        r = c + 1
        if r < size and _before(hf[r], hg[r], hf[c], hg[c]):
            c = r
        if _before(hf[c], hg[c], f, g):
            hf[p] = hf[c]
            hg[p] = hg[c]
            w = hn[c]
            hn[p] = w
            hpos[w] = p
            p = c
        else:
            break
    hf[p] = f
    hg[p] = g
    hn[p] = v
    hpos[v] = p


@njit(cache=True)
def _decrease(hf, hg, hn, hpos, size, p, f, g, v):
    """Give v (at slot p) the key (f, g) with a smaller g.

    f then normally drops and v goes up; if rounding left f unchanged, the
    tie-break on g makes the key later and v goes down instead.
    """
    if _before(hf[p], hg[p], f, g):
        _sift_down(hf, hg, hn, hpos, size, p, f, g, v)
    else:
        _sift_up(hf, hg, hn, hpos, p, f, g, v)


@njit(cache=True)
def _octile(dx, dy, dz):
    a = abs(dx)
    b = abs(dy)
    c = abs(dz)
    if a < b:
        a, b = b, a
    if b < c:
        b, c = c, b
    if a < b:
        a, b = b, a
    return (a - b) + 1.4142135623730951 * (b - c) + 1.7320508075688772 * c


@njit(cache=True)
def _heuristic(dx, dy, dz, c0, octile, kappa):
    """h of a node at (dx, dy, dz) metres from the goal."""
    if octile:
        return max(0.0, c0 * _octile(dx / c0, dy / c0, dz / c0) - kappa)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _astar_kernel(edge_ok, offsets, directions, dir_len, shape, cell, start_nodes, start_cost, goal_nodes, goal_cost,
                  goal, weight, octile, kappa, gval, parent, state, src_axis, src_lo, src_hi):
    """A* from the virtual start to the virtual sink (node N).

    gval (N+1,) float64, parent (N+1,) int and state (N+1,) uint8 must come in
    zeroed; they are the per-node workspace (see the module docstring). With
    ``src_axis`` >= 0 only nodes whose index along that axis lies in
    [src_lo, src_hi] have outgoing edges (a layered query's planes).
    """
    n = edge_ok.shape[0]
    nm = edge_ok.shape[1]
    ny = shape[1]
    nz = shape[2]
    nyz = ny * nz
    sink = n
    # the heap: at most one entry per node; np.empty touches no page until used
    hpos = np.empty_like(parent)
    hn = np.empty_like(parent)
    hf = np.empty(n + 1)
    hg = np.empty(n + 1)
    size = np.int64(0)  # (not the literal 0: one compiled specialisation of the heap helpers)
    c0 = cell[0]
    c1 = cell[1]
    c2 = cell[2]
    gx = goal[0]
    gy = goal[1]
    gz = goal[2]
    di = directions[:, 0].copy()
    dj = directions[:, 1].copy()
    dk = directions[:, 2].copy()
    for t in range(goal_nodes.shape[0]):
        state[goal_nodes[t]] |= 4
    for t in range(start_nodes.shape[0]):
        s = start_nodes[t]
        g = start_cost[t]
        st = state[s]
        if (st & 1) and not (g < gval[s]):
            continue
        gval[s] = g
        parent[s] = -2  # reached from the start
        i = s // nyz
        j = (s // nz) % ny
        k = s % nz
        f = g + weight * _heuristic(i * c0 - gx, j * c1 - gy, k * c2 - gz, c0, octile, kappa)
        if st & 1:
            _decrease(hf, hg, hn, hpos, size, np.int64(hpos[s]), f, g, s)
        else:
            state[s] = st | 1
            size += 1
            _sift_up(hf, hg, hn, hpos, size - 1, f, g, s)
    expanded = 0
    found = False
    while size > 0:
        u = np.int64(hn[0])
        g = hg[0]
        size -= 1
        if size > 0:
            # the last entry goes down from the root's hole
            _sift_down(hf, hg, hn, hpos, size, np.int64(0), hf[size], hg[size], np.int64(hn[size]))
        if u == sink:
            found = True
            break
        su = state[u] | 2
        state[u] = su
        expanded += 1
        if su & 4:
            for t in range(goal_nodes.shape[0]):
                if goal_nodes[t] != u:
                    continue
                ng = g + goal_cost[t]
                ss = state[sink]
                if (ss & 1) == 0 or ng < gval[sink]:
                    gval[sink] = ng
                    parent[sink] = u
                    if ss & 1:
                        _decrease(hf, hg, hn, hpos, size, np.int64(hpos[sink]), ng, ng, sink)
                    else:
                        state[sink] = ss | 1
                        size += 1
                        _sift_up(hf, hg, hn, hpos, size - 1, ng, ng, sink)
        ui = u // nyz
        uj = (u // nz) % ny
        uk = u % nz
        if src_axis >= 0:
            c = ui if src_axis == 0 else (uj if src_axis == 1 else uk)
            if c < src_lo or c > src_hi:
                continue
        for m in range(nm):
            if not edge_ok[u, m]:
                continue
            v = u + offsets[m]
            sv = state[v]
            if sv & 2:
                continue
            ng = g + dir_len[m]
            if (sv & 1) and not (ng < gval[v]):
                continue
            gval[v] = ng
            parent[v] = u
            h = _heuristic((ui + di[m]) * c0 - gx, (uj + dj[m]) * c1 - gy, (uk + dk[m]) * c2 - gz, c0, octile, kappa)
            if sv & 1:
                _decrease(hf, hg, hn, hpos, size, np.int64(hpos[v]), ng + weight * h, ng, v)  # v's slot is the hole
            else:
                state[v] = sv | 1
                size += 1
                _sift_up(hf, hg, hn, hpos, size - 1, ng + weight * h, ng, v)
    if not found:
        return np.empty(0, dtype=np.int64), np.inf, expanded
    # walk back from the node that reached the sink
    count = 0
    u = parent[sink]
    while u >= 0:
        count += 1
        u = parent[u]
    nodes = np.empty(count, dtype=np.int64)
    u = parent[sink]
    for t in range(count - 1, -1, -1):
        nodes[t] = u
        u = parent[u]
    return nodes, gval[sink], expanded


def astar_nodes(graph, weight: float = 1.0, heuristic: str = "auto") -> tuple[np.ndarray, float, int]:
    """Shortest start->goal route on ``graph``.

    Returns (interior nodes, cost in metres, nodes expanded); cost is inf and
    nodes empty when the goal cannot be reached. ``weight`` > 1 gives weighted
    A* (fast, at most ``weight`` times the optimum); the default keeps it
    optimal. ``heuristic`` is "euclid", "octile" (26-grid with cubic cells
    only) or "auto" (octile where valid).
    """
    if weight < 1.0:
        raise ValueError(f"A* weight must be >= 1 (got {weight}); below 1 it is still optimal but slower")
    cell = np.asarray(graph.grid.cell_m, dtype=np.float64)
    octile_ok = graph.kind == "grid26" and bool(np.allclose(cell, cell[0]))
    if heuristic not in ("auto", "euclid", "octile"):
        raise ValueError(f"unknown heuristic {heuristic!r} (use 'auto', 'euclid' or 'octile')")
    if heuristic == "octile" and not octile_ok:
        raise ValueError("the octile heuristic needs the 26-grid with cubic cells")
    use_octile = octile_ok and heuristic != "euclid"
    kappa = 0.0
    if use_octile and len(graph.goal_nodes):
        link = graph.goal - graph.grid.positions(graph.goal_nodes)
        a = np.sort(np.abs(link) / cell[0], axis=1)[:, ::-1]
        octn = cell[0] * ((a[:, 0] - a[:, 1]) + np.sqrt(2) * (a[:, 1] - a[:, 2]) + np.sqrt(3) * a[:, 2])
        kappa = float(max(0.0, (octn - np.linalg.norm(link, axis=1)).max())) * (1 + 1e-12) + 1e-9
    n = int(graph.n_nodes)
    shape = np.asarray(graph.grid.shape, dtype=np.int64)
    # zeroed by calloc: untouched pages cost nothing (see the module docstring)
    idx = np.int32 if n + 2 < 2**31 else np.int64
    gval = np.zeros(n + 1, dtype=np.float64)
    parent = np.zeros(n + 1, dtype=idx)
    state = np.zeros(n + 1, dtype=np.uint8)
    edge_ok = graph.edge_ok if graph.edge_ok.flags.c_contiguous else np.ascontiguousarray(graph.edge_ok)
    src_axis, src_lo, src_hi = -1, 0, -1
    if graph.kind == "layered":
        # the planes from the start's to the one before the goal's have outgoing edges
        last = graph.layer0 + graph.sign * (graph.n_layers - 1)
        src_axis = int(graph.axis)
        src_lo, src_hi = sorted((int(graph.layer0), int(last - graph.sign)))
        if graph.n_layers <= 1:
            src_lo, src_hi = 0, -1
    return _astar_kernel(edge_ok, np.asarray(graph.offsets, dtype=np.int64),
                         np.ascontiguousarray(graph.directions, dtype=np.int64),
                         np.asarray(graph.dir_len_m, dtype=np.float64), shape, cell,
                         np.asarray(graph.start_nodes, dtype=np.int64),
                         np.asarray(graph.start_cost_m, dtype=np.float64),
                         np.asarray(graph.goal_nodes, dtype=np.int64), np.asarray(graph.goal_cost_m, dtype=np.float64),
                         np.asarray(graph.goal, dtype=np.float64), float(weight), bool(use_octile), float(kappa),
                         gval, parent, state, src_axis, src_lo, src_hi)


# ----------------------------------------------------------------------------- planners
def _astar_on(name: str, graph: SearchGraph, graph_time: float, seed) -> PlanResult:
    t = time.perf_counter()
    if graph.direct_ok:
        path = np.vstack([graph.start, graph.goal])
        return PlanResult(path, float(np.linalg.norm(graph.goal - graph.start)), PlanStatus.SUCCESS,
                          "the straight segment start->goal is free", name, time_s=time.perf_counter() - t,
                          graph_time_s=graph_time, seed=seed, info={"expanded": 0})
    if len(graph.start_nodes) == 0:
        return _no_path(name, no_link_message(graph, "start"),
                        graph_time_s=graph_time, seed=seed)
    if len(graph.goal_nodes) == 0:
        return _no_path(name, no_link_message(graph, "goal"),
                        graph_time_s=graph_time, seed=seed)
    nodes, cost, expanded = astar_nodes(graph)
    dt = time.perf_counter() - t
    if not np.isfinite(cost):
        return _no_path(name, f"the goal is unreachable on the {graph.kind} graph ({expanded} nodes expanded)",
                        time_s=dt, graph_time_s=graph_time, seed=seed, info={"expanded": int(expanded)})
    path = graph.path_from_nodes(nodes)
    return PlanResult(path, float(cost), PlanStatus.SUCCESS, f"optimal on the {graph.kind} graph", name, time_s=dt,
                      graph_time_s=graph_time, seed=seed, info={"expanded": int(expanded)})


@register_planner("astar", "A* on the 26-connected grid (the paper's baseline); optimal on that graph",
                  deterministic=True, graph="grid26", family="astar", paper_name="A* Algorithm",
                  benchmark="default")
def _astar(problem, seed=None):
    t = time.perf_counter()
    g = problem.get("grid26")
    return _astar_on("astar", g, time.perf_counter() - t, seed)


@register_planner("astar-layered", "A* on the ACO's layered graph: no ACO on that graph can be shorter",
                  deterministic=True, graph="layered", family="astar", benchmark="default",
                  label="A* on the ACO's layered graph (ours)")
def _astar_layered(problem, seed=None, k: int = 2):
    t = time.perf_counter()
    g = problem.get("layered", k=k)
    return _astar_on("astar-layered", g, time.perf_counter() - t, seed)
