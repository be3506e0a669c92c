"""``refine``: seed path -> optimised, time-parametrised, independently checked trajectory."""

from __future__ import annotations

import time

import numpy as np

from .check import check_trajectory
from .limits import Limits, RefineOptions
from .result import Trajectory, TrajectoryMetrics
from .spline import dense_samples
from .timing import time_parametrize

__all__ = ["refine", "straight_line_seed", "finish_trajectory"]


def straight_line_seed(scenario, n: int = 2) -> np.ndarray:
    """``n`` evenly spaced points on the segment start -> goal (it may run through the terrain)."""
    if n < 2:
        raise ValueError("n must be >= 2")
    u = np.linspace(0.0, 1.0, int(n))[:, None]
    p = scenario.start + u * (scenario.goal - scenario.start)
    p[0], p[-1] = scenario.start, scenario.goal
    return p


def _empty(scenario, status, message, backend, t0, waypoints=None, info=None) -> Trajectory:
    p = np.vstack([scenario.start, scenario.goal])
    nan = float("nan")
    return Trajectory(times_s=np.array([0.0, nan]), positions_m=p, velocities_mps=np.zeros((2, 3)),
                      accelerations_mps2=np.zeros((2, 3)), status=status, message=message, feasible=False,
                      iterations=0, solve_time_s=time.perf_counter() - t0,
                      metrics=TrajectoryMetrics(float(np.linalg.norm(p[1] - p[0])), nan, nan, nan, nan, nan),
                      waypoints_m=p if waypoints is None else waypoints, backend=backend, check=None,
                      info=info or {})


def finish_trajectory(scenario, limits: Limits, opt: RefineOptions, samples, kappa, waypoints, backend,
                      opt_status, opt_message, iterations, t0, info, times=None) -> Trajectory:
    """Time-parametrise dense samples (unless ``times`` are given), check them and build the Trajectory."""
    samples = np.asarray(samples, dtype=float).copy()
    samples[0], samples[-1] = scenario.start, scenario.goal
    if times is None:
        tt = time.perf_counter()
        try:
            t, v, vel, acc = time_parametrize(samples, kappa, v_max=limits.v_max_mps, a_max=limits.a_max_mps2,
                                              safety=opt.timing_safety)
        except ValueError as exc:
            return _empty(scenario, "solver_failed", f"time parametrisation failed: {exc}", backend, t0,
                          waypoints, info)
        info["timing_time_s"] = time.perf_counter() - tt
    else:
        t = np.asarray(times, dtype=float)
        vel = np.gradient(samples, t, axis=0, edge_order=2)
        vel[0] = vel[-1] = 0.0
        acc = np.gradient(vel, t, axis=0, edge_order=2)
    tc = time.perf_counter()
    chk = check_trajectory(scenario, t, samples, limits, tol=opt.check_tolerance,
                           curvature_tol=opt.curvature_tolerance, max_spacing_m=max(opt.sample_spacing_m, 10.0))
    info["check_time_s"] = time.perf_counter() - tc
    info["optimizer_status"] = opt_status
    info["optimizer_message"] = opt_message
    if chk.feasible:
        status = "success"
        message = chk.message + f" ({opt_message})"
    else:
        status = chk.status
        if opt_status == "solver_failed":
            status = "solver_failed"
        elif opt_status == "max_iterations":
            status = "max_iterations"
        message = f"{opt_message}; final check failed: {chk.message}"
    return Trajectory(times_s=t, positions_m=samples, velocities_mps=vel, accelerations_mps2=acc, status=status,
                      message=message, feasible=bool(chk.feasible), iterations=int(iterations),
                      solve_time_s=time.perf_counter() - t0, metrics=chk.metrics,
                      waypoints_m=np.asarray(waypoints, dtype=float), backend=backend, check=chk, info=info)


def refine(scenario, seed_path, limits: Limits | None = None, options: RefineOptions | None = None) -> Trajectory:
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

    Returns
    -------
    Trajectory
        ``feasible`` is decided by :func:`trajopt.check.check_trajectory` on
        the dense samples, never by the optimiser. Failures (including solver
        failures and bad seeds) are statuses with messages, not exceptions.
    """
    t0 = time.perf_counter()
    lim = limits or Limits.from_scenario(scenario)
    opt = options or RefineOptions()
    try:
        seed = np.asarray(seed_path, dtype=float)
        if seed.ndim != 2 or seed.shape[1] != 3 or len(seed) < 1 or not np.isfinite(seed).all():
            raise ValueError(f"seed path must be a finite (N, 3) array, got shape {seed.shape}")
    except (TypeError, ValueError) as exc:
        return _empty(scenario, "invalid_seed", str(exc), opt.backend, t0)
    if opt.backend == "kto":
        from .kto import kto_optimize

        return kto_optimize(scenario, seed, lim, opt, t0)
    from .scp import scp_optimize

    try:
        out = scp_optimize(scenario, seed, lim, opt)
    except ValueError as exc:
        return _empty(scenario, "invalid_seed", str(exc), "scp", t0)
    info = dict(out.info)
    info["history"] = out.history
    ts = time.perf_counter()
    samples, kappa = dense_samples(out.waypoints_m, opt.sample_spacing_m)
    info["sampling_time_s"] = time.perf_counter() - ts
    return finish_trajectory(scenario, lim, opt, samples, kappa, out.waypoints_m, "scp",
                             out.status, out.message, out.iterations, t0, info)
