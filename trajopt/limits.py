"""Vehicle limits and refinement options."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields, replace

import numpy as np

__all__ = ["Limits", "RefineOptions"]


def _is_real(v) -> bool:
    """A real number: Python or numpy ints and floats; booleans (also numpy's) are not numbers here."""
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _check_number(owner: str, name: str, v, lo: float, hi: float, *, integer: bool = False,
                  lo_open: bool = False, hi_open: bool = False, none_ok: bool = False):
    """The validated value (a Python int or float) of field ``name``, or ValueError naming it and the range."""
    if v is None and none_ok:
        return None
    lo_s = "(" if lo_open else "["
    hi_s = ")" if hi_open else "]"
    rng = f"{lo_s}{lo:g}, {hi:g}{hi_s}"
    if integer:
        if not _is_int(v):
            raise ValueError(f"{owner}.{name} must be an integer in {rng}{' or None' if none_ok else ''}, got {v!r}")
        v = int(v)
    else:
        if not _is_real(v):
            raise ValueError(f"{owner}.{name} must be a number in {rng}, got {v!r} ({type(v).__name__})")
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"{owner}.{name} must be finite, got {v!r}")
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise ValueError(f"{owner}.{name} must be in {rng}, got {v!r}")
    return v


_OPTIONAL_LIMITS = ("max_agl_m", "max_climb_mps", "max_sink_mps")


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
    max_agl_m : ceiling above ground, z - h(x, y) <= max_agl_m everywhere (None: none).
    max_climb_mps, max_sink_mps : bounds of the vertical speed up and down (None: none).

    Every field is a finite real number (Python or numpy; ``True`` is not a
    number here), stored as a float: the first three positive, the
    clearance non-negative, the altitude limits positive or None. Anything
    else raises ValueError naming the field.
    """

    v_max_mps: float
    a_max_mps2: float
    min_turn_radius_m: float
    clearance_m: float
    max_agl_m: float | None = None
    max_climb_mps: float | None = None
    max_sink_mps: float | None = None

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None and f.name in _OPTIONAL_LIMITS:
                continue
            if not _is_real(v) or not math.isfinite(float(v)) or float(v) < 0:
                raise ValueError(f"Limits.{f.name} must be a finite non-negative number, got {v!r}")
            if f.name != "clearance_m" and float(v) <= 0:
                raise ValueError(f"Limits.{f.name} must be positive, got {v!r}")
            object.__setattr__(self, f.name, float(v))
        if self.max_agl_m is not None and self.max_agl_m < self.clearance_m:
            raise ValueError(f"Limits.max_agl_m ({self.max_agl_m:g} m) is below Limits.clearance_m "
                             f"({self.clearance_m:g} m): no point is both clear and under the ceiling")

    @classmethod
    def from_scenario(cls, scenario) -> "Limits":
        v = scenario.vehicle
        return cls(v_max_mps=float(v.v_max_mps), a_max_mps2=float(v.a_max_mps2),
                   min_turn_radius_m=float(v.min_turn_radius_m), clearance_m=float(scenario.clearance_m),
                   max_agl_m=v.max_agl_m, max_climb_mps=v.max_climb_mps, max_sink_mps=v.max_sink_mps)

    def replace(self, **changes) -> "Limits":
        return replace(self, **changes)


@dataclass(frozen=True)
class RefineOptions:
    """Options of :func:`trajopt.refine` (defaults in brackets; internal units km).

    General
    -------
    backend ["scp"] : "scp" (sequential convex programming, QPs solved by
        OSQP through Drake), "kto" (Drake's KinematicTrajectoryOptimization,
        a B-spline NLP solved by SNOPT or IPOPT) or "gcs" (Drake's
        GcsTrajectoryOptimization over a certified corridor, Clarabel).
    sample_spacing_m [5.0] : spacing of the dense output samples, in
        [0.5, 10] m (finer would only multiply the samples: the check's
        certification resolves 0.5 m).
    timing_safety [0.97] : the time parametrisation plans with
        ``timing_safety * a_max`` so that the independent finite-difference
        check (tolerance ``check_tolerance``) passes despite discretisation.
    check_tolerance [0.01] : relative tolerance of the final speed and
        acceleration checks, in [0, 0.05] (a larger value would silently
        widen the vehicle limits).
    curvature_tolerance [0.002] : relative tolerance of the curvature check,
        in [0, 0.05].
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
    n_waypoints [None] : if set, overrides the spacing rule (3..1000).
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

    GCS (backend "gcs", see :mod:`trajopt.gcs` and docs/gcs.md)
    -----------------------------------------------------------
    gcs_order [3] : order of the Bezier piece in each box (2..9; 3 with C2
        continuity met the curvature limit directly most often, docs/gcs.md).
    gcs_continuity [2] : path continuity of orders 1..this at the box junctions
        (1..gcs_order - 1).
    gcs_time_weight [0.02] : weight of the duration (minutes) against the path
        length (km) in the GCS cost, per unit of v_max (0 leaves the segment
        durations free, which measured a degenerate, kinked curve; 0.1 added
        0.3 % of length on complex).
    gcs_run_m [100.0] : the seed's ground track is cut into runs fitting in
        squares of this side, one initial corridor box each.
    gcs_box_margin_m [2.0] : the corridor boxes are certified this much beyond
        the clearance (and under the ceiling).
    gcs_corridor ["sloped"] : the corridor's regions: "sloped" (boxes cut by a
        certified sloped floor, and a parallel ceiling under a ceiling, fitted
        to the terrain) or "box" (axis-aligned boxes); see
        :func:`acoplan.corridor.corridor` and docs/gcs.md.
    gcs_polish ["auto"] : "auto" (run the SCP from the GCS curve when that
        breaks the curvature limit or a boundary velocity is given),
        "always" or "never".

    Validation
    ----------
    Construction raises ValueError naming the field and its allowed range
    when a value is of the wrong type (booleans are not numbers; numpy
    scalars are; integer fields need integers) or out of range. The ranges
    (besides those above) keep the problem sizes bounded: max_iterations in
    [0, 10000], min_waypoints and max_waypoints in [3, 1000],
    points_per_segment and curvature_points_per_segment in [1, 64],
    fcl_spacing_m in [5, 1000] m, waypoint_spacing_m in [1, 1e5] m,
    kto_control_points in [5, 500], kto_clearance_samples in [1, 5000],
    kto_max_iterations and osqp_max_iter in [1, 1e6]; margins, weights,
    penalties, tolerances and trust weights are finite, with the signs and
    orderings their descriptions imply (see ``_RANGES``).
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
    # GCS
    gcs_order: int = 3
    gcs_continuity: int = 2
    gcs_time_weight: float = 0.02
    gcs_run_m: float = 100.0
    gcs_box_margin_m: float = 2.0
    gcs_polish: str = "auto"
    gcs_corridor: str = "sloped"

    def __post_init__(self):
        for name, (lo, hi, kw) in _RANGES.items():
            object.__setattr__(self, name, _check_number("RefineOptions", name, getattr(self, name), lo, hi, **kw))
        if self.backend not in ("scp", "kto", "gcs"):
            raise ValueError(f"RefineOptions.backend must be 'scp', 'kto' or 'gcs', got {self.backend!r}")
        if self.gcs_corridor not in ("box", "sloped"):
            raise ValueError(f"RefineOptions.gcs_corridor must be 'box' or 'sloped', got {self.gcs_corridor!r}")
        if self.gcs_polish not in ("auto", "always", "never"):
            raise ValueError(f"RefineOptions.gcs_polish must be 'auto', 'always' or 'never', got {self.gcs_polish!r}")
        if self.gcs_continuity >= self.gcs_order:
            raise ValueError(f"RefineOptions.gcs_continuity ({self.gcs_continuity}) must be < gcs_order "
                             f"({self.gcs_order})")
        if self.distance not in ("analytic", "fcl"):
            raise ValueError(f"RefineOptions.distance must be 'analytic' or 'fcl', got {self.distance!r}")
        if self.solver not in ("osqp", "clarabel"):
            raise ValueError(f"RefineOptions.solver must be 'osqp' or 'clarabel', got {self.solver!r}")
        if self.kto_solver not in ("snopt", "ipopt"):
            raise ValueError(f"RefineOptions.kto_solver must be 'snopt' or 'ipopt', got {self.kto_solver!r}")
        if self.max_waypoints < self.min_waypoints:
            raise ValueError(f"RefineOptions.max_waypoints ({self.max_waypoints}) must be >= min_waypoints "
                             f"({self.min_waypoints})")
        if self.penalty_max < self.penalty:
            raise ValueError(f"RefineOptions.penalty_max ({self.penalty_max:g}) must be >= penalty ({self.penalty:g})")
        if not self.trust_weight_min <= self.trust_weight <= self.trust_weight_max:
            raise ValueError(f"RefineOptions.trust_weight ({self.trust_weight:g}) must lie in [trust_weight_min, "
                             f"trust_weight_max] = [{self.trust_weight_min:g}, {self.trust_weight_max:g}]")

    def replace(self, **changes) -> "RefineOptions":
        return replace(self, **changes)


_INT = dict(integer=True)
_INT_NONE = dict(integer=True, none_ok=True)
_POS = dict(lo_open=True)
#: RefineOptions numeric fields: (lo, hi, options of _check_number)
_RANGES = {
    "sample_spacing_m": (0.5, 10.0, {}),
    "timing_safety": (0.0, 1.0, _POS),
    "check_tolerance": (0.0, 0.05, {}),
    "curvature_tolerance": (0.0, 0.05, {}),
    "margin_m": (0.0, 1000.0, {}),
    "curvature_margin": (0.0, 1.0, dict(hi_open=True)),
    "fcl_spacing_m": (5.0, 1000.0, {}),
    "waypoint_spacing_m": (1.0, 1e5, {}),
    "min_waypoints": (3, 1000, _INT),
    "max_waypoints": (3, 1000, _INT),
    "n_waypoints": (3, 1000, _INT_NONE),
    "points_per_segment": (1, 64, _INT),
    "curvature_points_per_segment": (1, 64, _INT),
    "curvature_screen": (0.0, 1.0, {}),
    "max_iterations": (0, 10000, _INT),
    "weight_smooth": (0.0, 1e6, {}),
    "weight_length": (0.0, 1e6, {}),
    "penalty": (0.0, 1e12, _POS),
    "penalty_growth": (1.0, 1e6, {}),
    "penalty_max": (0.0, 1e15, _POS),
    "trust_weight": (0.0, 1e15, _POS),
    "trust_weight_min": (0.0, 1e15, _POS),
    "trust_weight_max": (0.0, 1e15, _POS),
    "max_step_m": (0.0, 1e6, _POS),
    "accept_ratio": (0.0, 1.0, dict(hi_open=True)),
    "convergence_tol": (0.0, 1.0, dict(lo_open=True, hi_open=True)),
    "osqp_eps_abs": (0.0, 1.0, _POS),
    "osqp_eps_rel": (0.0, 1.0, _POS),
    "qp_buffer_m": (0.0, 100.0, {}),
    "osqp_max_iter": (1, 1_000_000, _INT),
    "kto_control_points": (5, 500, _INT_NONE),
    "kto_clearance_samples": (1, 5000, _INT_NONE),
    "kto_max_iterations": (1, 1_000_000, _INT),
    "gcs_order": (2, 9, _INT),
    "gcs_continuity": (1, 8, _INT),
    "gcs_time_weight": (0.0, 1e6, {}),
    "gcs_run_m": (10.0, 1e5, {}),
    "gcs_box_margin_m": (0.0, 100.0, {}),
}
