"""The paper's "peak model" terrain and its Euclidean clearance.

height(x, y) = base + sum_i h_i * exp(-((x - x_i)/sx_i)^2 - ((y - y_i)/sy_i)^2)

Everything here works on the analytic formula, never on a sampled copy of it,
so it is the reference every other check (grid, FCL mesh, trajectories) is
measured against.

*Clearance* is the signed Euclidean distance from a point to the surface
z = height(x, y): positive above it, negative below. It is computed by
minimising |p - (u, v, height(u, v))| over (u, v): a 7x7 stencil over the only
disc that can hold the nearest surface point (radius |z - height(x, y)|, since
the point straight below is at that distance), then Newton steps from the best
sample. The vertical gap z - height(x, y) is always an upper bound of it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["Terrain"]

# Peaks are stored as an (P, 5) float64 array: x_m, y_m, h_m, sx_m, sy_m.
PX, PY, PH, PSX, PSY = range(5)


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
        gx = -2.0 * dx / sx
        gy = -2.0 * dy / sy
        h += e
        hx += e * gx
        hy += e * gy
        hxx += e * (gx * gx - 2.0 / (sx * sx))
        hyy += e * (gy * gy - 2.0 / (sy * sy))
        hxy += e * gx * gy
    return h, hx, hy, hxx, hxy, hyy


# Largest stencil side (see _surface_distance); work buffers are this big.
_N_MAX = 41

# A peak whose normalised distance from the search disc exceeds this adds less
# than h * exp(-30) ~ 1e-13 h to any height there: dropped from the search.
_PRUNE2 = 30.0


@njit(cache=True)
def _surface_distance(base, all_peaks, px, py, pz, radius, n_stencil, ex, ey):
    """Distance from (px, py, pz) to the surface, searching horizontally within radius."""
    return _surface_foot(base, all_peaks, px, py, pz, radius, n_stencil, ex, ey)[2]


@njit(cache=True)
def _surface_foot(base, all_peaks, px, py, pz, radius, n_stencil, ex, ey):
    """Nearest surface point (u, v) within horizontal ``radius`` of (px, py), and its distance.

    ``ex`` and ``ey`` are work buffers of shape (_N_MAX, P).
    """
    # keep only the peaks that matter on the search disc (and Newton's reach of it)
    keep = np.empty(all_peaks.shape[0], dtype=np.int64)
    m = 0
    for i in range(all_peaks.shape[0]):
        dx = max(0.0, abs(px - all_peaks[i, 0]) - 2.0 * radius) / all_peaks[i, 3]
        dy = max(0.0, abs(py - all_peaks[i, 1]) - 2.0 * radius) / all_peaks[i, 4]
        if dx * dx + dy * dy < _PRUNE2:
            keep[m] = i
            m += 1
    peaks = all_peaks[keep[:m]]
    # The stencil must be fine against the narrowest peak in reach, or Newton
    # may start in the basin of a farther surface point: spacing <= width / 8
    # (at least n_stencil points a side, at most _N_MAX).
    wmin = np.inf
    for i in range(m):
        wmin = min(wmin, peaks[i, 3], peaks[i, 4])
    n = n_stencil
    if m > 0:
        n = max(n_stencil, min(_N_MAX, int(math.ceil(2.0 * radius / (wmin / 8.0))) + 1))
    best = np.inf
    bu = px
    bv = py
    npk = peaks.shape[0]
    # Separable stencil: the peak model factorises in x and y, so n x n samples
    # cost 2 n P exponentials instead of n^2 P.
    for a in range(n):
        u = px - radius + 2.0 * radius * a / (n - 1)
        for i in range(npk):
            d = (u - peaks[i, 0]) / peaks[i, 3]
            ex[a, i] = peaks[i, 2] * math.exp(-d * d)
    for b in range(n):
        v = py - radius + 2.0 * radius * b / (n - 1)
        for i in range(npk):
            d = (v - peaks[i, 1]) / peaks[i, 4]
            ey[b, i] = math.exp(-d * d)
    for a in range(n):
        u = px - radius + 2.0 * radius * a / (n - 1)
        for b in range(n):
            v = py - radius + 2.0 * radius * b / (n - 1)
            h = base
            for i in range(npk):
                h += ex[a, i] * ey[b, i]
            d2 = (u - px) ** 2 + (v - py) ** 2 + (h - pz) ** 2
            if d2 < best:
                best = d2
                bu = u
                bv = v
    # Newton (Gauss-Newton where the Hessian is indefinite) on
    # f(u, v) = (u-px)^2 + (v-py)^2 + (h(u,v)-pz)^2, accepting only descent.
    u = bu
    v = bv
    f = best
    for _ in range(8):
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
        for _ls in range(6):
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
        if not improved or (du * du + dv * dv) * step * step < 1e-8:
            break
    return u, v, math.sqrt(f)


@njit(cache=True)
def _clearance_kernel(base, peaks, points, cap, n_stencil):
    n = points.shape[0]
    out = np.empty(n)
    ex = np.empty((_N_MAX, peaks.shape[0]))
    ey = np.empty((_N_MAX, peaks.shape[0]))
    for k in range(n):
        px = points[k, 0]
        py = points[k, 1]
        pz = points[k, 2]
        gap = pz - _height_one(base, peaks, px, py)
        mag = abs(gap)
        if mag == 0.0:
            out[k] = 0.0
            continue
        radius = min(mag, cap)
        d = _surface_distance(base, peaks, px, py, pz, radius, n_stencil, ex, ey)
        d = min(d, mag)
        out[k] = d if gap > 0.0 else -d
    return out


@njit(cache=True)
def _heights_kernel(base, peaks, xy):
    n = xy.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = _height_one(base, peaks, xy[k, 0], xy[k, 1])
    return out


class Terrain:
    """Peak-model terrain. All methods are vectorised over points.

    Parameters
    ----------
    base_m : float
        Height of the flat ground.
    peaks : array_like, shape (P, 5)
        Rows of ``x_m, y_m, h_m, sx_m, sy_m``.
    """

    def __init__(self, base_m: float, peaks) -> None:
        self.base_m = float(base_m)
        arr = np.asarray(peaks, dtype=np.float64).reshape(-1, 5)
        self.peaks = np.ascontiguousarray(arr)
        self.peaks.setflags(write=False)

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

    def slope_bound(self) -> float:
        """An upper bound of |grad height| anywhere (sum of per-peak maxima)."""
        total = 0.0
        for _, _, ph, sx, sy in self.peaks:
            # max of |grad exp(-u^2-v^2)| is sqrt(2) e^-1/2 / min(sx, sy)
            total += abs(ph) * math.sqrt(2.0) * math.exp(-0.5) / min(sx, sy)
        return total

    # -- clearance ----------------------------------------------------------------
    def vertical_gap(self, points) -> np.ndarray:
        """z - height(x, y): an upper bound of the Euclidean clearance."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        return p[:, 2] - self.height(p[:, 0], p[:, 1])

    def clearance(self, points, cap_m: float = 1000.0) -> np.ndarray:
        """Signed Euclidean distance from each point to the surface.

        Exact (to ~1e-6 m) wherever the true distance is below ``cap_m``; beyond
        it the search disc is capped and the value is only known to exceed
        roughly ``cap_m``. Negative below the surface.
        """
        p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        return _clearance_kernel(self.base_m, self.peaks, p, float(cap_m), 5)

    def heights_at(self, xy) -> np.ndarray:
        """height at each row of an (N, 2) array (compiled)."""
        q = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        return _heights_kernel(self.base_m, self.peaks, q)
