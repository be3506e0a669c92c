"""The paper's 3D grid and the two search graphs built on it.

Grid nodes sit at ``index * cell_m`` from the origin, ``floor(size/cell) + 1``
per axis (101 x 101 x 21 for the paper's world at 100 m). A node is
traversable (1) when its Euclidean clearance reaches the scenario's
``clearance_m``, otherwise 0. Edges are never assumed free because their ends
are: each is certified by :class:`acoplan.collision.ClearanceModel`.

Both graphs share the grid's flat node numbering ``(i * ny + j) * nz + k`` and
are stored the same way: a table of index offsets (directions) and a boolean
``edge_ok[node, direction]``. The planners walk them by index arithmetic, so
no adjacency list is ever built.

* **grid26** — the 26-connected grid (A*'s graph in the paper).
* **layered** — the ACO's graph: planes across the dominant axis of
  start->goal (the axis with the largest |goal - start| component), one plane
  per grid index from the start's plane to the goal's, and an ant advances one
  plane per step, towards the goal, to a node within +-k cells in each of the
  other two axes. It therefore serves any start and goal (goal west of start:
  the planes run towards -x; start and goal on the same x: the planes run
  along y).

Start and goal need not be grid nodes. They are joined to nearby nodes by
certified segments: for grid26 the 27 nodes around the nearest node, for the
layered graph the (2k+1)^2 window of the first (last) plane. A path is then
``[start, node, ..., node, goal]`` and begins and ends exactly there. When the
straight segment start->goal is itself free, it is the answer and no search
is needed.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .collision import ClearanceModel, scenario_model

__all__ = ["Grid", "GraphCore", "SearchGraph", "build_grid", "build_grid_nodes", "grid26_graph", "layered_graph",
           "grid26_core", "layered_core", "layering", "attach", "grid_shape", "no_link_message"]


@dataclass(frozen=True, eq=False)
class Grid:
    """Traversability of the grid nodes.

    Attributes
    ----------
    shape : (nx, ny, nz)
    cell_m : (3,) float array
    free : (nx, ny, nz) bool — the paper's 1 / 0
    value : (nx, ny, nz) float — certified lower bound of each node's clearance
        (exact near the terrain, where it decides traversability)
    model : the ClearanceModel used to certify edges
    """

    shape: tuple[int, int, int]
    cell_m: np.ndarray
    free: np.ndarray
    value: np.ndarray
    model: ClearanceModel = field(repr=False)

    @property
    def n_nodes(self) -> int:
        return int(np.prod(self.shape))

    def positions(self, flat_idx) -> np.ndarray:
        """Metres of flat node indices, shape (..., 3)."""
        nx, ny, nz = self.shape
        idx = np.asarray(flat_idx)
        i, rem = np.divmod(idx, ny * nz)
        j, k = np.divmod(rem, nz)
        return np.stack([i, j, k], axis=-1) * self.cell_m

    def flat(self, ijk) -> np.ndarray:
        ijk = np.asarray(ijk)
        nx, ny, nz = self.shape
        return (ijk[..., 0] * ny + ijk[..., 1]) * nz + ijk[..., 2]

    def nearest_index(self, point) -> np.ndarray:
        ijk = np.rint(np.asarray(point, dtype=float) / self.cell_m).astype(np.int64)
        return np.clip(ijk, 0, np.array(self.shape) - 1)


def grid_shape(size_m, cell_m) -> tuple[int, int, int]:
    """Nodes per axis: ``floor(size / cell) + 1``."""
    return tuple(int(math.floor(s / c + 1e-9)) + 1 for s, c in zip(size_m, cell_m))


def build_grid_nodes(model: ClearanceModel, size_m, cell_m) -> Grid:
    """Mark every node of the grid over the world box traversable or not."""
    cell = np.asarray(cell_m, dtype=float)
    shape = grid_shape(size_m, cell)
    nx, ny, nz = shape
    xs = np.arange(nx) * cell[0]
    ys = np.arange(ny) * cell[1]
    zs = np.arange(nz) * cell[2]
    h = model.terrain.height_grid(xs, ys)
    gap = zs[None, None, :] - h[:, :, None]
    # The cheap certified bound first, with the column's local slope; the exact
    # clearance only in the thin band near the surface where the bound is not
    # enough to certify the node and its edges.
    value = model.column_lower_bounds(xs, ys, gap)
    # enough for an edge of up to 3 cells (the layered graph, k = 2) to be
    # certified from its two ends at once
    need = model.clearance_m + 0.5 * float(np.linalg.norm(cell)) * math.sqrt(3.0)
    band = (value < need) & (gap > 0)
    if band.any():
        bi = np.flatnonzero(band.ravel())
        pts = np.stack(np.unravel_index(bi, shape), axis=-1) * cell
        vals = model.values(pts, need=need)
        flat_val = value.ravel()
        flat_val[bi] = np.maximum(flat_val[bi], vals)
        value = flat_val.reshape(shape)
    free = value >= model.clearance_m
    if model.max_agl_m is not None:
        free &= gap <= model.max_agl_m  # above the ceiling: not traversable
    return Grid(shape=shape, cell_m=cell, free=free, value=value, model=model)


def build_grid(scenario, model: ClearanceModel | None = None) -> Grid:
    """Mark every node of the scenario's grid traversable or not (the world's grid, cached)."""
    if model is not None:
        return build_grid_nodes(model, scenario.world.size_m, scenario.cell)
    from .world import world_for

    return world_for(scenario).grid


@dataclass(frozen=True, eq=False)
class SearchGraph:
    """A graph over grid nodes, walked by index arithmetic.

    Attributes
    ----------
    kind : "grid26" or "layered"
    grid : the Grid
    directions : (M, 3) int — index offsets of the edges
    offsets : (M,) int — the same offsets in flat indices
    dir_len_m : (M,) float — edge lengths
    edge_ok : (N, M) bool — node n has a free edge along direction m
    start, goal : (3,) float
    start_nodes, start_cost_m : nodes joined to the start, and segment lengths
    goal_nodes, goal_cost_m : nodes joined to the goal, and segment lengths
    direct_ok : bool — the straight segment start->goal is free
    axis, sign, layer0, n_layers : layered graphs only: the dominant axis, the
        direction of travel along it (+1/-1), the start plane's index and the
        number of planes (axis = -1 for grid26)
    k_window : lateral window of the layered graph (0 for grid26)
    """

    kind: Literal["grid26", "layered"]
    grid: Grid
    directions: np.ndarray
    offsets: np.ndarray
    dir_len_m: np.ndarray
    edge_ok: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    start_nodes: np.ndarray
    start_cost_m: np.ndarray
    goal_nodes: np.ndarray
    goal_cost_m: np.ndarray
    direct_ok: bool
    axis: int = -1
    sign: int = 1
    layer0: int = 0
    n_layers: int = 0
    k_window: int = 0

    @property
    def n_nodes(self) -> int:
        return self.grid.n_nodes

    def layer_of(self, flat_idx) -> np.ndarray:
        """Layer number g (0 at the start plane) of flat node indices (layered graphs)."""
        if self.kind != "layered":
            raise ValueError("layer_of is defined for layered graphs only")
        ijk = np.stack(np.unravel_index(np.asarray(flat_idx), self.grid.shape), axis=-1)
        return (ijk[..., self.axis] - self.layer0) * self.sign

    def path_from_nodes(self, nodes) -> np.ndarray:
        """[start, positions of nodes..., goal]."""
        return np.vstack([self.start[None], self.grid.positions(np.asarray(nodes, dtype=np.int64)).reshape(-1, 3),
                          self.goal[None]])

    def neighbours(self, node: int) -> tuple[np.ndarray, np.ndarray]:
        """Free successors of a node and the edge lengths (for tests and tools, not the hot path)."""
        m = np.flatnonzero(self.edge_ok[node])
        return node + self.offsets[m], self.dir_len_m[m]

    def to_csgraph(self):
        """The graph as a scipy.sparse CSR matrix with the start as node N and the goal as N+1."""
        from scipy.sparse import csr_matrix

        n = self.n_nodes
        rows, cols = np.nonzero(self.edge_ok)
        dst = rows + self.offsets[cols]
        w = self.dir_len_m[cols]
        r = [rows, np.full(len(self.start_nodes), n), self.goal_nodes]
        c = [dst, self.start_nodes, np.full(len(self.goal_nodes), n + 1)]
        ww = [w, self.start_cost_m, self.goal_cost_m]
        if self.direct_ok:
            r.append(np.array([n]))
            c.append(np.array([n + 1]))
            ww.append(np.array([float(np.linalg.norm(self.goal - self.start))]))
        return csr_matrix((np.concatenate(ww), (np.concatenate(r), np.concatenate(c))), shape=(n + 2, n + 2))


# unsure edges certified per call of segments_free: enough for the threads to share out evenly, few enough
# that the endpoint arrays stay small next to the graph (memory must not grow with the batching)
_CERTIFY_BATCH = 1 << 18
_PENDING_MAX = 8  # directions waiting for their batch at most


def _classify(grid: Grid, off, length: float, col: np.ndarray) -> np.ndarray:
    """Edges along ``off`` settled by their ends' values written into ``col`` (an (nx, ny, nz) view of
    an edge_ok column); returns the flat source indices of the edges between free ends left unsure
    (:func:`acoplan.collision._classify_edges`, on slabs of the first axis in threads)."""
    from .collision import _classify_edges, kernel_threads, thread_map

    model = grid.model
    shape = grid.shape
    o = [int(v) for v in off]
    i_lo, i_hi = max(0, -o[0]), shape[0] - max(0, o[0])
    n_slabs = max(1, min(2 * kernel_threads(), i_hi - i_lo))
    cuts = np.linspace(i_lo, i_hi, n_slabs + 1).astype(np.int64)
    per_i = shape[1] * shape[2]
    margin = model.clearance_m + model.resolution_m

    def run(s):
        a, b = int(cuts[s]), int(cuts[s + 1])
        buf = np.empty(max(0, (b - a) * per_i), dtype=np.int64)
        k = _classify_edges(grid.free, grid.value, o[0], o[1], o[2], length, model.clearance_m, margin, a, b,
                            col, buf)
        return buf[:k]

    parts = thread_map(run, range(n_slabs))
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _edge_mask(grid: Grid, directions: np.ndarray, known: dict | None = None) -> np.ndarray:
    """edge_ok (N, M) for the given directions, every edge certified.

    An edge is one segment whichever way it is walked, so a direction whose
    opposite was certified (here or in ``known``: offset tuple -> (nx, ny, nz)
    bool mask of the source nodes, from another graph of the same grid) is
    taken from it; the verdicts are those of certifying it again (the check is
    symmetric in its two ends). The edges their ends' values leave unsure go to
    the certified check in batches of several directions (the threads share out
    the work better than one direction at a time), each batch at most
    :data:`_CERTIFY_BATCH` edges."""
    shape = tuple(int(v) for v in grid.shape)
    n = grid.n_nodes
    m = len(directions)
    edge_ok = np.zeros((n, m), dtype=bool)
    val = grid.value.ravel()
    offsets = _offsets(grid, directions)
    cell = grid.cell_m
    model = grid.model
    done: dict = dict(known or {})
    pending: list = []  # (column, offset, source slices, unsure flat source indices) for the certified check
    n_pending = 0
    mirrored = []  # (column, offset of the certified one, src, dst or None for the same offset)

    def column(d):  # edge_ok[:, d] as a (nx, ny, nz) view
        return edge_ok[:, d].reshape(shape)

    def flush():
        nonlocal pending, n_pending
        parts = [p for p in pending if len(p[3])]
        if parts:
            a_all, b_all, va_all, vb_all = [], [], [], []
            for d, off, _, idx in parts:
                ijk = np.stack(np.unravel_index(idx, shape), axis=-1)
                a_all.append(ijk * cell)
                b_all.append((ijk + off) * cell)
                va_all.append(val[idx])
                vb_all.append(val[idx + offsets[d]])
            res = model.segments_free(np.concatenate(a_all), np.concatenate(b_all), np.concatenate(va_all),
                                      np.concatenate(vb_all), exact_ends=True)
            at = 0
            for d, _, _, idx in parts:
                edge_ok[idx, d] = res[at:at + len(idx)]
                at += len(idx)
        for d, off, src, idx in pending:
            col = column(d)
            if model.max_agl_m is not None:
                checked = np.zeros(n, dtype=bool)
                checked[idx] = True
                col[src] = _under_ceiling(grid, src, off, col[src].copy(), checked.reshape(shape)[src])
            done[tuple(int(v) for v in off)] = col
        pending, n_pending = [], 0

    for d, off in enumerate(directions):
        key = tuple(int(v) for v in off)
        # slices of source and destination nodes for this offset
        src = tuple(slice(max(0, -o), s_ - max(0, o)) for o, s_ in zip(off, shape))
        dst = tuple(slice(max(0, o), s_ - max(0, -o)) for o, s_ in zip(off, shape))
        mirror = tuple(-v for v in key)
        planned = {tuple(int(v) for v in p[1]) for p in pending}
        if any(abs(o) >= n_ax for o, n_ax in zip(key, shape)):
            continue  # a step longer than the grid: no such edge (the column stays False)
        if key in done or key in planned:
            mirrored.append((d, key, None, None))
        elif mirror in done or mirror in planned:
            mirrored.append((d, mirror, src, dst))
        else:
            # the Lipschitz bound from the two ends settles most edges at once; the two ends'
            # balls many more: where they show the whole edge `resolution` clearer than
            # required, the certified check is sure to accept it (see collision._certify_kernel)
            idx = _classify(grid, off, float(np.linalg.norm(off * cell)), column(d))
            pending.append((d, off, src, idx))
            n_pending += len(idx)
            if n_pending >= _CERTIFY_BATCH or len(pending) >= _PENDING_MAX:
                flush()
    flush()
    for d, key, src, dst in mirrored:
        col = column(d)
        if src is None:
            col[...] = done[key]
        else:
            col[src] = done[key][dst]
    return edge_ok


def _under_ceiling(grid: Grid, src, off, sure: np.ndarray, checked: np.ndarray) -> np.ndarray:
    """``sure`` without the edges that rise above the ceiling between their two (free) ends.

    Edges in ``checked`` went through segments_free, which certified the ceiling already.
    The rest: an edge whose ends are low enough under the ceiling for the slope bound
    over the whole raster is settled at once (module docstring of acoplan.collision),
    the others are certified one by one."""
    model = grid.model
    todo = sure & ~checked
    if not todo.any():
        return sure
    cell = grid.cell_m
    lxy = float(np.hypot(off[0] * cell[0], off[1] * cell[1]))
    dz = abs(off[2] * cell[2])
    loc = np.nonzero(todo)
    ijk = np.stack(loc, axis=-1) + np.array([s.start for s in src])
    a = ijk * cell
    b = (ijk + off) * cell
    h = model.terrain.heights_at(np.concatenate([a[:, :2], b[:, :2]]))
    margin = h + model.max_agl_m - np.concatenate([a[:, 2], b[:, 2]])
    m_a, m_b = margin[:len(a)], margin[len(a):]
    g = float(model._prm[3])  # the slope bound over the whole raster
    ok = 0.5 * (m_a + m_b - g * lxy - dz) >= 0.0
    if not ok.all():
        rest = np.flatnonzero(~ok)
        ok[rest] = model.segments_under_ceiling(a[rest], b[rest])
    out = sure.copy()
    out[loc] = ok
    return out


def core_columns(core: "GraphCore") -> dict:
    """A core's certified directions as {offset tuple: (nx, ny, nz) mask view} for :func:`_edge_mask`."""
    shape = core.grid.shape
    return {tuple(int(v) for v in off): core.edge_ok[:, j].reshape(shape) for j, off in enumerate(core.directions)}


def _links(grid: Grid, point: np.ndarray, candidates: np.ndarray, to_point: bool):
    """Certified segments between a point and candidate flat nodes."""
    candidates = candidates[grid.free.ravel()[candidates]]
    if len(candidates) == 0:
        return candidates.astype(np.int64), np.zeros(0)
    pos = grid.positions(candidates)
    pts = np.broadcast_to(point, pos.shape)
    ok = grid.model.segments_free(pos, pts) if to_point else grid.model.segments_free(pts, pos)
    nodes = candidates[ok].astype(np.int64)
    return nodes, np.linalg.norm(grid.positions(nodes) - point, axis=-1)


def _window(grid: Grid, center: np.ndarray, half: np.ndarray) -> np.ndarray:
    lo = np.maximum(center - half, 0)
    hi = np.minimum(center + half, np.array(grid.shape) - 1)
    axes = [np.arange(lo[i], hi[i] + 1) for i in range(3)]
    ijk = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid.flat(ijk).astype(np.int64)


def _offsets(grid: Grid, directions: np.ndarray) -> np.ndarray:
    nx, ny, nz = grid.shape
    return ((directions[:, 0] * ny + directions[:, 1]) * nz + directions[:, 2]).astype(np.int64)


@dataclass(frozen=True, eq=False)
class GraphCore:
    """The query-independent part of a search graph: directions and the certified edge mask.

    Built once per world (and, for the layered graph, per layering axis, travel
    direction and window k); a query attaches its start and goal to it
    (:func:`attach`) without copying the mask.
    """

    kind: Literal["grid26", "layered"]
    grid: Grid
    directions: np.ndarray
    offsets: np.ndarray
    dir_len_m: np.ndarray
    edge_ok: np.ndarray
    axis: int = -1
    sign: int = 1
    k_window: int = 0


def grid26_core(grid: Grid, known: dict | None = None) -> GraphCore:
    """The 26-connected grid: every certified edge between free neighbours (``known``: see
    :func:`_edge_mask`)."""
    dirs = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)], dtype=np.int64)
    return GraphCore("grid26", grid, dirs, _offsets(grid, dirs), np.linalg.norm(dirs * grid.cell_m, axis=1),
                     _edge_mask(grid, dirs, known))


def layered_core(grid: Grid, axis: int, sign: int, k: int = 2, known: dict | None = None) -> GraphCore:
    """The ACO's layered graph across ``axis``, travelling towards ``sign`` (+1/-1), window +-k.

    Every plane but the last in the travel direction has its edges (a query
    uses the planes from its start's to its goal's)."""
    if k < 1:
        raise ValueError(f"layered graph window k must be >= 1, got {k}")
    others = [a for a in range(3) if a != axis]
    dirs = []
    for u, v in itertools.product(range(-k, k + 1), repeat=2):
        d = [0, 0, 0]
        d[axis] = sign
        d[others[0]] = u
        d[others[1]] = v
        dirs.append(d)
    dirs = np.array(dirs, dtype=np.int64)
    return GraphCore("layered", grid, dirs, _offsets(grid, dirs), np.linalg.norm(dirs * grid.cell_m, axis=1),
                     _edge_mask(grid, dirs, known), axis=int(axis), sign=int(sign), k_window=int(k))


def layering(grid: Grid, start, goal, axis: int | None = None) -> tuple[int, int]:
    """(axis, sign) of the layered graph for a query: the dominant axis of start -> goal by default."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    delta = (goal - start) / grid.cell_m
    axis = int(np.argmax(np.abs(delta))) if axis is None else int(axis)
    if axis not in (0, 1, 2):
        raise ValueError(f"layering axis must be 0, 1 or 2, got {axis}")
    s_idx = grid.nearest_index(start)
    g_idx = grid.nearest_index(goal)
    return axis, (1 if g_idx[axis] >= s_idx[axis] else -1)


def attach(core: GraphCore, start, goal) -> SearchGraph:
    """The search graph of one query: ``core`` with ``start`` and ``goal`` joined by certified links."""
    grid = core.grid
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    s_idx = grid.nearest_index(start)
    g_idx = grid.nearest_index(goal)
    extra = {}
    if core.kind == "grid26":
        half = np.ones(3, dtype=np.int64)
    else:
        axis, sign = core.axis, core.sign
        if (1 if g_idx[axis] >= s_idx[axis] else -1) != sign:
            raise ValueError(f"this layered core travels towards {'+' if sign > 0 else '-'}{'xyz'[axis]}; "
                             "the query's goal lies the other way")
        half = np.full(3, core.k_window, dtype=np.int64)
        half[axis] = 0
        layer0 = int(s_idx[axis])
        extra = dict(axis=axis, sign=sign, layer0=layer0, n_layers=abs(int(g_idx[axis]) - layer0) + 1,
                     k_window=core.k_window)
    s_nodes, s_cost = _links(grid, start, _window(grid, s_idx, half), to_point=False)
    g_nodes, g_cost = _links(grid, goal, _window(grid, g_idx, half), to_point=True)
    direct = bool(grid.model.segments_free(start, goal)[0])
    return SearchGraph(core.kind, grid, core.directions, core.offsets, core.dir_len_m, core.edge_ok, start, goal,
                       s_nodes, s_cost, g_nodes, g_cost, direct, **extra)


def no_link_message(graph: SearchGraph, end: str) -> str:
    """Why no grid node is joined to the start or the goal (``end``), with a hint when the point
    itself keeps the clearance by less than the bisection's resolution (a segment leaving it can
    then be certified only where the clearance grows along it: straight up, mostly)."""
    point = graph.start if end == "start" else graph.goal
    msg = ("no free grid node can be reached from the start by a free segment" if end == "start" else
           "no free grid node reaches the goal by a free segment")
    model = graph.grid.model
    c = model.clearance_m
    d = float(model.values(point[None], need=c + 2.0 * model.resolution_m)[0])
    if d < c + 2.0 * model.resolution_m:
        msg += (f" (the {end} is {d:.3f} m from the terrain, within {2.0 * model.resolution_m:g} m of the "
                f"clearance of {c:g} m: a segment leaving it is certified only where the clearance grows "
                f"along it; move the {end} a little farther from the terrain)")
    return msg


def grid26_graph(scenario, grid: Grid | None = None) -> SearchGraph:
    """The 26-connected grid graph of a scenario (from the world's cache unless ``grid`` is given)."""
    if grid is None:
        from .world import world_for

        return world_for(scenario).graph("grid26", scenario.start, scenario.goal)
    return attach(grid26_core(grid), scenario.start, scenario.goal)


def layered_graph(scenario, k: int = 2, grid: Grid | None = None, axis: int | None = None) -> SearchGraph:
    """The ACO's layered graph: one plane per grid index along the dominant axis.

    Parameters
    ----------
    k : int
        Lateral window: from plane g an ant moves to plane g+1 at most k cells
        away in each of the two other axes ((2k+1)^2 candidates).
    axis : int, optional
        Force the layering axis (0, 1, 2); default the dominant axis of start->goal.
    """
    if k < 1:
        raise ValueError(f"layered graph window k must be >= 1, got {k}")
    if grid is None:
        from .world import world_for

        return world_for(scenario).graph("layered", scenario.start, scenario.goal, k=k, axis=axis)
    ax, sign = layering(grid, scenario.start, scenario.goal, axis)
    return attach(layered_core(grid, ax, sign, k), scenario.start, scenario.goal)
