"""The paper's "peak model" terrain: a sum of Gaussian peaks, and its exact Euclidean clearance.

height(x, y) = base + sum_i h_i * exp(-((x - x_i)/sx_i)^2 - ((y - y_i)/sy_i)^2)

Everything here works on the analytic formula, never on a sampled copy of it,
so it is the reference every other check (grid, FCL mesh, trajectories) is
measured against.

The nearest surface point (:func:`_surface_foot`) minimises
|p - (u, v, h(u, v))|^2 over the disc that must hold it: a stencil over the
disc, fine against the narrowest peak it can resolve (spacing <= width / 8,
at most ``_N_MAX`` points a side), plus a patch of the same relative fineness
around every peak narrower than that (a mast, an antenna: the stencil's
spacing scales with each peak, not with the disc), then damped Newton from the
best sample of the stencil and of each patch.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from .._threads import blas_single_thread, thread_map
from .base import TerrainModel, t_foot, t_height, t_height_grad
from .jit import cached_kind

__all__ = ["PeakTerrain", "PeakData"]

# Peaks are stored as an (P, 5) float64 array: x_m, y_m, h_m, sx_m, sy_m.
PX, PY, PH, PSX, PSY = range(5)


@cached_kind
class PeakData(NamedTuple):
    """What the compiled kernels get of a peak terrain."""

    base: float
    peaks: np.ndarray  # (P, 5) float64


@njit(cache=True, fastmath=False)
def _height_one(base, peaks, x, y):
    h = base
    for i in range(peaks.shape[0]):
        dx = (x - peaks[i, 0]) / peaks[i, 3]
        dy = (y - peaks[i, 1]) / peaks[i, 4]
        h += peaks[i, 2] * math.exp(-dx * dx - dy * dy)
    return h


@njit(cache=True)
def _height_derivs_one(base, peaks, x, y):
    """Height, gradient and Hessian at (x, y)."""
    h = base
    hx = 0.0
    hy = 0.0
    hxx = 0.0
    hxy = 0.0
    hyy = 0.0
    for i in range(peaks.shape[0]):
        sx = peaks[i, 3]
        sy = peaks[i, 4]
        dx = (x - peaks[i, 0]) / sx
        dy = (y - peaks[i, 1]) / sy
        e = peaks[i, 2] * math.exp(-dx * dx - dy * dy)
        if e == 0.0:
            continue  # (a far peak: 0 * inf below would be NaN)
        gx = -2.0 * dx / sx
        gy = -2.0 * dy / sy
        h += e
        hx += e * gx
        hy += e * gy
        hxx += e * (gx * gx - 2.0 / (sx * sx))
        hyy += e * (gy * gy - 2.0 / (sy * sy))
        hxy += e * gx * gy
    return h, hx, hy, hxx, hxy, hyy


# Largest stencil side over the whole search disc; work buffers are this big.
_N_MAX = 41
# Largest patch side around one narrow peak.
_PATCH_MAX = 1025

# max over u of |H_n(u)| exp(-u^2) for the Hermite polynomials H_0..H_3 (1, 2u, 4u^2 - 2, 8u^3 - 12u):
# 1, sqrt(2) e^-1/2, 2 (at 0), 3.90357 (at u = 0.5246; rounded up)
_HERMITE_MAX = (1.0, math.sqrt(2.0) * math.exp(-0.5) * (1.0 + 1e-12), 2.0, 3.9036)

# A peak whose normalised distance from the search disc exceeds this adds less
# than h * exp(-30) ~ 1e-13 h to any height there: dropped from the search.
_PRUNE2 = 30.0
# A narrow peak adds less than this (m) beyond its patch.
_PATCH_EPS_M = 1e-6
# Rows of the slope raster computed together (slope_upper_grid)
_SLOPE_ROWS = 128


@njit(cache=True)
def _prune(all_peaks, x0, x1, y0, y1, reach):
    """Indices of the peaks that matter on the box [x0, x1] x [y0, y1] (grown by ``reach``)."""
    keep = np.empty(all_peaks.shape[0], dtype=np.int64)
    m = 0
    for i in range(all_peaks.shape[0]):
        dx = max(0.0, x0 - reach - all_peaks[i, 0], all_peaks[i, 0] - x1 - reach) / all_peaks[i, 3]
        dy = max(0.0, y0 - reach - all_peaks[i, 1], all_peaks[i, 1] - y1 - reach) / all_peaks[i, 4]
        if dx * dx + dy * dy < _PRUNE2:
            keep[m] = i
            m += 1
    return keep[:m]


@njit(cache=True)
def _newton(base, peaks, px, py, pz, u, v, f, max_iter, steep):
    """Newton (Gauss-Newton where the Hessian is indefinite) on
    f(u, v) = (u-px)^2 + (v-py)^2 + (h(u,v)-pz)^2 from (u, v), accepting only descent.

    It stops once the surface point moves less than 0.1 mm: with ``steep`` the
    move is measured on the surface (a horizontal step times sqrt(1 + |grad h|^2)),
    as a needle's flank needs; otherwise horizontally."""
    for _ in range(max_iter):
        h, hx, hy, hxx, hxy, hyy = _height_derivs_one(base, peaks, u, v)
        r = h - pz
        gu = (u - px) + r * hx
        gv = (v - py) + r * hy
        a11 = 1.0 + hx * hx + r * hxx
        a12 = hx * hy + r * hxy
        a22 = 1.0 + hy * hy + r * hyy
        det = a11 * a22 - a12 * a12
        if a11 <= 0.0 or det <= 1e-12:
            a11 = 1.0 + hx * hx
            a12 = hx * hy
            a22 = 1.0 + hy * hy
            det = a11 * a22 - a12 * a12
        du = -(a22 * gu - a12 * gv) / det
        dv = -(-a12 * gu + a11 * gv) / det
        step = 1.0
        improved = False
        for _ls in range(40 if steep else 6):
            nu = u + step * du
            nv = v + step * dv
            nh = _height_one(base, peaks, nu, nv)
            nf = (nu - px) ** 2 + (nv - py) ** 2 + (nh - pz) ** 2
            if nf < f:
                u = nu
                v = nv
                f = nf
                improved = True
                break
            step *= 0.5
        # stop once the step is below 0.1 mm or descent stalls
        move2 = (du * du + dv * dv) * step * step
        if steep:
            move2 *= 1.0 + hx * hx + hy * hy
        if not improved or move2 < 1e-8:
            break
    return u, v, f


@njit(cache=True)
def _best_sample(base, peaks, px, py, pz, x0, y0, spanx, spany, nx, ny, ex, ey):
    """The best point of the nx x ny lattice over [x0, x0 + spanx] x [y0, y0 + spany] (separable:
    the peak model factorises in x and y, so it costs (nx + ny) P exponentials, not nx ny P)."""
    npk = peaks.shape[0]
    for a in range(nx):
        u = x0 + spanx * a / (nx - 1)
        for i in range(npk):
            d = (u - peaks[i, 0]) / peaks[i, 3]
            ex[a, i] = peaks[i, 2] * math.exp(-d * d)
    for b in range(ny):
        v = y0 + spany * b / (ny - 1)
        for i in range(npk):
            d = (v - peaks[i, 1]) / peaks[i, 4]
            ey[b, i] = math.exp(-d * d)
    best = np.inf
    bu = px
    bv = py
    for a in range(nx):
        u = x0 + spanx * a / (nx - 1)
        for b in range(ny):
            v = y0 + spany * b / (ny - 1)
            h = base
            for i in range(npk):
                h += ex[a, i] * ey[b, i]
            d2 = (u - px) ** 2 + (v - py) ** 2 + (h - pz) ** 2
            if d2 < best:
                best = d2
                bu = u
                bv = v
    return best, bu, bv


@njit(cache=True)
def _surface_foot(base, all_peaks, px, py, pz, radius, n_stencil):
    """Nearest surface point (u, v) within horizontal ``radius`` of (px, py), and its distance."""
    # the peaks that matter on the search disc (and Newton's reach of it)
    peaks = all_peaks[_prune(all_peaks, px - radius, px + radius, py - radius, py + radius, radius)]
    m = peaks.shape[0]
    # The stencil must be fine against the narrowest peak in reach, or Newton
    # may start in the basin of a farther surface point: spacing <= width / 8
    # (at least n_stencil points a side, at most _N_MAX).
    wmin = np.inf
    for i in range(m):
        wmin = min(wmin, peaks[i, 3], peaks[i, 4])
    n = n_stencil
    if m > 0:
        n = max(n_stencil, min(_N_MAX, int(math.ceil(2.0 * radius / (wmin / 8.0))) + 1))
    ex = np.empty((_N_MAX, m))
    ey = np.empty((_N_MAX, m))
    spacing = 2.0 * radius / (n - 1)
    best, bu, bv = _best_sample(base, peaks, px, py, pz, px - radius, py - radius, 2.0 * radius, 2.0 * radius, n, n,
                                ex, ey)
    # (np.int64 / np.bool_: run-time values, so both calls share one compiled _newton, not one per literal)
    u, v, f = _newton(base, peaks, px, py, pz, bu, bv, best, np.int64(8), np.bool_(False))
    # Peaks the stencil cannot resolve (spacing > width / 8) get a patch of their
    # own at that relative fineness, over the part of the disc where they add
    # more than _PATCH_EPS_M; Newton runs from each patch's best sample too.
    for i in range(m):
        sx = peaks[i, 3]
        sy = peaks[i, 4]
        if min(sx, sy) * 0.125 >= spacing:
            continue
        c = math.sqrt(max(math.log(max(abs(peaks[i, 2]), _PATCH_EPS_M) / _PATCH_EPS_M), 1.0))
        x0 = max(px - radius, peaks[i, 0] - c * sx)
        x1 = min(px + radius, peaks[i, 0] + c * sx)
        y0 = max(py - radius, peaks[i, 1] - c * sy)
        y1 = min(py + radius, peaks[i, 1] + c * sy)
        if x0 > x1 or y0 > y1:
            continue
        stx = min(sx * 0.125, spacing)
        sty = min(sy * 0.125, spacing)
        nx = min(_PATCH_MAX, int(math.ceil((x1 - x0) / stx)) + 1)
        ny = min(_PATCH_MAX, int(math.ceil((y1 - y0) / sty)) + 1)
        nx = max(nx, 2)
        ny = max(ny, 2)
        # (pruned from all_peaks, the same rows in the same order as from peaks: one compiled _prune)
        local = all_peaks[_prune(all_peaks, x0, x1, y0, y1, 0.0)]
        pex = np.empty((nx, local.shape[0]))
        pey = np.empty((ny, local.shape[0]))
        pb, pu, pv = _best_sample(base, local, px, py, pz, x0, y0, x1 - x0, y1 - y0, nx, ny, pex, pey)
        qu, qv, qf = _newton(base, peaks, px, py, pz, pu, pv, _height_sq(base, peaks, px, py, pz, pu, pv),
                             np.int64(200), np.bool_(True))
        # only a clearly better basin replaces the stencil's answer (the same minimum found
        # twice must not move the value by rounding)
        if qf < f * (1.0 - 1e-9):
            if True:
                u = qu
                v = qv
                f = qf
    return u, v, math.sqrt(f)


@njit(cache=True)
def _height_sq(base, peaks, px, py, pz, u, v):
    h = _height_one(base, peaks, u, v)
    return (u - px) ** 2 + (v - py) ** 2 + (h - pz) ** 2


# -- the terrain interface's primitives for PeakData ------------------------------------------------
def _is_peak_data(data) -> bool:
    return isinstance(data, types.BaseNamedTuple) and data.instance_class is PeakData


@overload(t_height, jit_options={"cache": True})
def _ov_height(data, x, y):
    if _is_peak_data(data):
        return lambda data, x, y: _height_one(data.base, data.peaks, x, y)
    return None


@overload(t_height_grad, jit_options={"cache": True})
def _ov_height_grad(data, x, y):
    if _is_peak_data(data):
        def impl(data, x, y):
            h, hx, hy, _a, _b, _c = _height_derivs_one(data.base, data.peaks, x, y)
            return h, hx, hy
        return impl
    return None


@overload(t_foot, jit_options={"cache": True})
def _ov_foot(data, px, py, pz, radius, n_stencil):
    if _is_peak_data(data):
        return lambda data, px, py, pz, radius, n_stencil: _surface_foot(data.base, data.peaks, px, py, pz,
                                                                         radius, n_stencil)
    return None


def _add_narrow_slope(out, pk, xs, ys, r: float) -> None:
    """Add to ``out`` (len(xs), len(ys)) a bound of one peak's |grad| on the disc of radius r around
    each node. With rho the normalised distance (u^2 + v^2, u = dx / sx, v = dy / sy), the peak's
    |grad| is |h| e^(-rho^2) |(2u / sx, 2v / sy)| <= |h| (2 / s_min) rho e^(-rho^2), and rho on the
    disc lies in [rho0 - r / s_min, rho0 + r / s_min]; rho e^(-rho^2) is largest at 1 / sqrt(2).
    Beyond rho = 6 (a box around the peak) it is at most 6 e^-36, added everywhere."""
    px, py, h, sx, sy = (float(v) for v in pk)
    smin = min(sx, sy)
    k = 2.0 * abs(h) / smin
    out += k * 6.0 * math.exp(-36.0)
    reach = 6.0 + r / smin
    ix = np.flatnonzero(np.abs(xs - px) <= reach * sx)
    iy = np.flatnonzero(np.abs(ys - py) <= reach * sy)
    if len(ix) == 0 or len(iy) == 0:
        return
    u = (xs[ix, None] - px) / sx
    v = (ys[None, iy] - py) / sy
    rho = np.sqrt(u * u + v * v)
    peak_at = np.clip(math.sqrt(0.5), np.maximum(rho - r / smin, 0.0), rho + r / smin)
    out[np.ix_(ix, iy)] += k * peak_at * np.exp(-peak_at * peak_at)


class PeakTerrain(TerrainModel):
    """Peak-model terrain. All methods are vectorised over points.

    Parameters
    ----------
    base_m : float
        Height of the flat ground.
    peaks : array_like, shape (P, 5)
        Rows of ``x_m, y_m, h_m, sx_m, sy_m``.
    """

    kind = "peaks"

    def __init__(self, base_m: float, peaks) -> None:
        self.base_m = float(base_m)
        arr = np.asarray(peaks, dtype=np.float64).reshape(-1, 5)
        self.peaks = np.ascontiguousarray(arr)
        self.peaks.setflags(write=False)
        # the kernels get a writable copy: the pruned peak arrays inside them are writable, and one
        # array type for both compiles every primitive once instead of once per type (a cold first
        # plan's compile time); self.peaks stays read-only, the terrain's identity
        self.data = PeakData(self.base_m, self.peaks.copy())

    @property
    def key(self) -> tuple:
        return ("peaks", self.base_m, self.peaks.tobytes())

    @property
    def feature_m(self) -> float:
        return float(self.peaks[:, 3:5].min()) if len(self.peaks) else 1e9

    # -- height and derivatives -------------------------------------------------
    def height(self, x, y) -> np.ndarray:
        """height(x, y) of the peak model, broadcasting x and y."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        h = np.full(np.broadcast(x, y).shape, self.base_m)
        for px, py, ph, sx, sy in self.peaks:
            h += ph * np.exp(-(((x - px) / sx) ** 2) - ((y - py) / sy) ** 2)
        return h

    def gradient(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy), broadcasting x and y."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast(x, y).shape
        hx = np.zeros(shape)
        hy = np.zeros(shape)
        for px, py, ph, sx, sy in self.peaks:
            dx = (x - px) / sx
            dy = (y - py) / sy
            e = ph * np.exp(-dx * dx - dy * dy)
            hx += e * (-2.0 * dx / sx)
            hy += e * (-2.0 * dy / sy)
        return hx, hy

    def height_grid(self, xs, ys) -> np.ndarray:
        """Heights on the grid xs x ys, shape (len(xs), len(ys)).

        The peak model factorises in x and y, so the grid is one matrix product.
        """
        ex, ey = self._factors(xs, ys)
        return self.base_m + (ex.T * self.peaks[:, PH]) @ ey

    def gradient_grid(self, xs, ys) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) on the grid xs x ys, each shape (len(xs), len(ys))."""
        xs = np.asarray(xs, dtype=float)
        ys = np.asarray(ys, dtype=float)
        ex, ey = self._factors(xs, ys)
        p = self.peaks
        dex = ex * (-2.0 * (xs[None, :] - p[:, PX, None]) / p[:, PSX, None] ** 2)
        dey = ey * (-2.0 * (ys[None, :] - p[:, PY, None]) / p[:, PSY, None] ** 2)
        hx = (dex.T * p[:, PH]) @ ey
        hy = (ex.T * p[:, PH]) @ dey
        return hx, hy

    def _factors(self, xs, ys):
        xs = np.asarray(xs, dtype=float)
        ys = np.asarray(ys, dtype=float)
        p = self.peaks
        ex = np.exp(-(((xs[None, :] - p[:, PX, None]) / p[:, PSX, None]) ** 2))
        ey = np.exp(-(((ys[None, :] - p[:, PY, None]) / p[:, PSY, None]) ** 2))
        return ex, ey

    def slope_upper_grid(self, xs, ys, radius_m: float) -> np.ndarray:
        """A bound of |grad h| within ``radius_m`` of each node: for the peaks wide against the radius,
        |grad| at the node plus a Taylor bound of its growth, slope + r (|Hessian| + r T3), with T3 a
        bound of their third derivatives on the square of half-width r around the node
        (:meth:`_third_derivative_grid`: local, so a peak raises it only near itself); plus, for each
        peak narrower than 20 r (a mast: there the Taylor terms exceed its steepest slope by far),
        the largest slope that peak has on the disc, from its radial profile (:func:`_add_narrow_slope`)."""
        xs = np.asarray(xs, dtype=float)
        ys = np.asarray(ys, dtype=float)
        if len(self.peaks) == 0:
            return np.zeros((len(xs), len(ys)))
        rad = float(radius_m)
        if len(xs) > _SLOPE_ROWS:
            # blocks of rows, each node's bound independent of the others: the threads share them out, BLAS
            # on one thread (acoplan._threads.blas_single_thread); fixed blocks, so the bits do not depend on
            # the number of threads; a block's arrays stay in cache
            out = np.empty((len(xs), len(ys)))
            starts = range(0, len(xs), _SLOPE_ROWS)

            def rows(i0):
                out[i0:i0 + _SLOPE_ROWS] = self.slope_upper_grid(xs[i0:i0 + _SLOPE_ROWS], ys, rad)

            with blas_single_thread():
                thread_map(rows, starts)
            return out
        narrow = np.minimum(self.peaks[:, PSX], self.peaks[:, PSY]) < 20.0 * rad
        if not narrow.any():
            return self._taylor_slope_grid(self.peaks, xs, ys, rad)
        out = self._taylor_slope_grid(self.peaks[~narrow], xs, ys, rad) if (~narrow).any() else \
            np.zeros((len(xs), len(ys)))
        for pk in self.peaks[narrow]:
            _add_narrow_slope(out, pk, xs, ys, rad)
        return out

    def _taylor_slope_grid(self, p, xs, ys, rad: float) -> np.ndarray:
        """slope + r (|Hessian| + r T3) of the peaks ``p`` (rows as :attr:`peaks`)."""
        u = (xs[None, :] - p[:, 0, None]) / p[:, 3, None]
        v = (ys[None, :] - p[:, 1, None]) / p[:, 4, None]
        ex = np.exp(-u * u)
        ey = np.exp(-v * v)
        # first and second derivatives of the 1-D factors
        ex1 = ex * (-2 * u / p[:, 3, None])
        ey1 = ey * (-2 * v / p[:, 4, None])
        ex2 = ex * ((4 * u * u - 2) / p[:, 3, None] ** 2)
        ey2 = ey * ((4 * v * v - 2) / p[:, 4, None] ** 2)
        w = p[:, 2]
        xw = ex.T * w
        x1w = ex1.T * w
        # |grad h| as sqrt(gx^2 + gy^2) in place (np.hypot's careful scaling cost a third of this method; the
        # components are far from overflow)
        slope = x1w @ ey
        np.multiply(slope, slope, out=slope)
        gy = xw @ ey1
        np.multiply(gy, gy, out=gy)
        np.add(slope, gy, out=slope)
        del gy
        np.sqrt(slope, out=slope)
        # |Hessian| (Frobenius) in place: at most four (nx, ny) arrays alive instead of seven (the same arithmetic)
        hxx = (ex2.T * w) @ ey
        np.multiply(hxx, hxx, out=hxx)
        hyy = xw @ ey2
        np.multiply(hyy, hyy, out=hyy)
        np.add(hxx, hyy, out=hxx)
        del hyy
        hxy = x1w @ ey1
        np.multiply(hxy, hxy, out=hxy)
        np.multiply(hxy, 2.0, out=hxy)  # (2 x) x == 2 (x x): scaling by 2 is exact
        np.add(hxx, hxy, out=hxx)
        del hxy
        hess = np.sqrt(hxx, out=hxx)
        t3 = self._third_derivative_grid(p, xs, ys, rad)
        t3 *= rad
        hess += t3
        hess *= rad
        slope += hess
        return slope

    def _third_derivative_grid(self, p, xs, ys, radius_m: float) -> np.ndarray:
        """A bound of the third-derivative tensor's norm of the height on the square of half-width
        ``radius_m`` around each node of xs x ys.

        For one peak h exp(-u^2) exp(-v^2) (u = dx / sx, v = dy / sy) the entry d^(a+b) / dx^a dy^b
        (a + b = 3) is h H_a(u) e^(-u^2) H_b(v) e^(-v^2) / (sx^a sy^b) up to sign, with the Hermite
        polynomials H_0..H_3 = 1, 2u, 4u^2 - 2, 8u^3 - 12u. On |u - u0| <= r / sx each factor
        |H_n(u)| e^(-u^2) is at most min(M_n, A_n(U) e^(-Umin^2)), with U, Umin the largest and
        smallest |u| there, A_n a bound of |H_n| on [-U, U] and M_n its maximum anywhere. The
        Frobenius norm (xxx, 3 x xxy, 3 x xyy, yyy) is at most E30 + sqrt(3) (E21 + E12) + E03, and
        the peaks' bounds add: four products of per-axis factors (``p``: rows as :attr:`peaks`)."""
        r = float(radius_m)
        w = np.abs(p[:, PH])

        def factors(coord, c, s):
            u0 = np.abs(coord[None, :] - c[:, None]) / s[:, None]
            big = u0 + r / s[:, None]
            small = np.maximum(u0 - r / s[:, None], 0.0)
            e = np.exp(-small * small)
            f1 = np.minimum(_HERMITE_MAX[1], 2.0 * big * e)
            f2 = np.minimum(_HERMITE_MAX[2], np.maximum(2.0, 4.0 * big * big - 2.0) * e)
            f3 = np.minimum(_HERMITE_MAX[3], (8.0 * big * big + 12.0) * big * e)
            return e, f1 / s[:, None], f2 / s[:, None] ** 2, f3 / s[:, None] ** 3

        x0, x1, x2, x3 = factors(np.asarray(xs, dtype=float), p[:, PX], p[:, PSX])
        y0, y1, y2, y3 = factors(np.asarray(ys, dtype=float), p[:, PY], p[:, PSY])
        root3 = math.sqrt(3.0)
        # the four products as one (inner dimension 4P): one output array instead of four and three sums
        left = np.concatenate([x3.T * w, x0.T * w, x2.T * (root3 * w), x1.T * (root3 * w)], axis=1)
        return left @ np.concatenate([y0, y3, y1, y2], axis=0)

    def hessian_bound(self) -> float:
        """An upper bound of the spectral norm of the Hessian of height, anywhere.

        For one peak h*exp(-u^2 - v^2) with u = dx/sx, v = dy/sy the second
        derivatives are bounded by 2h/sx^2, 2h/sy^2 and 2h e^-1/(sx sy); the
        Frobenius norm bounds the spectral norm, and the bounds add over peaks.
        """
        total = 0.0
        for _, _, ph, sx, sy in self.peaks:
            a = 2.0 / sx**2
            c = 2.0 / sy**2
            b = 2.0 * math.exp(-1.0) / (sx * sy)
            total += abs(ph) * math.sqrt(a * a + c * c + 2.0 * b * b)
        return total

    def height_range(self, x0: float, x1: float, y0: float, y1: float, tol_m: float = 0.5) -> tuple[float, float]:
        """Rigorous (lo, hi) of the height on a rectangle: per-peak separable Gaussian bounds summed, with
        branch and bound (:func:`acoplan.terrain.bounds.peak_height_range`)."""
        from .bounds import peak_height_range

        return peak_height_range(self.base_m, self.peaks, x0, x1, y0, y1, tol_m)

    def cell_bounds(self, xe, ye) -> tuple[np.ndarray, np.ndarray]:
        from .bounds import peak_cell_bounds

        return peak_cell_bounds(self.base_m, self.peaks, xe, ye)

    def slope_bound(self) -> float:
        """An upper bound of |grad height| anywhere (sum of per-peak maxima)."""
        total = 0.0
        for _, _, ph, sx, sy in self.peaks:
            # max of |grad exp(-u^2-v^2)| is sqrt(2) e^-1/2 / min(sx, sy)
            total += abs(ph) * math.sqrt(2.0) * math.exp(-0.5) / min(sx, sy)
        return total
