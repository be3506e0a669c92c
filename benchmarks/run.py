"""Benchmark the planners of acoplan, their spline smoothing and the Drake refinement.

    python -m benchmarks.run simple complex                 # the full benchmark
    python -m benchmarks.run simple --quick --no-plots      # CI smoke run
    python -m benchmarks.run tests/data/small.toml --planners astar astar-layered
    python -m benchmarks.run simple --planners aco-proposed ompl-rrtstar@2s ompl-bitstar --ompl-seeds 10
    python -m benchmarks.run corners-relief --worlds 0:100 --seeds 3 --stages raw --scheduler dask-local:2

World families (benchmarks/families.py, docs/sweeps.md): a FAMILY.toml (a
``[family]`` table; bundled ones in data/families/ by name) with ``--worlds A:B``
generates worlds A..B-1, the same on every machine, writes each to
``--out``/worlds/ as an ordinary scenario file and benchmarks them like any
scenario; the report then gives statistics across the worlds
(benchmarks/stats.py) instead of a section per world. Worlds whose start or
goal cannot be placed are skipped and counted.

Where runs execute (benchmarks/executors.py): ``--scheduler local`` (default:
``--jobs`` worker processes), ``dask-local:N`` (a dask.distributed LocalCluster
started and stopped here) or ``dask://host:port`` (a running cluster). Every
worker is set up by :func:`_worker_init` and runs :func:`execute`, so records
are identical on every scheduler; they are written as they complete, and
resume works the same.

What runs, per scenario:

raw      every planner; stochastic ones (the ACO variants) once per seed
         index 0..N-1, deterministic ones (astar, astar-layered: the seed
         changes nothing) once per scenario and reported as such; repeating
         them would only measure timing noise.
         OMPL reference planners (default: ompl-rrtstar and ompl-bitstar,
         acoplan.ompl_planners) run once per budget of ``--ompl-budgets``
         (default ``1s 5s``, ``0.2s 0.5s`` with --quick) as the planners
         ``ompl-rrtstar@1s``, ``ompl-rrtstar@5s``, ... on seed indices
         0..K-1 (``--ompl-seeds K``, default min(N, 3): ten seeds of 6 s per
         planner and scenario would triple the default run's time). A budget
         is seconds of wall clock (``1s``) or an iteration cap (``300it``).
spline   the cubic spline (acoplan.smoothing.spline_path) of every raw path.
refined  the Drake trajectory refinement (trajopt.refine) from each seed kind:
         the straight line start->goal, every planner's raw path (the OMPL
         references' included) and the spline of every raw path (for
         stochastic planners from every seed index, or the first
         ``--refine-seeds`` of them: the refinement is the most expensive stage).

Seeds: run i of a stochastic planner gets the seed
``SeedSequence([base, scenario key, i])`` (scenario key: from the hash of the
scenario file's content), so the numbers do not depend on the order of
scenarios on the command line, on scheduling or on ``--jobs``. OMPL run i gets
the same seed as ACO run i (it seeds OMPL's RNG). Every run is checked
independently (acoplan.check_path plus a dense vertical-gap test on the
analytic terrain), whatever the planner claimed.

Determinism: every ACO, A*, spline and refined number is reproducible: the
same for any --jobs and on a rerun. OMPL under a wall-clock budget is not: the
number of iterations it gets in the budget depends on the machine's speed and
load (and on what else runs with --jobs > 1), so the same seed gives different
paths, and so do their splines and refinements. Iteration budgets (``300it``)
make OMPL's rows reproducible too (single-threaded planners). The report says
which rows are such references.

Outputs in ``--out``: runs.jsonl (the durable log, one line per finished run;
rerunning with the same --out reuses every finished run; a run's key holds
its OMPL budget), results.json, results.db (OMPL benchmark schema: Planner
Arena's ``plannerarena.database.load_database`` reads it), ompl_logs/ (one OMPL
benchmark log per scenario: ``ompl_benchmark_statistics.py -d x.db LOG``
turns it into a database), summary.md and PNG figures. See
benchmarks/store.py and benchmarks/ompl_log.py for the formats.
"""

from __future__ import annotations

import os

# One thread per process: workers are the parallelism, and the same thread
# count in-process (--jobs 1) and in workers keeps the numbers identical.
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import platform  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from collections import Counter, deque  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from .pipeline import SPLINE_OPTIONS, StageRecord  # noqa: E402
from .common import (  # noqa: E402
    DEFAULT_OMPL_BUDGETS, DEFAULT_OMPL_SEEDS, QUICK_OMPL_BUDGETS, RECORD_MODULES, STAGES, STRAIGHT, ScenarioRef,
    code_fingerprint, default_planners, derive_seed, info, is_deterministic, is_ompl, jsonable, label,
    module_fingerprint, parse_budget, resolve_scenario, split_spec, stable_hash,
)

#: bump when the content of a record changes: every key changes with it
RECORD_VERSION = 3
DEFAULT_SEEDS = 10
DEFAULT_REFINE_SEEDS = None  # all seeds
QUICK_SEEDS = 2
QUICK_ACO = {"n_iterations": 20, "n_ants": 10}
QUICK_REFINE_SEEDS = 1
#: decimals (metres) of stored curve samples (spline, trajectory): 1 mm
CURVE_DECIMALS = 3
#: curves (spline samples, trajectories) are checked and measured on all their samples (<= 5 m
#: apart) but stored thinned to about this spacing: a full-resolution store is ~40 MB per default run
STORE_SPACING_M = 20.0
STAGE_ORDER = {s: i for i, s in enumerate(STAGES)}
#: refinement backends the benchmark can run (scp: the default, whose runs keep their keys and labels)
REFINE_BACKENDS = ("scp", "gcs")
#: the seed kind of the seed-free GCS reference (trajopt.gcs.reference)
SEED_FREE = "seed-free"
#: its time budget (s)
SEED_FREE_BUDGET_S = 30.0
#: a dask sweep whose cluster has had no worker this long gives up (finished runs are kept)
NO_WORKER_TIMEOUT_S = 300.0
# how long a run's worker must have been gone before the run is handed out again if no worker runs it
ORPHAN_GRACE_S = 5.0


class UsageError(Exception):
    """Bad arguments or scenario files: exit 2 with one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m benchmarks.run",
        description="Benchmark acoplan's planners (the paper's four ACO variants, A*, and OMPL's RRT* and BIT* "
                    "as reference rows), the cubic-spline smoothing and the Drake trajectory refinement on one or "
                    "more scenarios; print the paper's tables with our numbers and write results.json, results.db "
                    "(OMPL schema, read by Planner Arena), ompl_logs/<scenario>.log (OMPL benchmark logs), "
                    "summary.md and figures to --out. Rerunning with the same --out resumes: finished runs are "
                    "not redone.",
        epilog="Stochastic planners (the ACO variants) run once per seed index with seeds derived from "
               "the scenario file's content and the index (SeedSequence), so numbers do not depend on order or "
               "--jobs; deterministic ones (astar, astar-layered) once per scenario. OMPL reference planners run "
               "per budget on the first --ompl-seeds seed indices; under a wall-clock budget their results are "
               "NOT reproducible (they depend on machine speed and load). Every raw path is smoothed "
               "(stage spline) and refined with Drake (stage refined), as is the straight line start->goal. "
               "A run is reused on a rerun when its scenario file, planner, stage, seed, configuration and the "
               "source code of acoplan (and trajopt, for refined runs) are unchanged. "
               "Exit status: 0 on success, 2 on bad arguments or scenario files, 1 if runs raised "
               "errors, 130 if interrupted (finished runs are kept; rerun the same command to resume).",
    )
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                   help="a scenario name from data/scenarios/ (e.g. simple, complex) or a path to a TOML file; "
                        "or a world family (a TOML file with a [family] table, or the name of one in "
                        "data/families/, e.g. corners-relief): its worlds --worlds are generated, written to "
                        "DIR/worlds/ as scenario files and benchmarked, with statistics across the worlds")
    p.add_argument("--worlds", default=None, metavar="A:B",
                   help="the worlds of every family given: indices A..B-1 (0:100) or one index I. World i of a "
                        "family is the same on every machine (seeded by the family's content and i)")
    p.add_argument("--scheduler", default="local", metavar="S",
                   help="where runs execute: local (default: a pool of --jobs worker processes), dask-local:N "
                        "(a dask.distributed LocalCluster of N single-threaded workers, started and stopped "
                        "here) or dask://host:port (a running dask scheduler; the files must be at the same "
                        "paths on its workers). Dask needs pip install 'acoplan[dask]'. Records are identical "
                        "on every scheduler (except timings)")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help=f"seed indices per stochastic planner (default {DEFAULT_SEEDS}, {QUICK_SEEDS} with --quick); "
                        "deterministic planners (astar*) run once per scenario")
    p.add_argument("--planners", nargs="+", default=None, metavar="P",
                   help="planners to run (default: the registry's default and reference planners). An OMPL planner "
                        "(ompl-rrtstar, ompl-bitstar, ompl-informedrrtstar, ...) runs at every --ompl-budgets "
                        "budget, or at one budget given as ompl-rrtstar@2s / ompl-rrtstar@300it")
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output directory (default: results/); reused runs are read from DIR/runs.jsonl")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes (default: the number of CPUs available); --jobs 1 runs in-process. "
                        "Results are identical for any N (except timings)")
    p.add_argument("--quick", action="store_true",
                   help=f"CI mode: {QUICK_SEEDS} seeds, ACO with n_iterations={QUICK_ACO['n_iterations']} and "
                        f"n_ants={QUICK_ACO['n_ants']} (dataclasses.replace of each planner's config), "
                        f"refinement from {QUICK_REFINE_SEEDS} seed per planner, OMPL budgets "
                        + " ".join(QUICK_OMPL_BUDGETS))
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import MODULE (a dotted module name or a path to a .py file) before anything else, in "
                        "this process and in every worker, so that the planners it registers with "
                        "acoplan.register_planner can be benchmarked like the built-in ones (repeatable). A run's "
                        "reuse key holds the module's source: editing it redoes its runs")
    p.add_argument("--stages", nargs="+", choices=STAGES, default=list(STAGES), metavar="STAGE",
                   help="stages to run: raw spline refined (default: all; raw always runs, the others need it)")
    p.add_argument("--refine-seeds", type=int, default=None, metavar="K",
                   help=f"refine the paths of the first K seed indices of each stochastic planner "
                        f"(default: all --seeds, {QUICK_REFINE_SEEDS} with --quick; capped at --seeds). "
                        "Deterministic planners and the straight line are always refined once")
    p.add_argument("--refine-backends", nargs="+", choices=REFINE_BACKENDS, default=["scp"], metavar="B",
                   help="refinement backends (default: scp): every refined seed is refined by each; with gcs "
                        "also the seed-free GCS reference (trajopt.gcs.reference) once per scenario. Runs of "
                        "the default backend keep their keys (and labels refined(...)); gcs runs are labelled "
                        "gcs:refined(...)")
    p.add_argument("--base-seed", type=int, default=0, metavar="S", help="base of the seed derivation (default 0)")
    p.add_argument("--aco-iterations", type=int, default=None, metavar="R",
                   help="override every ACO variant's n_iterations (R_max)")
    p.add_argument("--aco-ants", type=int, default=None, metavar="M", help="override every ACO variant's n_ants")
    p.add_argument("--ompl-budgets", nargs="+", default=None, metavar="B",
                   help="budgets of the OMPL reference planners: seconds of wall clock (1, 1s, 0.5s) or an "
                        "iteration cap (300it: reproducible) (default: " + " ".join(DEFAULT_OMPL_BUDGETS)
                        + "; " + " ".join(QUICK_OMPL_BUDGETS) + " with --quick)")
    p.add_argument("--ompl-seeds", type=int, default=None, metavar="K",
                   help=f"seed indices per OMPL planner and budget: the first K of the ACO's (default "
                        f"min(--seeds, {DEFAULT_OMPL_SEEDS}); capped at --seeds). Their refinement follows "
                        "--refine-seeds")
    return p


# ---------------------------------------------------------------------------------- options

def aco_config(planner: str, args) -> object:
    """The ACOConfig a variant runs with in this benchmark (paper defaults unless overridden)."""
    from acoplan import aco

    cfg = aco.PLANNER_CONFIGS[planner]
    changes = dict(QUICK_ACO) if args.quick else {}
    if args.aco_iterations is not None:
        changes["n_iterations"] = args.aco_iterations
    if args.aco_ants is not None:
        changes["n_ants"] = args.aco_ants
    return dataclasses.replace(cfg, **changes) if changes else cfg


def _ompl_version() -> str | None:
    import importlib.metadata as md

    try:
        return md.version("ompl")
    except md.PackageNotFoundError:
        return None


def planner_options(planner: str, args) -> tuple[dict, dict]:
    """(keyword options for acoplan.plan, a JSON description of the configuration)."""
    base, budget = split_spec(planner)
    if budget is not None:  # an OMPL reference planner at one budget
        opts = {"time_s": budget.time_s, "max_iterations": budget.max_iterations}
        return opts, {"planner": base, "budget": budget.tag, **opts, "ompl_version": _ompl_version()}
    from acoplan import aco

    if planner in aco.PLANNER_CONFIGS:
        cfg = aco_config(planner, args)
        return {"config": cfg}, {"planner": planner, "config": jsonable(dataclasses.asdict(cfg))}
    return {}, {"planner": planner}


def refine_setup(sc, backend: str = "scp") -> tuple[object, object, dict]:
    """(limits, options, JSON description) for trajopt.refine on a scenario (default options but the backend)."""
    from trajopt import Limits, RefineOptions

    limits = Limits.from_scenario(sc)
    options = RefineOptions() if backend == "scp" else RefineOptions(backend=backend)
    return limits, options, {"limits": jsonable(limits), "options": jsonable(options)}


def refined_label(kind: str, backend: str = "scp") -> str:
    """``refined(kind)`` for the default backend, ``gcs:refined(kind)`` for another."""
    lab = label("refined", kind)
    return lab if backend == "scp" else f"{backend}:{lab}"


# ---------------------------------------------------------------------------------- workers

_SCENARIOS: dict = {}


def _worker_init(plugins=(), parent_pid=None, die_with_parent=True) -> None:
    """Set up a worker process: the local pool's initializer, and (``die_with_parent=False``) a dask
    worker's (benchmarks.executors), whose nanny already ends it when the nanny goes."""
    import threading

    # Ctrl-C is the parent's business: it cancels and reports; workers just die with it.
    if threading.current_thread() is threading.main_thread():  # signal handlers: main thread only
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if die_with_parent:
        # A worker dies with its parent, also when the parent is SIGKILLed (no orphans running on, each
        # holding hundreds of MB): on Linux the kernel kills it (prctl PR_SET_PDEATHSIG); everywhere a
        # watchdog thread ends it when the parent changes (an orphan is re-parented). Not for dask
        # workers: PR_SET_PDEATHSIG fires when the *thread* that started the process ends, and the
        # nanny starts its worker from a thread of its own.
        parent = os.getppid() if parent_pid is None else parent_pid
        if sys.platform.startswith("linux"):
            try:
                import ctypes

                ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
            except (OSError, AttributeError):
                pass
        if os.getppid() != parent:  # the parent died before the death signal was armed
            os._exit(1)

        def _watchdog():
            while True:
                time.sleep(0.5)
                if os.getppid() != parent:
                    os._exit(1)

        threading.Thread(target=_watchdog, name="parent-watchdog", daemon=True).start()
    # the workers are the parallelism: one numba thread each (the kernels' results do not depend on it)
    import numba

    numba.set_num_threads(1)
    # the user's planner modules register their planners in every worker as in the parent
    from acoplan.planning import load_plugin

    for m in plugins:
        load_plugin(m)


def _scenario(path: str, sha: str):
    """The worker's Scenario object for a file (kept, so its graph caches live across runs)."""
    from acoplan import Scenario

    from .common import scenario_sha256

    sc = _SCENARIOS.get(path)
    if sc is None:
        sc = Scenario.load(path)
        if scenario_sha256(sc, path) != sha:
            raise RuntimeError(f"{path} (or its raster) changed while the benchmark was running")
        _SCENARIOS[path] = sc
    return sc


#: every field a record has (the pipeline's StageRecord and the path note), None/empty by default
_EMPTY = {**{k: v for k, v in StageRecord("").fields().items() if k != "stage"}, "path_note": "", "path_m": []}


def _thin(points: np.ndarray, spacing_m: float = STORE_SPACING_M) -> np.ndarray:
    """Indices of a subset of curve samples about ``spacing_m`` apart along the curve, both ends kept."""
    p = np.asarray(points, dtype=float)
    if len(p) <= 2:
        return np.arange(len(p))
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    idx = np.searchsorted(d, np.arange(0.0, d[-1], spacing_m))
    return np.unique(np.concatenate([[0], idx, [len(p) - 1]]))


def _store_curve(out: dict, what: str) -> None:
    """Thin a curve's samples for the store (checks and metrics used all of them)."""
    pos = np.asarray(out["path_m"], dtype=float)
    keep = _thin(pos)
    out["path_m"] = np.round(pos[keep], CURVE_DECIMALS)
    out["path_m"][0], out["path_m"][-1] = pos[0], pos[-1]
    for k, dec in (("times_s", 4), ("velocities_mps", 4), ("accelerations_mps2", 5)):
        if out.get(k) is not None:
            out[k] = np.round(np.asarray(out[k])[keep], dec)
    out["path_note"] = (f"{len(keep)} of {len(pos)} {what} samples (about {STORE_SPACING_M:g} m apart); "
                        "checks and metrics used all samples")


def _run_raw(sc, task) -> dict:
    from .pipeline import plan_stage

    return plan_stage(sc, split_spec(task["planner"])[0], task["seed"], task["options"]).fields()


def _run_spline(sc, task) -> dict:
    from .pipeline import spline_stage

    src = np.asarray(task["input_path"], dtype=float).reshape(-1, 3)
    if len(src) < 2:
        return {"status": "no-input", "message": f"no raw path to smooth ({task['input_status']})"}
    out = spline_stage(sc, src, SPLINE_OPTIONS).fields()
    _store_curve(out, "spline")
    return out


def _run_refined(sc, task) -> dict:
    from .pipeline import judge_trajectory, refine_stage, spline_stage, straight_seed

    backend = task.get("backend", "scp")
    if task["planner"] == SEED_FREE:
        from trajopt.gcs import reference

        limits, options, _ = refine_setup(sc, backend)
        traj = reference(sc, limits, time_budget_s=SEED_FREE_BUDGET_S, options=options)
        out = judge_trajectory(sc, traj, limits, options, 0).fields()
        out["backend"] = backend
        if len(out["path_m"]):
            _store_curve(out, "trajectory")
        return out
    if task["planner"] == STRAIGHT:
        seed_path = straight_seed(sc)
    elif task["planner"].startswith("spline("):
        # the spline is recomputed from its raw path (deterministic): every sample, not the thinned store
        raw = np.asarray(task["input_path"], dtype=float).reshape(-1, 3)
        if len(raw) < 2:
            return {"status": "no-input", "message": f"no seed path to refine ({task['input_status']})"}
        seed_path = spline_stage(sc, raw, SPLINE_OPTIONS).path_m
    else:
        seed_path = np.asarray(task["input_path"], dtype=float).reshape(-1, 3)
        if len(seed_path) < 2:
            return {"status": "no-input", "message": f"no seed path to refine ({task['input_status']})"}
    limits, options, _ = refine_setup(sc, backend)
    rec, _traj = refine_stage(sc, seed_path, limits, options)
    out = rec.fields()
    if backend != "scp":
        out["backend"] = backend
    if len(out["path_m"]):
        _store_curve(out, "trajectory")
    return out


def _base_record(task: dict) -> dict:
    rec = dict(_EMPTY)
    rec.update({k: task[k] for k in ("key", "stage", "planner", "label", "seed", "seed_index", "source_key",
                                     "config", "deterministic")})
    sc_ref = task["scenario"]
    rec.update({"version": RECORD_VERSION, "scenario": sc_ref["name"], "scenario_file": sc_ref["path"],
                "scenario_hash": sc_ref["sha256"]})
    return rec


def error_record(task: dict, message: str, tb: str = "") -> dict:
    """A record of a run that raised (or whose worker died); such runs are retried on the next invocation."""
    rec = _base_record(task)
    rec.update({"status": "error", "message": message, "traceback": tb, "collision_free": False, "path_m": [],
                "wall_s": None})
    return jsonable(rec)


def execute(task: dict) -> dict:
    """Run one task (in a worker or in-process); never raises: errors become records."""
    t0 = time.perf_counter()
    rec = _base_record(task)
    try:
        sc = _scenario(task["scenario"]["path"], task["scenario"]["sha256"])
        run = {"raw": _run_raw, "spline": _run_spline, "refined": _run_refined}[task["stage"]]
        rec.update(run(sc, task))
    except Exception as exc:  # recorded, retried on the next run with the same --out
        rec = error_record(task, f"{type(exc).__name__}: {exc}", traceback.format_exc()[-4000:])
    rec["wall_s"] = time.perf_counter() - t0
    return jsonable(rec)


# ---------------------------------------------------------------------------------- the task graph

class Benchmark:
    """Builds the tasks of a request, runs the missing ones and collects the records."""

    def __init__(self, args, refs: list[ScenarioRef], scenarios: dict, store, pbar=None):
        self.args = args
        self.refs = refs
        self.scenarios = scenarios  # sha -> Scenario (main process copy)
        self.store = store
        self.pbar = pbar
        self.records: dict[str, dict] = {}
        self.executed = 0
        self.reused = 0
        self.errors = 0
        self._refine_cfg: dict = {}
        self._planner_cfg = {p: planner_options(p, args) for p in args.planners}
        # Run keys hold the code that produced the run: acoplan, the benchmark's own record code,
        # the planner's module when it lives outside acoplan (a plugin), and trajopt for refined runs.
        self.code = {"acoplan": code_fingerprint("acoplan"),
                     "benchmarks": stable_hash([module_fingerprint(m) for m in RECORD_MODULES])}
        if "refined" in args.stages:
            self.code["trajopt"] = code_fingerprint("trajopt")
        self._planner_code = {}
        for p in args.planners:
            mod = info(p).module
            self._planner_code[p] = None if mod.startswith("acoplan.") else {mod: module_fingerprint(mod)}

    def _code(self, planner: str, *parts) -> dict:
        """The code a run of ``planner`` (a spec or a seed kind) depends on."""
        from .common import inner_planner

        code = {k: self.code[k] for k in parts}
        base = inner_planner(planner)
        extra = self._planner_code.get(base)
        if extra:
            code["planner"] = extra
        return code

    # -- sizes ------------------------------------------------------------------
    def seed_indices(self, planner: str) -> range:
        if is_deterministic(planner):
            return range(1)
        if is_ompl(planner):
            return range(self.args.ompl_seeds)
        return range(self.args.seeds)

    def refine_indices(self, planner: str) -> range:
        if is_deterministic(planner):
            return range(1)
        return range(min(self.args.refine_seeds, len(self.seed_indices(planner))))

    def total(self) -> int:
        n = 0
        st = self.args.stages
        for _ in self.refs:
            for p in self.args.planners:
                k = len(self.seed_indices(p))
                r = len(self.refine_indices(p))
                n += k
                if "spline" in st:
                    n += k
                if "refined" in st:
                    n += r * (2 if "spline" in st else 1) * len(self._backends())
            if "refined" in st:
                n += len(self._backends()) + (1 if "gcs" in self._backends() else 0)
        return n

    # -- tasks --------------------------------------------------------------------
    def _task(self, ref: ScenarioRef, stage, planner, seed_index, seed, key, config, source=None, options=None):
        return {"key": key, "stage": stage, "planner": planner, "label": label(stage, planner),
                "scenario": {"name": ref.name, "path": ref.path, "sha256": ref.sha256},
                "seed_index": seed_index, "seed": seed, "config": config, "options": options or {},
                "deterministic": is_deterministic(planner) or planner == STRAIGHT,
                "source_key": None if source is None else source["key"],
                "input_path": None if source is None else source.get("path_m") or [],
                "input_status": None if source is None else f"{source.get('label')}: {source.get('status')}"}

    def _refine_config(self, ref: ScenarioRef, backend: str = "scp") -> dict:
        k = (ref.sha256, backend)
        if k not in self._refine_cfg:
            self._refine_cfg[k] = refine_setup(self.scenarios[ref.sha256], backend)[2]
        return self._refine_cfg[k]

    def _backends(self) -> list[str]:
        return [b for b in REFINE_BACKENDS if b in getattr(self.args, "refine_backends", ["scp"])]

    def _refined_task(self, ref, kind, seed_index, seed, backend, key_parts, config, source=None):
        """A refined task of one backend; the default backend's key and label are those of before."""
        cfg = self._refine_config(ref, backend)
        if backend == "scp":
            key = stable_hash(RECORD_VERSION, "refined", *key_parts(cfg))
        else:
            key = stable_hash(RECORD_VERSION, "refined", *key_parts(cfg), {"backend": backend})
        task = self._task(ref, "refined", kind, seed_index, seed, key, dict(config, refine=cfg), source=source)
        if backend != "scp":
            task["label"] = refined_label(kind, backend)
            task["backend"] = backend
        return task

    def initial_tasks(self) -> list[dict]:
        tasks = []
        for ref in self.refs:
            if "refined" in self.args.stages:
                for b in self._backends():
                    tasks.append(self._refined_task(
                        ref, STRAIGHT, 0, None, b,
                        lambda cfg: (ref.sha256, STRAIGHT, cfg, self._code(STRAIGHT, *self.code)), {}))
                if "gcs" in self._backends():
                    tasks.append(self._refined_task(
                        ref, SEED_FREE, 0, None, "gcs",
                        lambda cfg: (ref.sha256, SEED_FREE, cfg, SEED_FREE_BUDGET_S, self._code(SEED_FREE, *self.code)),
                        {}))
            for p in self.args.planners:
                options, cfg = self._planner_cfg[p]
                for i in self.seed_indices(p):
                    seed = derive_seed(self.args.base_seed, ref.sha256, i)
                    key = stable_hash(RECORD_VERSION, "raw", ref.sha256, p, seed, cfg,
                                  self._code(p, "acoplan", "benchmarks"))
                    tasks.append(self._task(ref, "raw", p, i, seed, key, cfg, options=options))
        # the long OMPL runs first (longest budget first): a shorter makespan with --jobs > 1. The order
        # changes no number (seeds and keys do not depend on it).
        return sorted(tasks, key=lambda t: -(t["options"].get("time_s") or 0.0) if is_ompl(t["planner"]) else 0.0)

    def dependents(self, rec: dict) -> list[dict]:
        st = self.args.stages
        ref = next(r for r in self.refs if r.sha256 == rec["scenario_hash"])
        out = []
        if rec["stage"] == "raw":
            if "spline" in st:
                key = stable_hash(RECORD_VERSION, "spline", rec["key"], SPLINE_OPTIONS,
                                  self._code(rec["planner"], "acoplan", "benchmarks"))
                out.append(self._task(ref, "spline", rec["planner"], rec["seed_index"], rec["seed"], key,
                                      {"source": rec["config"], "spline": SPLINE_OPTIONS}, source=rec))
        if rec["stage"] in ("raw", "spline") and "refined" in st \
                and rec["seed_index"] in self.refine_indices(rec["planner"]):
            kind = rec["planner"] if rec["stage"] == "raw" else f"spline({rec['planner']})"
            for b in self._backends():
                task = self._refined_task(ref, kind, rec["seed_index"], rec["seed"], b,
                                          lambda cfg: (rec["key"], cfg, self._code(kind, *self.code)),
                                          {"source": rec["config"]}, source=rec)
                if rec["stage"] == "spline":
                    # the worker recomputes the spline from the raw path (the store holds thinned samples)
                    raw = self.records[rec["source_key"]]
                    task["input_path"] = raw.get("path_m") or [] if rec.get("path_m") else []
                out.append(task)
        return out

    # -- execution -------------------------------------------------------------------
    def _finish(self, rec: dict, reused: bool, ready: deque) -> None:
        if not reused:
            self.store.append(rec)
            self.executed += 1
        else:
            self.reused += 1
        self.records[rec["key"]] = rec
        deps = self.dependents(rec)
        if rec.get("status") == "error":
            # no dependents: they would be stored as "no input" under the keys the retried run will
            # have on the next invocation (a run's key does not depend on how it ended)
            self.errors += 1
            skipped, deps = self._count_tree(deps), []
            if self.pbar is not None:
                self.pbar.total -= skipped
        if self.pbar is not None:
            self.pbar.update(1)
            self.pbar.set_postfix_str(f"{rec['scenario']} {rec['label']}", refresh=False)
        ready.extend(deps)

    def _count_tree(self, tasks) -> int:
        """How many runs these tasks and their dependents would be (for the progress bar)."""
        n = 0
        for t in tasks:
            n += 1
            if t["stage"] == "spline" and "refined" in self.args.stages \
                    and t["seed_index"] in self.refine_indices(t["planner"]):
                n += len(self._backends())  # its refined(spline(...)), per backend
        return n

    def run(self, make_executor=None) -> None:
        """Run the missing tasks: in-process, or on the executor ``make_executor()`` builds
        (benchmarks.executors: the local process pool or a dask cluster).

        Up to ``executor.depth`` tasks per worker slot are in flight (the next one waits on the worker
        while the current one runs, so a worker never idles for the round trip to this process), handed
        out by world affinity (a worker keeps the worlds it has built). A worker that dies costs the run
        it was executing: an error record (retried on the next invocation); the runs queued behind it
        are handed out again, and a fresh worker takes its place (dask: the scheduler reruns a dead
        worker's runs elsewhere first).
        """
        from .executors import TaskQueue, TaskRequeued, WorkerLost

        ready = deque(self.initial_tasks())
        self.executor = make_executor() if make_executor else None
        if self.executor is None:
            while ready:
                task = ready.popleft()
                if self.store.done(task["key"]):
                    self._finish(self.store.get(task["key"]), True, ready)
                else:
                    self._finish(execute(task), False, ready)
            return
        ex = self.executor
        queue = TaskQueue(ready)
        inflight: dict = {}  # handle -> (task, slot)
        no_worker_since = None
        gone_since: dict = {}  # handle -> when its slot's worker was first seen gone
        while queue or inflight:
            slots = ex.slots()
            # runs whose worker died and that no other worker took up (dask, a cluster of one): handed out again
            now = time.monotonic()
            live_slots = set(slots)
            for h in [h for h, (_, slot) in inflight.items() if slot not in live_slots]:
                gone_since.setdefault(h, now)
            late = [h for h, t0 in gone_since.items() if h in inflight and now - t0 >= ORPHAN_GRACE_S]
            if late and hasattr(ex, "stranded"):
                for h in ex.stranded(late):
                    task, _slot = inflight.pop(h)
                    gone_since.pop(h, None)
                    ex.abandon(h)
                    queue.append(task)
            if slots:
                no_worker_since = None
            elif no_worker_since is None:
                no_worker_since = time.monotonic()
            elif time.monotonic() - no_worker_since > NO_WORKER_TIMEOUT_S:
                from .executors import SchedulerLost

                raise SchedulerLost(f"no dask worker for {NO_WORKER_TIMEOUT_S:g} s")
            live = {TaskQueue.group(s) for s in slots}
            load = Counter(slot for _, slot in inflight.values())
            depth = int(getattr(ex, "depth", 1))
            for slot in slots:
                while queue and load[slot] < depth:
                    # never leave everything idle while tasks remain
                    task = queue.pop_for(slot, live, force=not inflight)
                    if task is None:
                        break
                    if self.store.done(task["key"]):
                        self._finish(self.store.get(task["key"]), True, queue)
                        continue
                    inflight[ex.submit(slot, task)] = (task, slot)
                    load[slot] += 1
            if not inflight:
                if queue and not slots:  # a dask cluster with no worker (yet): wait for one
                    time.sleep(0.5)
                continue
            for h in ex.wait(list(inflight), timeout=1.0):
                task, _slot = inflight.pop(h)
                gone_since.pop(h, None)
                try:
                    rec = ex.result(h)
                except TaskRequeued:  # it was waiting behind a run whose worker died: not run yet
                    queue.append(task)
                    continue
                except WorkerLost as exc:
                    rec = error_record(task, str(exc))
                self._finish(rec, False, queue)

    def ordered_records(self) -> list[dict]:
        order = {r.sha256: r.index for r in self.refs}
        plist = list(self.args.planners)

        def key(r):
            base = r["planner"]
            inner = base[len("spline("):-1] if base.startswith("spline(") else base
            pi = plist.index(inner) if inner in plist else -1
            return (order[r["scenario_hash"]], STAGE_ORDER[r["stage"]], pi, base.startswith("spline("),
                    r["seed_index"])

        return sorted(self.records.values(), key=key)


# ---------------------------------------------------------------------------------- main

def _cpuinfo() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip() + f" ({os.cpu_count()} logical CPUs)"
    except OSError:
        pass
    return f"{platform.processor() or platform.machine()} ({os.cpu_count()} logical CPUs)"


def _versions() -> dict:
    import importlib.metadata as md

    v = {"python": platform.python_version()}
    for pkg in ("acoplan", "numpy", "scipy", "numba", "drake", "matplotlib", "ompl", "distributed"):
        try:
            v[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            v[pkg] = None
    return v


def parse_args(argv):
    args = build_parser().parse_args(argv)
    args.jobs_given = args.jobs is not None
    if not args.out.strip():  # Path("") is the current directory: never what was meant
        raise UsageError(f"--out must name a directory, got {args.out!r}")
    if "\0" in args.out:
        raise UsageError(f"--out {args.out!r}: a path cannot hold a NUL byte")
    from acoplan.planning import load_plugin

    for m in args.plugin:
        try:
            load_plugin(m)
        except Exception as exc:  # the user's module: whatever it raised, say which module and what
            raise UsageError(f"--plugin {m}: cannot import it: {type(exc).__name__}: {exc}") from None
    if args.seeds is None:
        args.seeds = QUICK_SEEDS if args.quick else DEFAULT_SEEDS
    if args.refine_seeds is None:
        args.refine_seeds = QUICK_REFINE_SEEDS if args.quick else (DEFAULT_REFINE_SEEDS or args.seeds)
    args.refine_seeds = min(args.refine_seeds, args.seeds)
    if args.jobs is None:
        try:
            args.jobs = len(os.sched_getaffinity(0))
        except AttributeError:
            args.jobs = os.cpu_count() or 1
    for name, lo in (("seeds", 1), ("jobs", 1), ("refine_seeds", 0), ("aco_iterations", 1), ("aco_ants", 1),
                     ("ompl_seeds", 1)):
        v = getattr(args, name)
        if v is not None and v < lo:
            raise UsageError(f"--{name.replace('_', '-')} must be at least {lo}, got {v}")
    if args.base_seed < 0:
        raise UsageError(f"--base-seed must be non-negative, got {args.base_seed}")
    args.ompl_seeds = min(DEFAULT_OMPL_SEEDS if args.ompl_seeds is None else args.ompl_seeds, args.seeds)
    budgets = args.ompl_budgets or list(QUICK_OMPL_BUDGETS if args.quick else DEFAULT_OMPL_BUDGETS)
    try:
        budgets = list(dict.fromkeys(parse_budget(b) for b in budgets))
    except ValueError as exc:
        raise UsageError(f"--ompl-budgets: {exc}") from None
    args.ompl_budgets = [b.tag for b in budgets]
    import acoplan
    from acoplan.ompl_planners import _THREADED, OMPL_PLANNERS, ompl_available

    available = acoplan.planners()
    args.ompl_dropped = []
    if args.planners is None:
        planners = list(default_planners())
        if not ompl_available():  # the references are optional: the paper's rows run without them
            args.ompl_dropped = [p for p in planners if is_ompl(p)]
            planners = [p for p in planners if not is_ompl(p)]
    else:
        planners = list(dict.fromkeys(args.planners))
    expanded = []
    for p in planners:
        base, budget = p.split("@")[0], None
        if base not in available:
            raise UsageError(f"unknown planner {base!r} (available: {', '.join(available)})")
        if not is_ompl(base):
            if "@" in p:
                raise UsageError(f"{p!r}: a budget (@...) is for the OMPL planners only")
            expanded.append(p)
            continue
        if base == "ompl":
            raise UsageError("the generic 'ompl' planner needs a planner name: use one of "
                             + ", ".join(f"ompl-{k}" for k in OMPL_PLANNERS))
        if "@" in p:
            try:
                budget = split_spec(p)[1]
            except ValueError as exc:
                raise UsageError(f"{p!r}: {exc}") from None
        for b in [budget] if budget is not None else budgets:
            if not b.wall_clock and OMPL_PLANNERS[base[5:]][0] in _THREADED:
                raise UsageError(f"{base} grows its roadmap in a second thread: it takes a time budget "
                                 f"(e.g. {base}@1s), not {b.tag}")
            expanded.append(f"{base}@{b.tag}")
    args.planners = list(dict.fromkeys(expanded))
    if any(is_ompl(p) for p in args.planners) and not ompl_available():
        raise UsageError("the OMPL planners need the 'ompl' package: pip install 'acoplan[ompl]'")
    args.stages = [s for s in STAGES if s in set(args.stages) | {"raw"}]
    from .executors import SchedulerError, parse_scheduler
    from .families import parse_worlds

    try:
        args.scheduler_spec = parse_scheduler(args.scheduler, args.jobs, args.jobs_given)
    except SchedulerError as exc:
        raise UsageError(str(exc)) from None
    if args.scheduler_spec.kind == "dask-local":
        args.jobs = args.scheduler_spec.workers
    if args.scheduler_spec.kind != "local":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise UsageError(f"--scheduler {args.scheduler}: needs dask.distributed: "
                             "pip install 'acoplan[dask]'") from None
    try:
        args.world_range = None if args.worlds is None else parse_worlds(args.worlds)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return args


def _generate_worlds(args, fams, fam_figures, out: Path, refs: list, scenarios: dict) -> list[dict]:
    """Generate the --worlds of every family, write them to OUT/worlds/ and add them to ``refs``.

    Returns the families' entries of the run's metadata. A world whose start or goal cannot be placed
    is skipped and counted (never silently); a family none of whose worlds can be made is an error.
    """
    from acoplan import Scenario, ScenarioError

    from .common import scenario_sha256
    from .families import generate, worlds_dir, write_worlds

    entries = []
    pos = len(refs)
    for (fam, arg), fig in zip(fams, fam_figures):
        worlds, skipped = generate(fam, args.world_range)
        try:
            paths = write_worlds(out, fam, worlds)
        except OSError as exc:
            raise UsageError(f"cannot write the worlds of family {fam.name} to {worlds_dir(out, fam)}: "
                             f"{exc.strerror or exc}") from None
        r = args.world_range
        entry = {"name": fam.name, "arg": arg, "path": fam.path, "content_hash": fam.content_hash,
                 "description": fam.description, "summary": fam.describe(), "dir": str(worlds_dir(out, fam)),
                 "range": [r.start, r.stop], "requested": len(r), "figure": fig, "worlds": [],
                 "skipped": [{"index": k.index, "reason": k.reason, "attempts": k.attempts} for k in skipped]}
        for w, pth in zip(worlds, paths):
            try:
                sc = Scenario.load(str(pth))  # the file, as any later run reads it
            except ScenarioError as exc:
                entry["skipped"].append({"index": w.index, "reason": f"written file refused: {exc}"[:500],
                                         "attempts": w.attempt})
                continue
            sha = scenario_sha256(sc, pth)  # (a raster window: the file and the surface it gives)
            entry["worlds"].append({"index": w.index, "name": sc.name, "sha256": sha, "path": str(pth.resolve()),
                                    "draw": w.attempt})
            if sha in scenarios:
                continue
            refs.append(ScenarioRef(arg=f"{arg}#{w.index}", name=sc.name, path=str(pth.resolve()), sha256=sha,
                                    index=pos))
            pos += 1
            scenarios[sha] = sc
        entry["skipped"].sort(key=lambda k: k["index"])
        redrawn = sum(1 for w in worlds if w.attempt > 1)
        skip_txt = ""
        if entry["skipped"]:
            shown = ", ".join(str(k["index"]) for k in entry["skipped"][:10])
            more = ", ..." if len(entry["skipped"]) > 10 else ""
            skip_txt = (f" (start or goal could not be placed in {fam.attempts} draws: worlds {shown}{more}; "
                        f"first reason: {entry['skipped'][0]['reason']})")
        print(f"family {fam.name} ({fam.path}): worlds {r.start}:{r.stop}: {len(entry['worlds'])} generated"
              + (f" ({redrawn} redrawn)" if redrawn else "") + f", {len(entry['skipped'])} skipped{skip_txt}; "
              f"scenario files in {entry['dir']}/")
        if not entry["worlds"]:
            raise UsageError(f"family {fam.name}: none of the worlds {r.start}:{r.stop} could be generated"
                             + (f" ({entry['skipped'][0]['reason']})" if entry["skipped"] else ""))
        entries.append(entry)
    return entries


def ompl_note(args) -> str | None:
    """What the report and the console say about the OMPL reference rows, or None without them."""
    specs = [p for p in args.planners if is_ompl(p)]
    if not specs:
        return None
    bases = list(dict.fromkeys(split_spec(p)[0] for p in specs))
    budgets = list(dict.fromkeys(split_spec(p)[1] for p in specs))
    wall = any(b.wall_clock for b in budgets)
    refine = min(args.refine_seeds, args.ompl_seeds)
    text = (f"OMPL REFERENCE ROWS: {', '.join(bases)} at budget(s) {', '.join(b.describe() for b in budgets)} "
            f"({', '.join(specs)}), on seed indices 0..{args.ompl_seeds - 1} ({args.ompl_seeds} of the "
            f"{args.seeds} seeds of the ACO variants, same seeds; --ompl-seeds), refined from the first "
            f"{refine}. They are references, not the paper's algorithms.")
    if wall:
        text += (" Wall-clock budgets are NOT deterministic: how many iterations OMPL gets depends on the "
                 "machine's speed and load (and on --jobs), so these rows (and their splines and refinements) "
                 "change from run to run; iteration budgets (e.g. --ompl-budgets 300it) are reproducible.")
    return text


def _compile_first(jobs: int) -> None:
    """With a cold kernel cache, compile every kernel once, in parallel parts (acoplan.warmup), before
    the workers start: otherwise each worker compiles every kernel it meets, the same ones at the
    same time, and its first runs' times include the compilation."""
    from acoplan.warmup import ensure_warm

    ensure_warm(jobs=max(1, min(int(jobs), 2)), log=lambda line: print(line, file=sys.stderr, flush=True))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    t_start = time.time()  # temporary files of the atomic writer older than this are stale
    try:
        args = parse_args(argv)
        from acoplan import Scenario, ScenarioError

        from .families import FamilyError, family_path, load_family

        refs, scenarios, fams = [], {}, []
        for i, s in enumerate(args.scenarios):
            fpath = family_path(s)
            if fpath is not None:  # a world family: its worlds are generated once --out is ours
                try:
                    fam = load_family(fpath)
                except FamilyError as exc:
                    lines = [" ".join(ln.strip() for ln in str(p).splitlines()) for p in exc.problems]
                    raise UsageError("\n  ".join(ln for ln in lines if ln) or "invalid family file") from None
                if args.world_range is None:
                    raise UsageError(f"{s} is a world family: give the worlds to run with --worlds A:B "
                                     "(e.g. --worlds 0:100)")
                if all(f.content_hash != fam.content_hash for f, _ in fams):
                    fams.append((fam, s))
                continue
            try:
                ref = resolve_scenario(s, index=i)
                if ref.sha256 in scenarios:
                    continue  # the same file twice
                sc = Scenario.load(ref.path)
            except ScenarioError as exc:
                # one line per problem of the file: the first after "error:", the others indented below it
                lines = [" ".join(ln.strip() for ln in str(p).splitlines())
                         for p in (getattr(exc, "problems", None) or (str(exc),))]
                if getattr(exc, "omitted", 0):
                    lines.append(f"(and {exc.omitted} more problems not listed)")
                raise UsageError("\n  ".join(ln for ln in lines if ln) or "invalid scenario") from None
            refs.append(ref)
            scenarios[ref.sha256] = sc
        if args.world_range is not None and not fams:
            raise UsageError("--worlds is for world families (a TOML file with a [family] table, e.g. "
                             "data/families/corners-relief.toml); no family was given")
        if "refined" in args.stages:
            try:
                import trajopt  # noqa: F401
            except ImportError as exc:
                raise UsageError(f"the refined stage needs trajopt ({exc}); use --stages raw spline") from None
    except UsageError as exc:
        print(f"python -m benchmarks.run: error: {exc}", file=sys.stderr)
        return 2

    from . import report
    from .store import OutDirError, RunStore, StoreLocked, check_out_dir, record_problem, remove_stale_temps

    out = Path(args.out)
    # everything the run will write must be writable before any work: a read-only --out would
    # otherwise fail after the last run, at results.db
    in_place = []  # the figures are written in place (matplotlib), the rest replaced atomically
    if not args.no_plots:
        from .figures import _slug

        seen: dict[str, int] = {}
        for ref in refs:  # the names figures.make_all gives them
            base = _slug(scenarios[ref.sha256].name)
            seen[base] = seen.get(base, -1) + 1
            base = base if seen[base] == 0 else f"{base}-{seen[base]}"
            in_place += [f"{base}_{kind}.png" for kind in ("convergence", "paths", "profiles")]
    fam_figures = []  # one performance-profile figure per family (figures.make_all)
    seen_f: dict[str, int] = {}
    for fam, _ in fams:
        from .figures import _slug

        base = _slug(fam.name)
        seen_f[base] = seen_f.get(base, -1) + 1
        base = base if seen_f[base] == 0 else f"{base}-{seen_f[base]}"
        fam_figures.append(f"{base}_performance_profiles.png")
    if not args.no_plots:
        in_place += fam_figures
    try:
        check_out_dir(args.out, in_place)
        store = RunStore(out, check=record_problem)  # a record lacking what the harness reads is redone
    except (OutDirError, StoreLocked) as exc:
        print(f"python -m benchmarks.run: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"python -m benchmarks.run: error: cannot use --out {out}: {exc}", file=sys.stderr)
        return 2
    # the lock is ours: temporary files of a writer killed during the final writes can go
    stale = remove_stale_temps(out, t_start)
    if stale:
        print(f"note: removed {len(stale)} stale temporary file(s) of an interrupted run from {out}/: "
              + ", ".join(str(f.relative_to(out)) for f in stale[:5]) + (", ..." if len(stale) > 5 else ""))
    family_meta = []
    try:
        family_meta = _generate_worlds(args, fams, fam_figures, out, refs, scenarios)
    except UsageError as exc:
        store.close()
        print(f"python -m benchmarks.run: error: {exc}", file=sys.stderr)
        return 2

    notes = []
    if args.quick:
        ex = args.planners[0] if args.planners else None
        changes = ", ".join(f"{k}={v}" for k, v in QUICK_ACO.items())
        notes.append(f"QUICK MODE (CI): {args.seeds} seeds, ACO configs changed by dataclasses.replace({changes}) "
                     f"(paper defaults: n_iterations=100, n_ants=30), refinement from {args.refine_seeds} seed "
                     f"per stochastic planner, OMPL budgets {' '.join(args.ompl_budgets)}. Numbers are NOT "
                     f"comparable with a full run.")
    if args.aco_iterations or args.aco_ants:
        notes.append(f"ACO overrides: n_iterations={args.aco_iterations}, n_ants={args.aco_ants}")
    onote = ompl_note(args)
    if onote:
        notes.append(onote)
    if args.ompl_dropped:
        notes.append(f"OMPL reference planners {', '.join(args.ompl_dropped)} skipped: the 'ompl' package cannot "
                     "be imported (pip install 'acoplan[ompl]')")
    for n in notes:
        print(n)

    started = datetime.now(timezone.utc).astimezone()
    t0 = time.perf_counter()
    from tqdm import tqdm

    interrupted = False

    def _terminate(signum, frame):  # SIGTERM (and SIGINT where a shell ignored it) end the run like Ctrl-C
        raise KeyboardInterrupt

    old_term = signal.signal(signal.SIGTERM, _terminate)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, _terminate)
    with store:
        bench = Benchmark(args, refs, scenarios, store)
        total = bench.total()
        n_ompl = sum(1 for p in args.planners if is_ompl(p))
        ompl_txt = f" (OMPL: {n_ompl} planner@budget(s), {args.ompl_seeds} seed(s))" if n_ompl else ""
        from .executors import SchedulerError, SchedulerLost
        from .executors import make_executor as _make_executor

        spec = args.scheduler_spec
        if total and spec.kind in ("local", "dask-local"):
            _compile_first(args.jobs)
        try:
            executor = _make_executor(spec, args.jobs, tuple(args.plugin),
                                      paths=[r.path for r in refs] + [m for m in args.plugin if m.endswith(".py")],
                                      parent_pid=os.getpid())
        except SchedulerError as exc:
            signal.signal(signal.SIGTERM, old_term)
            print(f"python -m benchmarks.run: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            signal.signal(signal.SIGTERM, old_term)
            print("\ninterrupted while starting the dask cluster: no run was started", file=sys.stderr)
            return 130
        exec_desc = executor.describe() if executor is not None else "in-process"
        sched_txt = (f"--jobs {args.jobs}" if spec.kind == "local" else f"--scheduler {spec.text} ({exec_desc})")
        print(f"{len(refs)} scenario(s), {len(args.planners)} planner(s), {args.seeds} seed(s){ompl_txt}, stages "
              f"{' '.join(args.stages)}: {total} runs; {sched_txt}; out {out}/")
        if store.skipped_lines:
            print(store.note())
        lost = None
        with tqdm(total=total, unit="run", desc="benchmark", file=sys.stderr, dynamic_ncols=True) as pbar:
            bench.pbar = pbar
            bench.executor = None
            try:
                bench.run((lambda: executor) if executor is not None else None)
            except KeyboardInterrupt:
                interrupted = True
            except SchedulerLost as exc:
                lost = exc
            finally:
                if executor is not None:
                    executor.close(interrupted=interrupted or lost is not None)
                signal.signal(signal.SIGTERM, old_term)
        wall = time.perf_counter() - t0
        if lost is not None:
            print(f"\nthe dask scheduler was lost ({lost}): {bench.executed} new run(s) were saved to "
                  f"{store.path}; rerun the same command to resume", file=sys.stderr)
            return 1
        if interrupted:
            print(f"\ninterrupted: {bench.executed} new run(s) were saved to {store.path}; "
                  f"rerun the same command to resume", file=sys.stderr)
            return 130
        records = bench.ordered_records()
        meta = {
            "command": "python -m benchmarks.run " + " ".join(argv),
            "date": started.isoformat(timespec="seconds"),
            "hostname": socket.gethostname(), "cpuinfo": _cpuinfo(), "versions": _versions(),
            "scenarios": [dataclasses.asdict(r) for r in refs],
            "planners": args.planners, "stages": args.stages, "seeds": args.seeds,
            "refine_seeds": args.refine_seeds, "base_seed": args.base_seed, "jobs": args.jobs,
            "ompl": {"planners": [p for p in args.planners if is_ompl(p)], "budgets": args.ompl_budgets,
                     "seeds": args.ompl_seeds, "refine_seeds": min(args.refine_seeds, args.ompl_seeds),
                     "wall_clock": any(split_spec(p)[1].wall_clock for p in args.planners if is_ompl(p)),
                     "note": onote},
            "scheduler": spec.text, "executor": exec_desc,
            "worlds": args.worlds, "families": family_meta,
            "quick": args.quick, "notes": notes, "record_version": RECORD_VERSION, "code": bench.code,
            "runs_total": len(records), "executed_runs": bench.executed, "reused_runs": bench.reused,
            "error_runs": bench.errors, "wall_time_s": wall,
            "paper_note": "the paper's 10 km world publishes neither its peaks nor its start/goal: "
                          "absolute lengths are not comparable, only ratios and orderings",
        }
        report.write_outputs(out, meta, records, scenarios, plots=not args.no_plots)
    print(f"runs: {bench.executed} executed, {bench.reused} reused from {out / 'runs.jsonl'}, "
          f"{bench.errors} error(s); wall time {wall:.1f} s")
    if bench.errors:
        first = next(r for r in records if r.get("status") == "error")
        print(f"first error: {first['scenario']} {first['label']} seed {first['seed_index']}: {first['message']}",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
