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

Both passes use ``a = safety * a_max`` (``RefineOptions.timing_safety``,
0.97), which absorbs the difference between this model and the
finite-difference accelerations the final check measures. The vehicle starts
and ends at rest (``v_0 = v_{K-1} = 0``): a planned trajectory from a hover
to a hover.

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
def _passes(ds, kap, vlim2, a):
    K = vlim2.shape[0]
    v2 = np.empty(K)
    v2[0] = 0.0
    for k in range(K - 1):
        km = max(kap[k], kap[k + 1])
        w2 = min(vlim2[k + 1], v2[k] + 2.0 * ds[k] * a)
        an = w2 * km
        at = math.sqrt(max(a * a - an * an, 0.0))
        v2[k + 1] = min(vlim2[k + 1], v2[k] + 2.0 * ds[k] * at)
    v2[K - 1] = 0.0
    for k in range(K - 2, -1, -1):
        km = max(kap[k], kap[k + 1])
        w2 = min(v2[k], v2[k + 1] + 2.0 * ds[k] * a)
        an = w2 * km
        at = math.sqrt(max(a * a - an * an, 0.0))
        v2[k] = min(v2[k], v2[k + 1] + 2.0 * ds[k] * at)
    v2[0] = 0.0
    return v2


def speed_profile(positions_m, kappa_per_m, v_max: float, a_max: float, safety: float = 0.97,
                  lateral_fraction: float = 0.8) -> np.ndarray:
    """Speed at each sample (0 at both ends). See the module docstring."""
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
    v2 = _passes(ds, kn, vlim2, a)
    return np.sqrt(np.maximum(v2, 0.0))


def time_parametrize(positions_m, kappa_per_m=None, *, v_max: float, a_max: float, safety: float = 0.97
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, speeds, velocities and accelerations for samples of a path.

    ``kappa_per_m`` defaults to the discrete (Menger) curvature of the
    samples; when given (e.g. the analytic spline curvature) the larger of the
    two is used at each sample.
    """
    p = np.asarray(positions_m, dtype=float)
    K = len(p)
    if K < 3:
        raise ValueError("time parametrisation needs at least 3 samples")
    disc = np.zeros(K)
    disc[1:-1] = discrete_curvature(p)
    kap = disc if kappa_per_m is None else np.maximum(disc, np.asarray(kappa_per_m, dtype=float))
    v = speed_profile(p, kap, v_max, a_max, safety)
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
    acc = np.gradient(vel, t, axis=0, edge_order=2) if K >= 3 else np.zeros_like(vel)
    return t, v, vel, acc
