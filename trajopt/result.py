"""The refined trajectory, its status, and what an optimiser backend hands to :func:`trajopt.refine`."""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["Trajectory", "TrajectoryMetrics", "TrajectoryStatus", "OptimizerOutcome", "hermite_curve",
           "hermite_coefficients"]


class TrajectoryStatus(str, enum.Enum):
    """Outcome of :func:`trajopt.refine` (``Trajectory.status``).

    A ``str`` enum: ``traj.status == "success"`` holds, ``str(status)`` and
    ``json.dumps(status)`` give the plain value, and string methods work
    (``status.startswith("infeasible_")``).

    =========================== ==================================================
    ``success``                 the independent final check passed
    ``infeasible_clearance``    terrain clearance fails (samples, polyline or curve)
    ``infeasible_curvature``    turn radius below ``min_turn_radius_m``
    ``infeasible_speed``        speed above ``v_max_mps``
    ``infeasible_acceleration`` acceleration above ``a_max_mps2`` (also: a boundary
                                speed the path is too short to reach or shed)
    ``infeasible_world``        the trajectory leaves the world box
    ``infeasible_ceiling``      higher above the ground than ``max_agl_m``
    ``infeasible_climb``        climbs faster than ``max_climb_mps``
    ``infeasible_sink``         descends faster than ``max_sink_mps``
    ``solver_failed``           an optimiser, the time parametrisation or an
                                internal consistency check failed
    ``max_iterations``          the optimiser stopped at its iteration limit and the
                                check failed
    ``invalid_seed``            the seed path is not a finite (N, 3) array / has no length
    ``invalid_limits``          ``limits`` is not a :class:`trajopt.Limits`
    ``invalid_options``         ``options`` is not a :class:`trajopt.RefineOptions`
    ``invalid_velocity``        ``start_velocity_mps`` / ``end_velocity_mps`` is not a
                                finite 3-vector or exceeds ``v_max_mps``
    =========================== ==================================================
    """

    SUCCESS = "success"
    INFEASIBLE_CLEARANCE = "infeasible_clearance"
    INFEASIBLE_CURVATURE = "infeasible_curvature"
    INFEASIBLE_SPEED = "infeasible_speed"
    INFEASIBLE_ACCELERATION = "infeasible_acceleration"
    INFEASIBLE_WORLD = "infeasible_world"
    INFEASIBLE_CEILING = "infeasible_ceiling"
    INFEASIBLE_CLIMB = "infeasible_climb"
    INFEASIBLE_SINK = "infeasible_sink"
    SOLVER_FAILED = "solver_failed"
    MAX_ITERATIONS = "max_iterations"
    INVALID_SEED = "invalid_seed"
    INVALID_LIMITS = "invalid_limits"
    INVALID_OPTIONS = "invalid_options"
    INVALID_VELOCITY = "invalid_velocity"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class TrajectoryMetrics:
    """Measured by :func:`trajopt.check.check_trajectory`.

    ``max_speed_mps`` and ``max_accel_mps2`` are finite differences of the
    sampled positions over the sample times (not the optimiser's own
    numbers); ``max_curvature_per_m`` is the Menger curvature of consecutive
    sample triples; ``min_clearance_m`` the exact terrain clearance at the
    samples (the certified verdict is ``Trajectory.check.collision_free``).
    ``curve_max_speed_mps`` (a rigorous upper bound) and
    ``curve_max_accel_mps2`` (exact) are those of the flown curve
    :meth:`Trajectory.__call__` between the samples; nan when the check was
    given no velocities (no curve) or there is no trajectory.
    """

    length_m: float
    duration_s: float
    max_curvature_per_m: float
    max_speed_mps: float
    max_accel_mps2: float
    min_clearance_m: float
    curve_max_speed_mps: float = float("nan")
    curve_max_accel_mps2: float = float("nan")

    def to_dict(self) -> dict:
        return asdict(self)

    def __getitem__(self, key):  # dict-style access, e.g. traj.metrics["length_m"]
        return getattr(self, key)


def hermite_coefficients(times_s, positions_m, velocities_mps) -> np.ndarray:
    """Coefficients (4, K-1, 3) of the cubic Hermite pieces, highest power first, in the local time x = t - t_k.

    On piece k (duration h, chord d = p_k+1 - p_k, end velocities m0, m1):
    ``r = c0 x^3 + c1 x^2 + c2 x + c3`` with ``c3 = p_k``, ``c2 = m0``,
    ``c1 = (3 d / h - 2 m0 - m1) / h`` and ``c0 = (m0 + m1 - 2 d / h) / h^2``
    (scipy's PPoly layout).
    """
    t = np.asarray(times_s, dtype=float)
    p = np.asarray(positions_m, dtype=float)
    v = np.asarray(velocities_mps, dtype=float)
    h = np.diff(t)[:, None]
    slope = np.diff(p, axis=0) / h
    m0, m1 = v[:-1], v[1:]
    c = np.empty((4, len(h), 3))
    c[0] = (m0 + m1 - 2.0 * slope) / (h * h)
    c[1] = (3.0 * slope - 2.0 * m0 - m1) / h
    c[2] = m0
    c[3] = p[:-1]
    return c


def hermite_curve(times_s, positions_m, velocities_mps):
    """The flown curve: the C1 cubic Hermite in time through (t_k, p_k) with velocities v_k.

    A :class:`scipy.interpolate.PPoly` over :func:`hermite_coefficients`
    (callable as ``curve(t, nu)``; no extrapolation). On each piece ``r''``
    is affine in time, so its largest norm is at an end of the piece (what
    the check uses).
    """
    from scipy.interpolate import PPoly

    return PPoly(hermite_coefficients(times_s, positions_m, velocities_mps), np.asarray(times_s, dtype=float),
                 extrapolate=False)


@dataclass
class OptimizerOutcome:
    """What a refinement backend returns; :func:`trajopt.refine` alone turns it into a Trajectory.

    Attributes
    ----------
    backend : "scp" or "kto"
    status : the optimiser's own status: "converged", "max_iterations",
        "trust_region_collapsed", "solver_failed" or "invalid_seed" (the
        final check decides ``Trajectory.status``)
    message : the optimiser's own summary
    iterations : optimiser effort (QP solves for SCP; constraint evaluations for KTO)
    waypoints_m : the optimised waypoints (SCP) or control points (KTO), metres
    samples_m : (K, 3) dense samples of the optimised curve, consecutive ones at
        most ``sample_spacing_m`` apart (None when the optimiser produced nothing)
    curvature_per_m : (K,) analytic curvature at the samples, for the time
        parametrisation (None: discrete curvature only)
    times_s, velocities_mps, accelerations_mps2 : the backend's own time law at
        the samples (KTO), or None when refine times the samples (SCP)
    history : per-iteration records (SCP)
    info : extras (timings, solver names, ...)
    """

    backend: str
    status: str
    message: str
    iterations: int
    waypoints_m: np.ndarray
    samples_m: np.ndarray | None = None
    curvature_per_m: np.ndarray | None = None
    times_s: np.ndarray | None = None
    velocities_mps: np.ndarray | None = None
    accelerations_mps2: np.ndarray | None = None
    history: list = field(default_factory=list)
    info: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A time-parametrised path and the verdict of the independent final check.

    The flown curve is the C1 piecewise-cubic Hermite in time through
    ``(times_s[k], positions_m[k])`` with velocities ``velocities_mps[k]``
    (:func:`hermite_curve`; ``traj.curve`` is that scipy PPoly): call it,
    ``traj(t)``, ``traj(t, 1)``, ``traj(t, 2)``. A C1 cubic rather than a C2
    quintic because its acceleration is affine per piece (so its maximum is
    exact at the piece ends) and it needs no acceleration data, which would
    be finite differences. It is the curve the final check certified (clearance with
    a rigorous bound of its deviation from the sample polyline, speed and
    acceleration from its own derivatives), and :meth:`to_drake` reproduces
    it exactly. Position and velocity are continuous; the acceleration is
    affine on each piece and may jump at the samples (where ``traj(t, 2)``
    gives the value of the piece starting there; at the final time the last
    piece's).

    Attributes
    ----------
    times_s : (K,) strictly increasing, times_s[0] == 0
    positions_m : (K, 3); positions_m[0] is the start and positions_m[-1] the
        goal, exactly; consecutive samples at most ``sample_spacing_m`` apart
    velocities_mps : (K, 3) the curve's velocity at the samples: the speed
        profile times the unit tangent (SCP; the chord direction through the
        neighbouring samples) or the optimiser's own derivative (KTO);
        ``velocities_mps[0]`` / ``[-1]`` are the requested start / end
        velocities (zero by default: from rest to rest)
    accelerations_mps2 : (K, 3) the time derivative of the velocities by
        second-order finite differences (SCP) or the optimiser's own second
        derivative (KTO); the curve's exact acceleration is ``traj(t, 2)``
    status : a :class:`TrajectoryStatus` (compares equal to its string value;
        after a failure before any trajectory exists, ``times_s`` is [0, nan],
        ``positions_m`` just the start and goal, and the curve absent)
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
    status: TrajectoryStatus
    message: str
    feasible: bool
    iterations: int
    solve_time_s: float
    metrics: TrajectoryMetrics
    waypoints_m: np.ndarray
    backend: str
    check: object = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "status", TrajectoryStatus(self.status))
        t = np.asarray(self.times_s, dtype=float)
        p = np.asarray(self.positions_m, dtype=float)
        v = np.asarray(self.velocities_mps, dtype=float)
        ok = (t.ndim == 1 and len(t) >= 2 and p.shape == (len(t), 3) and v.shape == p.shape
              and np.isfinite(t).all() and np.isfinite(p).all() and np.isfinite(v).all()
              and bool(np.all(np.diff(t) > 0)))
        object.__setattr__(self, "_has_curve", ok)
        object.__setattr__(self, "_curve_cache", None)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1]) if len(self.times_s) else 0.0

    @property
    def curve(self):
        """The flown curve as a :class:`scipy.interpolate.PPoly` (None without a trajectory; built on first use)."""
        if self._curve_cache is None and self._has_curve:
            object.__setattr__(self, "_curve_cache", hermite_curve(self.times_s, self.positions_m,
                                                                   self.velocities_mps))
        return self._curve_cache

    # -- evaluation -------------------------------------------------------------------------
    def _times(self, t):
        if self.curve is None:
            raise ValueError(f"no trajectory to evaluate (status {self.status}: {self.message})")
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt).ravel() if tt.ndim <= 1 else None
        if tt is None:
            raise ValueError("times must be a scalar or a 1-D array")
        if not np.isfinite(tt).all():
            raise ValueError("times must be finite")
        t0, t1 = float(self.times_s[0]), float(self.times_s[-1])
        slack = 1e-9 * max(1.0, t1)
        if tt.size and (tt.min() < t0 - slack or tt.max() > t1 + slack):
            bad = tt[(tt < t0 - slack) | (tt > t1 + slack)][0]
            raise ValueError(f"time {bad!r} s is outside the trajectory [{t0}, {t1}] s")
        return np.clip(tt, t0, t1), scalar

    def __call__(self, t, derivative: int = 0) -> np.ndarray:
        """Position (``derivative=0``), velocity (1), acceleration (2) or jerk (3) of the flown curve.

        Scalar ``t`` gives shape (3,), an array of n times (n, 3). Times must
        lie in [0, duration_s] (to 1e-9 relative, then clamped): outside it
        raises ValueError, as do non-finite times and a trajectory that does
        not exist (a failure before any was built).
        """
        if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) \
                or not 0 <= derivative <= 3:
            raise ValueError(f"derivative must be 0, 1, 2 or 3, got {derivative!r}")
        tt, scalar = self._times(t)
        out = self.curve(tt, int(derivative))
        if derivative == 0:
            # at a sample time, the sample itself (the curve passes through it; this removes the
            # rounding of evaluating a piece at its end, so traj(duration) is the goal exactly)
            k = np.clip(np.searchsorted(self.times_s, tt), 0, len(self.times_s) - 1)
            at = self.times_s[k] == tt
            out[at] = self.positions_m[k[at]]
        return out[0] if scalar else out

    def speed_mps(self, t):
        """|traj(t, 1)| (scalar or (n,))."""
        return np.linalg.norm(self(t, 1), axis=-1)

    def _motion_direction(self, t):
        """Velocity, or where the vehicle is at rest (the ends), the limit of the direction of motion.

        From rest the motion starts along r'' (v ~ r'' dt); into rest it ends
        along -r''. Zero vectors remain where both vanish.
        """
        tt, scalar = self._times(t)
        v = self.curve(tt, 1)
        rest = np.linalg.norm(v, axis=1) <= 1e-9
        if rest.any():
            a = self.curve(tt[rest], 2)
            sign = np.where(tt[rest] <= 0.5 * self.duration_s, 1.0, -1.0)
            v[rest] = sign[:, None] * a
        return v[0] if scalar else v

    def heading_rad(self, t):
        """Heading atan2(v_y, v_x) in (-pi, pi]: 0 along +x (east in an ENU world), pi/2 along +y (north).

        World frame x-east, y-north, z-up; measured counter-clockwise from
        +x (a mathematical angle, not a compass bearing: bearing = pi/2 -
        heading). At rest (the ends, by default) the limit of the direction
        of motion is used.
        """
        v = self._motion_direction(t)
        return np.arctan2(v[..., 1], v[..., 0])

    def flight_path_angle_rad(self, t):
        """Flight-path angle atan2(v_z, |v_xy|) in [-pi/2, pi/2]: positive climbing (at rest: the limit)."""
        v = self._motion_direction(t)
        return np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1]))

    def to_drake(self):
        """The flown curve as ``pydrake.trajectories.PiecewisePolynomial`` (cubic Hermite, identical)."""
        if self.curve is None:
            raise ValueError(f"no trajectory to convert (status {self.status}: {self.message})")
        from pydrake.trajectories import PiecewisePolynomial

        return PiecewisePolynomial.CubicHermite(np.asarray(self.times_s, dtype=float).tolist(),
                                                np.asarray(self.positions_m, dtype=float).T.copy(),
                                                np.asarray(self.velocities_mps, dtype=float).T.copy())

    def sample(self, t) -> np.ndarray:
        """Positions of the flown curve at times ``t`` (scalar or array), shape (len(t), 3).

        ``traj(t)`` with times outside [0, duration] clamped to the endpoints
        (``traj(t)`` itself refuses them).
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if not np.isfinite(tt).all():
            raise ValueError("sample times must be finite")
        if not np.isfinite(self.duration_s):
            raise ValueError(f"this refinement produced no trajectory ({self.status}: {self.message})")
        return np.atleast_2d(self(np.clip(tt, 0.0, self.duration_s)))
