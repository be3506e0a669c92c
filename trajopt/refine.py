"""``refine``: seed path -> optimised, time-parametrised, independently checked trajectory.

The backends (:func:`trajopt.scp.scp_optimize`, :func:`trajopt.kto.kto_optimize`)
return an :class:`~trajopt.result.OptimizerOutcome` (waypoints, the
optimiser's status, dense samples of the optimised curve and, for KTO, its
own time law); :func:`refine` alone times the samples, runs the independent
check and builds the :class:`~trajopt.result.Trajectory`.
"""

from __future__ import annotations

import time

import numpy as np

from .check import check_trajectory
from .limits import Limits, RefineOptions
from .result import OptimizerOutcome, Trajectory, TrajectoryMetrics, TrajectoryStatus
from .timing import time_parametrize

__all__ = ["refine", "straight_line_seed"]


def straight_line_seed(scenario, n: int = 2) -> np.ndarray:
    """``n`` evenly spaced points on the segment start -> goal (it may run through the terrain)."""
    if n < 2:
        raise ValueError("n must be >= 2")
    u = np.linspace(0.0, 1.0, int(n))[:, None]
    p = scenario.start + u * (scenario.goal - scenario.start)
    p[0], p[-1] = scenario.start, scenario.goal
    return p


def _empty(scenario, status, message, backend, t0, waypoints=None, info=None, iterations=0) -> Trajectory:
    p = np.vstack([scenario.start, scenario.goal])
    nan = float("nan")
    return Trajectory(times_s=np.array([0.0, nan]), positions_m=p, velocities_mps=np.zeros((2, 3)),
                      accelerations_mps2=np.zeros((2, 3)), status=status, message=message, feasible=False,
                      iterations=int(iterations), solve_time_s=time.perf_counter() - t0,
                      metrics=TrajectoryMetrics(float(np.linalg.norm(p[1] - p[0])), nan, nan, nan, nan, nan),
                      waypoints_m=p if waypoints is None else np.asarray(waypoints, dtype=float), backend=backend,
                      check=None, info=info or {})


def _boundary_velocity(v, name: str, v_max: float):
    """(velocity or None for rest, error message or None)."""
    if v is None:
        return None, None
    try:
        a = np.asarray(v)
        if a.dtype == object or a.dtype.kind not in "iuf":
            raise TypeError
        a = a.astype(float)
    except (TypeError, ValueError):
        return None, f"{name} must be a 3-vector of numbers in m/s (world frame), got {v!r}"
    if a.shape != (3,):
        return None, f"{name} must be a 3-vector (vx, vy, vz) in m/s, got shape {a.shape}"
    if not np.isfinite(a).all():
        return None, f"{name} must be finite, got {a.tolist()}"
    speed = float(np.linalg.norm(a))
    if speed > v_max:
        return None, f"{name} {a.tolist()} has speed {speed:.6g} m/s > v_max_mps = {v_max:g} m/s"
    if speed == 0.0:
        return None, None  # at rest: the default formulation, bit for bit
    return a, None


def refine(scenario, seed_path, limits: Limits | None = None, options: RefineOptions | None = None, *,
           start_velocity_mps=None, end_velocity_mps=None) -> Trajectory:
    """Refine a seed path into a smooth, time-parametrised trajectory.

    Parameters
    ----------
    scenario : acoplan.Scenario
    seed_path : (N, 3) array_like
        Any path from start to goal (A*, an ACO variant, a spline's samples,
        :func:`straight_line_seed`, ...). Missing endpoints are added; it may
        run through the terrain.
    limits : Limits, optional
        Defaults to :meth:`Limits.from_scenario`.
    options : RefineOptions, optional
    start_velocity_mps, end_velocity_mps : 3-vectors (m/s, world frame), optional
        The vehicle's velocity at the start (e.g. a replan in flight) and at
        the goal. Default None: at rest (a zero vector is the same), results
        identical to a call without them. The flown curve leaves the start
        tangent to ``start_velocity_mps`` (and reaches the goal tangent to
        ``end_velocity_mps``) with exactly that velocity
        (``traj(0, 1) == start_velocity_mps``); the speed profile starts (ends)
        at its magnitude. Each must be a finite 3-vector with
        ``|v| <= limits.v_max_mps``, else status "invalid_velocity" with a
        message naming it. A boundary speed the path cannot reach or shed
        within a_max shows up as "infeasible_acceleration" near that end.

    Returns
    -------
    Trajectory
        ``feasible`` is decided by :func:`trajopt.check.check_trajectory` on
        the samples and on the flown curve through them, never by the
        optimiser. Failures (including solver failures, bad seeds, bad
        limits / options objects and bad boundary velocities) are statuses
        with messages, not exceptions; a ``scenario`` that is no Scenario is a TypeError.
    """
    t0 = time.perf_counter()
    from acoplan import Scenario
    from acoplan.metrics import seed_problem

    if not isinstance(scenario, Scenario):  # (nothing to report a status against)
        raise TypeError(f"scenario must be an acoplan.Scenario (Scenario.load(name or path)), got "
                        f"{type(scenario).__name__}")
    backend = getattr(options, "backend", "scp") if isinstance(options, RefineOptions) else "scp"
    if limits is not None and not isinstance(limits, Limits):
        return _empty(scenario, TrajectoryStatus.INVALID_LIMITS,
                      f"limits must be a trajopt.Limits, got {type(limits).__name__}", backend, t0)
    if options is not None and not isinstance(options, RefineOptions):
        return _empty(scenario, TrajectoryStatus.INVALID_OPTIONS,
                      f"options must be a trajopt.RefineOptions, got {type(options).__name__}", backend, t0)
    lim = limits or Limits.from_scenario(scenario)
    opt = options or RefineOptions()
    try:
        seed = np.asarray(seed_path, dtype=float)
        problem = seed_problem(seed)
        if problem:
            raise ValueError(problem)
    except (TypeError, ValueError) as exc:
        return _empty(scenario, TrajectoryStatus.INVALID_SEED, str(exc), opt.backend, t0)
    vs, err_s = _boundary_velocity(start_velocity_mps, "start_velocity_mps", lim.v_max_mps)
    ve, err_e = _boundary_velocity(end_velocity_mps, "end_velocity_mps", lim.v_max_mps)
    if err_s or err_e:
        return _empty(scenario, TrajectoryStatus.INVALID_VELOCITY, "; ".join(e for e in (err_s, err_e) if e),
                      opt.backend, t0)
    if opt.backend == "kto":
        from .kto import kto_optimize

        out = kto_optimize(scenario, seed, lim, opt, vs, ve)
    elif opt.backend == "gcs":
        from .gcs import finish_with_polish, gcs_optimize

        return finish_with_polish(scenario, lim, opt, gcs_optimize(scenario, seed, lim, opt, vs, ve), vs, ve, t0)
    else:
        from .scp import scp_optimize

        out = scp_optimize(scenario, seed, lim, opt, vs, ve)
    return _finish(scenario, lim, opt, out, vs, ve, t0)


def _finish(scenario, limits: Limits, opt: RefineOptions, out: OptimizerOutcome, vs, ve, t0) -> Trajectory:
    """The one code path after either optimiser: time law, independent check, Trajectory."""
    info = dict(out.info)
    if out.backend == "scp":
        info["history"] = out.history
    if vs is not None or ve is not None:
        info["start_velocity_mps"] = None if vs is None else vs.tolist()
        info["end_velocity_mps"] = None if ve is None else ve.tolist()
    if out.samples_m is None:
        status = out.status if out.status in ("invalid_seed", "solver_failed", "max_iterations") else "solver_failed"
        return _empty(scenario, status, out.message, out.backend, t0, out.waypoints_m, info, out.iterations)
    samples = np.asarray(out.samples_m, dtype=float).copy()
    samples[0], samples[-1] = scenario.start, scenario.goal
    if out.times_s is None:
        tt = time.perf_counter()
        tinfo: dict = {}
        try:
            t, _v, vel, acc = time_parametrize(samples, out.curvature_per_m, v_max=limits.v_max_mps,
                                               a_max=limits.a_max_mps2, safety=opt.timing_safety,
                                               v_start=vs, v_end=ve, info=tinfo, max_climb=limits.max_climb_mps,
                                               max_sink=limits.max_sink_mps)
        except ValueError as exc:
            return _empty(scenario, TrajectoryStatus.SOLVER_FAILED, f"time parametrisation failed: {exc}",
                          out.backend, t0, out.waypoints_m, info, out.iterations)
        info["timing_time_s"] = time.perf_counter() - tt
        if vs is not None or ve is not None:
            info.update(tinfo)
    else:
        t = np.asarray(out.times_s, dtype=float)
        vel = np.asarray(out.velocities_mps, dtype=float).copy()
        acc = np.asarray(out.accelerations_mps2, dtype=float).copy()
        # the boundary state exactly (the NLP meets it to its tolerance)
        vel[0] = np.zeros(3) if vs is None else vs
        vel[-1] = np.zeros(3) if ve is None else ve
    tc = time.perf_counter()
    chk = check_trajectory(scenario, t, samples, limits, tol=opt.check_tolerance,
                           curvature_tol=opt.curvature_tolerance, max_spacing_m=max(opt.sample_spacing_m, 10.0),
                           velocities_mps=vel, v_start=vs, v_end=ve)
    info["check_time_s"] = time.perf_counter() - tc
    info["optimizer_status"] = out.status
    info["optimizer_message"] = out.message
    opt_message = out.message
    if chk.feasible:
        status = TrajectoryStatus.SUCCESS
        message = chk.message + f" ({opt_message})"
    else:
        status = chk.status
        if out.status == "solver_failed":
            status = TrajectoryStatus.SOLVER_FAILED
        elif out.status == "max_iterations":
            status = TrajectoryStatus.MAX_ITERATIONS
        message = f"{opt_message}; final check failed: {chk.message}"
        hints = [f"the path is too short or turns too soon to {what} {name} speed {np.linalg.norm(v):.2f} m/s "
                 "within a_max" for key, what, name, v in
                 (("start_speed_attainable", "shed", "the start", vs), ("end_speed_attainable", "reach", "the end", ve))
                 if info.get(key) is False]
        if hints:
            message += " (" + "; ".join(hints) + ")"
    return Trajectory(times_s=t, positions_m=samples, velocities_mps=vel, accelerations_mps2=acc, status=status,
                      message=message, feasible=bool(chk.feasible), iterations=int(out.iterations),
                      solve_time_s=time.perf_counter() - t0, metrics=chk.metrics,
                      waypoints_m=np.asarray(out.waypoints_m, dtype=float), backend=out.backend, check=chk, info=info)
