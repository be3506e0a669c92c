"""The terrain interface every planner, check and optimiser works through.

A terrain kind is one module that provides

* a ``NamedTuple`` of arrays and numbers (its *data*), which the compiled
  kernels receive;
* numba overloads of the three primitives below for that data type, so that
  every compiled kernel of the toolkit (clearance, certified segment checks,
  the optimiser's nearest-surface search) runs on it without being edited;
* a :class:`TerrainModel` subclass with the vectorised height, gradient and
  the rigorous slope bounds the certificates use.

The primitives (``data`` is the kind's NamedTuple; all lengths in metres):

``t_height(data, x, y) -> h``
    the surface height z = h(x, y).
``t_height_grad(data, x, y) -> (h, h_x, h_y)``
    height and gradient.
``t_foot(data, px, py, pz, radius, n_stencil) -> (u, v, d)``
    the surface point (u, v, h(u, v)) nearest to p among those with horizontal
    distance at most ``radius`` from (px, py), and its distance d. It must be
    the global minimiser on that disc: every certified verdict rests on it.
    ``n_stencil`` is a resolution hint a kind may use or ignore.

The signed clearance of p is then ``+-min(|gap|, t_foot(..., |gap|))`` with
gap = pz - h(px, py): the point straight below (above) is at distance |gap|, so
the nearest surface point lies within that horizontal radius.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit  # noqa: F401

from .jit import for_data, generic_kernel

__all__ = ["TerrainModel", "t_height", "t_height_grad", "t_foot", "clearance_kernel", "heights_kernel",
           "nearest_kernel"]


# -- the primitives: each terrain kind overloads them for its data type ---------------------------
def t_height(data, x, y):  # pragma: no cover - replaced by numba overloads
    raise NotImplementedError("t_height is compiled per terrain kind (numba overload)")


def t_height_grad(data, x, y):  # pragma: no cover
    raise NotImplementedError("t_height_grad is compiled per terrain kind (numba overload)")


def t_foot(data, px, py, pz, radius, n_stencil):  # pragma: no cover
    raise NotImplementedError("t_foot is compiled per terrain kind (numba overload)")


# -- generic kernels on the primitives -------------------------------------------------------------
@generic_kernel
def clearance_kernel(data, points, cap, n_stencil):
    """Signed Euclidean clearance of each point (search disc capped at ``cap``)."""
    n = points.shape[0]
    out = np.empty(n)
    for k in range(n):
        px = points[k, 0]
        py = points[k, 1]
        pz = points[k, 2]
        gap = pz - t_height(data, px, py)
        mag = abs(gap)
        if mag == 0.0:
            out[k] = 0.0
            continue
        radius = min(mag, cap)
        d = t_foot(data, px, py, pz, radius, n_stencil)[2]
        d = min(d, mag)
        out[k] = d if gap > 0.0 else -d
    return out


@generic_kernel
def heights_kernel(data, xy):
    n = xy.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = t_height(data, xy[k, 0], xy[k, 1])
    return out


@generic_kernel
def nearest_kernel(data, pts, cap, n_stencil):
    """Signed distance and unit normal (pointing up and out) per point, for linearisation.

    Above the surface the normal is (p - foot) / |p - foot|, the gradient of the
    distance where it is differentiable; straight above the foot (or below the
    surface) it is the surface normal (-h_x, -h_y, 1) / norm at p's column,
    which pushes a buried point out along the shortest vertical-ish route and
    never flips between the two sides of a mountain.
    """
    m = pts.shape[0]
    dist = np.empty(m)
    normal = np.empty((m, 3))
    for k in range(m):
        px = pts[k, 0]
        py = pts[k, 1]
        pz = pts[k, 2]
        h, hx, hy = t_height_grad(data, px, py)
        gap = pz - h
        gn = math.sqrt(1.0 + hx * hx + hy * hy)
        if gap <= 0.0:
            radius = min(-gap, cap)
            if radius > 0.0:
                d = min(t_foot(data, px, py, pz, radius, n_stencil)[2], -gap)
            else:
                d = 0.0
            dist[k] = -d
            normal[k, 0] = -hx / gn
            normal[k, 1] = -hy / gn
            normal[k, 2] = 1.0 / gn
            continue
        radius = min(gap, cap)
        u, v, d = t_foot(data, px, py, pz, radius, n_stencil)
        if d >= gap:
            d = gap
            u = px
            v = py
        fz = t_height(data, u, v)
        vx = px - u
        vy = py - v
        vz = pz - fz
        vn = math.sqrt(vx * vx + vy * vy + vz * vz)
        dist[k] = d
        if vn > 1e-9 and d < gap * 0.999999:
            normal[k, 0] = vx / vn
            normal[k, 1] = vy / vn
            normal[k, 2] = vz / vn
        else:
            normal[k, 0] = -hx / gn
            normal[k, 1] = -hy / gn
            normal[k, 2] = 1.0 / gn
    return dist, normal


def _points(points) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))


class TerrainModel:
    """A surface z = h(x, y) with the queries the toolkit needs. Vectorised over points.

    Subclasses set :attr:`data` (the kind's NamedTuple for the compiled
    kernels) and implement :meth:`height`, :meth:`gradient`,
    :meth:`slope_upper_grid`, :meth:`slope_bound`, :meth:`hessian_bound`,
    :attr:`feature_m` and :attr:`key`. Everything else is generic.
    """

    #: the NamedTuple the compiled primitives are overloaded for
    data: tuple
    #: a short name of the kind ("peaks", "raster", ...)
    kind: str = "terrain"

    # -- what a kind provides -------------------------------------------------------------------
    @property
    def key(self) -> tuple:
        """A hashable identity of the surface (equal keys: the same heights everywhere)."""
        raise NotImplementedError

    @property
    def feature_m(self) -> float:
        """The smallest horizontal length scale of the relief (peak width, post spacing): the
        resolution that rasters of bounds must resolve."""
        raise NotImplementedError

    def height(self, x, y) -> np.ndarray:
        """h(x, y), broadcasting x and y."""
        raise NotImplementedError

    def gradient(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy), broadcasting x and y."""
        raise NotImplementedError

    def slope_upper_grid(self, xs, ys, radius_m: float) -> np.ndarray:
        """A rigorous upper bound of |grad h| within ``radius_m`` of each node of the grid
        xs x ys, shape (len(xs), len(ys))."""
        raise NotImplementedError

    def slope_bound(self) -> float:
        """An upper bound of |grad h| anywhere."""
        raise NotImplementedError

    def hessian_bound(self) -> float:
        """An upper bound of the spectral norm of the Hessian of h anywhere."""
        raise NotImplementedError

    def height_range(self, x0: float, x1: float, y0: float, y1: float, tol_m: float = 0.5) -> tuple[float, float]:
        """Rigorous (lo, hi) with lo <= h <= hi on the rectangle [x0, x1] x [y0, y1] (not sampled);
        within about ``tol_m`` of the true extremes. See :mod:`acoplan.terrain.bounds`.

        This generic bound serves any kind: the rectangle cut into pieces, each bounded by the
        height at its centre -+ :meth:`slope_bound` times its half-diagonal (the kinds override
        it with tighter ones)."""
        g = float(self.slope_bound())
        diag = math.hypot(x1 - x0, y1 - y0)
        k = int(min(max(math.ceil(g * diag / (2.0 * max(tol_m, 1e-9))), 1), 256))
        lo, hi = self.cell_bounds(np.linspace(x0, x1, k + 1), np.linspace(y0, y1, k + 1))
        return float(lo.min()), float(hi.max())

    def cell_bounds(self, xe, ye) -> tuple[np.ndarray, np.ndarray]:
        """Rigorous (lo, hi) tables, shape (len(xe) - 1, len(ye) - 1), of h on the cells of the grid with
        edges xe x ye (for fast range queries; see :class:`acoplan.terrain.bounds.BoundGrid`).

        Generic: the height at each cell's centre -+ :meth:`slope_bound` times its half-diagonal."""
        xe = np.asarray(xe, dtype=float)
        ye = np.asarray(ye, dtype=float)
        xc, yc = 0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1])
        r = 0.5 * np.hypot(np.diff(xe)[:, None], np.diff(ye)[None, :])
        h = self.height_grid(xc, yc)
        g = float(self.slope_bound())
        # (+ a rounding allowance: the centre's height is a float computation)
        pad = g * r + 1e-9 * (1.0 + np.abs(h))
        return h - pad, h + pad

    # -- generic ----------------------------------------------------------------------------------
    def height_grid(self, xs, ys) -> np.ndarray:
        """Heights on the grid xs x ys, shape (len(xs), len(ys))."""
        xs = np.asarray(xs, dtype=float)
        ys = np.asarray(ys, dtype=float)
        return self.height(xs[:, None], ys[None, :])

    def heights_at(self, xy) -> np.ndarray:
        """Height at each row of an (N, 2) array (compiled)."""
        q = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        return for_data(heights_kernel, self.data)(self.data, q)

    def height_light(self, x, y) -> np.ndarray:
        """h(x, y) without compiling anything (a few points: validating a scenario's start and goal);
        a kind whose :meth:`height` is compiled overrides it with a numpy evaluation."""
        return self.height(x, y)

    def vertical_gap(self, points) -> np.ndarray:
        """z - h(x, y): an upper bound of the Euclidean clearance."""
        p = _points(points)
        return p[:, 2] - self.height(p[:, 0], p[:, 1])

    def clearance(self, points, cap_m: float = 1000.0) -> np.ndarray:
        """Signed Euclidean distance from each point to the surface (negative below it).

        Exact wherever the true distance is below ``cap_m``; beyond it the
        value is only known to exceed roughly ``cap_m``.
        """
        return for_data(clearance_kernel, self.data)(self.data, _points(points), float(cap_m), 5)

    def nearest(self, points, cap_m: float = 400.0, n_stencil: int = 9) -> tuple[np.ndarray, np.ndarray]:
        """(signed distance, unit normal pointing up and out) per point; see :func:`nearest_kernel`."""
        return for_data(nearest_kernel, self.data)(self.data, _points(points), float(cap_m), int(n_stencil))

    def __eq__(self, other) -> bool:
        return isinstance(other, TerrainModel) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)
