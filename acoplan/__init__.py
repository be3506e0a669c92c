"""acoplan: 3D UAV path planning on peak-model terrain.

The backend API::

    import acoplan
    sc = acoplan.Scenario.load("simple")
    res = acoplan.plan(sc, "astar", seed=0)
    res.path, res.length_m, res.status, res.message
    acoplan.planners()
"""

from .collision import ClearanceModel, FclTerrain, PathCheck, check_path
from .planning import PlanResult, plan, planners
from .scenario import Scenario, ScenarioError
from .terrain import Terrain

__all__ = [
    "Scenario",
    "ScenarioError",
    "Terrain",
    "PlanResult",
    "plan",
    "planners",
    "check_path",
    "PathCheck",
    "ClearanceModel",
    "FclTerrain",
]
__version__ = "0.1.0"
