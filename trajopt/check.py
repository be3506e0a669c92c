"""The independent final check: it decides ``feasible``, not the optimiser.

Everything is recomputed from the sampled ``(times_s, positions_m)`` alone:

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
  interior sample, and at the two ends the change from rest to the first
  (last) segment velocity over half that segment's duration,
  <= (1 + tol) a_max;
* endpoints equal to the scenario's start and goal (to 1e-9 m), times
  strictly increasing, sample spacing <= max_spacing_m.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from acoplan.collision import PathCheck, check_path
from acoplan.metrics import discrete_curvature

from .limits import Limits
from .result import TrajectoryMetrics

__all__ = ["TrajectoryCheck", "check_trajectory", "finite_difference_kinematics"]


@dataclass(frozen=True)
class TrajectoryCheck:
    """Outcome of :func:`check_trajectory`.

    ``failures`` lists ``(status, message)`` in priority order (clearance,
    curvature, speed, acceleration, world, endpoints, sampling); ``status``
    is the first one's, or "success".
    """

    feasible: bool
    status: str
    message: str
    failures: tuple
    path: PathCheck
    metrics: TrajectoryMetrics
    worst: dict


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


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.1f}" for v in p) + ")"


def check_trajectory(scenario, times_s, positions_m, limits: Limits | None = None, tol: float = 0.01,
                     curvature_tol: float = 0.002, max_spacing_m: float = 10.0) -> TrajectoryCheck:
    """Check a sampled trajectory against terrain, world box and vehicle limits (see module docstring)."""
    lim = limits or Limits.from_scenario(scenario)
    t = np.asarray(times_s, dtype=float)
    p = np.asarray(positions_m, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2 or len(t) != len(p):
        raise ValueError(f"need (K, 3) positions and (K,) times with K >= 2, got {p.shape} and {t.shape}")
    failures = []
    worst: dict = {}
    if not (np.isfinite(p).all() and np.isfinite(t).all()):
        m = TrajectoryMetrics(float("nan"), float("nan"), float("nan"), float("nan"), float("nan"), float("nan"))
        return TrajectoryCheck(False, "solver_failed", "trajectory contains non-finite values",
                               (("solver_failed", "trajectory contains non-finite values"),), None, m, {})
    sc_lim = scenario
    if abs(lim.clearance_m - scenario.clearance_m) > 1e-12:
        sc_lim = dataclasses.replace(scenario, clearance_m=lim.clearance_m)  # no re-validation
    pc = check_path(sc_lim, p)
    seg_len = np.linalg.norm(np.diff(p, axis=0), axis=1)
    length = float(seg_len.sum())
    # clearance
    if not pc.collision_free and pc.inside_world:
        failures.append(("infeasible_clearance", "clearance: " + pc.message))
    elif pc.min_clearance_m < lim.clearance_m:
        failures.append(("infeasible_clearance",
                         f"clearance: {pc.min_clearance_m:.2f} m < {lim.clearance_m} m at {_fmt(pc.worst_point_m)}"))
    worst["clearance"] = (pc.min_clearance_m, pc.worst_point_m)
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
    # time, speed, acceleration
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmin(dt))
        failures.append(("solver_failed", f"times not strictly increasing at sample {k} (t = {t[k]:.3f} s)"))
        vmax = amax = float("nan")
    else:
        speed, acc = finite_difference_kinematics(t, p)
        k = int(np.argmax(speed))
        vmax = float(speed[k])
        worst["speed"] = (vmax, tuple(0.5 * (p[k] + p[k + 1])))
        if vmax > lim.v_max_mps * (1.0 + tol):
            failures.append(("infeasible_speed", f"speed: {vmax:.2f} m/s > {lim.v_max_mps} m/s at "
                                                 f"{_fmt(0.5 * (p[k] + p[k + 1]))}, t = {t[k]:.1f} s"))
        k = int(np.argmax(acc))
        amax = float(acc[k])
        worst["acceleration"] = (amax, tuple(p[k]))
        if amax > lim.a_max_mps2 * (1.0 + tol):
            failures.append(("infeasible_acceleration", f"acceleration: {amax:.3f} m/s^2 > {lim.a_max_mps2} m/s^2 "
                                                        f"at {_fmt(p[k])}, t = {t[k]:.1f} s"))
    if not pc.inside_world:
        size = scenario.size
        out = np.maximum(-p, p - size).max(axis=1)
        k = int(np.argmax(out))
        failures.append(("infeasible_world", f"world box: sample {_fmt(p[k])} is {out[k]:.2f} m outside "
                                             f"[0, {size.tolist()}]"))
    for name, q, ref in (("start", p[0], scenario.start), ("goal", p[-1], scenario.goal)):
        err = float(np.linalg.norm(q - ref))
        if err > 1e-9:
            failures.append(("solver_failed", f"{name}: trajectory ends at {_fmt(q)}, {err:.3g} m from the "
                                              f"{name} {_fmt(ref)}"))
    if seg_len.size and seg_len.max() > max_spacing_m * (1 + 1e-9):
        k = int(np.argmax(seg_len))
        failures.append(("solver_failed", f"samples {seg_len[k]:.2f} m apart at {_fmt(p[k])} "
                                          f"(more than {max_spacing_m} m)"))
    metrics = TrajectoryMetrics(length_m=length, duration_s=float(t[-1] - t[0]), max_curvature_per_m=kmax,
                                max_speed_mps=vmax, max_accel_mps2=amax, min_clearance_m=pc.min_clearance_m)
    if failures:
        status = failures[0][0]
        message = "; ".join(m for _, m in failures)
        return TrajectoryCheck(False, status, message, tuple(failures), pc, metrics, worst)
    msg = (f"feasible: length {length:.0f} m, duration {metrics.duration_s:.1f} s, min clearance "
           f"{pc.min_clearance_m:.1f} m, max curvature {kmax:.5f} 1/m, max speed {vmax:.2f} m/s, "
           f"max accel {amax:.2f} m/s^2")
    return TrajectoryCheck(True, "success", msg, (), pc, metrics, worst)
