"""Signed distance to the terrain with a gradient (normal), for linearisation.

Two sources, selected by ``RefineOptions.distance``:

``"analytic"`` (default)
    The peak model's exact Euclidean distance, by the same method as
    :meth:`acoplan.Terrain.clearance` (a stencil over the disc that must hold
    the nearest surface point, then damped Newton), but also returning the
    nearest surface point ("foot"). Above the surface the normal is
    ``(p - foot) / |p - foot|``, the exact gradient of the distance wherever
    it is differentiable. The search radius is capped at ``cap_m``: a value
    above the cap only means "at least about cap_m", which is all the
    optimiser needs (constraints that far from active carry no information).
    About 6 us per point on a 30-peak terrain.

``"fcl"``
    :meth:`acoplan.FclTerrain.nearest` (python-fcl distance to a BVH triangle
    mesh of the terrain, combined with the analytic height test), about 25 us
    per point plus a one-off mesh build (0.4 s at 50 m vertex spacing on a
    10 x 10 km world). The mesh is a piecewise-linear interpolant of the
    surface, so its distance is off by up to the mesh's chord error:
    :attr:`FclDistance.chord_error_m` is *measured* (at edge midpoints and
    triangle centroids, where a linear interpolant deviates most) and the
    optimiser adds it to the clearance margin. The rigorous bound
    ``FclTerrain.chord_error_m`` (Hessian bound * edge^2 / 2) is far looser
    (hundreds of metres on the bundled scenarios) and is reported, not used.

Below the surface both use the height-test normal ``(-h_x, -h_y, 1)/norm``
(pointing up and out of the terrain), which pushes a buried point out along
the shortest vertical-ish route and never flips between the two sides of a
mountain the way the nearest-surface-point direction can.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acoplan.terrain import _N_MAX, Terrain, _height_derivs_one, _height_one, _surface_foot

__all__ = ["AnalyticDistance", "FclDistance", "make_distance"]


@njit(cache=True)
def _foot_one(base, peaks, px, py, pz, radius, n):
    """Nearest surface point (u, v) within horizontal ``radius`` of (px, py), and its distance.

    acoplan's own search (stencil refined against the narrowest peak, then
    damped Newton), so the optimiser and the final check agree.
    """
    ex = np.empty((_N_MAX, peaks.shape[0]))
    ey = np.empty((_N_MAX, peaks.shape[0]))
    return _surface_foot(base, peaks, px, py, pz, radius, n, ex, ey)


@njit(cache=True)
def _distance_kernel(base, peaks, pts, cap, n_stencil):
    m = pts.shape[0]
    dist = np.empty(m)
    normal = np.empty((m, 3))
    for k in range(m):
        px = pts[k, 0]
        py = pts[k, 1]
        pz = pts[k, 2]
        h, hx, hy, _a, _b, _c = _height_derivs_one(base, peaks, px, py)
        gap = pz - h
        gn = math.sqrt(1.0 + hx * hx + hy * hy)
        if gap <= 0.0:
            # buried (or on the surface): height-test normal, exact negative distance
            radius = min(-gap, cap)
            if radius > 0.0:
                _u, _v, d = _foot_one(base, peaks, px, py, pz, radius, n_stencil)
                d = min(d, -gap)
            else:
                d = 0.0
            dist[k] = -d
            normal[k, 0] = -hx / gn
            normal[k, 1] = -hy / gn
            normal[k, 2] = 1.0 / gn
            continue
        radius = min(gap, cap)
        u, v, d = _foot_one(base, peaks, px, py, pz, radius, n_stencil)
        if d >= gap:
            # the point straight below is the best found
            d = gap
            u = px
            v = py
        fz = _height_one(base, peaks, u, v)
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
            # foot straight below: the distance gradient is the surface normal there
            normal[k, 0] = -hx / gn
            normal[k, 1] = -hy / gn
            normal[k, 2] = 1.0 / gn
    return dist, normal


class AnalyticDistance:
    """Exact signed distance and normal from the analytic peak model (metres)."""

    name = "analytic"
    chord_error_m = 0.0

    def __init__(self, terrain: Terrain, cap_m: float = 400.0, n_stencil: int = 9):
        self.terrain = terrain
        self.cap_m = float(cap_m)
        self.n_stencil = int(n_stencil)

    def query(self, points_m) -> tuple[np.ndarray, np.ndarray]:
        p = np.ascontiguousarray(np.asarray(points_m, dtype=np.float64).reshape(-1, 3))
        t = self.terrain
        return _distance_kernel(t.base_m, t.peaks, p, self.cap_m, self.n_stencil)


class FclDistance:
    """Signed distance and normal from :class:`acoplan.FclTerrain` (metres)."""

    name = "fcl"

    def __init__(self, terrain: Terrain, extent_m, spacing_m: float = 50.0):
        from acoplan.collision import FclTerrain

        self.terrain = terrain
        self.fcl = FclTerrain(terrain, extent_m, spacing_m=spacing_m)
        self.spacing_m = float(spacing_m)
        self.rigorous_chord_error_m = float(self.fcl.chord_error_m)
        self.chord_error_m = self._measured_chord_error()

    def _measured_chord_error(self) -> float:
        v = self.fcl.vertices
        tri = self.fcl.triangles
        a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
        pts = np.concatenate([(a + b) / 2, (b + c) / 2, (c + a) / 2, (a + b + c) / 3])
        err = np.abs(pts[:, 2] - self.terrain.height(pts[:, 0], pts[:, 1]))
        # interior of a triangle can deviate a bit more than these probes: 25 % headroom
        return float(1.25 * err.max())

    def query(self, points_m) -> tuple[np.ndarray, np.ndarray]:
        d, _near, normal = self.fcl.nearest(points_m)
        return d, normal


_CACHE: dict = {}


def make_distance(scenario, kind: str = "analytic", fcl_spacing_m: float = 50.0):
    """The distance source of a scenario (FCL meshes are cached: they take ~0.4 s to build)."""
    if kind == "analytic":
        return AnalyticDistance(scenario.terrain)
    if kind == "fcl":
        key = (scenario.base_m, scenario.peaks, scenario.world.size_m, float(fcl_spacing_m))
        d = _CACHE.get(key)
        if d is None:
            if len(_CACHE) >= 4:
                _CACHE.pop(next(iter(_CACHE)))
            d = FclDistance(scenario.terrain, scenario.size, spacing_m=fcl_spacing_m)
            _CACHE[key] = d
        return d
    raise ValueError(f"unknown distance source {kind!r} (use 'analytic' or 'fcl')")
