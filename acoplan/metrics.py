"""Geometric quality metrics for 3D polylines and densely sampled curves.

Everything here is pure geometry in metres: no obstacles, no dynamics. All
functions accept an ``array_like`` of shape ``(N, 3)`` and are vectorised over
points, so they stay cheap on dense spline samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "PathMetrics", "curvature_stats", "dedupe", "discrete_curvature", "geometry_metrics",
    "path_length", "resample_polyline", "smoothness", "turning_angles", "turning_points",
]

# Side lengths below this are treated as a repeated point in curvature
# triples; 1/(a*b*c) would otherwise turn round-off into huge fake curvature.
_DEGENERATE_M = 1e-12


def _as_path(path, name: str = "path") -> np.ndarray:
    arr = np.asarray(path, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    return arr


def _segments(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    seg = np.diff(p, axis=0)
    return seg, np.linalg.norm(seg, axis=1)


def path_length(path) -> float:
    """Total length of a polyline.

    Parameters
    ----------
    path : array_like, shape (N, 3)
        Vertices in metres.

    Returns
    -------
    float
        Sum of segment lengths in metres; 0.0 for fewer than two points.
    """
    p = _as_path(path)
    return float(_segments(p)[1].sum()) if len(p) >= 2 else 0.0


def dedupe(path, tol_m: float = 1e-9) -> np.ndarray:
    """Drop consecutive points closer than ``tol_m`` to their predecessor.

    Parameters
    ----------
    path : array_like, shape (N, 3)
    tol_m : float
        Distance below which a point counts as a repeat of the previous one.

    Returns
    -------
    ndarray, shape (K, 3)
        A copy with the first and last input points preserved bit-for-bit.

    Notes
    -----
    The test is against the *immediately preceding input* point, not the last
    kept one, so that the filter is a single vectorised mask. A long run of
    sub-tolerance steps can therefore drift; with the default ``tol_m`` this is
    far below any planning resolution.
    """
    p = _as_path(path)
    if len(p) < 2:
        return p.copy()
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = _segments(p)[1] > tol_m
    if not keep[-1]:
        # The goal must survive exactly, so a trailing duplicate run is
        # represented by its last point rather than its first (unless that
        # first point is the start, which must also survive).
        last_kept = np.flatnonzero(keep)[-1]
        if last_kept != 0:
            keep[last_kept] = False
        keep[-1] = True
    return p[keep].copy()


def turning_angles(path) -> np.ndarray:
    """Heading change at each interior vertex after :func:`dedupe`.

    Returns
    -------
    ndarray, shape (M,)
        Radians in ``[0, pi]``: 0 for straight continuation, pi for reversal.
        ``M = K - 2`` for ``K`` deduplicated points (empty if ``K < 3``).

    Notes
    -----
    ``arctan2(|a x b|, a . b)`` is used because ``arccos`` of a normalised dot
    product loses precision near 0 and pi, exactly where small kinks and
    reversals live.
    """
    q = dedupe(path)
    if len(q) < 3:
        return np.zeros(0)
    seg = np.diff(q, axis=0)
    a, b = seg[:-1], seg[1:]
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    return np.arctan2(cross, np.einsum("ij,ij->i", a, b))


def turning_points(path, tol_rad: float = 1e-3) -> int:
    """Number of interior vertices whose turning angle exceeds ``tol_rad``."""
    return int(np.count_nonzero(turning_angles(path) > tol_rad))


def smoothness(path) -> float:
    """OMPL's ``PathGeometric::smoothness`` of a polyline, in 1/m^2.

    For each consecutive triple with ``a = |p1 - p0|``, ``b = |p2 - p1|`` and
    turning angle ``theta`` (pi minus the interior angle at ``p1``) this adds
    ``(2 * theta / (a + b)) ** 2``. Lower is smoother; 0 for a straight line or
    fewer than three points. Applied after :func:`dedupe`.

    Notes
    -----
    OMPL guards its ``acos`` with an open interval, which silently scores an
    exact reversal (theta = pi) as 0. Here a reversal contributes
    ``(2 * pi / (a + b)) ** 2``; for every other path the values agree. OMPL's
    repeated-point triples (NaN there) are removed by the dedupe instead.
    """
    q = dedupe(path)
    if len(q) < 3:
        return 0.0
    lengths = _segments(q)[1]
    k = 2.0 * turning_angles(q) / (lengths[:-1] + lengths[1:])
    return float(np.sum(k * k))


def discrete_curvature(samples) -> np.ndarray:
    """Menger curvature of every consecutive triple of points.

    ``kappa = 4 * area / (a * b * c) = 2 * sin(theta) / |p2 - p0|`` with
    ``theta`` the turning angle at the middle point: the reciprocal radius of
    the circle through the three points, which is exact for points on a circle.

    Parameters
    ----------
    samples : array_like, shape (N, 3)
        Points along a curve, ideally densely and roughly evenly spaced.

    Returns
    -------
    ndarray, shape (max(N - 2, 0),)
        Curvature in 1/m; 0 for collinear triples or triples containing a
        repeated point.
    """
    p = _as_path(samples, "samples")
    if len(p) < 3:
        return np.zeros(0)
    u, v, w = p[1:-1] - p[:-2], p[2:] - p[1:-1], p[2:] - p[:-2]
    lu, lv, lw = (np.linalg.norm(x, axis=1) for x in (u, v, w))
    # |u x v| = 2 * triangle area.
    num = 2.0 * np.linalg.norm(np.cross(u, v), axis=1)
    den = lu * lv * lw
    ok = (lu > _DEGENERATE_M) & (lv > _DEGENERATE_M) & (lw > _DEGENERATE_M)
    return np.divide(num, den, out=np.zeros_like(num), where=ok)


def curvature_stats(samples) -> tuple[float, float]:
    """``(max, mean)`` of :func:`discrete_curvature`; ``(0.0, 0.0)`` if N < 3."""
    kappa = discrete_curvature(samples)
    if kappa.size == 0:
        return 0.0, 0.0
    return float(kappa.max()), float(kappa.mean())


def resample_polyline(path, spacing_m: float) -> np.ndarray:
    """Densify a polyline so consecutive points are at most ``spacing_m`` apart.

    Each segment of length ``L`` is split into ``max(ceil(L / spacing_m), 1)``
    equal pieces, so every original vertex (including repeated ones) and both
    endpoints appear exactly in the output and the length is unchanged.

    Parameters
    ----------
    path : array_like, shape (N, 3)
    spacing_m : float
        Maximum spacing, strictly positive.

    Returns
    -------
    ndarray, shape (K, 3)
    """
    p = _as_path(path)
    if not (np.isfinite(spacing_m) and spacing_m > 0):
        raise ValueError(f"spacing_m must be a positive finite number, got {spacing_m!r}")
    if len(p) < 2:
        return p.copy()
    seg, lengths = _segments(p)
    n_sub = np.maximum(np.ceil(lengths / spacing_m).astype(np.int64), 1)
    seg_idx = np.repeat(np.arange(len(seg)), n_sub)
    # Position of each output point within its own segment: a global counter
    # minus the (repeated) index at which that segment's block starts.
    starts = np.cumsum(n_sub) - n_sub
    k = np.arange(seg_idx.size) - np.repeat(starts, n_sub)
    t = k / n_sub[seg_idx]
    # t == 0 reproduces p[i] exactly, so vertices are not perturbed.
    pts = p[seg_idx] + t[:, None] * seg[seg_idx]
    return np.vstack([pts, p[-1:]])


@dataclass(frozen=True)
class PathMetrics:
    """Summary geometry of one path (lengths in m, angles in rad)."""

    length_m: float
    turning_angle_sum_rad: float
    turning_angle_max_rad: float
    turning_points: int
    smoothness: float
    max_curvature_per_m: float
    mean_curvature_per_m: float
    n_points: int

    def to_dict(self) -> dict[str, float | int]:
        """Plain ``dict`` of the fields, e.g. for JSON output."""
        return asdict(self)


def geometry_metrics(path, curve_samples=None) -> PathMetrics:
    """Compute :class:`PathMetrics` for a waypoint polyline.

    Parameters
    ----------
    path : array_like, shape (N, 3)
        Waypoints in metres; length, turning and smoothness come from here.
    curve_samples : array_like, shape (S, 3), optional
        Dense samples of the curve actually flown (e.g. a smoothing spline).
        If given, curvature statistics are taken from these.

    Returns
    -------
    PathMetrics
        ``n_points`` is the number of input waypoints, before dedupe.

    Notes
    -----
    Without ``curve_samples`` the curvature is the Menger curvature at the
    (deduplicated) polyline vertices: the radius of the circle through each
    vertex and its neighbours. That is a meaningful discrete measure for
    comparing polylines, but not the curvature of a flyable curve (a true
    corner has infinite curvature), it shrinks as segments get longer, and it
    is 0 at an exact reversal because the triple is collinear.
    """
    p = _as_path(path)
    angles = turning_angles(p)
    samples = dedupe(p) if curve_samples is None else _as_path(curve_samples, "curve_samples")
    kmax, kmean = curvature_stats(samples)
    return PathMetrics(
        length_m=path_length(p),
        turning_angle_sum_rad=float(angles.sum()),
        turning_angle_max_rad=float(angles.max()) if angles.size else 0.0,
        turning_points=turning_points(p),
        smoothness=smoothness(p),
        max_curvature_per_m=kmax,
        mean_curvature_per_m=kmean,
        n_points=int(len(p)),
    )
