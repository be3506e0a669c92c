"""OMPL's geometric planners as acoplan planners, on the world's own certified collision model.

Registered names (:func:`acoplan.plan`):

=========================  ====================================================================
``ompl-rrtstar``           RRT* (asymptotically optimal, anytime)
``ompl-bitstar``           BIT*, Batch Informed Trees (asymptotically optimal, anytime)
``ompl-informedrrtstar``   Informed RRT*
``ompl-sorrtstar``         Sorted RRT*
``ompl-aorrtc``            AORRTC, asymptotically optimal RRT-Connect (new in OMPL 2)
``ompl-rrtconnect``        RRT-Connect: returns its first solution (not optimising)
``ompl-prmstar``           PRM* (multi-threaded roadmap, not reproducible)
``ompl-fmt``               FMT*, a fixed number of samples (``planner_options={"NumSamples": n}``)
``ompl-bfmt``              bidirectional FMT*
``ompl``                   any geometric planner of the installed bindings by name:
                           ``plan(sc, "ompl", planner_name="PRM*")`` (case-insensitive,
                           ``*`` = ``star``)
=========================  ====================================================================

The names are registered whether or not ``ompl`` is installed (extra
``acoplan[ompl]``); without it a call raises :class:`OmplNotInstalledError` (an
``ImportError``) saying what to install. A planner the bindings do not expose
gets a ValueError naming the ones they do.

The problem: ``RealVectorStateSpace(3)`` over the world box (in kilometres inside
OMPL; everything returned is in metres); state validity and motion validity are
the world's :class:`~acoplan.collision.ClearanceModel` (a state is free when its
Euclidean clearance reaches ``clearance_m``; a motion is *certified* free over the
whole segment, not sampled); the objective is path length. What the planner
returns is re-verified (segments and world box) before it is returned. When the
straight segment start -> goal is free it is returned at once.

Budget: ``time_s`` (wall clock, default 1 s) and/or ``max_iterations``
(reproducible for single-threaded planners with ``time_s=None``; PRM/PRM* take
``time_s`` only). ``simplify=True`` runs OMPL's ``PathSimplifier`` with the same
checks. ``planner_options`` are passed to the planner's setters (OMPL names
without "set", case-insensitive; Range in metres).

Result: ``history`` is the anytime best-cost progression
(``{"time_s", "best_cost_m", "iteration"}`` per improvement); ``iterations`` the
iteration at which the final best was first seen; ``info`` holds the planner,
versions, budget, what terminated it, counts of checks and states.

The workarounds for the 2.0 bindings' behaviour and the measured costs of the
checks are in docs/ompl.md.
"""

from __future__ import annotations

import math
import re
import time

import numpy as np

from .collision import _P_CEIL, _certify_kernel, _under_ceiling_one, _value_one
from .terrain import t_height
from .terrain.jit import for_data, generic_kernel
from .planning import PlanResult, _no_path, register_planner

__all__ = [
    "OMPL_PLANNERS", "OmplNotInstalledError", "INSTALL_HINT", "ompl_available", "ompl_planner_names",
    "resolve_planner_name", "plan_ompl",
]

INSTALL_HINT = "install the ompl extra: pip install 'acoplan[ompl]'"

# registry suffix -> (OMPL class in ompl.geometric, description)
#: the anytime optimal planners the benchmark runs as reference rows by default
_REFERENCE = ("rrtstar", "bitstar")
OMPL_PLANNERS: dict[str, tuple[str, str]] = {
    "rrtstar": ("RRTstar", "OMPL RRT* (anytime, asymptotically optimal) on the scenario's clearance model"),
    "bitstar": ("BITstar", "OMPL BIT*, Batch Informed Trees (anytime, asymptotically optimal)"),
    "informedrrtstar": ("InformedRRTstar", "OMPL Informed RRT* (anytime, asymptotically optimal)"),
    "sorrtstar": ("SORRTstar", "OMPL Sorted RRT* (anytime, asymptotically optimal)"),
    "aorrtc": ("AORRTC", "OMPL AORRTC, asymptotically optimal RRT-Connect (anytime)"),
    "rrtconnect": ("RRTConnect", "OMPL RRT-Connect: first solution, not optimising"),
    "prmstar": ("PRMstar", "OMPL PRM* (multi-threaded roadmap: not reproducible)"),
    "fmt": ("FMT", "OMPL FMT*: a fixed number of samples (planner_options NumSamples)"),
    "bfmt": ("BFMT", "OMPL bidirectional FMT*"),
}

# OMPL planners (C++) that ompl 2.0.1's Python bindings do not expose: named in the error.
_UNBOUND = {
    "lbtrrt": "LBTRRT", "abitstar": "ABITstar", "aitstar": "AITstar", "eitstar": "EITstar",
    "eirmstar": "EIRMstar", "lazyprm": "LazyPRM", "lazyprmstar": "LazyPRMstar", "lazylbtrrt": "LazyLBTRRT",
    "lazyrrt": "LazyRRT", "trrt": "TRRT", "bitrrt": "BiTRRT", "rrtxstatic": "RRTXstatic",
    "rrtsharp": "RRTsharp", "spars": "SPARS", "spars2": "SPARStwo", "sparstwo": "SPARStwo", "est": "EST",
    "biest": "BiEST", "projest": "ProjEST", "sbl": "SBL", "stride": "STRIDE", "pdst": "PDST",
    "cforest": "CForest", "lazyinformedrrtstar": "LazyInformedRRTstar", "qrrt": "QRRT", "qmp": "QMP",
}
_ALIASES = {"fmtstar": "fmt", "bfmtstar": "bfmt"}
# Planners that call the termination condition from a second thread (see _solve).
_THREADED = frozenset({"PRM", "PRMstar"})
# OMPL plans in kilometres: AORRTC (ompl 2.0.1) segfaults in state spaces whose
# extent is a few hundred units or more ("AOXRRTConnect: Failed to find any
# neighbours for a state"), which a 10 km world in metres is. Every other planner
# here is scale-invariant; states are converted to metres for every check.
_UNIT_M = 1000.0
# Planner options given in metres (m^power) and passed to OMPL in its kilometres.
_LENGTH_OPTIONS = {"range": 1, "freespacevolume": 3}
#: an integer option whose name has one of these is a count (of samples, of a batch's samples, ...)
_COUNT_WORDS = ("num", "samples", "batch", "neighbors", "neighbours")
# BITstar.getPlannerData leaks the SpaceInformation in C++ (nanobind then reports it
# at exit), so BIT*'s info["states"] is None.
_PLANNER_DATA_LEAKS = frozenset({"BITstar"})


class OmplNotInstalledError(ImportError):
    """An OMPL planner was called but the ``ompl`` package cannot be imported."""


def _import_ompl():
    try:
        from ompl import base as ob  # noqa: F401
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:  # not installed, or a broken install
        raise OmplNotInstalledError(
            f"the OMPL planners need the 'ompl' package, which cannot be imported ({exc}); {INSTALL_HINT}"
        ) from exc
    return ob, og, ou


def ompl_available() -> bool:
    """Can the ``ompl`` package be imported?"""
    try:
        _import_ompl()
    except OmplNotInstalledError:
        return False
    return True


def _ompl_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ompl")
    except PackageNotFoundError:  # pragma: no cover - ompl importable without metadata
        return "unknown"


def ompl_planner_names() -> list[str]:
    """The geometric planner classes the installed ompl bindings expose (e.g. 'RRTstar')."""
    ob, og, _ = _import_ompl()
    out = []
    for name in dir(og):
        obj = getattr(og, name)
        if isinstance(obj, type) and issubclass(obj, ob.Planner) and obj is not ob.Planner:
            out.append(name)
    return sorted(out)


def _normalise(name: str) -> str:
    key = name.strip().lower().replace("*", "star")
    if key.startswith("ompl-") or key.startswith("ompl_"):
        key = key[5:]
    key = re.sub(r"[\s_\-]", "", key)
    return _ALIASES.get(key, key)


def resolve_planner_name(name: str) -> str:
    """The OMPL class name for a user's planner name ("PRM*" -> "PRMstar"), or a ValueError."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"planner_name must be a non-empty string, got {name!r}")
    avail = ompl_planner_names()
    by_key = {_normalise(n): n for n in avail}
    key = _normalise(name)
    if key in by_key:
        return by_key[key]
    if key in _UNBOUND:
        raise ValueError(
            f"OMPL planner {name!r} ({_UNBOUND[key]}) is not exposed by the installed ompl {_ompl_version()} "
            f"Python bindings; available: {', '.join(avail)}")
    raise ValueError(f"unknown OMPL planner {name!r}; available: {', '.join(avail)} "
                     "(case-insensitive, '*' may stand for 'star')")


# ----------------------------------------------------------------------------- checks
# box layout: clearance, resolution, size x, y, z
@generic_kernel
def _point_free(x, y, z, data, box, prm, gloc, reach, cap):
    """ClearanceModel.points_free for one point, and inside the world box."""
    # the box with check_path's 1e-6 m tolerance (states come back from kilometres)
    if not (-1e-6 <= x <= box[2] + 1e-6 and -1e-6 <= y <= box[3] + 1e-6 and -1e-6 <= z <= box[4] + 1e-6):
        return False
    c = box[0]
    if z - t_height(data, x, y) > prm[_P_CEIL]:  # above the ceiling above ground (inf: none)
        return False
    return _value_one(data, x, y, z, c, prm, gloc, reach, cap) >= c


@generic_kernel
def _segment_free(ax, ay, az, bx, by, bz, data, box, prm, gloc, reach, cap):
    """ClearanceModel.segments_free for one segment (certified)."""
    a = np.empty((1, 3))
    b = np.empty((1, 3))
    a[0, 0] = ax
    a[0, 1] = ay
    a[0, 2] = az
    b[0, 0] = bx
    b[0, 1] = by
    b[0, 2] = bz
    va = np.full(1, -np.inf)
    vb = np.full(1, -np.inf)
    # exact_ends is False, typed as a run-time bool (box[0], the clearance, is never negative): a
    # literal False would compile a second specialisation of the whole certification chain
    ok = _certify_kernel(data, a, b, va, vb, box[0] < 0.0, box[0], box[1], prm, gloc, reach, cap)
    if ok[0] and prm[_P_CEIL] < np.inf:  # the ceiling above ground (ClearanceModel.segments_free's second pass)
        return _under_ceiling_one(data, a, b, box[1], prm, gloc, reach, np.int64(0), np.empty((128, 8)))
    return ok[0]


def _kernel_args(model, size):
    """The arguments ClearanceModel.values / segments_free pass to the kernels, packed."""
    box = np.array([model.clearance_m, model.resolution_m, size[0], size[1], size[2]], dtype=np.float64)
    return (model.terrain.data, box) + tuple(model._args())


def _make_checks(model, size, fast: bool):
    """(point_ok(x, y, z), segment_ok(a..., b...)) Python callables."""
    if fast:
        args = _kernel_args(model, size)
        point_free = for_data(_point_free, model.terrain.data)
        segment_free = for_data(_segment_free, model.terrain.data)

        def point_ok(x, y, z):
            return point_free(x, y, z, *args)

        def segment_ok(ax, ay, az, bx, by, bz):
            return segment_free(ax, ay, az, bx, by, bz, *args)

        return point_ok, segment_ok
    hi = np.asarray(size, dtype=float) + 1e-6

    def point_ok(x, y, z):
        if not (-1e-6 <= x <= hi[0] and -1e-6 <= y <= hi[1] and -1e-6 <= z <= hi[2]):
            return False
        return bool(model.points_free(np.array([[x, y, z]]))[0])

    def segment_ok(ax, ay, az, bx, by, bz):
        return bool(model.segments_free(np.array([[ax, ay, az]]), np.array([[bx, by, bz]]))[0])

    return point_ok, segment_ok


# ----------------------------------------------------------------------------- planning
def _polyline_length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def _apply_planner_options(planner, options: dict) -> dict:
    setters = {n[3:].lower(): n for n in dir(planner) if n.startswith("set") and len(n) > 3}
    applied = {}
    for key, val in options.items():
        k = str(key)
        k = k[3:] if k.lower().startswith("set") and k[3:].lower() in setters else k
        name = setters.get(k.lower())
        if name is None or name in ("setProblemDefinition", "setName"):
            raise ValueError(f"{planner.getName()}: unknown planner option {key!r}; available: "
                             f"{', '.join(sorted(s[3:] for s in setters.values() if s not in ('setProblemDefinition', 'setName')))}")
        opt = name[3:].lower()
        power = _LENGTH_OPTIONS.get(opt, 0)
        getter = getattr(planner, "get" + name[3:], None)
        try:
            current = getter() if callable(getter) else None
        except Exception:  # (a getter that needs arguments, or none)
            current = None
        where = f"{planner.getName()}: option {key!r}={val!r}"
        numeric = isinstance(current, (int, float)) and not isinstance(current, bool)
        if numeric and isinstance(val, (bool, np.bool_)):
            raise ValueError(f"{where}: a number is wanted, not a boolean")
        if isinstance(val, (int, float, np.integer, np.floating)) and not isinstance(val, (bool, np.bool_)):
            if not math.isfinite(float(val)):
                raise ValueError(f"{where}: must be finite")
            if power and not float(val) > 0.0:
                raise ValueError(f"{where}: must be a positive length in metres")
            if "bias" in opt and not 0.0 <= float(val) <= 1.0:
                raise ValueError(f"{where}: must be a probability in [0, 1]")
            if numeric and isinstance(current, int) and any(w in opt for w in _COUNT_WORDS) and not float(val) >= 1:
                # (0 samples per batch: BIT* ran 500 000 iterations to "no path"; an outside sweep)
                raise ValueError(f"{where}: must be a count of at least 1")
        try:
            getattr(planner, name)(val / _UNIT_M**power if power else val)
        except TypeError as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            want = f" ({type(current).__name__} wanted)" if current is not None else ""
            raise ValueError(f"{where} rejected{want}: {first}") from None
        if numeric and callable(getter):
            # OMPL's setters keep what they are given or clamp it silently: read it back
            got = float(getter()) * (_UNIT_M**power if power else 1.0)
            if not math.isclose(got, float(val), rel_tol=1e-9, abs_tol=1e-12):
                raise ValueError(f"{where} not taken: the planner kept {got!r}")
        applied[name[3:]] = val
    return applied


def _check_options(time_s, max_iterations, simplify_s):
    if time_s is not None:
        if isinstance(time_s, bool) or not isinstance(time_s, (int, float)) or not (time_s > 0 and math.isfinite(time_s)):
            raise ValueError(f"time_s must be a positive number of seconds or None, got {time_s!r}")
    if max_iterations is not None:
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
            raise ValueError(f"max_iterations must be an integer >= 1 or None, got {max_iterations!r}")
    if time_s is None and max_iterations is None:
        raise ValueError("give time_s or max_iterations (or both): the planner needs a budget")
    if isinstance(simplify_s, bool) or not isinstance(simplify_s, (int, float)) or not simplify_s > 0:
        raise ValueError(f"simplify_s must be a positive number of seconds, got {simplify_s!r}")


def _check_flags(**flags):
    for name, v in flags.items():
        if not isinstance(v, (bool, np.bool_)):
            raise TypeError(f"{name} must be True or False, got {v!r}")


def plan_ompl(problem, ompl_name: str, seed=None, *, registry_name: str | None = None, time_s: float | None = 1.0,
              max_iterations: int | None = None, simplify: bool = True, simplify_s: float = 1.0,
              planner_options: dict | None = None, fast_checks: bool = True, verbose: bool = False) -> PlanResult:
    """Plan start -> goal with the OMPL geometric planner ``ompl_name`` (see the module docstring).

    ``problem`` is an :class:`acoplan.world.Problem` (or a Scenario: its world's query)."""
    from .world import Problem, world_for

    if not isinstance(problem, Problem):
        problem = Problem(world_for(problem), problem)
    scenario = problem.scenario
    ob, og, ou = _import_ompl()
    cls_name = resolve_planner_name(ompl_name)
    _check_options(time_s, max_iterations, simplify_s)
    _check_flags(simplify=simplify, fast_checks=fast_checks, verbose=verbose)
    if planner_options is not None and not isinstance(planner_options, dict):
        raise TypeError(f"planner_options must be a dict of OMPL planner settings, got "
                        f"{type(planner_options).__name__}")
    if cls_name in _THREADED and (max_iterations is not None or time_s is None):
        raise ValueError(f"{cls_name} grows its roadmap in a second thread: it takes a time budget only "
                         f"(time_s, not max_iterations)")
    planner_options = dict(planner_options or {})
    name = registry_name or f"ompl-{cls_name.lower()}"

    t_model = time.perf_counter()
    model = problem.model
    size = scenario.size
    start, goal = scenario.start, scenario.goal
    point_ok, segment_ok = _make_checks(model, size, bool(fast_checks))
    point_ok(*start)  # compile / load the kernels outside the budget
    segment_ok(*start, *goal)
    graph_time = time.perf_counter() - t_model

    rng = np.random.default_rng(seed)
    ompl_seed = int(rng.integers(1, 2**31 - 1))  # OMPL ignores a seed of 0
    info = {"ompl_planner": cls_name, "ompl_version": _ompl_version(), "time_budget_s": time_s,
            "max_iterations": None if max_iterations is None else int(max_iterations), "ompl_seed": ompl_seed,
            "fast_checks": bool(fast_checks)}
    t0 = time.perf_counter()
    if segment_ok(*start, *goal):
        path = np.vstack([start, goal])
        return PlanResult(path, float(np.linalg.norm(goal - start)), "success",
                          "the straight segment start->goal is free (no OMPL run)", name,
                          time_s=time.perf_counter() - t0, graph_time_s=graph_time, seed=seed,
                          info={**info, "terminated_by": "straight-line", "states": 0})
    for label, p in (("start", start), ("goal", goal)):
        if not point_ok(*p):
            return _no_path(name, f"the {label} {p.tolist()} is not free in the clearance model",
                            time_s=time.perf_counter() - t0, graph_time_s=graph_time, seed=seed, info=info)

    silenced = not verbose
    ou.noOutputHandler()  # the seed message below is always suppressed
    try:
        ou.RNG.setSeed(ompl_seed)
        if not silenced:
            ou.restorePreviousOutputHandler()
        res = _solve(ob, og, model, name, cls_name, seed, start, goal, size, point_ok, segment_ok,
                     time_s, max_iterations, simplify, simplify_s, planner_options, info, t0, graph_time)
    finally:
        if silenced:
            ou.restorePreviousOutputHandler()
    return res


def _z_band(model, size, start, goal) -> tuple[float, float]:
    """The heights where a valid state can be: a free point is at least the clearance above the
    ground below it (the vertical gap bounds the distance from above) and, under a ceiling, at most
    max_agl_m above it, so z lies in [min h + clearance, max h + max_agl_m] over the world's footprint
    (rigorous height bounds). OMPL samples there: under a ceiling that band is a small part of the box."""
    top = float(size[2])
    try:
        h_lo, h_hi = model.terrain.height_range(0.0, float(size[0]), 0.0, float(size[1]), tol_m=5.0)
    except (NotImplementedError, ValueError):
        return 0.0, top
    lo = max(0.0, h_lo + model.clearance_m)
    hi = top if model.max_agl_m is None else min(top, h_hi + model.max_agl_m)
    lo = min(lo, float(start[2]), float(goal[2]))
    hi = max(hi, float(start[2]), float(goal[2]))
    return (lo, hi) if lo < hi else (0.0, top)


def _solve(ob, og, model, name, cls_name, seed, start, goal, size, point_ok, segment_ok, time_s,
           max_iterations, simplify, simplify_s, planner_options, info, t0, graph_time) -> PlanResult:
    counts = [0, 0]  # state checks, motion checks

    u = _UNIT_M

    def valid(state):
        counts[0] += 1
        return point_ok(state[0] * u, state[1] * u, state[2] * u)

    class _Motion(ob.MotionValidator):
        def checkMotion(self, a, b):
            counts[1] += 1
            return segment_ok(a[0] * u, a[1] * u, a[2] * u, b[0] * u, b[1] * u, b[2] * u)

    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    z_lo, z_hi = _z_band(model, size, start, goal)
    info["z_band_m"] = [z_lo, z_hi]
    for i in range(3):
        bounds.setLow(i, 0.0 if i < 2 else z_lo / u)
        bounds.setHigh(i, float(size[i]) / u if i < 2 else z_hi / u)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(valid)
    # The bindings make a MotionValidator keep the SpaceInformation it is built with
    # alive, and si keeps its validator: built on si that cycle runs through C++, the
    # garbage collector cannot see it, and nanobind reports it as leaked at exit. The
    # base class only stores that pointer (our checkMotion never uses it), so a
    # second SpaceInformation over the same space breaks the cycle.
    si.setMotionValidator(_Motion(ob.SpaceInformation(space)))
    si.setup()
    s_start = space.allocState()
    s_goal = space.allocState()
    for i in range(3):
        s_start[i] = float(start[i]) / u
        s_goal[i] = float(goal[i]) / u
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(s_start, s_goal)
    objective = ob.PathLengthOptimizationObjective(si)
    pdef.setOptimizationObjective(objective)
    planner = getattr(og, cls_name)(si)
    info["planner_options"] = _apply_planner_options(planner, planner_options)
    if model.max_agl_m is not None and hasattr(planner, "setRange") and \
            not any(k.lower() == "range" for k in info["planner_options"]):
        # Under a ceiling the free space is a band (max_agl_m - clearance) thick that follows the
        # relief: OMPL's default step (a fifth of the box's extent: 2 km here) almost never fits
        # in it, so tree planners take steps of a few band thicknesses unless told otherwise.
        step_m = 4.0 * max(model.max_agl_m - model.clearance_m, 1.0)
        planner.setRange(step_m / u)
        info["range_m"] = step_m
    planner.setProblemDefinition(pdef)
    planner.setup()

    has_best = hasattr(planner, "bestCost")
    has_iters = hasattr(planner, "numIterations")
    info["iteration_source"] = "numIterations" if has_iters else "termination_checks"
    trace: list[tuple[float, float, int | None]] = []
    state = {"checks": 0, "best": math.inf, "n_sol": 0, "why": "planner"}
    t_solve = time.perf_counter()
    deadline = math.inf if time_s is None else t_solve + float(time_s)
    cap = math.inf if max_iterations is None else int(max_iterations)

    # The termination callback reaches the planner through ``box``, emptied after the
    # solve: some planners (AORRTC) keep the termination condition, and a callback
    # holding the planner would then be a reference cycle through C++ (see above).
    box = {"planner": planner, "pdef": pdef}

    def current_iteration():
        return int(box["planner"].numIterations()) if has_iters else state["checks"]

    def observe():
        if has_best:
            c = box["planner"].bestCost().value() * u
        else:
            pd_ = box["pdef"]
            n = pd_.getSolutionCount()
            if n == state["n_sol"] or not pd_.hasExactSolution():
                return
            state["n_sol"] = n
            c = pd_.getSolutionPath().length() * u
        if c < state["best"] and math.isfinite(c):
            state["best"] = c
            trace.append((time.perf_counter() - t_solve, float(c),
                          int(box["planner"].numIterations()) if has_iters else None))

    def stop():
        state["checks"] += 1
        observe()
        if current_iteration() >= cap:
            state["why"] = "iterations"
            return True
        if time.perf_counter() >= deadline:
            state["why"] = "time"
            return True
        return False

    if cls_name in _THREADED:
        # A Python termination condition deadlocks these (it is evaluated from the
        # roadmap thread too): OMPL's own timer, no anytime trace, no iteration cap.
        ptc = ob.timedPlannerTerminationCondition(float(time_s))
        state["why"] = "time"
    else:
        ptc = ob.PlannerTerminationCondition(stop)
    try:
        status = planner.solve(ptc)
    finally:
        iterations_run = None if cls_name in _THREADED else current_iteration()
        box.clear()
        del ptc
    solve_s = time.perf_counter() - t_solve
    if pdef.hasExactSolution():
        # planners that publish only at the end (or after the last check)
        c = pdef.getSolutionPath().length() * u
        if c < state["best"]:
            state["best"] = c
            trace.append((solve_s, float(c), int(planner.numIterations()) if has_iters else None))
    n_states = None
    if cls_name not in _PLANNER_DATA_LEAKS:
        pd = ob.PlannerData(si)
        planner.getPlannerData(pd)
        n_states = int(pd.numVertices())
        del pd
    info.update({"terminated_by": state["why"], "iterations_run": iterations_run, "states": n_states,
                 "ompl_status": str(status), "solve_s": solve_s})
    history = tuple({"time_s": t, "best_cost_m": c, "iteration": it} for t, c, it in trace)
    it_best = trace[-1][2] if trace else None

    def counts_info():
        info["state_checks"], info["motion_checks"] = counts

    if not pdef.hasExactSolution():
        counts_info()
        st = status.getStatus()
        T = ob.PlannerStatus.PlannerStatusType
        budget = "/".join(x for x in (f"{time_s} s" if time_s is not None else "",
                                      f"{max_iterations} iterations" if max_iterations is not None else "") if x)
        if st in (T.INVALID_START, T.INVALID_GOAL, T.UNRECOGNIZED_GOAL_TYPE, T.CRASH, T.ABORT, T.UNKNOWN):
            return PlanResult(np.zeros((0, 3)), math.inf, "error", f"{cls_name}: OMPL status {status}", name,
                              history=history, time_s=time.perf_counter() - t0, graph_time_s=graph_time,
                              seed=seed, info=info)
        extra = ""
        if pdef.hasApproximateSolution():
            gap = pdef.getSolutionDifference() * u
            extra = (f"; its best approximate path ends {gap:.1f} m from the goal" if gap >= 0.05 else
                     f"; its best approximate path ends {gap:.2g} m from the goal, but OMPL did not report it as "
                     f"an exact solution")
        runs = f"ran {iterations_run} iterations, " if iterations_run is not None else ""
        return _no_path(name, f"{cls_name} found no path to the goal within the budget ({budget}, "
                              f"{runs}status {status}){extra}",
                        history=history, time_s=time.perf_counter() - t0, graph_time_s=graph_time, seed=seed,
                        info=info)

    path_g = pdef.getSolutionPath()
    info["planner_best_m"] = float(path_g.length()) * u
    t_simp = time.perf_counter()
    if simplify:
        ps = og.PathSimplifier(si, pdef.getGoal(), objective)
        ps.simplify(path_g, ob.timedPlannerTerminationCondition(float(simplify_s)), True)
        del ps
    info["simplify_s"] = time.perf_counter() - t_simp
    info["simplified"] = bool(simplify)
    p = np.array([[s[0] * u, s[1] * u, s[2] * u] for s in path_g.getStates()], dtype=float)
    counts_info()
    del path_g

    def fail(msg):
        return PlanResult(np.zeros((0, 3)), math.inf, "error", msg, name, history=history,
                          time_s=time.perf_counter() - t0, graph_time_s=graph_time, seed=seed, info=info)

    if len(p) < 2 or np.linalg.norm(p[0] - start) > 1e-6 or np.linalg.norm(p[-1] - goal) > 1e-6:
        return fail(f"{cls_name} returned a path that does not run start->goal "
                    f"({len(p)} states; ends {p[-1].round(3).tolist() if len(p) else None})")
    p[0] = start
    p[-1] = goal
    inside = bool(((p >= -1e-6) & (p <= size + 1e-6)).all())
    p = np.clip(p, 0.0, size)  # round-off of the km -> m conversion at the bounds; verified below
    seg_ok = model.segments_free(p[:-1], p[1:])
    if not inside or not seg_ok.all():
        bad = int(np.flatnonzero(~seg_ok)[0]) if not seg_ok.all() else -1
        return fail(f"{cls_name} returned a path that fails re-verification: "
                    + ("it leaves the world box" if not inside else
                       f"segment {bad} {p[bad].round(1).tolist()} -> {p[bad + 1].round(1).tolist()} is not free"))
    info["path_states"] = int(len(p))
    length = _polyline_length(p)
    runs = f"{iterations_run} iterations" if iterations_run is not None else "a roadmap"
    msg = (f"{cls_name}: best of {runs} in {solve_s:.2f} s (stopped by {state['why']})"
           + (f", simplified {info['planner_best_m']:.1f} -> {length:.1f} m" if simplify else ""))
    return PlanResult(p, length, "success", msg, name, iterations=it_best, history=history,
                      time_s=time.perf_counter() - t0, graph_time_s=graph_time, seed=seed, info=info)


# ----------------------------------------------------------------------------- registry
def _make(suffix: str, cls_name: str, description: str):
    reg = f"ompl-{suffix}"

    def planner(problem, seed=None, time_s: float | None = 1.0,
                max_iterations: int | None = None, simplify: bool = True, simplify_s: float = 1.0,
                planner_options: dict | None = None, fast_checks: bool = True, verbose: bool = False) -> PlanResult:
        return plan_ompl(problem, cls_name, seed, registry_name=reg, time_s=time_s, max_iterations=max_iterations,
                         simplify=simplify, simplify_s=simplify_s, planner_options=planner_options,
                         fast_checks=fast_checks, verbose=verbose)

    planner.__name__ = "_ompl_" + suffix
    planner.__doc__ = description
    return register_planner(reg, description + " (needs the ompl extra)", deterministic=False, anytime=True,
                            family="ompl", benchmark="reference" if suffix in _REFERENCE else "optional")(planner)


for _suffix, (_cls, _desc) in OMPL_PLANNERS.items():
    globals()["_ompl_" + _suffix] = _make(_suffix, _cls, _desc)


@register_planner("ompl", "Any OMPL geometric planner by name: plan(sc, 'ompl', planner_name='PRM*') "
                          "(needs the ompl extra)", deterministic=False, anytime=True, family="ompl")
def _ompl_generic(problem, seed=None, planner_name: str | None = None,
                  time_s: float | None = 1.0, max_iterations: int | None = None, simplify: bool = True,
                  simplify_s: float = 1.0, planner_options: dict | None = None, fast_checks: bool = True,
                  verbose: bool = False) -> PlanResult:
    """Any OMPL geometric planner by name."""
    _import_ompl()
    if planner_name is None:
        raise ValueError("the 'ompl' planner needs planner_name=..., e.g. 'RRTstar', 'PRM*', 'KPIECE1'; "
                         f"available: {', '.join(ompl_planner_names())}")
    return plan_ompl(problem, planner_name, seed, registry_name="ompl", time_s=time_s,
                     max_iterations=max_iterations, simplify=simplify, simplify_s=simplify_s,
                     planner_options=planner_options, fast_checks=fast_checks, verbose=verbose)
