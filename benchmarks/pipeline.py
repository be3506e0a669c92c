"""The one pipeline: plan -> spline -> refine, as stage functions that return typed records.

``benchmarks.run`` and ``benchmarks.regress`` both call these, so a path's
metrics and verdicts are computed by one piece of code. The verdicts are
decided here, by the independent checks, never taken from the stage's own
claim (which is recorded beside them):

* ``collision_free``: :func:`benchmarks.common.independent_check`, the
  certified :func:`acoplan.check_path` plus a dense vertical-gap test against
  the terrain, on every point of the path (all samples of a curve), and the
  path must run from the scenario's start to its goal;
* refined trajectories, ``within_limits``: :func:`trajopt.check_trajectory`
  re-run on the trajectory's samples and velocities (speed, acceleration and
  curvature of the flown curve, the world box, the endpoints);
  ``feasible`` = collision-free and within limits.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .common import finite_or_none, independent_check, uniform_resample

__all__ = ["StageRecord", "plan_stage", "spline_stage", "refine_stage", "judge_trajectory", "straight_seed",
           "SPLINE_OPTIONS"]

#: the paper's spline: chord-length parameter, not-a-knot ends, samples every <= 5 m
SPLINE_OPTIONS = {"parametrization": "chord", "bc_type": "not-a-knot", "spacing_m": 5.0}


@dataclass
class StageRecord:
    """What one stage produced, with the independent verdicts (JSON-able through :meth:`fields`)."""

    stage: str
    status: str | None = None
    message: str = ""
    path_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    length_m: float | None = None
    reported_length_m: float | None = None
    iterations: int | None = None
    time_s: float | None = None
    graph_time_s: float | None = None
    # verdicts of the independent checks, and the stage's own claims
    collision_free: bool = False
    certified_free: bool | None = None
    gap_ok: bool | None = None
    inside_world: bool | None = None
    claimed_free: bool | None = None
    min_clearance_m: float | None = None
    min_vertical_gap_m: float | None = None
    max_vertical_gap_m: float | None = None  # the largest height above ground (dense samples)
    check_message: str = ""
    # geometry
    smoothness: float | None = None
    turning_points: int | None = None
    max_curvature_per_m: float | None = None
    curvature_source: str | None = None
    # trajectories
    duration_s: float | None = None
    max_speed_mps: float | None = None
    max_accel_mps2: float | None = None
    within_limits: bool | None = None
    feasible: bool | None = None
    claimed_feasible: bool | None = None
    times_s: np.ndarray | None = None
    velocities_mps: np.ndarray | None = None
    accelerations_mps2: np.ndarray | None = None
    history: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def fields(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def _judge(rec: StageRecord, sc, path: np.ndarray) -> None:
    """The independent collision verdict of a path (every point of it)."""
    rec.__dict__.update(independent_check(sc, path))
    if len(path) and not (np.allclose(path[0], sc.start) and np.allclose(path[-1], sc.goal)):
        rec.collision_free = False
        rec.check_message = "path does not run from the scenario's start to its goal"


def _geometry(rec: StageRecord, sc, path: np.ndarray, curve: bool) -> None:
    """Length, OMPL smoothness, turning points and (for polylines) vertex curvature."""
    from acoplan import metrics

    if curve:
        # A C2 curve has no corners: "turning points" are not defined for it. OMPL's smoothness of
        # dense samples grows with the sample count, so it is taken on the curve resampled at the
        # grid's cell size (the spacing of the raw paths' nodes), comparable with the polylines.
        rec.length_m = metrics.path_length(path)
        rec.smoothness = metrics.smoothness(uniform_resample(path, float(np.min(sc.cell))))
        rec.turning_points = None
        return
    gm = metrics.geometry_metrics(path)
    rec.length_m, rec.smoothness, rec.turning_points = gm.length_m, gm.smoothness, gm.turning_points
    rec.max_curvature_per_m, rec.curvature_source = gm.max_curvature_per_m, "polyline vertices (Menger)"


def plan_stage(problem, planner: str, seed: int | None, options: dict | None = None) -> StageRecord:
    """Run a planner (``acoplan.plan``) and judge its path."""
    import acoplan

    res = acoplan.plan(problem, planner, seed=seed, **(options or {}))
    sc = problem.scenario if hasattr(problem, "scenario") else problem
    path = np.asarray(res.path, dtype=float).reshape(-1, 3)
    rec = StageRecord("raw", status=str(res.status), message=res.message,
                      reported_length_m=finite_or_none(res.length_m), iterations=res.iterations,
                      time_s=res.time_s, graph_time_s=res.graph_time_s, history=[dict(h) for h in res.history],
                      info={k: v for k, v in dict(res.info).items() if k != "config_fields"})
    if len(path) and not np.isfinite(path).all():
        # not a path: a failed run of the planner (it was a harness error, left out of the statistics, so a
        # planner returning NaN "successes" scored 100 %; an outside sweep)
        rec.claimed_free = res.status == "success"
        rec.collision_free = False
        n_bad = int((~np.isfinite(path)).any(axis=1).sum())
        rec.check_message = f"the planner's path has non-finite coordinates ({n_bad} of its {len(path)} points): not a path"
        return rec
    if len(path):
        rec.path_m = path
        rec.claimed_free = res.status == "success"
        _judge(rec, sc, path)
        _geometry(rec, sc, path, curve=False)
        rep = rec.reported_length_m
        if rep is not None and abs(rep - rec.length_m) > 1e-6 * max(1.0, rep):
            rec.message += f" [reported length {rep:.3f} m differs from the path's {rec.length_m:.3f} m]"
    return rec


def spline_stage(sc, raw_path, options: dict | None = None) -> StageRecord:
    """The paper's cubic spline through a raw path (``acoplan.smoothing.spline_path``), judged."""
    from acoplan.smoothing import spline_path

    src = np.asarray(raw_path, dtype=float).reshape(-1, 3)
    if len(src) < 2:
        return StageRecord("spline", status="no-input", message="no raw path to smooth")
    t = time.perf_counter()
    sp = spline_path(src, scenario=sc, **(options or SPLINE_OPTIONS))
    dt = time.perf_counter() - t
    samples = np.asarray(sp.samples_m, dtype=float)
    rec = StageRecord("spline", status="success", message=sp.message, time_s=dt, path_m=samples,
                      claimed_free=sp.collision_free, max_curvature_per_m=float(sp.max_curvature_per_m),
                      curvature_source="spline (analytic, at the samples)", reported_length_m=float(sp.length_m),
                      info={"samples": int(len(samples)), "nodes": int(len(sp.nodes_m))})
    _judge(rec, sc, samples)
    _geometry(rec, sc, samples, curve=True)
    return rec


def straight_seed(sc) -> np.ndarray:
    import trajopt

    return np.asarray(trajopt.straight_line_seed(sc), dtype=float).reshape(-1, 3)


def refine_stage(sc, seed_path, limits=None, options=None, **refine_kw):
    """The Drake refinement of a seed path (``trajopt.refine``), judged. Returns (record, trajectory)."""
    import trajopt

    seed_path = np.asarray(seed_path, dtype=float).reshape(-1, 3)
    if len(seed_path) < 2:
        return StageRecord("refined", status="no-input", message="no seed path to refine", feasible=False), None
    limits = limits or trajopt.Limits.from_scenario(sc)
    options = options or trajopt.RefineOptions()
    traj = trajopt.refine(sc, seed_path, limits=limits, options=options, **refine_kw)
    return judge_trajectory(sc, traj, limits, options, len(seed_path), **refine_kw), traj


def judge_trajectory(sc, traj, limits, options, seed_points: int, **refine_kw) -> StageRecord:
    """The record of a refined trajectory (``trajopt.refine``'s or ``trajopt.gcs.reference``'s), judged."""
    import trajopt

    m = traj.metrics
    rec = StageRecord("refined", status=str(traj.status), message=str(traj.message), iterations=traj.iterations,
                      time_s=float(traj.solve_time_s), claimed_feasible=bool(traj.feasible),
                      reported_length_m=finite_or_none(m.length_m),
                      info={"trajopt_metrics": m.to_dict(), "seed_points": int(seed_points)})
    if traj.backend == "gcs":
        g = dict(traj.info.get("gcs") or {})
        rec.info["gcs"] = {k: g.get(k) for k in ("n_boxes", "length_m", "meets_curvature", "solve_time_s",
                                                 "gcs_time_s", "seed_free") if k in g}
        if "polish" in g:
            rec.info["gcs"]["polish"] = {k: g["polish"].get(k) for k in ("reason", "status", "iterations", "time_s")}
    pos = np.asarray(traj.positions_m, dtype=float).reshape(-1, 3)
    times = np.asarray(traj.times_s, dtype=float).reshape(-1)
    if not (len(pos) >= 2 and np.isfinite(pos).all() and np.isfinite(times).all()):
        rec.feasible = False
        return rec
    vel = np.asarray(traj.velocities_mps, dtype=float).reshape(-1, 3)
    acc = np.asarray(traj.accelerations_mps2, dtype=float).reshape(-1, 3)
    rec.path_m, rec.times_s, rec.velocities_mps, rec.accelerations_mps2 = pos, times, vel, acc
    rec.duration_s = float(times[-1])
    _judge(rec, sc, pos)
    _geometry(rec, sc, pos, curve=True)
    # the limits: trajopt's final check re-run on the samples and velocities alone
    chk = trajopt.check_trajectory(sc, times, pos, limits, tol=options.check_tolerance,
                                   curvature_tol=options.curvature_tolerance,
                                   max_spacing_m=max(options.sample_spacing_m, 10.0), velocities_mps=vel,
                                   v_start=refine_kw.get("start_velocity_mps"),
                                   v_end=refine_kw.get("end_velocity_mps"))
    kinds = {s for s, _ in chk.failures}
    rec.within_limits = not (kinds & {"infeasible_speed", "infeasible_acceleration", "infeasible_curvature",
                                      "infeasible_world", "infeasible_ceiling", "infeasible_climb",
                                      "infeasible_sink", "solver_failed"})
    cm = chk.metrics
    rec.max_curvature_per_m = finite_or_none(cm.max_curvature_per_m)
    rec.curvature_source = "trajectory samples (Menger), as trajopt's check"
    # of the flown curve (speed: a rigorous upper bound; acceleration: exact), else of the samples
    rec.max_speed_mps = finite_or_none(getattr(cm, "curve_max_speed_mps", None)) or finite_or_none(cm.max_speed_mps)
    rec.max_accel_mps2 = (finite_or_none(getattr(cm, "curve_max_accel_mps2", None))
                          or finite_or_none(cm.max_accel_mps2))
    rec.feasible = bool(rec.collision_free and rec.within_limits and chk.feasible)
    if chk.failures:
        rec.check_message = (rec.check_message + "; " if rec.check_message else "") + chk.message
    return rec
