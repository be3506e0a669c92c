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

Data layout: flat node numbering, a binary heap in preallocated arrays with
lazy deletion (stale entries are skipped when popped), and the edge mask
``edge_ok[node, direction]`` walked by offset arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["astar_nodes"]


@njit(cache=True, inline="always")
def _less(fa, ga, fb, gb):
    return fa < fb or (fa == fb and ga > gb)


@njit(cache=True)
def _push(hf, hg, hn, size, f, g, n):
    i = size
    hf[i] = f
    hg[i] = g
    hn[i] = n
    while i > 0:
        p = (i - 1) >> 1
        if _less(hf[i], hg[i], hf[p], hg[p]):
            hf[i], hf[p] = hf[p], hf[i]
            hg[i], hg[p] = hg[p], hg[i]
            hn[i], hn[p] = hn[p], hn[i]
            i = p
        else:
            break
    return size + 1


@njit(cache=True)
def _pop(hf, hg, hn, size):
    f = hf[0]
    g = hg[0]
    n = hn[0]
    size -= 1
    hf[0] = hf[size]
    hg[0] = hg[size]
    hn[0] = hn[size]
    i = 0
    while True:
        l = 2 * i + 1
        if l >= size:
            break
        c = l
        r = l + 1
        if r < size and _less(hf[r], hg[r], hf[l], hg[l]):
            c = r
        if _less(hf[c], hg[c], hf[i], hg[i]):
            hf[i], hf[c] = hf[c], hf[i]
            hg[i], hg[c] = hg[c], hg[i]
            hn[i], hn[c] = hn[c], hn[i]
            i = c
        else:
            break
    return f, g, n, size


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def _heuristic(i, j, k, cell, goal, octile, kappa):
    dx = i * cell[0] - goal[0]
    dy = j * cell[1] - goal[1]
    dz = k * cell[2] - goal[2]
    if octile:
        return max(0.0, cell[0] * _octile(dx / cell[0], dy / cell[0], dz / cell[0]) - kappa)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _astar_kernel(edge_ok, offsets, dir_len, shape, cell, start_nodes, start_cost, goal_nodes, goal_cost,
                  goal, weight, octile, kappa):
    n = edge_ok.shape[0]
    nm = edge_ok.shape[1]
    ny = shape[1]
    nz = shape[2]
    sink = n
    gval = np.full(n + 1, np.inf)
    parent = np.full(n + 1, -1, dtype=np.int64)
    closed = np.zeros(n + 1, dtype=np.bool_)
    to_goal = np.full(n, np.inf)
    for t in range(goal_nodes.shape[0]):
        to_goal[goal_nodes[t]] = goal_cost[t]
    cap = 1024
    hf = np.empty(cap)
    hg = np.empty(cap)
    hn = np.empty(cap, dtype=np.int64)
    size = 0
    for t in range(start_nodes.shape[0]):
        s = start_nodes[t]
        if start_cost[t] < gval[s]:
            gval[s] = start_cost[t]
            parent[s] = -2  # reached from the start
    for t in range(start_nodes.shape[0]):
        s = start_nodes[t]
        i = s // (ny * nz)
        j = (s // nz) % ny
        k = s % nz
        h = _heuristic(i, j, k, cell, goal, octile, kappa)
        if size >= cap:
            cap *= 2
            hf = np.concatenate((hf, np.empty(cap - hf.shape[0])))
            hg = np.concatenate((hg, np.empty(cap - hg.shape[0])))
            hn = np.concatenate((hn, np.empty(cap - hn.shape[0], dtype=np.int64)))
        size = _push(hf, hg, hn, size, gval[s] + weight * h, gval[s], s)
    expanded = 0
    while size > 0:
        f, g, u, size = _pop(hf, hg, hn, size)
        if closed[u] or g > gval[u]:
            continue
        closed[u] = True
        if u == sink:
            break
        expanded += 1
        if to_goal[u] < np.inf:
            ng = g + to_goal[u]
            if ng < gval[sink]:
                gval[sink] = ng
                parent[sink] = u
                if size + 1 >= cap:
                    cap *= 2
                    hf = np.concatenate((hf, np.empty(cap - hf.shape[0])))
                    hg = np.concatenate((hg, np.empty(cap - hg.shape[0])))
                    hn = np.concatenate((hn, np.empty(cap - hn.shape[0], dtype=np.int64)))
                size = _push(hf, hg, hn, size, ng, ng, sink)
        for m in range(nm):
            if not edge_ok[u, m]:
                continue
            v = u + offsets[m]
            if closed[v]:
                continue
            ng = g + dir_len[m]
            if ng < gval[v]:
                gval[v] = ng
                parent[v] = u
                i = v // (ny * nz)
                j = (v // nz) % ny
                k = v % nz
                h = _heuristic(i, j, k, cell, goal, octile, kappa)
                if size + 1 >= cap:
                    cap *= 2
                    hf = np.concatenate((hf, np.empty(cap - hf.shape[0])))
                    hg = np.concatenate((hg, np.empty(cap - hg.shape[0])))
                    hn = np.concatenate((hn, np.empty(cap - hn.shape[0], dtype=np.int64)))
                size = _push(hf, hg, hn, size, ng + weight * h, ng, v)
    if not closed[sink]:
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
    shape = np.asarray(graph.grid.shape, dtype=np.int64)
    return _astar_kernel(graph.edge_ok, graph.offsets, graph.dir_len_m.astype(np.float64), shape,
                         np.asarray(graph.grid.cell_m, dtype=np.float64), graph.start_nodes.astype(np.int64),
                         graph.start_cost_m.astype(np.float64), graph.goal_nodes.astype(np.int64),
                         graph.goal_cost_m.astype(np.float64), np.asarray(graph.goal, dtype=np.float64),
                         float(weight), use_octile, kappa)
