"""Third backend: Drake's GcsTrajectoryOptimization over a certified corridor (``RefineOptions(backend="gcs")``).

1. :func:`acoplan.corridor.corridor` covers the seed's ground track with a
   chain of overlapping regions, each certified free with the clearance (and
   under the ceiling) by rigorous terrain bounds: boxes cut by a sloped floor
   (``gcs_corridor="sloped"``, the default) or axis-aligned boxes (``"box"``).
2. ``GcsTrajectoryOptimization`` (kilometres and minutes: v_max = 20 m/s is
   1.2 km/min, so the default 20 s ``h_max`` problem does not arise) gets the
   regions (``HPolyhedron``) as one subgraph with explicit edges between
   consecutive regions only
   (``AddRegions(regions, edges, ...)``, never the automatic edge
   generation), the start and goal as order-0 point subgraphs joined by
   explicit ``AddEdges`` to the first and last box; costs: path length
   (``AddPathLengthCost``, the control polygon's length) plus
   ``gcs_time_weight`` times the duration; component-wise velocity bounds
   ``|q_i'| <= v_max``; path continuity of orders 1..``gcs_continuity``
   (C2 by default, so the geometric curve has a continuous tangent and
   curvature for the speed profile). The edges form a chain, so the graph has
   one path and the problem is its convex restriction
   (``SolveConvexRestriction``), a single SOCP solved by Clarabel.
   Each Bezier piece lies in the convex hull of its control points, hence in
   its region: the curve is free by construction.
   Steps 1-2 run in passes (:data:`CORRIDOR_PASSES`): each pass's corridor is
   built around the previous pass's curve (the first around the seed), from
   wide regions (lateral room: the curve leaves the seed's ground track for a
   lower way round a peak) to narrow ones (floors close to the terrain); the
   intermediate passes use quadratic C1 pieces (they only place the next
   corridor); the last pass's curve is the result (``info["gcs"]["passes"]``).
3. The curve is sampled densely by arc length; :func:`trajopt.refine` then
   times the samples (the same speed profile as the SCP route) and runs the
   same independent final check.

Curvature is not convex and GCS does not bound it. When the GCS curve's
sampled curvature exceeds ``1 / min_turn_radius`` (``gcs_polish="auto"``) or
always (``"always"``), the SCP backend is run from the GCS curve as its seed
(the *polish*); the outcome then carries the SCP's samples and both results
are recorded in ``info["gcs"]`` and ``info["history"]`` (the polish is a
reported step, never hidden). ``gcs_polish="never"`` returns the GCS curve
as it is (the final check then reports any curvature violation).

:func:`reference` is the seed-free counterpart: GCS over boxes covering the
whole world's free space (:func:`acoplan.corridor.free_space_boxes`), with
edges between boxes that overlap or share a face, solved by the convex
relaxation and rounding of ``SolvePath`` under a time budget, then polished
and finished like :func:`trajopt.refine`'s output.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .check import _with_ceiling
from .limits import Limits, RefineOptions
from .result import OptimizerOutcome

__all__ = ["gcs_optimize", "reference", "GcsProblem"]

_KM = 1000.0
_MIN = 60.0


def _sample_curve(traj, spacing_m: float) -> np.ndarray:
    """Samples of a Drake trajectory (km) by arc length, consecutive ones at most ``spacing_m`` apart (m)."""
    t0, t1 = float(traj.start_time()), float(traj.end_time())
    n = 4001
    for _ in range(6):
        tt = np.linspace(t0, t1, n)
        P = np.asarray(traj.vector_values(tt)).T * _KM
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        if seg.max(initial=0.0) <= 0.5 * spacing_m or n > 500_000:
            break
        n = int(n * max(2.0, 2.0 * seg.max() / spacing_m))
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    K = int(math.ceil(arc[-1] / (0.9 * spacing_m))) + 1
    tq = np.interp(np.linspace(0.0, arc[-1], K), arc, tt)
    tq = np.unique(np.concatenate([[t0], tq, [t1]]))
    Q = np.asarray(traj.vector_values(tq)).T * _KM
    for _ in range(20):
        gap = np.linalg.norm(np.diff(Q, axis=0), axis=1)
        bad = np.flatnonzero(gap > spacing_m)
        if bad.size == 0:
            break
        tq = np.sort(np.concatenate([tq, 0.5 * (tq[bad] + tq[bad + 1])]))
        Q = np.asarray(traj.vector_values(tq)).T * _KM
    keep = np.concatenate([[True], np.linalg.norm(np.diff(Q, axis=0), axis=1) > 1e-9])
    return Q[keep]


def _max_curvature(samples) -> float:
    from acoplan.metrics import discrete_curvature

    k = discrete_curvature(np.asarray(samples, dtype=float))
    return float(np.nanmax(k)) if len(k) else 0.0


class GcsProblem:
    """A GcsTrajectoryOptimization over boxes (metres in, kilometres and minutes inside).

    ``edges`` are directed pairs of box indices; the start joins ``start_box`` and the goal
    ``goal_box``. :meth:`solve_chain` solves the convex restriction along the boxes in order (the
    corridor); :meth:`solve_graph` the convex relaxation with rounding (the free-space reference).
    """

    def __init__(self, scenario, lo, hi, edges, start_box, goal_box, limits: Limits, order: int = 5,
                 continuity: int = 2, time_weight: float = 0.1, h_max_min: float | None = None,
                 halfspaces: list | None = None):
        from pydrake.geometry.optimization import HPolyhedron, Point
        from pydrake.planning import GcsTrajectoryOptimization

        self.lo = np.asarray(lo, dtype=float)
        self.hi = np.asarray(hi, dtype=float)
        n = len(self.lo)
        v = limits.v_max_mps * _MIN / _KM
        if h_max_min is None:
            # any one box is crossed well within the time to fly its perimeter at a tenth of v_max
            h_max_min = float(4.0 * np.max(np.sum(self.hi - self.lo, axis=1)) / _KM / (0.1 * v)) + 1.0
        self.gcs = GcsTrajectoryOptimization(3)
        if halfspaces is None:
            regions = [HPolyhedron.MakeBox(a / _KM, b / _KM) for a, b in zip(self.lo, self.hi)]
        else:  # {p : A p <= b} in metres -> km: A (p_km * 1000) <= b  <=>  A p_km <= b / 1000
            regions = [HPolyhedron(np.asarray(A, dtype=float), np.asarray(b, dtype=float) / _KM)
                       for A, b in halfspaces]
        self.main = self.gcs.AddRegions(regions, [tuple(map(int, e)) for e in edges], int(order), 1e-4,
                                        h_max_min, "boxes")
        self.src = self.gcs.AddRegions([Point(np.asarray(scenario.start, dtype=float) / _KM)], 0, 0.0, 0.0,
                                       "start")
        self.tgt = self.gcs.AddRegions([Point(np.asarray(scenario.goal, dtype=float) / _KM)], 0, 0.0, 0.0,
                                       "goal")
        self.gcs.AddEdges(self.src, self.main, None, [(0, int(start_box))])
        self.gcs.AddEdges(self.main, self.tgt, None, [(int(goal_box), 0)])
        self.gcs.AddPathLengthCost(1.0)
        if time_weight > 0.0:
            self.gcs.AddTimeCost(float(time_weight) * v)
        self.main.AddVelocityBounds(-np.full(3, v), np.full(3, v))
        for k in range(1, int(continuity) + 1):
            self.gcs.AddPathContinuityConstraints(k)
        self.n = n

    def _options(self, time_budget_s: float | None = None, relaxation: bool = False, max_paths: int = 5):
        from pydrake.geometry.optimization import GraphOfConvexSetsOptions
        from pydrake.solvers import ClarabelSolver, SolverOptions

        o = GraphOfConvexSetsOptions()
        o.solver = ClarabelSolver()
        if relaxation:
            o.convex_relaxation = True
            o.preprocessing = True
            o.max_rounded_paths = int(max_paths)
        if time_budget_s is not None:
            so = SolverOptions()
            so.SetOption(ClarabelSolver().solver_id(), "time_limit", float(max(time_budget_s, 1.0)))
            o.solver_options = so
        return o

    def solve_chain(self):
        """Convex restriction along start, boxes 0..n-1 in order, goal: (trajectory or None, result, seconds)."""
        verts = [self.src.Vertices()[0]] + list(self.main.Vertices()) + [self.tgt.Vertices()[0]]
        t = time.perf_counter()
        traj, result = self.gcs.SolveConvexRestriction(verts, self._options())
        return (traj if result.is_success() else None), result, time.perf_counter() - t

    def solve_graph(self, time_budget_s: float = 30.0, max_paths: int = 5):
        """Convex relaxation + rounding (SolvePath): (trajectory or None, result, seconds)."""
        t = time.perf_counter()
        traj, result = self.gcs.SolvePath(self.src, self.tgt, self._options(time_budget_s, True, max_paths))
        return (traj if result.is_success() else None), result, time.perf_counter() - t


def _polish(scenario, samples, limits, opt, v_start, v_end, gcs_info, out_info, reason):
    """The SCP backend from the GCS curve; its outcome, relabelled "gcs", with both stages recorded."""
    from .scp import scp_optimize

    t = time.perf_counter()
    scp_opt = opt.replace(backend="scp")
    sout = scp_optimize(scenario, samples, limits, scp_opt, v_start, v_end)
    gcs_info["polish"] = dict(reason=reason, status=sout.status, message=sout.message, iterations=sout.iterations,
                              time_s=time.perf_counter() - t)
    hist = [dict(stage="gcs", **{k: gcs_info[k] for k in ("length_m", "max_curvature_per_m", "solve_time_s")})]
    hist += [dict(stage="scp_polish", **h) for h in sout.history]
    info = dict(out_info)
    info.update({f"polish_{k}": v for k, v in sout.info.items()})
    info["gcs"] = gcs_info
    info["history"] = hist
    if sout.samples_m is None:
        return None, info, sout
    return OptimizerOutcome("gcs", sout.status, f"GCS + SCP polish ({reason}): {sout.message}",
                            sout.iterations, sout.waypoints_m, samples_m=sout.samples_m,
                            curvature_per_m=sout.curvature_per_m, history=hist, info=info), info, sout


def finish_with_polish(scenario, limits, opt, out, v_start, v_end, t0):
    """The refinement's finish (time law, independent check) of a GCS outcome; with ``gcs_polish="auto"``,
    when the curve was not polished and the check finds the flown curve turning tighter than the limit
    (its samples met it: the flown curve is the Hermite through them), the SCP polish from its samples
    and the finish again (an outside sweep: a GCS curve whose samples met R_min flew at 76 m against 80 m,
    infeasible, where the polish made it feasible)."""
    from .refine import _finish

    traj = _finish(scenario, limits, opt, out, v_start, v_end, t0)
    gcs_info = out.info.get("gcs") if isinstance(out.info, dict) else None
    if (str(traj.status) != "infeasible_curvature" or opt.gcs_polish != "auto" or out.samples_m is None
            or gcs_info is None or gcs_info.get("polish") is not None):
        return traj
    polished, _, _ = _polish(scenario, np.asarray(out.samples_m, dtype=float), limits, opt, v_start, v_end,
                             gcs_info, out.info, "the flown curve's curvature")
    if polished is None:
        return traj
    again = _finish(scenario, limits, opt, polished, v_start, v_end, t0)
    return again if again.feasible or not traj.feasible else traj


def _finish_gcs(scenario, traj, limits, opt, v_start, v_end, gcs_info, info, iterations, waypoints):
    """Samples of the GCS curve, the curvature test and (when needed) the SCP polish -> OptimizerOutcome."""
    samples = _sample_curve(traj, opt.sample_spacing_m)
    samples[0], samples[-1] = scenario.start, scenario.goal
    L = float(np.linalg.norm(np.diff(samples, axis=0), axis=1).sum())
    kmax = _max_curvature(samples)
    R = limits.min_turn_radius_m
    meets = bool(kmax <= (1.0 + opt.curvature_tolerance) / R)
    gcs_info.update(length_m=L, max_curvature_per_m=kmax, meets_curvature=meets,
                    duration_min=float(traj.end_time() - traj.start_time()))
    reason = None
    if opt.gcs_polish == "always":
        reason = "always"
    elif opt.gcs_polish == "auto" and not meets:
        reason = f"curvature {kmax * R:.3g} / R_min"
    elif opt.gcs_polish == "auto" and (v_start is not None or v_end is not None):
        reason = "boundary velocity"
    if reason is not None:
        out, info2, sout = _polish(scenario, samples, limits, opt, v_start, v_end, gcs_info, info, reason)
        if out is not None:
            return out
        info = info2
    info["gcs"] = gcs_info
    hist = [dict(stage="gcs", **{k: gcs_info[k] for k in ("length_m", "max_curvature_per_m", "solve_time_s")})]
    info["history"] = hist
    return OptimizerOutcome("gcs", "converged", f"GCS over {gcs_info['n_boxes']} regions: "
                            f"{gcs_info['solver_result']}", iterations, waypoints, samples_m=samples,
                            curvature_per_m=None, history=hist, info=info)


#: The corridor passes: (widen_m, run scale, seed spacing m). Each pass builds its corridor around the previous
#: pass's GCS curve (the first around the seed) and solves the GCS over it; the last pass's curve is the
#: result. A wide first pass (sloped regions' initial footprints padded by 150 m: lateral room, higher
#: floors) lets the curve leave the seed's ground track for a lower way round a peak, which a chain of regions
#: fitted tightly to the seed cannot (consecutive regions overlap around the seed, so the curve stays within
#: some ten metres of it); the narrower passes then bring the floors down to the terrain along the new track
#: (the last one with runs of 0.7 ``gcs_run_m``: more, smaller regions whose planes follow the terrain more
#: closely). Measured in docs/gcs.md (section 3, "Corridor passes").
CORRIDOR_PASSES = ((150.0, 1.0, 40.0), (50.0, 1.0, 20.0), (None, 0.7, 20.0))
#: the longest side of a corridor region (larger ones only cost certificate queries: regions above a ramp
#: of the terrain grew to 10 km without shortening the curve)
CORRIDOR_MAX_SIDE_M = 1000.0


def _corridor_pass(scenario, seed, limits, opt, widen_m, run_scale, spacing_m=20.0, final=True):
    """One corridor + GCS pass -> (corridor, trajectory or None, result, dict of numbers) or raises ValueError
    (no corridor) / Drake's errors."""
    from acoplan.corridor import corridor

    if not final:
        # an intermediate pass only places the next corridor: quadratic C1 pieces are enough for that
        opt = opt.replace(gcs_order=min(opt.gcs_order, 2), gcs_continuity=1)
    # the regions are certified under the ceiling of the limits, as the final check decides (an outside
    # sweep: a ceiling given in Limits only was left out of the corridor)
    cor = corridor(_with_ceiling(scenario, limits.max_agl_m), seed, run_m=opt.gcs_run_m * run_scale,
                   margin_m=opt.gcs_box_margin_m,
                   shape=opt.gcs_corridor, clearance_m=limits.clearance_m, widen_m=widen_m,
                   max_side_m=CORRIDOR_MAX_SIDE_M, spacing_m=spacing_m)
    n = cor.n_boxes
    hs = [cor.halfspaces(i) for i in range(n)]
    tb = time.perf_counter()
    prob = GcsProblem(scenario, cor.lo, cor.hi, [(i, i + 1) for i in range(n - 1)], 0, n - 1, limits,
                      order=opt.gcs_order, continuity=opt.gcs_continuity, time_weight=opt.gcs_time_weight,
                      halfspaces=None if cor.floor_planes is None else hs)
    build = time.perf_counter() - tb
    traj, result, ts = prob.solve_chain()
    rec = dict(widen_m=widen_m, run_m=opt.gcs_run_m * run_scale, n_boxes=n, corridor_time_s=cor.info["time_s"],
               build_time_s=build, solve_time_s=ts, solver_result=str(result.get_solution_result()))
    return cor, hs, traj, result, rec


def gcs_optimize(scenario, seed, limits: Limits, opt: RefineOptions, v_start=None, v_end=None,
                 passes=None) -> OptimizerOutcome:
    """The GCS backend (see the module docstring): the corridor passes of ``passes`` (default
    :data:`CORRIDOR_PASSES`), each around the previous pass's curve. Failures are statuses, never
    exceptions; a pass that fails is skipped (its seed goes on to the next), and when the last one fails the
    last successful pass's curve is the result."""
    t0 = time.perf_counter()
    ends = np.vstack([scenario.start, scenario.goal])
    passes = CORRIDOR_PASSES if passes is None else tuple(passes)
    info: dict = {}
    recs = []
    best = None  # (corridor, halfspaces, traj, result, rec) of the last successful pass
    cur_seed = seed
    err = None
    for k, ps in enumerate(passes):
        widen, scale = ps[0], ps[1]
        try:
            cor, hs, traj, result, rec = _corridor_pass(scenario, cur_seed, limits, opt, *ps,
                                                        final=k == len(passes) - 1)
        except ValueError as exc:
            recs.append(dict(widen_m=widen, run_m=opt.gcs_run_m * scale, error=str(exc)))
            err = err or ("corridor", exc)
            continue
        except Exception as exc:  # statuses, never exceptions
            recs.append(dict(widen_m=widen, run_m=opt.gcs_run_m * scale, error=repr(exc)))
            err = err or ("raised", exc)
            continue
        recs.append(rec)
        if traj is None:
            err = err or ("solve", result)
            continue
        best = (cor, hs, traj, result, rec)
        if k < len(passes) - 1:
            # the next pass's seed: the curve sampled finely enough for the corridor's 20 m resampling
            cur_seed = _sample_curve(traj, 10.0)
            cur_seed[0], cur_seed[-1] = scenario.start, scenario.goal
            rec["length_m"] = float(np.linalg.norm(np.diff(cur_seed, axis=0), axis=1).sum())
    gcs_info = dict(passes=recs, corridor_time_s=float(sum(r.get("corridor_time_s", 0.0) for r in recs)),
                    solve_time_s=float(sum(r.get("solve_time_s", 0.0) for r in recs)),
                    build_time_s=float(sum(r.get("build_time_s", 0.0) for r in recs)))
    if best is None:
        kind, exc = err
        if kind == "corridor":
            status = "invalid_seed" if "seed path" in str(exc) else "solver_failed"
            return OptimizerOutcome("gcs", status, f"no certified corridor: {exc}", 0, ends,
                                    info={"corridor_error": str(exc), "gcs": gcs_info})
        if kind == "raised":
            return OptimizerOutcome("gcs", "solver_failed", f"GCS raised {type(exc).__name__}: {exc}", 0, ends,
                                    info={"corridor_error": repr(exc), "gcs": gcs_info})
        return OptimizerOutcome("gcs", "solver_failed", f"GCS convex restriction failed: "
                                f"{exc.get_solution_result()}", len(recs), ends, info={"gcs": gcs_info})
    cor, hs, traj, result, rec = best
    n = cor.n_boxes
    gcs_info.update(n_boxes=n, corridor_grid_time_s=cor.info["grid_time_s"], solver_result=rec["solver_result"],
                    solver=str(result.get_solver_id().name()), n_passes=len(recs))
    info["corridor"] = dict(n_boxes=n, shape=opt.gcs_corridor, lo_m=cor.lo.tolist(), hi_m=cor.hi.tolist(),
                            covers=cor.covers.tolist(), A=[h[0].tolist() for h in hs], b_m=[h[1].tolist() for h in hs])
    gcs_info["gcs_time_s"] = time.perf_counter() - t0
    # the waypoints: where the curve enters each piece, and the goal
    wp = np.array([traj.segment(k).value(traj.segment(k).start_time()).ravel() * _KM
                   for k in range(traj.get_number_of_segments())] + [np.asarray(scenario.goal, dtype=float)])
    return _finish_gcs(scenario, traj, limits, opt, v_start, v_end, gcs_info, info, len(recs), wp)


def reference(scenario, limits: Limits | None = None, time_budget_s: float = 30.0, options: RefineOptions | None = None,
              *, cell_m: float = 700.0, levels: int = 2, max_paths: int = 5, refine_corridor: bool = True,
              coarse_order: int = 5, coarse_continuity: int = 2):
    """Seed-free GCS over certified boxes covering the world's free space -> :class:`trajopt.Trajectory`.

    Stage 1: the convex relaxation with rounding (``SolvePath``) over boxes of the whole free space
    (``cell_m`` columns merged at ``levels`` altitudes; Bezier pieces of ``coarse_order`` with
    ``coarse_continuity``: measured, order 3 there rounded to a 1.2x longer route on complex) picks a
    route. Stage 2
    (``refine_corridor``): the corridor GCS of :func:`gcs_optimize` around that route (the coarse
    boxes are large, so their curve climbs more than it needs). The curve is polished by SCP when it
    breaks the curvature limit and finished (time law, independent check) exactly like
    :func:`trajopt.refine`'s output; ``info["gcs"]["coarse"]`` holds stage 1's numbers.
    ``time_budget_s`` bounds the relaxation's solver time (Clarabel's ``time_limit``, per solve);
    the whole call's wall time is ``traj.solve_time_s``.
    """
    from acoplan.corridor import BoxCertifier, box_overlaps, free_space_boxes

    from .refine import _empty, _finish

    t0 = time.perf_counter()
    lim = limits or Limits.from_scenario(scenario)
    opt = (options or RefineOptions()).replace(backend="gcs")
    boxed = _with_ceiling(scenario, lim.max_agl_m)  # (the ceiling of the limits, as in the corridor passes)
    cert = BoxCertifier(boxed, margin_m=opt.gcs_box_margin_m, clearance_m=lim.clearance_m)
    lo, hi, sb, gb = free_space_boxes(boxed, cell_m=cell_m, levels=levels, certifier=cert)
    gcs_info = dict(n_boxes=int(len(lo)), boxes_time_s=time.perf_counter() - t0, seed_free=True)
    if sb is None or gb is None:
        return _empty(scenario, "solver_failed", "seed-free GCS: the start or goal is in no certified box", "gcs", t0,
                      info={"gcs": gcs_info})
    pairs = box_overlaps(lo, hi, min_thickness_m=1.0, min_face_m=10.0)
    edges = pairs + [(j, i) for i, j in pairs]
    gcs_info["n_edges"] = len(edges)
    # the start's box must reach the goal's through the edges, else there is nothing to relax
    seen, todo = {sb}, [sb]
    while todo:
        k = todo.pop()
        for i, j in edges:
            if i == k and j not in seen:
                seen.add(j)
                todo.append(j)
    if gb not in seen:
        return _empty(scenario, "solver_failed", f"seed-free GCS: the {len(lo)} certified boxes of the free-space "
                      f"cover ({cell_m:g} m columns) do not connect the start to the goal", "gcs", t0,
                      info={"gcs": gcs_info})
    try:
        prob = GcsProblem(scenario, lo, hi, edges, sb, gb, lim, order=coarse_order, continuity=coarse_continuity,
                          time_weight=opt.gcs_time_weight)
        remaining = max(time_budget_s - (time.perf_counter() - t0), 1.0)
        traj, result, ts = prob.solve_graph(remaining, max_paths)
    except Exception as exc:
        return _empty(scenario, "solver_failed", f"seed-free GCS raised {type(exc).__name__}: {exc}", "gcs", t0,
                      info={"gcs": gcs_info})
    gcs_info.update(solve_time_s=ts, solver_result=str(result.get_solution_result()),
                    solver=str(result.get_solver_id().name()))
    if traj is None:
        return _empty(scenario, "solver_failed", f"seed-free GCS failed: {result.get_solution_result()}", "gcs", t0,
                      info={"gcs": gcs_info})
    wp = np.array([traj.segment(k).value(traj.segment(k).start_time()).ravel() * _KM
                   for k in range(traj.get_number_of_segments())] + [np.asarray(scenario.goal, dtype=float)])
    gcs_info["gcs_time_s"] = time.perf_counter() - t0
    coarse = _sample_curve(traj, opt.sample_spacing_m)
    coarse[0], coarse[-1] = scenario.start, scenario.goal
    gcs_info["coarse_length_m"] = float(np.linalg.norm(np.diff(coarse, axis=0), axis=1).sum())
    out = None
    if refine_corridor:
        # stage 2: the corridor GCS around the coarse curve (its own seed: still seed-free)
        out = gcs_optimize(scenario, coarse, lim, opt)
        if out.samples_m is not None:
            g2 = out.info.get("gcs", {})
            out.info["gcs"] = dict(g2, seed_free=True, coarse=gcs_info, n_boxes=g2.get("n_boxes"),
                                   total_optimize_time_s=time.perf_counter() - t0)
            out.info["reference"] = True
            out.message = f"seed-free GCS ({gcs_info['n_boxes']} boxes) then {out.message}"
        else:
            gcs_info["corridor_stage_failed"] = out.message
            out = None
    if out is None:
        out = _finish_gcs(scenario, traj, lim, opt, None, None, gcs_info, {"reference": True}, 1, wp)
        out.info["gcs"]["total_optimize_time_s"] = time.perf_counter() - t0
    return finish_with_polish(scenario, lim, opt, out, None, None, t0)
