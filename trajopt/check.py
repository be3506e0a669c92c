"""The independent final check: it decides ``feasible``, not the optimiser.

Everything is recomputed from the sampled ``(times_s, positions_m)`` (and,
when given, ``velocities_mps``) alone:

* terrain: :func:`acoplan.check_path` on the samples, i.e. *certified* along
  every segment between consecutive samples (Lipschitz bound + bisection on
  the exact analytic clearance), and the exact clearance at samples every
  <= 5 m must be >= clearance_m;
* world box: every sample inside [0, size] (and so every segment: the box is
  convex);
* curvature: Menger curvature of every consecutive sample triple
  <= (1 + curvature_tolerance) / min_turn_radius;
* speed: |p_{k+1} - p_k| / (t_{k+1} - t_k) <= (1 + tol) v_max per segment;
* acceleration: the second-order finite difference
  2 (u_k - u_{k-1}) / (dt_{k-1} + dt_k) of the segment velocities u at each
  interior sample, and at the two ends the change from the boundary
  velocity (``v_start`` / ``v_end``, rest by default) to the first (last)
  segment velocity over half that segment's duration, <= (1 + tol) a_max;
* endpoints equal to the scenario's start and goal (to 1e-9 m), times
  strictly increasing, sample spacing <= max_spacing_m;
* ceiling (``Limits.max_agl_m``): the sample polyline certified under it by
  check_path (bisection on z - h, see :mod:`acoplan.collision`);
* climb and sink (``Limits.max_climb_mps`` / ``max_sink_mps``): the vertical
  speed dz / dt of every segment <= (1 + tol) times the rate.

With ``velocities_mps`` (as :func:`trajopt.refine` always passes) the flown
curve itself is certified too: the C1 cubic Hermite in time through the
samples with those velocities (:func:`trajopt.result.hermite_coefficients`,
what ``Trajectory.__call__`` evaluates). Per piece [t_k, t_k+1] (duration h,
chord c = p_k+1 - p_k, unit u), all bounds rigorous:

* acceleration: r'' is affine in t, so max |r''| on the piece is the larger
  of its two end values (exact); <= (1 + tol) a_max;
* speed: |r'(t)| <= max(|r'(t_k)|, |r'(t_k+1)|) + h^2/8 |r'''| (r' minus
  its linear interpolant has the constant second derivative r''');
  <= (1 + tol) v_max;
* deviation from the chord: r(t) - p_k = a(t) u + w(t) with w normal to the
  chord and zero at both ends, so |w| <= h^2/8 max |w''| (w'' affine: the
  larger end value), and a(t) a cubic whose range on the piece is computed
  exactly (ends and critical points). The distance from the curve to the
  segment is at most delta_k = max |w| + the part of a outside [0, |c|];
* clearance: the exact clearance d_min of the sample polyline every <= 5 m
  (from :func:`acoplan.check_path`) proves clearance >= d_min - 2.5 m -
  max delta_k everywhere on the curve (the distance is 1-Lipschitz). When
  that is not enough, the polyline is certified again by check_path with a
  clearance model demanding clearance_m + delta
  (``acoplan.collision.scenario_model``; delta = max delta_k rounded up to a
  1-2-5 step, so the models are cached);
* world box: the exact per-axis range of every piece;
* ceiling: a point of the curve within delta of the polyline has a height
  above ground at most delta sqrt(1 + G^2) above the polyline's there (G the
  terrain's slope bound), so the polyline is certified under the ceiling
  lowered by that (rounded up to a 1-2-5 step);
* climb and sink: the vertical velocity of each piece is a quadratic in t,
  whose range is exact (ends and vertex);
* curvature: |r' x r''| / |r'|^3 bounded per piece (:func:`curvature_bound`,
  Bernstein bounds of two quartics, on 16 and then 256 parts of a piece where
  the coarser bound is not enough) <= (1 + curvature_tolerance) /
  min_turn_radius, wherever the speed is at least 5 % of v_max (from rest
  the curvature of a cubic is unbounded and a turn radius means nothing);
  an outside sweep found a trajectory checked at its samples only turning
  at 194 m against 200 m between them;
* boundary state: velocities_mps[0] and [-1] equal v_start and v_end.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from acoplan.collision import PathCheck, check_path, scenario_model
from acoplan.metrics import discrete_curvature

from .limits import Limits
from .result import TrajectoryMetrics, TrajectoryStatus, hermite_coefficients

__all__ = ["TrajectoryCheck", "check_trajectory", "finite_difference_kinematics", "curve_bounds"]

#: check_path's spacing of the exact clearance samples (its default ``spacing_m``)
_CHECK_SPACING_M = 5.0
# the flown curve's curvature is checked where its speed is at least this fraction of v_max
_CURVATURE_MIN_SPEED = 0.05


@dataclass(frozen=True)
class TrajectoryCheck:
    """Outcome of :func:`check_trajectory`.

    ``failures`` lists ``(status, message)`` in priority order (clearance,
    curvature, speed, acceleration, world, endpoints, sampling); ``status``
    is the first one's, or "success" (a :class:`TrajectoryStatus`).
    ``curve`` is None without velocities, else a dict: ``max_deviation_m``
    (the largest delta_k, see the module docstring), ``max_speed_bound_mps``,
    ``max_accel_mps2``, ``collision_free`` and ``clearance_proof`` (how the
    curve's clearance was proved).
    """

    feasible: bool
    status: TrajectoryStatus
    message: str
    failures: tuple
    path: PathCheck
    metrics: TrajectoryMetrics
    worst: dict
    curve: dict | None = None


def finite_difference_kinematics(times_s, positions_m, v_start=None, v_end=None):
    """Segment speeds (K-1,) and sample acceleration magnitudes (K,) from samples alone."""
    t = np.asarray(times_s, dtype=float)
    p = np.asarray(positions_m, dtype=float)
    dt = np.diff(t)
    u = np.diff(p, axis=0) / dt[:, None]
    speed = np.linalg.norm(u, axis=1)
    acc = np.zeros((len(p), 3))
    if len(p) >= 3:
        acc[1:-1] = 2.0 * (u[1:] - u[:-1]) / (dt[:-1] + dt[1:])[:, None]
    vs = np.zeros(3) if v_start is None else np.asarray(v_start, dtype=float)
    ve = np.zeros(3) if v_end is None else np.asarray(v_end, dtype=float)
    acc[0] = (u[0] - vs) / (0.5 * dt[0])
    acc[-1] = (ve - u[-1]) / (0.5 * dt[-1])
    return speed, np.linalg.norm(acc, axis=1)


def _cubic_range(A, B, C, h):
    """Exact (min, max) of f(x) = A x^3 + B x^2 + C x over x in [0, h] (elementwise over pieces)."""
    A, B, C, h = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (A, B, C, h)))
    cands = [np.zeros_like(h), h]
    # critical points: 3 A x^2 + 2 B x + C = 0 (stable roots q / a and c / q)
    qa, qb, qc = 3.0 * A, 2.0 * B, C
    disc = qb * qb - 4.0 * qa * qc
    sq = np.sqrt(np.maximum(disc, 0.0))
    q = -0.5 * (qb + np.where(qb >= 0.0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        x1 = np.where(qa != 0.0, q / qa, np.where(qb != 0.0, -qc / qb, 0.0))
        x2 = np.where(q != 0.0, qc / q, 0.0)
    for x in (x1, x2):
        x = np.where(np.isfinite(x) & (disc >= 0.0), x, 0.0)
        cands.append(np.clip(x, 0.0, h))
    vals = np.stack([((A * x + B) * x + C) * x for x in cands])
    return vals.min(axis=0), vals.max(axis=0)


def curve_bounds(times_s, positions_m, velocities_mps) -> dict:
    """Rigorous per-piece bounds of the cubic Hermite through the samples (see the module docstring).

    Returns arrays over the K - 1 pieces: ``accel_max`` (exact max |r''|),
    ``speed_bound`` (an upper bound of |r'|), ``deviation`` (an upper bound
    of the distance from the curve to its chord), ``lo`` / ``hi`` ((K-1, 3),
    the exact per-axis range of the curve), and the piece ``coefficients``
    (:func:`trajopt.result.hermite_coefficients`).
    """
    t = np.asarray(times_s, dtype=float)
    p = np.asarray(positions_m, dtype=float)
    c = hermite_coefficients(t, p, velocities_mps)  # (4, K-1, 3): c0 x^3 + c1 x^2 + c2 x + c3, x = t - t_k
    h = np.diff(t)
    hc = h[:, None]
    acc0 = 2.0 * c[1]
    acc1 = 6.0 * c[0] * hc + 2.0 * c[1]
    accel_max = np.maximum(np.linalg.norm(acc0, axis=1), np.linalg.norm(acc1, axis=1))
    vel1 = (3.0 * c[0] * hc + 2.0 * c[1]) * hc + c[2]
    jerk = 6.0 * np.linalg.norm(c[0], axis=1)
    speed_bound = np.maximum(np.linalg.norm(c[2], axis=1), np.linalg.norm(vel1, axis=1)) + h * h / 8.0 * jerk
    chord = np.diff(p, axis=0)
    L = np.linalg.norm(chord, axis=1)
    u = np.divide(chord, L[:, None], out=np.zeros_like(chord), where=L[:, None] > 0.0)
    # normal part w'' = r'' - (u . r'') u: affine in t, largest at an end
    w0 = acc0 - np.sum(acc0 * u, axis=1, keepdims=True) * u
    w1 = acc1 - np.sum(acc1 * u, axis=1, keepdims=True) * u
    wmax = h * h / 8.0 * np.maximum(np.linalg.norm(w0, axis=1), np.linalg.norm(w1, axis=1))
    # along the chord, a(x) = u . (r - p_k), and the three axes: cubics without constant term,
    # ranged at once (columns: along, x, y, z)
    cols = [np.column_stack([np.sum(c[j] * u, axis=1), c[j]]) for j in range(3)]
    mn, mx = _cubic_range(cols[0], cols[1], cols[2], hc)
    over = np.maximum(np.maximum(-mn[:, 0], mx[:, 0] - L), 0.0)
    # + the float rounding of the coefficients and of the curve's end values (~1e-16 relative)
    deviation = wmax + over + 1e-12 * max(float(np.abs(p).max(initial=1.0)), 1.0)
    lo = p[:-1] + mn[:, 1:]
    hi = p[:-1] + mx[:, 1:]
    return dict(accel_max=accel_max, speed_bound=speed_bound, deviation=deviation, lo=lo, hi=hi, coefficients=c)


def _quartic_range(a, x0, d):
    """Bernstein bounds (lo, hi) of the quartics sum_i a[..., i] x^i on [x0, x0 + d] (broadcasting a (..., 5)
    with x0 and d (...)): the coefficients of q(s) = p(x0 + d s) on [0, 1] in the Bernstein basis hold the
    polynomial's range between their least and largest."""
    from math import comb

    b = []  # power coefficients of q in s
    for j in range(5):
        acc = 0.0
        for i in range(j, 5):
            acc = acc + comb(i, j) * a[..., i] * x0 ** (i - j)
        b.append(acc * d ** j)
    beta = [sum(comb(k, j) / comb(4, j) * b[j] for j in range(k + 1)) for k in range(5)]
    beta = np.stack(beta, axis=-1)
    return beta.min(axis=-1), beta.max(axis=-1)


def curvature_bound(coefficients, h, pieces: int = 1, min_speed: float = 0.0):
    """An upper bound of the curvature |r' x r''| / |r'|^3 of each cubic piece (coefficients as
    :func:`trajopt.result.hermite_coefficients`, durations h) wherever its speed is at least
    ``min_speed``, and a lower bound of its speed, over ``pieces`` equal parts of each (the bounds
    tighten as the parts shrink).

    With r' = 3 c0 x^2 + 2 c1 x + c2 and r'' = 6 c0 x + 2 c1, the cross product is the quadratic
    N = -6 (c0 x c1) x^2 + 6 (c2 x c0) x + 2 (c2 x c1): |N|^2 and |r'|^2 are quartics, bounded on each
    part by their Bernstein coefficients. A part whose speed stays below ``min_speed`` counts 0; on a
    part that is slower than it only in places, the curvature where the speed reaches it is at most
    max |N| / min_speed^3 (a piece from rest is not skipped for its slow start: an outside sweep found a
    KTO piece from hover turning at 1018 m against 1500 m at 7.5 % of v_max, left unchecked). Returns
    (curvature bound, speed bound from below); the curvature bound is inf where the speed bound is 0
    (and ``min_speed`` is 0)."""
    c0, c1, c2 = coefficients[0], coefficients[1], coefficients[2]
    A = -6.0 * np.cross(c0, c1)
    B = 6.0 * np.cross(c2, c0)
    C = 2.0 * np.cross(c2, c1)
    P, Q, R = 3.0 * c0, 2.0 * c1, c2

    def quartic(u, v, w):  # |u x^2 + v x + w|^2
        dot = lambda a, b: np.sum(a * b, axis=-1)  # noqa: E731
        return np.stack([dot(w, w), 2.0 * dot(v, w), dot(v, v) + 2.0 * dot(u, w), 2.0 * dot(u, v), dot(u, u)],
                        axis=-1)

    qn = quartic(A, B, C)[:, None, :]
    qv = quartic(P, Q, R)[:, None, :]
    d = (np.asarray(h, dtype=float) / pieces)[:, None]
    x0 = d * np.arange(pieces)[None, :]
    _, n_hi = _quartic_range(qn, x0, d)
    v_lo, v_hi = _quartic_range(qv, x0, d)  # of the speed squared
    v_lo = np.maximum(v_lo, 0.0)
    floor2 = min_speed * min_speed
    with np.errstate(divide="ignore", invalid="ignore"):
        den = np.maximum(v_lo, floor2)
        kap = np.where(den > 0.0, np.sqrt(np.maximum(n_hi, 0.0)) / den ** 1.5, np.inf)
    if min_speed > 0.0:
        kap = np.where(v_hi >= floor2, kap, 0.0)
    return kap.max(axis=1) * (1.0 + 1e-9), np.sqrt(v_lo.min(axis=1))


def _local_ceiling_margins(scenario, p, dev) -> np.ndarray:
    """Per piece of the sample polyline p (deviations dev of the curve from it), how much higher above the
    ground the curve can be than the polyline: dev sqrt(1 + G^2) with G a bound of the terrain's slope within
    reach of the piece (half its horizontal length plus dev around its midpoint), from a raster of slope
    bounds (spacing s: each piece takes its nearest node's bound for a radius grown by s / sqrt(2)), rounded
    up to the 1-2-5 steps."""
    mid = 0.5 * (p[:-1, :2] + p[1:, :2])
    half = 0.5 * np.linalg.norm(p[1:, :2] - p[:-1, :2], axis=1) + dev
    lo, hi = mid.min(axis=0), mid.max(axis=0)
    s = max(10.0, float(max(hi - lo)) / 200.0)  # at most ~200 x 200 nodes
    xs = np.arange(lo[0], hi[0] + s, s)
    ys = np.arange(lo[1], hi[1] + s, s)
    g = np.asarray(scenario.terrain.slope_upper_grid(xs, ys, float(half.max()) + s / math.sqrt(2.0)), dtype=float)
    ix = np.clip(np.rint((mid[:, 0] - lo[0]) / s).astype(int), 0, len(xs) - 1)
    iy = np.clip(np.rint((mid[:, 1] - lo[1]) / s).astype(int), 0, len(ys) - 1)
    gi = g[ix, iy]
    return np.array([_step_up(float(d) * math.sqrt(1.0 + float(v) * float(v))) for d, v in zip(dev, gi)])


def _step_up(x: float) -> float:
    """The smallest value of the 1-2-5 series (from 1 mm up) that is >= x."""
    if x <= 1e-3:
        return 1e-3
    e = 10.0 ** math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0, 20.0):
        if m * e >= x:
            return m * e
    return x


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.1f}" for v in p) + ")"


def _boundary(v, name):
    if v is None:
        return np.zeros(3)
    v = np.asarray(v, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ValueError(f"{name} must be a finite 3-vector, got {v!r}")
    return v


def _check_curve(scenario, sc_lim, lim, t, p, vel, vs, ve, pc, tol, curvature_tol, failures, worst):
    """The flown curve's checks (module docstring); appends to ``failures``, returns the curve summary."""
    cb = curve_bounds(t, p, vel)
    dev = cb["deviation"]
    kd = int(np.argmax(dev))
    max_dev = float(dev[kd])
    info = dict(max_deviation_m=max_dev, max_speed_bound_mps=float(cb["speed_bound"].max()),
                max_accel_mps2=float(cb["accel_max"].max()))
    c = float(lim.clearance_m)
    # clearance: the Lipschitz margin first (no extra model), check_path with +delta otherwise.
    # pc.min_clearance_m is check_path's exact clearance of the polyline resampled every <= 5 m
    # (spacing_m, passed explicitly), exact below its search cap max(4 c, 200 m): only then is it used
    cap = max(4.0 * sc_lim.clearance_m, 200.0)
    slack = pc.min_clearance_m - 0.5 * _CHECK_SPACING_M - max_dev - 1e-6 - c
    if not pc.collision_free or pc.min_clearance_m < c:
        info.update(collision_free=False, clearance_proof="the sample polyline already fails")
    elif pc.min_clearance_m < cap and slack >= 0.0:
        info.update(collision_free=True,
                    clearance_proof=f"min polyline clearance {pc.min_clearance_m:.2f} m - 2.5 m - deviation "
                                    f"{max_dev:.3g} m >= {c:g} m")
    else:
        extra = _step_up(max_dev)
        model = scenario_model(sc_lim, clearance_m=c + extra)
        pc2 = check_path(sc_lim, p, model=model)
        info.update(collision_free=bool(pc2.collision_free),
                    clearance_proof=f"check_path with clearance {c:g} + {extra:g} m (curve within {max_dev:.3g} m "
                                    "of the polyline)")
        if not pc2.collision_free:
            i = pc2.first_bad_segment
            where = f"segment {i} {_fmt(p[i])} -> {_fmt(p[i + 1])}, t = {t[i]:.1f} s" if i is not None else "?"
            failures.append(("infeasible_clearance",
                             f"clearance of the flown curve: not certified with {c:g} + {extra:g} m on the "
                             f"sample polyline (the curve is within {dev[i] if i is not None else max_dev:.3g} m "
                             f"of it) at {where}"))
    # speed and acceleration of the curve
    k = int(np.argmax(cb["speed_bound"]))
    worst["curve_speed"] = (info["max_speed_bound_mps"], tuple(p[k]))
    if info["max_speed_bound_mps"] > lim.v_max_mps * (1.0 + tol):
        failures.append(("infeasible_speed", f"speed of the flown curve: up to {info['max_speed_bound_mps']:.2f} m/s "
                                             f"> {lim.v_max_mps} m/s between {_fmt(p[k])} and {_fmt(p[k + 1])}, "
                                             f"t = {t[k]:.1f} s"))
    k = int(np.argmax(cb["accel_max"]))
    worst["curve_acceleration"] = (info["max_accel_mps2"], tuple(p[k]))
    if info["max_accel_mps2"] > lim.a_max_mps2 * (1.0 + tol):
        failures.append(("infeasible_acceleration", f"acceleration of the flown curve: {info['max_accel_mps2']:.3f} "
                                                    f"m/s^2 > {lim.a_max_mps2} m/s^2 between {_fmt(p[k])} and "
                                                    f"{_fmt(p[k + 1])}, t = {t[k]:.1f} s"))
    # the ceiling above ground: the polyline under a ceiling lowered by what the curve can add
    if lim.max_agl_m is not None and pc.under_ceiling:
        g = float(scenario.terrain.slope_bound())
        extra = _step_up(max_dev * math.sqrt(1.0 + g * g))
        info["ceiling_margin_m"] = extra
        low = lim.max_agl_m - extra
        ok = low >= 0.0
        if ok:
            model = scenario_model(sc_lim).with_ceiling(low)
            ok = bool(model.segments_under_ceiling(p[:-1], p[1:]).all())
        if not ok and max_dev > 0.0:
            # the terrain's slope bound anywhere can be far above the slope near the curve (a mast elsewhere:
            # an outside sweep found 214 where the curve saw 8.7, a 10 m margin and a false infeasible): per
            # piece, the slope within reach of it
            extras = _local_ceiling_margins(scenario, p, dev)
            ok = bool(np.all(extras <= lim.max_agl_m))
            for e in np.unique(extras) if ok else ():
                on = extras == e
                model = scenario_model(sc_lim).with_ceiling(lim.max_agl_m - float(e))
                if not bool(model.segments_under_ceiling(p[:-1][on], p[1:][on]).all()):
                    ok = False
                    break
            if ok:
                extra = float(extras.max())
                info["ceiling_margin_m"] = extra
        if not ok:
            failures.append(("infeasible_ceiling", f"ceiling of the flown curve: not certified {extra:g} m under "
                                                   f"{lim.max_agl_m:g} m above ground (the curve is within "
                                                   f"{max_dev:.3g} m of the sample polyline)"))
    # vertical speed of the curve: r_z' = 3 c0 x^2 + 2 c1 x + c2 on [0, h], ranged exactly
    cz = cb["coefficients"][:, :, 2]
    h = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        xv = np.where(cz[0] != 0.0, -cz[1] / (3.0 * cz[0]), 0.0)
    xv = np.clip(np.nan_to_num(xv), 0.0, h)
    vz = np.stack([cz[2], (3.0 * cz[0] * h + 2.0 * cz[1]) * h + cz[2], (3.0 * cz[0] * xv + 2.0 * cz[1]) * xv + cz[2]])
    info["max_climb_mps"] = float(vz.max(initial=0.0))
    info["max_sink_mps"] = float(-vz.min(initial=0.0))
    for key, rate, value, word in (("max_climb_mps", lim.max_climb_mps, vz.max(axis=0), "climb"),
                                   ("max_sink_mps", lim.max_sink_mps, -vz.min(axis=0), "sink")):
        if rate is not None and value.size and value.max() > rate * (1.0 + tol):
            k = int(np.argmax(value))
            failures.append((f"infeasible_{word}", f"{word} rate of the flown curve: {value[k]:.2f} m/s > {rate:g} "
                                                   f"m/s between {_fmt(p[k])} and {_fmt(p[k + 1])}, t = {t[k]:.1f} s"))
    # curvature of the flown curve, where it moves (at rest, as at a start from hover, a turn radius means
    # nothing and the curvature of a cubic from rest is unbounded): per piece, then per 16th and 256th of a piece
    # where the whole piece's bound is not enough
    limit = (1.0 + curvature_tol) / lim.min_turn_radius_m
    v_min = _CURVATURE_MIN_SPEED * lim.v_max_mps
    kb, _ = curvature_bound(cb["coefficients"], h, min_speed=v_min)
    for parts in (16, 256):  # finer parts only where the coarser bound is not enough
        again = np.flatnonzero(kb > limit)
        if not again.size:
            break
        kb[again], _ = curvature_bound(cb["coefficients"][:, again], h[again], pieces=parts, min_speed=v_min)
    info["max_curvature_bound_per_m"] = float(kb.max(initial=0.0))
    if kb.size and kb.max() > limit:
        k = int(np.argmax(kb))
        failures.append(("infeasible_curvature", f"curvature of the flown curve: up to {kb[k]:.5f} 1/m (radius "
                                                 f"{1.0 / kb[k]:.1f} m) > 1/{lim.min_turn_radius_m:g} between "
                                                 f"{_fmt(p[k])} and {_fmt(p[k + 1])}, t = {t[k]:.1f} s"))
    # world box
    size = scenario.size
    out = np.maximum(-cb["lo"], cb["hi"] - size).max(axis=1)
    if out.max(initial=-np.inf) > 1e-6:
        k = int(np.argmax(out))
        failures.append(("infeasible_world", f"world box: the flown curve leaves [0, {size.tolist()}] by "
                                             f"{out[k]:.3g} m between {_fmt(p[k])} and {_fmt(p[k + 1])}"))
    # boundary state
    for name, got, want in (("start", vel[0], vs), ("end", vel[-1], ve)):
        err = float(np.linalg.norm(got - want))
        if err > 1e-9 * max(1.0, float(np.linalg.norm(want))):
            failures.append(("solver_failed", f"{name} velocity: the curve has {_fmt(got)} m/s, not the "
                                              f"required {_fmt(want)} m/s"))
    return info


def _with_ceiling(scenario, max_agl_m):
    """The scenario with another ceiling (no re-validation: the check only needs its model)."""
    if scenario.vehicle.max_agl_m == max_agl_m:
        return scenario
    return dataclasses.replace(scenario, vehicle=dataclasses.replace(scenario.vehicle, max_agl_m=max_agl_m))


def check_trajectory(scenario, times_s, positions_m, limits: Limits | None = None, tol: float = 0.01,
                     curvature_tol: float = 0.002, max_spacing_m: float = 10.0, *, velocities_mps=None,
                     v_start=None, v_end=None) -> TrajectoryCheck:
    """Check a sampled trajectory against terrain, world box and vehicle limits (see module docstring).

    ``velocities_mps`` ((K, 3), optional): the flown curve is then the cubic
    Hermite through the samples with these velocities and is certified too.
    ``v_start`` / ``v_end`` (3-vectors, default rest): the boundary
    velocities used by the finite-difference accelerations at the ends (and
    required of ``velocities_mps[0]`` / ``[-1]``).
    """
    lim = limits or Limits.from_scenario(scenario)
    t = np.asarray(times_s, dtype=float)
    p = np.asarray(positions_m, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2 or len(t) != len(p):
        raise ValueError(f"need (K, 3) positions and (K,) times with K >= 2, got {p.shape} and {t.shape}")
    vs = _boundary(v_start, "v_start")
    ve = _boundary(v_end, "v_end")
    vel = None
    if velocities_mps is not None:
        vel = np.asarray(velocities_mps, dtype=float)
        if vel.shape != p.shape:
            raise ValueError(f"velocities_mps must have the shape of positions_m {p.shape}, got {vel.shape}")
    failures = []
    worst: dict = {}
    if not (np.isfinite(p).all() and np.isfinite(t).all() and (vel is None or np.isfinite(vel).all())):
        m = TrajectoryMetrics(float("nan"), float("nan"), float("nan"), float("nan"), float("nan"), float("nan"))
        return TrajectoryCheck(False, TrajectoryStatus.SOLVER_FAILED, "trajectory contains non-finite values",
                               (("solver_failed", "trajectory contains non-finite values"),), None, m, {})
    sc_lim = scenario
    if abs(lim.clearance_m - scenario.clearance_m) > 1e-12:
        sc_lim = dataclasses.replace(scenario, clearance_m=lim.clearance_m)  # no re-validation
    sc_lim = _with_ceiling(sc_lim, lim.max_agl_m)
    pc = check_path(sc_lim, p, spacing_m=_CHECK_SPACING_M)
    seg_len = np.linalg.norm(np.diff(p, axis=0), axis=1)
    length = float(seg_len.sum())
    # clearance and ceiling (check_path's verdict covers both; its message says which)
    if not pc.collision_free and pc.inside_world:
        # both can fail: check_path's message is then the clearance's (an outside sweep found it under the
        # ceiling's label)
        clearance_bad = not pc.min_clearance_m >= lim.clearance_m
        if clearance_bad or pc.under_ceiling:
            failures.append(("infeasible_clearance", "clearance: " + pc.message))
        if not pc.under_ceiling:
            failures.append(("infeasible_ceiling", "ceiling: " + (
                pc.message if not clearance_bad else
                f"the sample polyline rises above {lim.max_agl_m:g} m above ground (up to {pc.max_agl_m:.1f} m)")))
    elif pc.min_clearance_m < lim.clearance_m:
        failures.append(("infeasible_clearance",
                         f"clearance: {pc.min_clearance_m:.2f} m < {lim.clearance_m} m at {_fmt(pc.worst_point_m)}"))
    worst["clearance"] = (pc.min_clearance_m, pc.worst_point_m)
    # the flown curve (its failures are sorted into the priority order below)
    dt = np.diff(t)
    curve_info = None
    curve_failures: list = []
    if vel is not None and not np.any(dt <= 0):
        curve_info = _check_curve(scenario, sc_lim, lim, t, p, vel, vs, ve, pc, tol, curvature_tol, curve_failures,
                                  worst)
    failures += [f for f in curve_failures if f[0] in ("infeasible_clearance", "infeasible_ceiling")]
    # curvature
    kap = discrete_curvature(p)
    kmax = float(kap.max()) if kap.size else 0.0
    if kap.size:
        i = int(np.argmax(kap)) + 1
        worst["curvature"] = (kmax, tuple(p[i]))
        if kmax > (1.0 + curvature_tol) / lim.min_turn_radius_m:
            failures.append(("infeasible_curvature",
                             f"curvature: {kmax:.5f} 1/m (radius {1 / kmax:.1f} m) > 1/{lim.min_turn_radius_m:g} "
                             f"at {_fmt(p[i])}, t = {t[i]:.1f} s"))
    if not any(f[0] == "infeasible_curvature" for f in failures):
        failures += [f for f in curve_failures if f[0] == "infeasible_curvature"]
    # time, speed, acceleration
    if np.any(dt <= 0):
        k = int(np.argmin(dt))
        failures.append(("solver_failed", f"times not strictly increasing at sample {k} (t = {t[k]:.3f} s)"))
        vmax = amax = float("nan")
    else:
        speed, acc = finite_difference_kinematics(t, p, vs, ve)
        k = int(np.argmax(speed))
        vmax = float(speed[k])
        worst["speed"] = (vmax, tuple(0.5 * (p[k] + p[k + 1])))
        if vmax > lim.v_max_mps * (1.0 + tol):
            failures.append(("infeasible_speed", f"speed: {vmax:.2f} m/s > {lim.v_max_mps} m/s at "
                                                 f"{_fmt(0.5 * (p[k] + p[k + 1]))}, t = {t[k]:.1f} s"))
        failures += [f for f in curve_failures if f[0] == "infeasible_speed"]
        k = int(np.argmax(acc))
        amax = float(acc[k])
        worst["acceleration"] = (amax, tuple(p[k]))
        if amax > lim.a_max_mps2 * (1.0 + tol):
            failures.append(("infeasible_acceleration", f"acceleration: {amax:.3f} m/s^2 > {lim.a_max_mps2} m/s^2 "
                                                        f"at {_fmt(p[k])}, t = {t[k]:.1f} s"))
        failures += [f for f in curve_failures if f[0] == "infeasible_acceleration"]
        dzdt = np.diff(p[:, 2]) / dt
        for rate, value, word in ((lim.max_climb_mps, dzdt, "climb"), (lim.max_sink_mps, -dzdt, "sink")):
            if rate is not None and value.max() > rate * (1.0 + tol):
                k = int(np.argmax(value))
                failures.append((f"infeasible_{word}", f"{word} rate: {value[k]:.2f} m/s > {rate:g} m/s at "
                                                       f"{_fmt(0.5 * (p[k] + p[k + 1]))}, t = {t[k]:.1f} s"))
        failures += [f for f in curve_failures if f[0] in ("infeasible_climb", "infeasible_sink")]
    if not pc.inside_world:
        size = scenario.size
        out = np.maximum(-p, p - size).max(axis=1)
        k = int(np.argmax(out))
        failures.append(("infeasible_world", f"world box: sample {_fmt(p[k])} is {out[k]:.3g} m outside "
                                             f"[0, {size.tolist()}]"))
    else:
        failures += [f for f in curve_failures if f[0] == "infeasible_world"]
    for name, q, ref in (("start", p[0], scenario.start), ("goal", p[-1], scenario.goal)):
        err = float(np.linalg.norm(q - ref))
        if err > 1e-9:
            failures.append(("solver_failed", f"{name}: trajectory ends at {_fmt(q)}, {err:.3g} m from the "
                                              f"{name} {_fmt(ref)}"))
    failures += [f for f in curve_failures if f[0] == "solver_failed"]
    if seg_len.size and seg_len.max() > max_spacing_m * (1 + 1e-9):
        k = int(np.argmax(seg_len))
        failures.append(("solver_failed", f"samples {seg_len[k]:.2f} m apart at {_fmt(p[k])} "
                                          f"(more than {max_spacing_m} m)"))
    nan = float("nan")
    metrics = TrajectoryMetrics(length_m=length, duration_s=float(t[-1] - t[0]), max_curvature_per_m=kmax,
                                max_speed_mps=vmax, max_accel_mps2=amax, min_clearance_m=pc.min_clearance_m,
                                curve_max_speed_mps=curve_info["max_speed_bound_mps"] if curve_info else nan,
                                curve_max_accel_mps2=curve_info["max_accel_mps2"] if curve_info else nan)
    if failures:
        status = TrajectoryStatus(failures[0][0])
        message = "; ".join(m for _, m in failures)
        return TrajectoryCheck(False, status, message, tuple(failures), pc, metrics, worst, curve_info)
    msg = (f"feasible: length {length:.0f} m, duration {metrics.duration_s:.1f} s, min clearance "
           f"{pc.min_clearance_m:.1f} m, max curvature {kmax:.5f} 1/m, max speed {vmax:.2f} m/s, "
           f"max accel {amax:.2f} m/s^2")
    return TrajectoryCheck(True, TrajectoryStatus.SUCCESS, msg, (), pc, metrics, worst, curve_info)
