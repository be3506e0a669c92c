"""Shared pieces of the benchmark harness.

* the planner families and the paper's published numbers (for comparison only:
  every verdict in the report is computed from our data);
* per-run seed derivation that depends on what a run *is* (scenario content,
  seed index), never on the order runs are scheduled in or on ``--jobs``;
* stable hashes for run keys (resume);
* the independent path check recorded for every run;
* small adapters (dict-or-dataclass metrics, JSON-safe values).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# -- planners ---------------------------------------------------------------------
# Every planner list is derived from the registry's facts (acoplan.planner_info), so a
# user's planner registered by a --plugin module is treated like a built-in one.

DEFAULT_OMPL_BUDGETS = ("1s", "5s")
QUICK_OMPL_BUDGETS = ("0.2s", "0.5s")
#: OMPL runs per budget (seed indices 0..K-1 of the ACO's): min(--seeds, this) unless --ompl-seeds
DEFAULT_OMPL_SEEDS = 3
STAGES = ("raw", "spline", "refined")
STRAIGHT = "straight"


def info(planner: str):
    """The registry facts of a planner (a spec ``name@budget`` or a label ``spline(name)`` too)."""
    from acoplan.planning import planner_info

    return planner_info(inner_planner(planner).split("@")[0])


def _names(**facts) -> tuple:
    from acoplan.planning import planners

    return tuple(planners(**facts))


def aco_planners() -> tuple:
    """The paper's ant colony variants, in the paper's order (registration order)."""
    return tuple(p for p in _names(family="aco") if info(p).paper)


def default_planners() -> tuple:
    """What ``benchmarks.run`` runs without ``--planners``: the colony variants, then the other
    "default" planners, then the anytime references."""
    dflt = _names(benchmark="default")
    colony = [p for p in dflt if info(p).family == "aco"]
    return tuple(colony + [p for p in dflt if p not in colony] + list(_names(benchmark="reference")))


def is_deterministic(planner: str) -> bool:
    """The planner's result does not depend on the seed (``straight`` and unknown names: False)."""
    try:
        return bool(info(planner).deterministic)
    except ValueError:
        return False


def paper_names() -> dict:
    """Row names of the paper's table (and our labels for the other planners)."""
    from acoplan.planning import planners

    out = {p: info(p).label for p in planners() if info(p).paper or info(p).label != p}
    for p in aco_planners():
        out[f"spline({p})"] = f"{info(p).label} (smoothed)"
    return out


def __getattr__(name: str):
    # the old constant names, computed from the registry at each use
    if name == "ACO_PLANNERS":
        return aco_planners()
    if name == "DEFAULT_PLANNERS":
        return default_planners()
    if name == "PAPER_NAMES":
        return paper_names()
    raise AttributeError(name)


#: The paper's published figures (m, iterations). Only "complex" has the full
#: table; for "simple" the text gives three algorithms. Used for ratios and
#: orderings only: the paper publishes neither its peaks nor start/goal, so
#: absolute lengths are not comparable.
PAPER = {
    "complex": {
        "aco-traditional": (1959.83, 60),
        "aco-heuristic": (1784.63, 40),
        "aco-heuristic-evaporation": (1744.04, 32),
        "aco-proposed": (1725.53, 28),
        "astar": (1754.71, None),
    },
    "simple": {
        "aco-proposed": (1605.06, 17),
        "aco-traditional": (1806.75, 57),
        "astar": (1631.92, None),
    },
}


@dataclass(frozen=True)
class Budget:
    """The budget of an OMPL run: a wall-clock limit or an iteration cap (deterministic)."""

    time_s: float | None = None
    max_iterations: int | None = None

    @property
    def tag(self) -> str:
        """``1s``, ``0.2s``, ``300it``: the suffix of a planner spec."""
        return f"{self.max_iterations}it" if self.max_iterations is not None else f"{self.time_s:g}s"

    @property
    def wall_clock(self) -> bool:
        return self.max_iterations is None

    def describe(self) -> str:
        return (f"{self.max_iterations} iterations" if self.max_iterations is not None
                else f"{self.time_s:g} s")


def parse_budget(text: str) -> Budget:
    """``"1"``, ``"1s"``, ``"0.5s"`` (seconds of wall clock) or ``"300it"`` (iterations). ValueError."""
    t = str(text).strip().lower()
    try:
        if t.endswith("it"):
            n = int(t[:-2])
            if n < 1:
                raise ValueError
            return Budget(max_iterations=n)
        sec = float(t[:-1] if t.endswith("s") else t)
    except ValueError:
        raise ValueError(f"bad OMPL budget {text!r}: seconds (1, 0.5s) or iterations (300it)") from None
    if not (sec > 0 and math.isfinite(sec)):
        raise ValueError(f"bad OMPL budget {text!r}: it must be positive")
    return Budget(time_s=sec)


def split_spec(planner: str) -> tuple[str, Budget | None]:
    """``"ompl-rrtstar@1s"`` -> ("ompl-rrtstar", Budget(1.0)); other names -> (name, None)."""
    base, at, budget = planner.partition("@")
    return (base, parse_budget(budget)) if at else (planner, None)


def is_ompl(planner: str) -> bool:
    """An anytime planner run to a budget (registry name or spec ``name@budget``): OMPL's."""
    try:
        return bool(info(planner.split("@")[0]).anytime)
    except ValueError:
        return False


def inner_planner(lab: str) -> str:
    """The raw planner of a label: ``refined(spline(ompl-rrtstar@1s))`` -> ``ompl-rrtstar@1s``."""
    while lab.endswith(")") and "(" in lab:
        lab = lab[lab.index("(") + 1:-1]
    return lab


def is_reference(lab: str) -> bool:
    """A run of an OMPL reference planner, or derived from one (its spline, its refinement)."""
    return is_ompl(inner_planner(lab))


def label(stage: str, planner: str) -> str:
    """The display / OMPL planner name of a (stage, source) pair.

    raw: ``aco-proposed``; spline: ``spline(aco-proposed)``; refined: the seed
    kind in brackets, e.g. ``refined(spline(aco-proposed))`` or ``refined(straight)``.
    For refined runs ``planner`` is the seed kind.
    """
    if stage == "raw":
        return planner
    if stage == "spline":
        return f"spline({planner})"
    return f"refined({planner})"


# -- hashing and seeds --------------------------------------------------------------

def _canon(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"__type__": type(obj).__name__, **{k: _canon(v) for k, v in dataclasses.asdict(obj).items()}}
    if isinstance(obj, dict):
        return {str(k): _canon(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canon(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _canon(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return repr(f) if not math.isfinite(f) else f
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    return repr(obj)


def stable_hash(*parts: Any, n: int = 16) -> str:
    """A hex digest of JSON-canonical ``parts`` (dataclasses, dicts, arrays ok)."""
    text = json.dumps(_canon(list(parts)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:n]


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def module_fingerprint(module: str) -> str:
    """A hash of one module's source file (a plugin's planner module, say); "missing" if it has none."""
    import importlib.util
    import sys

    mod = sys.modules.get(module)
    path = getattr(mod, "__file__", None) if mod is not None else None
    if path is None:
        spec = importlib.util.find_spec(module)
        path = spec.origin if spec is not None else None
    if not path or not Path(path).is_file():
        return "missing"
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


#: the benchmark modules whose code decides what a record holds (metrics, checks, verdicts)
RECORD_MODULES = ("benchmarks.common", "benchmarks.run", "benchmarks.pipeline")


def code_fingerprint(package: str) -> str:
    """A hash of a package's Python sources: part of every run key, so a rerun after a code change
    redoes the runs that code produced instead of reusing stale numbers."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return "missing"
    h = hashlib.sha256()
    for root in spec.submodule_search_locations:
        for f in sorted(Path(root).rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(b"\0")
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def derive_seed(base: int, scenario_hash: str, seed_index: int) -> int:
    """The planner seed of run ``seed_index`` on a scenario.

    ``SeedSequence([base, scenario key, seed_index])``: a function of the
    scenario's *content* (not its position on the command line) and the seed
    index, so results do not depend on scheduling or ``--jobs``. All planners
    get the same seed for the same index (common random numbers: paired
    comparisons between variants).
    """
    key = int(scenario_hash[:8], 16)
    ss = np.random.SeedSequence([int(base), key, int(seed_index)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


# -- scenarios ----------------------------------------------------------------------

@dataclass(frozen=True)
class ScenarioRef:
    """A scenario as the harness refers to it: resolved file, content hash."""

    arg: str          # what the user typed
    name: str         # Scenario.name
    path: str         # absolute path of the TOML file
    sha256: str       # of the file's bytes
    index: int        # position on the command line (display order only)


def scenario_sha256(sc, path: str | Path) -> str:
    """The identity of a scenario for run keys and seeds: its file's bytes, and for a world over a
    raster also the surface the raster gives (a changed GeoTIFF beside an unchanged file is another
    world). Peak worlds: the file's sha256 alone, as always."""
    sha = file_sha256(path)
    if getattr(sc, "dem", None) is None:
        return sha
    return hashlib.sha256((sha + repr(sc.terrain.key)).encode()).hexdigest()


def resolve_scenario(arg: str, index: int = 0) -> ScenarioRef:
    """Load (and so validate) a scenario name or path. Raises ScenarioError."""
    from acoplan import Scenario

    sc = Scenario.load(arg)
    path = str(Path(sc.source).resolve())
    return ScenarioRef(arg=arg, name=sc.name, path=path, sha256=scenario_sha256(sc, path), index=index)


# -- JSON -----------------------------------------------------------------------------

def jsonable(obj: Any) -> Any:
    """Plain JSON values: numpy -> lists/numbers, non-finite floats -> None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable(dataclasses.asdict(obj))
    if isinstance(obj, (str, int)) or obj is None:
        return obj
    return repr(obj)


def get_metric(metrics: Any, name: str, default: Any = None) -> Any:
    """``metrics[name]`` or ``metrics.name``: trajopt's metrics may be a dict or a dataclass."""
    if metrics is None:
        return default
    if isinstance(metrics, dict):
        return metrics.get(name, default)
    return getattr(metrics, name, default)


def finite_or_none(x: Any) -> float | None:
    if x is None:
        return None
    try:
        f = float(x)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


# -- the independent check -------------------------------------------------------------

def vertical_gap_check(scenario, path, spacing_m: float = 2.0) -> tuple[bool, float, float]:
    """Dense necessary condition: every point, sampled every ``spacing_m``, is at
    least ``clearance_m`` above the analytic terrain (the vertical gap bounds
    the Euclidean distance from above, so a failure here is a certain collision)
    and, with a ceiling, at most ``vehicle.max_agl_m`` above it.

    Returns (ok, min vertical gap in m, max vertical gap in m).
    """
    from acoplan.metrics import resample_polyline

    p = np.asarray(path, dtype=float).reshape(-1, 3)
    dense = resample_polyline(p, spacing_m) if len(p) > 1 else p
    gap = dense[:, 2] - scenario.terrain.height(dense[:, 0], dense[:, 1])
    gmin = float(np.min(gap))
    gmax = float(np.max(gap))
    ceiling = scenario.vehicle.max_agl_m
    ok = gmin >= scenario.clearance_m - 1e-6 and (ceiling is None or gmax <= ceiling + 1e-6)
    return bool(ok), gmin, gmax


def independent_check(scenario, path) -> dict:
    """The verdict recorded for every run, whatever the planner claimed.

    ``collision_free`` requires both the certified :func:`acoplan.check_path`
    (Euclidean clearance along every segment, inside the world box) and the
    dense vertical-gap test of :func:`vertical_gap_check`.
    """
    from acoplan import check_path

    p = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(p) == 0 or not np.isfinite(p).all():
        return {"collision_free": False, "certified_free": False, "gap_ok": False, "inside_world": False,
                "min_clearance_m": None, "min_vertical_gap_m": None, "max_vertical_gap_m": None,
                "check_message": "no path"}
    chk = check_path(scenario, p)
    gap_ok, gmin, gmax = vertical_gap_check(scenario, p)
    msg = chk.message
    if chk.collision_free and not gap_ok:
        msg = (f"certified check passed but the dense vertical-gap check FAILED "
               f"(vertical gap {gmin:.2f}..{gmax:.2f} m, clearance {scenario.clearance_m} m, ceiling "
               f"{scenario.vehicle.max_agl_m} m)")
    return {
        "collision_free": bool(chk.collision_free and gap_ok),
        "certified_free": bool(chk.collision_free),
        "gap_ok": gap_ok,
        "inside_world": bool(chk.inside_world),
        "min_clearance_m": finite_or_none(chk.min_clearance_m),
        "min_vertical_gap_m": gmin,
        "max_vertical_gap_m": gmax,
        "check_message": msg,
    }


def uniform_resample(samples, spacing_m: float) -> np.ndarray:
    """Points at (nearly) equal arc-length spacing along a densely sampled curve, ends kept."""
    p = np.asarray(samples, dtype=float)
    if len(p) < 2:
        return p.copy()
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return p[:1].copy()
    n = max(int(math.ceil(total / spacing_m)), 1)
    t = np.linspace(0.0, total, n + 1)
    out = np.column_stack([np.interp(t, s, p[:, i]) for i in range(3)])
    out[0], out[-1] = p[0], p[-1]
    return out


def curve_kinematics(times, velocities, accelerations) -> dict:
    """Speed and curvature |v x a| / |v|^3 of a sampled trajectory (independent of trajopt's metrics)."""
    v = np.asarray(velocities, dtype=float).reshape(-1, 3)
    a = np.asarray(accelerations, dtype=float).reshape(-1, 3)
    speed = np.linalg.norm(v, axis=1)
    num = np.linalg.norm(np.cross(v, a), axis=1)
    den = speed ** 3
    kappa = np.divide(num, den, out=np.zeros_like(num), where=den > 1e-9)
    return {"speed_mps": speed, "curvature_per_m": kappa, "accel_mps2": np.linalg.norm(a, axis=1)}
