"""Raster terrain: the bicubic interpolating spline through a grid of elevation posts.

The surface
-----------
Between the posts the height is scipy's ``RectBivariateSpline(xs, ys, z, kx=3,
ky=3, s=0)`` over the post grid: the tensor-product cubic B-spline that
interpolates every post, with FITPACK's knots (the posts, less the second and
the second-to-last of each axis: "not-a-knot"). That is the reference: an
independent check builds exactly that spline from :attr:`RasterTerrain.posts_x`,
``posts_y`` and ``posts_z`` and gets our heights to rounding
(``tests/test_raster_terrain.py`` measures it).

Outside the post grid the surface continues as FITPACK evaluates it: the
coordinates are clamped to the grid, so each border profile extends straight
outwards (and the corners flat). The surface is continuous and Lipschitz
everywhere; its gradient across the border is 0 (scipy's ``dx=1`` outside
returns the border's derivative instead: we return the derivative of the
surface we define).

With ``sea_surface`` (the default) the surface to clear is ``max(spline, 0)``:
elevations below 0 m in a topo-bathymetric model are seabed, and a vehicle must
clear the sea surface there. The clip is Lipschitz too; where it is active the
gradient is 0.

How the compiled primitives work
--------------------------------
The spline's B-spline coefficients and, per knot interval and axis, the 4 x 4
matrix taking the 4 coefficients that act there to the monomial coefficients
of the local cubic (``u`` in [0, 1] across the interval) give the height,
gradient and Hessian at any point in about 100 floating-point operations, and
the bicubic polynomial of any spline cell in 128.

Bounds come from the polynomials themselves: restricted to a box inside a cell
and written in the Bernstein basis, a bicubic lies between the least and the
largest of its 16 Bernstein coefficients, and so does each partial derivative
(bounded from its own polynomial in the box's coordinates, so the bounds do not
lose precision as boxes shrink); a rounding allowance is added to each. These
bounds make :meth:`RasterTerrain.slope_upper_grid` rigorous and drive the
nearest-point search.

The nearest surface point (``t_foot``) is a best-first branch and bound over
boxes: the spline cells (and border strips) meeting the search square, each
bounded below by the distance from the point to the box's bounding cuboid and
to the slab between two planes parallel to the box polynomial's linear part; a
box whose bound cannot beat the best point found is dropped; on a box where the
squared distance is certified convex (an interval bound of the determinant of
half its Hessian, I + grad h grad h^T + (h - z) Hess h) a projected Newton
method finds the box's minimum, certified to a slack computed from the
projected gradient; any other box is split in four. Boxes still open after
``_MAX_DEPTH`` splits (a point at a focal point of a valley: a continuum of
nearest points) contribute their lower bound. The value returned is never more
than the distance, and equal to it to about 1e-7 m.

Reading a DEM
-------------
:func:`read_dem` turns the scenario keys (:class:`DemSpec`) into a
:class:`RasterTerrain` in a metric frame, its :class:`acoplan.geo.GeoFrame` and
the world's extent, with rasterio and pyproj; docs/raster.md describes the
frame, window and resampling rules and every refusal.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import math
import threading
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from .base import TerrainModel, t_foot, t_height, t_height_grad
from .jit import cached_kind

__all__ = ["RasterData", "RasterTerrain", "DemSpec", "DemWorld", "DemError", "read_dem", "spline_cells", "subbox_edges",
           "MAX_POSTS"]


_TABLES_LOCK = threading.Lock()


@cached_kind
class RasterData(NamedTuple):
    """What the compiled kernels get of a raster terrain (world metres)."""

    x0: float            # first post along x
    y0: float
    dx: float            # post spacing
    dy: float
    cx: np.ndarray       # (ncx + 1,) spline cell edges along x (FITPACK's knots, without repeats)
    cy: np.ndarray       # (ncy + 1,)
    mx: np.ndarray       # (ncx, 4, 4): basis j of cell c at u is sum_a mx[c, j, a] u^a
    my: np.ndarray       # (ncy, 4, 4)
    coef: np.ndarray     # (nx, ny) B-spline coefficients
    hlo: np.ndarray      # (ncx, ncy) lower bound of the spline on each cell
    hhi: np.ndarray      # (ncx, ncy) upper bound
    sea: bool            # the surface is max(spline, 0)


# -- the spline's pieces (numpy, at construction) ----------------------------------------------------
def _basis_monomials(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell edges and, per cell, the local monomial coefficients of its 4 cubic B-splines.

    ``t`` is a clamped cubic knot vector (4 repeats at each end). Cell c is the knot
    interval [t[c+3], t[c+4]]; on it B_{c+j}(x) = sum_a M[c, j, a] u^a with
    u = (x - t[c+3]) / (t[c+4] - t[c+3]). The Cox-de Boor recursion is carried out
    on polynomials in u, so no linear system is solved.
    """
    t = np.asarray(t, dtype=np.float64)
    nc = len(t) - 7
    c = np.arange(nc)
    ll = c + 3
    e = t[ll]
    w = t[ll + 1] - e
    # N[k][i] for i = l-k .. l stored at slot i - (l - k): polynomials (nc, 4)
    prev = np.zeros((nc, 1, 4))
    prev[:, 0, 0] = 1.0
    for k in range(1, 4):
        cur = np.zeros((nc, k + 1, 4))
        for s in range(k + 1):
            i = ll - k + s
            # left term: (x - t_i) / (t_{i+k} - t_i) * N_{i,k-1}; N_{i,k-1} is slot s-1 of prev
            if s >= 1:
                den = t[i + k] - t[i]
                ok = den > 0
                a0 = np.where(ok, (e - t[i]) / np.where(ok, den, 1.0), 0.0)
                a1 = np.where(ok, w / np.where(ok, den, 1.0), 0.0)
                p = prev[:, s - 1, :]
                cur[:, s, :] += a0[:, None] * p
                cur[:, s, 1:] += a1[:, None] * p[:, :-1]
            # right term: (t_{i+k+1} - x) / (t_{i+k+1} - t_{i+1}) * N_{i+1,k-1}; slot s of prev
            if s <= k - 1:
                den = t[i + k + 1] - t[i + 1]
                ok = den > 0
                b0 = np.where(ok, (t[i + k + 1] - e) / np.where(ok, den, 1.0), 0.0)
                b1 = np.where(ok, -w / np.where(ok, den, 1.0), 0.0)
                p = prev[:, s, :]
                cur[:, s, :] += b0[:, None] * p
                cur[:, s, 1:] += b1[:, None] * p[:, :-1]
        prev = cur
    edges = np.concatenate([t[3:3 + nc], t[3 + nc:4 + nc]])
    return np.ascontiguousarray(edges), np.ascontiguousarray(prev)


# _BINRATIO[n, i, a] = C(i, a) / C(n, a): monomial -> Bernstein coefficients of degree n on [0, 1]
_BINRATIO = np.zeros((4, 4, 4))
for _n in range(4):
    for _i in range(_n + 1):
        for _a in range(_i + 1):
            _BINRATIO[_n, _i, _a] = math.comb(_i, _a) / math.comb(_n, _a)
del _n, _i, _a

# monomial -> Bernstein on [0, 1] (degree 3): b_i = sum_{a <= i} C(i, a) / C(3, a) p_a
_TO_BERNSTEIN = np.array([[1.0, 0.0, 0.0, 0.0],
                          [1.0, 1.0 / 3.0, 0.0, 0.0],
                          [1.0, 2.0 / 3.0, 1.0 / 3.0, 0.0],
                          [1.0, 1.0, 1.0, 1.0]])


def spline_cells(data: RasterData, ix, iy) -> np.ndarray:
    """Monomial coefficients P (..., 4, 4) of spline cells (ix, iy): h = sum_ab P[a, b] u^a v^b."""
    ix = np.asarray(ix)
    iy = np.asarray(iy)
    jj = np.arange(4)
    sub = data.coef[(ix[..., None] + jj)[..., :, None], (iy[..., None] + jj)[..., None, :]]  # (..., 4, 4)
    return np.einsum("...ja,...jk,...kb->...ab", data.mx[ix], sub, data.my[iy], optimize=True)


def subbox_edges(edges: np.ndarray, sub: int) -> np.ndarray:
    """The edges of the spline cells split ``sub`` times each: the sub-boxes of the bound tables."""
    edges = np.asarray(edges)
    frac = np.arange(sub) / sub
    return np.concatenate([(edges[:-1, None] + np.diff(edges)[:, None] * frac[None, :]).ravel(), edges[-1:]])


def _bernstein_of(P: np.ndarray) -> np.ndarray:
    return np.einsum("ia,...ab,jb->...ij", _TO_BERNSTEIN, P, _TO_BERNSTEIN, optimize=True)


# -- compiled evaluation ------------------------------------------------------------------------------
@njit(cache=True)
def _locate(edges, d, x):
    """(cell, u in [0, 1], du/dx) of x; outside the edges u is clamped and du/dx = 0."""
    n = edges.shape[0] - 1
    if x < edges[0]:
        return 0, 0.0, 0.0
    if x > edges[n]:
        return n - 1, 1.0, 0.0
    t = (x - edges[0]) / d
    if not (t < n + 3.0):  # NaN, or past the grid (rounding): the last cell
        t = n + 3.0
    k = int(t)
    c = k - 1
    if c < 0:
        c = 0
    if c > n - 1:
        c = n - 1
    while c > 0 and x < edges[c]:
        c -= 1
    while c < n - 1 and x >= edges[c + 1]:
        c += 1
    w = edges[c + 1] - edges[c]
    u = (x - edges[c]) / w
    if u > 1.0:
        u = 1.0
    return c, u, 1.0 / w


@njit(cache=True)
def _basis(m, c, u):
    """Values, first and second u-derivatives of the 4 basis cubics of cell c at u."""
    v0 = m[c, 0, 0] + u * (m[c, 0, 1] + u * (m[c, 0, 2] + u * m[c, 0, 3]))
    v1 = m[c, 1, 0] + u * (m[c, 1, 1] + u * (m[c, 1, 2] + u * m[c, 1, 3]))
    v2 = m[c, 2, 0] + u * (m[c, 2, 1] + u * (m[c, 2, 2] + u * m[c, 2, 3]))
    v3 = m[c, 3, 0] + u * (m[c, 3, 1] + u * (m[c, 3, 2] + u * m[c, 3, 3]))
    d0 = m[c, 0, 1] + u * (2.0 * m[c, 0, 2] + u * 3.0 * m[c, 0, 3])
    d1 = m[c, 1, 1] + u * (2.0 * m[c, 1, 2] + u * 3.0 * m[c, 1, 3])
    d2 = m[c, 2, 1] + u * (2.0 * m[c, 2, 2] + u * 3.0 * m[c, 2, 3])
    d3 = m[c, 3, 1] + u * (2.0 * m[c, 3, 2] + u * 3.0 * m[c, 3, 3])
    s0 = 2.0 * m[c, 0, 2] + 6.0 * u * m[c, 0, 3]
    s1 = 2.0 * m[c, 1, 2] + 6.0 * u * m[c, 1, 3]
    s2 = 2.0 * m[c, 2, 2] + 6.0 * u * m[c, 2, 3]
    s3 = 2.0 * m[c, 3, 2] + 6.0 * u * m[c, 3, 3]
    return v0, v1, v2, v3, d0, d1, d2, d3, s0, s1, s2, s3


@njit(cache=True)
def _row(coef, i, cj, by):
    """Row i of the cell's coefficients against the y basis: (value, d/dv, d2/dv2) sums."""
    a = coef[i, cj]
    b = coef[i, cj + 1]
    c = coef[i, cj + 2]
    e = coef[i, cj + 3]
    return (a * by[0] + b * by[1] + c * by[2] + e * by[3],
            a * by[4] + b * by[5] + c * by[6] + e * by[7],
            a * by[8] + b * by[9] + c * by[10] + e * by[11])


@njit(cache=True)
def _combine(coef, ci, cj, bx, by):
    """(h, h_u, h_v, h_uu, h_uv, h_vv) of the cell (ci, cj) from the basis tuples."""
    p0, q0, s0 = _row(coef, ci, cj, by)
    p1, q1, s1 = _row(coef, ci + 1, cj, by)
    p2, q2, s2 = _row(coef, ci + 2, cj, by)
    p3, q3, s3 = _row(coef, ci + 3, cj, by)
    h = bx[0] * p0 + bx[1] * p1 + bx[2] * p2 + bx[3] * p3
    hu = bx[4] * p0 + bx[5] * p1 + bx[6] * p2 + bx[7] * p3
    huu = bx[8] * p0 + bx[9] * p1 + bx[10] * p2 + bx[11] * p3
    hv = bx[0] * q0 + bx[1] * q1 + bx[2] * q2 + bx[3] * q3
    huv = bx[4] * q0 + bx[5] * q1 + bx[6] * q2 + bx[7] * q3
    hvv = bx[0] * s0 + bx[1] * s1 + bx[2] * s2 + bx[3] * s3
    return h, hu, hv, huu, huv, hvv


@njit(cache=True)
def _values(m, c, u):
    return (m[c, 0, 0] + u * (m[c, 0, 1] + u * (m[c, 0, 2] + u * m[c, 0, 3])),
            m[c, 1, 0] + u * (m[c, 1, 1] + u * (m[c, 1, 2] + u * m[c, 1, 3])),
            m[c, 2, 0] + u * (m[c, 2, 1] + u * (m[c, 2, 2] + u * m[c, 2, 3])),
            m[c, 3, 0] + u * (m[c, 3, 1] + u * (m[c, 3, 2] + u * m[c, 3, 3])))


@njit(cache=True)
def _sh(cx, cy, mx, my, coef, dx, dy, x, y):
    """The raw spline (clamped outside the posts), no sea clip."""
    ci, u, _sx = _locate(cx, dx, x)
    cj, v, _sy = _locate(cy, dy, y)
    a0, a1, a2, a3 = _values(mx, ci, u)
    w0, w1, w2, w3 = _values(my, cj, v)
    c = coef
    return (a0 * (c[ci, cj] * w0 + c[ci, cj + 1] * w1 + c[ci, cj + 2] * w2 + c[ci, cj + 3] * w3)
            + a1 * (c[ci + 1, cj] * w0 + c[ci + 1, cj + 1] * w1 + c[ci + 1, cj + 2] * w2 + c[ci + 1, cj + 3] * w3)
            + a2 * (c[ci + 2, cj] * w0 + c[ci + 2, cj + 1] * w1 + c[ci + 2, cj + 2] * w2 + c[ci + 2, cj + 3] * w3)
            + a3 * (c[ci + 3, cj] * w0 + c[ci + 3, cj + 1] * w1 + c[ci + 3, cj + 2] * w2 + c[ci + 3, cj + 3] * w3))


@njit(cache=True)
def _sd(cx, cy, mx, my, coef, dx, dy, x, y):
    """Raw spline height, gradient and Hessian (x, y in metres; 0 across the clamped border)."""
    ci, u, sx = _locate(cx, dx, x)
    cj, v, sy = _locate(cy, dy, y)
    return _derivs_at(mx, my, coef, ci, cj, u, v, sx, sy)


@njit(cache=True)
def _derivs_at(mx, my, coef, ci, cj, u, v, sx, sy):
    bx = _basis(mx, ci, u)
    by = _basis(my, cj, v)
    h, hu, hv, huu, huv, hvv = _combine(coef, ci, cj, bx, by)
    return h, hu * sx, hv * sy, huu * sx * sx, huv * sx * sy, hvv * sy * sy


@njit(cache=True)
def _surface_height(d, x, y):
    h = _sh(d.cx, d.cy, d.mx, d.my, d.coef, d.dx, d.dy, x, y)
    if d.sea and h < 0.0:
        return 0.0
    return h


@njit(cache=True)
def _surface_grad(d, x, y):
    h, hx, hy, _a, _b, _c = _sd(d.cx, d.cy, d.mx, d.my, d.coef, d.dx, d.dy, x, y)
    if d.sea and h < 0.0:
        return 0.0, 0.0, 0.0
    return h, hx, hy


@njit(cache=True)
def _heights_of(d, x, y, out):
    for k in range(x.shape[0]):
        out[k] = _surface_height(d, x[k], y[k])


@njit(cache=True)
def _grads_of(d, x, y, gx, gy):
    for k in range(x.shape[0]):
        _h, a, b = _surface_grad(d, x[k], y[k])
        gx[k] = a
        gy[k] = b


@njit(cache=True)
def _grid_of(d, xs, ys, out):
    for i in range(xs.shape[0]):
        for j in range(ys.shape[0]):
            out[i, j] = _surface_height(d, xs[i], ys[j])


# -- the nearest surface point: branch and bound over spline cells -------------------------------------
_MAX_DEPTH = 24      # splits of one box (a 90 m cell: boxes down to ~5 um)
_MAX_BOXES = 20000   # boxes examined in one search; the rest contribute their lower bounds
_SLACK_M = 2e-7     # a convex box is settled once its minimum is known to this (in distance, ~m)
_CONVEX_MARGIN = 1e-12
_ROUND = 64.0 * 2.0 ** -52   # rounding allowance per unit of sum |P| (generous)


@njit(cache=True)
def _cell_poly(mx, my, coef, ci, cj, P, Q):
    """Monomial coefficients of the bicubic on cell (ci, cj): h = sum P[a, b] u^a v^b; returns
    sum |P| (the scale of its rounding errors)."""
    for j in range(4):
        for b in range(4):
            s = 0.0
            for k in range(4):
                s += coef[ci + j, cj + k] * my[cj, k, b]
            Q[j, b] = s
    tot = 0.0
    for a in range(4):
        for b in range(4):
            s = 0.0
            for j in range(4):
                s += mx[ci, j, a] * Q[j, b]
            P[a, b] = s
            tot += abs(s)
    return tot


@njit(cache=True)
def _box_poly(P, ua, la, va, lb, W, T):
    """T: the cell polynomial P in the box's own coordinates, u = ua + la s, v = va + lb t
    (s, t in [0, 1]); its coefficient [j, k] carries the factor la^j lb^k."""
    for j in range(4):
        for b in range(4):
            s = 0.0
            for deg in range(j, 4):
                cnk = 1.0 if (j == 0 or j == deg) else (2.0 if deg == 2 else 3.0)
                s += cnk * ua ** (deg - j) * P[deg, b]
            W[j, b] = s * la ** j
    for j in range(4):
        for k in range(4):
            s = 0.0
            for deg in range(k, 4):
                cnk = 1.0 if (k == 0 or k == deg) else (2.0 if deg == 2 else 3.0)
                s += cnk * va ** (deg - k) * W[j, deg]
            T[j, k] = s * lb ** k


@njit(cache=True)
def _bern_range(C, n, m, W):
    """(min, max) of the Bernstein coefficients of sum_{a <= n, b <= m} C[a, b] s^a t^b on [0, 1]^2:
    bounds of the polynomial there. b_i = sum_{a <= i} C(i, a) / C(n, a) p_a per axis."""
    for b in range(m + 1):
        for i in range(n + 1):
            s = 0.0
            for a in range(i + 1):
                s += _BINRATIO[n, i, a] * C[a, b]
            W[i, b] = s
    lo = np.inf
    hi = -np.inf
    for i in range(n + 1):
        for k in range(m + 1):
            s = 0.0
            for b in range(k + 1):
                s += _BINRATIO[m, k, b] * W[i, b]
            lo = min(lo, s)
            hi = max(hi, s)
    return lo, hi


@njit(cache=True)
def _box_bounds(T, la, lb, wcx, wcy, scale, out, C, W):
    """Bounds over the box of h, h_x, h_y, h_xx, h_xy, h_yy, as (lo, hi) pairs into ``out``, from
    the box polynomial T (la, lb: the box's share of the cell, 0 along a clamped axis; wcx, wcy:
    the cell's widths in metres; scale: sum |P| of the cell, for the rounding allowance).
    Each derivative is bounded from its own polynomial, so there is no cancellation: the
    allowances do not grow as boxes shrink."""
    e = _ROUND * scale
    lo, hi = _bern_range(T, 3, 3, W)
    out[0] = lo - e
    out[1] = hi + e
    for q in range(2, 12):
        out[q] = 0.0
    if la > 0.0:
        # h_s = sum j T[j, k] s^(j-1) t^k; h_x = h_s / (la wcx)
        for j in range(3):
            for k in range(4):
                C[j, k] = (j + 1) * T[j + 1, k]
        lo, hi = _bern_range(C, 2, 3, W)
        f = 1.0 / (la * wcx)
        out[2] = lo * f - 16.0 * e / wcx
        out[3] = hi * f + 16.0 * e / wcx
        for j in range(2):
            for k in range(4):
                C[j, k] = (j + 2) * (j + 1) * T[j + 2, k]
        lo, hi = _bern_range(C, 1, 3, W)
        f = 1.0 / (la * wcx) ** 2
        out[6] = lo * f - 64.0 * e / (wcx * wcx)
        out[7] = hi * f + 64.0 * e / (wcx * wcx)
    if lb > 0.0:
        for j in range(4):
            for k in range(3):
                C[j, k] = (k + 1) * T[j, k + 1]
        lo, hi = _bern_range(C, 3, 2, W)
        f = 1.0 / (lb * wcy)
        out[4] = lo * f - 16.0 * e / wcy
        out[5] = hi * f + 16.0 * e / wcy
        for j in range(4):
            for k in range(2):
                C[j, k] = (k + 2) * (k + 1) * T[j, k + 2]
        lo, hi = _bern_range(C, 3, 1, W)
        f = 1.0 / (lb * wcy) ** 2
        out[10] = lo * f - 64.0 * e / (wcy * wcy)
        out[11] = hi * f + 64.0 * e / (wcy * wcy)
    if la > 0.0 and lb > 0.0:
        for j in range(3):
            for k in range(3):
                C[j, k] = (j + 1) * (k + 1) * T[j + 1, k + 1]
        lo, hi = _bern_range(C, 2, 2, W)
        f = 1.0 / (la * wcx * lb * wcy)
        out[8] = lo * f - 64.0 * e / (wcx * wcy)
        out[9] = hi * f + 64.0 * e / (wcx * wcy)


@njit(cache=True)
def _lo_prod(alo, ahi, blo, bhi):
    return min(alo * blo, alo * bhi, ahi * blo, ahi * bhi)


@njit(cache=True)
def _convex_margin(bd, pz):
    """A lower bound over the box of the determinant (when the diagonal is positive) of
    I + grad h grad h^T + (h - pz) Hess h, half the Hessian of the squared distance to p:
    positive means the squared distance is strictly convex on the box."""
    rlo = bd[0] - pz
    rhi = bd[1] - pz
    gxlo = bd[2]
    gxhi = bd[3]
    gylo = bd[4]
    gyhi = bd[5]
    sx = 0.0 if (gxlo <= 0.0 <= gxhi) else min(gxlo * gxlo, gxhi * gxhi)
    sy = 0.0 if (gylo <= 0.0 <= gyhi) else min(gylo * gylo, gyhi * gyhi)
    a11 = 1.0 + sx + _lo_prod(rlo, rhi, bd[6], bd[7])
    a22 = 1.0 + sy + _lo_prod(rlo, rhi, bd[10], bd[11])
    c_lo = _lo_prod(gxlo, gxhi, gylo, gyhi) + _lo_prod(rlo, rhi, bd[8], bd[9])
    c_hi = -_lo_prod(-gxlo, -gxhi, gylo, gyhi) - _lo_prod(-rlo, -rhi, bd[8], bd[9])
    a12 = max(abs(c_lo), abs(c_hi))
    if a11 <= 0.0 or a22 <= 0.0:
        return min(a11, a22)
    return a11 * a22 - a12 * a12


@njit(cache=True)
def _local(cx, cy, ci, cj, ox, oy, x, y):
    """(u, du/dx, v, dv/dy) of (x, y) in cell (ci, cj); a clamped axis has derivative 0."""
    w = cx[ci + 1] - cx[ci]
    u = min(1.0, max(0.0, (x - cx[ci]) / w))
    sx = 0.0 if ox else 1.0 / w
    w2 = cy[cj + 1] - cy[cj]
    v = min(1.0, max(0.0, (y - cy[cj]) / w2))
    sy = 0.0 if oy else 1.0 / w2
    return u, sx, v, sy


@njit(cache=True)
def _f_in(cx, cy, mx, my, coef, ci, cj, ox, oy, clip, px, py, pz, x, y):
    """|p - (x, y, s(x, y))|^2 with s evaluated on cell (ci, cj) (clipped at 0 when ``clip``)."""
    u, _sx, v, _sy = _local(cx, cy, ci, cj, ox, oy, x, y)
    a0, a1, a2, a3 = _values(mx, ci, u)
    w0, w1, w2, w3 = _values(my, cj, v)
    c = coef
    h = (a0 * (c[ci, cj] * w0 + c[ci, cj + 1] * w1 + c[ci, cj + 2] * w2 + c[ci, cj + 3] * w3)
         + a1 * (c[ci + 1, cj] * w0 + c[ci + 1, cj + 1] * w1 + c[ci + 1, cj + 2] * w2 + c[ci + 1, cj + 3] * w3)
         + a2 * (c[ci + 2, cj] * w0 + c[ci + 2, cj + 1] * w1 + c[ci + 2, cj + 2] * w2 + c[ci + 2, cj + 3] * w3)
         + a3 * (c[ci + 3, cj] * w0 + c[ci + 3, cj + 1] * w1 + c[ci + 3, cj + 2] * w2 + c[ci + 3, cj + 3] * w3))
    if clip and h < 0.0:
        h = 0.0
    return (x - px) ** 2 + (y - py) ** 2 + (h - pz) ** 2


@njit(cache=True)
def _pg(px, py, pz, xa, xb, ya, yb, u, v, h, hx, hy):
    """Half the gradient of f = |p - (u, v, s(u, v))|^2 and its projection on the box (components
    at a bound with the gradient pointing out of the box are 0)."""
    r = h - pz
    gu = (u - px) + r * hx
    gv = (v - py) + r * hy
    pgu = 0.0 if ((u <= xa and gu > 0.0) or (u >= xb and gu < 0.0)) else gu
    pgv = 0.0 if ((v <= ya and gv > 0.0) or (v >= yb and gv < 0.0)) else gv
    return gu, gv, pgu, pgv


@njit(cache=True)
def _newton(cx, cy, mx, my, coef, dx, dy, ci, cj, ox, oy, px, py, pz, xa, xb, ya, yb, u, v, max_iter):
    """Projected Newton on f = |p - (x, y, s(x, y))|^2 over the box [xa, xb] x [ya, yb] from (u, v).

    With ci >= 0 the surface is the polynomial of cell (ci, cj) (clamped axes ox, oy);
    with ci < 0 it is the spline located point by point. Returns (u, v, f, pgu, pgv) with the
    projected half-gradient at the end point: for f convex on the box,
    f(u, v) - min f <= 2 (|pgu| (xb - xa) + |pgv| (yb - ya))."""
    if ci >= 0:
        lu, sx, lv, sy = _local(cx, cy, ci, cj, ox, oy, u, v)
        h, hx, hy, hxx, hxy, hyy = _derivs_at(mx, my, coef, ci, cj, lu, lv, sx, sy)
    else:
        h, hx, hy, hxx, hxy, hyy = _sd(cx, cy, mx, my, coef, dx, dy, u, v)
    f = (u - px) ** 2 + (v - py) ** 2 + (h - pz) ** 2
    gu, gv, pgu, pgv = _pg(px, py, pz, xa, xb, ya, yb, u, v, h, hx, hy)
    for _ in range(max_iter):
        pn = abs(pgu) + abs(pgv)
        # stationary to rounding: |p - s| is known to ~1e-14 of itself, its gradient no better
        if pn <= 1e-13 * (1.0 + math.sqrt(f)):
            break
        fix_u = pgu == 0.0
        fix_v = pgv == 0.0
        r = h - pz
        a11 = 1.0 + hx * hx + r * hxx
        a12 = hx * hy + r * hxy
        a22 = 1.0 + hy * hy + r * hyy
        if fix_u:
            du = 0.0
            dv = -gv / (a22 if a22 > 0.0 else 1.0 + hy * hy)
        elif fix_v:
            dv = 0.0
            du = -gu / (a11 if a11 > 0.0 else 1.0 + hx * hx)
        else:
            det = a11 * a22 - a12 * a12
            if a11 <= 0.0 or det <= 1e-12 * (1.0 + abs(a11 * a22)):
                a11 = 1.0 + hx * hx
                a12 = hx * hy
                a22 = 1.0 + hy * hy
                det = a11 * a22 - a12 * a12
            du = -(a22 * gu - a12 * gv) / det
            dv = -(-a12 * gu + a11 * gv) / det
        step = 1.0
        accepted = False
        dn = abs(du) + abs(dv)
        for _ls in range(30):
            if step * dn <= 1e-13 * (1.0 + abs(u) + abs(v)):
                break  # the step no longer moves the point
            nu = min(xb, max(xa, u + step * du))
            nv = min(yb, max(ya, v + step * dv))
            if ci >= 0:
                lu, sx, lv, sy = _local(cx, cy, ci, cj, ox, oy, nu, nv)
                nh, nhx, nhy, nhxx, nhxy, nhyy = _derivs_at(mx, my, coef, ci, cj, lu, lv, sx, sy)
            else:
                nh, nhx, nhy, nhxx, nhxy, nhyy = _sd(cx, cy, mx, my, coef, dx, dy, nu, nv)
            nf = (nu - px) ** 2 + (nv - py) ** 2 + (nh - pz) ** 2
            ngu, ngv, npgu, npgv = _pg(px, py, pz, xa, xb, ya, yb, nu, nv, nh, nhx, nhy)
            # descent; or, at the rounding floor of f, a full step that shrinks the gradient
            if nf < f or (step == 1.0 and nf <= f * (1.0 + 1e-14) and abs(npgu) + abs(npgv) < 0.5 * pn):
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        u = nu
        v = nv
        f = nf
        h = nh
        hx = nhx
        hy = nhy
        hxx = nhxx
        hxy = nhxy
        hyy = nhyy
        gu = ngu
        gv = ngv
        pgu = npgu
        pgv = npgv
    return u, v, f, pgu, pgv


@njit(cache=True)
def _intervals(edges, dd, lo, hi, out_a, out_b, out_c, out_o, p):
    """Split [lo, hi] at the cell edges: (start, end, cell, clamped) per piece; returns the count.
    A clamped piece (outside the posts) is shrunk to the point nearest p: there the surface does
    not depend on this coordinate, so the squared distance is least there."""
    n = edges.shape[0] - 1
    m = 0
    if lo < edges[0]:
        x = min(max(p, lo), min(hi, edges[0]))
        out_a[m] = x
        out_b[m] = x
        out_c[m] = 0
        out_o[m] = True
        m += 1
    a = max(lo, edges[0])
    b = min(hi, edges[n])
    if a <= b:
        c0 = _locate(edges, dd, a)[0]
        c1 = _locate(edges, dd, b)[0]
        if c1 > c0 and b <= edges[c1]:
            c1 -= 1
        for c in range(c0, c1 + 1):
            out_a[m] = max(a, edges[c])
            out_b[m] = min(b, edges[c + 1])
            out_c[m] = c
            out_o[m] = False
            m += 1
    if hi > edges[n]:
        x = max(min(p, hi), max(lo, edges[n]))
        out_a[m] = x
        out_b[m] = x
        out_c[m] = n - 1
        out_o[m] = True
        m += 1
    return m


@njit(cache=True)
def _rect_d2(px, py, xa, xb, ya, yb):
    ex = max(0.0, xa - px, px - xb)
    ey = max(0.0, ya - py, py - yb)
    return ex * ex + ey * ey


# a box record: xa, xb, ya, yb, ci, cj, ox, oy, depth, lower bound
_R_LB = 9


@njit(cache=True)
def _heap_push(heap, n, pool, idx):
    """Insert record ``idx`` into the min-heap heap[:n] keyed on pool[., _R_LB]; returns n + 1."""
    key = pool[idx, _R_LB]
    i = n
    while i > 0:
        parent = (i - 1) >> 1
        if pool[heap[parent], _R_LB] <= key:
            break
        heap[i] = heap[parent]
        i = parent
    heap[i] = idx
    return n + 1


@njit(cache=True)
def _heap_pop(heap, n, pool):
    """Remove the smallest record; returns (its index, n - 1)."""
    top = heap[0]
    n -= 1
    if n > 0:
        last = heap[n]
        key = pool[last, _R_LB]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= n:
                break
            if c + 1 < n and pool[heap[c + 1], _R_LB] < pool[heap[c], _R_LB]:
                c += 1
            if pool[heap[c], _R_LB] >= key:
                break
            heap[i] = heap[c]
            i = c
        heap[i] = last
    return top, n


@njit(cache=True)
def _search(cx, cy, mx, my, coef, dx, dy, hlo, hhi, px, py, pz, radius, clip, cut2):
    """Best-first branch and bound for the nearest point of the surface (clipped at 0 with
    ``clip``) to p over the square of half-width ``radius`` around (px, py). Squared distances
    at or above ``cut2`` need not be exact (the caller takes the minimum with them). Returns
    (u, v, d): d is the minimum over the square whenever that is below sqrt(cut2), and never
    more than it."""
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz) and math.isfinite(radius)):
        return px, py, np.nan
    h0 = _sh(cx, cy, mx, my, coef, dx, dy, px, py)
    if clip and h0 < 0.0:
        h0 = 0.0
    best = (h0 - pz) ** 2
    bu = px
    bv = py
    if radius <= 0.0:
        return bu, bv, math.sqrt(best)
    lo_x = px - radius
    hi_x = px + radius
    lo_y = py - radius
    hi_y = py + radius
    if not clip:
        # (run-time values, not literals: every literal argument compiles its own specialisation of the
        # whole call chain below, seconds of a cold first call)
        u, v, f, _a, _b = _newton(cx, cy, mx, my, coef, dx, dy, np.int64(-1), np.int64(-1), np.bool_(False),
                                  np.bool_(False), px, py, pz, lo_x, hi_x, lo_y, hi_y, px, py, np.int64(12))
        if f < best:
            best = f
            bu = u
            bv = v
    # the initial boxes: the cells (and border strips) meeting the square
    ncx = cx.shape[0] - 1
    ncy = cy.shape[0] - 1
    kx = int(min(float(ncx), 2.0 * radius / dx + 3.0)) + 2
    ky = int(min(float(ncy), 2.0 * radius / dy + 3.0)) + 2
    # the pieces along x and y, in two blocks (few allocations: this runs ~1e5 times a grid)
    fbuf = np.empty((4, max(kx, ky)))
    ibuf = np.empty((2, max(kx, ky)), dtype=np.int64)
    bbuf = np.empty((2, max(kx, ky)), dtype=np.bool_)
    xa = fbuf[0]
    xb = fbuf[1]
    ya = fbuf[2]
    yb = fbuf[3]
    xc = ibuf[0]
    yc = ibuf[1]
    xo = bbuf[0]
    yo = bbuf[1]
    nxi = _intervals(cx, dx, lo_x, hi_x, xa, xb, xc, xo, px)
    nyi = _intervals(cy, dy, lo_y, hi_y, ya, yb, yc, yo, py)
    cap = nxi * nyi + 64
    pool = np.empty((cap, 10))
    hf = np.empty((2, cap), dtype=np.int64)
    heap = hf[0]
    free = hf[1]
    nfree = 0
    used = np.int64(0)  # (not literals: see _newton's first call)
    nheap = np.int64(0)
    thr = min(best, cut2)
    # coarse bounds from the cells' precomputed height bounds
    for i in range(nxi):
        for j in range(nyi):
            lo = hlo[xc[i], yc[j]]
            hi = hhi[xc[i], yc[j]]
            if clip:
                lo = max(lo, 0.0)
                hi = max(hi, 0.0)
            dz = max(0.0, lo - pz, pz - hi)
            lb = _rect_d2(px, py, xa[i], xb[i], ya[j], yb[j]) + dz * dz
            if lb >= thr:
                continue
            k = used
            used += 1
            pool[k, 0] = xa[i]
            pool[k, 1] = xb[i]
            pool[k, 2] = ya[j]
            pool[k, 3] = yb[j]
            pool[k, 4] = xc[i]
            pool[k, 5] = yc[j]
            pool[k, 6] = 1.0 if xo[i] else 0.0
            pool[k, 7] = 1.0 if yo[j] else 0.0
            pool[k, 8] = 0.0
            pool[k, _R_LB] = lb
            nheap = _heap_push(heap, nheap, pool, k)
    work = np.empty((5, 4, 4))
    P = work[0]
    Q = work[1]
    T = work[2]
    C = work[3]
    W = work[4]
    bd = np.empty(12)
    pci = -1
    pcj = -1
    scale = 0.0
    floor = np.inf
    examined = 0
    while nheap > 0:
        thr = min(best, cut2)
        k, nheap = _heap_pop(heap, nheap, pool)
        lb0 = pool[k, _R_LB]
        free[nfree] = k
        nfree += 1
        if lb0 >= thr:
            break  # best first: every other open box is bounded at least as high
        examined += 1
        if examined > _MAX_BOXES:
            floor = min(floor, lb0)
            break
        x0b = pool[k, 0]
        x1b = pool[k, 1]
        y0b = pool[k, 2]
        y1b = pool[k, 3]
        ci = int(pool[k, 4])
        cj = int(pool[k, 5])
        ox = pool[k, 6] != 0.0
        oy = pool[k, 7] != 0.0
        depth = int(pool[k, 8])
        if ci != pci or cj != pcj:
            scale = _cell_poly(mx, my, coef, ci, cj, P, Q)
            pci = ci
            pcj = cj
        ex0 = cx[ci]
        wcx = cx[ci + 1] - ex0
        ey0 = cy[cj]
        wcy = cy[cj + 1] - ey0
        ua = min(1.0, max(0.0, (x0b - ex0) / wcx))
        va = min(1.0, max(0.0, (y0b - ey0) / wcy))
        la = 0.0 if ox else min(1.0, max(0.0, (x1b - ex0) / wcx)) - ua
        lb_ = 0.0 if oy else min(1.0, max(0.0, (y1b - ey0) / wcy)) - va
        _box_poly(P, ua, la, va, lb_, W, T)
        _box_bounds(T, la, lb_, wcx, wcy, scale, bd, C, W)
        hlo = bd[0]
        hhi = bd[1]
        dxy2 = _rect_d2(px, py, x0b, x1b, y0b, y1b)
        clo = hlo
        chi = hhi
        if clip:
            clo = max(clo, 0.0)
            chi = max(chi, 0.0)
        dz = max(0.0, clo - pz, pz - chi)
        lb = max(lb0, dxy2 + dz * dz)
        if lb >= thr:
            continue
        if not clip:
            # a tighter bound on a slope: the surface over the box lies in the slab between two
            # planes parallel to the box polynomial's linear part; p is at least as far as the slab
            t00 = T[0, 0]
            t10 = T[1, 0]
            t01 = T[0, 1]
            T[0, 0] = 0.0
            T[1, 0] = 0.0
            T[0, 1] = 0.0
            elo, ehi = _bern_range(T, 3, 3, W)
            T[0, 0] = t00
            T[1, 0] = t10
            T[0, 1] = t01
            e = _ROUND * scale
            gx = t10 / (la * wcx) if la > 0.0 else 0.0
            gy = t01 / (lb_ * wcy) if lb_ > 0.0 else 0.0
            zl = t00 + gx * (px - x0b) + gy * (py - y0b)
            ds = max(0.0, pz - (zl + ehi + e), (zl + elo - e) - pz)
            if ds > 0.0:
                lb = max(lb, ds * ds / (1.0 + gx * gx + gy * gy))
                if lb >= thr:
                    continue
        if clip and hhi <= 0.0:
            # all sea: the plane z = 0, nearest at the box point nearest (px, py)
            f = dxy2 + pz * pz
            if f < best:
                best = f
                bu = min(x1b, max(x0b, px))
                bv = min(y1b, max(y0b, py))
            continue
        if not (clip and hlo < 0.0) and _convex_margin(bd, pz) > _CONVEX_MARGIN:
            # convex on the box: its minimum by projected Newton from the better of the box
            # point nearest the best so far and the box centre
            su = min(x1b, max(x0b, bu))
            sv = min(y1b, max(y0b, bv))
            mu = 0.5 * (x0b + x1b)
            mv = 0.5 * (y0b + y1b)
            if _f_in(cx, cy, mx, my, coef, ci, cj, ox, oy, np.bool_(False), px, py, pz, mu, mv) < \
                    _f_in(cx, cy, mx, my, coef, ci, cj, ox, oy, np.bool_(False), px, py, pz, su, sv):
                su = mu
                sv = mv
            u, v, f, pgu, pgv = _newton(cx, cy, mx, my, coef, dx, dy, ci, cj, ox, oy, px, py, pz, x0b, x1b, y0b,
                                        y1b, su, sv, np.int64(60))
            if f < best:
                best = f
                bu = u
                bv = v
            # convexity: the box's minimum is at least f less this (0 at an exact KKT point)
            slack = 2.0 * (abs(pgu) * (x1b - x0b) + abs(pgv) * (y1b - y0b))
            if slack <= _SLACK_M * math.sqrt(f) + 1e-12:
                if f - slack < best:
                    floor = min(floor, f - slack)
                continue
        # not settled: a sample at the centre, then split
        mu = 0.5 * (x0b + x1b)
        mv = 0.5 * (y0b + y1b)
        f = _f_in(cx, cy, mx, my, coef, ci, cj, ox, oy, clip, px, py, pz, mu, mv)
        if f < best:
            best = f
            bu = mu
            bv = mv
        split_x = x1b > x0b
        split_y = y1b > y0b
        if depth >= _MAX_DEPTH or not (split_x or split_y):
            floor = min(floor, lb)
            continue
        thr = min(best, cut2)
        for sx_ in range(2 if split_x else 1):
            for sy_ in range(2 if split_y else 1):
                cx0 = (x0b if sx_ == 0 else mu) if split_x else x0b
                cx1 = (mu if sx_ == 0 else x1b) if split_x else x1b
                cy0 = (y0b if sy_ == 0 else mv) if split_y else y0b
                cy1 = (mv if sy_ == 0 else y1b) if split_y else y1b
                if lb >= thr:
                    continue
                if nfree > 0:
                    nfree -= 1
                    k2 = free[nfree]
                else:
                    if used == pool.shape[0]:
                        # grow the pool, the heap and the free list (doubling)
                        npool = np.empty((2 * used, 10))
                        # (element loops: a slice copy compiles numba's shape-mismatch message)
                        for r in range(used):
                            for c in range(10):
                                npool[r, c] = pool[r, c]
                        pool = npool
                        nh = np.empty(2 * used, dtype=np.int64)
                        for r in range(nheap):
                            nh[r] = heap[r]
                        heap = nh
                        free = np.empty(2 * used, dtype=np.int64)
                    k2 = used
                    used += 1
                pool[k2, 0] = cx0
                pool[k2, 1] = cx1
                pool[k2, 2] = cy0
                pool[k2, 3] = cy1
                pool[k2, 4] = ci
                pool[k2, 5] = cj
                pool[k2, 6] = 1.0 if ox else 0.0
                pool[k2, 7] = 1.0 if oy else 0.0
                pool[k2, 8] = depth + 1
                # the child's bound: the parent's, raised by its own rectangle's distance
                pool[k2, _R_LB] = max(lb, _rect_d2(px, py, cx0, cx1, cy0, cy1) + dz * dz)
                nheap = _heap_push(heap, nheap, pool, k2)
    dist2 = min(best, floor)
    return bu, bv, math.sqrt(dist2)


@njit(cache=True)
def _surface_foot(d, px, py, pz, radius):
    """Nearest point of the surface to p over the square of half-width ``radius`` (a superset of
    the disc: the minimum over it is the disc's whenever that is below ``radius``)."""
    cx = d.cx
    cy = d.cy
    mx = d.mx
    my = d.my
    coef = d.coef
    dx = d.dx
    dy = d.dy
    hlo = d.hlo
    hhi = d.hhi
    cut2 = radius * radius * (1.0 + 1e-9) + 1e-12
    if not d.sea:
        return _search(cx, cy, mx, my, coef, dx, dy, hlo, hhi, px, py, pz, radius, np.bool_(False), cut2)
    s0 = _sh(cx, cy, mx, my, coef, dx, dy, px, py)
    if pz >= max(s0, 0.0):
        # above the clipped surface: the region under it is the region under the spline joined with
        # z <= 0, so the distance is min(distance to the spline's surface, pz)
        cut = min(radius, pz)
        u, v, dd = _search(cx, cy, mx, my, coef, dx, dy, hlo, hhi, px, py, pz, radius, np.bool_(False),
                           cut * cut * (1.0 + 1e-9) + 1e-12)
        if pz <= dd:
            return px, py, pz
        return u, v, dd
    if s0 <= 0.0:
        # under the sea surface over seabed: the sea surface straight above is nearest (any land
        # point is at least as far as its height above p)
        return px, py, -pz
    return _search(cx, cy, mx, my, coef, dx, dy, hlo, hhi, px, py, pz, radius, np.bool_(True), cut2)


@njit(cache=True)
def _cell_tables(cx, cy, mx, my, coef, sub, sea, hlo, hhi, slope):
    """Per spline cell: bounds of the spline (hlo, hhi); per sub-box of a sub x sub split of each
    cell: an upper bound of |grad h| (slope, 0 where the sea clip flattens the whole sub-box).
    All from Bernstein coefficients, with the rounding allowance of :func:`_box_bounds`."""
    ncx = cx.shape[0] - 1
    ncy = cy.shape[0] - 1
    P = np.empty((4, 4))
    Q = np.empty((4, 4))
    T = np.empty((4, 4))
    C = np.empty((4, 4))
    W = np.empty((4, 4))
    bd = np.empty(12)
    step = 1.0 / sub
    for ci in range(ncx):
        wcx = cx[ci + 1] - cx[ci]
        for cj in range(ncy):
            wcy = cy[cj + 1] - cy[cj]
            scale = _cell_poly(mx, my, coef, ci, cj, P, Q)
            e = _ROUND * scale
            lo, hi = _bern_range(P, 3, 3, W)
            hlo[ci, cj] = lo - e
            hhi[ci, cj] = hi + e
            for a in range(sub):
                for b in range(sub):
                    _box_poly(P, a * step, step, b * step, step, W, T)
                    _box_bounds(T, step, step, wcx, wcy, scale, bd, C, W)
                    if sea and bd[1] <= 0.0:
                        g = 0.0
                    else:
                        gx = max(abs(bd[2]), abs(bd[3]))
                        gy = max(abs(bd[4]), abs(bd[5]))
                        g = math.sqrt(gx * gx + gy * gy)
                    slope[ci * sub + a, cj * sub + b] = g


# -- the terrain interface's primitives for RasterData ------------------------------------------------
def _is_raster_data(data) -> bool:
    return isinstance(data, types.BaseNamedTuple) and data.instance_class is RasterData


@overload(t_height, jit_options={"cache": True})
def _ov_height(data, x, y):
    if _is_raster_data(data):
        return lambda data, x, y: _surface_height(data, x, y)
    return None


@overload(t_height_grad, jit_options={"cache": True})
def _ov_height_grad(data, x, y):
    if _is_raster_data(data):
        return lambda data, x, y: _surface_grad(data, x, y)
    return None


@overload(t_foot, jit_options={"cache": True})
def _ov_foot(data, px, py, pz, radius, n_stencil):
    if _is_raster_data(data):
        return lambda data, px, py, pz, radius, n_stencil: _surface_foot(data, px, py, pz, radius)
    return None


# -- the terrain model ------------------------------------------------------------------------------
def _window_max(tab: np.ndarray, k: int, axis: int) -> np.ndarray:
    """out[i] = max(tab[i : i + k]) along ``axis`` (indices past the end clamped to the last)."""
    if k <= 1:
        return tab
    t = np.moveaxis(tab, axis, 0)
    n = t.shape[0]
    w = 1
    cur = t
    while 2 * w <= k:
        nxt = cur.copy()
        nxt[: n - w] = np.maximum(cur[: n - w], cur[w:])
        nxt[n - w:] = np.maximum(cur[n - w:], cur[n - 1:n])
        cur = nxt
        w *= 2
    shift = k - w
    out = cur.copy()
    if shift > 0:
        idx = np.minimum(np.arange(n) + shift, n - 1)
        out = np.maximum(cur, cur[idx])
    return np.moveaxis(out, 0, axis)


def _overlap_range(edges: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index range [a, b] of the intervals [edges[k], edges[k+1]] meeting [lo, hi] (clamped to the
    intervals that exist: a point outside them meets the border one)."""
    n = len(edges) - 1
    a = np.clip(np.searchsorted(edges[1:], lo, side="left"), 0, n - 1)
    b = np.clip(np.searchsorted(edges[:-1], hi, side="right") - 1, 0, n - 1)
    return a, np.maximum(a, b)


class RasterTerrain(TerrainModel):
    """Terrain from a grid of elevation posts: the bicubic interpolating spline through them.

    Parameters
    ----------
    heights : array_like, shape (nx, ny)
        Post elevations (m), ``heights[i, j]`` at (x0 + i dx, y0 + j dy): x east, y north.
        At least 4 posts per axis, all finite.
    x0, y0 : float
        World coordinates (m) of post (0, 0).
    dx, dy : float
        Post spacing (m).
    sea_surface : bool
        Clear ``max(spline, 0)`` (default): below 0 m the surface is the sea's.
    info : dict, optional
        Where the posts came from (file, CRS, window, resampling); shown, not compared.

    The reference semantics: ``RectBivariateSpline(posts_x, posts_y, posts_z, kx=3, ky=3, s=0)``
    (clamped outside the posts, as FITPACK evaluates), then ``max(., 0)`` with ``sea_surface``.
    """

    kind = "raster"

    def __init__(self, heights, x0: float, y0: float, dx: float, dy: float, sea_surface: bool = True,
                 info: dict | None = None) -> None:
        from scipy.interpolate import RectBivariateSpline

        z = np.ascontiguousarray(np.asarray(heights, dtype=np.float64))
        if z.ndim != 2 or z.shape[0] < 4 or z.shape[1] < 4:
            raise ValueError(f"heights must be a 2-D array of at least 4 x 4 posts, got shape {z.shape}")
        if not np.isfinite(z).all():
            raise ValueError("heights must be finite (fill or refuse nodata posts first)")
        for name, v in (("dx", dx), ("dy", dy)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite spacing, got {v!r}")
        self.x0, self.y0, self.dx, self.dy = float(x0), float(y0), float(dx), float(dy)
        self.sea_surface = bool(sea_surface)
        self.info = dict(info or {})
        nx, ny = z.shape
        self.posts_x = self.x0 + self.dx * np.arange(nx)
        self.posts_y = self.y0 + self.dy * np.arange(ny)
        self.posts_z = z
        for a in (self.posts_x, self.posts_y, self.posts_z):
            a.setflags(write=False)
        spl = RectBivariateSpline(self.posts_x, self.posts_y, z, kx=3, ky=3, s=0)
        tx, ty, c = spl.tck
        cx, mx = _basis_monomials(tx)
        cy, my = _basis_monomials(ty)
        coef = np.ascontiguousarray(np.asarray(c, dtype=np.float64).reshape(nx, ny))
        ncx, ncy = len(cx) - 1, len(cy) - 1
        # sub-boxes per cell side for the slope bounds: fine against the cells, bounded in count
        self._sub = 4 if ncx * ncy * 16 <= 4_000_000 else (2 if ncx * ncy * 4 <= 4_000_000 else 1)
        # The spline alone (what numpy code needs: Bernstein bounds, the validation's heights); the
        # compiled kernels' data adds per-cell bound tables, made by compiled code on first use, so
        # that loading a scenario compiles nothing (its start and goal are checked with the spline).
        empty = np.empty((0, 0))
        self.spline = RasterData(self.x0, self.y0, self.dx, self.dy, cx, cy, mx, my, coef, empty, empty,
                                 self.sea_surface)
        self._data = None
        self._slope_tab = None
        h = hashlib.sha256()
        h.update(np.array([nx, ny], dtype=np.int64).tobytes())
        h.update(np.array([self.x0, self.y0, self.dx, self.dy], dtype=np.float64).tobytes())
        h.update(b"sea" if self.sea_surface else b"raw")
        h.update(z.tobytes())
        self._digest = h.hexdigest()

    @property
    def data(self) -> RasterData:
        """What the compiled kernels get: the spline and its per-cell height bounds (made once)."""
        d = self._data
        if d is None:
            with _TABLES_LOCK:
                d = self._data
                if d is None:
                    d = self._make_tables()
        return d

    def _make_tables(self) -> RasterData:
        sp = self.spline
        ncx, ncy = len(sp.cx) - 1, len(sp.cy) - 1
        hlo = np.empty((ncx, ncy))
        hhi = np.empty((ncx, ncy))
        slope = np.empty((ncx * self._sub, ncy * self._sub))
        _cell_tables(sp.cx, sp.cy, sp.mx, sp.my, sp.coef, self._sub, self.sea_surface, hlo, hhi, slope)
        self._slope_tab = (slope, subbox_edges(sp.cx, self._sub), subbox_edges(sp.cy, self._sub))
        self._data = sp._replace(hlo=hlo, hhi=hhi)
        return self._data

    def height_light(self, x, y) -> np.ndarray:
        """h(x, y) from the spline's cell polynomials in numpy (no compiled kernel: what validating a
        scenario's start and goal uses); the same surface as :meth:`height` to ~1e-12 m."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        sp = self.spline

        def locate(edges, v):
            # as the kernels' _locate: clamped to the first and last cells outside the edges
            c = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, len(edges) - 2)
            return c, np.clip((v - edges[c]) / (edges[c + 1] - edges[c]), 0.0, 1.0)

        ci, u = locate(np.asarray(sp.cx), x.ravel())
        cj, v = locate(np.asarray(sp.cy), y.ravel())
        P = spline_cells(sp, ci, cj)
        pu = u[:, None] ** np.arange(4)
        pv = v[:, None] ** np.arange(4)
        h = np.einsum("na,nab,nb->n", pu, P, pv)
        if sp.sea:
            h = np.maximum(h, 0.0)
        return h.reshape(x.shape)

    # -- identity ----------------------------------------------------------------------------------
    @property
    def key(self) -> tuple:
        return ("raster", self._digest)

    @property
    def feature_m(self) -> float:
        """The post spacing (the finer axis)."""
        return min(self.dx, self.dy)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the posts."""
        return (float(self.posts_x[0]), float(self.posts_x[-1]), float(self.posts_y[0]), float(self.posts_y[-1]))

    def __repr__(self) -> str:
        nx, ny = self.posts_z.shape
        return (f"RasterTerrain({nx} x {ny} posts at {self.dx:g} x {self.dy:g} m, heights "
                f"{self.posts_z.min():.1f}..{self.posts_z.max():.1f} m, sea_surface={self.sea_surface})")

    # -- heights ------------------------------------------------------------------------------------
    def height(self, x, y) -> np.ndarray:
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        xf = np.ascontiguousarray(x.ravel())
        yf = np.ascontiguousarray(y.ravel())
        out = np.empty(xf.shape[0])
        _heights_of(self.data, xf, yf, out)
        return out.reshape(x.shape)

    def gradient(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        xf = np.ascontiguousarray(x.ravel())
        yf = np.ascontiguousarray(y.ravel())
        gx = np.empty(xf.shape[0])
        gy = np.empty(xf.shape[0])
        _grads_of(self.data, xf, yf, gx, gy)
        return gx.reshape(x.shape), gy.reshape(x.shape)

    def height_grid(self, xs, ys) -> np.ndarray:
        xs = np.ascontiguousarray(np.asarray(xs, dtype=float).ravel())
        ys = np.ascontiguousarray(np.asarray(ys, dtype=float).ravel())
        out = np.empty((len(xs), len(ys)))
        _grid_of(self.data, xs, ys, out)
        return out

    def reference_spline(self):
        """scipy's ``RectBivariateSpline(kx=3, ky=3, s=0)`` over the posts: the reference (raw,
        before the sea clip)."""
        from scipy.interpolate import RectBivariateSpline

        return RectBivariateSpline(self.posts_x, self.posts_y, self.posts_z, kx=3, ky=3, s=0)

    # -- rigorous slope bounds -------------------------------------------------------------------------
    def _slope_table(self):
        """Upper bounds of |grad h| on sub-boxes of the spline cells: (table, x edges, y edges)."""
        if self._slope_tab is None:
            self.data  # noqa: B018 (made with the kernels' tables)
        return self._slope_tab

    def slope_upper_grid(self, xs, ys, radius_m: float) -> np.ndarray:
        """Max over the spline sub-boxes meeting the square of half-width ``radius_m`` around each
        node of a Bernstein bound of |grad h| there. Outside the posts the surface is the border
        profile extended, whose gradient is bounded by the border's sub-boxes (which are used)."""
        xs = np.asarray(xs, dtype=float).ravel()
        ys = np.asarray(ys, dtype=float).ravel()
        tab, ex, ey = self._slope_table()
        r = float(radius_m)
        ax, bx = _overlap_range(ex, xs - r, xs + r)
        ay, by = _overlap_range(ey, ys - r, ys + r)
        kx = int((bx - ax).max()) + 1 if len(xs) else 1
        ky = int((by - ay).max()) + 1 if len(ys) else 1
        t = _window_max(tab, kx, 0)[ax]
        t = _window_max(t, ky, 1)[:, ay]
        return np.ascontiguousarray(t)

    def slope_bound(self) -> float:
        return float(self._slope_table()[0].max())

    def height_range(self, x0: float, x1: float, y0: float, y1: float, tol_m: float = 0.5) -> tuple[float, float]:
        """Rigorous (lo, hi) of the surface on a rectangle: Bernstein bounds of the spline patches it
        overlaps, restricted to it (:func:`acoplan.terrain.bounds.raster_height_range`)."""
        from .bounds import raster_height_range

        return raster_height_range(self, x0, x1, y0, y1, tol_m)

    def cell_bounds(self, xe, ye) -> tuple[np.ndarray, np.ndarray]:
        from .bounds import raster_cell_bounds

        return raster_cell_bounds(self, xe, ye)

    def hessian_bound(self) -> float:
        """Infinite: the surface has kinks (the border, where the clamped extension starts, and the
        coast under ``sea_surface``); inside a spline cell the Hessian is bounded
        (:meth:`spline_hessian_bound`)."""
        return math.inf

    def spline_hessian_bound(self) -> float:
        """An upper bound of the Hessian's spectral norm of the spline inside the post grid."""
        d = self.spline
        ncx, ncy = len(d.cx) - 1, len(d.cy) - 1
        out = 0.0
        iy = np.arange(ncy)
        wy = np.diff(d.cy)
        for i0 in range(0, ncx, 256):
            ix = np.arange(i0, min(ncx, i0 + 256))
            B = _bernstein_of(spline_cells(d, ix[:, None], iy[None, :]))
            wx = np.diff(d.cx)[ix][:, None]
            suu = 6.0 * np.abs(B[..., 2:, :] - 2 * B[..., 1:-1, :] + B[..., :-2, :]).max(axis=(-2, -1)) / wx ** 2
            svv = 6.0 * np.abs(B[..., :, 2:] - 2 * B[..., :, 1:-1] + B[..., :, :-2]).max(axis=(-2, -1)) / wy ** 2
            suv = 9.0 * np.abs(np.diff(np.diff(B, axis=-2), axis=-1)).max(axis=(-2, -1)) / (wx * wy)
            out = max(out, float(np.sqrt(suu ** 2 + svv ** 2 + 2 * suv ** 2).max()))
        return out


# -- reading a DEM: rasterio, a window, a metric frame -------------------------------------------------
#: largest post grid loaded (about 40 bytes a post once the spline is built)
MAX_POSTS = 4_000_000
#: largest block of source pixels read for one window (a resampled window reads its footprint)
MAX_SOURCE_PIXELS = 64_000_000
#: a projected CRS is planned in directly when its scale is within this of 1 over the window
MAX_SCALE_ERROR = 1e-3
#: elevations outside this range (m) are no terrain on Earth (Challenger Deep -10.9 km, Everest 8.85 km): an
#: untagged nodata value (-32768, -9999, 3.4e38) or a band in other units
PLAUSIBLE_M = (-12_000.0, 9_000.0)
# a band's unit of elevation (GDAL's unit type, lower case) -> metres
_UNITS_M = {"": 1.0, "m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
            "ft": 0.3048, "foot": 0.3048, "feet": 0.3048, "international foot": 0.3048, "intl ft": 0.3048,
            "us-ft": 1200.0 / 3937.0, "ftus": 1200.0 / 3937.0, "ft-us": 1200.0 / 3937.0, "us_ft": 1200.0 / 3937.0,
            "us survey foot": 1200.0 / 3937.0, "us-foot": 1200.0 / 3937.0, "survey foot": 1200.0 / 3937.0}


class DemError(Exception):
    """Problems with a DEM: ``problems`` is a list of (scenario key, message)."""

    def __init__(self, *problems: tuple[str, str]):
        super().__init__("; ".join(f"{k}: {m}" for k, m in problems))
        self.problems = list(problems)


@dataclasses.dataclass(frozen=True)
class DemSpec:
    """The ``[terrain]`` keys of a DEM world (see docs/raster.md). ``path`` is absolute."""

    path: str
    bounds: tuple[float, float, float, float] | None = None
    bounds_lonlat: tuple[float, float, float, float] | None = None
    band: int = 1
    resample_m: float | None = None
    crs: str | None = None
    fill_nodata: bool = False
    sea_surface: bool = True

    def to_dict(self) -> dict:
        """The scenario file's keys (defaults left out)."""
        d: dict = {"dem": self.path}
        if self.bounds is not None:
            d["bounds"] = list(self.bounds)
        if self.bounds_lonlat is not None:
            d["bounds_lonlat"] = list(self.bounds_lonlat)
        if self.band != 1:
            d["band"] = self.band
        if self.resample_m is not None:
            d["resample_m"] = self.resample_m
        if self.crs is not None:
            d["crs"] = self.crs
        if self.fill_nodata:
            d["fill_nodata"] = True
        if not self.sea_surface:
            d["sea_surface"] = False
        return d


@dataclasses.dataclass(frozen=True)
class DemWorld:
    """A loaded DEM window: the terrain, its geographic frame and the world's x/y extent."""

    terrain: "RasterTerrain"
    geo: object           # acoplan.geo.GeoFrame
    size_xy: tuple[float, float]
    info: dict


def metric_crs_problem(crs) -> str:
    """Why ``crs`` cannot be a world's frame ("" if it can): it must be projected, in metres."""
    from pyproj import CRS

    try:
        c = CRS.from_user_input(crs)
    except Exception as exc:  # pyproj.exceptions.CRSError and friends
        return f"not a CRS pyproj knows: {str(exc)[:200]}"
    if not c.is_projected:
        kind = "geographic (degrees)" if c.is_geographic else "not projected"
        return f"{c.name!r} is {kind}: a world's frame must be a projected CRS in metres (e.g. a UTM zone, EPSG:326zz)"
    units = {(a.unit_name or "").lower() for a in c.axis_info[:2]}
    if not units <= {"metre", "meter", "m"}:
        return f"{c.name!r} has axis units {sorted(units)}: a world's frame must be in metres"
    return ""


def _grid_nodes(size, cell) -> tuple[int, int, int]:
    return tuple(int(math.floor(s / c + 1e-9)) + 1 for s, c in zip(size, cell))


def _inscribed(xs_edges) -> tuple[float, float, float, float]:
    """The axis-aligned rectangle inside a quadrilateral given as 4 densified edges
    (left, right, bottom, top), each (xs, ys)."""
    (lx, _ly), (rx, _ry), (_bx, by), (_tx, ty) = xs_edges
    return float(np.max(lx)), float(np.max(by)), float(np.min(rx)), float(np.min(ty))


def _edges(x0, y0, x1, y1, n=33):
    t = np.linspace(0.0, 1.0, n)
    left = (np.full(n, x0), y0 + (y1 - y0) * t)
    right = (np.full(n, x1), y0 + (y1 - y0) * t)
    bottom = (x0 + (x1 - x0) * t, np.full(n, y0))
    top = (x0 + (x1 - x0) * t, np.full(n, y1))
    return [left, right, bottom, top]


def _transform_edges(tr, edges):
    out = []
    for xs, ys in edges:
        a, b = tr.transform(xs, ys, errcheck=True)
        out.append((np.asarray(a, dtype=float), np.asarray(b, dtype=float)))
    return out


def _fits_cell(size_xy, top_m, cell, max_nodes) -> list[float]:
    """A cell size (per axis, scaled from ``cell``) whose grid has at most ``max_nodes`` nodes."""
    size = (size_xy[0], size_xy[1], top_m)
    n = int(np.prod(_grid_nodes(size, cell), dtype=np.int64))
    scale = (n / max_nodes) ** (1.0 / 3.0)
    fit = [float(c * scale) for c in cell]
    for _ in range(200):
        if int(np.prod(_grid_nodes(size, fit), dtype=np.int64)) <= max_nodes:
            break
        fit = [c * 1.02 for c in fit]
    return fit


def read_dem(spec: DemSpec, cell_m, top_m: float, max_nodes: int) -> DemWorld:
    """Load the DEM window of ``spec``: check everything that can be checked from the metadata
    (the file, band, CRS, window, post and node counts) before any post is read.

    Raises :class:`DemError` listing (key, message) problems."""
    import os
    import stat as st_

    path = spec.path
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise DemError(("terrain.dem", f"no such file: {path}")) from None
    except OSError as exc:
        raise DemError(("terrain.dem", f"cannot read {path}: {exc.strerror or exc}")) from None
    if st_.S_ISDIR(info.st_mode):
        raise DemError(("terrain.dem", f"{path} is a directory, not a raster file"))
    if not st_.S_ISREG(info.st_mode):
        raise DemError(("terrain.dem", f"{path} is not a regular file"))
    if not os.access(path, os.R_OK):
        raise DemError(("terrain.dem", f"cannot read {path}: permission denied"))
    key = _sources_key(spec, path)
    hit = _DEM_CACHE.get(key) if key is not None else None
    if hit is None:
        hit = _read_dem(spec, cell_m, top_m, max_nodes)
        if key is not None:
            _DEM_CACHE[key] = hit
        while len(_DEM_CACHE) > 4:
            _DEM_CACHE.popitem(last=False)
    else:
        _DEM_CACHE.move_to_end(key)
        _check_nodes(hit.size_xy, cell_m, top_m, max_nodes)
    return hit


_DEM_CACHE: "collections.OrderedDict" = collections.OrderedDict()


def _sources_key(spec, path):
    """The cache key of a DEM: the spec and the identity and stamps of every file GDAL reads for it (the
    raster, and its .aux.xml, .prj, world file or a VRT's sources, those of a VRT among them too: an
    outside sweep rewrote a VRT's source, two VRTs down, and added an offset in an .aux.xml, and a process
    kept planning on the old posts); the change time is in it, so a file rewritten with its old size and
    modification time is read again. None when the file list cannot be had (the read then says why)."""
    import os
    import warnings

    import rasterio

    try:
        seen: set = set()
        todo = [str(path)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            while todo:
                f = todo.pop()
                if f in seen:
                    continue
                seen.add(f)
                if f == str(path) or f.lower().endswith(".vrt"):
                    if len(seen) > 256:
                        return None  # (a VRT mosaic of hundreds of tiles: not worth a key)
                    with rasterio.open(f) as ds:
                        todo.extend(str(g) for g in ds.files if str(g) not in seen)
        stamps = []
        for f in sorted(seen):
            info = os.stat(f)
            stamps.append((f, info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns, info.st_ctime_ns))
    except Exception:  # not a raster GDAL reads, a source gone: not cached
        return None
    return (spec, tuple(stamps))


def _check_nodes(size_xy, cell_m, top_m, max_nodes) -> None:
    shape = _grid_nodes((size_xy[0], size_xy[1], top_m), cell_m)
    n = int(np.prod(shape, dtype=np.int64))
    if n > max_nodes:
        fit = _fits_cell(size_xy, top_m, cell_m, max_nodes)
        raise DemError(("world.cell_m",
                        f"the DEM window ({size_xy[0] / 1000:.4g} km x {size_xy[1] / 1000:.4g} km) up to "
                        f"world.top_m = {top_m:g} m gives a grid of {shape[0]} x {shape[1]} x {shape[2]} = {n:,} "
                        f"nodes, more than the limit of {max_nodes:,}; cell_m = "
                        f"[{', '.join(f'{c:.4g}' for c in fit)}] would fit (or a smaller window: "
                        f"terrain.bounds or terrain.bounds_lonlat)"))


def _read_dem(spec: DemSpec, cell_m, top_m: float, max_nodes: int) -> DemWorld:
    import warnings

    import rasterio
    from pyproj import CRS, Transformer
    from rasterio.errors import NotGeoreferencedWarning, RasterioIOError
    from rasterio.windows import Window

    from ..geo import GeoFrame, utm_crs

    path = spec.path
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            ds = rasterio.open(path)
    except RasterioIOError as exc:
        raise DemError(("terrain.dem", f"{path} is not a raster GDAL can read: {str(exc)[:300]}")) from None
    except Exception as exc:  # a GDAL driver failing in another way
        raise DemError(("terrain.dem", f"cannot open {path} as a raster: {type(exc).__name__}: "
                                       f"{str(exc)[:300]}")) from None
    with ds:
        if ds.count < 1 or ds.width < 1 or ds.height < 1:
            raise DemError(("terrain.dem", f"{path} holds no raster band"))
        if not 1 <= spec.band <= ds.count:
            raise DemError(("terrain.band", f"{path} has {ds.count} band{'s' if ds.count != 1 else ''}; "
                                            f"band {spec.band} does not exist (bands count from 1)"))
        dtype = np.dtype(ds.dtypes[spec.band - 1])
        if dtype.kind not in "iuf":
            raise DemError(("terrain.band", f"band {spec.band} of {path} holds {dtype} values, not elevations"))
        if ds.width < 4 or ds.height < 4:
            raise DemError(("terrain.dem", f"{path} has {ds.width} x {ds.height} posts; the bicubic spline needs "
                                           f"at least 4 along each axis"))
        user = CRS.from_user_input(spec.crs) if spec.crs is not None else None
        no_crs = ds.crs is None or not ds.crs.to_wkt()
        if no_crs or ds.transform.is_identity:
            # a file cut short in its header loses its georeferencing tags first: say that it is
            # damaged (its first and last posts unreadable) rather than ask for a CRS
            for col, row in ((0, 0), (ds.width - 1, ds.height - 1)):
                _read_posts(ds, spec.band, Window(col, row, 1, 1))
        if no_crs:
            if user is None:
                raise DemError(("terrain.dem", f"{path} has no coordinate reference system: give terrain.crs "
                                               f"(e.g. \"EPSG:32616\"), the projected CRS its coordinates are in"))
            src = user
            if ds.transform.is_identity:
                raise DemError(("terrain.dem", f"{path} is not georeferenced (no geotransform): its posts have "
                                               f"no coordinates"))
        else:
            try:
                src = CRS.from_user_input(ds.crs.to_wkt())
            except Exception as exc:
                raise DemError(("terrain.dem", f"{path}: its CRS is not one pyproj knows: {str(exc)[:200]}")) \
                    from None
            if ds.transform.is_identity:
                # (rasterio's stand-in for a missing geotransform: 1-unit pixels from the CRS's origin)
                gcps = ds.gcps[0] if ds.gcps else []
                more = (f"; it has {len(gcps)} ground control points: warp it onto a geotransform first "
                        f"(gdalwarp)" if gcps else "")
                raise DemError(("terrain.dem", f"{path} is not georeferenced (no geotransform): its posts have no "
                                               f"coordinates{more}"))
        tf = ds.transform
        W, H = ds.width, ds.height
        axis_aligned = tf.b == 0.0 and tf.d == 0.0 and tf.a > 0.0 and tf.e != 0.0
        # the raster's extent: post centres (the data) and pixel edges (what a user sees as its bounds)
        corners_px = np.array([[0.5, 0.5], [W - 0.5, 0.5], [0.5, H - 0.5], [W - 0.5, H - 0.5]])
        cxy = np.array([_apply(tf, *c) for c in corners_px])
        exy = np.array([_apply(tf, *c) for c in ((0, 0), (W, 0), (0, H), (W, H))])
        src_name = src.name
        if src.is_geographic and (exy[:, 1].min() < -90.0 - 1e-6 or exy[:, 1].max() > 90.0 + 1e-6 or
                                  exy[:, 0].max() - exy[:, 0].min() > 360.0 + 1e-6 or
                                  exy[:, 0].min() < -540.0 or exy[:, 0].max() > 540.0):
            raise DemError(("terrain.dem", f"{path}: its CRS ({src.name}) is geographic, but its pixels span "
                                           f"longitudes {exy[:, 0].min():.6g} .. {exy[:, 0].max():.6g} and latitudes "
                                           f"{exy[:, 1].min():.6g} .. {exy[:, 1].max():.6g}, beyond the globe: a "
                                           f"wrong CRS tag? (gdal_edit.py -a_srs sets the right one)"))
        if src.is_geographic and (exy[:, 0].max() > 180.0 or exy[:, 0].min() < -180.0):
            # across the antimeridian (a mosaic written as 179.9 .. 180.1): longitudes out of every
            # transformation continue around the raster's centre instead of jumping by 360 degrees
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # (PROJ strings may drop a datum's details)
                src = CRS.from_proj4(f"{src.to_proj4()} +lon_wrap={float(exy[:, 0].mean()):.12g}")
            src_name = f"{src_name} (longitudes continued across the antimeridian)"
        post_hull = (cxy[:, 0].min(), cxy[:, 1].min(), cxy[:, 0].max(), cxy[:, 1].max())
        pixel_hull = (exy[:, 0].min(), exy[:, 1].min(), exy[:, 0].max(), exy[:, 1].max())
        to_ll = Transformer.from_crs(src, CRS.from_user_input("EPSG:4326"), always_xy=True)
        from_ll = Transformer.from_crs(CRS.from_user_input("EPSG:4326"), src, always_xy=True)

        # the window in the raster's CRS
        try:
            if spec.bounds is not None:
                win_src = tuple(float(v) for v in spec.bounds)
                win_key = "terrain.bounds"
            elif spec.bounds_lonlat is not None:
                win_src = _inscribed(_transform_edges(from_ll, _edges(*spec.bounds_lonlat)))
                win_key = "terrain.bounds_lonlat"
            elif axis_aligned:
                win_src = tuple(float(v) for v in post_hull)
                win_key = "terrain.dem"
            else:
                # rotated or sheared: the box around its posts reaches outside them
                win_src = _inside_posts(tf, W, H)
                win_key = "terrain.dem"
        except Exception as exc:  # pyproj: a point it cannot project
            raise DemError(("terrain.bounds_lonlat", f"cannot be expressed in the raster's CRS ({src.name}): "
                                                     f"{str(exc)[:200]}")) from None
        wx0, wy0, wx1, wy1 = win_src
        if not (wx0 < wx1 and wy0 < wy1):
            if win_key == "terrain.bounds_lonlat":  # (the lon/lat box itself is checked in order by the loader)
                raise DemError((win_key, f"the window holds no rectangle in the raster's CRS ({src.name}): is it "
                                         f"inside the raster? The raster's pixels span [{pixel_hull[0]:.10g}, "
                                         f"{pixel_hull[1]:.10g}, {pixel_hull[2]:.10g}, {pixel_hull[3]:.10g}] there"))
            raise DemError((win_key, "the window is empty (it must be [west, south, east, north] with west < east "
                                     "and south < north)"))
        tol = 1e-9 * max(1.0, *(abs(v) for v in pixel_hull))
        ph = pixel_hull
        if wx0 < ph[0] - tol or wy0 < ph[1] - tol or wx1 > ph[2] + tol or wy1 > ph[3] + tol:
            raise DemError((win_key, f"the window [{wx0:.10g}, {wy0:.10g}, {wx1:.10g}, {wy1:.10g}] is not inside the "
                                     f"raster, which covers [{ph[0]:.10g}, {ph[1]:.10g}, {ph[2]:.10g}, {ph[3]:.10g}] "
                                     f"in its CRS ({src.name})"))
        # a window reaching into the raster's outer half pixel keeps to the outermost posts
        wx0, wy0 = max(wx0, post_hull[0]), max(wy0, post_hull[1])
        wx1, wy1 = min(wx1, post_hull[2]), min(wy1, post_hull[3])
        if not (wx0 < wx1 and wy0 < wy1):
            raise DemError((win_key, "the window holds no posts of the raster"))

        # the frame the world is planned in
        cx_, cy_ = 0.5 * (wx0 + wx1), 0.5 * (wy0 + wy1)
        lon_c, lat_c = (float(v) for v in to_ll.transform(cx_, cy_))
        if not (math.isfinite(lon_c) and math.isfinite(lat_c)):
            raise DemError(("terrain.dem", f"{path}: the window's centre ({cx_:.10g}, {cy_:.10g}) in its CRS "
                                           f"({src.name}) has no longitude and latitude (outside the CRS's domain: "
                                           f"a wrong CRS or pixel size?)"))
        if user is not None and not no_crs:
            # the frame the user chose: its metres must be ground metres over the window (an outside sweep
            # planned in Web Mercator at 60 N, where a frame metre is half a ground metre: a path certified
            # 30 m from the terrain passed 17 m from it)
            d = _frame_distortion(user, to_ll, (wx0, wy0, wx1, wy1))
            if not _true_to_scale(d):
                what = ("pyproj cannot map the window into it" if d is None else
                        f"its scale there is {d[0]:.5g}" if d[1] - d[0] < 5e-6 else
                        f"its scale there is {d[0]:.5g} to {d[1]:.5g} (by place and direction)")
                raise DemError(("terrain.crs", f"{_crs_label(user, spec.crs)} cannot be the world's frame over "
                                               f"this window: {what}, and a frame's metres must be ground metres (scale within "
                                               f"{MAX_SCALE_ERROR:.1%} of 1) for clearances and lengths to hold; "
                                               f"leave terrain.crs out (the window's UTM zone is used) or give a "
                                               f"conformal CRS true to scale there"))
            dst = user
            why = "terrain.crs"
        elif _planar_enough(src, to_ll, (wx0, wy0, wx1, wy1)):
            dst = src
            why = "the raster's own CRS (a conformal projection in metres, scale within 0.1 % of 1 over the window)"
        else:
            dst = CRS.from_user_input(utm_crs(lon_c, lat_c))
            why = f"the UTM zone of the window's centre ({lon_c:.5f}, {lat_c:.5f})"
            d = _frame_distortion(dst, to_ll, (wx0, wy0, wx1, wy1))
            if not _true_to_scale(d):
                # a window wider than a UTM zone keeps true to scale (an outside sweep: 0.16 % on a window
                # across two zones at the equator, 0.33 % on one 422 km wide): a transverse Mercator on the
                # window's own central meridian, its scale factor balancing the error over the window
                dst, why = _window_tm(to_ll, (wx0, wy0, wx1, wy1), lon_c, d, win_key)
        same = dst.equals(src, ignore_axis_order=True) and axis_aligned
        spacing_src = (abs(tf.a), abs(tf.e))
        direct = same and (spec.resample_m is None or
                           (abs(spec.resample_m - spacing_src[0]) <= 1e-9 * spacing_src[0] and
                            abs(spec.resample_m - spacing_src[1]) <= 1e-9 * spacing_src[1]))
        common = dict(file=path, band=spec.band, source_crs=src_name, frame_crs=dst.name, frame=why)
        if direct:
            return _read_direct(ds, spec, src, (wx0, wy0, wx1, wy1), cell_m, top_m, max_nodes, common)
        # a longitude/latitude window is inscribed in the frame from its own outline (inscribing the raster-CRS
        # rectangle inscribed in it again lost a fifth of each side on a Lambert conformal conic raster)
        outline = None
        if spec.bounds_lonlat is not None:
            outline = (Transformer.from_crs(CRS.from_user_input("EPSG:4326"), dst, always_xy=True),
                       _edges(*spec.bounds_lonlat))
        return _read_resampled(ds, spec, src, dst, (wx0, wy0, wx1, wy1), win_key, cell_m, top_m, max_nodes, common,
                               Transformer, CRS, Window, GeoFrame, outline)


def _inside_posts(tf, W: int, H: int) -> tuple[float, float, float, float]:
    """The default window of a rotated or sheared raster: the largest rectangle of the posts' bounding
    box's proportions, centred on the parallelogram of its post centres, that lies inside it."""
    corners = np.array([_apply(tf, *c) for c in ((0.5, 0.5), (W - 0.5, 0.5), (W - 0.5, H - 0.5), (0.5, H - 0.5))])
    centre = corners.mean(axis=0)
    half = 0.5 * (corners.max(axis=0) - corners.min(axis=0))

    def inside(s):
        for sx in (-1.0, 1.0):
            for sy in (-1.0, 1.0):
                col, row = _unapply(tf, centre[0] + sx * s * half[0], centre[1] + sy * s * half[1])
                if not (0.5 <= col <= W - 0.5 and 0.5 <= row <= H - 0.5):
                    return False
        return True

    lo, hi = 0.0, 1.0
    for _ in range(60):  # the parallelogram is convex: a rectangle is inside when its corners are
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(mid) else (lo, mid)
    s = lo * (1.0 - 1e-9)
    return (float(centre[0] - s * half[0]), float(centre[1] - s * half[1]), float(centre[0] + s * half[0]),
            float(centre[1] + s * half[1]))


def _apply(tf, x, y):
    """The affine geotransform ``tf`` applied to pixel coordinates (x = column, y = row); written out,
    since affine 3 deprecates ``tf * (x, y)`` and affine 2 has no ``tf @ (x, y)``."""
    return tf.a * x + tf.b * y + tf.c, tf.d * x + tf.e * y + tf.f


def _unapply(tf, x, y):
    """Pixel coordinates (column, row) of a point: the inverse of :func:`_apply`."""
    det = tf.a * tf.e - tf.b * tf.d
    dx = x - tf.c
    dy = y - tf.f
    return (tf.e * dx - tf.b * dy) / det, (-tf.d * dx + tf.a * dy) / det


def _frame_distortion(crs, to_ll, win):
    """(least, largest) scale of the projected CRS ``crs`` against the ground over the window ``win``
    (given in the CRS ``to_ll`` transforms to longitude/latitude), in every direction, on a 9 x 9
    lattice over it; None if pyproj cannot tell.

    Measured, not taken from the projection's formulas: at each lattice point, steps of 10 m along the
    frame's x, y and diagonal are mapped to WGS 84 and measured as geodesics on its ellipsoid
    (pyproj.Geod); the three give the local metric, whose eigenvalues bound the scale in every direction.
    (pyproj's scale factors are relative to the CRS's own ellipsoid: an outside sweep had a frame on a
    0.6 % larger ellipsoid, or on a sphere twice the Earth's size with PROJ's celestial-body check off,
    pass as true to scale; a path certified 50.5 m from jacksboro's terrain passed 47.4 m from it.)"""
    try:
        from pyproj import CRS, Geod, Transformer

        wgs = CRS.from_user_input("EPSG:4326")
        fwd = Transformer.from_crs(wgs, crs, always_xy=True)
        inv = Transformer.from_crs(crs, wgs, always_xy=True)
        geod = Geod(ellps="WGS84")
        # a 9 x 9 lattice over the window, edges included: a conic's scale peaks mid-edge, not at a corner
        gx, gy = np.meshgrid(np.linspace(win[0], win[2], 9), np.linspace(win[1], win[3], 9))
        lon, lat = to_ll.transform(gx.ravel(), gy.ravel(), errcheck=True)
        X, Y = fwd.transform(lon, lat, errcheck=True)
        X, Y = np.asarray(X, dtype=float), np.asarray(Y, dtype=float)
        h = 10.0
        r2 = []
        for dx, dy in ((1.0, 0.0), (0.0, 1.0), (math.sqrt(0.5), math.sqrt(0.5))):
            lo2, la2 = inv.transform(X + h * dx, Y + h * dy, errcheck=True)
            lo1, la1 = inv.transform(X - h * dx, Y - h * dy, errcheck=True)
            _, _, d = geod.inv(lo1, la1, lo2, la2)
            r2.append((np.asarray(d, dtype=float) / (2.0 * h)) ** 2)  # (ground per frame metre)^2
        E, G, D = r2
        F = D - 0.5 * (E + G)
        mid = 0.5 * (E + G)
        rad = np.sqrt(0.25 * (E - G) ** 2 + F * F)
        lam_lo, lam_hi = mid - rad, mid + rad
        if not (np.all(np.isfinite(lam_lo)) and np.all(np.isfinite(lam_hi))) or lam_lo.min() <= 0.0:
            return None
        # frame metres per ground metre: the reciprocal
        return float(1.0 / np.sqrt(lam_hi.max())), float(1.0 / np.sqrt(lam_lo.min()))
    except Exception:
        return None


def _true_to_scale(d) -> bool:
    """Is a scale range of :func:`_frame_distortion` (None: unknown) within MAX_SCALE_ERROR of 1?"""
    return d is not None and max(abs(d[0] - 1.0), abs(d[1] - 1.0)) <= MAX_SCALE_ERROR


def _crs_label(crs, given=None) -> str:
    """A CRS's name for a message, or the text it was given as when PROJ calls it "unknown"."""
    if crs.name and crs.name != "unknown":
        return crs.name
    return repr(given) if given else "the frame"


def _window_tm(to_ll, win, lon_c: float, utm_scale, win_key: str):
    """(frame, why) for a window the UTM zone of its centre is not true to scale on: a transverse Mercator
    on the window's central meridian with k_0 centring its scale range on 1; a DemError naming the window
    key when even that is off by more than MAX_SCALE_ERROR (a window too wide for one planar frame)."""
    from pyproj import CRS

    def tm(k0):
        return CRS.from_proj4(f"+proj=tmerc +lat_0=0 +lon_0={lon_c:.9f} +k_0={k0:.12f} +x_0=500000 +y_0=0 "
                              f"+datum=WGS84 +units=m +no_defs +type=crs")

    d = _frame_distortion(tm(1.0), to_ll, win)
    if d is not None:
        k0 = 2.0 / (d[0] + d[1])
        frame = tm(k0)
        d2 = _frame_distortion(frame, to_ll, win)
        if _true_to_scale(d2):
            was = ("" if utm_scale is None else
                   f" (the UTM zone's scale there is {utm_scale[0]:.5g} to {utm_scale[1]:.5g})")
            return frame, (f"a transverse Mercator on the window's central meridian ({lon_c:.5f}), k_0 = {k0:.7f}: "
                           f"scale {d2[0]:.5g} to {d2[1]:.5g} over the window{was}")
    got = ("" if d is None else
           f" (a transverse Mercator on its central meridian has a scale of {d[0]:.5g} to {d[1]:.5g})")
    raise DemError((win_key, f"the window is too wide for one planar frame true to scale within "
                             f"{MAX_SCALE_ERROR:.1%}{got}: plan on a smaller window"))


def _planar_enough(src, to_ll, win) -> bool:
    """Is the projected CRS ``src`` in metres and of scale within MAX_SCALE_ERROR of 1 over the window in
    every direction (measured against WGS 84 geodesics on a 9 x 9 lattice over it: :func:`_frame_distortion`)?"""
    if metric_crs_problem(src):
        return False
    return _true_to_scale(_frame_distortion(src, to_ll, win))


def _posts_problem(nx: int, ny: int, spacing: float, key: str) -> DemError | None:
    n = nx * ny
    if nx < 4 or ny < 4:
        return DemError((key, f"the window holds {nx} x {ny} posts; the bicubic spline needs at least 4 along "
                              f"each axis (a larger window, or a finer terrain.resample_m)"))
    if n > MAX_POSTS:
        # posts per axis at spacing r: floor(extent / r) + 1
        ex, ey = (nx - 1) * spacing, (ny - 1) * spacing
        fit = spacing * math.sqrt(n / MAX_POSTS)
        for _ in range(400):
            if (math.floor(ex / fit + 1e-9) + 1) * (math.floor(ey / fit + 1e-9) + 1) <= MAX_POSTS:
                break
            fit *= 1.01
        fit = math.ceil(fit * 100.0) / 100.0
        return DemError(("terrain.resample_m",
                         f"the window holds {nx} x {ny} = {n:,} posts, more than the limit of {MAX_POSTS:,}; "
                         f"resample_m = {fit:.4g} would fit (or a smaller window: terrain.bounds or "
                         f"terrain.bounds_lonlat)"))
    return None


def _valid_mask(arr: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    ok = np.isfinite(arr)
    if mask is not None:
        ok &= ~mask
    return ok


def _to_metres(ds, band: int, path: str):
    """(scale, offset, description) turning the band's stored values into metres above the datum: GDAL's
    value = raw x scale + offset, then its unit of elevation (metres, feet, US survey feet); a DemError
    for a unit it does not know. description is "" for plain metres."""
    scale = ds.scales[band - 1] if ds.scales else None
    offset = ds.offsets[band - 1] if ds.offsets else None
    scale = 1.0 if scale is None else float(scale)
    offset = 0.0 if offset is None else float(offset)
    unit = (ds.units[band - 1] if ds.units else None) or ""
    factor = _UNITS_M.get(unit.strip().lower())
    if factor is None:
        raise DemError(("terrain.band", f"band {band} of {path} gives its elevations in {unit!r}; acoplan reads "
                                        f"metres, feet and US survey feet (GDAL's unit type): convert the band to "
                                        f"metres, or set its unit (gdal_edit.py -units m)"))
    if not (math.isfinite(scale) and math.isfinite(offset)) or scale == 0.0:
        raise DemError(("terrain.band", f"band {band} of {path} has scale {scale!r} and offset {offset!r}; "
                                        f"elevations = raw x scale + offset needs a finite, non-zero scale"))
    parts = []
    if scale != 1.0 or offset != 0.0:
        parts.append(f"raw x {scale:g} + {offset:g} (the band's scale and offset)")
    if factor != 1.0:
        parts.append(f"in {unit} (x {factor:.10g} m)")
    return scale * factor, offset * factor, ", ".join(parts)


def _posts_in_metres(ds, band: int, arr):
    """The posts read (a masked array) as elevations in metres (:func:`_to_metres`): (z, valid, implausible,
    how the band's values were turned into metres, "" for plain metres); implausible are the valid posts
    outside :data:`PLAUSIBLE_M`."""
    mask = np.ma.getmaskarray(arr)
    scale, offset, vertical = _to_metres(ds, band, ds.name)
    z = np.asarray(np.ma.getdata(arr), dtype=np.float64) * scale + offset
    ok = _valid_mask(z, mask)
    return z, ok, ok & ((z < PLAUSIBLE_M[0]) | (z > PLAUSIBLE_M[1])), vertical


def _pixel_lonlat(tf, src, c0: int, r0: int):
    """(lon, lat) of the centres of pixels (row, col) indexed from (r0, c0): for the problems' messages."""
    def where(idx):
        xs = tf.c + (c0 + idx[:, 1] + 0.5) * tf.a + (r0 + idx[:, 0] + 0.5) * tf.b
        ys = tf.f + (c0 + idx[:, 1] + 0.5) * tf.d + (r0 + idx[:, 0] + 0.5) * tf.e
        return _lonlat(src, xs, ys)
    return where


def _implausible_problem(z: np.ndarray, bad: np.ndarray, where_lonlat, total: int) -> DemError:
    n = int(bad.sum())
    idx = np.argwhere(bad)
    shown = ", ".join(f"{z[tuple(i)]:.6g} m at ({lon:.5f}, {lat:.5f})" for i, (lon, lat) in
                      zip(idx[:3], where_lonlat(idx[:3])))
    return DemError(("terrain.dem",
                     f"{n:,} post{'s' if n != 1 else ''} inside the window (of {total:,}) "
                     f"{'have elevations' if n != 1 else 'has an elevation'} outside "
                     f"[{PLAUSIBLE_M[0]:g}, {PLAUSIBLE_M[1]:g}] m, e.g. {shown}: no terrain on "
                     f"Earth; an untagged nodata value? Tag it (gdal_edit.py -a_nodata VALUE) so that it counts as "
                     f"nodata, or choose a window without it"))


def _nodata_problem(bad: np.ndarray, where_lonlat, total: int) -> DemError:
    n = int(bad.sum())
    idx = np.argwhere(bad)
    shown = ", ".join(f"({lon:.5f}, {lat:.5f})" for lon, lat in where_lonlat(idx[:3]))
    return DemError(("terrain.dem",
                     f"{n:,} nodata post{'s' if n != 1 else ''} inside the window (of {total:,}), e.g. at "
                     f"(lon, lat) {shown}; choose a window without them, or set terrain.fill_nodata = true to "
                     f"fill them by interpolation from the valid posts around"))


def _fill(arr: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Fill invalid posts by GDAL's inverse-distance interpolation from the valid ones."""
    from rasterio.fill import fillnodata

    if not ok.any():
        raise DemError(("terrain.dem", "the window holds no valid post at all: nothing to fill from"))
    out = np.where(ok, arr, 0.0).astype(np.float64)
    out = fillnodata(out, mask=ok.astype(np.uint8), max_search_distance=float(max(arr.shape)) * 2.0 + 2.0,
                     smoothing_iterations=0)
    return np.asarray(out, dtype=np.float64)


def _read_direct(ds, spec, src, win, cell_m, top_m, max_nodes, common) -> DemWorld:
    """Plan in the raster's own CRS on its own posts: read the posts covering the window."""
    from rasterio.windows import Window

    from ..geo import GeoFrame

    tf = ds.transform
    dx, dy = abs(tf.a), abs(tf.e)
    wx0, wy0, wx1, wy1 = win
    # post (col, row) centre: tf * (col + 0.5, row + 0.5); columns run east, rows north or south
    colf = lambda x: (x - tf.c) / tf.a - 0.5  # noqa: E731
    rowf = lambda y: (y - tf.f) / tf.e - 0.5  # noqa: E731
    c0 = int(math.floor(colf(wx0) + 1e-9))
    c1 = int(math.ceil(colf(wx1) - 1e-9))
    ra, rb = rowf(wy0), rowf(wy1)
    r0 = int(math.floor(min(ra, rb) + 1e-9))
    r1 = int(math.ceil(max(ra, rb) - 1e-9))
    c0, r0 = max(c0, 0), max(r0, 0)
    c1, r1 = min(c1, ds.width - 1), min(r1, ds.height - 1)
    nx, ny = c1 - c0 + 1, r1 - r0 + 1
    err = _posts_problem(nx, ny, min(dx, dy), "terrain.bounds")
    if err:
        raise err
    size = (wx1 - wx0, wy1 - wy0)
    _check_nodes(size, cell_m, top_m, max_nodes)
    z, ok, odd, vertical = _posts_in_metres(ds, spec.band, _read_posts(ds, spec.band, Window(c0, r0, nx, ny)))
    where = _pixel_lonlat(tf, src, c0, r0)
    if odd.any():
        raise _implausible_problem(z, odd, where, z.size)
    filled = 0
    if not ok.all():
        if not spec.fill_nodata:
            raise _nodata_problem(~ok, where, z.size)
        filled = int((~ok).sum())
        z = _fill(z, ok)
    # rows -> y northwards, columns -> x eastwards: heights[ix, iy]
    z = z.T
    if tf.e < 0:
        z = z[:, ::-1]
    post_x0 = tf.c + (c0 + 0.5) * tf.a
    post_y0 = tf.f + ((r1 if tf.e < 0 else r0) + 0.5) * tf.e
    terrain = RasterTerrain(np.ascontiguousarray(z), post_x0 - wx0, post_y0 - wy0, dx, dy,
                            sea_surface=spec.sea_surface,
                            info=dict(common, posts=(nx, ny), spacing_m=(dx, dy), resampling="none (the raster's "
                                      "own posts)", filled_posts=filled, window=win,
                                      **({"elevations": vertical} if vertical else {})))
    geo = GeoFrame.projected(src, wx0, wy0, label=src.name)
    return DemWorld(terrain, geo, size, terrain.info)


def _read_posts(ds, band, window):
    """The window's posts (masked where nodata), or a DemError for a file whose data cannot be read."""
    try:
        return ds.read(band, window=window, masked=True)
    except Exception as exc:  # rasterio.errors.RasterioIOError from a damaged or truncated file, and others
        raise DemError(("terrain.dem", f"cannot read the posts of {ds.name} (a damaged or truncated file?): "
                                       f"{type(exc).__name__}: {str(exc)[:300]}")) from None


def _lonlat(crs, xs, ys):
    from pyproj import CRS, Transformer

    tr = Transformer.from_crs(crs, CRS.from_user_input("EPSG:4326"), always_xy=True)
    lon, lat = tr.transform(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float))
    return list(zip(np.atleast_1d(lon), np.atleast_1d(lat)))


def _read_resampled(ds, spec, src, dst, win, win_key, cell_m, top_m, max_nodes, common, Transformer, CRS, Window,
                    GeoFrame, outline=None) -> DemWorld:
    """Reproject (and/or resample) the window onto a grid of posts in the metric frame ``dst``; ``outline``
    (a transformer to ``dst`` and densified edges), when given, is the outline the frame's rectangle is
    inscribed in instead of the window ``win`` of the raster's CRS."""
    from rasterio.warp import Resampling, reproject

    tf = ds.transform
    src_to_dst = Transformer.from_crs(src, dst, always_xy=True)
    dst_to_src = Transformer.from_crs(dst, src, always_xy=True)
    try:
        q = _transform_edges(src_to_dst, _edges(*win)) if outline is None else _transform_edges(*outline)
    except Exception as exc:
        raise DemError((win_key, f"the window cannot be expressed in the frame {dst.name}: {str(exc)[:200]}")) \
            from None
    X0, Y0, X1, Y1 = _inscribed(q)
    if not (X0 < X1 and Y0 < Y1):
        raise DemError((win_key, f"the window is too small or too distorted to hold a rectangle in "
                                 f"{_crs_label(dst, spec.crs)} (a frame "
                                 f"mirrored or turned far from east/north leaves no rectangle of the window along "
                                 f"its axes)"))
    # the source's post spacing in metres at the window's centre (for the default and the resampling)
    cxs, cys = 0.5 * (win[0] + win[2]), 0.5 * (win[1] + win[3])
    col, row = _unapply(tf, cxs, cys)
    pts = [_apply(tf, col, row), _apply(tf, col + 1.0, row), _apply(tf, col, row + 1.0)]
    px_, py_ = src_to_dst.transform([p[0] for p in pts], [p[1] for p in pts])
    se = math.hypot(px_[1] - px_[0], py_[1] - py_[0])
    sn = math.hypot(px_[2] - px_[0], py_[2] - py_[0])
    src_m = min(se, sn)
    res = float(spec.resample_m) if spec.resample_m is not None else max(round(src_m, 1), 0.1)
    nx = int(math.floor((X1 - X0) / res + 1e-9)) + 1
    ny = int(math.floor((Y1 - Y0) / res + 1e-9)) + 1
    err = _posts_problem(nx, ny, res, "terrain.resample_m" if spec.resample_m is not None else win_key)
    if err:
        raise err
    size = ((nx - 1) * res, (ny - 1) * res)
    _check_nodes(size, cell_m, top_m, max_nodes)
    # the source pixels the posts need: the posts' hull in the source, plus a margin for the kernel
    hull = _transform_edges(dst_to_src, _edges(X0, Y0, X0 + size[0], Y0 + size[1]))
    hx = np.concatenate([e[0] for e in hull])
    hy = np.concatenate([e[1] for e in hull])
    cols, rows = _unapply(tf, hx, hy)
    cols, rows = np.asarray(cols), np.asarray(rows)
    # every post must lie within the raster's posts (the data), not merely its pixels' outer edges
    if cols.min() < 0.5 - 1e-6 or rows.min() < 0.5 - 1e-6 or cols.max() > ds.width - 0.5 + 1e-6 or \
            rows.max() > ds.height - 0.5 + 1e-6:
        raise DemError((win_key, f"the window, in the frame {dst.name} at {res:g} m posts, reaches outside the "
                                 f"raster's posts; choose a window inside the raster"))
    margin = 3
    c0 = max(0, int(math.floor(cols.min())) - margin)
    r0 = max(0, int(math.floor(rows.min())) - margin)
    c1 = min(ds.width, int(math.ceil(cols.max())) + margin + 1)
    r1 = min(ds.height, int(math.ceil(rows.max())) + margin + 1)
    npx = (c1 - c0) * (r1 - r0)
    if npx > MAX_SOURCE_PIXELS:
        raise DemError((win_key, f"the window covers {npx:,} source pixels, more than the limit of "
                                 f"{MAX_SOURCE_PIXELS:,}; choose a smaller window"))
    sw = Window(c0, r0, c1 - c0, r1 - r0)
    z, ok, odd, vertical = _posts_in_metres(ds, spec.band, _read_posts(ds, spec.band, sw))
    # nodata that the posts see: source pixels within the posts' footprint (and the kernel around it)
    foot = np.zeros_like(ok)
    fc0 = max(0, int(math.floor(cols.min())) - 1 - c0)
    fr0 = max(0, int(math.floor(rows.min())) - 1 - r0)
    fc1 = min(z.shape[1], int(math.ceil(cols.max())) + 2 - c0)
    fr1 = min(z.shape[0], int(math.ceil(rows.max())) + 2 - r0)
    foot[fr0:fr1, fc0:fc1] = True
    where = _pixel_lonlat(tf, src, c0, r0)
    if (odd & foot).any():
        raise _implausible_problem(z, odd & foot, where, int(foot.sum()))
    ok &= ~odd  # (beyond the footprint, in the kernel's margin: left out like nodata)
    filled = 0
    if not ok[foot].all():
        if not spec.fill_nodata:
            raise _nodata_problem(~ok & foot, where, int(foot.sum()))
        filled = int((~ok & foot).sum())
    if not ok.all():
        if spec.fill_nodata:
            z = _fill(z, ok)
        else:
            # nodata beyond the posts' footprint, in the margin read for the kernel: left out of it
            # (the warper skips nodata pixels), not filled and blended into the border posts
            z = np.where(ok, z, np.nan)
    down = res >= 1.5 * src_m
    resampling = Resampling.average if down else Resampling.cubic
    from affine import Affine

    # destination posts at pixel centres: column i at X0 + i res, row j (north first) at Y0 + (ny-1-j) res
    dst_tf = Affine(res, 0.0, X0 - 0.5 * res, 0.0, -res, Y0 + size[1] + 0.5 * res)
    ox, oy = _apply(tf, c0, r0)
    src_tf = Affine(tf.a, tf.b, ox, tf.d, tf.e, oy)  # the transform of the window read
    out = np.full((ny, nx), np.nan)
    reproject(source=z, destination=out, src_transform=src_tf, src_crs=src.to_wkt(),
              dst_transform=dst_tf, dst_crs=dst.to_wkt(), resampling=resampling, src_nodata=np.nan,
              dst_nodata=np.nan)
    if not np.isfinite(out).all():
        bad = ~np.isfinite(out)
        raise DemError((win_key, f"{int(bad.sum()):,} of the window's {out.size:,} posts in {dst.name} got no value "
                                 f"from the raster (the window reaches its edge); choose a smaller window"))
    heights = np.ascontiguousarray(out[::-1, :].T)
    terrain = RasterTerrain(heights, 0.0, 0.0, res, res, sea_surface=spec.sea_surface,
                            info=dict(common, posts=(nx, ny), spacing_m=(res, res), source_spacing_m=(se, sn),
                                      resampling=f"{resampling.name} (rasterio.warp.reproject)", filled_posts=filled,
                                      window=(X0, Y0, X0 + size[0], Y0 + size[1]),
                                      **({"elevations": vertical} if vertical else {})))
    geo = GeoFrame.projected(dst, X0, Y0, label=dst.name)
    return DemWorld(terrain, geo, size, terrain.info)
