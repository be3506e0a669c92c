"""The paper's smoothing step: a C2 cubic spline through the discrete path nodes.

Each axis is interpolated separately by :class:`scipy.interpolate.CubicSpline`
over a common curve parameter ``s``:

* ``"chord"`` (default): ``s`` is the cumulative chord length, so ``s`` is
  roughly arc length and the spline's speed ``|r'(s)|`` stays near 1;
* ``"centripetal"``: increments are ``sqrt(chord)`` (less overshoot at sharp
  corners between long and short segments);
* ``"uniform"``: increments are 1 (a node index), used by :mod:`trajopt`,
  where the waypoint spacing is kept nearly even by the optimiser.

Consecutive duplicate nodes (zero chord, which would make the knot sequence
non-increasing) are removed first with :func:`acoplan.metrics.dedupe`; the
first and last node are kept exactly. Collinear nodes need no special case:
with chord parametrisation each coordinate is then an affine function of
``s`` and the spline reproduces the straight line exactly (curvature 0).

The samples are dense enough that the curve stays within 1 cm of the
polyline through them (a rigorous bound, :func:`chord_error`), and the
collision verdict certifies that polyline with the clearance plus that
bound, so it holds for the curve itself, not only at the samples.

A spline does not stay inside the corridor the polyline was checked in: it
can overshoot and cut into a mountain the polyline avoided. With a scenario,
:func:`spline_path` runs the certified :func:`acoplan.check_path` on the dense
samples and reports the verdict (``collision_free``, ``min_clearance_m``,
``message``); it never alters the spline to hide a violation.

Beyond the paper, ``repair=True`` keeps the clearance where it can: while the
spline cuts in, the midpoints of the polyline segments around each violation
(on the certified polyline) are added as extra interpolation nodes and the
spline is fitted again, up to ``max_repairs`` rounds. More nodes on the
polyline pull the spline towards it, so it converges to the collision-free
polyline there; the result still passes through every original node, says
how many nodes it added (``added_nodes``) and, if the rounds run out, is
still reported as not collision-free.

This module does not use Drake and must not import :mod:`trajopt`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.interpolate import CubicSpline

from .collision import PathCheck, check_path, scenario_model
from .metrics import MAX_SAMPLES, _count_limit, _number, dedupe

__all__ = ["SplineResult", "spline_path", "spline_knots", "sample_spline", "spline_curvature", "chord_error"]

Parametrization = Literal["chord", "centripetal", "uniform"]
_PARAMETRIZATIONS = ("chord", "centripetal", "uniform")
_BC_TYPES = ("not-a-knot", "natural")
#: consecutive nodes closer than this are one node (:func:`acoplan.metrics.dedupe`'s tolerance)
_DISTINCT_M = 1e-9
#: the spacing :func:`acoplan.check_path` samples the spline's polyline at (its default)
_CHECK_SPACING_M = 5.0


@dataclass(frozen=True, eq=False)
class SplineResult:
    """A smoothing spline and its dense samples.

    Attributes
    ----------
    samples_m : (K, 3) array
        Points on the spline, consecutive ones at most ``spacing_m`` apart
        (chord distance), including every node exactly and both endpoints.
    params : (K,) array
        Curve parameter of each sample.
    knots : (N,) array
        Curve parameter of each (deduplicated) node.
    nodes_m : (N, 3) array
        The deduplicated nodes the spline interpolates.
    spline : CubicSpline
        Vector-valued callable, ``spline(s) -> (..., 3)``; ``spline(s, 1)`` and
        ``spline(s, 2)`` give derivatives.
    curvature_per_m : (K,) array
        Analytic curvature |r' x r''| / |r'|^3 at each sample.
    max_curvature_per_m : float
        Maximum of ``curvature_per_m`` (a dense-sample estimate of the true max).
    length_m : float
        Length of the dense sample polyline (a lower bound of the arc length,
        within ~spacing^2 * kappa^2 / 24 relative).
    parametrization, bc_type : str
    check : PathCheck or None
        :func:`acoplan.check_path` of ``samples_m`` when a scenario was given.
    added_nodes : int
        Nodes added on the polyline by ``repair`` (0 for the paper's spline).
    """

    samples_m: np.ndarray
    params: np.ndarray
    knots: np.ndarray
    nodes_m: np.ndarray
    spline: CubicSpline
    curvature_per_m: np.ndarray
    max_curvature_per_m: float
    length_m: float
    parametrization: str
    bc_type: str
    check: PathCheck | None = None
    added_nodes: int = 0

    @property
    def collision_free(self) -> bool | None:
        """The certified verdict on the samples, or None when no scenario was given."""
        return None if self.check is None else self.check.collision_free

    @property
    def min_clearance_m(self) -> float | None:
        return None if self.check is None else self.check.min_clearance_m

    @property
    def message(self) -> str:
        if self.check is None:
            return "not checked (no scenario given)"
        if self.check.collision_free:
            return f"spline collision-free, min clearance {self.check.min_clearance_m:.1f} m"
        return "spline is NOT collision-free: " + self.check.message


def spline_knots(nodes: np.ndarray, parametrization: str = "chord") -> np.ndarray:
    """Curve parameter of each node (strictly increasing for deduplicated nodes)."""
    chord = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    if parametrization == "chord":
        inc = chord
    elif parametrization == "centripetal":
        inc = np.sqrt(chord)
    elif parametrization == "uniform":
        inc = np.ones_like(chord)
    else:
        raise ValueError(f"unknown parametrization {parametrization!r} (use 'chord', 'centripetal' or 'uniform')")
    return np.concatenate([[0.0], np.cumsum(inc)])


def spline_curvature(spline: CubicSpline, s: np.ndarray) -> np.ndarray:
    """Analytic curvature |r' x r''| / |r'|^3 at parameters ``s`` (0 where r' = 0)."""
    d1 = spline(s, 1)
    d2 = spline(s, 2)
    num = np.linalg.norm(np.cross(d1, d2), axis=-1)
    den = np.linalg.norm(d1, axis=-1) ** 3
    return np.divide(num, den, out=np.zeros_like(num), where=den > 1e-300)


def sample_spline(spline: CubicSpline, knots: np.ndarray, nodes: np.ndarray, spacing_m: float,
                  chord_tol_m: float = 0.01, max_samples: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Parameters and points with consecutive chord distance <= ``spacing_m``.

    Every knot is a sample (the node itself, bit-exact). Each knot interval is
    cut into pieces from an upper estimate of its arc length (speed sampled
    on a fine grid); any gap still above ``spacing_m`` is then bisected, so the
    bound holds exactly on the returned points. Pieces are also bisected until
    the curve is within ``chord_tol_m`` of the chord between samples: on a
    piece of parameter length ds inside one knot interval the deviation is at
    most ds^2/8 * max|r''|, and r'' of a cubic is linear there, so its largest
    norm is at one of the two ends (see :func:`chord_error`).

    More than ``max_samples`` samples (default
    :data:`acoplan.metrics.MAX_SAMPLES`) raise ValueError before they are
    made: the count of the first pass is known from the arc-length estimate,
    and each bisection round is counted before it is added.
    """
    spacing_m = _number(spacing_m, "spacing_m")
    chord_tol_m = _number(chord_tol_m, "chord_tol_m")
    limit = _count_limit(max_samples)
    h = np.diff(knots)
    nseg = len(h)
    # speed on a fine grid per interval (17 points) -> a generous arc-length estimate
    tt = np.linspace(0.0, 1.0, 17)
    sf = knots[:-1, None] + h[:, None] * tt[None, :]
    speed = np.linalg.norm(spline(sf.ravel(), 1), axis=-1).reshape(nseg, -1)
    est = speed.max(axis=1) * h * 1.05
    with np.errstate(over="ignore", invalid="ignore"):
        pieces = np.maximum(np.ceil(est / spacing_m), 1.0)
        need = float(pieces.sum()) + 1.0
    if not need <= limit:  # (inf and NaN included)
        arc = float(est.sum()) / 1.05
        room = limit - nseg - 1
        fit = f"; spacing_m >= {arc * 1.05 / room:.4g} would fit" if room > 0 and np.isfinite(arc) else ""
        raise ValueError(f"spline_path: the spline through path (arc length about {arc:.6g} m) sampled every "
                         f"spacing_m = {spacing_m:g} m needs about {need:.4g} samples, more than max_samples = "
                         f"{limit:,}{fit} (or raise the limit with max_samples=...)")
    npieces = pieces.astype(np.int64)
    seg = np.repeat(np.arange(nseg), npieces)
    starts = np.cumsum(npieces) - npieces
    k = np.arange(seg.size) - np.repeat(starts, npieces)
    s = np.concatenate([knots[seg] + h[seg] * (k / npieces[seg]), knots[-1:]])
    for _ in range(30):
        pts = spline(s)
        gap = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        bad = np.flatnonzero((gap > spacing_m) | (chord_error(spline, s) > chord_tol_m))
        if bad.size == 0:
            break
        if s.size + bad.size > limit:
            raise ValueError(f"spline_path: keeping the spline through path within {chord_tol_m:g} m of its sample "
                             f"polyline and its samples within spacing_m = {spacing_m:g} m needs more than "
                             f"max_samples = {limit:,} samples (the curve bends sharply for its size); raise the "
                             f"limit with max_samples=... or smooth a gentler path")
        s = np.sort(np.concatenate([s, 0.5 * (s[bad] + s[bad + 1])]))
    pts = spline(s)
    # nodes exactly (the spline reproduces them only to round-off)
    idx = np.searchsorted(s, knots)
    pts[idx] = nodes
    return s, pts


def chord_error(spline: CubicSpline, s: np.ndarray) -> np.ndarray:
    """Upper bound of |curve - chord| on each sample piece [s_i, s_i+1] (pieces inside one knot interval)."""
    acc = np.linalg.norm(spline(s, 2), axis=-1)
    return np.diff(s) ** 2 / 8.0 * np.maximum(acc[:-1], acc[1:])


def spline_path(path, parametrization: Parametrization = "chord", bc_type: str = "not-a-knot",
                spacing_m: float = 5.0, scenario=None, repair: bool = False, max_repairs: int = 8, *,
                max_samples: int | None = None) -> SplineResult:
    """Interpolate a discrete path by a C2 cubic spline and sample it densely.

    Parameters
    ----------
    path : array_like, shape (N, 3)
        Path nodes in metres (N >= 2 after removing consecutive duplicates:
        at least two points more than 1e-9 m apart).
    parametrization : "chord" | "centripetal" | "uniform"
        Knot spacing (see the module docstring).
    bc_type : "not-a-knot" | "natural"
        End conditions of :class:`~scipy.interpolate.CubicSpline`. With two
        nodes both give the straight segment; with three, "not-a-knot" gives
        the parabola through them.
    spacing_m : float > 0
        Maximum chord distance between consecutive samples.
    scenario : Scenario, optional
        If given, the samples are checked with :func:`acoplan.check_path`
        (certified along every sample segment) and the result is stored in
        ``check``. A spline that cuts into the terrain is reported there
        (``collision_free`` False and a message naming where), never hidden.
    repair : bool
        With a scenario: add polyline midpoints as nodes around violations and
        refit, up to ``max_repairs`` rounds (see the module docstring).
    max_repairs : int >= 0
        Refits ``repair`` may make.
    max_samples : int, optional
        The most samples made (default :data:`acoplan.metrics.MAX_SAMPLES`):
        the count is estimated from the path's length and ``spacing_m``
        before they are made, and refused with a ValueError saying the count
        and a spacing that would fit.

    Raises
    ------
    ValueError
        For a malformed path (wrong shape, non-finite values), one with fewer
        than two distinct nodes, or bad option values; each message names
        the argument.
    TypeError
        For options of the wrong type (booleans are not numbers, a number is
        not a flag).
    """
    if not isinstance(parametrization, str):
        raise TypeError(f"parametrization must be one of {', '.join(_PARAMETRIZATIONS)} (a string), "
                        f"got {type(parametrization).__name__}")
    if parametrization not in _PARAMETRIZATIONS:
        raise ValueError(f"unknown parametrization {parametrization!r} (use 'chord', 'centripetal' or 'uniform')")
    if not isinstance(bc_type, str):
        raise TypeError(f"bc_type must be 'not-a-knot' or 'natural' (a string), got {type(bc_type).__name__}")
    if bc_type not in _BC_TYPES:
        raise ValueError(f"bc_type must be 'not-a-knot' or 'natural', got {bc_type!r}")
    spacing_m = _number(spacing_m, "spacing_m")
    if scenario is not None:
        from .scenario import Scenario

        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be an acoplan.Scenario or None, got {type(scenario).__name__}")
    if not isinstance(repair, (bool, np.bool_)):
        raise TypeError(f"repair must be True or False, got {repair!r} ({type(repair).__name__})")
    repair = bool(repair)
    if isinstance(max_repairs, (bool, np.bool_)) or not isinstance(max_repairs, (int, np.integer)):
        raise TypeError(f"max_repairs must be an integer >= 0, got {max_repairs!r} ({type(max_repairs).__name__})")
    if max_repairs < 0:
        raise ValueError(f"max_repairs must be an integer >= 0, got {max_repairs}")
    max_repairs = int(max_repairs)
    limit = _count_limit(max_samples)
    if repair and scenario is None:
        raise ValueError("repair=True needs the scenario to check the spline against")
    nodes = dedupe(path, tol_m=_DISTINCT_M)
    with np.errstate(over="ignore", invalid="ignore"):
        chord = np.linalg.norm(np.diff(nodes, axis=0), axis=1) if len(nodes) > 1 else np.zeros(0)
    # dedupe keeps the first and the last point even when they coincide ([S, S, S] -> [S, S])
    if len(nodes) < 2 or not (chord > _DISTINCT_M).all():
        n = len(np.asarray(path, dtype=float))  # (validated by dedupe)
        same = f", all within {_DISTINCT_M:g} m of one another" if n >= 2 else ""
        raise ValueError(f"path needs at least two distinct points (more than {_DISTINCT_M:g} m apart) for a "
                         f"spline, got {n} point(s){same}")
    # The chord length is a lower bound of the arc length: refuse what surely needs too many samples
    # before making any (sample_spline and check_path count the rest exactly).
    with np.errstate(over="ignore", invalid="ignore"):
        length = float(chord.sum())
        need = length / spacing_m + len(nodes)
        need_check = length / _CHECK_SPACING_M + len(nodes) if scenario is not None else 0.0
    room = limit - len(nodes)
    check_fits = need_check <= limit
    if not need <= limit:
        fit = (f"; spacing_m >= {length / room:.4g} would fit" if room > 0 and np.isfinite(length) and check_fits
               else "")
        raise ValueError(f"spline_path: a path of length {length:.6g} m sampled every spacing_m = {spacing_m:g} m "
                         f"needs at least {need:.4g} samples, more than max_samples = {limit:,}{fit} (or raise the "
                         f"limit with max_samples=...)")
    if not check_fits:
        raise ValueError(f"spline_path: a path of length {length:.6g} m checked against the scenario every "
                         f"{_CHECK_SPACING_M:g} m needs at least {need_check:.4g} samples, more than max_samples = "
                         f"{limit:,} (whatever spacing_m; raise the limit with max_samples=...)")
    original = len(nodes)
    for round_ in range(max_repairs + 1 if repair else 1):
        res = _fit(nodes, parametrization, bc_type, spacing_m, scenario, limit)
        if not repair or res.check.collision_free or round_ == max_repairs:
            break
        nodes = _refine_nodes(nodes, res, scenario)
    return SplineResult(**{**res.__dict__, "added_nodes": len(nodes) - original})


def _fit(nodes, parametrization, bc_type, spacing_m, scenario, max_samples: int = MAX_SAMPLES) -> SplineResult:
    knots = spline_knots(nodes, parametrization)
    spline = CubicSpline(knots, nodes, axis=0, bc_type=bc_type)
    s, pts = sample_spline(spline, knots, nodes, spacing_m, max_samples=max_samples)
    kappa = spline_curvature(spline, s)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    chk = None
    if scenario is not None:
        # the curve strays at most chord_error from the sampled polyline, so the
        # polyline is certified with that much more clearance, and under a ceiling lowered by
        # what that can add to the height above ground (err sqrt(1 + G^2), G the slope bound)
        err = float(chord_error(spline, s).max()) if len(s) > 1 else 0.0
        ceiling = scenario.vehicle.max_agl_m
        if ceiling is not None:
            g = float(scenario.terrain.slope_bound())
            ceiling = max(ceiling - err * float(np.sqrt(1.0 + g * g)), 0.0)
        model = scenario_model(scenario, clearance_m=scenario.clearance_m + err, max_agl_m=ceiling)
        chk = check_path(scenario, pts, model=model, max_samples=max_samples)
    return SplineResult(samples_m=pts, params=s, knots=knots, nodes_m=nodes, spline=spline,
                        curvature_per_m=kappa, max_curvature_per_m=float(kappa.max()) if kappa.size else 0.0,
                        length_m=length, parametrization=parametrization, bc_type=bc_type, check=chk)


def _refine_nodes(nodes: np.ndarray, res: SplineResult, scenario) -> np.ndarray:
    """Nodes plus the midpoints of the polyline segments next to every violation."""
    pts = res.samples_m
    # a sample is bad if it is too close to the terrain or overshoots the world
    # box; its knot interval names the polyline segment to split. The exact
    # clearance is needed only where the cheap certified lower bound is below the
    # threshold (elsewhere the exact value is above it too).
    limit = scenario.clearance_m + 1e-6
    near = np.flatnonzero(scenario_model(scenario).values(pts, need=-np.inf) < limit + 1e-6)
    too_close = np.zeros(len(pts), dtype=bool)
    if near.size:
        too_close[near] = scenario.terrain.clearance(pts[near], cap_m=2 * scenario.clearance_m + 1.0) < limit
    outside = ((pts < 0.0) | (pts > scenario.size)).any(axis=1)
    if scenario.vehicle.max_agl_m is not None:
        outside |= scenario.terrain.vertical_gap(pts) > scenario.vehicle.max_agl_m
    bad = np.flatnonzero(too_close | outside)
    if bad.size == 0 and res.check.first_bad_segment is not None:
        bad = np.array([res.check.first_bad_segment])
    seg = np.clip(np.searchsorted(res.knots, res.params[bad], side="right") - 1, 0, len(nodes) - 2)
    split = np.unique(np.clip(np.concatenate([seg - 1, seg, seg + 1]), 0, len(nodes) - 2))
    mids = 0.5 * (nodes[split] + nodes[split + 1])
    return np.insert(nodes, split + 1, mids, axis=0)
