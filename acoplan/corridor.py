"""A corridor of certified free boxes around any seed path (plain numpy; the GCS backend's regions).

A box ``[x0, x1] x [y0, y1] x [z0, z1]`` is *certified free* when

* ``z0 >= hi + sqrt(c^2 - d^2) + margin`` for every cell of the bound grid at
  horizontal distance ``d < c`` (the clearance) from the footprint, ``hi`` a
  rigorous upper bound of the terrain on the cell: a surface point over that
  cell is at least ``sqrt(d^2 + (z0 - hi)^2) >= c`` from every point of the box
  (all at ``z >= z0``), and surface points farther than ``c`` horizontally are
  far anyway (:meth:`BoxCertifier.floor`; this implies the square-dilation
  test ``z0 >= max h over the footprint dilated by c + c``, and is lower on
  slopes);
* with a ceiling (``vehicle.max_agl_m``), ``z1 <= L + max_agl_m - margin``
  with ``L`` a rigorous lower bound of the height over the footprint
  (``z - h(x, y) <= max_agl_m`` everywhere in the box);
* the box lies in the world.

The bounds come from a :class:`acoplan.terrain.bounds.BoundGrid` (rigorous
per-cell bounds: the peaks' separable Gaussian bounds on cells of at most 10
m, or the raster's Bernstein bounds on its spline sub-boxes), never from
samples. A footprint is rounded outwards to whole cells.

Construction
    1. The seed is cleaned (start and goal added), resampled every
       ``spacing_m`` and *lifted*: each point rises to the certified floor of
       a small square around it (plus ``pad_m``) where it is below it, and
       drops under the ceiling where there is one, so a seed through the
       terrain (the straight line) gets a corridor too.
    2. From the first lifted point not yet covered, the initial box is the
       bounding box (padded by ``pad_m``) of the longest run of following
       points whose box is still certified.
    3. It grows greedily face by face, in rounds: each of the four side faces
       moves out by at most ``step_m`` per round, as far as the certificate
       allows (the exact largest extent on the bound grid: the column maxima
       of the cells beyond the face, a bisection over the grid's cells done
       in one pass), then the bottom drops to the floor of the final footprint
       and the top rises to the ceiling (or the world's top). Rounds repeat
       until no face moves.
    4. The box covers the run of lifted points from its start to the first
       point outside it; the next box starts at the last covered point, so
       consecutive boxes overlap in a full-dimensional box around it.

Sloped regions (``shape="sloped"``)
    A box cut by a floor plane ``z >= a x + b y + d`` (and, under a ceiling,
    ``z <= a x + b y + e``), the slope fitted to the terrain of the initial
    run: certified when every cell at horizontal distance ``dist < c`` from the
    footprint lies at least ``depth_needed(dist) + margin`` below the plane
    (``c sqrt(1 + a^2 + b^2)``, the distance to the whole half-space, over and
    near the footprint; less farther out, where the region's points are also
    that far sideways: :meth:`BoxCertifier.depth_needed`) and every footprint
    cell keeps the ceiling plane within ``max_agl_m - margin`` of its lowest
    point (:meth:`BoxCertifier.plane_floor`, :meth:`BoxCertifier.plane_ceiling`).
    "Below the plane" is bounded per cell by a rigorous bound of
    ``h - (a x + b y)`` (:meth:`BoundGrid.plane_excess`: first order, from
    tables of rigorous slope bounds, so a cell on a flank parallel to the plane
    no longer pays the slope times its width); grown face by face the same way.
    ``Corridor.halfspaces(i)`` gives the region as ``A p <= b``. ``widen_m``
    pads the initial footprints more than ``pad_m`` (halving back to it where
    the region would not hold the run): wider regions, so a GCS curve can leave
    the seed's ground track (the GCS backend's first passes).

:func:`corridor` returns a frozen :class:`Corridor`; :func:`free_space_boxes`
covers the whole world with boxes grown the same way from a grid of seed
points (the seed-free GCS reference).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .terrain.bounds import BoundGrid, bound_grid

__all__ = ["Corridor", "BoxCertifier", "corridor", "free_space_boxes", "box_overlaps"]


@dataclass(frozen=True, eq=False)
class Corridor:
    """A chain of overlapping certified free boxes covering a (lifted) seed path.

    Attributes
    ----------
    lo, hi : (n, 3) box corners (metres)
    seed_m : (K, 3) the lifted, resampled seed the boxes cover (starts at the start, ends at the goal)
    covers : (n, 2) int, the run ``seed_m[a..b]`` box i covers (consecutive runs share an endpoint)
    overlap_lo, overlap_hi : (n - 1, 3) the intersection of box i and box i + 1 (full-dimensional)
    clearance_m, margin_m, max_agl_m : what the boxes are certified for
    info : timings and counts
    """

    lo: np.ndarray
    hi: np.ndarray
    seed_m: np.ndarray
    covers: np.ndarray
    overlap_lo: np.ndarray
    overlap_hi: np.ndarray
    clearance_m: float
    margin_m: float
    max_agl_m: float | None
    info: dict = field(default_factory=dict)
    #: (n, 3) [a, b, d]: region i also has z >= a x + b y + d (None: plain boxes)
    floor_planes: np.ndarray | None = None
    #: (n, 3) [a, b, e]: region i also has z <= a x + b y + e (None: no sloped ceiling)
    ceil_planes: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.lo)

    @property
    def n_boxes(self) -> int:
        return len(self.lo)

    def halfspaces(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(A, b): region i is {p : A p <= b} (the box, and its sloped floor / ceiling if any)."""
        A = [np.eye(3), -np.eye(3)]
        b = [self.hi[i], -self.lo[i]]
        if self.floor_planes is not None:
            a_, b_, d_ = self.floor_planes[i]
            A.append(np.array([[a_, b_, -1.0]]))
            b.append(np.array([-d_]))
        if self.ceil_planes is not None and np.isfinite(self.ceil_planes[i, 2]):
            a_, b_, e_ = self.ceil_planes[i]
            A.append(np.array([[-a_, -b_, 1.0]]))
            b.append(np.array([e_]))
        return np.vstack(A), np.concatenate(b)

    def contains(self, points, tol_m: float = 1e-6) -> np.ndarray:
        """Per point: does some region contain it (to ``tol_m``)?"""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        out = np.zeros(len(p), dtype=bool)
        for i in range(len(self.lo)):
            A, b = self.halfspaces(i)
            out |= np.all(p @ A.T <= b + tol_m, axis=1)
        return out

    def volumes_m3(self) -> np.ndarray:
        return np.prod(self.hi - self.lo, axis=1)


#: bound grids by (terrain key, extent, cell): a raster's takes a second or two to build
_GRIDS: dict = {}


#: the least clearance a box is certified for (a requested 0 is certified as this)
MIN_CLEARANCE_M = 1e-6


class BoxCertifier:
    """Certifies and grows axis-aligned boxes over one scenario's terrain (see the module docstring)."""

    def __init__(self, scenario, margin_m: float = 2.0, cell_m: float | None = None, grid: BoundGrid | None = None,
                 clearance_m: float | None = None):
        self.size = np.asarray(scenario.size, dtype=float)
        # the rules below consider the terrain cells closer than c: with c = 0 none, and the whole world, the
        # terrain included, was certified (an outside sweep); a micrometre keeps the cells under the box
        self.c = max(float(scenario.clearance_m if clearance_m is None else clearance_m), MIN_CLEARANCE_M)
        self.margin = float(margin_m)
        agl = getattr(scenario.vehicle, "max_agl_m", None)
        self.agl = None if agl is None else float(agl)
        terrain = scenario.terrain
        t0 = time.perf_counter()
        pad = self.c + 1.0
        if grid is None:
            key = (terrain.key, float(-pad), float(self.size[0] + pad), float(self.size[1] + pad), cell_m)
            grid = _GRIDS.get(key)
            if grid is None:
                grid = bound_grid(terrain, -pad, self.size[0] + pad, -pad, self.size[1] + pad, cell_m)
                if len(_GRIDS) >= 4:
                    _GRIDS.pop(next(iter(_GRIDS)))
                _GRIDS[key] = grid
        self.grid = grid
        self.grid_time_s = time.perf_counter() - t0
        self.queries = 0

    # -- the certificate -----------------------------------------------------------------------------
    def _cells_near(self, x0, x1, y0, y1):
        """Index ranges and per-axis horizontal distances of the grid cells within the clearance of the
        footprint: (ia, ib, ja, jb, dx (ib - ia + 1,), dy (jb - ja + 1,))."""
        g = self.grid
        c = self.c
        ia, ib, ja, jb = g.index_range(max(x0 - c, g.xe[0]), min(x1 + c, g.xe[-1]), max(y0 - c, g.ye[0]),
                                       min(y1 + c, g.ye[-1]))
        xa, xb = g.xe[ia:ib + 1], g.xe[ia + 1:ib + 2]
        ya, yb = g.ye[ja:jb + 1], g.ye[ja + 1:jb + 2]
        dx = np.maximum(np.maximum(x0 - xb, xa - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - yb, ya - y1), 0.0)
        return ia, ib, ja, jb, dx, dy

    def floor(self, x0, x1, y0, y1) -> float:
        """Lowest certified z0 of a box with footprint [x0, x1] x [y0, y1].

        A surface point over a cell at horizontal distance >= d from the footprint and at most hi
        high is at least sqrt(d^2 + (z0 - hi)^2) from every point of the box (whose points are all
        at z >= z0), so z0 >= hi + sqrt(c^2 - d^2) for every cell with d < c certifies the clearance
        c (cells at d >= c are far enough anyway): the round dilation of the footprint, not the
        square one, so a box on a slope sits no higher than the clearance needs."""
        self.queries += 1
        c = self.c
        ia, ib, ja, jb, dx, dy = self._cells_near(x0, x1, y0, y1)
        d2 = dx[:, None] ** 2 + dy[None, :] ** 2
        near = d2 < c * c
        req = self.grid.hi[ia:ib + 1, ja:jb + 1] + np.sqrt(np.maximum(c * c - d2, 0.0))
        return float(np.max(req, where=near, initial=-math.inf)) + self.margin

    def _windows(self, x0, x1, y0, y1):
        """Vectorised :meth:`BoundGrid.index_range` (by bisection) for K rectangles: cell index tables
        I (K, W), J (K, H) padded to the widest window, and the masks of the real entries."""
        g = self.grid
        nx, ny = len(g.xe) - 1, len(g.ye) - 1
        ia = np.clip(np.searchsorted(g.xe, x0, side="right") - 1, 0, nx - 1)
        ib = np.clip(np.maximum(np.searchsorted(g.xe, x1, side="left") - 1, ia), 0, nx - 1)
        ja = np.clip(np.searchsorted(g.ye, y0, side="right") - 1, 0, ny - 1)
        jb = np.clip(np.maximum(np.searchsorted(g.ye, y1, side="left") - 1, ja), 0, ny - 1)
        I = ia[:, None] + np.arange(int((ib - ia).max()) + 1)[None, :]
        J = ja[:, None] + np.arange(int((jb - ja).max()) + 1)[None, :]
        mi, mj = I <= ib[:, None], J <= jb[:, None]
        return np.minimum(I, nx - 1), np.minimum(J, ny - 1), mi, mj

    def floors_at(self, xy, r: float) -> np.ndarray:
        """:meth:`floor` of the squares of half-width r around the points xy (K, 2), vectorised."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy) == 0:
            return np.zeros(0)
        self.queries += len(xy)
        g = self.grid
        c = self.c
        x0, x1, y0, y1 = xy[:, 0] - r, xy[:, 0] + r, xy[:, 1] - r, xy[:, 1] + r
        I, J, mi, mj = self._windows(np.maximum(x0 - c, g.xe[0]), np.minimum(x1 + c, g.xe[-1]),
                                     np.maximum(y0 - c, g.ye[0]), np.minimum(y1 + c, g.ye[-1]))
        dx = np.maximum(np.maximum(x0[:, None] - g.xe[I + 1], g.xe[I] - x1[:, None]), 0.0)
        dy = np.maximum(np.maximum(y0[:, None] - g.ye[J + 1], g.ye[J] - y1[:, None]), 0.0)
        d2 = dx[:, :, None] ** 2 + dy[:, None, :] ** 2
        near = (d2 < c * c) & mi[:, :, None] & mj[:, None, :]
        req = g.hi[I[:, :, None], J[:, None, :]] + np.sqrt(np.maximum(c * c - d2, 0.0))
        return np.max(req, axis=(1, 2), where=near, initial=-math.inf) + self.margin

    def ceilings_at(self, xy, r: float) -> np.ndarray:
        """:meth:`ceiling` of the squares of half-width r around the points xy (K, 2), vectorised."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        top = float(self.size[2])
        if self.agl is None or len(xy) == 0:
            return np.full(len(xy), top)
        self.queries += len(xy)
        g = self.grid
        I, J, mi, mj = self._windows(xy[:, 0] - r, xy[:, 0] + r, xy[:, 1] - r, xy[:, 1] + r)
        L = g.lo[I[:, :, None], J[:, None, :]]
        lo = np.min(L, axis=(1, 2), where=mi[:, :, None] & mj[:, None, :], initial=math.inf)
        return np.minimum(top, lo + self.agl - self.margin)

    def ceiling(self, x0, x1, y0, y1) -> float:
        """Highest certified z1 of a box with footprint [x0, x1] x [y0, y1] (world top without a ceiling)."""
        top = float(self.size[2])
        if self.agl is None:
            return top
        self.queries += 1
        return min(top, self.grid.lo_min(x0, x1, y0, y1) + self.agl - self.margin)

    def free(self, lo, hi) -> bool:
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        if np.any(lo < -1e-9) or np.any(hi > self.size + 1e-9) or np.any(hi < lo):
            return False
        if lo[2] < self.floor(lo[0], hi[0], lo[1], hi[1]):
            return False
        return hi[2] <= self.ceiling(lo[0], hi[0], lo[1], hi[1])

    # -- growth ----------------------------------------------------------------------------------------
    def _face_cells(self, lo, hi, axis: int, up: bool, cap: float):
        """The cells a move of one side face (by at most ``cap``) can bring within c of the box, laid out
        (along the axis, across): their bounds H, L, cell corners, gap beyond the face and distance
        across; None when the face cannot move (the world's edge)."""
        from types import SimpleNamespace

        g = self.grid
        c = self.c
        room = min(cap, self.size[axis] - hi[axis]) if up else min(cap, lo[axis])
        if room <= 0.0:
            return None
        other = 1 - axis
        # beyond the face, up to room + c out, c across
        if up:
            a, b = hi[axis], min(hi[axis] + room + c, (g.xe if axis == 0 else g.ye)[-1])
        else:
            a, b = max(lo[axis] - room - c, (g.xe if axis == 0 else g.ye)[0]), lo[axis]
        o0 = max(lo[other] - c, (g.ye if axis == 0 else g.xe)[0])
        o1 = min(hi[other] + c, (g.ye if axis == 0 else g.xe)[-1])
        if axis == 0:
            ia, ib, ja, jb = g.index_range(a, b, o0, o1)
            H = g.hi[ia:ib + 1, ja:jb + 1]
            L = g.lo[ia:ib + 1, ja:jb + 1]
            xa, xb = g.xe[ia:ib + 1][:, None], g.xe[ia + 1:ib + 2][:, None]
            ya, yb = g.ye[ja:jb + 1][None, :], g.ye[ja + 1:jb + 2][None, :]
            ea, eb = g.xe[ia:ib + 1], g.xe[ia + 1:ib + 2]
            fa, fb = g.ye[ja:jb + 1], g.ye[ja + 1:jb + 2]
        else:
            ja, jb, ia, ib = g.index_range(o0, o1, a, b)
            H = g.hi[ja:jb + 1, ia:ib + 1].T
            L = g.lo[ja:jb + 1, ia:ib + 1].T
            # (along y, across x): the cell corners transposed likewise
            xa, xb = g.xe[ja:jb + 1][None, :], g.xe[ja + 1:jb + 2][None, :]
            ya, yb = g.ye[ia:ib + 1][:, None], g.ye[ia + 1:ib + 2][:, None]
            ea, eb = g.ye[ia:ib + 1], g.ye[ia + 1:ib + 2]
            fa, fb = g.xe[ja:jb + 1], g.xe[ja + 1:jb + 2]
        self.queries += 1
        gap = (ea - hi[axis]) if up else (lo[axis] - eb)
        e = np.maximum(np.maximum(lo[other] - fb, fa - hi[other]), 0.0)
        # a cell straddling the face is already at its final distance along the axis
        return SimpleNamespace(room=room, other=other, H=H, L=L, gap=gap, e=e, beyond=gap >= 0.0, fa=fa, fb=fb,
                               xa=xa, xb=xb, ya=ya, yb=yb, idx=(ia, ib, ja, jb), axis=axis)

    def _excess(self, w, a: float, b: float, upper: bool) -> np.ndarray:
        """:meth:`BoundGrid.plane_excess` on a face window's cells, in its (along, across) layout."""
        ia, ib, ja, jb = w.idx  # (along, across) index ranges: x, y for axis 0; y, x for axis 1
        if w.axis == 0:
            return self.grid.plane_excess(ia, ib, ja, jb, a, b, upper)
        return self.grid.plane_excess(ja, jb, ia, ib, a, b, upper).T

    def _side_room(self, lo, hi, axis: int, up: bool, cap: float) -> float:
        """How far the side face (axis, up/down) can move out, at most ``cap``, keeping the floor
        certificate of :meth:`floor` at the box's z0 (and the ceiling's at its z1): exact on the bound
        grid, in one pass over the cells the move brings nearer (no bisection needed).

        A cell beyond the face at gap g (along the axis) and distance e across it (0 when it faces the
        footprint) ends at horizontal distance hypot(max(g - t, 0), e) after a move t. With
        s = z0 - margin - hi, it needs that distance >= d_crit = sqrt(c^2 - s^2) (c when s <= 0,
        nothing when s >= c): t <= g - sqrt(d_crit^2 - e^2) when e < d_crit."""
        w = self._face_cells(lo, hi, axis, up, cap)
        if w is None:
            return 0.0
        c = self.c
        room, other, H, L, gap, e, beyond, fa, fb = (w.room, w.other, w.H, w.L, w.gap, w.e, w.beyond, w.fa, w.fb)
        s_ = lo[2] - self.margin - H
        dcrit2 = np.where(s_ <= 0.0, c * c, np.maximum(c * c - s_ * s_, 0.0))
        e2 = (e * e)[None, :]
        bind = beyond[:, None] & (e2 < dcrit2) & (s_ < c)
        t = room
        if np.any(bind):
            lim = gap[:, None] - np.sqrt(np.maximum(dcrit2 - e2, 0.0))
            t = min(t, float(lim[bind].min()))
        if self.agl is not None and t > 0.0:
            # the undilated footprint's new cells must stay above z1 - agl + margin
            need = hi[2] - self.agl + self.margin
            across = (fb > lo[other]) & (fa < hi[other])
            badc = beyond[:, None] & across[None, :] & (L < need)
            if np.any(badc):
                t = min(t, float(gap[np.any(badc, axis=1)].min()))
        return max(t, 0.0)

    def grow(self, lo, hi, step_m: float = 250.0, max_rounds: int = 200, min_move_m: float = 0.5,
             max_side_m: float | None = None):
        """Grow a certified box face by face (see the module docstring); returns (lo, hi), still certified."""
        lo, hi = self._grow_faces(lo, hi, self._side_room, step_m, max_rounds, min_move_m, max_side_m)
        # the bottom to the floor of the final footprint, the top to the ceiling
        fl = self.floor(lo[0], hi[0], lo[1], hi[1])
        lo[2] = min(lo[2], max(fl, 0.0))
        ce = self.ceiling(lo[0], hi[0], lo[1], hi[1])
        hi[2] = max(hi[2], ce)
        return lo, hi

    # -- sloped floors and ceilings ---------------------------------------------------------------
    def depth_needed(self, dist, a: float, b: float):
        """The depth below the plane z = a x + b y + d (vertically, at its own ground track) a surface
        point at horizontal distance ``dist`` from the footprint needs to be ``c`` from the region
        {footprint} x {z >= plane} (inf-free: -inf where dist >= c, no requirement).

        With G = |(a, b)| and D the depth, every region point p is at horizontal offset t >= dist and at
        least D - G t higher (the plane falls at most G t over t), so |p - q|^2 >= min over t >= dist of
        t^2 + max(D - G t, 0)^2: D^2 / (1 + G^2) (the distance to the half-space) when the unconstrained
        minimiser t* = D G / (1 + G^2) is >= dist, else dist^2 + max(D - G dist, 0)^2. Hence D >=
        c sqrt(1 + G^2) for dist <= d* = c G / sqrt(1 + G^2), and D >= G dist + sqrt(c^2 - dist^2) for
        d* < dist < c (continuous at d*; G = 0: the box rule sqrt(c^2 - dist^2))."""
        c = self.c
        G = math.hypot(a, b)
        dist = np.asarray(dist, dtype=float)
        full = c * math.sqrt(1.0 + G * G)
        dstar = c * G / math.sqrt(1.0 + G * G)
        ring = G * dist + np.sqrt(np.maximum(c * c - dist * dist, 0.0))
        return np.where(dist >= c, -math.inf, np.where(dist <= dstar, full, np.minimum(ring, full)))

    def dist_needed(self, depth, a: float, b: float):
        """The inverse of :meth:`depth_needed`: the horizontal distance from the footprint a surface point
        at ``depth`` below the plane needs (0 when depth >= c sqrt(1 + G^2); c when depth <= G c):
        the larger root of (1 + G^2) t^2 - 2 D G t + D^2 - c^2 = 0."""
        c = self.c
        G = math.hypot(a, b)
        D = np.asarray(depth, dtype=float)
        full = c * math.sqrt(1.0 + G * G)
        root = (D * G + np.sqrt(np.maximum((1.0 + G * G) * c * c - D * D, 0.0))) / (1.0 + G * G)
        # a little outwards: the requirement is monotone, so a hair more distance stays sound
        return np.where(D >= full, 0.0, np.where(D <= G * c, c, np.minimum(root * (1.0 + 1e-12) + 1e-9, c)))

    def plane_floor(self, x0, x1, y0, y1, a: float, b: float) -> float:
        """Lowest d such that {z >= a x + b y + d} over the footprint is certified clear.

        Per cell within c of the footprint (at horizontal distance dist): d >= E + depth_needed(dist) +
        margin, with E a rigorous upper bound of h - (a x + b y) over the cell
        (:meth:`BoundGrid.plane_excess`) and :meth:`depth_needed` the depth a surface point there
        needs to be c from every region point (c sqrt(1 + a^2 + b^2), the distance to the half-space,
        over the footprint and near it; less farther out). Points farther than c horizontally from the
        footprint are far anyway."""
        self.queries += 1
        c = self.c
        g = self.grid
        ia, ib, ja, jb, dx, dy = self._cells_near(x0, x1, y0, y1)
        dist = np.sqrt(dx[:, None] ** 2 + dy[None, :] ** 2)
        near = dist < c
        req = g.plane_excess(ia, ib, ja, jb, a, b, True) + self.depth_needed(dist, a, b)
        return float(np.max(req, where=near, initial=-math.inf)) + self.margin

    def plane_ceiling(self, x0, x1, y0, y1, a: float, b: float) -> float:
        """Highest e such that z <= a x + b y + e keeps z - h <= max_agl_m - margin over the footprint
        (inf without a ceiling): per cell of the footprint, e <= lo - max over the cell of (a x + b y)
        + max_agl_m - margin."""
        if self.agl is None:
            return math.inf
        self.queries += 1
        g = self.grid
        ia, ib, ja, jb = g.index_range(x0, x1, y0, y1)
        req = g.plane_excess(ia, ib, ja, jb, a, b, False)
        return float(req.min()) + self.agl - self.margin

    def _side_room_plane(self, lo, hi, axis: int, up: bool, cap: float, plane) -> float:
        """:meth:`_side_room` for a region with the sloped floor / ceiling ``plane = (a, b, d, e)``."""
        w = self._face_cells(lo, hi, axis, up, cap)
        if w is None:
            return 0.0
        c = self.c
        a_, b_, d_, e_ = plane
        room, other, gap, e, beyond, fa, fb = (w.room, w.other, w.gap, w.e, w.beyond, w.fa, w.fb)
        # each cell's depth below the floor plane (less the margin): it must end at a horizontal distance
        # of at least dist_needed(depth) from the footprint (the rule of plane_floor)
        depth = d_ - self.margin - self._excess(w, a_, b_, True)
        cand = beyond[:, None] & (depth < c * math.sqrt(1.0 + a_ * a_ + b_ * b_)) & (e < c)[None, :]
        t = room
        if np.any(cand):
            ii, jj = np.nonzero(cand)
            dn = self.dist_needed(depth[ii, jj], a_, b_)
            e2 = e[jj] ** 2
            bind = e2 < dn * dn
            if np.any(bind):
                t = min(t, float((gap[ii] - np.sqrt(np.maximum(dn * dn - e2, 0.0)))[bind].min()))
        if self.agl is not None and math.isfinite(e_) and t > 0.0:
            across = (fb > lo[other]) & (fa < hi[other])
            badc = beyond[:, None] & across[None, :] & (self._excess(w, a_, b_, False) + self.agl - self.margin < e_)
            if np.any(badc):
                t = min(t, float(gap[np.any(badc, axis=1)].min()))
        return max(t, 0.0)

    def grow_plane(self, lo, hi, plane, step_m: float = 250.0, max_rounds: int = 200, min_move_m: float = 0.5,
                   max_side_m: float | None = None):
        """:meth:`grow` for a region with a sloped floor / ceiling (``plane = (a, b, d, e)``, fixed)."""
        def room(lo_, hi_, axis, up, cap):
            return self._side_room_plane(lo_, hi_, axis, up, cap, plane)

        return self._grow_faces(lo, hi, room, step_m, max_rounds, min_move_m, max_side_m)

    @staticmethod
    def _grow_faces(lo, hi, room, step_m, max_rounds, min_move_m, max_side_m):
        """The side faces moved out in rounds, each by ``room(lo, hi, axis, up, cap)`` (at most a step)."""
        lo = np.array(lo, dtype=float)
        hi = np.array(hi, dtype=float)
        # a face that stopped short of its step is blocked for good: the other faces' moves only add
        # cells to its certificate (the floor is fixed), so it is not asked again
        done = set()
        for _ in range(max_rounds):
            moved = False
            for axis in (0, 1):
                for up in (False, True):
                    if (axis, up) in done:
                        continue
                    cap = step_m if max_side_m is None else min(step_m, max_side_m - (hi[axis] - lo[axis]))
                    if cap <= min_move_m:
                        done.add((axis, up))
                        continue
                    t = room(lo, hi, axis, up, cap)
                    if t < cap:
                        done.add((axis, up))
                    if t > min_move_m:
                        if up:
                            hi[axis] += t
                        else:
                            lo[axis] -= t
                        moved = True
            if not moved:
                break
        return lo, hi

    def lift(self, p, radius_m: float, pad_m: float) -> np.ndarray:
        """p raised to a certified altitude over the square of half-width radius_m (+ pad_m), and under the
        ceiling; None if the floor there is above the ceiling or the world."""
        x, y, z = (float(v) for v in p)
        r = radius_m
        fl = self.floor(x - r, x + r, y - r, y + r) + pad_m
        ce = self.ceiling(x - r, x + r, y - r, y + r) - pad_m
        zz = min(max(z, fl), ce)
        if zz < fl or zz > self.size[2] - pad_m:
            return None
        return np.array([x, y, zz])


def _clean_resample(scenario, seed, spacing):
    from .metrics import clean_seed

    p = clean_seed(scenario, seed)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    n = max(int(math.ceil(s[-1] / spacing)) + 1, 2)
    u = np.linspace(0.0, s[-1], n)
    q = np.column_stack([np.interp(u, s, p[:, a]) for a in range(3)])
    q[0], q[-1] = p[0], p[-1]  # exactly the start and the goal
    return np.clip(q, 0.0, np.asarray(scenario.size, dtype=float))


def box_overlaps(lo, hi, min_thickness_m: float = 1.0, min_face_m: float | None = None):
    """Pairs (i, j), i < j, of boxes whose intersection is a box with every side >= ``min_thickness_m``
    (full-dimensional overlaps), or, with ``min_face_m``, that share a face: one side >= 0 (touching)
    and the other two >= ``min_face_m`` (never corner or edge contacts)."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    ext = np.minimum(hi[:, None, :], hi[None, :, :]) - np.maximum(lo[:, None, :], lo[None, :, :])
    full = (ext >= min_thickness_m).all(axis=2)
    if min_face_m is not None:
        srt = np.sort(ext, axis=2)
        face = (srt[..., 0] >= -1e-9) & (srt[..., 1] >= min_face_m)
        full = full | face
    i, j = np.nonzero(np.triu(full, 1))
    return list(zip(i.tolist(), j.tolist()))


def _end_hint(scenario, cert, P, i) -> str:
    """Why the start or the goal (seed point 0 or the last) can be in no region: within the box margin of the
    clearance or of the ceiling (an outside sweep: the message named the seed point only)."""
    if i not in (0, len(P) - 1):
        return ""
    which = "start" if i == 0 else "goal"
    p = np.asarray(P[i], dtype=float)
    clr = float(scenario.terrain.clearance(p[None, :], cap_m=cert.c + 4.0 * cert.margin + 1.0)[0])
    why = []
    if clr < cert.c + cert.margin:
        why.append(f"is {clr:.2f} m from the terrain, within margin_m = {cert.margin:g} m of the clearance "
                   f"{cert.c:g} m")
    if cert.agl is not None:
        agl = float(p[2] - scenario.terrain.height(p[0], p[1]))
        if agl > cert.agl - cert.margin:
            why.append(f"is {agl:.2f} m above the ground, within margin_m = {cert.margin:g} m of the ceiling "
                       f"{cert.agl:g} m")
    if not why:
        return ""
    return (f": the {which} " + " and ".join(why) + ", where a region's floor (ceiling) keeps that margin: no "
            "region can hold it (the SCP backend can; or a smaller gcs_box_margin_m)")


def corridor(scenario, seed_path, *, spacing_m: float = 20.0, pad_m: float = 12.0, margin_m: float = 2.0,
             run_m: float = 300.0, step_m: float = 250.0, max_side_m: float | None = None,
             min_height_m: float = 10.0, min_overlap_m: float = 2.0, slack_m: float = 10.0,
             max_boxes: int = 500, certifier: BoxCertifier | None = None, shape: str = "box",
             max_slope: float = 1.0, clearance_m: float | None = None, widen_m: float | None = None) -> Corridor:
    """A chain of overlapping certified free regions over the seed's ground track (module docstring).

    ``clearance_m`` overrides the scenario's clearance (the refinement's limits may ask more).
    ``widen_m`` (sloped only): the initial footprint of each region is the run's bounding box padded by
    ``widen_m`` instead of ``pad_m`` (shrinking to ``pad_m`` with the run where that region fails); the
    local floors, coverage and overlap squares keep ``pad_m``.
    ``shape="box"``: axis-aligned boxes. ``"sloped"``: boxes cut by a sloped floor plane (and, under a
    ceiling, a parallel sloped ceiling), the plane's slope fitted to the terrain of the initial run
    (at most ``max_slope``), certified by :meth:`BoxCertifier.plane_floor` / ``plane_ceiling``.

    Raises ValueError when the seed is unusable or no certified chain can be built along it (a point
    whose floor is above the ceiling or the world, the start or goal not certifiable), or when more
    than ``max_boxes`` boxes would be needed.
    """
    if shape not in ("box", "sloped"):
        raise ValueError(f"shape must be 'box' or 'sloped', got {shape!r}")
    t0 = time.perf_counter()
    cert = certifier or BoxCertifier(scenario, margin_m=margin_m, clearance_m=clearance_m)
    if shape == "sloped":
        return _sloped_corridor(scenario, seed_path, cert, t0, spacing_m=spacing_m, pad_m=pad_m, run_m=run_m,
                                step_m=step_m, max_side_m=max_side_m, min_height_m=min_height_m,
                                min_overlap_m=min_overlap_m, slack_m=slack_m, max_boxes=max_boxes,
                                max_slope=max_slope, widen_m=widen_m)
    P = _clean_resample(scenario, seed_path, spacing_m)
    N = len(P)
    size = cert.size
    start, goal = P[0].copy(), P[-1].copy()
    # each point's own certified floor (over its pad square)
    local = np.maximum(cert.floors_at(P[:, :2], pad_m), 0.0)
    lceil = cert.ceilings_at(P[:, :2], pad_m)
    los, his, covers = [], [], []
    i = 0
    while True:
        L = float(run_m)
        prev = (los[-1], his[-1]) if los else None
        while True:
            # the run P[i..j] whose ground track fits in an L x L square
            j = i
            mn = P[i, :2].copy()
            mx = P[i, :2].copy()
            while j + 1 < N:
                m2 = np.minimum(mn, P[j + 1, :2])
                x2 = np.maximum(mx, P[j + 1, :2])
                if np.any(x2 - m2 > L):
                    break
                mn, mx, j = m2, x2, j + 1
            lo = np.empty(3)
            hi = np.empty(3)
            lo[:2] = np.maximum(mn - pad_m, 0.0)
            hi[:2] = np.minimum(mx + pad_m, size[:2])
            lo[2] = max(cert.floor(lo[0], hi[0], lo[1], hi[1]), 0.0)
            hi[2] = cert.ceiling(lo[0], hi[0], lo[1], hi[1])
            ok = hi[2] - lo[2] >= min_height_m
            if ok and i == 0:
                ok = lo[2] <= start[2] <= hi[2]
            if ok and j == N - 1:
                # the goal in this box, or (its ground track covered) in a box of its own next
                ok = (lo[2] <= goal[2] <= hi[2]) or j > i
            if ok and prev is not None:
                ok = bool(np.all(np.minimum(hi, prev[1]) - np.maximum(lo, prev[0]) >= min_overlap_m))
            if ok or L <= 0.0:
                break
            L = 0.0 if L < 2.0 * spacing_m else 0.5 * L
        if not ok:
            raise ValueError(f"no certified box at seed point {i} of {N} ({np.round(P[i], 1).tolist()}): floor "
                             f"{lo[2]:.1f} m, ceiling {hi[2]:.1f} m" + ("" if prev is None else
                                                                        ", or no overlap with the previous box")
                             + _end_hint(scenario, cert, P, i))
        lo, hi = cert.grow(lo, hi, step_m=step_m, max_side_m=max_side_m)
        # a seed point is covered when its ground track is in the footprint and the box's floor is not
        # far above the point's own (a box grown over a descent must not keep the curve up high)
        inside = np.all((P[:, :2] >= lo[:2] - 1e-9) & (P[:, :2] <= hi[:2] + 1e-9), axis=1) \
            & (lo[2] <= local + slack_m) & (np.minimum(hi[2], lceil) - np.maximum(lo[2], local) >= min_overlap_m + 1e-6)
        k = i
        while k + 1 < N and (inside[k + 1] or k + 1 <= j):
            k += 1
        los.append(lo)
        his.append(hi)
        covers.append((i, k))
        if k == N - 1 and i < N - 1 and not (lo[2] - 1e-9 <= goal[2] <= hi[2] + 1e-9):
            i = N - 1  # the goal (under this box's floor) gets a box of its own
            continue
        if k >= N - 1:
            break
        if len(los) >= max_boxes:
            raise ValueError(f"the corridor needs more than max_boxes = {max_boxes} boxes")
        i = k if k > i else i + 1
    lo = np.array(los)
    hi = np.array(his)
    olo = np.maximum(lo[:-1], lo[1:])
    ohi = np.minimum(hi[:-1], hi[1:])
    info = dict(time_s=time.perf_counter() - t0, grid_time_s=cert.grid_time_s, queries=cert.queries,
                n_boxes=len(lo), seed_points=int(N), grid_cells=int(cert.grid.hi.size))
    return Corridor(lo=lo, hi=hi, seed_m=P, covers=np.array(covers, dtype=int), overlap_lo=olo, overlap_hi=ohi,
                    clearance_m=cert.c, margin_m=cert.margin, max_agl_m=cert.agl, info=info)


def _sloped_corridor(scenario, seed_path, cert, t0, *, spacing_m, pad_m, run_m, step_m, max_side_m, min_height_m,
                     min_overlap_m, slack_m, max_boxes, max_slope, widen_m=None):
    P = _clean_resample(scenario, seed_path, spacing_m)
    N = len(P)
    size = cert.size
    c = cert.c
    terrain = scenario.terrain
    start, goal = P[0].copy(), P[-1].copy()
    local = np.maximum(cert.floors_at(P[:, :2], pad_m), 0.0)
    lceil = cert.ceilings_at(P[:, :2], pad_m)

    def zrange(reg, xy):
        """(floor, ceiling) of a region over the points xy (K, 2)."""
        lo, hi, (a, b, d, e) = reg
        f = np.maximum(a * xy[:, 0] + b * xy[:, 1] + d, lo[2])
        g = np.minimum(a * xy[:, 0] + b * xy[:, 1] + e, hi[2]) if math.isfinite(e) else np.full(len(xy), hi[2])
        return f, g

    def make(lo2, hi2):
        """The region over the footprint lo2..hi2 (x, y): fitted slope, certified planes, z bounds."""
        x0, y0 = lo2
        x1, y1 = hi2
        xs = np.linspace(max(x0 - c, 0.0), min(x1 + c, size[0]), 6)
        ys = np.linspace(max(y0 - c, 0.0), min(y1 + c, size[1]), 6)
        H = terrain.height_grid(xs, ys)
        # the least-squares plane through the 6 x 6 heights: on a tensor grid the centred x and y columns are
        # orthogonal, so each slope is a 1-D regression
        u, v = xs - xs.mean(), ys - ys.mean()
        a = float(u @ H.sum(axis=1) / max(6.0 * float(u @ u), 1e-300))
        b = float(H.sum(axis=0) @ v / max(6.0 * float(v @ v), 1e-300))
        nrm = math.hypot(a, b)
        if nrm > max_slope:
            a, b = a * max_slope / nrm, b * max_slope / nrm
        d = cert.plane_floor(x0, x1, y0, y1, a, b)
        e = cert.plane_ceiling(x0, x1, y0, y1, a, b)
        corners = np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]])
        pz = a * corners[:, 0] + b * corners[:, 1]
        lo = np.array([x0, y0, max(float((pz + d).min()), 0.0)])
        top = float(size[2]) if not math.isfinite(e) else min(float(size[2]), float((pz + e).max()))
        hi = np.array([x1, y1, top])
        return lo, hi, (float(a), float(b), float(d), float(e))

    def overlap_ok(r1, r2, p):
        """A solid in both regions: a square around p inside both footprints over whose corners the two
        z-ranges overlap by min_overlap_m (the hull of those vertical segments lies in both)."""
        r = 0.5 * pad_m
        lo2 = np.maximum(np.maximum(r1[0][:2], r2[0][:2]), p[:2] - r)
        hi2 = np.minimum(np.minimum(r1[1][:2], r2[1][:2]), p[:2] + r)
        if np.any(hi2 - lo2 < 1.0):
            return False
        corners = np.array([[lo2[0], lo2[1]], [lo2[0], hi2[1]], [hi2[0], lo2[1]], [hi2[0], hi2[1]]])
        f1, g1 = zrange(r1, corners)
        f2, g2 = zrange(r2, corners)
        return bool(np.all(np.minimum(g1, g2) - np.maximum(f1, f2) >= min_overlap_m))

    def holds(reg, p):
        f, g = zrange(reg, p[None, :2])
        return bool(np.all(p[:2] >= reg[0][:2] - 1e-9) and np.all(p[:2] <= reg[1][:2] + 1e-9)
                    and f[0] - 1e-9 <= p[2] <= g[0] + 1e-9)

    regs, covers = [], []
    i = 0
    widen = max(float(pad_m if widen_m is None else widen_m), pad_m)
    while True:
        L = float(run_m)
        w = widen
        prev = regs[-1] if regs else None
        while True:
            j = i
            mn = P[i, :2].copy()
            mx = P[i, :2].copy()
            while j + 1 < N:
                m2 = np.minimum(mn, P[j + 1, :2])
                x2 = np.maximum(mx, P[j + 1, :2])
                if np.any(x2 - m2 > L):
                    break
                mn, mx, j = m2, x2, j + 1
            reg = make(np.maximum(mn - w, 0.0), np.minimum(mx + w, size[:2]))
            f, g = zrange(reg, P[i:j + 1, :2])
            ok = bool(np.all(g - f >= min_height_m))
            if ok and i == 0:
                ok = holds(reg, start)
            if ok and j == N - 1:
                ok = holds(reg, goal) or j > i
            if ok and prev is not None:
                ok = overlap_ok(prev, reg, P[i])
            if ok or (L <= 0.0 and w <= pad_m):
                break
            # a shorter run and a narrower initial footprint (widen_m halves down to pad_m)
            L = 0.0 if L < 2.0 * spacing_m else 0.5 * L
            w = max(pad_m, 0.5 * w)
        if not ok:
            raise ValueError(f"no certified region at seed point {i} of {N} ({np.round(P[i], 1).tolist()})"
                             + ("" if prev is None else ", or no overlap with the previous one")
                             + _end_hint(scenario, cert, P, i))
        lo, hi = cert.grow_plane(reg[0], reg[1], reg[2], step_m=step_m, max_side_m=max_side_m)
        a, b, d, e = reg[2]
        corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
        pz = a * corners[:, 0] + b * corners[:, 1]
        lo[2] = max(float((pz + d).min()), 0.0)
        hi[2] = float(size[2]) if not math.isfinite(e) else min(float(size[2]), float((pz + e).max()))
        reg = (lo, hi, reg[2])
        f, g = zrange(reg, P[:, :2])
        inside = np.all((P[:, :2] >= lo[:2] - 1e-9) & (P[:, :2] <= hi[:2] + 1e-9), axis=1) \
            & (f <= local + slack_m) & (np.minimum(g, lceil) - np.maximum(f, local) >= min_overlap_m + 1e-6)
        k = i
        while k + 1 < N and (inside[k + 1] or k + 1 <= j):
            k += 1
        regs.append(reg)
        covers.append((i, k))
        if k == N - 1 and i < N - 1 and not holds(reg, goal):
            i = N - 1
            continue
        if k >= N - 1:
            break
        if len(regs) >= max_boxes:
            raise ValueError(f"the corridor needs more than max_boxes = {max_boxes} regions")
        i = k if k > i else i + 1
    lo = np.array([r[0] for r in regs])
    hi = np.array([r[1] for r in regs])
    fp = np.array([[r[2][0], r[2][1], r[2][2]] for r in regs])
    cp = np.array([[r[2][0], r[2][1], r[2][3]] for r in regs])
    info = dict(time_s=time.perf_counter() - t0, grid_time_s=cert.grid_time_s, queries=cert.queries,
                n_boxes=len(lo), seed_points=int(N), grid_cells=int(cert.grid.hi.size), shape="sloped")
    return Corridor(lo=lo, hi=hi, seed_m=P, covers=np.array(covers, dtype=int),
                    overlap_lo=np.maximum(lo[:-1], lo[1:]), overlap_hi=np.minimum(hi[:-1], hi[1:]),
                    clearance_m=cert.c, margin_m=cert.margin, max_agl_m=cert.agl, info=info,
                    floor_planes=fp, ceil_planes=cp if cert.agl is not None else None)


def _largest_rectangle(mask):
    """(area, i0, i1, j0, j1) of the largest all-True axis-aligned rectangle of a 2-D bool mask (inclusive)."""
    nx, ny = mask.shape
    h = np.zeros(ny, dtype=int)
    best = (0, 0, -1, 0, -1)
    for i in range(nx):
        h = np.where(mask[i], h + 1, 0)
        stack: list = []
        for j in range(ny + 1):
            cur = h[j] if j < ny else 0
            start = j
            while stack and stack[-1][1] >= cur:
                s0, hh = stack.pop()
                area = hh * (j - s0)
                if area > best[0]:
                    best = (area, i - hh + 1, i, s0, j - 1)
                start = s0
            stack.append((start, cur))
    return best


def free_space_boxes(scenario, *, cell_m: float = 500.0, levels: int = 4, margin_m: float = 2.0,
                     min_height_m: float = 10.0, max_boxes: int = 150, certifier: BoxCertifier | None = None):
    """Certified free boxes covering the world's free space, seed-free.

    The world is cut into columns of ``cell_m``; each column's certified floor (and ceiling) comes from
    the bound grid. At each of ``levels`` altitudes (quantiles of the floors, the highest being the
    highest floor) the columns whose floor is at most that altitude are merged greedily into the
    largest rectangles they contain, each one box from its own certified floor to its ceiling (the
    world's top without one). Boxes of one level share faces; a higher level's boxes overlap the lower
    ones above their floors. The start and goal get boxes grown around them.

    Returns (lo, hi, start_box, goal_box): (n, 3) arrays and the indices of boxes holding the start /
    goal (None when not certifiable).
    """
    cert = certifier or BoxCertifier(scenario, margin_m=margin_m)
    size = cert.size
    nx = max(int(math.ceil(size[0] / cell_m)), 1)
    ny = max(int(math.ceil(size[1] / cell_m)), 1)
    xe = np.linspace(0.0, size[0], nx + 1)
    ye = np.linspace(0.0, size[1], ny + 1)
    fl = np.empty((nx, ny))
    ce = np.empty((nx, ny))
    for i in range(nx):
        for j in range(ny):
            fl[i, j] = max(cert.floor(xe[i], xe[i + 1], ye[j], ye[j + 1]), 0.0)
            ce[i, j] = cert.ceiling(xe[i], xe[i + 1], ye[j], ye[j + 1])
    ok = ce - fl >= min_height_m
    los, his = [], []
    if ok.any():
        zs = np.unique(np.quantile(fl[ok], np.linspace(0.0, 1.0, levels + 1)[1:]))
        for z in zs:
            mask = ok & (fl <= z + 1e-9)
            while mask.any() and len(los) < max_boxes:
                area, i0, i1, j0, j1 = _largest_rectangle(mask)
                if area == 0:
                    break
                lo = np.array([xe[i0], ye[j0], 0.0])
                hi = np.array([xe[i1 + 1], ye[j1 + 1], 0.0])
                lo[2] = max(cert.floor(lo[0], hi[0], lo[1], hi[1]), 0.0)
                hi[2] = cert.ceiling(lo[0], hi[0], lo[1], hi[1])
                mask[i0:i1 + 1, j0:j1 + 1] = False
                if hi[2] - lo[2] >= min_height_m:
                    los.append(lo)
                    his.append(hi)

    def box_at(p):
        p = np.asarray(p, dtype=float)
        for k in range(len(los)):
            if np.all(p >= los[k] - 1e-9) and np.all(p <= his[k] + 1e-9):
                return k
        lo = np.maximum(p - 1.0, 0.0)
        hi = np.minimum(p + 1.0, size)
        lo[2] = p[2]
        if not cert.free(lo, hi):
            return None
        lo, hi = cert.grow(lo, hi)
        los.append(lo)
        his.append(hi)
        return len(los) - 1

    s_box = box_at(scenario.start)
    g_box = box_at(scenario.goal)
    return np.array(los).reshape(-1, 3), np.array(his).reshape(-1, 3), s_box, g_box
