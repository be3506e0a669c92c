"""trajopt: Drake-based refinement of a seed path into a flyable trajectory.

::

    from trajopt import refine, Limits, RefineOptions, straight_line_seed
    traj = refine(scenario, seed_path, limits=Limits.from_scenario(scenario), options=None,
                  start_velocity_mps=None, end_velocity_mps=None)   # None: at rest
    traj(t), traj(t, 1), traj(t, 2)      # the flown (certified) curve: position, velocity, acceleration
    traj.speed_mps(t), traj.heading_rad(t), traj.flight_path_angle_rad(t), traj.to_drake()
    traj.times_s, traj.positions_m, traj.velocities_mps, traj.accelerations_mps2   (the checked samples)
    traj.status (a TrajectoryStatus, == "success"), traj.message, traj.feasible, traj.iterations, traj.solve_time_s
    traj.metrics.length_m, traj.metrics.max_curvature_per_m, ...   (also traj.metrics["length_m"])
    traj.sample(t)                       # the sample polyline, linear in time

Two backends (``RefineOptions.backend``):

* ``"scp"`` (default, :mod:`trajopt.scp`): sequential convex programming on the
  waypoints of a C2 cubic spline, each QP solved with OSQP through
  ``pydrake.solvers``; clearance and curvature linearised, trust region with
  merit-based accept/reject. Then a TOPP-style speed profile
  (:mod:`trajopt.timing`).
* ``"kto"`` (:mod:`trajopt.kto`): ``pydrake.planning.KinematicTrajectoryOptimization``
  (a B-spline in time) solved with SNOPT or IPOPT.

Both return an :class:`OptimizerOutcome`; :func:`refine` alone finishes it
(time law, the independent check of :mod:`trajopt.check`, which alone
decides ``feasible``, and the :class:`Trajectory`). This package imports
acoplan; acoplan never imports it.
"""

from .check import TrajectoryCheck, check_trajectory
from .limits import Limits, RefineOptions
from .refine import refine, straight_line_seed
from .result import OptimizerOutcome, Trajectory, TrajectoryMetrics, TrajectoryStatus
from .timing import time_parametrize
from .view import scene_html, write_scene_html

__all__ = [
    "refine",
    "Limits",
    "RefineOptions",
    "Trajectory",
    "TrajectoryStatus",
    "TrajectoryMetrics",
    "OptimizerOutcome",
    "TrajectoryCheck",
    "check_trajectory",
    "straight_line_seed",
    "time_parametrize",
    "scene_html",
    "write_scene_html",
]


def __getattr__(name: str):
    """The submodules as attributes on first use: ``trajopt.gcs.reference(...)`` after a plain
    ``import trajopt`` (the package does not import them all at its own import)."""
    import importlib

    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'trajopt' has no attribute {name!r}")


_SUBMODULES = ("bench", "check", "distance", "gcs", "kto", "limits", "mission", "result", "scp", "spline", "timing",
               "view")
