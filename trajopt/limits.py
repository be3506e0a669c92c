"""Vehicle limits and refinement options."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

__all__ = ["Limits", "RefineOptions"]


@dataclass(frozen=True)
class Limits:
    """What the refined trajectory must respect (metres, seconds).

    Attributes
    ----------
    v_max_mps : speed bound |v| <= v_max.
    a_max_mps2 : bound on the total acceleration |a| (tangential and normal
        together; gravity is not included: the model is kinematic).
    min_turn_radius_m : curvature bound kappa <= 1 / min_turn_radius_m.
    clearance_m : Euclidean distance to the terrain surface, everywhere.
    """

    v_max_mps: float
    a_max_mps2: float
    min_turn_radius_m: float
    clearance_m: float

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not v == v or v < 0 or v == float("inf"):
                raise ValueError(f"Limits.{f.name} must be a finite non-negative number, got {v!r}")
            if f.name != "clearance_m" and v <= 0:
                raise ValueError(f"Limits.{f.name} must be positive, got {v!r}")

    @classmethod
    def from_scenario(cls, scenario) -> "Limits":
        v = scenario.vehicle
        return cls(v_max_mps=float(v.v_max_mps), a_max_mps2=float(v.a_max_mps2),
                   min_turn_radius_m=float(v.min_turn_radius_m), clearance_m=float(scenario.clearance_m))

    def replace(self, **changes) -> "Limits":
        return replace(self, **changes)


@dataclass(frozen=True)
class RefineOptions:
    """Options of :func:`trajopt.refine` (defaults in brackets; internal units km).

    General
    -------
    backend ["scp"] : "scp" (sequential convex programming, QPs solved by
        OSQP through Drake) or "kto" (Drake's KinematicTrajectoryOptimization,
        a B-spline NLP solved by SNOPT or IPOPT).
    sample_spacing_m [5.0] : spacing of the dense output samples (<= 10 m).
    timing_safety [0.97] : the time parametrisation plans with
        ``timing_safety * a_max`` so that the independent finite-difference
        check (tolerance ``check_tolerance``) passes despite discretisation.
    check_tolerance [0.01] : relative tolerance of the final speed and
        acceleration checks.
    curvature_tolerance [0.002] : relative tolerance of the curvature check.
    margin_m [5.0] : clearance the optimisers demand beyond clearance_m
        (tapered to 0 at the start and goal, whose clearance may be exactly
        clearance_m), so that the dense final check passes between the
        constrained points.
    curvature_margin [0.03] : the optimisers use min_turn_radius * (1 + this).
    distance ["analytic"] : "analytic" (exact peak-model distance and foot
        point, ~10 us per point) or "fcl" (python-fcl mesh distance, ~25 us
        per point plus a cached mesh build; its measured chord error is added
        to the margin). See :mod:`trajopt.distance`.
    fcl_spacing_m [50.0] : vertex spacing of the FCL mesh.

    SCP (backend "scp", see :mod:`trajopt.scp`)
    -------------------------------------------
    waypoint_spacing_m [150.0] : spacing of the waypoints (B-spline control
        points, the decision variables) when the seed is resampled; their
        number is clipped to [min_waypoints, max_waypoints] = [6, 150].
    n_waypoints [None] : if set, overrides the spacing rule.
    points_per_segment [4] : clearance points per curve segment.
    curvature_points_per_segment [2] : curvature points per segment (knot, midpoint).
    curvature_screen [0.3] : curvature points with kappa < screen / R_eff at
        the current iterate get no rows in that QP (their true violation
        still enters the merit); 0 keeps every row.
    max_iterations [60] : QP solves in total (accepted or rejected).
    weight_smooth [10.0] : weight of sum |C_{i-1} - 2 C_i + C_{i+1}|^2 (km^2).
    weight_length [1.0] : weight of sum |C_{i+1} - C_i|^2 (km^2), a length
        proxy that also keeps the waypoints evenly spaced.
    penalty [100.0] : L1 penalty (per km) on constraint slack, multiplied by
        penalty_growth [10] whenever the iteration converges with violations
        left, up to penalty_max [1e5] (continuation: a buried seed may move
        before it must comply).
    trust_weight [0.1] : initial weight w of the proximal trust-region term
        (w / 2) |step|^2 (a Levenberg-Marquardt style trust region: a box
        trust region with many active bounds makes OSQP ~10x slower, measured);
        /3 after a very good step (ratio > 0.75), x3 after a poor one
        (ratio < 0.25) or an inexact QP, x10 after a rejected one, never
        below trust_weight_min [0.01]; the run stops when it exceeds
        trust_weight_max [1e6].
    max_step_m [1000.0] : hard box on every waypoint step (and the world box).
    accept_ratio [0.1] : minimum actual / predicted merit decrease.
    convergence_tol [3e-4] : converged when an exact QP predicts (and the step
        achieves) less than convergence_tol * (1 + merit) and no violation
        is left.
    solver ["osqp"] : "osqp" or "clarabel" (both through Drake); a failed
        OSQP solve is retried with Clarabel.
    osqp_eps_abs [1e-3], osqp_eps_rel [1e-3] : OSQP tolerances (km: 1 m).
    qp_buffer_m [1.5] : the QP's clearance rows ask this much more than the
        merit does, so OSQP's primal tolerance never shows up as a merit
        violation that rejects a good step.
    osqp_max_iter [1000] : at the limit OSQP's last iterate is still used as a
        candidate step (the merit test decides; it never declares convergence).

    KTO (backend "kto", see :mod:`trajopt.kto`)
    -------------------------------------------
    kto_control_points [None] : number of B-spline control points (default:
        from waypoint_spacing_m, clipped to [8, 60]).
    kto_clearance_samples [None] : sample points for the clearance, speed,
        acceleration and curvature constraints (default 4 per control point,
        capped at 240).
    kto_solver ["snopt"] : "snopt" or "ipopt" (the other is the fallback).
    kto_max_iterations [3000] : major iterations (SNOPT) / iterations (IPOPT).
    """

    backend: str = "scp"
    sample_spacing_m: float = 5.0
    timing_safety: float = 0.97
    check_tolerance: float = 0.01
    curvature_tolerance: float = 0.002
    margin_m: float = 5.0
    curvature_margin: float = 0.03
    distance: str = "analytic"
    fcl_spacing_m: float = 50.0
    # SCP
    waypoint_spacing_m: float = 150.0
    min_waypoints: int = 6
    max_waypoints: int = 150
    n_waypoints: int | None = None
    points_per_segment: int = 4
    curvature_points_per_segment: int = 2
    curvature_screen: float = 0.3
    max_iterations: int = 60
    weight_smooth: float = 10.0
    weight_length: float = 1.0
    penalty: float = 100.0
    penalty_growth: float = 10.0
    penalty_max: float = 1e5
    trust_weight: float = 0.1
    trust_weight_min: float = 1e-2
    trust_weight_max: float = 1e6
    max_step_m: float = 1000.0
    accept_ratio: float = 0.1
    convergence_tol: float = 3e-4
    solver: str = "osqp"
    osqp_eps_abs: float = 1e-3
    osqp_eps_rel: float = 1e-3
    qp_buffer_m: float = 1.5
    osqp_max_iter: int = 1000
    # KTO
    kto_control_points: int | None = None
    kto_clearance_samples: int | None = None
    kto_solver: str = "snopt"
    kto_max_iterations: int = 3000

    def __post_init__(self):
        if self.backend not in ("scp", "kto"):
            raise ValueError(f"RefineOptions.backend must be 'scp' or 'kto', got {self.backend!r}")
        if self.distance not in ("analytic", "fcl"):
            raise ValueError(f"RefineOptions.distance must be 'analytic' or 'fcl', got {self.distance!r}")
        if self.solver not in ("osqp", "clarabel"):
            raise ValueError(f"RefineOptions.solver must be 'osqp' or 'clarabel', got {self.solver!r}")
        if self.kto_solver not in ("snopt", "ipopt"):
            raise ValueError(f"RefineOptions.kto_solver must be 'snopt' or 'ipopt', got {self.kto_solver!r}")
        if not 0 < self.sample_spacing_m <= 10.0:
            raise ValueError(f"RefineOptions.sample_spacing_m must be in (0, 10], got {self.sample_spacing_m}")
        if not 0 < self.timing_safety <= 1.0:
            raise ValueError(f"RefineOptions.timing_safety must be in (0, 1], got {self.timing_safety}")
        if self.points_per_segment < 1 or self.curvature_points_per_segment < 1:
            raise ValueError("points_per_segment and curvature_points_per_segment must be >= 1")
        if self.min_waypoints < 3 or self.max_waypoints < self.min_waypoints:
            raise ValueError("need 3 <= min_waypoints <= max_waypoints")
        if self.n_waypoints is not None and self.n_waypoints < 3:
            raise ValueError("n_waypoints must be >= 3")

    def replace(self, **changes) -> "RefineOptions":
        return replace(self, **changes)
