"""A* on a :class:`~acoplan.grid.SearchGraph`, compiled.

The start and the goal are virtual nodes N and N+1 joined to the grid by the
graph's certified link segments. The heuristic is the Euclidean distance to
the goal: admissible and consistent on any graph whose edge costs are
Euclidean lengths, so the first time the goal is popped its cost is optimal on
the graph (tested against scipy.sparse.csgraph). Ties in f are broken towards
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


@njit(cache=True)
def _astar_kernel(edge_ok, offsets, dir_len, shape, cell, start_nodes, start_cost, goal_nodes, goal_cost,
                  goal, weight):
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
    for s in range(n):
        pass
    for t in range(start_nodes.shape[0]):
        s = start_nodes[t]
        i = s // (ny * nz)
        j = (s // nz) % ny
        k = s % nz
        h = math.sqrt((i * cell[0] - goal[0]) ** 2 + (j * cell[1] - goal[1]) ** 2 + (k * cell[2] - goal[2]) ** 2)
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
                h = math.sqrt((i * cell[0] - goal[0]) ** 2 + (j * cell[1] - goal[1]) ** 2
                              + (k * cell[2] - goal[2]) ** 2)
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


def astar_nodes(graph, weight: float = 1.0) -> tuple[np.ndarray, float, int]:
    """Shortest start->goal route on ``graph``.

    Returns (interior nodes, cost in metres, nodes expanded); cost is inf and
    nodes empty when the goal cannot be reached. ``weight`` > 1 gives weighted
    A* (fast, at most ``weight`` times the optimum); the default keeps it optimal.
    """
    if weight < 1.0:
        raise ValueError(f"A* weight must be >= 1 (got {weight}); below 1 it is still optimal but slower")
    shape = np.asarray(graph.grid.shape, dtype=np.int64)
    return _astar_kernel(graph.edge_ok, graph.offsets, graph.dir_len_m.astype(np.float64), shape,
                         np.asarray(graph.grid.cell_m, dtype=np.float64), graph.start_nodes.astype(np.int64),
                         graph.start_cost_m.astype(np.float64), graph.goal_nodes.astype(np.int64),
                         graph.goal_cost_m.astype(np.float64), np.asarray(graph.goal, dtype=np.float64),
                         float(weight))
