"""Path-quality regression check: ``python -m benchmarks.regress [SCENARIO ...]``.

Runs a reduced but representative configuration of the whole pipeline on each
scenario and compares its path-quality metrics with a stored baseline::

    python -m benchmarks.regress                       # simple complex jacksboro vs data/baselines/
    python -m benchmarks.regress --update              # rewrite the baselines (prints what changed)
    python -m benchmarks.regress my.toml --baseline-dir my/baselines [--update]
    python -m benchmarks.regress --strict              # also gate every single run (same machine)
    python -m benchmarks.regress -q                    # print only the rows that are not OK
    python -m benchmarks.regress --update --planners all --seeds 0,1,2,3,4 --aco-iterations 100

The table has one row per (subject, metric): metric, baseline, now, change
(relative), tolerance, verdict (OK / IMPROVED / REGRESSED / NEW) and a note.

Exit status: 0 all metrics within tolerance (improvements included), 1 at
least one REGRESSED row (the table says which), 2 a one-line error: bad
arguments, a missing or unreadable baseline, a broken scenario file, or a
scenario whose content changed since its baseline was written (that is not
comparable, so it is reported as such and not as a regression: rerun with
``--update`` once the change is intended).

What runs (:class:`RegressConfig`; stored in every baseline file, and a check re-runs the stored one)
----------------------------------------------------------------------------------------------------
* the planners of the paper's comparison, i.e. every planner acoplan
  registered when this was written (aco-traditional, aco-heuristic,
  aco-heuristic-evaporation, aco-proposed, astar, astar-layered; the list is
  stored, so a planner registered later does not silently enter the CI budget:
  a note names it, ``--update --planners ...`` or ``all`` adds it). The ACO
  variants run once per seed, seeds 0-6, each with its own
  :data:`acoplan.aco.CONFIGS` entry and a reduced but fixed budget
  (``n_iterations=40``, 30 ants; written into the baseline). Planners whose
  name starts with ``astar`` are seed-independent and run once;
* the cubic spline (:func:`acoplan.smoothing.spline_path`) of aco-proposed
  (every seed) and of astar;
* the Drake refinement (:func:`trajopt.refine`, default options and limits
  from the scenario) from the astar path and from the aco-proposed paths of
  seeds 0-2 (``refine_seeds``).

Seven ACO seeds rather than three: a run costs ~0.1 s, and with seven the
median moves to a neighbouring order statistic at most when one seed's run
changes, which the margins below absorb (measured on simple and complex: length
<= 0.4 %, optimal iteration <= 14 %, smoothness <= 17 %, turning points <= 8 %);
with three seeds one flip could move the median length by 2 %.

Every path is checked with :func:`acoplan.check_path` (certified
collision-free verdict; minimum clearance sampled every 5 m): raw paths, the
spline samples (``spline_path(..., scenario=sc)``) and the refined
trajectory's samples (whose ``feasible`` is trajopt's own independent check).

Metrics and tolerances
----------------------
Subjects come in three kinds:

``exact``      astar, astar-layered, spline(astar): deterministic computations
               (graph search without random choices, a closed-form spline).
``seeded``     the ACO variants and spline(aco-proposed): one value per seed,
               gated on the **median over the seeds** (rates: over all runs;
               minimum clearance: the worst run). With fixed seeds an ACO run
               is deterministic too, on one machine; but a different CPU, libm
               or numba/LLVM version can change a float in the last bit and with
               it one of the ants' discrete choices, after which the run follows
               a different (equally valid) trajectory. The median with a margin
               absorbs such a flip; a real loss of quality moves every seed.
``optimised``  refine(astar), refine(aco-proposed) (median over its seeds): an
               SCP solved by OSQP with trust-region accept/reject decisions;
               deterministic on one machine, but float noise can tip an
               accept/reject, so margins.

=========================  ========  ======================  ======================  ======================
metric                     better    exact                   seeded (median)         optimised
=========================  ========  ======================  ======================  ======================
length_m                   lower     rel 1e-6                +1 %                    +1 %
iterations (optimal it.)   lower     --                      +25 %                   --
smoothness (OMPL, 1/m^2)   lower     rel 1e-6                +20 %                   +25 %
turning_points             lower     rel 1e-6 (exact)        +10 %                   --
max_curvature_per_m        lower     rel 1e-6                +20 %                   +10 %
success_rate               higher    must not drop           must not drop           --
collision_free_rate        higher    must not drop           must not drop           must not drop
feasible_rate              higher    --                      --                      must not drop
min_clearance_m            higher    >= clearance,           >= clearance,           >= clearance,
                                     drop <= 1 m             drop <= 5 m (worst)     drop <= 2 m
=========================  ========  ======================  ======================  ======================

* ``rel 1e-6`` is "exactly, up to float noise across machines" (the values
  agree to ~1e-12 on one machine; 1e-6 of a 15 km path is 15 mm).
* A relative margin ``+p %`` allows the metric to get worse by ``p`` percent
  of the baseline (lower-is-better; higher-is-better margins work downwards).
* Rates are fractions of runs (status "success"; certified collision-free;
  refined trajectory passes its independent check); they must not drop at all.
* Minimum clearance (m, sampled every 5 m along the path): it must stay at or
  above the scenario's ``clearance_m`` (skipped for a subject whose baseline is
  already below it: a spline may cut into the clearance margin, which its
  collision_free_rate reports) and must not drop by more than 1 m (exact),
  5 m (seeded: the worst of the seeds, whose closest graph node jumps when one
  seed's run changes; the floor is the hard requirement) or 2 m (optimised:
  the optimiser keeps its own 5 m margin).
* Known limit of "must not drop" for seeded rates: spline(aco-proposed)'s
  collision_free_rate is a fraction of 7 runs, so one seed flipping on another
  platform can move it by 1/7; such a report means "look", not necessarily
  "worse code".
* A value better than the baseline by more than float noise (rel 1e-9) is
  IMPROVED, worse but within the tolerance OK, beyond it REGRESSED.
  Improvements never fail. A metric the baseline has but the run does not
  (a planner disappeared, a stage raised) is REGRESSED; a new one is NEW.
* The same tolerances, with explanations, are written into every baseline
  file (``"tolerances"``); the ones in this module (:data:`TOLERANCES`) apply.
* ``--strict`` also gates every single run (each seed of each subject, every
  metric) at rel 1e-6, for use on the machine (and versions) that wrote the
  baseline. Without it, per-run differences are only counted in a note.

Baseline files
--------------
``<baseline-dir>/<scenario file stem>.json`` (default ``data/baselines/``):
``format``; ``scenario`` (name, file, ``sha256`` of the file's bytes,
``content_sha256`` of the parsed TOML table without name and description,
``clearance_m``); ``config`` (:class:`RegressConfig`, plus the resolved ACO
config of every ACO planner for information); ``tolerances``; ``metrics``
(gated, per subject); ``per_seed`` (every run); ``environment`` (versions;
informative only); ``timing_s``. A scenario file whose bytes changed but whose
content did not (comments, description) is noted and compared; changed content
is exit 2.

Library API
-----------
:func:`run_metrics` (scenario, config) -> result dict (the baseline's shape);
:func:`compare` (baseline, current) -> list of :class:`Row`;
:func:`format_table` (rows) -> str; :func:`check_scenario` (scenario,
baseline_dir) -> (rows, notes, current); :func:`load_baseline`,
:func:`write_baseline`, :func:`baseline_path`; :func:`main` (argv) -> exit
status. For example, a deliberately weakened colony against the stored
baseline::

    import dataclasses
    from benchmarks import regress as R
    base = R.load_baseline(R.baseline_path("simple"))
    weak = dataclasses.replace(R.RegressConfig.from_dict(base["config"]), aco={"n_ants": 3, "n_iterations": 5})
    rows = R.compare(base, R.run_metrics("simple", weak))
    print(R.format_table(rows, only_changed=True))   # ... REGRESSED rows
"""

from __future__ import annotations

import os

# Same thread count everywhere, as benchmarks.run does (BLAS reductions).
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

__all__ = [
    "RegressConfig", "DEFAULT_CONFIG", "PAPER_PLANNERS", "TOLERANCES", "Tolerance", "Row", "RegressError",
    "run_metrics", "compare", "compare_per_seed", "format_table", "check_scenario", "write_baseline",
    "load_baseline", "baseline_path", "scenario_hashes", "main",
]

FORMAT = "acoplan-regress/1"
DEFAULT_SCENARIOS = ("simple", "complex", "jacksboro")
#: relative difference treated as float noise (neither better nor worse)
NOISE_REL = 1e-9


def _gated_planners() -> tuple:
    """Every built-in planner that is not run to a wall-clock budget: the paper's colony variants, the
    readings of docs/aco.md, astar and astar-layered (the anytime OMPL references are not gated)."""
    from .common import info

    import acoplan

    return tuple(p for p in acoplan.planners() if not info(p).anytime)


#: the planners the check covers by default (see :func:`_gated_planners`)
PAPER_PLANNERS = _gated_planners()


class RegressError(Exception):
    """A condition that makes a check impossible (exit 2): missing baseline, broken file, ..."""


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class RegressConfig:
    """What :func:`run_metrics` runs.

    Attributes
    ----------
    seeds : seeds of the seed-dependent planners (one run each)
    planners : planner names (default: every built-in planner not run to a wall-clock budget,
        :data:`PAPER_PLANNERS`), or
        None for every planner of :func:`acoplan.planners` at run time. A
        registered planner the check does not cover is named in a note.
    aco : :class:`acoplan.aco.ACOConfig` field overrides applied to every ACO
        planner's own config (the reduced, fixed budget)
    spline_of : planners whose path gets the cubic spline (every seed)
    refine_from : planners whose path gets the Drake refinement
    refine_seeds : for seed-dependent planners in ``refine_from``, the seeds
        whose path is refined (must be among ``seeds``)
    refine_options : :class:`trajopt.RefineOptions` field overrides
    """

    seeds: tuple = (0, 1, 2, 3, 4, 5, 6)
    planners: tuple | None = PAPER_PLANNERS
    aco: dict = field(default_factory=lambda: {"n_iterations": 40})
    spline_of: tuple = ("aco-proposed", "astar")
    refine_from: tuple = ("astar", "aco-proposed")
    refine_seeds: tuple = (0, 1, 2)
    refine_options: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("seeds", "spline_of", "refine_from", "refine_seeds"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.planners is not None:
            object.__setattr__(self, "planners", tuple(self.planners))
        object.__setattr__(self, "aco", dict(self.aco))
        object.__setattr__(self, "refine_options", dict(self.refine_options))
        if not self.seeds or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in self.seeds):
            raise ValueError(f"seeds must be a non-empty list of non-negative integers, got {list(self.seeds)}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {list(self.seeds)}")
        bad = [s for s in self.refine_seeds if s not in self.seeds]
        if bad:
            raise ValueError(f"refine_seeds {bad} are not among seeds {list(self.seeds)}")
        from acoplan.aco import ACOConfig

        names = {f.name for f in dataclasses.fields(ACOConfig)}
        unknown = sorted(set(self.aco) - names)
        if unknown:
            raise ValueError(f"aco: unknown ACOConfig field(s) {unknown}")
        ACOConfig(**self.aco)  # validates the values
        from trajopt import RefineOptions

        names = {f.name for f in dataclasses.fields(RefineOptions)}
        unknown = sorted(set(self.refine_options) - names)
        if unknown:
            raise ValueError(f"refine_options: unknown RefineOptions field(s) {unknown}")
        RefineOptions(**self.refine_options)

    def resolved_planners(self) -> list[str]:
        import acoplan

        return list(self.planners) if self.planners is not None else acoplan.planners()

    def to_dict(self) -> dict:
        return {"seeds": list(self.seeds), "planners": None if self.planners is None else list(self.planners),
                "aco": dict(self.aco), "spline_of": list(self.spline_of), "refine_from": list(self.refine_from),
                "refine_seeds": list(self.refine_seeds), "refine_options": dict(self.refine_options)}

    @classmethod
    def from_dict(cls, d: dict) -> "RegressConfig":
        if not isinstance(d, dict):
            raise ValueError("config must be a JSON object")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"config: unknown key(s) {unknown}")
        return cls(**d)


DEFAULT_CONFIG = RegressConfig()


def _is_seeded(planner: str) -> bool:
    """Deterministic planners (the registry's facts) ignore the seed; every other planner runs once per seed."""
    from .common import is_deterministic

    return not is_deterministic(planner)


# ----------------------------------------------------------------------------- tolerances
@dataclass(frozen=True)
class Tolerance:
    """How far a metric may move in the bad direction before it is REGRESSED.

    ``better`` is "lower" or "higher"; the allowed worsening is
    ``rel * |baseline| + abs``; ``floor`` (min clearance only) additionally
    requires ``now >= scenario clearance`` unless the baseline is already below.
    """

    better: str
    rel: float = 0.0
    abs: float = 0.0
    floor: bool = False
    why: str = ""
    unit: str = ""

    def text(self, clearance: float | None = None, floor_active: bool = True) -> str:
        parts = []
        if self.rel == 0 and self.abs == 0:
            parts.append("must not drop" if self.better == "higher" else "must not rise")
        else:
            sign = "-" if self.better == "higher" else "+"
            if self.rel:
                parts.append(f"rel {self.rel:g}" if self.rel < 1e-3 else f"{sign}{self.rel * 100:g}%")
            if self.abs:
                u = f" {self.unit}" if self.unit else ""
                parts.append(f"drop <= {self.abs:g}{u}" if self.better == "higher" else f"rise <= {self.abs:g}{u}")
        if self.floor and clearance is not None:
            u = f" {self.unit}" if self.unit else ""
            parts.append(f">= {clearance:g}{u}" if floor_active else f"(baseline < {clearance:g}{u}: no floor)")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


_EXACT = "exact"
_SEEDED = "seeded"
_OPT = "optimised"

#: (metric, subject kind) -> Tolerance. See the module docstring.
TOLERANCES: dict[tuple[str, str], Tolerance] = {
    ("length_m", _EXACT): Tolerance("lower", rel=1e-6, why="deterministic; rel 1e-6 = float noise across machines"),
    ("length_m", _SEEDED): Tolerance("lower", rel=0.01, why="median over seeds; +1% absorbs one seed's discrete "
                                                             "choices flipping on another platform (<= 0.4%)"),
    ("length_m", _OPT): Tolerance("lower", rel=0.01, why="SCP accept/reject can tip on float noise; +1%"),
    ("iterations", _SEEDED): Tolerance("lower", rel=0.25, why="median optimal iteration over seeds; +25% "
                                                               "(one seed flipping moves it <= 14%)"),
    ("smoothness", _EXACT): Tolerance("lower", rel=1e-6, why="deterministic"),
    ("smoothness", _SEEDED): Tolerance("lower", rel=0.20, why="median over seeds; a sum of squared turn rates "
                                                              "moves more than length when one seed flips (<= 17%)"),
    ("smoothness", _OPT): Tolerance("lower", rel=0.25, why="tiny values dominated by a few samples; +25%"),
    ("turning_points", _EXACT): Tolerance("lower", rel=1e-6, why="deterministic integer: exactly"),
    ("turning_points", _SEEDED): Tolerance("lower", rel=0.10, why="median over seeds; +10% (one flip: <= 8%)"),
    ("max_curvature_per_m", _EXACT): Tolerance("lower", rel=1e-6, why="deterministic"),
    ("max_curvature_per_m", _SEEDED): Tolerance("lower", rel=0.20, why="median over seeds; a maximum moves "
                                                                       "more when one seed flips (<= 16%)"),
    ("max_curvature_per_m", _OPT): Tolerance("lower", rel=0.10, why="the feasibility check caps it at 1/R_min; +10%"),
    ("success_rate", _EXACT): Tolerance("higher", why="fraction of runs with status success: must not drop"),
    ("success_rate", _SEEDED): Tolerance("higher", why="fraction of runs with status success: must not drop"),
    ("collision_free_rate", _EXACT): Tolerance("higher", why="certified collision-free fraction: must not drop"),
    ("collision_free_rate", _SEEDED): Tolerance("higher", why="certified collision-free fraction: must not drop"),
    ("collision_free_rate", _OPT): Tolerance("higher", why="certified collision-free fraction: must not drop"),
    ("feasible_rate", _OPT): Tolerance("higher", why="independent final check passed: must not drop"),
    ("min_clearance_m", _EXACT): Tolerance("higher", abs=1.0, floor=True, unit="m",
                                           why=">= scenario clearance (unless the baseline is already below), "
                                               "drop <= 1 m"),
    ("min_clearance_m", _SEEDED): Tolerance("higher", abs=5.0, floor=True, unit="m",
                                            why="worst run over seeds: >= scenario clearance (unless the baseline "
                                                "is already below), drop <= 5 m (the worst run's graph nodes "
                                                "change when one seed flips)"),
    ("min_clearance_m", _OPT): Tolerance("higher", abs=2.0, floor=True, unit="m",
                                         why=">= scenario clearance, drop <= 2 m (the optimiser keeps a 5 m margin)"),
}
#: --strict: every single run at this relative tolerance (rates and clearance: exact/1e-6 as well)
STRICT_REL = 1e-6
#: aggregation of each metric over the runs of a seeded subject
_AGG = {"success_rate": "mean", "collision_free_rate": "mean", "feasible_rate": "mean", "min_clearance_m": "min"}
_METRIC_ORDER = ("success_rate", "feasible_rate", "collision_free_rate", "length_m", "iterations", "smoothness",
                 "turning_points", "max_curvature_per_m", "min_clearance_m")


def tolerances_doc() -> dict:
    """The tolerance table as written into a baseline file."""
    return {
        "rule": ("REGRESSED when a metric is worse than baseline by more than rel*|baseline| + abs (and, for "
                 "min_clearance_m with floor, when it falls below the scenario clearance unless the baseline "
                 "already was below); IMPROVED when better by more than rel 1e-9 (float noise); OK otherwise. "
                 "Improvements never fail."),
        "kinds": {_EXACT: "deterministic (astar, astar-layered, spline(astar)): single value",
                  _SEEDED: "one run per seed (ACO variants, spline(aco-proposed)): median over seeds; rates over "
                           "all runs; min clearance the worst run",
                  _OPT: "Drake/OSQP refinement: margins for solver float noise"},
        "metrics": {f"{m}/{k}": t.to_dict() for (m, k), t in TOLERANCES.items()},
        "strict": f"--strict also gates every single run at rel {STRICT_REL:g}",
    }


# ----------------------------------------------------------------------------- scenario
def _load_scenario(arg):
    """(Scenario, file path or None) from a Scenario, a bundled name or a path."""
    from acoplan import Scenario

    if isinstance(arg, Scenario):
        src = Path(arg.source)
        return arg, (src if src.is_file() else None)
    sc = Scenario.load(str(arg))
    return sc, Path(sc.source)


def scenario_hashes(scenario, path: Path | None) -> dict:
    """``sha256`` of the file's bytes and ``content_sha256`` of its parsed TOML table without ``name`` and
    ``description`` (so comments, formatting and prose do not count; nor does a change of acoplan's
    Scenario class). Without a file: ``sha256`` None and the content from ``Scenario.to_dict``."""
    import tomllib

    if path is not None:
        raw_bytes = path.read_bytes()
        d = tomllib.loads(raw_bytes.decode("utf-8"))
        raw = hashlib.sha256(raw_bytes).hexdigest()
    else:
        d, raw = scenario.to_dict(), None
    d = {k: v for k, v in d.items() if k not in ("name", "description")}
    content = hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    return {"sha256": raw, "content_sha256": content}


def _scenario_key(scenario, path: Path | None) -> str:
    return path.stem if path is not None else scenario.name


def _display_path(path: Path | None) -> str | None:
    """The path relative to the repository (data dir's parent) when inside it, else absolute."""
    if path is None:
        return None
    p = Path(path).resolve()
    try:
        from acoplan.paths import data_dir

        return p.relative_to(data_dir().resolve().parent).as_posix()
    except (ValueError, FileNotFoundError):
        return str(p)


def baseline_path(scenario, baseline_dir: str | Path | None = None) -> Path:
    """Where the baseline of a scenario (object, name or path) lives."""
    sc, path = _load_scenario(scenario)
    return _baseline_dir(baseline_dir) / f"{_scenario_key(sc, path)}.json"


def _baseline_dir_problem(bdir: Path, files) -> str:
    """Why baselines cannot be written to ``files`` in ``bdir`` ("" if they can): it is made if missing."""
    import os

    try:
        if bdir.exists() and not bdir.is_dir():
            return "exists and is not a directory"
        bdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create the directory {exc.filename or bdir}: {exc.strerror or exc}"
    except ValueError as exc:  # e.g. an embedded NUL byte
        return str(exc)
    if not os.access(bdir, os.W_OK | os.X_OK):
        return "is not writable"
    for f in files:
        if f.is_dir():
            return f"{f.name} is a directory"
        if f.exists() and not os.access(f, os.W_OK):
            return f"{f.name} is not writable"
    return ""


def _baseline_dir(d) -> Path:
    if d is not None:
        return Path(d)
    from acoplan.paths import baselines_dir

    return baselines_dir()


# ----------------------------------------------------------------------------- running
def _finite(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _run_planner(sc, planner: str, seed: int, cfg: RegressConfig):
    """(path or None, record): the pipeline's raw stage (the metrics and verdicts benchmarks.run records)."""
    from acoplan.aco import PLANNER_CONFIGS as CONFIGS

    from .pipeline import plan_stage

    opts = {}
    if planner in CONFIGS and cfg.aco:
        opts["config"] = dataclasses.replace(CONFIGS[planner], **cfg.aco)
    r = plan_stage(sc, planner, seed, opts)
    ok = r.status == "success" and len(r.path_m) > 0
    rec = {"status": r.status, "success": ok, "iterations": None if r.iterations is None else int(r.iterations)}
    if ok:
        rec.update({"length_m": _finite(r.length_m), "smoothness": r.smoothness, "turning_points": r.turning_points,
                    "collision_free": bool(r.collision_free), "min_clearance_m": _finite(r.min_clearance_m)})
    else:
        rec.update({"length_m": None, "collision_free": False, "min_clearance_m": None})
    return (r.path_m if ok else None), rec


def _run_spline(sc, path) -> dict:
    from .pipeline import SPLINE_OPTIONS, spline_stage

    r = spline_stage(sc, path, SPLINE_OPTIONS)
    return {"success": r.status == "success", "length_m": _finite(r.length_m),
            "max_curvature_per_m": _finite(r.max_curvature_per_m), "smoothness": r.smoothness,
            "collision_free": bool(r.collision_free), "min_clearance_m": _finite(r.min_clearance_m)}


def _run_refine(sc, path, cfg: RegressConfig) -> dict:
    from trajopt import Limits, RefineOptions

    from .pipeline import refine_stage

    r, _traj = refine_stage(sc, path, Limits.from_scenario(sc), RefineOptions(**cfg.refine_options))
    return {"status": r.status, "feasible": bool(r.feasible), "collision_free": bool(r.collision_free),
            "length_m": _finite(r.length_m), "max_curvature_per_m": _finite(r.max_curvature_per_m),
            "smoothness": r.smoothness, "min_clearance_m": _finite(r.min_clearance_m),
            "qp_iterations": None if r.iterations is None else int(r.iterations)}


def _guard(fn, *args) -> dict:
    """Run one stage; an exception becomes a failed record (shown as REGRESSED rows, never hidden)."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - reported in the table
        return {"error": f"{type(exc).__name__}: {exc}", "success": False, "feasible": False,
                "collision_free": False}


def _median(vals):
    v = [x for x in vals if x is not None]
    return float(statistics.median(v)) if v else None


def _aggregate(kind: str, runs: list[dict], metrics: tuple[str, ...]) -> dict:
    out = {}
    for m in metrics:
        if m in ("success_rate", "collision_free_rate", "feasible_rate"):
            key = m[:-len("_rate")]  # the run record's bool: success, collision_free, feasible
            out[m] = sum(1.0 for r in runs if r.get(key)) / len(runs)
        elif m == "min_clearance_m":
            vals = [r.get(m) for r in runs]
            out[m] = None if any(v is None for v in vals) else float(min(vals))
        elif kind == _EXACT:
            out[m] = runs[0].get(m)
        else:
            out[m] = _median([r.get(m) for r in runs])
    return out


_RAW_METRICS = ("success_rate", "collision_free_rate", "length_m", "smoothness", "turning_points", "min_clearance_m")
_SPLINE_METRICS = ("collision_free_rate", "length_m", "smoothness", "max_curvature_per_m", "min_clearance_m")
_REFINE_METRICS = ("feasible_rate", "collision_free_rate", "length_m", "smoothness", "max_curvature_per_m",
                   "min_clearance_m")


def run_metrics(scenario, config: RegressConfig | None = None, progress=None) -> dict:
    """Run ``config`` on one scenario and measure it.

    Parameters
    ----------
    scenario : Scenario, bundled name or path to a TOML file
    config : RegressConfig, default :data:`DEFAULT_CONFIG`
    progress : optional callable(str), told about every stage

    Returns
    -------
    dict with ``scenario`` (name, file, hashes, clearance_m), ``config``,
    ``kinds`` (subject -> exact/seeded/optimised), ``metrics`` (subject ->
    metric -> value, the gated aggregates; None where unavailable),
    ``per_seed`` (subject -> seed -> run record), ``timing_s``. This is the
    shape of a baseline file (:func:`write_baseline` adds the rest).
    """
    from acoplan.aco import PLANNER_CONFIGS as CONFIGS

    cfg = config or DEFAULT_CONFIG
    sc, path = _load_scenario(scenario)
    say = progress or (lambda s: None)
    t_all = time.perf_counter()
    timing: dict = {}
    per_seed: dict = {}
    kinds: dict = {}
    metrics: dict = {}
    planners = cfg.resolved_planners()
    raw_paths: dict = {}

    def timed(label, fn, *args):
        t = time.perf_counter()
        out = fn(*args)
        timing[label] = timing.get(label, 0.0) + time.perf_counter() - t
        return out

    for p in planners:
        seeded = _is_seeded(p)
        kinds[p] = _SEEDED if seeded else _EXACT
        seeds = cfg.seeds if seeded else cfg.seeds[:1]
        per_seed[p] = {}
        for s in seeds:
            say(f"{sc.name}: {p} seed {s}")

            def one(p=p, s=s):
                path, rec = _run_planner(sc, p, s, cfg)
                raw_paths[(p, s)] = path
                return rec

            per_seed[p][str(s)] = timed(f"plan {p}", _guard, one)
        mets = _RAW_METRICS + (("iterations",) if seeded else ())
        metrics[p] = _aggregate(kinds[p], list(per_seed[p].values()), mets)

    def stage(prefix, planners_of, seeds_for, fn, mets, kind_of):
        for p in planners_of:
            name = f"{prefix}({p})"
            seeded = _is_seeded(p)
            kinds[name] = kind_of(seeded)
            seeds = seeds_for(seeded)
            per_seed[name] = {}
            for s in seeds:
                say(f"{sc.name}: {name} seed {s}")
                if p not in planners:
                    rec = {"error": f"planner {p} not run", "success": False, "feasible": False,
                           "collision_free": False}
                elif raw_paths.get((p, s)) is None:
                    rec = {"error": f"{p} seed {s} found no path", "success": False, "feasible": False,
                           "collision_free": False}
                else:
                    rec = timed(prefix, _guard, fn, sc, raw_paths[(p, s)], *(() if prefix == "spline" else (cfg,)))
                per_seed[name][str(s)] = rec
            metrics[name] = _aggregate(kinds[name], list(per_seed[name].values()), mets)

    stage("spline", cfg.spline_of, lambda seeded: cfg.seeds if seeded else cfg.seeds[:1], _run_spline,
          _SPLINE_METRICS, lambda seeded: _SEEDED if seeded else _EXACT)
    stage("refine", cfg.refine_from, lambda seeded: cfg.refine_seeds if seeded else cfg.seeds[:1], _run_refine,
          _REFINE_METRICS, lambda seeded: _OPT)
    timing["total"] = time.perf_counter() - t_all
    resolved_aco = {p: dataclasses.asdict(dataclasses.replace(CONFIGS[p], **cfg.aco))
                    for p in planners if p in CONFIGS}
    return {
        "format": FORMAT,
        "scenario": {"name": sc.name, "key": _scenario_key(sc, path), "file": _display_path(path),
                     **scenario_hashes(sc, path), "clearance_m": float(sc.clearance_m)},
        "config": cfg.to_dict(),
        "aco_configs": resolved_aco,
        "kinds": kinds,
        "metrics": metrics,
        "per_seed": per_seed,
        "timing_s": {k: round(v, 3) for k, v in timing.items()},
    }


# ----------------------------------------------------------------------------- comparing
@dataclass(frozen=True)
class Row:
    """One line of the comparison table."""

    subject: str
    metric: str
    baseline: Any
    now: Any
    tolerance: str
    verdict: str  # OK, IMPROVED, REGRESSED or NEW
    note: str = ""

    @property
    def label(self) -> str:
        return f"{self.subject}: {self.metric}"


def _verdict(tol: Tolerance, base, now, clearance: float | None) -> tuple[str, str, str]:
    """(verdict, tolerance text, note) for one metric."""
    floor_active = tol.floor and clearance is not None and (base is None or base >= clearance - 1e-6)
    text = tol.text(clearance if tol.floor else None, floor_active)
    if now is None and base is None:
        return "OK", text, "unavailable in both"
    if now is None:
        return "REGRESSED", text, "no value now"
    if base is None:
        return "IMPROVED", text, "no value in the baseline"
    sign = 1.0 if tol.better == "lower" else -1.0
    worse_by = sign * (now - base)  # > 0: worse
    noise = NOISE_REL * max(abs(base), abs(now), 1e-300)
    allowed = tol.rel * abs(base) + tol.abs
    if floor_active and now < clearance - 1e-6:  # (base is not None here)
        return "REGRESSED", text, f"below the scenario clearance {clearance:g} m"
    if worse_by > allowed + noise:
        return "REGRESSED", text, ""
    if worse_by < -noise:
        return "IMPROVED", text, ""
    return "OK", text, ""


def _sorted_metrics(names):
    order = {m: i for i, m in enumerate(_METRIC_ORDER)}
    return sorted(names, key=lambda m: (order.get(m, len(order)), m))


def _label(metric: str, n_runs: int) -> str:
    if n_runs <= 1:
        return metric
    how = {"min_clearance_m": "worst"}.get(metric, "median")
    if metric.endswith("_rate"):
        return f"{metric} ({n_runs} runs)"
    return f"{metric} ({how} of {n_runs})"


def compare(baseline: dict, current: dict) -> list[Row]:
    """Compare the gated ``metrics`` of a baseline with a current result (both as from :func:`run_metrics`).

    Tolerances come from :data:`TOLERANCES` by (metric, subject kind); the
    kind is the current result's (or the baseline's, for a subject that
    vanished). Rows follow the baseline's subject order, new subjects last.
    """
    clearance = (current.get("scenario") or {}).get("clearance_m", (baseline.get("scenario") or {}).get("clearance_m"))
    bm, cm = baseline.get("metrics", {}), current.get("metrics", {})
    kinds = {**baseline.get("kinds", {}), **current.get("kinds", {})}
    subjects = list(bm) + [s for s in cm if s not in bm]
    rows = []
    for subj in subjects:
        b, c = bm.get(subj), cm.get(subj)
        kind = kinds.get(subj, _SEEDED)
        names = _sorted_metrics(set(b or {}) | set(c or {}))
        for m in names:
            label = _label(m, len((current.get("per_seed") or {}).get(subj)
                                  or (baseline.get("per_seed") or {}).get(subj) or {}))
            tol = TOLERANCES.get((m, kind))
            if tol is None:
                tol = Tolerance("lower", rel=1e-6)
            if b is None or m not in b:
                rows.append(Row(subj, label, None, (c or {}).get(m), tol.text(), "NEW", "not in the baseline"))
                continue
            if c is None or m not in c:
                rows.append(Row(subj, label, b[m], None, tol.text(), "REGRESSED", "missing now"))
                continue
            v, text, note = _verdict(tol, b[m], c[m], clearance)
            rows.append(Row(subj, label, b[m], c[m], text, v, note))
    return rows


def compare_per_seed(baseline: dict, current: dict, rel: float = STRICT_REL) -> list[Row]:
    """Every single run's numbers compared at ``rel`` (the --strict rows); non-numeric fields must be equal."""
    bp, cp = baseline.get("per_seed", {}), current.get("per_seed", {})
    rows = []
    better_of = {m: t.better for (m, _k), t in TOLERANCES.items()}
    better_of.update({"success": "higher", "collision_free": "higher", "feasible": "higher"})
    for subj, seeds in bp.items():
        for seed, rec in seeds.items():
            now_rec = cp.get(subj, {}).get(seed)
            for key, base in rec.items():
                label = f"{key} [seed {seed}]"
                now = None if now_rec is None else now_rec.get(key)
                if key in ("error", "qp_iterations") or (base is None and now is None):
                    continue
                if isinstance(base, bool) or isinstance(base, str) or isinstance(now, (bool, str)):
                    if base == now:
                        rows.append(Row(subj, label, base, now, "equal", "OK"))
                    else:
                        good = better_of.get(key) == "higher" and now is True
                        rows.append(Row(subj, label, base, now, "equal", "IMPROVED" if good else "REGRESSED"))
                    continue
                tol = Tolerance(better_of.get(key, "lower"), rel=rel)
                v, text, note = _verdict(tol, base, now, None)
                rows.append(Row(subj, label, base, now, text, v, note))
    return rows


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v == int(v) and abs(v) < 1e6 and v != 0 and abs(v) >= 1:
            return f"{v:.1f}" if abs(v) >= 1e3 else f"{v:g}"
        return f"{v:.9g}"
    return str(v)


def _change(base, now) -> str:
    if isinstance(base, bool) or isinstance(now, bool) or not isinstance(base, (int, float)) \
            or not isinstance(now, (int, float)):
        return ""
    if base == now:
        return "0"
    if base == 0:
        return f"{now - base:+.3g}"
    return f"{(now - base) / abs(base) * 100:+.3g}%"


def format_table(rows: list[Row], only_changed: bool = False) -> str:
    """A plain-text table: metric, baseline, now, change (relative), tolerance, verdict (and a note)."""
    if only_changed:
        rows = [r for r in rows if r.verdict != "OK"]
    head = ("metric", "baseline", "now", "change", "tolerance", "verdict")
    body = [(r.label, _fmt(r.baseline), _fmt(r.now), _change(r.baseline, r.now), r.tolerance,
             r.verdict + (f"  ({r.note})" if r.note else "")) for r in rows]
    if not body:
        return "(no rows)"
    w = [max(len(x[i]) for x in [head] + body) for i in range(5)]
    line = lambda x: (f"{x[0]:<{w[0]}}  {x[1]:>{w[1]}}  {x[2]:>{w[2]}}  {x[3]:>{w[3]}}  {x[4]:<{w[4]}}  "  # noqa: E731
                      f"{x[5]}").rstrip()
    out = [line(head), "  ".join("-" * n for n in w) + "  " + "-" * 9]
    out += [line(x) for x in body]
    return "\n".join(out)


# ----------------------------------------------------------------------------- baselines
def load_baseline(path: str | Path) -> dict:
    """Read and sanity-check a baseline file (RegressError on anything unusable)."""
    p = Path(path)
    if not p.is_file():
        raise RegressError(f"no baseline {p} (create it with --update)")
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise RegressError(f"{p}: cannot read baseline: {exc}") from None
    except json.JSONDecodeError as exc:
        raise RegressError(f"{p}: not valid JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        fmt = data.get("format") if isinstance(data, dict) else None
        raise RegressError(f"{p}: not an {FORMAT} baseline file (format {fmt!r})")
    for key in ("scenario", "config", "metrics"):
        if not isinstance(data.get(key), dict):
            raise RegressError(f"{p}: baseline lacks {key!r}")
    try:
        RegressConfig.from_dict(data["config"])
    except (TypeError, ValueError) as exc:
        raise RegressError(f"{p}: bad config: {exc}") from None
    return data


def _environment() -> dict:
    env = {"python": platform.python_version(), "machine": platform.machine(), "system": platform.system()}
    for mod in ("numpy", "scipy", "numba", "osqp"):
        try:
            m = __import__(mod)
            env[mod] = getattr(m, "__version__", "?")
        except Exception:  # noqa: BLE001
            env[mod] = None
    try:
        from importlib.metadata import version

        env["drake"] = version("drake")
    except Exception:  # noqa: BLE001
        pass
    return env


def write_baseline(result: dict, path: str | Path) -> Path:
    """Write a :func:`run_metrics` result as a baseline file (adds tolerances, environment, date)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": result.get("format", FORMAT),
            "about": ("Path-quality baseline of benchmarks.regress (python -m benchmarks.regress; --update rewrote "
                      "it). The check re-runs 'config' - " + _describe_config(result.get("config", {}))
                      + " - a reduced, fixed ACO budget for CI speed (full per-planner ACO configs under "
                      "'aco_configs') - and compares 'metrics' with the rules under 'tolerances'. 'scenario' "
                      "hashes identify the scenario: changed content is reported as not comparable."),
            **result}
    data["tolerances"] = tolerances_doc()
    data["environment"] = _environment()
    data["generated_utc"] = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    tmp.replace(p)
    return p


def _notes(baseline: dict, current: dict) -> list[str]:
    notes = []
    bs, cs = baseline.get("scenario", {}), current.get("scenario", {})
    if bs.get("sha256") and cs.get("sha256") and bs["sha256"] != cs["sha256"]:
        notes.append("scenario file text changed (comments/description only: the content hash is unchanged)")
    ba, ca = baseline.get("aco_configs", {}), current.get("aco_configs", {})

    def plain(v):  # the baseline went through JSON: tuples came back as lists
        return [plain(x) for x in v] if isinstance(v, (list, tuple)) else v

    for p in sorted(set(ba) & set(ca)):
        diff = [f"{k} {ba[p].get(k)!r} -> {ca[p].get(k)!r}" for k in sorted(set(ba[p]) | set(ca[p]))
                if plain(ba[p].get(k)) != plain(ca[p].get(k))]
        if diff:
            notes.append(f"{p}: ACO config differs from the baseline's: {', '.join(diff)}")
    if baseline.get("tolerances", {}).get("metrics") not in (None, tolerances_doc()["metrics"]):
        notes.append("the tolerances in the baseline file differ from this module's (the module's apply; "
                     "--update rewrites them)")
    try:
        import acoplan

        ran = set(RegressConfig.from_dict(current["config"]).resolved_planners())
        extra = [p for p in acoplan.planners() if p not in ran]
        if extra:
            notes.append(f"registered planners not covered by this check: {', '.join(extra)} "
                         f"(--update --planners ... adds them)")
    except (KeyError, TypeError, ValueError):
        pass
    for subj, seeds in current.get("per_seed", {}).items():
        for seed, rec in seeds.items():
            if rec.get("error"):
                notes.append(f"{subj} seed {seed}: {rec['error']}")
    return notes


def _require_same_scenario(base: dict, sc, path, bpath) -> None:
    """RegressError unless the baseline was made from the same scenario content."""
    now = scenario_hashes(sc, path)["content_sha256"]
    was = base["scenario"].get("content_sha256")
    if was != now:
        raise RegressError(
            f"{sc.name}: scenario {path or sc.source} changed since the baseline {bpath} was written (content sha256 "
            f"{str(was)[:12]} -> {now[:12]}): not comparable, not a regression; rerun with --update if the change "
            f"is intended")


def check_scenario(scenario, baseline_dir=None, strict: bool = False, config: RegressConfig | None = None,
                   progress=None) -> tuple[list[Row], list[str], dict]:
    """Run the baseline's config (or ``config``) on a scenario and compare.

    Returns (rows, notes, current result). Raises :class:`RegressError` for a
    missing/unreadable baseline or a scenario whose content changed.
    """
    sc, path = _load_scenario(scenario)
    bpath = _baseline_dir(baseline_dir) / f"{_scenario_key(sc, path)}.json"
    base = load_baseline(bpath)
    _require_same_scenario(base, sc, path, bpath)
    cfg = config or RegressConfig.from_dict(base["config"])
    cur = run_metrics(sc, cfg, progress=progress)
    rows = compare(base, cur)
    notes = _notes(base, cur)
    per = compare_per_seed(base, cur)
    n_diff = sum(r.verdict != "OK" for r in per)
    if strict:
        rows += [dataclasses.replace(r, subject=r.subject + " (strict)") for r in per]
    elif n_diff:
        notes.append(f"{n_diff} per-run value(s) differ from the baseline beyond rel {STRICT_REL:g} "
                     f"(not gated; --strict gates them)")
    return rows, notes, cur


# ----------------------------------------------------------------------------- CLI
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _parse_seeds(text: str) -> tuple:
    try:
        seeds = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    return seeds


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="python -m benchmarks.regress",
                 description="Path-quality regression check against stored baselines (see the module docstring).")
    ap.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                    help=f"bundled names or paths to TOML files (default: {' '.join(DEFAULT_SCENARIOS)})")
    ap.add_argument("--baseline-dir", metavar="DIR", help="where the baselines live (default: data/baselines)")
    ap.add_argument("--update", action="store_true", help="rewrite the baselines and print what changed")
    ap.add_argument("--strict", action="store_true", help="also gate every single run at rel 1e-6")
    ap.add_argument("--seeds", type=_parse_seeds, metavar="0,1,2", help="with --update: the seeds to use")
    ap.add_argument("--aco-iterations", type=int, metavar="N", help="with --update: ACO n_iterations")
    ap.add_argument("--aco-ants", type=int, metavar="N", help="with --update: ACO n_ants")
    ap.add_argument("--planners", nargs="+", metavar="NAME",
                    help="with --update: the planners to cover ('all': every registered planner; default: "
                         + " ".join(PAPER_PLANNERS) + ")")
    ap.add_argument("-q", "--quiet", action="store_true", help="print only rows that are not plain OK")
    return ap


def _update_config(args) -> RegressConfig:
    cfg = DEFAULT_CONFIG
    aco = dict(cfg.aco)
    if args.aco_iterations is not None:
        aco["n_iterations"] = args.aco_iterations
    if args.aco_ants is not None:
        aco["n_ants"] = args.aco_ants
    changes: dict = {"aco": aco}
    if args.seeds is not None:
        changes["seeds"] = args.seeds
        changes["refine_seeds"] = tuple(s for s in cfg.refine_seeds if s in args.seeds) or args.seeds[:1]
    if args.planners is not None:
        import acoplan

        if args.planners == ["all"]:
            changes["planners"] = None
        else:
            unknown = [p for p in args.planners if p not in acoplan.planners()]
            if unknown:
                raise ValueError(f"unknown planner(s) {', '.join(unknown)}; available: {', '.join(acoplan.planners())}")
            changes["planners"] = tuple(args.planners)
    return dataclasses.replace(cfg, **changes)


def _describe_config(cfg: dict) -> str:
    aco = ", ".join(f"{k}={v}" for k, v in cfg.get("aco", {}).items()) or "defaults"
    ro = ", ".join(f"{k}={v}" for k, v in cfg.get("refine_options", {}).items()) or "defaults"
    pl = cfg.get("planners")
    pl = "all registered" if pl is None else ("the built-in ones" if tuple(pl) == PAPER_PLANNERS else ", ".join(pl))
    return (f"planners: {pl}; seeds {cfg.get('seeds')}, ACO {aco}, spline of {cfg.get('spline_of')}, refine from "
            f"{cfg.get('refine_from')} (seeds {cfg.get('refine_seeds')}, options {ro})")


def main(argv=None) -> int:
    """The command line (see the module docstring); returns the exit status."""
    ap = _parser()
    try:
        args = ap.parse_args(argv)
        if (args.seeds is not None or args.aco_iterations is not None or args.aco_ants is not None
                or args.planners is not None) and not args.update:
            ap.error("--seeds, --aco-iterations, --aco-ants and --planners only apply with --update (a check "
                     "re-runs the baseline's own config)")
    except SystemExit as exc:  # argparse: --help (0) or a one-line error (2)
        return int(exc.code or 0)
    out = sys.stdout
    scen_args = args.scenarios or list(DEFAULT_SCENARIOS)
    from acoplan import ScenarioError

    # resolve every scenario first: a broken file is a one-line exit 2 before any work
    scenarios = []
    try:
        for a in scen_args:
            scenarios.append(_load_scenario(a))
        cfg = _update_config(args) if args.update else None
    except ScenarioError as exc:
        print(f"regress: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as exc:
        print(f"regress: error: {exc}", file=sys.stderr)
        return 2
    bdir = _baseline_dir(args.baseline_dir)
    keys = [_scenario_key(sc, p) for sc, p in scenarios]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        print(f"regress: error: two scenarios share the baseline name {dup[0]!r}", file=sys.stderr)
        return 2
    if args.update:
        # the baselines must be writable before spending minutes on them
        problem = _baseline_dir_problem(bdir, [bdir / f"{k}.json" for k in keys])
        if problem:
            print(f"regress: error: --baseline-dir {bdir}: {problem}", file=sys.stderr)
            return 2
    if not args.update:
        # all baselines must be there and readable before spending minutes
        try:
            for sc, p in scenarios:
                bpath = bdir / f"{_scenario_key(sc, p)}.json"
                _require_same_scenario(load_baseline(bpath), sc, p, bpath)
        except RegressError as exc:
            print(f"regress: error: {exc}", file=sys.stderr)
            return 2

    t0 = time.perf_counter()
    failed = []
    for (sc, p), key in zip(scenarios, keys):
        bpath = bdir / f"{key}.json"
        if args.update:
            old = None
            if bpath.is_file():
                try:
                    old = load_baseline(bpath)
                except RegressError as exc:
                    print(f"note: replacing unreadable baseline: {exc}", file=out)
            cur = run_metrics(sc, cfg)
            write_baseline(cur, bpath)
            print(f"== {key}: wrote {_display_path(bpath)} ({cur['timing_s']['total']:.1f} s; "
                  f"{_describe_config(cur['config'])})", file=out)
            if old is None:
                print("   new baseline:", file=out)
                print(format_table(compare({}, cur)), file=out)
                continue
            if old["scenario"].get("content_sha256") != cur["scenario"]["content_sha256"]:
                print("   the scenario's content changed since the previous baseline", file=out)
            if old.get("config") != cur["config"]:
                oc, nc = old.get("config", {}), cur["config"]
                diff = "; ".join(f"{k} {oc.get(k)!r} -> {nc.get(k)!r}" for k in sorted(set(oc) | set(nc))
                                 if oc.get(k) != nc.get(k))
                print(f"   config changed: {diff}", file=out)
            rows = compare(old, cur)
            changed = [r for r in rows if r.verdict != "OK" or r.baseline != r.now]
            per = [r for r in compare_per_seed(old, cur) if r.verdict != "OK"]
            if not changed and not per:
                print("   no metric changed", file=out)
            else:
                if changed:
                    print("   changed gated metrics (verdict relative to the previous baseline):", file=out)
                    print(format_table(changed), file=out)
                if per:
                    print(f"   {len(per)} per-run value(s) changed beyond rel {STRICT_REL:g}", file=out)
            continue
        try:
            rows, notes, cur = check_scenario(sc, bdir, strict=args.strict)
        except RegressError as exc:  # the file changed under us since the pre-check
            print(f"regress: error: {exc}", file=sys.stderr)
            return 2
        base = load_baseline(bpath)
        n_reg = sum(r.verdict == "REGRESSED" for r in rows)
        n_imp = sum(r.verdict == "IMPROVED" for r in rows)
        n_new = sum(r.verdict == "NEW" for r in rows)
        print(f"== {key} ({_display_path(p) or sc.source}; baseline {_display_path(bpath)}, "
              f"{base.get('generated_utc', '?')}; {cur['timing_s']['total']:.1f} s)", file=out)
        print(f"   config: {_describe_config(cur['config'])}", file=out)
        print(format_table(rows, only_changed=args.quiet), file=out)
        for n in notes:
            print(f"   note: {n}", file=out)
        verdict = "REGRESSED" if n_reg else "OK"
        print(f"   {key}: {verdict}: {n_reg} regressed, {n_imp} improved, {n_new} new, "
              f"{len(rows) - n_reg - n_imp - n_new} ok", file=out)
        if n_reg:
            failed.append(key)
            print("   regressed: " + "; ".join(r.label for r in rows if r.verdict == "REGRESSED"), file=out)
        out.flush()
    dt = time.perf_counter() - t0
    if args.update:
        print(f"updated {len(scenarios)} baseline(s) in {bdir} ({dt:.1f} s)", file=out)
        return 0
    if failed:
        print(f"REGRESSION in {', '.join(failed)} ({dt:.1f} s)", file=out)
        return 1
    print(f"all {len(scenarios)} scenario(s) within tolerance ({dt:.1f} s)", file=out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
