"""The refined trajectory."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["Trajectory", "TrajectoryMetrics"]


@dataclass(frozen=True)
class TrajectoryMetrics:
    """Measured on the dense samples (by :func:`trajopt.check.check_trajectory`).

    ``max_speed_mps`` and ``max_accel_mps2`` are finite differences of the
    sampled positions over the sample times (not the optimiser's own
    numbers); ``max_curvature_per_m`` is the Menger curvature of consecutive
    sample triples; ``min_clearance_m`` the exact terrain clearance at the
    samples (the certified verdict is ``Trajectory.check.collision_free``).
    """

    length_m: float
    duration_s: float
    max_curvature_per_m: float
    max_speed_mps: float
    max_accel_mps2: float
    min_clearance_m: float

    def to_dict(self) -> dict:
        return asdict(self)

    def __getitem__(self, key):  # dict-style access, e.g. traj.metrics["length_m"]
        return getattr(self, key)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A time-parametrised path and the verdict of the independent final check.

    Attributes
    ----------
    times_s : (K,) strictly increasing, times_s[0] == 0
    positions_m : (K, 3); positions_m[0] is the start and positions_m[-1] the
        goal, exactly; consecutive samples at most ``sample_spacing_m`` apart
    velocities_mps, accelerations_mps2 : (K, 3); the velocity is the speed
        profile times the unit tangent (zero at both ends: the vehicle starts
        and stops at rest), the acceleration its finite-difference derivative
        in time
    status : "success", "infeasible_clearance", "infeasible_curvature",
        "infeasible_speed", "infeasible_acceleration", "infeasible_world",
        "solver_failed", "max_iterations" or "invalid_seed" (after a
        failure before any trajectory exists, ``times_s`` is [0, nan] and
        ``positions_m`` just the start and goal)
    message : what failed and where (or a summary on success)
    feasible : True only when the independent check passed
    iterations : optimiser effort: QP solves for SCP; evaluations of the
        sampled-constraint function for KTO (about one per NLP iteration)
    solve_time_s : wall-clock time of the whole refine call
    metrics : :class:`TrajectoryMetrics`
    waypoints_m : the optimised waypoints (SCP) or control points (KTO)
    backend : "scp" or "kto"
    check : the :class:`trajopt.check.TrajectoryCheck`
    info : extras (timing breakdown, penalty history, ...)
    """

    times_s: np.ndarray
    positions_m: np.ndarray
    velocities_mps: np.ndarray
    accelerations_mps2: np.ndarray
    status: str
    message: str
    feasible: bool
    iterations: int
    solve_time_s: float
    metrics: TrajectoryMetrics
    waypoints_m: np.ndarray
    backend: str
    check: object = None
    info: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1]) if len(self.times_s) else 0.0

    def sample(self, t) -> np.ndarray:
        """Positions at times ``t`` (scalar or array), shape (len(t), 3).

        Piecewise-linear interpolation between the dense samples (at most
        ``sample_spacing_m`` apart, so within ~spacing^2 * kappa / 8 of the
        smooth curve); exact at the sample times. Times outside
        [0, duration] are clamped to the endpoints.
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if not np.isfinite(tt).all():
            raise ValueError("sample times must be finite")
        tt = np.clip(tt, self.times_s[0], self.times_s[-1])
        out = np.empty((len(tt), 3))
        for a in range(3):
            out[:, a] = np.interp(tt, self.times_s, self.positions_m[:, a])
        return out
