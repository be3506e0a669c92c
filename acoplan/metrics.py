"""Geometric quality metrics for 3D polylines and densely sampled curves.

Everything here is pure geometry in metres: no obstacles, no dynamics. All
functions accept an ``array_like`` of shape ``(N, 3)`` and are vectorised over
points, so they stay cheap on dense spline samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "MAX_COORDINATE_M", "MAX_SAMPLES", "PathMetrics", "curvature_stats", "dedupe", "discrete_curvature",
    "geometry_metrics", "path_length", "resample_polyline", "sample_count", "smoothness", "turning_angles",
    "turning_points",
]

# Side lengths below this are treated as a repeated point in curvature
# triples; 1/(a*b*c) would otherwise turn round-off into huge fake curvature.
_DEGENERATE_M = 1e-12

#: The most samples a densification (:func:`resample_polyline`, :func:`acoplan.check_path`,
#: :func:`acoplan.smoothing.spline_path`) makes without being asked for more with ``max_samples=``:
#: some 50 MB of points, and a few seconds of clearance work at most. The count is estimated
#: from the path's length and the spacing *before* anything of that size is allocated.
MAX_SAMPLES = 2_000_000


#: Coordinates larger than this (in magnitude) are refused by the geometry functions here: they
#: are no flight's metres, and the products the metrics form (cubes of lengths) would overflow.
MAX_COORDINATE_M = 1e15


def _as_path(path, name: str = "path", max_abs: float = MAX_COORDINATE_M) -> np.ndarray:
    """``path`` as a finite float (N, 3) array; ValueError/TypeError naming ``name`` otherwise.

    Booleans, strings and complex numbers are not coordinates (numpy would
    silently turn ``True`` into 1.0 and ``"5"`` into 5.0); neither are values
    beyond ``max_abs``.
    """
    if isinstance(path, (str, bytes)):
        raise TypeError(f"{name} must be an (N, 3) array of numbers (metres), got a string")
    try:
        raw = path if isinstance(path, np.ndarray) else np.asarray(path)
    except (TypeError, ValueError) as exc:  # ragged nesting and the like
        raise ValueError(f"{name} must be an (N, 3) array of numbers (metres), got {_brief(path)} ({exc})") from None
    kind = raw.dtype.kind
    if kind in "iuf" and not isinstance(path, np.ndarray):
        # nested lists: numpy turns a True among numbers into 1 without a word
        try:
            obj = np.asarray(path, dtype=object)
        except (TypeError, ValueError):
            obj = np.empty(0, dtype=object)
        if any(isinstance(v, (bool, np.bool_)) for v in obj.flat):
            raise TypeError(f"{name} must contain numbers only (metres), got a boolean among them")
    if kind == "O":
        # mixed Python objects: numpy would coerce bools and numeric strings without a word
        for v in raw.flat:
            if isinstance(v, (bool, np.bool_, str, bytes, complex)):
                raise TypeError(f"{name} must contain numbers only (metres), got {v!r} ({type(v).__name__})")
    elif kind == "b":
        raise TypeError(f"{name} must contain numbers (metres), got booleans")
    elif kind in "USV":
        raise TypeError(f"{name} must contain numbers (metres), got {raw.dtype} values")
    elif kind == "c":
        raise TypeError(f"{name} must contain real numbers (metres), got complex values")
    elif kind in "mM":
        raise TypeError(f"{name} must contain numbers (metres), got {raw.dtype} values")
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 3) array of numbers (metres), got {_brief(path)} ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    if arr.size and max_abs < np.inf:
        big = float(np.abs(arr).max())
        if big > max_abs:
            raise ValueError(f"{name} has a coordinate of magnitude {big:.3g} m, beyond {max_abs:g} m")
    return arr


def _brief(x) -> str:
    r = repr(x)
    return r if len(r) <= 60 else r[:57] + "..."


def _number(value, name: str, *, minimum: float = 0.0, strict: bool = True) -> float:
    """A finite real number > ``minimum`` (>= with ``strict=False``); bools are not numbers.

    TypeError for a non-number, ValueError for a bad value; both name ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {_brief(value)} ({type(value).__name__})")
    v = float(value)
    if not np.isfinite(v) or v < minimum or (strict and v == minimum):
        rel = ">" if strict else ">="
        raise ValueError(f"{name} must be a finite number {rel} {minimum:g}, got {value!r}")
    return v


def _count_limit(max_samples, name: str = "max_samples") -> int:
    """``max_samples`` as an int >= 1 (None: :data:`MAX_SAMPLES`)."""
    if max_samples is None:
        return MAX_SAMPLES
    if isinstance(max_samples, (bool, np.bool_)) or not isinstance(max_samples, (int, np.integer)):
        raise TypeError(f"{name} must be an integer >= 1 or None, got {_brief(max_samples)} "
                        f"({type(max_samples).__name__})")
    if max_samples < 1:
        raise ValueError(f"{name} must be an integer >= 1 or None, got {max_samples}")
    return int(max_samples)


def _subdivision(p: np.ndarray, spacing_m: float, max_samples: int, what: str = "resample_polyline") -> np.ndarray:
    """Pieces per segment of :func:`resample_polyline` (``max(ceil(L / spacing_m), 1)``), after
    checking that the samples (their sum + 1) fit in ``max_samples``: nothing proportional to the
    sample count is allocated before that."""
    with np.errstate(over="ignore", invalid="ignore"):
        lengths = _segments(p)[1]
        pieces = np.maximum(np.ceil(lengths / spacing_m), 1.0)
        total = float(pieces.sum()) + 1.0
    if not total <= max_samples:  # (also catches inf and NaN from overflowing coordinates)
        length = float(lengths.sum())
        if np.isfinite(length):
            # uniform spacing s gives at most sum(L_i / s + 1) + 1 samples
            room = max_samples - len(lengths) - 1
            fit = f"; spacing_m >= {length / room:.4g} would fit" if room > 0 and length > 0 else ""
            size = f"path of length {length:.6g} m"
        else:
            fit = ""
            size = "path whose length overflows (coordinates too large)"
        raise ValueError(
            f"{what}: a {size} sampled every spacing_m = {spacing_m:g} m needs {total:.4g} samples, more than "
            f"max_samples = {max_samples:,}{fit} (or raise the limit with max_samples=...)")
    return pieces.astype(np.int64)


def sample_count(path, spacing_m: float) -> int:
    """How many points :func:`resample_polyline` returns for ``path`` and ``spacing_m`` (computed
    from the segment lengths, without making them). Raises as resample_polyline would."""
    p = _as_path(path)
    spacing_m = _number(spacing_m, "spacing_m")
    if len(p) < 2:
        return len(p)
    return int(_subdivision(p, spacing_m, np.iinfo(np.int64).max // 2).sum()) + 1


def _segments(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # coordinates near the float limit overflow to inf lengths: reported as such, without a warning
    with np.errstate(over="ignore", invalid="ignore"):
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
        Both survive even when they coincide: a path whose points are all
        within ``tol_m`` of their predecessors comes back as its first and
        last point (two equal points for ``[S, S, S]``), so callers needing
        distinct points test the result's segment lengths.

    Notes
    -----
    The test is against the *immediately preceding input* point, not the last
    kept one, so that the filter is a single vectorised mask. A long run of
    sub-tolerance steps can therefore drift; with the default ``tol_m`` this is
    far below any planning resolution.
    """
    p = _as_path(path)
    tol_m = _number(tol_m, "tol_m", strict=False)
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
    tol_rad = _number(tol_rad, "tol_rad", strict=False)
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


def resample_polyline(path, spacing_m: float, max_samples: int | None = None) -> np.ndarray:
    """Densify a polyline so consecutive points are at most ``spacing_m`` apart.

    Each segment of length ``L`` is split into ``max(ceil(L / spacing_m), 1)``
    equal pieces, so every original vertex (including repeated ones) and both
    endpoints appear exactly in the output and the length is unchanged.

    Parameters
    ----------
    path : array_like, shape (N, 3)
    spacing_m : float
        Maximum spacing, strictly positive.
    max_samples : int, optional
        Refuse (ValueError naming the count and a spacing that would fit) to
        make more points than this; default :data:`MAX_SAMPLES`. The count is
        known from the segment lengths before anything is allocated.

    Returns
    -------
    ndarray, shape (K, 3)
    """
    p = _as_path(path)
    spacing_m = _number(spacing_m, "spacing_m")
    limit = _count_limit(max_samples)
    if len(p) < 2:
        return p.copy()
    n_sub = _subdivision(p, spacing_m, limit)
    seg = np.diff(p, axis=0)
    seg_idx = np.repeat(np.arange(len(seg)), n_sub)
    # Position of each output point within its own segment: a global counter
    # minus the (repeated) index at which that segment's block starts.
    starts = np.cumsum(n_sub) - n_sub
    k = np.arange(seg_idx.size) - np.repeat(starts, n_sub)
    t = k / n_sub[seg_idx]
    # t == 0 reproduces p[i] exactly, so vertices are not perturbed.
    pts = p[seg_idx] + t[:, None] * seg[seg_idx]
    return np.vstack([pts, p[-1:]])


def _resampled_at(p: np.ndarray, n_sub: np.ndarray, starts: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Points ``g`` (indices into ``resample_polyline(p, ...)``, whose subdivision is ``n_sub``
    with block starts ``starts``) without making the others; bit-identical to that output."""
    g = np.asarray(g, dtype=np.int64)
    last = g >= int(starts[-1] + n_sub[-1])
    seg_idx = np.clip(np.searchsorted(starts, g, side="right") - 1, 0, len(n_sub) - 1)
    k = g - starts[seg_idx]
    t = k / n_sub[seg_idx]
    seg = p[seg_idx + 1] - p[seg_idx]
    pts = p[seg_idx] + t[:, None] * seg
    if last.any():
        pts[last] = p[-1]
    return pts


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


def seed_problem(p: np.ndarray) -> str:
    """Why the float array ``p`` is no seed path ("" when it is one): its shape, or its non-finite points."""
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1:
        return f"seed path must be a finite (N, 3) array, got shape {p.shape}"
    bad = int((~np.isfinite(p)).any(axis=1).sum())
    return f"seed path must be a finite (N, 3) array, got {bad} non-finite point(s) of {len(p)}" if bad else ""


def clean_seed(scenario, seed) -> np.ndarray:
    """The seed as a polyline from exactly the start to exactly the goal, without repeated points (metres).

    The start and goal are prepended / appended when the seed does not begin / end within 1e-9 m
    of them. Raises ValueError for a seed that is not a finite (N, 3) array or has no length."""
    p = np.asarray(seed, dtype=float)
    problem = seed_problem(p)
    if problem:
        raise ValueError(problem)
    start, goal = np.asarray(scenario.start, dtype=float), np.asarray(scenario.goal, dtype=float)
    if np.linalg.norm(p[0] - start) > 1e-9:
        p = np.vstack([start, p])
    if np.linalg.norm(p[-1] - goal) > 1e-9:
        p = np.vstack([p, goal])
    p[0], p[-1] = start, goal
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    p = p[np.concatenate([[True], seg > 1e-9])]
    if len(p) < 2:
        raise ValueError("seed path has no length (start == goal?)")
    return p
