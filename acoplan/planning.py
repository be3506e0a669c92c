"""The backend API: ``plan(scenario, planner, seed)`` and the planner registry.

A planner is a function ``(scenario, seed, graphs, **options) -> PlanResult``
registered under a name. Graph construction is cached per scenario (and
graph parameters), so comparing planners on one scenario builds each graph
once.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .astar import astar_nodes
from .grid import SearchGraph, build_grid, grid26_graph, layered_graph
from .scenario import Scenario

__all__ = ["PlanResult", "plan", "planners", "register_planner", "GraphCache", "graph_for"]


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What a planner returns.

    Attributes
    ----------
    path : (N, 3) float array, metres; path[0] == start and path[-1] == goal
        (empty (0, 3) when no path was found)
    length_m : float (inf when no path)
    status : "success" or "infeasible" (no route exists on the planner's graph
        or none was found) or "error"
    message : human-readable detail
    planner : the registry name
    iterations : the optimal iteration (first iteration whose best-so-far equals
        the final best) for iterative planners, else None
    history : per-iteration records (dicts), empty for non-iterative planners
    time_s : wall-clock planning time, graph construction excluded (``graph_time_s``)
    seed : the seed the run was given
    info : planner-specific extras (nodes expanded, dead ends, ...)
    """

    path: np.ndarray
    length_m: float
    status: str
    message: str
    planner: str
    iterations: int | None = None
    history: tuple = ()
    time_s: float = 0.0
    graph_time_s: float = 0.0
    seed: int | None = None
    info: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "success"


PlannerFn = Callable[..., PlanResult]
_REGISTRY: dict[str, tuple[PlannerFn, str]] = {}


def register_planner(name: str, description: str = "") -> Callable[[PlannerFn], PlannerFn]:
    def deco(fn: PlannerFn) -> PlannerFn:
        _REGISTRY[name] = (fn, description or (fn.__doc__ or "").strip().splitlines()[0])
        return fn

    return deco


def planners() -> list[str]:
    """The planner names available to :func:`plan`."""
    _load_builtin()
    return sorted(_REGISTRY)


def planner_descriptions() -> dict[str, str]:
    _load_builtin()
    return {k: v[1] for k, v in sorted(_REGISTRY.items())}


def _load_builtin() -> None:
    # Planners living in other modules register themselves on import. The
    # OMPL planners are always registered; ompl itself is imported only when
    # one of them runs (it is the optional extra acoplan[ompl]).
    from . import aco, ompl_planners  # noqa: F401


class GraphCache:
    """Builds the grid and graphs of one scenario once, on demand."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self._grid = None
        self._graphs: dict = {}
        self.build_time_s: dict = {}

    @property
    def grid(self):
        if self._grid is None:
            t = time.perf_counter()
            self._grid = build_grid(self.scenario)
            self.build_time_s["grid"] = time.perf_counter() - t
        return self._grid

    def get(self, kind: str, k: int = 2) -> SearchGraph:
        key = (kind, k if kind == "layered" else None)
        if key not in self._graphs:
            grid = self.grid
            t = time.perf_counter()
            if kind == "grid26":
                g = grid26_graph(self.scenario, grid)
            elif kind == "layered":
                g = layered_graph(self.scenario, k=k, grid=grid)
            else:
                raise ValueError(f"unknown graph kind {kind!r} (use 'grid26' or 'layered')")
            self.build_time_s[key] = time.perf_counter() - t
            self._graphs[key] = g
        return self._graphs[key]


_CACHES: dict = {}


def graph_for(scenario: Scenario) -> GraphCache:
    """The shared graph cache of a scenario (kept for the last few scenarios)."""
    key = id(scenario)
    ent = _CACHES.get(key)
    if ent is None or ent[0] is not scenario:
        if len(_CACHES) >= 4:
            _CACHES.pop(next(iter(_CACHES)))
        ent = (scenario, GraphCache(scenario))
        _CACHES[key] = ent
    return ent[1]


def plan(scenario: Scenario | str, planner: str, seed: int | None = 0, **options) -> PlanResult:
    """Plan a path from the scenario's start to its goal.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a name/path for :meth:`Scenario.load`.
    planner : str
        One of :func:`planners`.
    seed : int, optional
        Seed for stochastic planners (a numpy Generator is made from it).
    **options
        Planner options (e.g. ``config=`` for the ACO planners, ``k=`` for the
        layered graph).
    """
    if isinstance(scenario, str):
        scenario = Scenario.load(scenario)
    _load_builtin()
    if planner not in _REGISTRY:
        raise ValueError(f"unknown planner {planner!r}; available: {', '.join(planners())}")
    fn = _REGISTRY[planner][0]
    accepted = [n for n, p in inspect.signature(fn).parameters.items()
                if n not in ("scenario", "seed", "graphs") and p.kind is not p.VAR_KEYWORD]
    takes_any = any(p.kind is p.VAR_KEYWORD for p in inspect.signature(fn).parameters.values())
    unknown = sorted(set(options) - set(accepted))
    if unknown and not takes_any:
        raise ValueError(f"planner {planner!r} has no option {unknown[0]!r} "
                         f"(its options: {', '.join(accepted) or 'none'})")
    cache = graph_for(scenario)
    return fn(scenario, seed=seed, graphs=cache, **options)


def _no_path(planner: str, message: str, **kw) -> PlanResult:
    return PlanResult(path=np.zeros((0, 3)), length_m=float("inf"), status="infeasible", message=message,
                      planner=planner, **kw)


def _astar_on(name: str, graph: SearchGraph, graph_time: float, seed) -> PlanResult:
    t = time.perf_counter()
    if graph.direct_ok:
        path = np.vstack([graph.start, graph.goal])
        return PlanResult(path, float(np.linalg.norm(graph.goal - graph.start)), "success",
                          "the straight segment start->goal is free", name, time_s=time.perf_counter() - t,
                          graph_time_s=graph_time, seed=seed, info={"expanded": 0})
    if len(graph.start_nodes) == 0:
        return _no_path(name, "no free grid node can be reached from the start by a free segment",
                        graph_time_s=graph_time, seed=seed)
    if len(graph.goal_nodes) == 0:
        return _no_path(name, "no free grid node reaches the goal by a free segment",
                        graph_time_s=graph_time, seed=seed)
    nodes, cost, expanded = astar_nodes(graph)
    dt = time.perf_counter() - t
    if not np.isfinite(cost):
        return _no_path(name, f"the goal is unreachable on the {graph.kind} graph ({expanded} nodes expanded)",
                        time_s=dt, graph_time_s=graph_time, seed=seed, info={"expanded": int(expanded)})
    path = graph.path_from_nodes(nodes)
    return PlanResult(path, float(cost), "success", f"optimal on the {graph.kind} graph", name, time_s=dt,
                      graph_time_s=graph_time, seed=seed, info={"expanded": int(expanded)})


@register_planner("astar", "A* on the 26-connected grid (the paper's baseline); optimal on that graph")
def _astar(scenario, seed=None, graphs: GraphCache | None = None):
    graphs = graphs or GraphCache(scenario)
    t = time.perf_counter()
    g = graphs.get("grid26")
    return _astar_on("astar", g, time.perf_counter() - t, seed)


@register_planner("astar-layered", "A* on the ACO's layered graph: no ACO on that graph can be shorter")
def _astar_layered(scenario, seed=None, graphs: GraphCache | None = None, k: int = 2):
    graphs = graphs or GraphCache(scenario)
    t = time.perf_counter()
    g = graphs.get("layered", k=k)
    return _astar_on("astar-layered", g, time.perf_counter() - t, seed)
