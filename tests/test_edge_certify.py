"""The fast segment certification (collision._certify_fast) against dense samples of the exact
clearance, and the verdicts of segments_free against the plain bisection (_certify_exact)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from acoplan import Scenario
from acoplan.collision import ClearanceModel, _certify_exact, _certify_fast, _two_balls

CLEARANCE = 50.0


def _world(peaks):
    return Scenario.from_dict({
        "name": "edge-certify",
        "world": {"size_m": [3000.0, 3000.0, 1200.0], "cell_m": 100.0},
        "terrain": {"base_m": 0.0, "peaks": peaks},
        "mission": {"start_m": [50.0, 50.0, 1100.0], "goal_m": [2950.0, 2950.0, 1100.0], "clearance_m": CLEARANCE},
    }, source="edge-certify")


STEEP = [{"x_m": 1000.0, "y_m": 1200.0, "h_m": 600.0, "sx_m": 150.0, "sy_m": 200.0},
         {"x_m": 1900.0, "y_m": 1800.0, "h_m": 500.0, "sx_m": 120.0, "sy_m": 120.0},
         {"x_m": 1500.0, "y_m": 800.0, "h_m": 400.0, "sx_m": 250.0, "sy_m": 150.0}]
GENTLE = [{"x_m": 1200.0, "y_m": 1500.0, "h_m": 250.0, "sx_m": 700.0, "sy_m": 600.0},
          {"x_m": 2200.0, "y_m": 1000.0, "h_m": 150.0, "sx_m": 500.0, "sy_m": 800.0}]


@njit
def _run(data, a, b, clearance, floor, resolution, prm, gloc, reach, cap, exact):
    va = np.full(a.shape[0], -np.inf)
    out = np.zeros(a.shape[0], np.int64)
    st = np.empty((128, 12))
    for e in range(a.shape[0]):
        if exact:
            out[e] = 1 if _certify_exact(data, a, b, va, va, False, clearance, resolution, prm, gloc, reach, cap,
                                         e, st) else 0
        else:
            out[e] = _certify_fast(data, a, b, va, va, False, clearance, clearance, floor, True, resolution, prm,
                                   gloc, reach, cap, e, st)
    return out


def _skimming_segments(terrain, n, rng):
    """Segments between points a little above the clearance, 20-300 m long, in every direction."""
    xy0 = rng.uniform(600.0, 2400.0, (n, 2))
    ang = rng.uniform(0.0, 2.0 * math.pi, n)
    lxy = rng.uniform(20.0, 300.0, n)
    xy1 = xy0 + lxy[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    ends = []
    for xy in (xy0, xy1):
        hx, hy = terrain.gradient(xy[:, 0], xy[:, 1])
        # about the clearance plus 0-60 % above a plane of the local slope
        up = CLEARANCE * np.sqrt(1.0 + hx * hx + hy * hy) * rng.uniform(1.0, 1.6, n)
        ends.append(np.column_stack([xy, terrain.height(xy[:, 0], xy[:, 1]) + up]))
    return ends[0], ends[1]


@pytest.mark.parametrize("peaks, n_blocked", [(STEEP, 50), (GENTLE, 0)], ids=["steep", "gentle"])
def test_fast_certification_against_dense_samples(peaks, n_blocked):
    sc = _world(peaks)
    model = ClearanceModel(sc.terrain, sc.size, CLEARANCE)
    rng = np.random.default_rng(17)
    a, b = _skimming_segments(sc.terrain, 600, rng)
    args = (model.resolution_m, model._prm_no_ceiling, model._gloc, model._reaches, model._cap)
    data = sc.terrain.data
    fast = _run(data, a, b, CLEARANCE, CLEARANCE, *args, False)
    # the exact clearance every L / 400 along each segment
    t = np.linspace(0.0, 1.0, 401)
    pts = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3)
    low = sc.terrain.clearance(pts, cap_m=400.0).reshape(len(a), -1).min(axis=1)
    length = np.linalg.norm(b - a, axis=1)
    # certified free: no sample closer than the clearance
    assert (low[fast == 1] >= CLEARANCE - 1e-6).all()
    # certified blocked: a point closer than the clearance, so a sample within half a spacing of
    # it is closer than clearance + that (1-Lipschitz)
    assert (low[fast == -1] < CLEARANCE + length[fast == -1] / 800.0 + 1e-6).all()
    # most of the segments that are free but skim the terrain are certified without the plain bisection
    skim = (low >= CLEARANCE + 2.0) & (low <= 1.6 * CLEARANCE)
    assert skim.sum() > 100
    assert (fast[skim] == 1).mean() >= 0.9
    # and the blocked ones are found (a point below the clearance), not left undecided
    blocked = low < CLEARANCE - 2.0
    assert blocked.sum() >= n_blocked
    if blocked.any():
        assert (fast[blocked] == -1).mean() >= 0.95


@pytest.mark.parametrize("peaks", [STEEP, GENTLE], ids=["steep", "gentle"])
def test_segments_free_gives_the_plain_bisection_verdicts(peaks):
    """segments_free (the fast search, then the plain bisection) decides every segment as the plain
    bisection alone does, including those within the resolution of the clearance."""
    sc = _world(peaks)
    model = ClearanceModel(sc.terrain, sc.size, CLEARANCE)
    rng = np.random.default_rng(5)
    a, b = _skimming_segments(sc.terrain, 600, rng)
    # segments from a point just above the clearance: the plain bisection's resolution limit
    hx, hy = sc.terrain.gradient(a[:, 0], a[:, 1])
    a2 = a.copy()
    a2[:, 2] = sc.terrain.height(a[:, 0], a[:, 1]) + CLEARANCE * np.sqrt(1 + hx * hx + hy * hy) + 0.01
    a = np.concatenate([a, a2])
    b = np.concatenate([b, b])
    args = (model.resolution_m, model._prm_no_ceiling, model._gloc, model._reaches, model._cap)
    plain = _run(sc.terrain.data, a, b, CLEARANCE, CLEARANCE, *args, True).astype(bool)
    got = model.segments_free(a, b)
    assert (got == plain).all()
    assert 0 < plain.sum() < len(a)


def test_two_balls_bound_against_the_geometry():
    """The distance from the segment to the outside of the two balls' union, brute force in the plane
    through the axis (the union is a solid of revolution about it)."""
    rng = np.random.default_rng(2)
    th = np.linspace(0.0, math.pi, 1201)
    for _ in range(300):
        seg, w0, w1 = rng.uniform(0.1, 300.0), rng.uniform(0.0, 300.0), rng.uniform(0.0, 300.0)
        c0 = np.column_stack([w0 * np.cos(th), w0 * np.sin(th)])
        c1 = np.column_stack([seg + w1 * np.cos(th), w1 * np.sin(th)])
        rim = np.concatenate([c0[np.hypot(c0[:, 0] - seg, c0[:, 1]) >= w1], c1[np.hypot(c1[:, 0], c1[:, 1]) >= w0]])
        x = np.linspace(0.0, seg, 301)
        d = np.hypot(rim[:, None, 0] - x[None, :], rim[:, None, 1]).min(axis=0)
        d[~((x <= w0) | (seg - x <= w1))] = 0.0  # outside both balls
        bound = _two_balls(w0, w1, seg)
        assert bound <= d.min() + 1e-9
        assert bound >= 0.5 * (w0 + w1 - seg) - 1e-9  # never below the 1-Lipschitz bound
