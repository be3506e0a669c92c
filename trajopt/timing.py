"""Time parametrisation of a densely sampled path (a TOPP-style speed profile).

Given samples ``p_0..p_{K-1}`` of a path (chord lengths ``ds_k``) and a
curvature ``kappa_k`` per sample, the speed profile ``v_k`` is

1. bounded by the *limit curve* ``v_lim = min(v_max, sqrt(f_lat * a / kappa))``
   with ``kappa`` the largest curvature of the sample and its neighbours and
   ``f_lat = lateral_fraction`` (0.8): the normal acceleration ``v^2 kappa``
   never takes more than 80 % of the budget, so some tangential
   acceleration is always left (at exactly ``v^2 kappa = a`` nothing is, and a
   speed on the limit curve could neither grow nor shrink);
2. a forward pass from rest, ``v_{k+1}^2 <= v_k^2 + 2 a_t ds_k``, with
   ``a_t = sqrt(a^2 - (w^2 kappa_m)^2)``, where ``w^2`` is an upper bound of the
   squared speed on the segment and ``kappa_m`` the larger curvature of its
   ends, so tangential and normal acceleration together stay within ``a``;
3. the same pass backwards from rest at the goal (deceleration).

Vertical speed limits (``max_climb`` / ``max_sink``, the vehicle's climb and
sink rates) enter the limit curve: on a segment of length ds rising by dz the
vertical speed is dz / ds times the speed, so both its samples get
``v <= safety * rate * ds / |dz|``; the segment's mean speed, and so its
vertical speed dz / dt_k, stays within the rate.

Both passes use ``a = safety * a_max`` (``RefineOptions.timing_safety``,
0.97), which absorbs the difference between this model and the
finite-difference accelerations the final check measures. By default the
vehicle starts and ends at rest (``v_0 = v_{K-1} = 0``): a planned
trajectory from a hover to a hover. ``v_start`` / ``v_end`` (velocity
vectors, as for a replan from a vehicle in flight) fix ``v_0 = |v_start|``
and ``v_{K-1} = |v_end|`` instead: the forward pass starts from ``v_0``, the
backward pass from ``v_{K-1}``, and both boundary speeds are kept even when
the path is too short (or turns too soon) to reach or shed them within the
budget; ``info["start_speed_attainable"]`` / ``["end_speed_attainable"]``
then say False and the final check reports the acceleration it takes. The
velocity at the first (last) sample is ``v_start`` (``v_end``) itself.

With constant tangential acceleration on each segment, ``v^2`` is linear in
arc length and the segment takes ``dt_k = 2 ds_k / (v_k + v_{k+1})`` (exact).
Velocities are ``v_k`` times the unit tangent (central chord direction);
accelerations are their time derivative by second-order finite differences.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acoplan.metrics import discrete_curvature

__all__ = ["speed_profile", "time_parametrize"]


@njit(cache=True)
def _passes(ds, kap, vlim2, a, v02, vK2):
    """Forward and backward passes; also the squared speeds reachable at the two ends."""
    K = vlim2.shape[0]
    v2 = np.empty(K)
    v2[0] = v02
    for k in range(K - 1):
        km = max(kap[k], kap[k + 1])
        w2 = min(vlim2[k + 1], v2[k] + 2.0 * ds[k] * a)
        an = w2 * km
        at = math.sqrt(max(a * a - an * an, 0.0))
        v2[k + 1] = min(vlim2[k + 1], v2[k] + 2.0 * ds[k] * at)
    reach_end = v2[K - 1]
    v2[K - 1] = vK2
    for k in range(K - 2, -1, -1):
        km = max(kap[k], kap[k + 1])
        w2 = min(v2[k], v2[k + 1] + 2.0 * ds[k] * a)
        an = w2 * km
        at = math.sqrt(max(a * a - an * an, 0.0))
        v2[k] = min(v2[k], v2[k + 1] + 2.0 * ds[k] * at)
    reach_start = v2[0]
    v2[0] = v02
    return v2, reach_start, reach_end


def speed_profile(positions_m, kappa_per_m, v_max: float, a_max: float, safety: float = 0.97,
                  lateral_fraction: float = 0.8, v_start: float = 0.0, v_end: float = 0.0,
                  info: dict | None = None, max_climb: float | None = None,
                  max_sink: float | None = None) -> np.ndarray:
    """Speed at each sample (``v_start`` / ``v_end`` at the ends, default 0). See the module docstring.

    ``info`` (a dict, optional) receives ``start_speed_attainable`` and
    ``end_speed_attainable``.
    """
    p = np.asarray(positions_m, dtype=float)
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    kap = np.asarray(kappa_per_m, dtype=float).copy()
    # neighbourhood maximum: the curvature between samples is not below either end's
    kn = kap.copy()
    kn[1:] = np.maximum(kn[1:], kap[:-1])
    kn[:-1] = np.maximum(kn[:-1], kap[1:])
    a = safety * a_max
    with np.errstate(divide="ignore"):
        vlat2 = np.where(kn > 0, lateral_fraction * a / np.maximum(kn, 1e-300), np.inf)
    vlim2 = np.minimum(vlat2, v_max * v_max)
    dz = np.diff(p[:, 2])
    for rate, rising in ((max_climb, True), (max_sink, False)):
        if rate is None:
            continue
        steep = np.flatnonzero(dz > 0.0) if rising else np.flatnonzero(dz < 0.0)
        if steep.size:
            cap2 = (safety * float(rate) * ds[steep] / np.abs(dz[steep])) ** 2
            np.minimum.at(vlim2, steep, cap2)
            np.minimum.at(vlim2, steep + 1, cap2)
    v02 = float(v_start) ** 2
    vK2 = float(v_end) ** 2
    v2, reach_start, reach_end = _passes(ds, kn, vlim2, a, v02, vK2)
    if info is not None:
        info["start_speed_attainable"] = bool(reach_start >= v02 * (1.0 - 1e-12))
        info["end_speed_attainable"] = bool(reach_end >= vK2 * (1.0 - 1e-12))
    return np.sqrt(np.maximum(v2, 0.0))


def time_parametrize(positions_m, kappa_per_m=None, *, v_max: float, a_max: float, safety: float = 0.97,
                     v_start=None, v_end=None, info: dict | None = None, max_climb: float | None = None,
                     max_sink: float | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, speeds, velocities and accelerations for samples of a path.

    ``kappa_per_m`` defaults to the discrete (Menger) curvature of the
    samples; when given (e.g. the analytic spline curvature) the larger of the
    two is used at each sample. ``v_start`` / ``v_end``: velocity vectors
    (m/s) at the first and last sample (default: rest); their directions
    should be the path's tangents there (the caller's business: refine's
    optimisers make them so). ``info`` receives whether the boundary speeds
    are attainable (see :func:`speed_profile`).
    """
    p = np.asarray(positions_m, dtype=float)
    K = len(p)
    if K < 3:
        raise ValueError("time parametrisation needs at least 3 samples")
    disc = np.zeros(K)
    disc[1:-1] = discrete_curvature(p)
    kap = disc if kappa_per_m is None else np.maximum(disc, np.asarray(kappa_per_m, dtype=float))
    vs = None if v_start is None else np.asarray(v_start, dtype=float).reshape(3)
    ve = None if v_end is None else np.asarray(v_end, dtype=float).reshape(3)
    v = speed_profile(p, kap, v_max, a_max, safety,
                      v_start=0.0 if vs is None else float(np.linalg.norm(vs)),
                      v_end=0.0 if ve is None else float(np.linalg.norm(ve)), info=info,
                      max_climb=max_climb, max_sink=max_sink)
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    vsum = v[:-1] + v[1:]
    if np.any(vsum <= 0):
        raise ValueError("speed profile is zero on a segment (limits too tight for this path)")
    dt = 2.0 * ds / vsum
    t = np.concatenate([[0.0], np.cumsum(dt)])
    tan = np.empty_like(p)
    tan[1:-1] = p[2:] - p[:-2]
    tan[0] = p[1] - p[0]
    tan[-1] = p[-1] - p[-2]
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
    vel = v[:, None] * tan
    if vs is not None:
        vel[0] = vs
    if ve is not None:
        vel[-1] = ve
    acc = np.gradient(vel, t, axis=0, edge_order=2) if K >= 3 else np.zeros_like(vel)
    return t, v, vel, acc
