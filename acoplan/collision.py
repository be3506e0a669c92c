"""Collision model: certified segment checks against the analytic terrain, and FCL.

Clearance semantics (used by every planner, the grid and all path checks): a
point is *free* when its Euclidean distance to the terrain surface is at least
the scenario's ``clearance_m``; a segment is free when every point on it is.

Segments are certified, not sampled and hoped for. The clearance d(p) is a
distance to a set and therefore 1-Lipschitz, so on a segment [a, b] of length L
every point has d >= (d(a) + d(b) - L) / 2. A segment is accepted when that
bound reaches the clearance, otherwise it is bisected (down to
``resolution_m``, below which an uncertified piece counts as blocked, a
conservative error of at most resolution_m / 2).

The bound (d(a) + d(b) - L) / 2 only uses that no surface point lies in the ball
of radius d(a) around a nor in that of radius d(b) around b; the distance from
the segment to the outside of the two balls' union is a tighter bound of the
same fact (it also accepts segments that skim the terrain at a steady height).

Exact clearance (a small minimisation per point, see :mod:`acoplan.terrain`)
costs a few microseconds, so it is computed only where a cheap certified lower
bound is not enough. Segments are first tried with no exact clearance inside
them at all: the cone bound below, on the vertical gaps of the pieces of a
bisection (heights only), and exact values only for the short pieces that the
cone leaves open. That search is made at the clearance plus ``resolution_m``, so
every segment it accepts is one the plain bisection accepts too; the rest go
through the plain bisection, and the verdicts are exactly those of the plain
bisection (see ``_certify_kernel``).

The cheap bound is the cone argument: if |grad h| <= G on the disc of radius R
around the point's foot, the surface there stays under a cone of slope G and
the distance is at least min(R, gap / sqrt(1 + G^2)) with gap = z - h(x, y).
G comes from a raster of |grad h| made rigorous by a Hessian term (see
:class:`ClearanceModel`).

A ceiling above ground (``max_agl_m``: z - h(x, y) <= max_agl_m, measured
vertically) is certified the same way, on the margin m(p) = h(x, y) + max_agl_m - z:
on a piece of horizontal length l and rise dz where |grad h| <= G, m is
(G l + |dz|)-Lipschitz along the piece, so it stays >= (m(a) + m(b) - G l - |dz|) / 2;
a piece is accepted when that is >= 0, otherwise bisected like the clearance.
G is the local slope bound of the raster below, for a disc around the piece.

FCL (python-fcl) holds the terrain as a BVH triangle mesh. FCL has no signed
distance against a surface mesh (a point under it looks like a point above
it), so :class:`FclTerrain` combines its distance and nearest points with the
analytic height test, and states the mesh's chord error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .terrain import TerrainModel, t_foot, t_height
from ._threads import kernel_threads, thread_map
from .terrain.jit import for_data, generic_kernel

__all__ = ["ClearanceModel", "PathCheck", "FclTerrain", "check_path"]


# The cheap bound's parameters, packed: raster origin (x, y), raster spacing, the largest
# slope bound over the raster, its radius (margin), a slope bound valid everywhere, and the
# world's x/y extent (inside it the raster covers the margin disc of every point), and the
# ceiling above ground (inf: none).
_P_GX0, _P_GY0, _P_GDX, _P_GGLOB, _P_MARGIN, _P_GALL, _P_EXT_X, _P_EXT_Y, _P_CEIL = range(9)


@generic_kernel
def _lower_bound_one(data, px, py, pz, prm, gloc, reach):
    gap = pz - t_height(data, px, py)
    if gap <= 0.0:
        return gap
    if not (0.0 <= px <= prm[_P_EXT_X] and 0.0 <= py <= prm[_P_EXT_Y]):
        # outside the world's footprint the raster may not cover the point's surroundings:
        # a cone of the slope bound valid everywhere
        return gap / math.sqrt(1.0 + prm[_P_GALL] * prm[_P_GALL])
    gdx = prm[_P_GDX]
    ix = int(round((px - prm[_P_GX0]) / gdx))
    iy = int(round((py - prm[_P_GY0]) / gdx))
    ix = min(max(ix, 0), gloc.shape[1] - 1)
    iy = min(max(iy, 0), gloc.shape[2] - 1)
    gglob = prm[_P_GGLOB]
    best = min(prm[_P_MARGIN], gap / math.sqrt(1.0 + gglob * gglob))
    # one cone bound per radius: a small radius sees only the nearby slope
    for r in range(reach.shape[0]):
        g = gloc[r, ix, iy]
        lb = min(reach[r], gap / math.sqrt(1.0 + g * g))
        if lb > best:
            best = lb
    return best


@generic_kernel
def _value_one(data, px, py, pz, need, prm, gloc, reach, cap):
    """A certified lower bound of clearance, exact whenever it is below ``need``."""
    lb = _lower_bound_one(data, px, py, pz, prm, gloc, reach)
    if lb >= need:
        return lb
    gap = pz - t_height(data, px, py)
    mag = abs(gap)
    if mag == 0.0:
        return 0.0
    # Only whether the clearance reaches `need` matters here: a surface point
    # closer than that lies within `need` horizontally, so the search disc is
    # no wider. Every surface point outside the disc is farther than its
    # radius, so min(disc minimum, radius) is a lower bound either way.
    radius = min(mag, need + 1.0, cap)
    d = min(t_foot(data, px, py, pz, radius, 5)[2], radius)
    return d if gap > 0.0 else -d


@generic_kernel(nogil=True)
def _node_values(data, points, need, prm, gloc, reach, cap):
    n = points.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = _value_one(data, points[k, 0], points[k, 1], points[k, 2], need, prm, gloc, reach, cap)
    return out


@generic_kernel
def _two_balls(w0, w1, seg):
    """A lower bound of the clearance along a segment of length ``seg`` whose ends have clearance
    at least w0, w1 (>= 0): no surface point lies in either end's ball of that radius, so every
    point of the segment is at least its distance to the complement of the two balls' union away
    from the surface. On the axis of the two centres that distance is sqrt(r^2 + (x - xc)^2),
    with the circle where the spheres meet at xc (radius r), when they do; the 1-Lipschitz
    bound (w0 + w1 - seg) / 2 is never larger."""
    if w0 + w1 <= seg:
        return 0.0
    if abs(w0 - w1) >= seg:
        return max(w0, w1) - seg
    xc = (seg * seg + w0 * w0 - w1 * w1) / (2.0 * seg)
    r2 = w0 * w0 - xc * xc
    off = min(max(xc, 0.0), seg) - xc
    return math.sqrt(max(r2 + off * off, 0.0)) * (1.0 - 1e-12)


@njit(cache=True, nogil=True)
def _classify_edges(free, val, o0, o1, o2, length, clearance, margin, i_lo, i_hi, col, unsure):
    """The grid's edges along offset (o0, o1, o2) from the source nodes whose first index lies in
    [i_lo, i_hi): ``col[i, j, k]`` set where both ends are free and their values settle the edge
    (the 1-Lipschitz bound reaches ``clearance`` or the two balls ``margin``); the edges between free
    ends left unsure are listed in ``unsure`` (flat source indices, in C order); returns their count.
    (One pass over the nodes for what the graph build did with whole-array operations.)"""
    ny = free.shape[1]
    nz = free.shape[2]
    j_lo = max(0, -o1)
    j_hi = ny - max(0, o1)
    k_lo = max(0, -o2)
    k_hi = nz - max(0, o2)
    cnt = 0
    for i in range(i_lo, i_hi):
        for j in range(j_lo, j_hi):
            for k in range(k_lo, k_hi):
                if not free[i, j, k]:
                    continue
                if not free[i + o0, j + o1, k + o2]:
                    continue
                v0 = val[i, j, k]
                v1 = val[i + o0, j + o1, k + o2]
                if 0.5 * (v0 + v1 - length) >= clearance or _two_balls(v0, v1, length) >= margin:
                    col[i, j, k] = True
                else:
                    unsure[cnt] = (i * ny + j) * nz + k
                    cnt += 1
    return cnt


@generic_kernel
def _certify_fast(data, a, b, va, vb, exact_ends, clearance, shortcut, floor, lazy, resolution, prm, gloc, reach, cap,
                  e, st):
    """Is segment a[e] -> b[e] free? 1: certified free, -1: a point of it is closer than ``floor``
    (<= clearance) to the surface, 0: undecided. ``st`` is a (128, 12) work stack of sub-segments.

    ``clearance`` is what the 1-Lipschitz bound of the exact values must reach, ``shortcut``
    (>= clearance) what the other bounds must; with ``lazy`` off, every piece's ends get their
    exact values (the plain bisection's, see :func:`_certify_kernel`).

    The bisection of the module docstring, with a cheap certified test tried first on every piece:
    the cone bound on the vertical gaps (heights and the slope raster only, no exact clearance).
    On a piece of horizontal length l from p0 to p1 whose feet lie within l / 2 of its
    midpoint's, with G >= |grad h| on the disc of radius l / 2 + clearance around that foot,
    every point p of the piece has d(p) >= min(clearance, gap(p) / sqrt(1 + G^2)), and the
    height along it is (G l)-Lipschitz in the piece's parameter t, so
    h(t) <= min(h0 + G l t, h1 + G l (1 - t)) while z is linear: gap(t) is at least a
    convex piecewise linear function of t, whose minimum settles the piece when it reaches
    clearance * sqrt(1 + G^2). The exact clearance of a piece's ends is computed only when
    that fails on a piece shorter than the clearance (or whose ends are known already), with
    the target ``need`` the plain bisection gives that point; a piece is then accepted by the
    1-Lipschitz bound of the exact values, by their two balls (:func:`_two_balls`), or by
    exact values and cone together (the exact values cover the parts near the ends, the cone
    the rest). A point found closer than ``floor`` (exact clearance, or a vertical gap, below
    it) gives -1; anything else not certified (a point below ``clearance`` but not below
    ``floor``, a piece uncertified at ``resolution``) gives 0.
    """
    length = math.sqrt((b[e, 0] - a[e, 0]) ** 2 + (b[e, 1] - a[e, 1]) ** 2 + (b[e, 2] - a[e, 2]) ** 2)
    need = clearance + 0.5 * length
    wa = va[e]
    wb = vb[e]
    if not exact_ends:
        # (one call site of the exact clearance for both ends: each one is compiled in full)
        for k in range(2):
            p = a if k == 0 else b
            if (wa if k == 0 else wb) < need:
                w = _value_one(data, p[e, 0], p[e, 1], p[e, 2], need, prm, gloc, reach, cap)
                if k == 0:
                    wa = w
                else:
                    wb = w
    if wa < floor or wb < floor:
        return -1
    if wa < clearance or wb < clearance:
        return 0
    if 0.5 * (wa + wb - length) >= clearance or _two_balls(wa, wb, length) >= shortcut:
        return 1
    # pieces longer than this are split on the cheap test alone; shorter ones get exact end values (the
    # clearance itself: 0.4 x and 1.6 x were 10-40 % slower on the 100 m and 50 m grids of the bundled
    # scenarios, by the cost of certifying their unsure edges; the verdicts do not depend on it)
    lazy_len = max(resolution, clearance)
    # explicit stack of sub-segments: start point, end point, their vertical gaps, their
    # clearance values (nan: not computed yet) and the need to compute them with. The pieces on
    # the stack are contiguous, in order from the bottom: each one ends where the one above starts.
    st[0, 0] = a[e, 0]
    st[0, 1] = a[e, 1]
    st[0, 2] = a[e, 2]
    st[0, 3] = b[e, 0]
    st[0, 4] = b[e, 1]
    st[0, 5] = b[e, 2]
    st[0, 6] = a[e, 2] - t_height(data, a[e, 0], a[e, 1])
    st[0, 7] = b[e, 2] - t_height(data, b[e, 0], b[e, 1])
    st[0, 8] = wa
    st[0, 9] = wb
    st[0, 10] = need
    st[0, 11] = need
    top = 1
    while top > 0:
        top -= 1
        x0 = st[top, 0]
        y0 = st[top, 1]
        z0 = st[top, 2]
        x1 = st[top, 3]
        y1 = st[top, 4]
        z1 = st[top, 5]
        g0 = st[top, 6]
        g1 = st[top, 7]
        w0 = st[top, 8]
        w1 = st[top, 9]
        n1 = st[top, 11]
        lxy = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
        dz = z1 - z0
        seg = math.sqrt(lxy * lxy + dz * dz)
        mx = 0.5 * (x0 + x1)
        my = 0.5 * (y0 + y1)
        mz = 0.5 * (z0 + z1)
        # the cheap test: gap(t) >= max(g0 + t (dz - G l), g1 - (1 - t) (dz + G l)), convex in t,
        # least at t = 0, t = 1 or its kink tk
        g = _slope_near(mx, my, 0.5 * lxy + shortcut, prm, gloc, reach)
        gl = g * lxy
        cone = shortcut * math.sqrt(1.0 + g * g)
        tk = min(max((g0 - g1 + dz + gl) / (2.0 * gl), 0.0), 1.0) if gl > 0.0 else 0.5
        if min(g0, g1, max(g0 + tk * (dz - gl), g1 - (1.0 - tk) * (dz + gl))) >= cone:
            continue
        if lazy and seg > lazy_len and (math.isnan(w0) or math.isnan(w1)):
            pass  # split without the exact values
        else:
            while math.isnan(w0) or math.isnan(w1):  # (one call site, as above)
                start = math.isnan(w0)
                w = _value_one(data, x0 if start else x1, y0 if start else y1, z0 if start else z1,
                               st[top, 10] if start else n1, prm, gloc, reach, cap)
                if w < clearance:
                    return -1 if w < floor else 0
                if start:
                    w0 = w
                    if top > 0:
                        st[top - 1, 9] = w0  # the piece below ends at this point
                else:
                    w1 = w
            if 0.5 * (w0 + w1 - seg) >= clearance or _two_balls(w0, w1, seg) >= shortcut:
                continue
            # the exact values certify [0, ta] and [tb, 1] (1-Lipschitz), the cone the rest
            ta = (w0 - shortcut) / seg
            tb = 1.0 - (w1 - shortcut) / seg
            tc = min(max(tk, ta), tb)
            if min(max(g0 + ta * (dz - gl), g1 - (1.0 - ta) * (dz + gl)),
                   max(g0 + tb * (dz - gl), g1 - (1.0 - tb) * (dz + gl)),
                   max(g0 + tc * (dz - gl), g1 - (1.0 - tc) * (dz + gl))) >= cone:
                continue
            if seg <= resolution:
                return 0
        if top + 2 > st.shape[0]:
            return 0
        gm = mz - t_height(data, mx, my)
        if gm < clearance:
            return -1 if gm < floor else 0  # d <= gap
        nm = clearance + 0.25 * seg
        st[top, 3] = mx
        st[top, 4] = my
        st[top, 5] = mz
        st[top, 7] = gm
        st[top, 8] = w0
        st[top, 9] = math.nan
        st[top, 11] = nm
        st[top + 1, 0] = mx
        st[top + 1, 1] = my
        st[top + 1, 2] = mz
        st[top + 1, 3] = x1
        st[top + 1, 4] = y1
        st[top + 1, 5] = z1
        st[top + 1, 6] = gm
        st[top + 1, 7] = g1
        st[top + 1, 8] = math.nan
        st[top + 1, 9] = w1
        st[top + 1, 10] = nm
        st[top + 1, 11] = n1
        top += 2
    return 1


@generic_kernel
def _certify_exact(data, a, b, va, vb, exact_ends, clearance, resolution, prm, gloc, reach, cap, e, st):
    """Is segment a[e] -> b[e] free? The plain bisection of the module docstring on the exact
    clearance (with one shortcut that leaves its verdicts unchanged); ``st`` is a (128, >= 8)
    work stack of sub-segments."""
    length = math.sqrt((b[e, 0] - a[e, 0]) ** 2 + (b[e, 1] - a[e, 1]) ** 2 + (b[e, 2] - a[e, 2]) ** 2)
    need = clearance + 0.5 * length
    wa = va[e]
    if wa < need and not exact_ends:
        wa = _value_one(data, a[e, 0], a[e, 1], a[e, 2], need, prm, gloc, reach, cap)
    wb = vb[e]
    if wb < need and not exact_ends:
        wb = _value_one(data, b[e, 0], b[e, 1], b[e, 2], need, prm, gloc, reach, cap)
    if wa < clearance or wb < clearance:
        return False
    # explicit stack of sub-segments: start point, end point, their values
    st[0, 0] = a[e, 0]
    st[0, 1] = a[e, 1]
    st[0, 2] = a[e, 2]
    st[0, 3] = b[e, 0]
    st[0, 4] = b[e, 1]
    st[0, 5] = b[e, 2]
    st[0, 6] = wa
    st[0, 7] = wb
    top = 1
    while top > 0:
        top -= 1
        x0 = st[top, 0]
        y0 = st[top, 1]
        z0 = st[top, 2]
        x1 = st[top, 3]
        y1 = st[top, 4]
        z1 = st[top, 5]
        w0 = st[top, 6]
        w1 = st[top, 7]
        seg = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2 + (z1 - z0) ** 2)
        if 0.5 * (w0 + w1 - seg) >= clearance:
            continue
        if _two_balls(w0, w1, seg) >= clearance + resolution:
            # every point of the piece is at least `resolution` clearer than required: the
            # bisection below would accept it (see _certify_kernel), so it is accepted now
            continue
        if seg <= resolution or top + 2 > st.shape[0]:
            return False
        mx = 0.5 * (x0 + x1)
        my = 0.5 * (y0 + y1)
        mz = 0.5 * (z0 + z1)
        wm = _value_one(data, mx, my, mz, clearance + 0.25 * seg, prm, gloc, reach, cap)
        if wm < clearance:
            return False
        st[top, 0] = x0
        st[top, 1] = y0
        st[top, 2] = z0
        st[top, 3] = mx
        st[top, 4] = my
        st[top, 5] = mz
        st[top, 6] = w0
        st[top, 7] = wm
        st[top + 1, 0] = mx
        st[top + 1, 1] = my
        st[top + 1, 2] = mz
        st[top + 1, 3] = x1
        st[top + 1, 4] = y1
        st[top + 1, 5] = z1
        st[top + 1, 6] = wm
        st[top + 1, 7] = w1
        top += 2
    return True


@generic_kernel
def _slope_near(mx, my, half, prm, gloc, reach):
    """A bound of |grad h| on the disc of radius ``half`` around (mx, my)."""
    if not (0.0 <= mx <= prm[_P_EXT_X] and 0.0 <= my <= prm[_P_EXT_Y]):
        return prm[_P_GALL]
    gdx = prm[_P_GDX]
    ix = min(max(int(round((mx - prm[_P_GX0]) / gdx)), 0), gloc.shape[1] - 1)
    iy = min(max(int(round((my - prm[_P_GY0]) / gdx)), 0), gloc.shape[2] - 1)
    # gloc[r] bounds the slope within reach[r] + gdx of its raster node, and the node is
    # within gdx / sqrt(2) of (mx, my)
    for r in range(reach.shape[0]):
        if half <= reach[r]:
            return gloc[r, ix, iy]
    return prm[_P_GALL]


@generic_kernel
def _under_ceiling_one(data, a, b, resolution, prm, gloc, reach, e, st):
    """Is a[e] -> b[e] under the ceiling everywhere (z - h <= prm[_P_CEIL])? Certified."""
    ceiling = prm[_P_CEIL]
    m0 = t_height(data, a[e, 0], a[e, 1]) + ceiling - a[e, 2]
    m1 = t_height(data, b[e, 0], b[e, 1]) + ceiling - b[e, 2]
    if not (m0 >= 0.0 and m1 >= 0.0):
        return False
    st[0, 0] = a[e, 0]
    st[0, 1] = a[e, 1]
    st[0, 2] = a[e, 2]
    st[0, 3] = b[e, 0]
    st[0, 4] = b[e, 1]
    st[0, 5] = b[e, 2]
    st[0, 6] = m0
    st[0, 7] = m1
    top = 1
    while top > 0:
        top -= 1
        x0 = st[top, 0]
        y0 = st[top, 1]
        z0 = st[top, 2]
        x1 = st[top, 3]
        y1 = st[top, 4]
        z1 = st[top, 5]
        w0 = st[top, 6]
        w1 = st[top, 7]
        lxy = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
        dz = abs(z1 - z0)
        mx = 0.5 * (x0 + x1)
        my = 0.5 * (y0 + y1)
        g = _slope_near(mx, my, 0.5 * lxy, prm, gloc, reach)
        if 0.5 * (w0 + w1 - g * lxy - dz) >= 0.0:
            continue
        if math.sqrt(lxy * lxy + dz * dz) <= resolution or top + 2 > st.shape[0]:
            return False
        mz = 0.5 * (z0 + z1)
        wm = t_height(data, mx, my) + ceiling - mz
        if not wm >= 0.0:
            return False
        st[top, 3] = mx
        st[top, 4] = my
        st[top, 5] = mz
        st[top, 7] = wm
        st[top + 1, 0] = mx
        st[top + 1, 1] = my
        st[top + 1, 2] = mz
        st[top + 1, 3] = x1
        st[top + 1, 4] = y1
        st[top + 1, 5] = z1
        st[top + 1, 6] = wm
        st[top + 1, 7] = w1
        top += 2
    return True


@generic_kernel(nogil=True)
def _certify_kernel(data, a, b, va, vb, exact_ends, clearance, resolution, prm, gloc, reach, cap):
    """For each segment a[e] -> b[e] (endpoint lower bounds va, vb): is it free? (The ceiling, if any,
    is a second pass: ClearanceModel.segments_free.)

    The verdict is that of :func:`_certify_exact`, the plain bisection, found faster: a segment
    :func:`_certify_fast` certifies at ``clearance + resolution`` is one the plain bisection
    accepts too (at every point the clearance is at least ``resolution`` above the requirement,
    so no piece of it is left uncertified at ``resolution``: its ends' values are exact or at
    least ``clearance`` + half its length), and one where it finds a point closer than
    ``clearance`` is one the plain bisection rejects (it never accepts a segment that is not
    free); any other goes through the plain bisection: :func:`_certify_fast` again, without
    laziness (every piece's ends get their exact values, with the plain bisection's targets,
    and a piece is accepted when their 1-Lipschitz bound reaches ``clearance``, as there) and
    with the other bounds asked for ``clearance + resolution`` only: a piece they accept is,
    by the argument above, one the plain bisection accepts. :func:`_certify_exact`, the plain
    bisection itself, is kept as the reference (tests), not called: one function compiled
    for both passes, called from here (every level of compiled calls costs compile time).
    """
    ne = a.shape[0]
    ok = np.zeros(ne, dtype=np.bool_)
    st = np.empty((128, 12))
    margin = clearance + resolution
    for e in range(ne):
        verdict = 0
        # pass 0: the lazy search at `margin`; pass 1 (when it left the segment undecided): the plain
        # bisection, with the shortcuts at `margin` that leave its verdicts unchanged (one call site)
        for plain in range(2):
            verdict = _certify_fast(data, a, b, va, vb, exact_ends, clearance if plain else margin, margin,
                                    clearance, plain == 0, resolution, prm, gloc, reach, cap, e, st)
            if verdict != 0:
                break
        ok[e] = verdict > 0
    return ok


@generic_kernel(nogil=True)
def _ceiling_kernel(data, a, b, resolution, prm, gloc, reach):
    """For each segment a[e] -> b[e]: is it under the ceiling everywhere?"""
    ne = a.shape[0]
    ok = np.zeros(ne, dtype=np.bool_)
    st = np.empty((128, 8))
    for e in range(ne):
        ok[e] = _under_ceiling_one(data, a, b, resolution, prm, gloc, reach, e, st)
    return ok


# Many points or segments (a grid, a graph's edges) are shared among threads (acoplan._threads).
_SPLIT_MIN = 4096


def _split(n: int, run):
    """``run(0, n)``, or on pieces of [0, n) in threads (numba.get_num_threads() of them), concatenated."""
    threads = kernel_threads()
    if n < _SPLIT_MIN or threads <= 1:
        return run(0, n)
    # more pieces than threads: the pieces' costs differ (edges near the terrain are dearer)
    bounds = np.linspace(0, n, 4 * threads + 1).astype(np.int64)
    return np.concatenate(thread_map(lambda k: run(int(bounds[k]), int(bounds[k + 1])), range(len(bounds) - 1)))


def _window_max(a: np.ndarray, half: int, axis: int) -> np.ndarray:
    """max of ``a`` over [i - half, i + half] along ``axis``, the window clipped at the ends
    (scipy.ndimage.maximum_filter1d with mode "nearest", without importing scipy.ndimage,
    which costs a first call more than this does): a sparse table of power-of-two maxima."""
    a = np.moveaxis(a, axis, 0)
    n = a.shape[0]
    w = 2 * half + 1
    m = np.concatenate([np.repeat(a[:1], half, axis=0), a, np.repeat(a[-1:], half, axis=0)])
    span = 1
    while 2 * span <= w:  # m[i] = max of the padded rows i .. i + span - 1
        m = np.maximum(m[:-span], m[span:]) if len(m) > span else m
        span *= 2
    out = np.maximum(m[:n], m[w - span:w - span + n])
    return np.ascontiguousarray(np.moveaxis(out, 0, axis))


class ClearanceModel:
    """Certified point and segment clearance tests for one terrain and clearance.

    Parameters
    ----------
    terrain : Terrain
    extent_m : (3,) array_like
        The world box (from the origin); the slope raster covers it plus a margin.
    clearance_m : float
        Required Euclidean distance to the surface.
    reach_m : float, optional
        Largest radius of the local slope bounds. Bounds up to this value are
        cheap; larger ones fall back to the (looser) global slope. Default: the
        clearance plus 300 m, enough to certify grid edges from their ends; with
        ``cell_m``, the clearance plus the longest edge the graphs have (the
        layered graph's, 1 x 2 x 2 cells), between 25 and 300 m.
        Smaller radii (clearance + 25 m, + 100 m) are kept too, since the slope
        near a point is usually gentler than the steepest slope farther out.
    resolution_m : float
        Bisection stops below this segment length (a piece still uncertified
        there counts as blocked).
    max_agl_m : float, optional
        A ceiling above ground: points with z - h(x, y) > max_agl_m are not
        free, and segments are certified under it (module docstring). None: no
        ceiling. :meth:`values` stays the clearance alone.
    cell_m : (3,) array_like, optional
        The grid's cells, when the model serves a grid: they set the default
        ``reach_m`` and keep the slope raster's spacing at least a tenth of a
        horizontal cell, so that the raster's size follows the world's, not a
        fixed count of posts (docs/performance.md).
    """

    def __init__(self, terrain: TerrainModel, extent_m, clearance_m: float, reach_m: float | None = None,
                 resolution_m: float = 0.5, max_agl_m: float | None = None, cell_m=None):
        self.terrain = terrain
        self.extent = np.asarray(extent_m, dtype=float)
        self.clearance_m = float(clearance_m)
        if max_agl_m is not None and not (float(max_agl_m) >= 0.0 and math.isfinite(float(max_agl_m))):
            raise ValueError(f"max_agl_m must be a finite non-negative number or None, got {max_agl_m!r}")
        self.max_agl_m = None if max_agl_m is None else float(max_agl_m)
        cell = None if cell_m is None else np.asarray(cell_m, dtype=float).reshape(3)
        if reach_m is None:
            reach = 300.0
            if cell is not None:
                longest = max(math.sqrt(cell[a] ** 2 + 4.0 * cell[b] ** 2 + 4.0 * cell[3 - a - b] ** 2)
                              for a in range(3) for b in range(3) if b != a)
                reach = min(300.0, max(25.0, longest))
            reach_m = clearance_m + reach
        self.reach_m = float(reach_m)
        self.resolution_m = float(resolution_m)
        self.margin_m = 2.0 * self.reach_m
        c = self.clearance_m
        self._reaches = np.array(sorted({min(c + 25.0, self.reach_m), min(c + 100.0, self.reach_m), self.reach_m}))
        # The slope raster: spacing small against the cells and the relief, bounded in count.
        span = float(max(self.extent[0], self.extent[1])) + 2 * self.margin_m
        floor = 0.0 if cell is None else 0.1 * float(min(cell[0], cell[1]))
        self.raster_m = max(min(10.0, terrain.feature_m / 40.0), span / 2500.0, floor)
        self._build_slope_raster()

    def _build_slope_raster(self) -> None:
        d = self.raster_m
        m = self.margin_m
        xs = np.arange(-m, self.extent[0] + m + d, d)
        ys = np.arange(-m, self.extent[1] + m + d, d)
        # |grad h| anywhere within half a raster diagonal of a node, rigorously
        upper = self.terrain.slope_upper_grid(xs, ys, d / math.sqrt(2.0))
        # each layer is the previous one's window maximum grown by the difference of the half-widths
        # (max filters compose, clipped ends included: the same values as filtering `upper` afresh,
        # in fewer passes), written straight into its slot
        gloc = np.empty((len(self._reaches),) + upper.shape)
        prev, prev_half = upper, 0
        for li, r in enumerate(self._reaches):
            half = int(math.ceil((r + 2 * d) / d))
            step = half - prev_half
            gloc[li] = _window_max(_window_max(prev, step, 0), step, 1) if step > 0 else prev
            prev, prev_half = gloc[li], half
        self._gloc = gloc
        ceiling = np.inf if self.max_agl_m is None else self.max_agl_m
        self._prm = np.array([xs[0], ys[0], d, float(upper.max()) if upper.size else 0.0, self.margin_m,
                              float(self.terrain.slope_bound()), self.extent[0], self.extent[1], ceiling],
                             dtype=np.float64)
        self._prm_no_ceiling = self._prm.copy()
        self._prm_no_ceiling[_P_CEIL] = np.inf
        self._cap = max(4 * self.reach_m, 1.0)

    def with_ceiling(self, max_agl_m: float | None) -> "ClearanceModel":
        """The same model (terrain, clearance, slope raster: shared, not rebuilt) under another
        ceiling above ground (None: none)."""
        import copy

        if max_agl_m is not None and not (float(max_agl_m) >= 0.0 and math.isfinite(float(max_agl_m))):
            raise ValueError(f"max_agl_m must be a finite non-negative number or None, got {max_agl_m!r}")
        m = copy.copy(self)
        m.max_agl_m = None if max_agl_m is None else float(max_agl_m)
        m._prm = self._prm.copy()
        m._prm[_P_CEIL] = np.inf if m.max_agl_m is None else m.max_agl_m
        return m

    def with_clearance(self, clearance_m: float) -> "ClearanceModel":
        """The same model (terrain, ceiling, slope raster: shared, not rebuilt) demanding another
        clearance. Sound for any clearance: the raster's slope bounds hold for every radius; its
        radii were chosen for this model's clearance, so a far larger one only certifies slower."""
        import copy

        c = float(clearance_m)
        if not (c >= 0.0 and math.isfinite(c)):
            raise ValueError(f"clearance_m must be a finite non-negative number, got {clearance_m!r}")
        m = copy.copy(self)
        m.clearance_m = c
        return m

    # -- point queries ------------------------------------------------------------
    def _args(self, ceiling: bool = True):
        """What the compiled kernels take after the terrain data: (prm, gloc, reach, cap)."""
        return (self._prm if ceiling else self._prm_no_ceiling, self._gloc, self._reaches, self._cap)

    def values(self, points, need: float | None = None) -> np.ndarray:
        """Certified lower bounds of clearance, exact wherever the cheap bound is below ``need``.

        ``need`` defaults to the clearance, so ``values(p) >= clearance_m`` is
        exactly the free-point test.
        """
        p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        need = self.clearance_m if need is None else float(need)
        data = self.terrain.data
        kernel = for_data(_node_values, data)
        args = self._args()
        return _split(len(p), lambda i, j: kernel(data, p[i:j], need, *args))

    def column_lower_bounds(self, xs, ys, gap) -> np.ndarray:
        """The cheap certified bound for grid columns xs x ys and vertical gaps (nx, ny, nz)."""
        xs = np.asarray(xs, dtype=float)
        ys = np.asarray(ys, dtype=float)
        if xs.size and (xs.min() < 0 or ys.min() < 0 or xs.max() > self.extent[0] or ys.max() > self.extent[1]):
            raise ValueError("column_lower_bounds: columns must lie inside the world's footprint")
        ix = np.clip(np.rint((xs - self._prm[0]) / self.raster_m).astype(int), 0, self._gloc.shape[1] - 1)
        iy = np.clip(np.rint((ys - self._prm[1]) / self.raster_m).astype(int), 0, self._gloc.shape[2] - 1)
        gglob = self._prm[3]
        with np.errstate(invalid="ignore"):
            best = np.minimum(self.margin_m, gap / math.sqrt(1 + gglob**2))
            for r, reach in enumerate(self._reaches):
                g = self._gloc[r][np.ix_(ix, iy)][:, :, None]
                best = np.maximum(best, np.minimum(reach, gap / np.sqrt(1 + g * g)))
        return np.where(gap <= 0, gap, best)

    def points_free(self, points, ceiling: bool = True) -> np.ndarray:
        """Clear of the terrain (and, with ``ceiling``, under the ceiling)?"""
        ok = self.values(points) >= self.clearance_m
        if ceiling and self.max_agl_m is not None:
            ok &= self.points_under_ceiling(points)
        return ok

    def points_under_ceiling(self, points) -> np.ndarray:
        """z - h(x, y) <= max_agl_m (all True without a ceiling)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.max_agl_m is None:
            return np.ones(len(p), dtype=bool)
        return self.terrain.vertical_gap(p) <= self.max_agl_m

    # -- segment queries ----------------------------------------------------------
    def segments_under_ceiling(self, a, b) -> np.ndarray:
        """Is each segment a[i] -> b[i] under the ceiling everywhere? Certified; all True without one."""
        a = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 3))
        b = np.ascontiguousarray(np.asarray(b, dtype=np.float64).reshape(-1, 3))
        if a.shape != b.shape:
            raise ValueError(f"segment endpoint arrays differ in shape: {a.shape} vs {b.shape}")
        if self.max_agl_m is None:
            return np.ones(len(a), dtype=bool)
        data = self.terrain.data
        kernel = for_data(_ceiling_kernel, data)
        args = (self.resolution_m, self._prm, self._gloc, self._reaches)
        return _split(len(a), lambda i, j: kernel(data, a[i:j], b[i:j], *args))

    def segments_free(self, a, b, va=None, vb=None, exact_ends: bool = False, ceiling: bool = True) -> np.ndarray:
        """Is each segment a[i] -> b[i] free (and, with ``ceiling``, under the ceiling)? Certified
        (see module docstring).

        ``va``/``vb`` may carry known lower bounds of the endpoint clearances;
        ``exact_ends`` says they are as good as they get (exact where it
        matters), so they are not recomputed.
        """
        a = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 3))
        b = np.ascontiguousarray(np.asarray(b, dtype=np.float64).reshape(-1, 3))
        if a.shape != b.shape:
            raise ValueError(f"segment endpoint arrays differ in shape: {a.shape} vs {b.shape}")
        va = np.full(len(a), -np.inf) if va is None else np.ascontiguousarray(va, dtype=np.float64)
        vb = np.full(len(b), -np.inf) if vb is None else np.ascontiguousarray(vb, dtype=np.float64)
        data = self.terrain.data
        kernel = for_data(_certify_kernel, data)
        args = (bool(exact_ends), self.clearance_m, self.resolution_m) + tuple(self._args(ceiling))
        ok = _split(len(a), lambda i, j: kernel(data, a[i:j], b[i:j], va[i:j], vb[i:j], *args))
        if ceiling and self.max_agl_m is not None and ok.any():
            # the ceiling in its own pass over the free ones (a world without one compiles none of it)
            sel = np.flatnonzero(ok)
            ok[sel] = self.segments_under_ceiling(a[sel], b[sel])
        return ok

    def path_free(self, path, ceiling: bool = True) -> np.ndarray:
        """Per segment of a polyline: is it free (and under the ceiling)?"""
        p = np.asarray(path, dtype=float).reshape(-1, 3)
        if len(p) < 2:
            return self.points_free(p, ceiling)
        return self.segments_free(p[:-1], p[1:], ceiling=ceiling)


@dataclass(frozen=True)
class PathCheck:
    """Outcome of :func:`check_path`.

    ``collision_free`` is the certified verdict over every segment (and every
    vertex inside the world box). ``min_clearance_m`` is the minimum of the
    clearance over the path sampled every ``spacing_m`` (so it can exceed the
    true minimum along the path by at most spacing_m / 2), with where it
    occurs (``worst_point_m``). It is the *exact* minimum over the samples: below
    ``PathCheck.clearance_cap_m(scenario)`` = max(4 clearance_m, 200 m) by
    branch and bound on the samples' certified lower bounds, and at or above it
    (every sample at least that far from the terrain) by bisection along the
    path on the uncapped clearance, which is 1-Lipschitz (to 1e-6 m).
    """

    collision_free: bool
    min_clearance_m: float
    worst_point_m: tuple[float, float, float]
    first_bad_segment: int | None
    inside_world: bool
    message: str
    # height above ground (z - h(x, y)) over the same samples, and the certified verdict on the
    # ceiling (True without one; collision_free includes it)
    min_agl_m: float = float("nan")
    max_agl_m: float = float("nan")
    under_ceiling: bool = True

    @staticmethod
    def clearance_cap_m(scenario) -> float:
        """Below this, ``min_clearance_m`` is the exact minimum over the samples: max(4 clearance_m, 200 m)."""
        return max(4.0 * float(scenario.clearance_m), 200.0)


def _far_minimum(total: int, at, exact, seeds, chunk: int) -> tuple[float, int]:
    """(min, first index of it) of the exact clearance V over samples 0..total-1 (``at(g)`` their points,
    ``exact(g)`` their uncapped V): V is 1-Lipschitz, so a sample between two computed ones i < j is at
    least (V_i + V_j - arc(i, j)) / 2; intervals that could hold a value below the least found are halved
    until none can (to 1e-6 m)."""
    # arc length of the samples along the polyline, in chunks
    arc = np.zeros(total)
    prev = None
    for g0 in range(0, total, chunk):
        pts = at(np.arange(g0, min(total, g0 + chunk)))
        steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        first = 0.0 if prev is None else float(np.linalg.norm(pts[0] - prev))
        base = 0.0 if g0 == 0 else arc[g0 - 1]
        arc[g0:g0 + len(pts)] = base + first + np.concatenate([[0.0], np.cumsum(steps)])
        prev = pts[-1]
    idx = np.unique(np.concatenate([np.asarray(seeds, dtype=np.int64), [0, total - 1],
                                    np.linspace(0, total - 1, min(total, 65)).astype(np.int64)]))
    vals = np.asarray(exact(idx), dtype=float)
    while True:
        best = float(vals.min())
        i, j = idx[:-1], idx[1:]
        lb = 0.5 * (vals[:-1] + vals[1:] - (arc[j] - arc[i]))
        split = (j - i > 1) & (lb < best - 1e-6)
        if not split.any():
            break
        mid = (i[split] + j[split]) // 2
        order = np.argsort(np.concatenate([idx, mid]), kind="stable")
        idx = np.concatenate([idx, mid])[order]
        vals = np.concatenate([vals, np.asarray(exact(mid), dtype=float)])[order]
    m = int(np.argmin(vals))  # (idx ascending: the first of ties)
    return float(vals[m]), int(idx[m])


def check_path(scenario, path, spacing_m: float = 5.0, model: ClearanceModel | None = None, *,
               max_samples: int | None = None) -> PathCheck:
    """Check a polyline against the scenario's terrain, clearance and world box.

    Parameters
    ----------
    scenario : Scenario
    path : array_like, shape (N, 3), N >= 1
        Finite coordinates in metres (booleans and strings are refused).
    spacing_m : float > 0
        Spacing of the samples ``min_clearance_m`` is taken over.
    model : ClearanceModel, optional
        The certified model of the segment checks (default: the scenario's);
        it must be of the scenario's terrain. A model with a larger clearance
        certifies with that margin.
    max_samples : int, optional
        Refuse (ValueError naming the count and a spacing that would fit)
        paths that need more samples than this; default
        :data:`acoplan.metrics.MAX_SAMPLES`. Counted before anything that
        size is made.

    The segment verdict is certified (see the module docstring). The minimum
    clearance is found without the exact clearance of every sample: the
    cheap certified lower bound of all samples ranks them, the exact value
    of the lowest few gives an upper bound U of the minimum, and only the
    samples whose lower bound is <= U can be lower still, so only those are
    computed exactly (the result equals the minimum over all samples' exact
    values, see :class:`PathCheck`).
    """
    from .metrics import _as_path, _count_limit, _number, _resampled_at, _subdivision
    from .scenario import Scenario

    chunk = 1 << 18  # samples handled in one batch (bounds the temporaries of long paths)
    n_seeds = 64  # the lowest-bound samples whose exact clearance seeds the search for the minimum

    if not isinstance(scenario, Scenario):
        raise TypeError(f"check_path: scenario must be an acoplan.Scenario, got {type(scenario).__name__}")
    p = _as_path(path, max_abs=np.inf)  # (far outside the world box is an answer, not an error)
    if len(p) == 0:
        raise ValueError("check_path: path must have at least one point, got shape (0, 3)")
    spacing_m = _number(spacing_m, "spacing_m")
    limit = _count_limit(max_samples)
    if model is not None:
        if not isinstance(model, ClearanceModel):
            raise TypeError(f"check_path: model must be a ClearanceModel or None, got {type(model).__name__}")
        if model.terrain is not scenario.terrain and model.terrain != scenario.terrain:
            raise ValueError("check_path: model is of another terrain than the scenario's")
    # the samples' count first (refused before anything of that size exists), then the points
    # only in batches: sample g is resample_polyline(p, spacing_m)[g], made on demand
    if len(p) > 1:
        n_sub = _subdivision(p, spacing_m, limit, "check_path")
        starts = np.cumsum(n_sub) - n_sub
        total = int(starts[-1] + n_sub[-1]) + 1

        def at(g):
            return _resampled_at(p, n_sub, starts, g)
    else:
        total = 1

        def at(g):
            return p[g]
    model = model or scenario_model(scenario)
    clear_ok = model.path_free(p, ceiling=False)
    if model.max_agl_m is None:
        ceil_ok = np.ones_like(clear_ok)
    elif len(p) > 1:
        ceil_ok = model.segments_under_ceiling(p[:-1], p[1:])
    else:
        ceil_ok = model.points_under_ceiling(p)
    bad = np.flatnonzero(~(clear_ok & ceil_ok))

    cap = PathCheck.clearance_cap_m(scenario)
    clearance = scenario.terrain.clearance

    def lowest(idx, cap_m=cap, best=np.inf, where=-1):
        """(value, index) of the smallest clearance over samples ``idx`` and the (best, where) so far;
        on ties the smallest index, as argmin over all samples in order would give."""
        for i0 in range(0, len(idx), chunk):
            gi = idx[i0:i0 + chunk]
            v = clearance(at(gi), cap_m=cap_m)
            j = int(np.argmin(v))  # (idx ascending: the first of ties)
            if v[j] < best or (v[j] == best and gi[j] < where):
                best, where = float(v[j]), int(gi[j])
        return best, where

    # certified lower bounds of every sample (the cheap cone bound: no exact clearance)
    lb = np.empty(total)
    agl_lo, agl_hi, agl_hi_at = np.inf, -np.inf, -1
    for g0 in range(0, total, chunk):
        g = np.arange(g0, min(total, g0 + chunk))
        pts = at(g)
        lb[g0:g0 + len(g)] = model.values(pts, need=-np.inf)
        agl = scenario.terrain.vertical_gap(pts)
        agl_lo = min(agl_lo, float(agl.min()))
        j = int(np.argmax(agl))
        if agl[j] > agl_hi:
            agl_hi, agl_hi_at = float(agl[j]), int(g[j])
    # Branch and bound on the samples' exact clearance V (the capped search, exact below the
    # cap): lb <= V (up to round-off: the slack), so the samples with lb > U, for U the smallest
    # V found so far, cannot hold the minimum (nor tie with it), and neither can those with
    # lb >= cap once a V below the cap is known. Samples are taken in batches of the lowest
    # bounds, each batch twice the last, so U falls fast and the pool shrinks with it.
    seeds = np.argpartition(lb, n_seeds)[:n_seeds] if total > n_seeds else np.arange(total)
    clr, k = lowest(np.sort(seeds))
    slack = 1e-6 + 1e-9 * abs(min(clr, cap))
    pool = np.flatnonzero(lb <= min(clr, cap) + slack)
    pool = pool[~np.isin(pool, seeds)]
    batch = 1024
    while pool.size:
        if pool.size <= batch:
            clr, k = lowest(pool, best=clr, where=k)
            break
        part = np.argpartition(lb[pool], batch)
        clr, k = lowest(np.sort(pool[part[:batch]]), best=clr, where=k)
        pool = pool[part[batch:]]
        pool = np.sort(pool[lb[pool] <= min(clr, cap) + slack])
        batch *= 2
    if not clr < cap:
        # every sample is at least `cap` away, where the bounds no longer rank them (the lowest-bound
        # samples were near-arbitrary: an outside sweep got 2600 m for a path 1445 m from a hill beside it):
        # the exact, uncapped minimum by bisection along the path, the clearance being 1-Lipschitz
        clr, k = _far_minimum(total, at, lambda g: clearance(at(g), cap_m=np.inf), seeds, chunk)
    worst = at(np.array([k]))[0]

    size = scenario.size
    tol = 1e-6
    # the box is convex: the samples are inside it when the vertices are
    inside = bool(((p >= -tol) & (p <= size + tol)).all())
    free = bool(len(bad) == 0) and inside
    if free:
        msg = "collision-free" if model.max_agl_m is None else \
            f"collision-free and under the ceiling ({model.max_agl_m:g} m above ground)"
    elif not inside:
        msg = "path leaves the world box"
    else:
        i = int(bad[0])
        seg = f"segment {i} ({p[i].round(1).tolist()} -> {p[min(i + 1, len(p) - 1)].round(1).tolist()})"
        # the samples may all keep a limit the certificate could not prove (a piece within the
        # bisection's resolution of it): then say so rather than contradict the numbers
        if not clear_ok[i]:
            what = ("comes closer than" if clr < scenario.clearance_m else
                    "could not be certified to keep")
            msg = (f"{seg} {what} {scenario.clearance_m} m to the terrain; min clearance "
                   f"{clr:.1f} m at {worst.round(1).tolist()}")
        else:
            what = ("rises above" if agl_hi > model.max_agl_m else "could not be certified under")
            msg = (f"{seg} {what} the ceiling of {model.max_agl_m:g} m above ground; max height above "
                   f"ground {agl_hi:.1f} m at {at(np.array([agl_hi_at]))[0].round(1).tolist()}")
    return PathCheck(free, float(clr), tuple(float(v) for v in worst),
                     None if len(bad) == 0 else int(bad[0]), inside, msg,
                     min_agl_m=float(agl_lo), max_agl_m=float(agl_hi), under_ceiling=bool(ceil_ok.all()))


_MODEL_CACHE: dict = {}


_SAME = object()


def scenario_model(scenario, reach_m: float | None = None, clearance_m: float | None = None,
                   max_agl_m=_SAME) -> ClearanceModel:
    """The (cached) clearance model of a scenario (``clearance_m`` and ``max_agl_m`` override the
    scenario's; ``max_agl_m=None`` is no ceiling).

    With the scenario's own clearance and ceiling it is its world's model (:func:`acoplan.world.world_for`)."""
    clr = scenario.clearance_m if clearance_m is None else float(clearance_m)
    ceiling = scenario.vehicle.max_agl_m if max_agl_m is _SAME else max_agl_m
    if reach_m is None and scenario.clearance_m <= clr <= scenario.clearance_m + 100.0:
        # the world's model, or a view of it: a clearance a little above the scenario's (the checks of
        # a curve near its samples) or another ceiling reuse its slope raster
        from .world import world_for  # (the world module builds on this one)

        model = world_for(scenario).model
        if clr != model.clearance_m:
            model = model.with_clearance(clr)
        return model if ceiling == model.max_agl_m else model.with_ceiling(ceiling)
    key = (scenario.terrain.key, scenario.world.size_m, scenario.world.cell_m, clr, reach_m)
    m = _MODEL_CACHE.get(key)
    if m is None:
        if len(_MODEL_CACHE) > 16:
            _MODEL_CACHE.clear()
        m = ClearanceModel(scenario.terrain, scenario.size, clr, reach_m=reach_m, cell_m=scenario.cell)
        _MODEL_CACHE[key] = m
    return m if ceiling is None else m.with_ceiling(ceiling)


class FclTerrain:
    """The terrain as a python-fcl BVH triangle mesh, with signed distance queries.

    Parameters
    ----------
    terrain : Terrain
    extent_m : (3,) array_like
        World box; the mesh covers its xy footprint plus ``margin_m``.
    spacing_m : float
        Vertex spacing of the heightfield mesh.

    Attributes
    ----------
    chord_error_m : float
        Upper bound of |mesh - surface| in height: a linear interpolant on a
        triangle of edge s deviates by at most H s^2 / 2 for a surface whose
        Hessian norm is at most H (a rigorous, loose bound).
    """

    def __init__(self, terrain: TerrainModel, extent_m, spacing_m: float = 50.0, margin_m: float = 200.0):
        import fcl  # python-fcl

        self.terrain = terrain
        ext = np.asarray(extent_m, dtype=float)
        xs = np.arange(-margin_m, ext[0] + margin_m + spacing_m, spacing_m)
        ys = np.arange(-margin_m, ext[1] + margin_m + spacing_m, spacing_m)
        hz = terrain.height_grid(xs, ys)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        verts = np.column_stack([X.ravel(), Y.ravel(), hz.ravel()])
        nx, ny = len(xs), len(ys)
        idx = np.arange(nx * ny).reshape(nx, ny)
        a = idx[:-1, :-1].ravel()
        b = idx[1:, :-1].ravel()
        c = idx[1:, 1:].ravel()
        d = idx[:-1, 1:].ravel()
        tris = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
        self.vertices = verts
        self.triangles = tris
        mesh = fcl.BVHModel()
        mesh.beginModel(len(verts), len(tris))
        mesh.addSubModel(verts, tris)
        mesh.endModel()
        self._fcl = fcl
        self._obj = fcl.CollisionObject(mesh, fcl.Transform())
        self.spacing_m = float(spacing_m)
        self.chord_error_m = 0.5 * terrain.hessian_bound() * (spacing_m * math.sqrt(2.0)) ** 2

    def nearest(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Signed distance, nearest surface point and unit normal (pointing up/out) per point.

        Above the surface FCL's mesh distance is used; below it (where FCL
        reports a positive distance) the sign comes from the height test and the
        normal is the surface normal (-h_x, -h_y, 1) / norm.
        """
        fcl = self._fcl
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        n = len(p)
        dist = np.empty(n)
        near = np.empty((n, 3))
        sphere = fcl.Sphere(1e-3)
        req = fcl.DistanceRequest(enable_nearest_points=True)
        for i in range(n):
            obj = fcl.CollisionObject(sphere, fcl.Transform(p[i]))
            res = fcl.DistanceResult()  # a reused result keeps the old minimum
            d = fcl.distance(obj, self._obj, req, res)
            dist[i] = d + 1e-3
            # python-fcl reports the mesh's nearest point in world coordinates
            # and the sphere's in its local frame, in an order that depends on
            # the geometry types: the mesh point is the one at distance d from p.
            c0, c1 = np.asarray(res.nearest_points[0]), np.asarray(res.nearest_points[1])
            e0 = abs(np.linalg.norm(c0 - p[i]) - dist[i])
            e1 = abs(np.linalg.norm(c1 - p[i]) - dist[i])
            near[i] = c0 if e0 <= e1 else c1
        gap = self.terrain.vertical_gap(p)
        hx, hy = self.terrain.gradient(p[:, 0], p[:, 1])
        normal = np.column_stack([-hx, -hy, np.ones(n)])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        above = gap > 0
        vec = p - near
        vn = np.linalg.norm(vec, axis=1)
        use = above & (vn > 1e-9)
        normal[use] = vec[use] / vn[use, None]
        below = ~above
        dist[below] = -np.minimum(dist[below], np.abs(gap[below]))
        near[below] = np.column_stack([p[below, 0], p[below, 1], p[below, 2] - gap[below]])
        return dist, near, normal

    def capsules_collide(self, a, b, radius_m: float) -> np.ndarray:
        """Does the capsule of ``radius_m`` around each segment touch the mesh, or dip under it?"""
        fcl = self._fcl
        a = np.asarray(a, dtype=float).reshape(-1, 3)
        b = np.asarray(b, dtype=float).reshape(-1, 3)
        out = np.zeros(len(a), dtype=bool)
        req = fcl.CollisionRequest()
        for i in range(len(a)):
            v = b[i] - a[i]
            L = float(np.linalg.norm(v))
            if L < 1e-9:
                shape, tf = fcl.Sphere(radius_m), fcl.Transform(a[i])
            else:
                z = np.array([0.0, 0.0, 1.0])
                axis = np.cross(z, v / L)
                s = np.linalg.norm(axis)
                cth = float(np.dot(z, v / L))
                if s < 1e-12:
                    R = np.eye(3) if cth > 0 else np.diag([1.0, -1.0, -1.0])
                else:
                    k = axis / s
                    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
                    ang = math.atan2(s, cth)
                    R = np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * K @ K
                shape, tf = fcl.Capsule(radius_m, L), fcl.Transform(R, 0.5 * (a[i] + b[i]))
            res = fcl.CollisionResult()
            out[i] = fcl.collide(fcl.CollisionObject(shape, tf), self._obj, req, res) > 0
        # A capsule entirely under the surface does not touch the mesh; one that
        # crosses it does. So an end under the surface is the remaining case.
        out |= (self.terrain.vertical_gap(a) < 0) | (self.terrain.vertical_gap(b) < 0)
        return out
