"""Waypoints an autopilot can fly: a dense track reduced to the fewest straight legs near it.

An autopilot flies straight legs between waypoints, not a spline. :func:`reduce_waypoints`
picks, among the track's samples, the fewest waypoints such that

* every leg stays within ``tolerance_m`` of the part of the track it replaces: each
  sample between the leg's ends is at most ``tolerance_m`` from the leg (a segment, not
  its line). This bound is symmetric: the track's projection onto the leg runs
  continuously from one end to the other, so every point of the leg also has a track
  point within ``tolerance_m`` of it (the Hausdorff distance is at most the tolerance);
* every leg is certified collision-free by the scenario's
  :class:`acoplan.collision.ClearanceModel` (``segments_free``: the clearance, and
  whatever else the model certifies, such as an altitude ceiling).

The first waypoint is the track's first sample and the last its last, exactly.

Optimality
----------
The waypoints are chosen among *candidate* samples: all samples when there are at most
``max_candidates`` of them, otherwise every k-th sample (k = ceil(N / max_candidates))
plus the last one. Over the candidates the answer is exact: the fewest legs (ties:
the smallest sum of the legs' deviations), found as a shortest path in the graph whose
edges are the candidate pairs (i, j) that pass both tests. The deviation of an edge is
measured over *all* dense samples between its ends, never only over the candidates.

The deviation tests are pruned soundly: a leg from sample i can reach sample j only if
every sample between lies within ``tolerance_m`` of a ray from p_i, which confines the
ray's direction to a cone around each sample's direction (half-angle
asin(tol / distance)); once two of those cones are disjoint no later j is reachable,
so the scan from i stops there. Certification is lazy: the shortest path through the
edges that pass the deviation test is found, its legs are certified, failing legs are
removed and the search repeats, so only legs that could be on the answer are certified.
If the candidates admit no certified route, some pair of consecutive candidates has a
failing chord (else their chain would be a route), and every sample between such a pair
becomes a candidate too: so whenever the track's own sample polyline is certified free,
a route is found (at worst the polyline itself). The answer is then exact over the
enlarged candidate set.

Deviation at the samples: a refined trajectory's samples are at most 10 m apart with a
turn radius of at least R, so between samples the curve is within h^2 / (8 R) of their
polyline (6 cm for h = 10 m, R = 200 m), which the reported deviation does not include.

Acceptance radius
-----------------
A vehicle that turns at radius R from one leg onto the next, through a turn of angle
Δψ (the angle between the legs' directions), starts the turn at the tangent point,
R tan(Δψ / 2) before the waypoint. So the acceptance radius of a waypoint is

    acceptance = clip(R tan(Δψ / 2), min_acceptance_m, max_acceptance)

with R the tightest turn at the legs' cruise speed v_max (the larger of the vehicle's
``min_turn_radius_m`` and v_max^2 / a_max), ``min_acceptance_m`` (default: the tolerance)
a floor so that a nearly straight waypoint does not have to be hit within centimetres,
and ``max_acceptance`` half the shorter adjacent leg (two turns must not overlap). The
first and last waypoints have no turn (Δψ = 0: the floor). A turn flown on that arc
stays within R (1 - cos(Δψ / 2)) of the certified legs (the arc's midpoint is that far
from both legs). An acceptance radius a other than the tangent distance (the floor above
it, the cap below it) starts the same arc |a - R tan(Δψ / 2)| earlier or later along the
first leg, which moves its end that times sin(Δψ) off the second leg's line:
:attr:`Waypoints.turn_offset_m` is the sum per waypoint, :attr:`max_turn_offset_m` the
largest. The legs are certified, the turns are not: a turn keeps the clearance when the
legs' margin above it covers that offset.

This module does not import trajopt; a trajectory is anything with ``positions_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .collision import PathCheck, check_path, scenario_model

__all__ = ["Waypoints", "reduce_waypoints", "waypoints_from_points", "acceptance_radii", "track_points"]

#: legs are certified in rounds: the shortest route, its failing legs removed, again
_MAX_CERTIFY_ROUNDS = 400
#: a failing leg's neighbours (this many candidates either way, at both ends) are certified with it
_NEIGHBOURS = 6
#: the deviation tests and the search grow with the square of the candidates: 400 take about
#: 0.5 s on a 3000-sample track, 760 about 1.5 s; more than this is refused
_MAX_CANDIDATES = 2000


@dataclass(frozen=True, eq=False)
class Waypoints:
    """A waypoint mission and how it was certified.

    Attributes
    ----------
    positions_m : (M, 3) waypoints in world metres (z altitude AMSL for geographic worlds)
    sample_index : (M,) index of each waypoint among the track's samples (-1: given points)
    acceptance_radius_m : (M,) acceptance radius per waypoint (see the module docstring)
    turn_angle_rad : (M,) angle between the incoming and outgoing legs (0 at the ends)
    leg_deviation_m : (M-1,) largest distance of the track's samples from each leg
    tolerance_m : the tolerance the legs were chosen with (nan for given points)
    turn_radius_m : the R of the acceptance radii
    check : :func:`acoplan.check_path` of the waypoint polyline (the mission checked like any path)
    certified : every leg passed ``ClearanceModel.segments_free`` and the check is collision-free
    status : "success", "not_certified" (no certified route; ``positions_m`` then the best
        uncertified route) or "not_free" (given points that fail the check)
    message : what was found, or what failed and where
    candidates : how many candidate samples the route was chosen from
    certify_rounds : certification rounds of the lazy search
    info : extras (sample count, timings)
    """

    positions_m: np.ndarray
    sample_index: np.ndarray
    acceptance_radius_m: np.ndarray
    turn_angle_rad: np.ndarray
    leg_deviation_m: np.ndarray
    tolerance_m: float
    turn_radius_m: float
    check: PathCheck
    certified: bool
    status: str
    message: str
    candidates: int = 0
    certify_rounds: int = 0
    info: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        return int(len(self.positions_m))

    @property
    def max_deviation_m(self) -> float:
        """The largest deviation of any leg from the track (0 for fewer than two waypoints)."""
        return float(self.leg_deviation_m.max()) if len(self.leg_deviation_m) else 0.0

    @property
    def turn_offset_m(self) -> np.ndarray:
        """(M,) how far a turn at each waypoint may leave the certified legs (module docstring): the
        minimum-radius arc's R (1 - cos(Δψ/2)), plus |a - R tan(Δψ/2)| sin(Δψ) for an acceptance radius a
        that starts the turn earlier (a floor above the tangent distance) or later (a cap below it)."""
        ang = np.asarray(self.turn_angle_rad, dtype=float)
        R = float(self.turn_radius_m)
        shift = np.abs(np.asarray(self.acceptance_radius_m, dtype=float) - _tangent_distance(R, ang)) * np.sin(ang)
        return R * (1.0 - np.cos(0.5 * ang)) + np.where(ang > 0.0, shift, 0.0)

    @property
    def max_turn_offset_m(self) -> float:
        """The largest of :attr:`turn_offset_m` (0 without turns)."""
        if not len(self.turn_angle_rad):
            return 0.0
        return float(self.turn_offset_m.max())

    def leg_speeds(self, cruise_mps: float, max_climb_mps: float | None = None,
                   max_sink_mps: float | None = None) -> np.ndarray:
        """(M-1,) the speed to fly each leg at: ``cruise_mps``, or less where the leg would climb
        faster than ``max_climb_mps`` or sink faster than ``max_sink_mps`` at it (rounded down to
        0.1 m/s, so the limits hold as written). The speed is taken as the speed over the ground
        (horizontal), as DO_CHANGE_SPEED's ground speed is flown by ArduPilot and PX4: the limits then
        hold whether an autopilot reads it so or as the speed along the leg (an outside sweep: the
        3D length let a slowed leg sink at 3.06 m/s against 3 m/s when flown at that ground speed)."""
        d = np.diff(self.positions_m, axis=0)
        length = np.maximum(np.linalg.norm(d[:, :2], axis=1), 1e-12)
        v = np.full(len(d), float(cruise_mps))
        with np.errstate(divide="ignore"):
            if max_climb_mps is not None:
                v = np.where(d[:, 2] > 0, np.minimum(v, float(max_climb_mps) * length / d[:, 2]), v)
            if max_sink_mps is not None:
                v = np.where(d[:, 2] < 0, np.minimum(v, float(max_sink_mps) * length / -d[:, 2]), v)
        slowed = v < float(cruise_mps)
        v[slowed] = np.maximum(np.floor(v[slowed] * 10.0) / 10.0, 0.1)
        return v

    def summary(self) -> str:
        return (f"{self.count} waypoints, max deviation {self.max_deviation_m:.2f} m "
                f"(tolerance {self.tolerance_m:g} m), min clearance {self.check.min_clearance_m:.1f} m, "
                f"{'certified' if self.certified else 'NOT certified'}")


def cruise_turn_radius(vehicle) -> float:
    """The tightest turn radius at the cruise speed the legs are written with (v_max): the vehicle's
    minimum turn radius, or v_max^2 / a_max when its acceleration cannot turn tighter at that speed."""
    v, a = float(vehicle.v_max_mps), float(vehicle.a_max_mps2)
    return max(float(vehicle.min_turn_radius_m), v * v / a if a > 0.0 else math.inf)


def _positive(value, name: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a positive number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def track_points(track) -> np.ndarray:
    """The (N, 3) points of a track: a trajectory's ``positions_m`` or an (N, 3) path array."""
    from .metrics import _as_path

    if hasattr(track, "positions_m") and hasattr(track, "times_s"):
        pts = _as_path(np.asarray(track.positions_m, dtype=float), "trajectory.positions_m")
    else:
        pts = _as_path(track, "track")
    if len(pts) < 2:
        raise ValueError(f"track must have at least two points, got {len(pts)}")
    return pts


def _tangent_distance(turn_radius_m: float, angle) -> np.ndarray:
    """R tan(Δψ/2): how far before the waypoint a turn of radius R through Δψ starts (huge near a reversal)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return float(turn_radius_m) * np.tan(np.minimum(0.5 * np.asarray(angle, dtype=float), 0.5 * math.pi - 1e-9))


def acceptance_radii(points_m, turn_radius_m: float, min_acceptance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(acceptance radius, turn angle) per waypoint: clip(R tan(Δψ/2), floor, half the shorter leg)."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)
    m = len(p)
    angle = np.zeros(m)
    radius = np.full(m, float(min_acceptance_m))
    if m < 2:
        return radius, angle
    d = np.diff(p, axis=0)
    length = np.linalg.norm(d, axis=1)
    if m > 2:
        u = d / np.maximum(length, 1e-12)[:, None]
        cosang = np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0)
        angle[1:-1] = np.arccos(cosang)
    want = _tangent_distance(turn_radius_m, angle)  # (near a reversal the cap below decides)
    cap = np.full(m, np.inf)
    cap[:-1] = np.minimum(cap[:-1], 0.5 * length)
    cap[1:] = np.minimum(cap[1:], 0.5 * length)
    radius = np.minimum(np.maximum(want, float(min_acceptance_m)), np.maximum(cap, 0.0))
    return radius, angle


def _deviation(P: np.ndarray, i: int, js: np.ndarray) -> np.ndarray:
    """Largest distance of samples P[i+1 .. j-1] from segment P[i] -> P[j], for each j in ``js``."""
    out = np.zeros(len(js))
    if not len(js):
        return out
    jmax = int(js.max())
    if jmax <= i + 1:
        return out
    a = P[i]
    mid = P[i + 1:jmax]  # every sample that lies between i and some j
    k = np.arange(i + 1, jmax)
    # blocks of chords keep the (chords x samples) temporaries small
    block = max(1, 2_000_000 // max(1, len(mid)))
    for s in range(0, len(js), block):
        jj = js[s:s + block]
        v = P[jj] - a  # (J, 3) chords
        vv = np.einsum("ij,ij->i", v, v)
        w = mid - a  # (K, 3)
        t = (v @ w.T) / np.maximum(vv, 1e-300)[:, None]
        t = np.clip(t, 0.0, 1.0)
        diff = w[None, :, :] - t[:, :, None] * v[:, None, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        dist[k[None, :] >= jj[:, None]] = 0.0  # samples at or beyond the chord's end do not count
        out[s:s + block] = dist.max(axis=1)
    return out


def _reach(P: np.ndarray, i: int, cand: np.ndarray, tol: float) -> int:
    """How many candidates after sample i a chord from P[i] may reach within ``tol`` (the cone test).

    A sample at distance d > tol from P[i] is within tol of a ray from P[i] only if the ray's
    direction lies in the cone of half-angle asin(tol / d) around the sample's direction;
    two disjoint cones leave no direction, so no chord may end beyond the later of the two
    (it may still end on it). Scanned in doubling blocks: the cost grows with the reach."""
    later = cand[cand > i]
    if not len(later):
        return 0
    v = P[later] - P[i]
    d = np.linalg.norm(v, axis=1)
    w = v / np.maximum(d, 1e-300)[:, None]
    r = np.where(d > tol, np.arcsin(np.minimum(tol / np.maximum(d, 1e-300), 1.0)), math.pi)
    m = min(len(later), 64)
    while True:
        ang = np.arccos(np.clip(w[:m] @ w[:m].T, -1.0, 1.0))
        disjoint = np.triu(ang > r[:m, None] + r[None, :m] + 1e-12, 1)
        hit = disjoint.any(axis=0)
        if hit.any():
            return int(np.argmax(hit)) + 1
        if m == len(later):
            return m
        m = min(len(later), 2 * m)


def _edges(P: np.ndarray, cand: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Deviation-feasible chords among the candidates: (ok, dev), (K, K) upper-triangular."""
    K = len(cand)
    ok = np.zeros((K, K), dtype=bool)
    dev = np.full((K, K), np.inf)
    for a in range(K - 1):
        i = int(cand[a])
        n_reach = _reach(P, i, cand, tol)
        js = cand[a + 1:a + 1 + n_reach]
        dv = _deviation(P, i, js)
        dev[a, a + 1:a + 1 + n_reach] = dv
        ok[a, a + 1:a + 1 + n_reach] = dv <= tol
    return ok, dev


def _shortest(ok: np.ndarray, dev: np.ndarray) -> list[int] | None:
    """Fewest edges from candidate 0 to K-1 (ties: smallest sum of deviations); None if unreachable.

    Breadth first by layers (the nodes h edges away), each layer one vectorised step."""
    K = len(ok)
    cost = np.full(K, np.inf)
    prev = np.full(K, -1, dtype=np.int64)
    seen = np.zeros(K, dtype=bool)
    seen[0] = True
    cost[0] = 0.0
    layer = np.array([0])
    while len(layer) and not seen[K - 1]:
        w = np.where(ok[layer], cost[layer][:, None] + dev[layer], np.inf)  # (layer, K)
        w[:, seen] = np.inf
        best = w.argmin(axis=0)
        val = w[best, np.arange(K)]
        new = np.flatnonzero(np.isfinite(val))
        cost[new] = val[new]
        prev[new] = layer[best[new]]
        seen[new] = True
        layer = new
    if not seen[K - 1]:
        return None
    route = [K - 1]
    while route[-1] != 0:
        route.append(int(prev[route[-1]]))
    return route[::-1]


def _candidates(n: int, limit: int) -> np.ndarray:
    if n <= limit:
        return np.arange(n)
    step = math.ceil(n / limit)
    c = np.arange(0, n, step)
    return c if c[-1] == n - 1 else np.append(c, n - 1)


def reduce_waypoints(scenario, track, *, tolerance_m: float = 10.0, turn_radius_m: float | None = None,
                     min_acceptance_m: float | None = None, max_candidates: int = 400, model=None) -> Waypoints:
    """The fewest waypoints whose legs stay within ``tolerance_m`` of the track and are certified free.

    Parameters
    ----------
    scenario : acoplan.Scenario
    track : a trajectory (anything with ``times_s`` and ``positions_m``, e.g. ``trajopt.Trajectory``)
        or an (N, 3) path array (a planner's path, spline samples), metres
    tolerance_m : float > 0
        Largest distance of the track's samples from the leg that replaces them.
    turn_radius_m : float > 0, optional
        R of the acceptance radii (default: the tightest turn the vehicle flies at the legs' cruise
        speed: the larger of ``vehicle.min_turn_radius_m`` and ``v_max^2 / a_max``; an outside sweep
        found turns computed at 50 m for legs written at 60 m/s with a_max 0.2 m/s^2, which turn at
        no less than 18 km).
    min_acceptance_m : float > 0, optional
        Floor of the acceptance radii (default: ``tolerance_m``).
    max_candidates : int in [2, 2000]
        Samples the waypoints are chosen among (see the module docstring); the cost grows with
        its square.
    model : ClearanceModel, optional
        The certified model (default: the scenario's).

    Returns a :class:`Waypoints`; ``status`` "not_certified" when no route of certified legs
    exists among all samples (the track itself is then not certified free), with the
    best uncertified route in ``positions_m``.
    """
    import time

    t0 = time.perf_counter()
    tol = _positive(tolerance_m, "tolerance_m")
    R = _positive(turn_radius_m if turn_radius_m is not None else cruise_turn_radius(scenario.vehicle),
                  "turn_radius_m")
    floor = _positive(min_acceptance_m if min_acceptance_m is not None else tol, "min_acceptance_m")
    if isinstance(max_candidates, (bool, np.bool_)) or not isinstance(max_candidates, (int, np.integer)) \
            or not 2 <= max_candidates <= _MAX_CANDIDATES:
        raise ValueError(f"max_candidates must be an integer in [2, {_MAX_CANDIDATES}], got {max_candidates!r}")
    P = track_points(track)
    model = model or scenario_model(scenario)
    n = len(P)
    rounds = 0
    certified_edges: dict[tuple[int, int], bool] = {}
    route_idx = None
    cand = _candidates(n, int(max_candidates))
    while True:
        ok, dev = _edges(P, cand, tol)
        while rounds < _MAX_CERTIFY_ROUNDS:
            route = _shortest(ok, dev)
            if route is None:
                break
            legs = [(int(cand[a]), int(cand[b])) for a, b in zip(route[:-1], route[1:])]
            todo = [leg for leg in legs if leg not in certified_edges]
            if todo:
                rounds += 1
                a = np.array([P[i] for i, _ in todo])
                b = np.array([P[j] for _, j in todo])
                free = model.segments_free(a, b)
                for leg, f in zip(todo, free):
                    certified_edges[leg] = bool(f)
            bad = [(x, y) for (x, y), leg in zip(zip(route[:-1], route[1:]), legs) if not certified_edges[leg]]
            if not bad:
                route_idx = [int(cand[r]) for r in route]
                break
            # Chords next to a failing one mostly fail too (they cross the same ridge), and the
            # next route must leave the failing leg's start (or reach its end) by another chord:
            # those that pass the deviation test are certified in the same batch, instead of
            # one round each.
            near = set()
            for x, y in bad:
                xs = range(max(0, x - _NEIGHBOURS), min(len(cand), x + _NEIGHBOURS + 1))
                ys = range(max(0, y - _NEIGHBOURS), min(len(cand), y + _NEIGHBOURS + 1))
                pairs = [(u, v) for u in xs for v in ys]
                pairs += [(x, int(v)) for v in np.flatnonzero(ok[x])]
                pairs += [(int(u), y) for u in np.flatnonzero(ok[:, y])]
                near.update((u, v) for u, v in pairs if u < v and ok[u, v]
                            and (int(cand[u]), int(cand[v])) not in certified_edges)
            if near:
                near = sorted(near)
                free = model.segments_free(P[cand[[u for u, _ in near]]], P[cand[[v for _, v in near]]])
                for (u, v), f in zip(near, free):
                    certified_edges[(int(cand[u]), int(cand[v]))] = bool(f)
            for x, y in bad:
                ok[x, y] = False
            for u, v in near:
                if not certified_edges[(int(cand[u]), int(cand[v]))]:
                    ok[u, v] = False
        if route_idx is not None or len(cand) >= n or rounds >= _MAX_CERTIFY_ROUNDS:
            break
        # No certified route among these candidates, so some consecutive candidates' chord fails
        # (otherwise their chain would be one): every sample between those becomes a candidate.
        # With all samples there the chords are the track's own polyline.
        a_idx, b_idx = cand[:-1], cand[1:]
        chain_ok = np.array([certified_edges.get((int(x), int(y))) for x, y in zip(a_idx, b_idx)], dtype=object)
        unknown = np.flatnonzero([c is None for c in chain_ok])
        if len(unknown):
            free = model.segments_free(P[a_idx[unknown]], P[b_idx[unknown]])
            for u, f in zip(unknown, free):
                certified_edges[(int(a_idx[u]), int(b_idx[u]))] = bool(f)
                chain_ok[u] = bool(f)
        dev_chain = np.array([dev[u, u + 1] for u in range(len(a_idx))])
        gaps = [u for u in range(len(a_idx)) if not chain_ok[u] or not dev_chain[u] <= tol]
        gaps = [u for u in gaps if b_idx[u] - a_idx[u] > 1]
        if not gaps:
            break
        extra = np.concatenate([np.arange(a_idx[u] + 1, b_idx[u]) for u in gaps])
        cand = np.union1d(cand, extra)
    certified = route_idx is not None
    if route_idx is None:
        # the best uncertified route, so that the failure can be shown
        ok, dev = _edges(P, cand, tol)
        route = _shortest(ok, dev)
        route_idx = [int(cand[r]) for r in route] if route is not None else list(range(n))
    idx = np.array(route_idx, dtype=np.int64)
    W = P[idx].copy()
    leg_dev = np.array([_deviation(P, int(i), np.array([int(j)]))[0] for i, j in zip(idx[:-1], idx[1:])])
    acc, ang = acceptance_radii(W, R, floor)
    chk = check_path(scenario, W, model=model)
    certified = certified and chk.collision_free
    if certified:
        status = "success"
        msg = (f"{len(W)} waypoints from {n} samples, max deviation {leg_dev.max() if len(leg_dev) else 0.0:.2f} m "
               f"(tolerance {tol:g} m); every leg certified, min clearance {chk.min_clearance_m:.1f} m")
    elif rounds >= _MAX_CERTIFY_ROUNDS:
        status = "not_certified"
        msg = (f"gave up after {rounds} certification rounds without a route of certified legs within {tol:g} m "
               f"of the track (a larger tolerance_m or fewer max_candidates needs fewer)")
    else:
        status = "not_certified"
        why = chk.message if not chk.collision_free else "a leg failed the certified segment test"
        msg = (f"no route of certified legs within {tol:g} m of the track among its {n} samples "
               f"(the track itself is not certified free): {why}")
    return Waypoints(positions_m=W, sample_index=idx, acceptance_radius_m=acc, turn_angle_rad=ang,
                     leg_deviation_m=leg_dev, tolerance_m=tol, turn_radius_m=R, check=chk, certified=certified,
                     status=status, message=msg, candidates=int(len(cand)), certify_rounds=rounds,
                     info={"samples": n, "time_s": time.perf_counter() - t0,
                           "legs_certified": int(sum(certified_edges.values())),
                           "legs_refused": int(sum(not v for v in certified_edges.values()))})


def waypoints_from_points(scenario, points_m, *, turn_radius_m: float | None = None,
                          min_acceptance_m: float = 10.0, model=None) -> Waypoints:
    """Given waypoints (M, 3), checked like any path (no reduction): ``status`` "not_free" when they fail."""
    from .metrics import _as_path

    W = _as_path(points_m, "points_m")
    if len(W) < 2:
        raise ValueError(f"points_m must have at least two waypoints, got {len(W)}")
    R = _positive(turn_radius_m if turn_radius_m is not None else cruise_turn_radius(scenario.vehicle),
                  "turn_radius_m")
    floor = _positive(min_acceptance_m, "min_acceptance_m")
    model = model or scenario_model(scenario)
    chk = check_path(scenario, W, model=model)
    acc, ang = acceptance_radii(W, R, floor)
    ok = bool(chk.collision_free)
    msg = (f"{len(W)} given waypoints, collision-free, min clearance {chk.min_clearance_m:.1f} m" if ok
           else f"the waypoints are not collision-free: {chk.message}")
    return Waypoints(positions_m=W.copy(), sample_index=np.full(len(W), -1, dtype=np.int64), acceptance_radius_m=acc,
                     turn_angle_rad=ang, leg_deviation_m=np.zeros(len(W) - 1), tolerance_m=float("nan"),
                     turn_radius_m=R, check=chk, certified=ok, status="success" if ok else "not_free", message=msg)
