"""acoplan: 3D UAV path planning on peak-model terrain.

The backend API::

    import acoplan
    sc = acoplan.Scenario.load("simple")
    res = acoplan.plan(sc, "astar", seed=0)
    res.path, res.length_m, res.status, res.message
    acoplan.planners()

    world = acoplan.world_for(sc)              # built once, shared by every query on it
    world.plan("astar", start_m=(500, 400, 300))
"""

from ._kernel_cache import ensure_fresh as _ensure_fresh_cache

_ensure_fresh_cache()

from .collision import ClearanceModel, FclTerrain, PathCheck, check_path  # noqa: E402
from .planning import (PlannerInfo, PlanResult, PlanStatus, load_plugin, plan, planner_info,  # noqa: E402
                       planners, register_planner)
from .scenario import Scenario, ScenarioError  # noqa: E402
from .terrain import PeakTerrain, Terrain, TerrainModel  # noqa: E402
from .world import Problem, World, world_for  # noqa: E402
from . import plots  # noqa: E402  (matplotlib is imported on first use)
from . import export, waypoints  # noqa: E402  (mission files; waypoints an autopilot can fly)

__all__ = [
    "Scenario",
    "ScenarioError",
    "Terrain",
    "TerrainModel",
    "PeakTerrain",
    "World",
    "Problem",
    "world_for",
    "PlanResult",
    "PlanStatus",
    "PlannerInfo",
    "plan",
    "planners",
    "planner_info",
    "register_planner",
    "load_plugin",
    "check_path",
    "PathCheck",
    "ClearanceModel",
    "FclTerrain",
]
__version__ = "0.1.0"
