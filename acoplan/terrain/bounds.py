"""Rigorous bounds of the terrain height on rectangles (plain numpy).

``height_range(x0, x1, y0, y1)`` of a terrain kind returns ``(lo, hi)`` with
``lo <= h(x, y) <= hi`` for every (x, y) of the rectangle: a certificate, not a
sample. The corridor (:mod:`acoplan.corridor`) certifies its boxes with it.

Peak model
    ``h = base + sum_i h_i ex_i(x) ey_i(y)`` with 1-D Gaussian factors
    ``ex_i(x) = exp(-((x - x_i) / sx_i)^2)``. On an interval a factor is largest
    at the clamped centre and smallest at the endpoint farther from the centre;
    the factors are positive, so on a rectangle one peak lies between
    ``h_i min ex min ey`` and ``h_i max ex max ey`` (swapped for h_i < 0), and the
    sum of these bounds the sum. Each peak's extremes lie in different places,
    so the sum is loose on a large rectangle; a best-first branch and bound
    splits the rectangles whose bound can still beat the best value sampled so
    far by more than ``tol_m`` (the sampled values are true heights, so the
    result is within ``tol_m`` of the true extreme when the search completes,
    and rigorous whenever it stops).

Raster (bicubic spline)
    The rectangle is clamped to the posts (outside them the surface is the
    clamped extension, so its range there is the range on the clamped
    rectangle), cut at the spline cells, and each piece's bicubic is rewritten
    in the piece's own coordinates and then in the Bernstein basis, whose
    least and largest coefficients bound the polynomial (the same bounds as
    ``raster._box_bounds``, vectorised); a rounding allowance of
    ``64 eps sum |P|`` is added. With the sea surface the bounds are clipped at
    0 like the surface. The same branch and bound tightens them.

``cell_bounds(xe, ye)`` tables the bounds of every cell of a grid at once
(for the peaks a pair of matrix products, since the bounds factorise), and
:class:`BoundGrid` answers range queries on unions of cells from them: the
corridor's face-by-face growth asks thousands of them.

First-order tables (``peak_cell_slope_tables``, ``raster_subbox_slope_tables``)
    add, per cell, rigorous bounds of the height at the cell's centre and of
    dh/dx, dh/dy over the cell (the peaks: per-peak interval products of the
    Gaussian factors and their derivatives, summed; the raster: the Bernstein
    coefficients of the bicubic's partial derivatives on each sub-box). Then
    ``h - a x - b y <= h(centre) - a xc - b yc + (wx / 2) max |dh/dx - a| +
    (wy / 2) max |dh/dy - b|`` on the cell (mean value theorem along an
    axis-parallel path): :meth:`BoundGrid.plane_excess`, the bound a sloped
    floor needs; with a = b = 0 it also tightens the cell's own (lo, hi).

Every bound carries a rounding allowance (the peaks: ``1e-9`` of
``|base| + sum |h_i|``); the tests compare the bounds against dense sampling
and against scipy's RectBivariateSpline.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["peak_rect_bounds", "peak_height_range", "peak_cell_bounds", "raster_piece_bounds",
           "raster_height_range", "raster_cell_bounds", "raster_subbox_bounds", "peak_cell_slope_tables",
           "raster_subbox_slope_tables", "BoundGrid", "bound_grid"]

_PEAK_ROUND = 1e-9
_RASTER_ROUND = 64.0 * 2.0 ** -52
#: most rectangles kept open by one branch and bound (then the open ones' bounds are returned: rigorous)
_MAX_OPEN = 4096
_MAX_ROUNDS = 14


# -- the peak model ----------------------------------------------------------------------------------
def _factor_range(c, s, a, b):
    """(min, max) of exp(-((x - c) / s)^2) on [a, b]; c, s (P,), a, b (R,) -> (R, P) each."""
    a = np.asarray(a, dtype=float)[:, None]
    b = np.asarray(b, dtype=float)[:, None]
    cm = np.clip(c[None, :], a, b)
    far = np.maximum(np.abs(a - c[None, :]), np.abs(b - c[None, :]))
    mx = np.exp(-(((cm - c[None, :]) / s[None, :]) ** 2))
    mn = np.exp(-((far / s[None, :]) ** 2))
    return mn, mx


def _peak_allowance(base, peaks) -> float:
    return _PEAK_ROUND * (abs(float(base)) + float(np.abs(peaks[:, 2]).sum()) + 1.0)


def peak_rect_bounds(base, peaks, x0, x1, y0, y1):
    """Per-rectangle (lo, hi) arrays of the peak model (separable per-peak bounds summed), vectorised."""
    peaks = np.asarray(peaks, dtype=float).reshape(-1, 5)
    x0, x1, y0, y1 = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (x0, x1, y0, y1))
    e = _peak_allowance(base, peaks)
    if len(peaks) == 0:
        z = np.full(x0.shape, float(base))
        return z - e, z + e
    exn, exx = _factor_range(peaks[:, 0], peaks[:, 3], x0, x1)
    eyn, eyx = _factor_range(peaks[:, 1], peaks[:, 4], y0, y1)
    h = peaks[:, 2][None, :]
    pos = h >= 0
    top = np.where(pos, h * exx * eyx, h * exn * eyn)
    bot = np.where(pos, h * exn * eyn, h * exx * eyx)
    return float(base) + bot.sum(axis=1) - e, float(base) + top.sum(axis=1) + e


def peak_cell_bounds(base, peaks, xe, ye):
    """(lo, hi) tables (len(xe) - 1, len(ye) - 1) of the peak model on the cells of a grid: since the
    per-peak bounds factorise, each table is one matrix product."""
    peaks = np.asarray(peaks, dtype=float).reshape(-1, 5)
    xe = np.asarray(xe, dtype=float)
    ye = np.asarray(ye, dtype=float)
    e = _peak_allowance(base, peaks)
    shape = (len(xe) - 1, len(ye) - 1)
    if len(peaks) == 0:
        z = np.full(shape, float(base))
        return z - e, z + e
    exn, exx = _factor_range(peaks[:, 0], peaks[:, 3], xe[:-1], xe[1:])  # (nx, P)
    eyn, eyx = _factor_range(peaks[:, 1], peaks[:, 4], ye[:-1], ye[1:])
    h = peaks[:, 2]
    hp = np.maximum(h, 0.0)
    hn = np.minimum(h, 0.0)
    hi = (exx * hp) @ eyx.T + (exn * hn) @ eyn.T
    lo = (exn * hp) @ eyn.T + (exx * hn) @ eyx.T
    # the matrix product's own rounding is within the allowance (|terms| <= sum |h|)
    return float(base) + lo - e, float(base) + hi + e


def _dfactor_range(c, s, a, b):
    """(min, max) of d/dx exp(-((x - c) / s)^2) = -2 (x - c) / s^2 exp(...) on [a, b]; -> (R, P) each.

    The derivative's extremes on an interval are at its ends or at its critical points
    x = c -+ s / sqrt(2) (values +- sqrt(2) e^(-1/2) / s) when they lie inside."""
    a = np.asarray(a, dtype=float)[:, None]
    b = np.asarray(b, dtype=float)[:, None]
    c = c[None, :]
    s = s[None, :]

    def f(x):
        u = (x - c) / s
        return -2.0 * u / s * np.exp(-u * u)

    fa, fb = f(a), f(b)
    mn = np.minimum(fa, fb)
    mx = np.maximum(fa, fb)
    top = math.sqrt(2.0) * math.exp(-0.5) / s
    xp = c - s / math.sqrt(2.0)
    xm = c + s / math.sqrt(2.0)
    mx = np.where((a <= xp) & (xp <= b), np.broadcast_to(top, mx.shape), mx)
    mn = np.where((a <= xm) & (xm <= b), np.broadcast_to(-top, mn.shape), mn)
    return mn, mx


def _interval_dot(h, plo, phi, qlo, qhi):
    """(lo, hi) tables of sum_k h_k p_k(x_i) q_k(y_j) with p_k in [plo, phi] (nx, P) of any sign and
    q_k in [qlo, qhi] (ny, P), q >= 0: interval products, each table four matrix products."""
    hp = np.maximum(h, 0.0)
    hn = np.minimum(h, 0.0)
    # max of p q over the box (q >= 0) is phi+ qhi + phi- qlo; min is plo+ qlo + plo- qhi
    hi = ((np.maximum(phi, 0.0) * hp) @ qhi.T + (np.minimum(phi, 0.0) * hp) @ qlo.T
          + (np.maximum(plo, 0.0) * hn) @ qlo.T + (np.minimum(plo, 0.0) * hn) @ qhi.T)
    lo = ((np.maximum(plo, 0.0) * hp) @ qlo.T + (np.minimum(plo, 0.0) * hp) @ qhi.T
          + (np.maximum(phi, 0.0) * hn) @ qhi.T + (np.minimum(phi, 0.0) * hn) @ qlo.T)
    return lo, hi


def peak_cell_slope_tables(base, peaks, xe, ye):
    """Per cell of a grid: rigorous bounds of the height at the cell's centre and of dh/dx, dh/dy over
    the cell, as (mid_lo, mid_hi, gx_lo, gx_hi, gy_lo, gy_hi), each (len(xe) - 1, len(ye) - 1).

    dh/dx = sum_i h_i ex_i'(x) ey_i(y): per peak the product of the derivative factor's interval
    (:func:`_dfactor_range`) and the (positive) factor's, summed; the centre height is the model
    evaluated as one matrix product. Each carries a rounding allowance of 1e-9 of its scale."""
    peaks = np.asarray(peaks, dtype=float).reshape(-1, 5)
    xe = np.asarray(xe, dtype=float)
    ye = np.asarray(ye, dtype=float)
    shape = (len(xe) - 1, len(ye) - 1)
    e = _peak_allowance(base, peaks)
    if len(peaks) == 0:
        z = np.full(shape, float(base))
        zero = np.zeros(shape)
        return z - e, z + e, zero, zero, zero, zero
    xc = 0.5 * (xe[:-1] + xe[1:])
    yc = 0.5 * (ye[:-1] + ye[1:])
    h = peaks[:, 2]
    exc = np.exp(-(((xc[:, None] - peaks[None, :, 0]) / peaks[None, :, 3]) ** 2))
    eyc = np.exp(-(((yc[:, None] - peaks[None, :, 1]) / peaks[None, :, 4]) ** 2))
    mid = float(base) + (exc * h) @ eyc.T
    exn, exx = _factor_range(peaks[:, 0], peaks[:, 3], xe[:-1], xe[1:])
    eyn, eyx = _factor_range(peaks[:, 1], peaks[:, 4], ye[:-1], ye[1:])
    dxn, dxx = _dfactor_range(peaks[:, 0], peaks[:, 3], xe[:-1], xe[1:])
    dyn, dyx = _dfactor_range(peaks[:, 1], peaks[:, 4], ye[:-1], ye[1:])
    gxl, gxh = _interval_dot(h, dxn, dxx, eyn, eyx)
    gyl, gyh = _interval_dot(h, dyn, dyx, exn, exx)
    gyl, gyh = gyl.T, gyh.T
    eg = _PEAK_ROUND * (float(np.sum(np.abs(h) * 2.0 / np.minimum(peaks[:, 3], peaks[:, 4]))) + 1.0)
    return mid - e, mid + e, gxl - eg, gxh + eg, gyl - eg, gyh + eg


def _branch_and_bound(rects, aux, bound_fn, value_fn, tol, want_max):
    """A rigorous extreme (the max when ``want_max``, else the min) over the union of ``rects`` (R, 4)
    [x0, x1, y0, y1], within ``tol`` of the true one when the search completes.

    ``bound_fn(rects, aux) -> (lo, hi)`` per rectangle; ``value_fn(x, y)`` true heights. A rectangle is
    closed once its bound cannot beat the best sampled value by more than ``tol``; the others are
    split in four (``aux`` rides along with each child)."""
    sign = 1.0 if want_max else -1.0
    lo, hi = bound_fn(rects, aux)
    b = hi if want_max else -lo
    cx = 0.5 * (rects[:, 0] + rects[:, 1])
    cy = 0.5 * (rects[:, 2] + rects[:, 3])
    best = float(np.max(sign * value_fn(cx, cy)))
    closed = -math.inf
    for _ in range(_MAX_ROUNDS):
        open_ = b > best + tol
        if np.any(~open_):
            closed = max(closed, float(b[~open_].max()))
        rects, aux, b = rects[open_], (aux[open_] if aux is not None else None), b[open_]
        if len(rects) == 0 or 4 * len(rects) > _MAX_OPEN:
            break
        xm = 0.5 * (rects[:, 0] + rects[:, 1])
        ym = 0.5 * (rects[:, 2] + rects[:, 3])
        kids = np.concatenate([
            np.column_stack([rects[:, 0], xm, rects[:, 2], ym]),
            np.column_stack([xm, rects[:, 1], rects[:, 2], ym]),
            np.column_stack([rects[:, 0], xm, ym, rects[:, 3]]),
            np.column_stack([xm, rects[:, 1], ym, rects[:, 3]])])
        aux = np.concatenate([aux] * 4) if aux is not None else None
        lo, hi = bound_fn(kids, aux)
        b = hi if want_max else -lo
        rects = kids
        cx = 0.5 * (rects[:, 0] + rects[:, 1])
        cy = 0.5 * (rects[:, 2] + rects[:, 3])
        best = max(best, float(np.max(sign * value_fn(cx, cy))))
    out = max(closed, float(b.max()) if len(b) else -math.inf, best)
    return sign * out


def _check_rect(x0, x1, y0, y1):
    x0, x1, y0, y1 = (float(v) for v in (x0, x1, y0, y1))
    if not all(math.isfinite(v) for v in (x0, x1, y0, y1)):
        raise ValueError(f"the rectangle must be finite, got {(x0, x1, y0, y1)}")
    if x1 < x0 or y1 < y0:
        raise ValueError(f"the rectangle must have x0 <= x1 and y0 <= y1, got {(x0, x1, y0, y1)}")
    return x0, x1, y0, y1


def peak_height_range(base, peaks, x0, x1, y0, y1, tol_m: float = 0.5) -> tuple[float, float]:
    """Rigorous (lo, hi) of the peak model on [x0, x1] x [y0, y1] (branch and bound to ``tol_m``)."""
    x0, x1, y0, y1 = _check_rect(x0, x1, y0, y1)
    peaks = np.asarray(peaks, dtype=float).reshape(-1, 5)

    def bound_fn(r, _aux):
        return peak_rect_bounds(base, peaks, r[:, 0], r[:, 1], r[:, 2], r[:, 3])

    def value_fn(x, y):
        h = np.full(np.shape(x), float(base))
        for px, py, ph, sx, sy in peaks:
            h = h + ph * np.exp(-(((x - px) / sx) ** 2) - ((y - py) / sy) ** 2)
        return h

    r = np.array([[x0, x1, y0, y1]])
    tol = max(float(tol_m), 0.0)
    return (_branch_and_bound(r, None, bound_fn, value_fn, tol, False),
            _branch_and_bound(r, None, bound_fn, value_fn, tol, True))


# -- the raster (bicubic spline) ---------------------------------------------------------------------
_BIN = np.array([[math.comb(k, j) for k in range(4)] for j in range(4)], dtype=float)  # _BIN[j, k] = C(k, j)
_TO_BERN = np.array([[1.0, 0.0, 0.0, 0.0],
                     [1.0, 1.0 / 3.0, 0.0, 0.0],
                     [1.0, 2.0 / 3.0, 1.0 / 3.0, 0.0],
                     [1.0, 1.0, 1.0, 1.0]])


def _reparam(a, l):
    """(R, 4, 4) matrices M with sum_k P_k (a + l s)^k = sum_j (M @ P)_j s^j: M[j, k] = C(k, j) a^(k-j) l^j."""
    a = np.asarray(a, dtype=float)[:, None, None]
    l = np.asarray(l, dtype=float)[:, None, None]
    j = np.arange(4)[None, :, None]
    k = np.arange(4)[None, None, :]
    pw = np.where(k >= j, a ** np.maximum(k - j, 0), 0.0)
    return _BIN[None] * pw * l ** j


def raster_piece_bounds(terrain, ci, cj, u0, u1, v0, v1):
    """(lo, hi) of the surface on pieces of spline cells (ci, cj): local coordinates [u0, u1] x [v0, v1]
    inside [0, 1]^2 (arrays). Bernstein bounds of the bicubic restricted to each piece, plus the
    rounding allowance, clipped at 0 with the sea surface."""
    from .raster import spline_cells

    d = terrain.spline  # (the spline's coefficients: numpy, no compiled tables)
    ci = np.asarray(ci, dtype=np.int64)
    cj = np.asarray(cj, dtype=np.int64)
    P = spline_cells(d, ci, cj)  # (R, 4, 4): h = sum P[a, b] u^a v^b
    Mx = _reparam(u0, np.asarray(u1) - np.asarray(u0))
    My = _reparam(v0, np.asarray(v1) - np.asarray(v0))
    T = np.einsum("rja,rab,rkb->rjk", Mx, P, My, optimize=True)
    B = np.einsum("ia,rab,jb->rij", _TO_BERN, T, _TO_BERN, optimize=True)
    e = _RASTER_ROUND * (np.abs(P).sum(axis=(1, 2)) + np.abs(T).sum(axis=(1, 2)) + 1.0)
    lo = B.min(axis=(1, 2)) - e
    hi = B.max(axis=(1, 2)) + e
    if d.sea:
        lo = np.maximum(lo, 0.0)
        hi = np.maximum(hi, 0.0)
    return lo, hi


def _raster_pieces(terrain, x0, x1, y0, y1):
    """The pieces (rect in world metres (R, 4), cell indices (R, 2)) of a rectangle, clamped to the posts."""
    d = terrain.spline  # (the spline's coefficients: numpy, no compiled tables)
    cx, cy = np.asarray(d.cx), np.asarray(d.cy)
    x0, x1 = np.clip([x0, x1], cx[0], cx[-1])
    y0, y1 = np.clip([y0, y1], cy[0], cy[-1])
    ia = int(np.clip(np.searchsorted(cx, x0, side="right") - 1, 0, len(cx) - 2))
    ib = int(np.clip(np.searchsorted(cx, x1, side="left") - 1, ia, len(cx) - 2))
    ja = int(np.clip(np.searchsorted(cy, y0, side="right") - 1, 0, len(cy) - 2))
    jb = int(np.clip(np.searchsorted(cy, y1, side="left") - 1, ja, len(cy) - 2))
    I, J = np.meshgrid(np.arange(ia, ib + 1), np.arange(ja, jb + 1), indexing="ij")
    I, J = I.ravel(), J.ravel()
    rx0 = np.maximum(cx[I], x0)
    rx1 = np.maximum(np.minimum(cx[I + 1], x1), rx0)
    ry0 = np.maximum(cy[J], y0)
    ry1 = np.maximum(np.minimum(cy[J + 1], y1), ry0)
    return np.column_stack([rx0, rx1, ry0, ry1]), np.column_stack([I, J])


def _raster_rect_bounds(terrain, rects, cells):
    d = terrain.spline  # (the spline's coefficients: numpy, no compiled tables)
    cx, cy = np.asarray(d.cx), np.asarray(d.cy)
    I, J = cells[:, 0], cells[:, 1]
    wx = cx[I + 1] - cx[I]
    wy = cy[J + 1] - cy[J]
    u0 = np.clip((rects[:, 0] - cx[I]) / wx, 0.0, 1.0)
    u1 = np.clip((rects[:, 1] - cx[I]) / wx, u0, 1.0)
    v0 = np.clip((rects[:, 2] - cy[J]) / wy, 0.0, 1.0)
    v1 = np.clip((rects[:, 3] - cy[J]) / wy, v0, 1.0)
    return raster_piece_bounds(terrain, I, J, u0, u1, v0, v1)


def raster_height_range(terrain, x0, x1, y0, y1, tol_m: float = 0.5) -> tuple[float, float]:
    """Rigorous (lo, hi) of a raster terrain on [x0, x1] x [y0, y1]: Bernstein bounds of the spline patches
    it overlaps (restricted to the rectangle), tightened by branch and bound to ``tol_m``."""
    x0, x1, y0, y1 = _check_rect(x0, x1, y0, y1)
    rects, cells = _raster_pieces(terrain, x0, x1, y0, y1)

    def bound_fn(r, aux):
        return _raster_rect_bounds(terrain, r, aux)

    def value_fn(x, y):
        return terrain.height_light(x, y)

    tol = max(float(tol_m), 0.0)
    return (_branch_and_bound(rects, cells, bound_fn, value_fn, tol, False),
            _branch_and_bound(rects, cells, bound_fn, value_fn, tol, True))


def _subbox_blocks(nx: int, ny: int, sub: int, rows: int = 64):
    """The raster's sub-boxes (``sub`` x ``sub`` per spline cell) in blocks of ``rows`` sub-box rows:
    (row indices, then per sub-box of the block, raveled: cell i, cell j, and the sub-box's lower
    corner u, v in the cell's unit square)."""
    jy = np.arange(ny)
    CJ = jy // sub
    V0 = (jy % sub) / sub
    for i0 in range(0, nx, rows):
        ix = np.arange(i0, min(nx, i0 + rows))
        I, J = np.meshgrid(ix // sub, CJ, indexing="ij")
        Ua, Va = np.meshgrid((ix % sub) / sub, V0, indexing="ij")
        yield ix, I.ravel(), J.ravel(), Ua.ravel(), Va.ravel()


def raster_subbox_bounds(terrain, sub: int = 2):
    """(x edges, y edges, lo, hi): the spline cells split ``sub`` x ``sub``, with the Bernstein bounds of
    each sub-box (the natural bound grid of a raster)."""
    from .raster import subbox_edges

    d = terrain.spline  # (the spline's coefficients: numpy, no compiled tables)
    cx, cy = np.asarray(d.cx), np.asarray(d.cy)
    sub = max(int(sub), 1)
    xe, ye = subbox_edges(cx, sub), subbox_edges(cy, sub)
    nx, ny = len(xe) - 1, len(ye) - 1
    lo = np.empty((nx, ny))
    hi = np.empty((nx, ny))
    for ix, I, J, Ua, Va in _subbox_blocks(nx, ny, sub):
        l, h = raster_piece_bounds(terrain, I, J, Ua, Ua + 1.0 / sub, Va, Va + 1.0 / sub)
        lo[ix] = l.reshape(len(ix), ny)
        hi[ix] = h.reshape(len(ix), ny)
    return xe, ye, lo, hi


_TO_BERN2 = np.array([[1.0, 0.0, 0.0],
                      [1.0, 0.5, 0.0],
                      [1.0, 1.0, 1.0]])


def raster_subbox_slope_tables(terrain, sub: int = 2, with_bounds: bool = False):
    """For the sub-boxes of :func:`raster_subbox_bounds`: rigorous bounds of the height at each sub-box's
    centre and of dh/dx, dh/dy over it (mid_lo, mid_hi, gx_lo, gx_hi, gy_lo, gy_hi), from the bicubic
    rewritten on the sub-box: its value at (1/2, 1/2), and the Bernstein coefficients of its partial
    derivatives (degree 2 x 3), scaled by the sub-box's widths; with the same rounding allowance. With the
    sea surface h = max(spline, 0): the centre bounds are clipped at 0 and the slope ranges of the
    sub-boxes where the spline can be negative include 0 (h is Lipschitz; its gradient is the spline's
    or 0 almost everywhere). ``with_bounds``: (xe, ye, lo, hi, tables), the sub-boxes' height bounds of
    :func:`raster_subbox_bounds` (the same numbers) computed in the same pass."""
    from .raster import spline_cells, subbox_edges

    d = terrain.spline  # (the spline's coefficients: numpy, no compiled tables)
    cx, cy = np.asarray(d.cx), np.asarray(d.cy)
    sub = max(int(sub), 1)
    nx, ny = (len(cx) - 1) * sub, (len(cy) - 1) * sub
    out = [np.empty((nx, ny)) for _ in range(8)]
    half = 0.5 ** np.arange(4)
    dj = np.arange(1, 4, dtype=float)
    for ix, I, J, Ua, Va in _subbox_blocks(nx, ny, sub):
        P = spline_cells(d, I, J)
        # (the widths as raster_piece_bounds computes them, so the bounds are the same numbers)
        T = _reparam(Ua, (Ua + 1.0 / sub) - Ua) @ P @ _reparam(Va, (Va + 1.0 / sub) - Va).transpose(0, 2, 1)
        e = _RASTER_ROUND * (np.abs(P).sum(axis=(1, 2)) + np.abs(T).sum(axis=(1, 2)) + 1.0)
        mid = (T @ half) @ half
        # d/ds and d/dt of sum T[j, k] s^j t^k on the unit square; metres: / (sub-box width)
        Ts = T[:, 1:, :] * dj[None, :, None]
        Tt = T[:, :, 1:] * dj[None, None, :]
        Bs = _TO_BERN2 @ Ts @ _TO_BERN.T
        Bt = _TO_BERN @ Tt @ _TO_BERN2.T
        wx = (cx[I + 1] - cx[I]) / sub
        wy = (cy[J + 1] - cy[J]) / sub
        es = 4.0 * e
        gxl = (Bs.min(axis=(1, 2)) - es) / wx
        gxh = (Bs.max(axis=(1, 2)) + es) / wx
        gyl = (Bt.min(axis=(1, 2)) - es) / wy
        gyh = (Bt.max(axis=(1, 2)) + es) / wy
        ml, mh = mid - e, mid + e
        B = _TO_BERN @ T @ _TO_BERN.T
        blo = B.min(axis=(1, 2)) - e
        bhi = B.max(axis=(1, 2)) + e
        if d.sea:
            wet = blo < 0.0
            blo, bhi = np.maximum(blo, 0.0), np.maximum(bhi, 0.0)
            gxl = np.where(wet, np.minimum(gxl, 0.0), gxl)
            gxh = np.where(wet, np.maximum(gxh, 0.0), gxh)
            gyl = np.where(wet, np.minimum(gyl, 0.0), gyl)
            gyh = np.where(wet, np.maximum(gyh, 0.0), gyh)
            ml, mh = np.maximum(ml, 0.0), np.maximum(mh, 0.0)
        for k, v in enumerate((ml, mh, gxl, gxh, gyl, gyh, blo, bhi)):
            out[k][ix] = v.reshape(len(ix), ny)
    if with_bounds:
        return subbox_edges(cx, sub), subbox_edges(cy, sub), out[6], out[7], tuple(out[:6])
    return tuple(out[:6])


def raster_cell_bounds(terrain, xe, ye):
    """(lo, hi) tables of a raster on the cells of any grid: per cell, the extremes of the Bernstein
    bounds of the spline sub-boxes it meets (cells outside the posts meet the border ones)."""
    sx, sy, slo, shi = raster_subbox_bounds(terrain, 2)
    g = BoundGrid(sx, sy, slo, shi)
    xe = np.asarray(xe, dtype=float)
    ye = np.asarray(ye, dtype=float)
    lo = np.empty((len(xe) - 1, len(ye) - 1))
    hi = np.empty_like(lo)
    for i in range(len(xe) - 1):
        for j in range(len(ye) - 1):
            lo[i, j], hi[i, j] = g.range(xe[i], xe[i + 1], ye[j], ye[j + 1])
    return lo, hi


# -- range queries on a table of cell bounds ---------------------------------------------------------
class BoundGrid:
    """Cell edges ``xe``, ``ye`` and tables ``lo``, ``hi`` (rigorous bounds of h on each cell).

    :meth:`range` bounds h on any rectangle by the extremes over the cells it meets (a point outside
    the edges counts as the border cell: right for the raster's clamped extension; a peak grid must
    cover every rectangle it is asked about, which :func:`bound_grid` arranges with its margin)."""

    def __init__(self, xe, ye, lo, hi, covers=None, slopes=None):
        self.xe = np.asarray(xe, dtype=float)
        self.ye = np.asarray(ye, dtype=float)
        self.lo = np.asarray(lo, dtype=float)
        self.hi = np.asarray(hi, dtype=float)
        #: (x0, x1, y0, y1) the tables are valid for (None: everywhere, clamped)
        self.covers = covers
        #: optional first-order tables (mid_lo, mid_hi, gx_lo, gx_hi, gy_lo, gy_hi): rigorous bounds of h at
        #: each cell's centre and of its partial derivatives over the cell (see :meth:`plane_excess`)
        self.slopes = None if slopes is None else tuple(np.asarray(t, dtype=float) for t in slopes)
        if self.slopes is not None:
            ml, mh, gxl, gxh, gyl, gyh = self.slopes
            self._xc = 0.5 * (self.xe[:-1] + self.xe[1:])
            self._yc = 0.5 * (self.ye[:-1] + self.ye[1:])
            hx = 0.5 * np.diff(self.xe)[:, None]
            hy = 0.5 * np.diff(self.ye)[None, :]
            # max(gh - a, a - gl) = |a - gm| + gr with gm, gr the mid-point and half-width of the range:
            # the a-independent parts are tabled once (+ 1e-6 m for this bound's float arithmetic)
            self._gmx = 0.5 * (gxh + gxl)
            self._gmy = 0.5 * (gyh + gyl)
            rad = hx * (0.5 * (gxh - gxl)) + hy * (0.5 * (gyh - gyl)) + 1e-6
            self._k_hi = mh + rad
            self._k_lo = ml - rad
            self._hx, self._hy = hx, hy
            # the first-order bound is often the tighter one on steep cells: keep the better of the two
            n = (len(self.xe) - 2, len(self.ye) - 2)
            self.hi = np.minimum(self.hi, self.plane_excess(0, n[0], 0, n[1], 0.0, 0.0, upper=True, first_order=True))
            self.lo = np.maximum(self.lo, self.plane_excess(0, n[0], 0, n[1], 0.0, 0.0, upper=False, first_order=True))

    def plane_excess(self, ia, ib, ja, jb, a: float, b: float, upper: bool = True,
                     first_order: bool | None = None) -> np.ndarray:
        """Per cell of [ia..ib] x [ja..jb]: a rigorous upper (``upper``) or lower bound of
        h(x, y) - a x - b y over the cell.

        Zeroth order: hi - min_cell(a x + b y) (lo - max_cell(...)). First order, with the slope tables:
        h - l at the centre plus, along each axis, the half-width times the largest |dh/dx - a| over the
        cell (the mean value theorem along an axis-parallel path from the centre); on a plane close to
        the terrain's own slope it is much tighter (the zeroth order pays the slope mismatch times the
        cell's width). ``first_order`` None: the first order when the tables exist (the tables' hi and lo
        already hold the better of both for a = b = 0), True: only it, False: only the zeroth order."""
        if first_order is None:
            first_order = self.slopes is not None
        if not first_order:
            xa, xb = self.xe[ia:ib + 1], self.xe[ia + 1:ib + 2]
            ya, yb = self.ye[ja:jb + 1], self.ye[ja + 1:jb + 2]
            if upper:
                return self.hi[ia:ib + 1, ja:jb + 1] - ((a * (xa if a >= 0 else xb))[:, None]
                                                        + (b * (ya if b >= 0 else yb))[None, :])
            return self.lo[ia:ib + 1, ja:jb + 1] - ((a * (xb if a >= 0 else xa))[:, None]
                                                    + (b * (yb if b >= 0 else ya))[None, :])
        sx, sy = slice(ia, ib + 1), slice(ja, jb + 1)
        lc = (a * self._xc[sx])[:, None] + (b * self._yc[sy])[None, :]
        r = self._hx[sx] * np.abs(a - self._gmx[sx, sy])
        r += self._hy[:, sy] * np.abs(b - self._gmy[sx, sy])
        if upper:
            return (self._k_hi[sx, sy] - lc) + r
        return (self._k_lo[sx, sy] - lc) - r

    def _uniform(self, e):
        """(origin, step) when the edges are evenly spaced (but for a wider last cell), else None."""
        d = np.diff(e)
        if len(d) >= 2 and np.all(np.abs(d[:-1] - d[0]) <= 1e-9 * d[0]) and d[-1] >= d[0] - 1e-9 * d[0]:
            return float(e[0]), float(d[0])
        return None

    def index_range(self, x0, x1, y0, y1):
        """(ia, ib, ja, jb): the cells [ia..ib] x [ja..jb] meeting the rectangle (a point outside the edges
        counts as the border cell). On evenly spaced edges by arithmetic, rounded outwards by a hair (a
        cell more at an exact edge: every user of the range only gets more conservative), else by
        bisection."""
        nx, ny = len(self.xe) - 1, len(self.ye) - 1
        if self.covers is not None:
            c = self.covers
            if x0 < c[0] - 1e-9 or x1 > c[1] + 1e-9 or y0 < c[2] - 1e-9 or y1 > c[3] + 1e-9:
                raise ValueError(f"rectangle {(x0, x1, y0, y1)} outside the bound grid {c}")
        if not hasattr(self, "_ux"):
            self._ux, self._uy = self._uniform(self.xe), self._uniform(self.ye)
        if self._ux is not None and self._uy is not None:
            (ox, dx), (oy, dy) = self._ux, self._uy
            ia = min(max(math.floor((x0 - ox) / dx - 1e-9), 0), nx - 1)
            ib = min(max(math.ceil((x1 - ox) / dx + 1e-9) - 1, ia), nx - 1)
            ja = min(max(math.floor((y0 - oy) / dy - 1e-9), 0), ny - 1)
            jb = min(max(math.ceil((y1 - oy) / dy + 1e-9) - 1, ja), ny - 1)
            return ia, ib, ja, jb
        ia = min(max(int(self.xe.searchsorted(x0, side="right")) - 1, 0), nx - 1)
        ib = min(max(int(self.xe.searchsorted(x1, side="left")) - 1, ia), nx - 1)
        ja = min(max(int(self.ye.searchsorted(y0, side="right")) - 1, 0), ny - 1)
        jb = min(max(int(self.ye.searchsorted(y1, side="left")) - 1, ja), ny - 1)
        return ia, ib, ja, jb

    def range(self, x0, x1, y0, y1) -> tuple[float, float]:
        ia, ib, ja, jb = self.index_range(x0, x1, y0, y1)
        return float(self.lo[ia:ib + 1, ja:jb + 1].min()), float(self.hi[ia:ib + 1, ja:jb + 1].max())

    def hi_max(self, x0, x1, y0, y1) -> float:
        ia, ib, ja, jb = self.index_range(x0, x1, y0, y1)
        return float(self.hi[ia:ib + 1, ja:jb + 1].max())

    def lo_min(self, x0, x1, y0, y1) -> float:
        ia, ib, ja, jb = self.index_range(x0, x1, y0, y1)
        return float(self.lo[ia:ib + 1, ja:jb + 1].min())


def bound_grid(terrain, x0, x1, y0, y1, cell_m: float | None = None) -> BoundGrid:
    """A :class:`BoundGrid` of ``terrain`` over [x0, x1] x [y0, y1]: the raster's spline cells split into
    sub-boxes of about ``cell_m`` (default 10 m; the border cells, twice as wide, into sub-boxes twice
    as wide), or for the peak model (and any other kind, by its :meth:`cell_bounds`) a regular grid of
    ``cell_m`` (default: the kind's feature size / 40, at most 10 m)."""
    if getattr(terrain, "kind", None) == "raster":
        # sub-boxes of at most ~cell_m (default 10 m), 2..8 per spline cell side
        d = terrain.spline  # (the spline's coefficients: numpy, no compiled tables)
        w = float(max(np.diff(np.asarray(d.cx)).max(), np.diff(np.asarray(d.cy)).max()))
        sub = int(np.clip(math.ceil(w / 2.0 / (float(cell_m) if cell_m else 10.0)), 2, 8))
        xe, ye, lo, hi, slopes = raster_subbox_slope_tables(terrain, sub, with_bounds=True)
        return BoundGrid(xe, ye, lo, hi, slopes=slopes)
    cell = float(cell_m) if cell_m else min(10.0, max(1.0, float(terrain.feature_m) / 40.0))
    nx = max(int(math.ceil((x1 - x0) / cell)), 1)
    ny = max(int(math.ceil((y1 - y0) / cell)), 1)
    xe = x0 + cell * np.arange(nx + 1)
    ye = y0 + cell * np.arange(ny + 1)
    xe[-1] = max(xe[-1], x1)
    ye[-1] = max(ye[-1], y1)
    slopes = None
    if hasattr(terrain, "peaks"):
        lo, hi = peak_cell_bounds(terrain.base_m, terrain.peaks, xe, ye)
        slopes = peak_cell_slope_tables(terrain.base_m, terrain.peaks, xe, ye)
    else:  # any other kind: its own cell bounds (the interface's generic one: the slope bound)
        lo, hi = terrain.cell_bounds(xe, ye)
    return BoundGrid(xe, ye, lo, hi, covers=(float(xe[0]), float(xe[-1]), float(ye[0]), float(ye[-1])),
                     slopes=slopes)
