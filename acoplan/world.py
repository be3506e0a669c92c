"""A world built once and queried many times.

A :class:`World` holds what a scenario's terrain, extent, cells and clearance
determine: the clearance model, the grid's node clearances, and the search
graphs' certified edge masks (the 26-grid, and the layered graph per
layering axis, travel direction and window). A :class:`Problem` is one query
against it: a start, a goal, the vehicle. Attaching a query to a built graph
joins start and goal to nearby nodes by certified segments and copies
nothing, so a replan from a new start costs the links and the search.

Worlds are shared by content, not by object identity: :func:`world_for` keys
them on the terrain's identity, the world box, the cells and the clearance, so
``scenario.replace(start_m=...)`` (or ``goal_m``) finds the world already built.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, OrderedDict
from dataclasses import dataclass, field

import numpy as np

from .collision import ClearanceModel, PathCheck, check_path
from .grid import (GraphCore, Grid, SearchGraph, attach, build_grid_nodes, core_columns, grid26_core, grid_shape,
                   layered_core, layering)
from .scenario import Scenario, ScenarioError

__all__ = ["World", "Problem", "world_for", "DEFAULT_MAX_NODES", "clear_worlds"]

#: Largest grid built without being asked for more (``World(max_nodes=...)``): about 100 bytes a
#: node for the node values and both graphs' edge masks, so some 2 GB; the planners' per-run
#: arrays add up to ~50 bytes a node.
DEFAULT_MAX_NODES = 20_000_000
#: bytes a grid node costs once the grid and both search graphs are built
BYTES_PER_NODE = 8 + 1 + 26 + 25


_WARMUP_CHECKED = False


def _background_warmup() -> None:
    """On the first world of a process: with a cold kernel cache, compile the rest in the background
    while this process compiles what it calls (acoplan.warmup)."""
    global _WARMUP_CHECKED
    if not _WARMUP_CHECKED:
        _WARMUP_CHECKED = True
        from .warmup import start_background

        start_background()


class World:
    """Terrain, clearance model, grid and graph cores of one world, built lazily and once.

    Parameters
    ----------
    scenario : Scenario
        Any scenario of the world; only its terrain, world box, cells and
        clearance matter (the mission is the query's business).
    max_nodes : int
        Refuse (``ScenarioError`` naming ``world.cell_m``) to build a grid with
        more nodes than this; the message says which cell size would fit.

    Attributes
    ----------
    key : the tuple worlds are shared by
    builds : Counter of what was built ("model", "grid", "grid26", "layered"); a replan that
        reuses the world adds nothing here
    build_time_s : dict of build times per item
    """

    def __init__(self, scenario: Scenario, max_nodes: int = DEFAULT_MAX_NODES):
        if not isinstance(scenario, Scenario):
            raise TypeError(f"World needs a Scenario, got {type(scenario).__name__}")
        if isinstance(max_nodes, bool) or not isinstance(max_nodes, (int, np.integer)) or max_nodes < 1:
            raise ValueError(f"max_nodes must be a positive integer, got {max_nodes!r}")
        _background_warmup()
        self.scenario = scenario
        self.terrain = scenario.terrain
        self.size_m = np.array(scenario.world.size_m, dtype=float)
        self.cell_m = np.array(scenario.world.cell_m, dtype=float)
        self.clearance_m = float(scenario.clearance_m)
        self.max_agl_m = scenario.vehicle.max_agl_m
        self.max_nodes = int(max_nodes)
        self.key = world_key(scenario)
        self.shape = grid_shape(self.size_m, self.cell_m)
        self.builds: Counter = Counter()
        self.build_time_s: dict = {}
        self._model: ClearanceModel | None = None
        self._grid: Grid | None = None
        self._cores: dict = {}
        self._lock = threading.RLock()

    # -- sizes ----------------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def check_size(self) -> None:
        """Refuse a grid larger than ``max_nodes`` before allocating anything for it."""
        n = self.n_nodes
        if n <= self.max_nodes:
            return
        # the cubic cell that fits: (size / c + 1) products <= max_nodes
        scale = (n / self.max_nodes) ** (1.0 / 3.0)
        fit = [float(c * scale) for c in self.cell_m]
        for _ in range(60):
            if int(np.prod(grid_shape(self.size_m, fit), dtype=np.int64)) <= self.max_nodes:
                break
            fit = [c * 1.02 for c in fit]
        fits = ", ".join(f"{c:.4g}" for c in fit)
        raise ScenarioError(
            f"{self.scenario.source}: world.cell_m: a grid of {self.shape[0]} x {self.shape[1]} x {self.shape[2]} "
            f"= {n:,} nodes (about {n * BYTES_PER_NODE / 2**30:.1f} GiB) exceeds the limit of {self.max_nodes:,} "
            f"nodes; cell_m = [{fits}] would fit (or raise the limit: World(scenario, max_nodes=...))")

    # -- lazily built parts -----------------------------------------------------------------------
    def _timed(self, what: str, fn):
        t = time.perf_counter()
        out = fn()
        self.build_time_s[what] = self.build_time_s.get(what, 0.0) + time.perf_counter() - t
        self.builds[what] += 1
        return out

    @property
    def model(self) -> ClearanceModel:
        """The certified clearance model (point and segment checks)."""
        with self._lock:
            if self._model is None:
                self._model = self._timed("model", lambda: ClearanceModel(self.terrain, self.size_m,
                                                                          self.clearance_m,
                                                                          max_agl_m=self.max_agl_m,
                                                                          cell_m=self.cell_m))
            return self._model

    @property
    def grid(self) -> Grid:
        """The grid's node clearances and traversability."""
        with self._lock:
            if self._grid is None:
                self.check_size()
                model = self.model
                self._grid = self._timed("grid", lambda: build_grid_nodes(model, self.size_m, self.cell_m))
            return self._grid

    def core(self, kind: str, axis: int | None = None, sign: int = 1, k: int = 2) -> GraphCore:
        """The edge mask of a graph kind ("grid26", or "layered" with its axis, sign and k)."""
        if kind == "grid26":
            key = ("grid26",)
        elif kind == "layered":
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
                raise TypeError(f"layered graph window k must be an integer, got {k!r}")
            if not 1 <= int(k) <= 8:
                raise ValueError(f"layered graph window k must be between 1 and 8, got {k}")
            if axis not in (0, 1, 2) or sign not in (1, -1):
                raise ValueError(f"layered core needs axis 0, 1 or 2 and sign +1 or -1, got {axis}, {sign}")
            key = ("layered", int(axis), int(sign), int(k))
        else:
            raise ValueError(f"unknown graph kind {kind!r} (use 'grid26' or 'layered')")
        with self._lock:
            core = self._cores.get(key)
            if core is None:
                grid = self.grid
                # edges another graph of this world certified already are taken from it
                known = {}
                for other in self._cores.values():
                    known.update(core_columns(other))
                if kind == "grid26":
                    core = self._timed("grid26", lambda: grid26_core(grid, known))
                else:
                    core = self._timed("layered", lambda: layered_core(grid, int(axis), int(sign), int(k), known))
                self._cores[key] = core
            return core

    def graph(self, kind: str, start, goal, k: int = 2, axis: int | None = None) -> SearchGraph:
        """The search graph of one query (start and goal attached to the world's graph)."""
        if kind == "layered":
            ax, sign = layering(self.grid, start, goal, axis)
            core = self.core("layered", ax, sign, k)
        else:
            core = self.core(kind)
        return attach(core, start, goal)

    # -- queries ------------------------------------------------------------------------------------
    def problem(self, start_m=None, goal_m=None, scenario: Scenario | None = None) -> "Problem":
        """A query on this world: the base scenario with a new start and/or goal (validated)."""
        sc = scenario or self.scenario
        changes = {}
        if start_m is not None:
            changes["start_m"] = _point(start_m, "start_m")
        if goal_m is not None:
            changes["goal_m"] = _point(goal_m, "goal_m")
        if changes:
            sc = sc.replace(**changes)
        if world_key(sc) != self.key:
            raise ValueError("the scenario's terrain, world box, cells, clearance or ceiling differ from this world's")
        return Problem(self, sc)

    def plan(self, planner: str, start_m=None, goal_m=None, seed: int | None = 0, **options):
        """Plan on this world from ``start_m`` to ``goal_m`` (default: the scenario's)."""
        from .planning import plan

        return plan(self.problem(start_m, goal_m), planner, seed=seed, **options)

    def check_path(self, path, spacing_m: float = 5.0) -> PathCheck:
        """:func:`acoplan.check_path` against this world's model."""
        return check_path(self.scenario, path, spacing_m=spacing_m, model=self.model)

    def __repr__(self) -> str:
        built = ", ".join(f"{k} x{v}" for k, v in self.builds.items()) or "nothing yet"
        return (f"World({self.scenario.name!r}, {self.shape[0]}x{self.shape[1]}x{self.shape[2]} nodes, "
                f"cell {self.cell_m.tolist()} m, clearance {self.clearance_m:g} m; built: {built})")


def _point(p, name: str) -> tuple[float, float, float]:
    seq = p.tolist() if isinstance(p, np.ndarray) else p
    if isinstance(seq, (str, bytes)) or not hasattr(seq, "__len__") or len(seq) != 3 or any(
            isinstance(v, (bool, np.bool_, str, bytes)) or not isinstance(v, (int, float, np.integer, np.floating))
            for v in seq):
        raise ValueError(f"{name} must be 3 numbers (metres), got {p!r}")
    try:
        a = np.asarray(seq, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be 3 numbers (metres), got {p!r}") from None
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ValueError(f"{name} must be 3 finite numbers (metres), got {p!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def world_key(scenario: Scenario) -> tuple:
    """What a world depends on: the terrain's identity, the world box, the cells, the clearance
    and the ceiling above ground."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be an acoplan.Scenario (Scenario.load(name or path)), got "
                        f"{type(scenario).__name__}")
    ceiling = scenario.vehicle.max_agl_m
    return (scenario.terrain.key, tuple(float(v) for v in scenario.world.size_m),
            tuple(float(v) for v in scenario.world.cell_m), float(scenario.clearance_m),
            None if ceiling is None else float(ceiling))


_WORLDS: "OrderedDict[tuple, World]" = OrderedDict()
_WORLDS_MAX = 4
_WORLDS_LOCK = threading.Lock()


def world_for(scenario: Scenario, max_nodes: int = DEFAULT_MAX_NODES) -> World:
    """The shared world of a scenario (the last few worlds are kept, by content)."""
    key = world_key(scenario)
    with _WORLDS_LOCK:
        w = _WORLDS.get(key)
        if w is not None and w.max_nodes == max_nodes:
            _WORLDS.move_to_end(key)
            return w
        w = World(scenario, max_nodes=max_nodes)
        _WORLDS[key] = w
        while len(_WORLDS) > _WORLDS_MAX:
            _WORLDS.popitem(last=False)
        return w


def clear_worlds() -> None:
    """Forget every shared world (their memory is freed once nothing else holds them)."""
    with _WORLDS_LOCK:
        _WORLDS.clear()


@dataclass(eq=False)
class Problem:
    """One query on a world: what a planner receives.

    Attributes
    ----------
    world : the :class:`World`
    scenario : the query's scenario (start, goal, vehicle; its world is ``world``'s)
    """

    world: World
    scenario: Scenario
    _graphs: dict = field(default_factory=dict, repr=False)

    @property
    def start(self) -> np.ndarray:
        return self.scenario.start

    @property
    def goal(self) -> np.ndarray:
        return self.scenario.goal

    @property
    def model(self) -> ClearanceModel:
        return self.world.model

    @property
    def grid(self) -> Grid:
        return self.world.grid

    def get(self, kind: str, k: int = 2, axis: int | None = None) -> SearchGraph:
        """The query's search graph of a kind (built on the world's core once per query)."""
        key = (kind, k if kind == "layered" else None, axis)
        g = self._graphs.get(key)
        if g is None:
            g = self.world.graph(kind, self.start, self.goal, k=k, axis=axis)
            self._graphs[key] = g
        return g

    graph = get

    def check_path(self, path, spacing_m: float = 5.0) -> PathCheck:
        return self.world.check_path(path, spacing_m)
