"""Performance benchmark of acoplan's kernels: ``python -m benchmarks.perf [--quick] [--out DIR]``.

Everything runs in one process (subprocesses only where a clean state is the
point: peak memory per size, and the compile / warm-up time with an empty
numba cache), on the same grids: the 100 m and 50 m cells of ``simple`` and
``complex``.

Sections
--------
A*          ``acoplan.astar.astar_nodes`` against skimage's ``MCP_Geometric``
            (compiled Dijkstra, fully connected) and a plain ``heapq`` A*
            (:mod:`benchmarks.perf_reference`) on the SAME graph, built by
            :func:`mcp_graph`: MCP's semantics (an edge between two free
            nodes, cost = its length; start and goal at their nearest nodes).
            The three lengths must agree (ours vs heapq rel 1e-9, MCP 1e-6) or
            the run stops. Our A* on the real certified grid
            (``acoplan.plan(sc, "astar")``) is reported too.
ACO         every variant: time per run, ant-steps per second (``info``),
            and the rate of the plain-Python colony of
            :mod:`benchmarks.perf_reference` run with fewer iterations. The
            reference must reproduce the kernel's path exactly (same random
            numbers): checked on a tiny world and on every benchmark grid.
refine      trajopt's SCP backend against the KTO backend on an A* seed.
pipeline    graph build, plan, spline, refine per scenario (fresh scenario,
            fresh caches: what a user pays once), graph build separate.
scaling     cell 200 / 100 / 50 m and ants 25 / 50 / 100 / 200: time and
            peak memory, one subprocess per size, with log-log slopes.
warm-up     first calls in a fresh subprocess with an empty numba cache
            (``NUMBA_CACHE_DIR`` pointed at a new directory: the project's
            own cache is left alone), then with that cache filled, against
            the steady state.

Timings are medians over repeats (the machine may be shared: ratios measured
interleaved are the robust numbers; CPU-time medians are reported next to
wall-clock ones). Outputs in ``--out`` (default ``results/perf/``):
``perf.md`` (goals met / gaps, then every table), ``perf.json`` (raw
numbers), ``perf_scaling.png``.
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import gc
import itertools
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .perf_reference import heapq_astar, mcp_geometric_route, reference_colony

# ----------------------------------------------------------------------------- goals
GOAL_MCP_SPEEDUP = 5.0       # A* at least this many times faster than MCP_Geometric, on both grids
GOAL_ANT_RATE = 1.5e6        # ant-steps per second per core (every variant)
GOAL_ACO_RUN_S = 0.3         # one aco-proposed run on complex (100 m), after warm-up
GOAL_ACO_VS_REF = 30.0       # per-ant-step speed-up over the plain-Python colony
GOAL_REFINE_S = 0.3          # refinement of an A* seed on complex
GOAL_SLOPE = 1.15            # "no faster than ~linearly": log-log slope vs grid nodes
MEM_FLOOR_MB = 2.0           # memory deltas below this are noise: left out of the slope fit

SCENARIOS = ("simple", "complex")
CELLS = (100.0, 50.0)
SCALE_CELLS = (200.0, 100.0, 50.0)
SCALE_ANTS = (25, 50, 100, 200)
ROOT = Path(__file__).resolve().parent.parent


# ----------------------------------------------------------------------------- small helpers
def _now():
    return time.perf_counter(), time.process_time()


def timed(fn, repeats: int):
    """Run fn() ``repeats`` times: (median wall s, median CPU s, min wall s, last result)."""
    walls, cpus, out = [], [], None
    for _ in range(max(1, repeats)):
        w, c = _now()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return float(np.median(walls)), float(np.median(cpus)), float(np.min(walls)), out


def check_close(a: float, b: float, rel: float, what: str) -> float:
    """Relative difference of two lengths; AssertionError beyond ``rel``."""
    if not (math.isfinite(a) and math.isfinite(b)):
        if a == b:
            return 0.0
        raise AssertionError(f"{what}: {a} vs {b}")
    d = abs(a - b) / max(abs(a), abs(b), 1e-300)
    if d > rel:
        raise AssertionError(f"{what}: {a!r} vs {b!r} (rel. difference {d:.3g} > {rel:g})")
    return d


def slope(x, y) -> float:
    """Log-log slope (growth exponent) of y against x; nan with fewer than two usable points."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = (x > 0) & (y > 0) & np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def tiny_scenario(cell: float = 100.0):
    """2 km x 2 km x 600 m, three peaks across the diagonal (21 x 21 x 7 nodes at 100 m)."""
    from acoplan import Scenario

    peaks = [(700.0, 800.0, 450.0, 250.0, 300.0), (1300.0, 1200.0, 500.0, 300.0, 250.0),
             (1000.0, 300.0, 350.0, 200.0, 200.0)]
    return Scenario.from_dict({
        "name": "perf-tiny",
        "world": {"size_m": [2000.0, 2000.0, 600.0], "cell_m": cell},
        "terrain": {"base_m": 0.0, "peaks": [dict(zip(("x_m", "y_m", "h_m", "sx_m", "sy_m"), p)) for p in peaks]},
        "mission": {"start_m": [100.0, 150.0, 100.0], "goal_m": [1900.0, 1850.0, 120.0], "clearance_m": 30.0},
        "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0},
    }, source="perf-tiny")


def load(name: str, cell: float = 100.0):
    from acoplan import Scenario

    if name == "tiny":
        return tiny_scenario(cell)
    sc = Scenario.load(name)
    return sc if float(cell) == float(sc.cell[0]) and np.allclose(sc.cell, sc.cell[0]) else sc.with_cell(cell)


# ----------------------------------------------------------------------------- A*
def nearest_free(grid, point) -> np.ndarray:
    """The grid index of the free node nearest to a point (the nearest node when it is free)."""
    idx = grid.nearest_index(point)
    if grid.free[tuple(idx)]:
        return idx
    cand = np.argwhere(grid.free)
    if len(cand) == 0:
        raise ValueError("the grid has no free node")
    d = np.linalg.norm(cand * grid.cell_m - np.asarray(point, dtype=float), axis=1)
    return cand[int(np.argmin(d))]


def mcp_graph(grid, start_idx, goal_idx):
    """A 26-connected SearchGraph with MCP_Geometric's semantics.

    Edge n -> n + d exists iff both nodes are free (cost 1 on free nodes, inf on
    blocked: MCP's edge cost, the mean of the two node costs times the edge
    length, is then the length); no segment certification. Start and goal are
    the given nodes themselves, joined at cost 0.
    """
    from acoplan.grid import SearchGraph, _offsets

    dirs = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)], dtype=np.int64)
    shape = np.array(grid.shape)
    free = grid.free
    edge_ok = np.zeros((grid.n_nodes, len(dirs)), dtype=bool)
    full = np.zeros(grid.shape, dtype=bool)
    for d, off in enumerate(dirs):
        src = tuple(slice(max(0, -o), s - max(0, o)) for o, s in zip(off, shape))
        dst = tuple(slice(max(0, o), s - max(0, -o)) for o, s in zip(off, shape))
        full[:] = False
        full[src] = free[src] & free[dst]
        edge_ok[:, d] = full.ravel()
    s = int(grid.flat(np.asarray(start_idx)))
    g = int(grid.flat(np.asarray(goal_idx)))
    ps, pg = grid.positions(s).astype(float), grid.positions(g).astype(float)
    return SearchGraph("grid26", grid, dirs, _offsets(grid, dirs), np.linalg.norm(dirs * grid.cell_m, axis=1),
                       edge_ok, ps, pg, np.array([s], dtype=np.int64), np.zeros(1), np.array([g], dtype=np.int64),
                       np.zeros(1), bool(s == g))


def astar_compare(sc, repeats: int = 5, with_heapq: bool = True, with_certified: bool = True) -> dict:
    """Our A* vs MCP_Geometric vs heapq A* on one grid (lengths asserted equal)."""
    import acoplan
    from acoplan.astar import astar_nodes
    from acoplan.planning import graph_for

    cache = graph_for(sc)
    w, c = _now()
    grid = cache.grid
    grid_s = time.perf_counter() - w
    si, gi = nearest_free(grid, sc.start), nearest_free(grid, sc.goal)
    setup_s, _, _, g = timed(lambda: mcp_graph(grid, si, gi), 1)
    astar_nodes(g)  # compiled and the pages warm
    ours_w, ours_c, mcp_w, mcp_c, mcp_ctor = [], [], [], [], []
    res = mcp = None
    for _ in range(max(1, repeats)):  # interleaved: the ratio sees the same machine load
        w, c = _now()
        res = astar_nodes(g)
        ours_w.append(time.perf_counter() - w)
        ours_c.append(time.process_time() - c)
        mcp = mcp_geometric_route(grid.free, si, gi, grid.cell_m)
        t = mcp[2]
        mcp_w.append(t["find_s"] + t["tb_s"])
        mcp_c.append(t["find_cpu_s"] + t["tb_cpu_s"])
        mcp_ctor.append(t["ctor_s"])
    nodes, cost, expanded = res
    row = dict(scenario=sc.name, cell_m=float(grid.cell_m[0]), shape=list(grid.shape), nodes=int(grid.n_nodes),
               free_frac=float(grid.free.mean()), grid_build_s=grid_s, mcp_graph_build_s=setup_s,
               ours_s=float(np.median(ours_w)), ours_cpu_s=float(np.median(ours_c)), expanded=int(expanded),
               mcp_s=float(np.median(mcp_w)), mcp_cpu_s=float(np.median(mcp_c)),
               mcp_ctor_s=float(np.median(mcp_ctor)), len_ours=float(cost), len_mcp=float(mcp[0]),
               path_nodes_ours=int(len(nodes)), path_nodes_mcp=int(len(mcp[1])))
    row["rel_mcp"] = check_close(cost, mcp[0], 1e-6, f"A* vs MCP_Geometric length ({sc.name}, {row['cell_m']} m)")
    row["speedup_mcp"] = row["mcp_s"] / row["ours_s"]
    row["speedup_mcp_cpu"] = row["mcp_cpu_s"] / max(row["ours_cpu_s"], 1e-9)
    if with_heapq:
        hw, hc, _, href = timed(lambda: heapq_astar(g), 1)
        row.update(heapq_s=hw, heapq_cpu_s=hc, len_heapq=float(href[1]), heapq_expanded=int(href[2]),
                   speedup_heapq=hw / row["ours_s"])
        row["rel_heapq"] = check_close(cost, href[1], 1e-9, f"A* vs heapq A* length ({sc.name}, {row['cell_m']} m)")
    if with_certified:
        w0 = time.perf_counter()
        cert = cache.get("grid26")
        row["cert_graph_build_s"] = time.perf_counter() - w0
        acoplan.plan(sc, "astar")
        times, cpus = [], []
        for _ in range(max(1, repeats)):
            c = time.process_time()
            r = acoplan.plan(sc, "astar")
            cpus.append(time.process_time() - c)
            times.append(r.time_s)
        row.update(cert_s=float(np.median(times)), cert_cpu_s=float(np.median(cpus)), cert_len=float(r.length_m),
                   cert_expanded=int(r.info["expanded"]),
                   cert_status=r.status, cert_edges=int(cert.edge_ok.sum()))
    return row


# ----------------------------------------------------------------------------- ACO
def aco_reference_check(sc=None, n_ants: int = 8, n_iterations: int = 5, seed: int = 3) -> list[dict]:
    """Kernel vs plain-Python colony on a tiny world: the same path and history for the same random numbers."""
    from acoplan import aco
    from acoplan.planning import GraphCache

    sc = sc or tiny_scenario()
    cache = GraphCache(sc)
    rows = []
    for kind in ("layered", "grid26"):
        g = cache.get(kind)
        for name, base in aco.CONFIGS.items():
            cfg = dataclasses.replace(base, n_ants=n_ants, n_iterations=n_iterations)
            if kind == "grid26" and name in ("aco-traditional", "aco-proposed"):
                cfg = dataclasses.replace(cfg, prune_dead_ends=False)
            ref = reference_colony(g, cfg, seed)
            ker = aco.run_aco(g, cfg, seed)
            same_nodes = ker["nodes"].tolist() == ref["nodes"]
            hist = np.array(list(zip(ker["best_so_far"], ker["iteration_best"], ker["mean"], ker["finished"],
                                     ker["dead_ends"])), dtype=float)
            ok_hist = bool(np.allclose(hist, np.array(ref["history"], dtype=float), rtol=1e-9, atol=0,
                                       equal_nan=True))
            rel = check_close(ker["length_m"], ref["length_m"], 1e-9, f"ACO kernel vs reference ({name}, {kind})")
            if not (same_nodes and ok_hist and ker["ant_steps"] == ref["ant_steps"]):
                raise AssertionError(f"ACO kernel and reference differ ({name}, {kind}): nodes {same_nodes}, "
                                     f"history {ok_hist}, steps {ker['ant_steps']} vs {ref['ant_steps']}")
            finished = int(sum(h[3] for h in ref["history"]))
            rows.append(dict(graph=kind, variant=name, length_m=float(ker["length_m"]), rel=rel, same_path=same_nodes,
                             ant_steps=int(ker["ant_steps"]), finished=finished))
    if not any(r["finished"] for r in rows):
        raise AssertionError("no ant finished in the reference check: the comparison would be vacuous")
    return rows


def aco_bench(sc, repeats: int = 3, ref_iterations: int = 3, ref_ants: int | None = None,
              config_over: dict | None = None, variants=None) -> list[dict]:
    """Every ACO variant on the scenario's layered graph: time per run, ant-steps/s, vs the Python colony.

    The Python colony runs ``ref_iterations`` iterations (and ``ref_ants``
    ants, default the config's) and must give exactly the kernel's path for
    that reduced config; the speed-up compares per-ant-step rates.
    """
    import acoplan
    from acoplan import aco
    from acoplan.planning import graph_for

    from .perf_reference import _alive_python

    cache = graph_for(sc)
    g = cache.get("layered")
    alive = _alive_python(g)
    rows = []
    for name in (variants or list(aco.CONFIGS)):
        cfg = dataclasses.replace(aco.CONFIGS[name], **(config_over or {}))
        w = time.perf_counter()
        first = acoplan.plan(sc, name, seed=0, config=cfg)  # fills the lazy eta cache if this kind is new
        first_s = time.perf_counter() - w
        walls, cpus, kern, rates, steps = [], [], [], [], []
        r = first
        for rep in range(max(1, repeats)):
            w, c = _now()
            r = acoplan.plan(sc, name, seed=rep, config=cfg)
            walls.append(time.perf_counter() - w)
            cpus.append(time.process_time() - c)
            kern.append(r.info["kernel_s"])
            rates.append(r.info["ant_steps_per_s"])
            steps.append(r.info["ant_steps"])
        rcfg = dataclasses.replace(cfg, n_iterations=ref_iterations, n_ants=ref_ants or cfg.n_ants)
        ref = reference_colony(g, rcfg, 0, alive=alive)
        ker_w, ker_c, _, ker = timed(lambda: aco.run_aco(g, rcfg, 0), 3)
        same = ker["nodes"].tolist() == ref["nodes"] and ker["ant_steps"] == ref["ant_steps"]
        check_close(ker["length_m"], ref["length_m"], 1e-9, f"ACO kernel vs reference on {sc.name} ({name})")
        if not same:
            raise AssertionError(f"ACO kernel and reference differ on {sc.name} ({name})")
        ref_rate = ref["ant_steps"] / ref["time_s"]
        cpu_rate = float(np.median(np.array(steps) / np.maximum(cpus, 1e-9)))
        rows.append(dict(scenario=sc.name, cell_m=float(g.grid.cell_m[0]), variant=name, ants=cfg.n_ants,
                         iterations=cfg.n_iterations, first_run_s=first_s, run_s=float(np.median(walls)),
                         run_cpu_s=float(np.median(cpus)), kernel_s=float(np.median(kern)),
                         ant_steps=int(np.median(steps)), rate=float(np.median(rates)), rate_cpu=cpu_rate,
                         length_m=float(r.length_m), status=r.status,
                         ref_iterations=rcfg.n_iterations, ref_ants=rcfg.n_ants, ref_steps=int(ref["ant_steps"]),
                         ref_s=float(ref["time_s"]), ref_rate=ref_rate, ref_same_path=bool(same),
                         ref_finished=int(sum(h[3] for h in ref["history"])),
                         ref_len_m=float(ref["length_m"]), speedup_ref=float(np.median(rates)) / ref_rate,
                         speedup_ref_same_work=(ker["ant_steps"] / ker_w) / ref_rate))
    return rows


# ----------------------------------------------------------------------------- refinement
def refine_bench(sc, repeats: int = 3, backends=("scp", "kto"), slow_s: float = 5.0) -> list[dict]:
    """trajopt.refine on the scenario's A* path, per backend (a missing backend is reported, not fatal).

    After a first call (imports, solver set-up: reported as ``first_s``) each
    backend is timed ``repeats`` times; if the first call took more than
    ``slow_s`` it is the measurement.
    """
    import acoplan

    rows = []
    seed = acoplan.plan(sc, "astar")
    if not seed.success:
        return [dict(scenario=sc.name, backend=b, status="no A* seed", time_s=float("nan")) for b in backends]
    try:
        from trajopt import RefineOptions, refine
    except Exception as exc:  # noqa: BLE001 - trajopt is being finished elsewhere
        return [dict(scenario=sc.name, backend=b, status=f"trajopt unavailable: {exc}", time_s=float("nan"))
                for b in backends]
    for backend in backends:
        if backend == "kto":
            import importlib.util

            if importlib.util.find_spec("trajopt.kto") is None:
                rows.append(dict(scenario=sc.name, backend=backend, status="unavailable (no trajopt.kto module yet)",
                                 time_s=float("nan")))
                continue
        opt = RefineOptions(backend=backend)
        try:
            w, c = _now()
            tr = refine(sc, seed.path, options=opt)  # first call: imports, solver set-up
            first_s, first_cpu = time.perf_counter() - w, time.process_time() - c
            if first_s < slow_s:
                n_rep = repeats
                wm, cm, wmin, tr = timed(lambda: refine(sc, seed.path, options=opt), n_rep)
            else:  # a slow backend: its set-up is negligible, the first call is the measurement
                n_rep, wm, cm, wmin = 1, first_s, first_cpu, first_s
        except Exception as exc:  # noqa: BLE001
            rows.append(dict(scenario=sc.name, backend=backend, status=f"error: {type(exc).__name__}: {exc}",
                             time_s=float("nan")))
            continue
        rows.append(dict(scenario=sc.name, backend=backend, status=tr.status, feasible=bool(tr.feasible),
                         time_s=wm, cpu_s=cm, min_s=wmin, first_s=first_s, first_cpu_s=first_cpu, repeats=n_rep,
                         length_m=float(tr.metrics.length_m),
                         seed_length_m=float(seed.length_m), iterations=int(tr.iterations),
                         message=str(tr.message)[:160]))
    return rows


def refine_section(name: str, repeats: int, backends=("scp", "kto"), timeout_s: float = 300.0, log=print) -> list:
    """SCP in this process; KTO (slow, SNOPT, being finished elsewhere) in a subprocess with a time limit."""
    rows = []
    for b in backends:
        if b == "scp":
            rows += refine_bench(load(name), repeats=repeats, backends=("scp",))
            continue
        log(f"  refinement: {b} on {name} (subprocess, limit {timeout_s:.0f} s) ...")
        try:
            rows += _run_worker(["refine", name, b, str(repeats)], timeout=timeout_s)["rows"]
        except subprocess.TimeoutExpired:
            rows.append(dict(scenario=name, backend=b, status=f"timed out (> {timeout_s:.0f} s)",
                             time_s=float("nan"), feasible=False))
        except RuntimeError as exc:
            rows.append(dict(scenario=name, backend=b, status=f"error: {str(exc)[-200:]}", time_s=float("nan")))
    return rows


# ----------------------------------------------------------------------------- pipeline
def pipeline_bench(name: str, planner: str = "aco-proposed", repeats: int = 2, cell: float = 100.0) -> dict:
    """Fresh scenario, fresh caches: grid + graph build, plan, spline, refine (SCP)."""
    import acoplan
    from acoplan.planning import graph_for
    from acoplan.smoothing import spline_path
    from acoplan.world import clear_worlds

    kind = "grid26" if planner == "astar" else "layered"
    recs = []
    for _ in range(max(1, repeats)):
        sc = load(name, cell)
        clear_worlds()  # worlds are shared by content: start from nothing built
        t0 = time.perf_counter()
        cache = graph_for(sc)
        cache.grid
        t1 = time.perf_counter()
        cache.get(kind)
        t2 = time.perf_counter()
        res = acoplan.plan(sc, planner, seed=0)
        t3 = time.perf_counter()
        spl = spline_path(res.path, scenario=sc)
        t4 = time.perf_counter()
        rec = dict(grid_s=t1 - t0, graph_s=t2 - t1, plan_s=t3 - t2, spline_s=t4 - t3, length_m=float(res.length_m),
                   spline_free=spl.collision_free)
        try:
            from trajopt import refine

            tr = refine(sc, spl.samples_m)
            rec.update(refine_s=time.perf_counter() - t4, refine_feasible=bool(tr.feasible),
                       refined_length_m=float(tr.metrics.length_m))
        except Exception as exc:  # noqa: BLE001
            rec.update(refine_s=float("nan"), refine_feasible=False, refine_error=str(exc)[:120])
        rec["total_s"] = time.perf_counter() - t0
        recs.append(rec)
    out = dict(scenario=name, cell_m=cell, planner=planner, repeats=len(recs))
    for k in recs[0]:
        v = [r.get(k) for r in recs]
        out[k] = float(np.median(v)) if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) \
            else v[-1]
    out["build_s"] = out["grid_s"] + out["graph_s"]
    return out


# ----------------------------------------------------------------------------- memory metering (workers)
class Meter:
    """Peak resident memory of one stage: VmHWM reset before it (``/proc/self/clear_refs``).

    Falls back to ru_maxrss deltas (the increase of the process's high-water
    mark) where the reset is not allowed.
    """

    def __init__(self):
        self.can_reset = self._reset()
        try:
            self.libc = ctypes.CDLL("libc.so.6")
        except OSError:
            self.libc = None

    @staticmethod
    def _status(key: str) -> float:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return float(line.split()[1]) / 1024.0  # kB -> MB
        return float("nan")

    @staticmethod
    def _reset() -> bool:
        try:
            with open("/proc/self/clear_refs", "w") as fh:
                fh.write("5")
            return True
        except OSError:
            return False

    def rss(self) -> float:
        return self._status("VmRSS")

    def hwm(self) -> float:
        if self.can_reset:
            return self._status("VmHWM")
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    def stage(self, fn):
        """Run fn(): (result, wall s, CPU s, peak MB above the stage's start, retained MB)."""
        gc.collect()
        if self.libc is not None:
            self.libc.malloc_trim(0)
        if self.can_reset:
            self._reset()
        rss0 = self.rss()
        hwm0 = self.hwm()
        w, c = _now()
        out = fn()
        wall, cpu = time.perf_counter() - w, time.process_time() - c
        peak = self.hwm() - (rss0 if self.can_reset else hwm0)
        return out, wall, cpu, max(peak, 0.0), self.rss() - rss0


# ----------------------------------------------------------------------------- replanning
GOAL_REPLAN_ASTAR_S = 0.05
GOAL_REPLAN_ACO_S = 0.1


def replan_bench(name: str = "complex", cell: float = 100.0, n_starts: int = 10, seed: int = 0) -> dict:
    """World built once, then queries from new starts: end-to-end time per query (validation,
    links, search). Starts are drawn near the scenario's own start so the layering axis stays."""
    import acoplan

    sc = load(name, cell)
    # the build three times, each a fresh world (the machine's speed varies from one build to the next):
    # the medians of the wall time, of the CPU time and of each stage
    builds = []
    for _ in range(3):
        world = acoplan.World(sc)
        w0, c0 = time.perf_counter(), time.process_time()
        parts = {}
        for stage, fn in (("model", lambda: world.model), ("grid", lambda: world.grid),
                          ("grid26", lambda: world.core("grid26")), ("layered", lambda: world.problem().get("layered"))):
            t = time.perf_counter()
            fn()
            parts[stage] = time.perf_counter() - t
        builds.append((time.perf_counter() - w0, time.process_time() - c0, parts))
    build_s = float(np.median([b[0] for b in builds]))
    build_cpu_s = float(np.median([b[1] for b in builds]))
    build = {k: float(np.median([b[2][k] for b in builds])) for k in builds[0][2]}
    for planner in ("astar", "astar-layered", "aco-proposed"):
        acoplan.plan(world.problem(), planner, seed=0)  # the eta cache and the kernels warm
    rng = np.random.default_rng(seed)
    starts = []
    while len(starts) < n_starts:
        p = sc.start + np.array([rng.uniform(0, 600), rng.uniform(0, 600), rng.uniform(0, 300)])
        try:
            world.problem(start_m=p)
        except acoplan.ScenarioError:
            continue
        starts.append(p)
    # a diagonal mission's dominant axis flips between x and y as the start moves: each layered
    # graph is built once (the first query that needs it), then shared
    for p in starts:
        world.problem(start_m=p).get("layered")
    before = dict(world.builds)
    rows = {}
    for planner in ("astar", "astar-layered", "aco-proposed"):
        ts = []
        for i, p in enumerate(starts):
            w0 = time.perf_counter()
            r = acoplan.plan(world.problem(start_m=p), planner, seed=i)
            ts.append(time.perf_counter() - w0)
            if not r.success:
                raise AssertionError(f"replan {planner} from {p.tolist()}: {r.message}")
        rows[planner] = dict(median_s=float(np.median(ts)), max_s=float(np.max(ts)))
    if dict(world.builds) != before:
        raise AssertionError(f"a replan rebuilt part of the world: {before} -> {dict(world.builds)}")
    return dict(scenario=name, cell_m=cell, nodes=int(world.n_nodes), build_s=build_s, build_cpu_s=build_cpu_s,
                build_walls_s=[b[0] for b in builds], build_parts_s=build,
                layered_graphs=int(world.builds["layered"]), queries=n_starts, replan=rows)


def _warm_kernels():
    """Load (or compile) every kernel on a tiny world so that no stage below pays for it."""
    import acoplan
    from acoplan import aco

    sc = tiny_scenario()
    acoplan.plan(sc, "astar")
    acoplan.plan(sc, "aco-proposed", config=dataclasses.replace(aco.PROPOSED, n_ants=3, n_iterations=2))


def worker_scale_cell(name: str, cell: float, aco_repeats: int = 2, astar_repeats: int = 3) -> dict:
    import acoplan
    from acoplan.astar import astar_nodes
    from acoplan.grid import build_grid, grid26_graph, layered_graph
    from acoplan import aco

    from acoplan.collision import scenario_model

    _warm_kernels()
    m = Meter()
    sc = load(name, cell)
    out = dict(scenario=name, cell_m=cell, mem_method="VmHWM reset" if m.can_reset else "ru_maxrss delta",
               rss_start_mb=m.rss())
    # the clearance model (a slope raster of the terrain) does not depend on the cell size: its own stage
    model, *t = m.stage(lambda: scenario_model(sc))
    out["model"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
    grid, *t = m.stage(lambda: build_grid(sc, model))
    out.update(nodes=int(grid.n_nodes), shape=list(grid.shape))
    out["grid"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
    g26, *t = m.stage(lambda: grid26_graph(sc, grid))
    out["grid26"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
    lay, *t = m.stage(lambda: layered_graph(sc, k=2, grid=grid))
    out["layered"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))

    def run_astar():
        ws = []
        for _ in range(astar_repeats):
            w = time.perf_counter()
            r = astar_nodes(g26)
            ws.append(time.perf_counter() - w)
        return float(np.median(ws)), r

    (a_s, a_r), *t = m.stage(run_astar)
    out["astar"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
    out["astar"].update(s=a_s, length_m=float(a_r[1]), expanded=int(a_r[2]))
    first, *t = m.stage(lambda: aco.run_aco(lay, aco.PROPOSED, 0))
    out["aco_first"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))

    def run_aco():
        ws = []
        for rep in range(aco_repeats):
            r = aco.run_aco(lay, aco.PROPOSED, rep + 1)
            ws.append(r["kernel_s"])
        return float(np.median(ws)), r

    (k_s, k_r), *t = m.stage(run_aco)
    out["aco"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
    out["aco"].update(s=k_s, ant_steps=int(k_r["ant_steps"]), rate=k_r["ant_steps"] / k_s,
                      length_m=float(k_r["length_m"]), n_layers=int(lay.n_layers))
    import resource

    out["ru_maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def worker_raster(name: str = "jacksboro") -> dict:
    """A raster world in a fresh process: load, world build per stage (time, peak memory), A*,
    aco-proposed, spline and refine; and the surface against scipy's spline at the posts and
    between them."""
    import acoplan
    from acoplan.smoothing import spline_path
    from scipy.interpolate import RectBivariateSpline

    import trajopt

    _warm_kernels()
    m = Meter()
    out = dict(scenario=name, mem_method="VmHWM reset" if m.can_reset else "ru_maxrss delta")
    sc, *t = m.stage(lambda: acoplan.Scenario.load(name))
    out["load"] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
    world = acoplan.World(sc)
    out.update(nodes=int(world.n_nodes), shape=[int(v) for v in world.shape], cell_m=list(sc.world.cell_m),
               max_agl_m=sc.vehicle.max_agl_m)
    for stage in ("model", "grid"):
        _, *t = m.stage(lambda: getattr(world, stage))
        out[stage] = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
    out["free_nodes"] = int(world.grid.free.sum())
    for planner in ("astar", "astar-layered", "aco-proposed"):
        # the first query builds the graph it needs (its time is the build), the second is the plan
        _, *t = m.stage(lambda: acoplan.plan(world.problem(), planner, seed=0))
        first = dict(zip(("s", "cpu_s", "peak_mb", "retained_mb"), t))
        w = time.perf_counter()
        res = acoplan.plan(world.problem(), planner, seed=1)
        out[planner] = dict(first_s=first["s"], first_peak_mb=first["peak_mb"], s=time.perf_counter() - w,
                            status=str(res.status), length_m=float(res.length_m))
    seed = acoplan.plan(world.problem(), "astar").path
    w = time.perf_counter()
    spl = spline_path(seed, scenario=sc)
    out["spline"] = dict(s=time.perf_counter() - w, collision_free=bool(spl.collision_free))
    w = time.perf_counter()
    traj = trajopt.refine(sc, seed)
    out["refine"] = dict(s=time.perf_counter() - w, feasible=bool(traj.feasible), length_m=traj.metrics.length_m,
                         status=str(traj.status))
    # the surface: our bicubic against scipy's RectBivariateSpline(kx=3, ky=3, s=0) on the same posts
    ter = sc.terrain
    ref = RectBivariateSpline(ter.posts_x, ter.posts_y, np.asarray(ter.posts_z, dtype=float), kx=3, ky=3, s=0)
    px, py = np.meshgrid(ter.posts_x, ter.posts_y, indexing="ij")
    at_posts = np.abs(ter.height(px.ravel(), py.ravel()) - ref.ev(px.ravel(), py.ravel()))
    rng = np.random.default_rng(0)
    qx = rng.uniform(ter.posts_x[0], ter.posts_x[-1], 200_000)
    qy = rng.uniform(ter.posts_y[0], ter.posts_y[-1], 200_000)
    between = np.abs(ter.height(qx, qy) - ref.ev(qx, qy))
    if getattr(ter, "sea_surface", False):  # the reference's sea surface (no sea in a land DEM)
        between = np.abs(ter.height(qx, qy) - np.maximum(ref.ev(qx, qy), 0.0))
    out["surface"] = dict(posts=int(at_posts.size), max_at_posts_m=float(at_posts.max()),
                          points=int(qx.size), max_between_m=float(between.max()))
    import resource

    out["ru_maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def worker_scale_ants(name: str, cell: float, ants: int, iterations: int, repeats: int = 2) -> dict:
    from acoplan import aco
    from acoplan.grid import build_grid, layered_graph

    _warm_kernels()
    m = Meter()
    sc = load(name, cell)
    grid = build_grid(sc)
    lay = layered_graph(sc, k=2, grid=grid)
    cfg = dataclasses.replace(aco.PROPOSED, n_ants=int(ants), n_iterations=int(iterations))
    aco.run_aco(lay, dataclasses.replace(cfg, n_ants=5, n_iterations=5), 0)  # the eta cache of the visited nodes

    def run():
        ws = []
        for rep in range(repeats):
            r = aco.run_aco(lay, cfg, rep)
            ws.append(r["kernel_s"])
        return float(np.median(ws)), r

    (k_s, r), wall, cpu, peak, kept = m.stage(run)
    return dict(scenario=name, cell_m=cell, ants=int(ants), iterations=int(iterations), s=k_s,
                ant_steps=int(r["ant_steps"]), rate=r["ant_steps"] / k_s, peak_mb=peak, retained_mb=kept,
                length_m=float(r["length_m"]), mem_method="VmHWM reset" if m.can_reset else "ru_maxrss delta")


def worker_warmup() -> dict:
    """First calls vs second calls of every compiled stage (run in a fresh process), and the public
    API's first calls on complex as a user makes them."""
    t0 = time.perf_counter()
    import acoplan
    from acoplan import aco
    from acoplan.astar import astar_nodes
    from acoplan.grid import build_grid, grid26_graph, layered_graph

    out = {"import_acoplan_s": time.perf_counter() - t0}
    api = {"import_s": out["import_acoplan_s"]}
    w = time.perf_counter()
    big = acoplan.Scenario.load("complex")
    api["load_s"] = time.perf_counter() - w
    w = time.perf_counter()
    acoplan.plan(big, "astar")
    api["first_astar_s"] = time.perf_counter() - w
    w = time.perf_counter()
    acoplan.plan(big, "aco-proposed", seed=0)
    api["first_aco_s"] = time.perf_counter() - w
    w = time.perf_counter()
    acoplan.plan(big.replace(start_m=[400.0, 350.0, 250.0]), "astar")
    api["astar_new_start_s"] = time.perf_counter() - w
    out["api"] = api
    sc = tiny_scenario()
    cfg = dataclasses.replace(aco.PROPOSED, n_ants=10, n_iterations=10)
    st = {}
    stages = [
        ("build_grid", "grid", lambda: build_grid(sc)),
        ("grid26_graph", "grid26", lambda: grid26_graph(sc, grid=st["grid"])),
        ("layered_graph", "layered", lambda: layered_graph(sc, grid=st["grid"])),
        ("astar_nodes", "astar", lambda: astar_nodes(st["grid26"])),
        ("run_aco", "aco", lambda: aco.run_aco(st["layered"], cfg, 0)),
    ]
    for key, name, fn in stages:
        w = time.perf_counter()
        st[name] = fn()
        first = time.perf_counter() - w
        w = time.perf_counter()
        fn()
        out[key] = dict(first_s=first, second_s=time.perf_counter() - w)
    try:
        w = time.perf_counter()
        from trajopt import refine

        out["import_trajopt_s"] = time.perf_counter() - w
        path = acoplan.plan(sc, "astar").path
        w = time.perf_counter()
        refine(sc, path)
        first = time.perf_counter() - w
        w = time.perf_counter()
        refine(sc, path)
        out["refine_scp"] = dict(first_s=first, second_s=time.perf_counter() - w)
    except Exception as exc:  # noqa: BLE001
        out["refine_error"] = str(exc)[:160]
    return out


def _run_worker(args: list[str], env_over: dict | None = None, timeout: float = 900.0) -> dict:
    """python -m benchmarks.perf --worker ... in a fresh process; its JSON answer."""
    env = dict(os.environ)
    env.update(env_over or {})
    env.setdefault("OMP_NUM_THREADS", "1")
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    w = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "benchmarks.perf", "--worker", *args], cwd=str(ROOT), env=env,
                       capture_output=True, text=True, timeout=timeout)
    if p.returncode != 0:
        raise RuntimeError(f"perf worker {args} failed:\n{p.stderr[-3000:]}")
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("PERFJSON ")][-1]
    out = json.loads(line[len("PERFJSON "):])
    out["process_s"] = time.perf_counter() - w
    return out


def scaling(name: str = "complex", cells=SCALE_CELLS, ants=SCALE_ANTS, ants_cell: float = 100.0,
            ants_iterations: int = 100, log=print) -> dict:
    rows_c, rows_a = [], []
    for c in cells:
        log(f"  scaling: {name} at {c:g} m ...")
        rows_c.append(_run_worker(["scale-cell", name, str(c)]))
    for a in ants:
        log(f"  scaling: {name} at {ants_cell:g} m with {a} ants ...")
        rows_a.append(_run_worker(["scale-ants", name, str(ants_cell), str(a), str(ants_iterations)]))
    nodes = [r["nodes"] for r in rows_c]
    fits = {}
    for st in ("grid", "grid26", "layered", "astar", "aco"):
        t = [r[st]["s"] for r in rows_c]
        mem = [r[st]["peak_mb"] if r[st]["peak_mb"] >= MEM_FLOOR_MB else float("nan") for r in rows_c]
        fits[st] = dict(time_slope=slope(nodes, t), mem_slope=slope(nodes, mem))
    build_t = [r["grid"]["s"] + r["grid26"]["s"] + r["layered"]["s"] for r in rows_c]
    # the peak of the whole build: each stage's peak on top of what the earlier stages kept
    build_m = [max(r["grid"]["peak_mb"], r["grid"]["retained_mb"] + r["grid26"]["peak_mb"],
                   r["grid"]["retained_mb"] + r["grid26"]["retained_mb"] + r["layered"]["peak_mb"]) for r in rows_c]
    fits["build"] = dict(time_slope=slope(nodes, build_t),
                         mem_slope=slope(nodes, [m if m >= MEM_FLOOR_MB else float("nan") for m in build_m]))
    na = [r["ants"] for r in rows_a]
    mem_a = [r["peak_mb"] if r["peak_mb"] >= MEM_FLOOR_MB else float("nan") for r in rows_a]
    fits["ants"] = dict(time_slope=slope(na, [r["s"] for r in rows_a]), mem_slope=slope(na, mem_a))
    return dict(scenario=name, cells=rows_c, ants=rows_a, fits=fits, build_s=build_t, build_mb=build_m)


def warmup(log=print, cold: bool = True) -> dict:
    """First calls in fresh processes: with an empty numba cache (``cold``), then with it filled.

    The empty cache is a new directory given as NUMBA_CACHE_DIR (numba looks
    there before the in-tree ``__pycache__``), so the project's own cache is
    never cleared. ``cold=False`` (quick mode) runs only a fresh process on
    the project's existing cache.
    """
    if not cold:
        log("  warm-up: fresh process, the project's numba cache ...")
        return dict(cold=None, cached=_run_worker(["warmup"]))
    tmp = Path(tempfile.mkdtemp(prefix="perf_numba_cache_"))
    try:
        from acoplan.warmup import is_warm, wait_background

        log("  warm-up: fresh process, empty numba cache (compiles everything) ...")
        cold_r = _run_worker(["warmup"], {"NUMBA_CACHE_DIR": str(tmp)})
        # the background warm-up the cold process started (acoplan.warmup) must not share the
        # machine with the next measurement
        w = time.perf_counter()
        wait_background(cache_dir=tmp)
        cold_r["background_after_s"] = time.perf_counter() - w
        cold_r["background_warm"] = is_warm(cache_dir=tmp)
        log("  warm-up: fresh process, numba cache filled ...")
        cached = _run_worker(["warmup"], {"NUMBA_CACHE_DIR": str(tmp)})
        tmp2 = Path(tempfile.mkdtemp(prefix="perf_numba_cache_"))
        try:
            log("  warm-up: python -m acoplan.warmup on an empty numba cache ...")
            env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp2))
            w = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "acoplan.warmup"], env=env, capture_output=True, text=True,
                               timeout=900)
            cold_r["warmup_cli_s"] = time.perf_counter() - w if p.returncode == 0 else None
        finally:
            shutil.rmtree(tmp2, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dict(cold=cold_r, cached=cached)


def mainjob(log=print) -> dict:
    """``python -m benchmarks.run simple complex`` in a fresh process with an empty numba cache and a
    fresh --out: the wall time a newcomer waits for (after the install)."""
    tmp = Path(tempfile.mkdtemp(prefix="perf_mainjob_"))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba"))
    cmd = [sys.executable, "-m", "benchmarks.run", "simple", "complex", "--out", str(tmp / "out"), "--no-plots"]
    try:
        w = time.perf_counter()
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
        wall = time.perf_counter() - w
        runs = None
        if r.returncode == 0:
            runs = json.loads((tmp / "out" / "results.json").read_text())["meta"]["runs_total"]
        return dict(wall_s=wall, returncode=r.returncode, runs=runs, command="python -m benchmarks.run simple "
                    "complex (empty numba cache, --no-plots)", stderr=r.stderr[-400:] if r.returncode else "")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


GOAL_BUILD_100_S = 0.3
GOAL_BUILD_50_S = 2.0
GOAL_WARM_FIRST_ASTAR_S = 1.5
GOAL_COLD_FIRST_ASTAR_S = 10.0
GOAL_COLD_RATIO = 3.0  # the first plan with an empty numba cache against the same in a warm one
GOAL_MAINJOB_S = 120.0


# ----------------------------------------------------------------------------- report
def _fmt(v, nd=3):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-" if math.isnan(v) else str(v)
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
            return f"{v:.3g}"
        return f"{v:.{nd}f}"
    return str(v)


def _ms(v):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{1000 * v:.1f}"


def table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(x) for x in r) + " |")
    return "\n".join(out)


def goals(data: dict) -> list[tuple[str, str, str, str]]:
    """(goal, measured, verdict, note) rows."""
    rows = []
    meta = data.get("meta", {})
    load = f"{str(meta.get('load_start', '-')).split()[0]} on {meta.get('cpus', '?')} CPUs"
    a = [r for r in data.get("astar", []) if r["cell_m"] == 100.0]
    if a:
        worst = min(a, key=lambda r: r["speedup_mcp"])
        met = all(r["speedup_mcp"] >= GOAL_MCP_SPEEDUP for r in a)
        meas = ", ".join(f"{r['scenario']} {r['speedup_mcp']:.1f}x" for r in a)
        other = [r for r in data["astar"] if r["cell_m"] != 100.0]
        note = ("50 m: " + ", ".join(f"{r['scenario']} {r['speedup_mcp']:.1f}x" for r in other)) if other else ""
        note += ("; " if note else "") + "CPU-time ratios: " + ", ".join(
            f"{r['scenario']}@{r['cell_m']:g} m {r['speedup_mcp_cpu']:.1f}x" for r in data["astar"])
        rows.append((f"A* >= {GOAL_MCP_SPEEDUP:g}x faster than MCP_Geometric on both 100 m grids", meas,
                     "met" if met else f"NOT met (worst {worst['scenario']} {worst['speedup_mcp']:.1f}x)", note))
    aco_rows = data.get("aco", [])
    if aco_rows:
        # per core = ant-steps per CPU-second of the (single-threaded) run; the wall-clock rate of
        # info["ant_steps_per_s"] also counts the time the process waited for a core on a shared machine
        worst = min(aco_rows, key=lambda r: r["rate_cpu"])
        worst_w = min(aco_rows, key=lambda r: r["rate"])
        met = all(r["rate_cpu"] >= GOAL_ANT_RATE for r in aco_rows)
        met_w = all(r["rate"] >= GOAL_ANT_RATE for r in aco_rows)
        rows.append((f"ACO >= {GOAL_ANT_RATE / 1e6:g} M ant-steps/s per core (every variant, every grid)",
                     f"per core (CPU time): min {worst['rate_cpu'] / 1e6:.2f} M/s ({worst['variant']}, "
                     f"{worst['scenario']} {worst['cell_m']:g} m), max {max(r['rate_cpu'] for r in aco_rows) / 1e6:.2f}"
                     f" M/s; wall clock (info): min {worst_w['rate'] / 1e6:.2f} M/s ({worst_w['variant']}, "
                     f"{worst_w['scenario']} {worst_w['cell_m']:g} m)",
                     "met" if met else f"NOT met (gap {GOAL_ANT_RATE / worst['rate_cpu']:.2f}x)",
                     "wall-clock rate " + ("meets it too" if met_w else
                                           f"below it where the run waited for a core (load average {load})")))
        cp = [r for r in aco_rows if r["variant"] == "aco-proposed" and r["scenario"] == "complex"
              and r["cell_m"] == 100.0]
        if cp:
            r = cp[0]
            rows.append((f"one aco-proposed run on complex <= {GOAL_ACO_RUN_S:g} s after warm-up",
                         f"{r['run_s']:.3f} s ({r['ants']} ants x {r['iterations']} it.; first run on the graph "
                         f"{r['first_run_s']:.3f} s)",
                         "met" if r["run_s"] <= GOAL_ACO_RUN_S else f"NOT met (gap {r['run_s'] / GOAL_ACO_RUN_S:.2f}x)",
                         f"CPU {r['run_cpu_s']:.3f} s"))
        worst = min(aco_rows, key=lambda r: r["speedup_ref"])
        met = all(r["speedup_ref"] >= GOAL_ACO_VS_REF for r in aco_rows)
        rows.append((f"ACO >= {GOAL_ACO_VS_REF:g}x faster than the Python colony (per ant-step)",
                     f"min {worst['speedup_ref']:.0f}x ({worst['variant']}, {worst['scenario']} {worst['cell_m']:g} m)",
                     "met" if met else "NOT met", "reference reproduces the kernel's path exactly on every grid"))
    ref = [r for r in data.get("refine", []) if r["scenario"] == "complex"]
    for r in ref:
        if math.isfinite(r.get("time_s", float("nan"))):
            ok = r["time_s"] <= GOAL_REFINE_S and r.get("feasible", False)
            verdict = "met" if ok else (f"NOT met (gap {r['time_s'] / GOAL_REFINE_S:.2f}x)"
                                        if r.get("feasible") else "NOT met (not feasible)")
            rows.append((f"refinement ({r['backend']}) of the A* seed on complex <= {GOAL_REFINE_S:g} s",
                         f"{r['time_s']:.3f} s, feasible {_fmt(r.get('feasible'))}", verdict,
                         f"CPU {r.get('cpu_s', float('nan')):.3f} s, {r.get('iterations', '-')} iterations"))
        else:
            rows.append((f"refinement ({r['backend']}) of the A* seed on complex <= {GOAL_REFINE_S:g} s", "-",
                         "not measured", r["status"]))
    for r in data.get("replan", []):
        if r["cell_m"] != 100.0:
            continue
        ra, rc = r["replan"]["astar"], r["replan"]["aco-proposed"]
        rows.append((f"replan from a new start, complex 100 m, world built: A* <= {GOAL_REPLAN_ASTAR_S * 1e3:g} ms",
                     f"median {ra['median_s'] * 1e3:.1f} ms, max {ra['max_s'] * 1e3:.1f} ms ({r['queries']} starts)",
                     "met" if ra["max_s"] <= GOAL_REPLAN_ASTAR_S else "NOT met",
                     f"astar-layered median {r['replan']['astar-layered']['median_s'] * 1e3:.1f} ms; nothing rebuilt"))
        rows.append((f"replan, aco-proposed <= {GOAL_REPLAN_ACO_S:g} s",
                     f"median {rc['median_s']:.3f} s, max {rc['max_s']:.3f} s",
                     "met" if rc["max_s"] <= GOAL_REPLAN_ACO_S else "NOT met",
                     f"world built once in {r['build_s']:.2f} s (model, grid, both graphs)"))
    for r in data.get("replan", []):
        goal = GOAL_BUILD_100_S if r["cell_m"] == 100.0 else GOAL_BUILD_50_S
        walls = r.get("build_walls_s") or [r["build_s"]]
        rows.append((f"world build complex {r['cell_m']:g} m (model, grid, both graphs) <= {goal:g} s",
                     f"{r['build_s']:.2f} s (median of {len(walls)}: {', '.join(f'{w:.2f}' for w in walls)})",
                     "met" if r["build_s"] <= goal else f"NOT met (gap {r['build_s'] / goal:.1f}x)",
                     ", ".join(f"{k} {v:.2f} s" for k, v in r["build_parts_s"].items())
                     + (f"; CPU {r['build_cpu_s']:.2f} s" if "build_cpu_s" in r else "")))
    wu = data.get("warmup") or {}
    for kind, goal, label in (("cached", GOAL_WARM_FIRST_ASTAR_S, "warm-cache process"),
                              ("cold", GOAL_COLD_FIRST_ASTAR_S, "fresh install (empty numba cache)")):
        api = (wu.get(kind) or {}).get("api")
        if not api:
            continue
        total = api["import_s"] + api["load_s"] + api["first_astar_s"]
        rows.append((f"{label}: import + load + first A* on complex <= {goal:g} s", f"{total:.2f} s",
                     "met" if total <= goal else f"NOT met (gap {total / goal:.1f}x)",
                     f"import {api['import_s']:.2f}, load {api['load_s']:.2f}, first A* {api['first_astar_s']:.2f}, "
                     f"then first aco-proposed {api['first_aco_s']:.2f}, A* from a new start "
                     f"{api['astar_new_start_s']:.3f} s"))
    apis = {k: (wu.get(k) or {}).get("api") for k in ("cached", "cold")}
    if apis["cached"] and apis["cold"]:
        tot = {k: a["import_s"] + a["load_s"] + a["first_astar_s"] for k, a in apis.items()}
        ratio = tot["cold"] / tot["cached"]
        cold = wu["cold"]
        note = (f"cold {tot['cold']:.2f} s / warm {tot['cached']:.2f} s; the background warm-up the cold "
                f"process started finished {cold.get('background_after_s', float('nan')):.1f} s after it ended")
        if cold.get("warmup_cli_s"):
            note += f"; python -m acoplan.warmup on an empty cache: {cold['warmup_cli_s']:.1f} s"
        rows.append((f"first plan in a fresh install <= {GOAL_COLD_RATIO:g}x the warm one (import + load + first A*)",
                     f"{ratio:.1f}x",
                     "met" if ratio <= GOAL_COLD_RATIO else f"NOT met (gap {ratio / GOAL_COLD_RATIO:.1f}x)",
                     note))
    mj = data.get("mainjob")
    if mj:
        rows.append((f"main job (benchmarks.run simple complex) cold <= {GOAL_MAINJOB_S:g} s",
                     f"{mj['wall_s']:.0f} s ({mj['runs']} runs)" if mj["returncode"] == 0 else "failed",
                     "met" if mj["returncode"] == 0 and mj["wall_s"] <= GOAL_MAINJOB_S else "NOT met",
                     "empty numba cache, fresh --out, --no-plots"))
    sc = data.get("scaling")
    if sc:
        f = sc["fits"]
        t_st = {k: f[k]["time_slope"] for k in ("build", "astar", "aco")}
        m_st = {k: f[k]["mem_slope"] for k in ("build", "astar", "aco")}
        t_bad = [k for k, v in t_st.items() if math.isfinite(v) and v > GOAL_SLOPE]
        m_bad = [k for k, v in m_st.items() if math.isfinite(v) and v > GOAL_SLOPE]
        rows.append((f"time and memory grow ~linearly (log-log slope <= {GOAL_SLOPE:g}) with grid nodes",
                     "time: " + ", ".join(f"{k} {v:.2f}" for k, v in t_st.items()) + "; memory: "
                     + ", ".join(f"{k} {_fmt(v, 2)}" for k, v in m_st.items()),
                     "met" if not (t_bad or m_bad) else f"NOT met ({', '.join(t_bad + m_bad)})",
                     "cells " + ", ".join(f"{r['cell_m']:g}" for r in sc["cells"])
                     + f" m on {sc['scenario']}; ants: time slope {f['ants']['time_slope']:.2f}, "
                     f"memory {_fmt(f['ants']['mem_slope'], 2)}"))
    return rows


def render(data: dict) -> str:
    out = ["# acoplan performance", ""]
    meta = data["meta"]
    out.append(f"{meta['when']} - {meta['machine']} - python {meta['python']} - numba {meta['numba']} - "
               f"{meta['cpus']} CPUs - load average at start {meta['load_start']}, at end {meta.get('load_end', '-')}"
               f" - mode {'quick' if meta['quick'] else 'full'} - {meta.get('elapsed_s', 0):.0f} s")
    out += ["", "Medians over repeats; wall-clock unless marked CPU. Ratios are measured interleaved on the same "
            "machine load (the machine may be shared: the CPU-time columns are the less noisy ones).", ""]
    out += ["## Goals", "", table(["goal", "measured", "verdict", "note"], goals(data)), ""]
    if data.get("replan"):
        out += ["## World build and replanning", "",
                "A world built once (fresh `acoplan.World`), then queries from new starts near the scenario's "
                "start; end-to-end time per query (validation, start/goal links, search).", "",
                table(["scenario", "cell m", "nodes", "build s", "model s", "grid s", "grid26 s", "layered s",
                       "A* ms", "A* layered ms", "aco-proposed s"],
                      [[r["scenario"], f"{r['cell_m']:g}", f"{r['nodes']:,}", f"{r['build_s']:.2f}",
                        f"{r['build_parts_s'].get('model', 0):.2f}", f"{r['build_parts_s'].get('grid', 0):.2f}",
                        f"{r['build_parts_s'].get('grid26', 0):.2f}", f"{r['build_parts_s'].get('layered', 0):.2f}",
                        f"{r['replan']['astar']['median_s'] * 1e3:.1f}",
                        f"{r['replan']['astar-layered']['median_s'] * 1e3:.1f}",
                        f"{r['replan']['aco-proposed']['median_s']:.3f}"] for r in data["replan"]]), ""]
    if data.get("raster"):
        r = data["raster"]
        sf = r["surface"]
        out += [f"## A raster world: {r['scenario']}", "",
                f"A fresh process: load the DEM scenario, build its world ({r['shape'][0]} x {r['shape'][1]} x "
                f"{r['shape'][2]} = {r['nodes']:,} nodes at {r['cell_m']} m, {r['free_nodes']:,} free under the "
                f"ceiling of {r['max_agl_m']} m above ground), first query per planner (it builds the graph it "
                f"needs) and a second one; peak memory per stage ({r['mem_method']}).", "",
                table(["stage", "s", "CPU s", "peak MB"],
                      [[k, f"{r[k]['s']:.3f}", f"{r[k]['cpu_s']:.3f}", f"{r[k]['peak_mb']:.0f}"]
                       for k in ("load", "model", "grid")]
                      + [[f"first {p} (graph build + plan)", f"{r[p]['first_s']:.3f}", "-",
                          f"{r[p]['first_peak_mb']:.0f}"] for p in ("astar", "astar-layered", "aco-proposed")]
                      + [[f"{p} again", f"{r[p]['s']:.3f}", "-", "-"] for p in ("astar", "astar-layered",
                                                                                  "aco-proposed")]
                      + [["spline (A* seed)", f"{r['spline']['s']:.3f}", "-", "-"],
                         [f"refine (A* seed; {r['refine']['status']})", f"{r['refine']['s']:.3f}", "-", "-"]]),
                "", f"Surface: max |ours - RectBivariateSpline(kx=3, ky=3, s=0)| = {sf['max_at_posts_m']:.3g} m at "
                f"the {sf['posts']:,} posts and {sf['max_between_m']:.3g} m at {sf['points']:,} random points "
                f"between them; process peak {r['ru_maxrss_mb']:.0f} MB.", ""]
    if data.get("astar"):
        out += ["## A* vs MCP_Geometric vs heapq A* (the same graph: edges between free nodes)", "",
                "Our `astar_nodes` (octile heuristic, tie-break to larger g) and a plain-Python heapq A* search the "
                "graph of `mcp_graph` (an edge between two free 26-neighbours; start and goal at their nearest "
                "nodes); MCP_Geometric (fully_connected=True) searches the cost array 1 free / inf blocked, "
                "whose edge cost is the same length. MCP time = `find_costs` + `traceback` (its constructor is "
                "listed apart, as our graph construction is). Lengths asserted equal (rel. 1e-9 heapq, 1e-6 MCP).",
                ""]
        rows = []
        for r in data["astar"]:
            rows.append([r["scenario"], f"{r['cell_m']:g}", "x".join(map(str, r["shape"])), _fmt(r["nodes"]),
                         _ms(r["ours_s"]), _ms(r["ours_cpu_s"]), _ms(r["mcp_s"]), _ms(r["mcp_cpu_s"]),
                         _ms(r["mcp_ctor_s"]), _ms(r.get("heapq_s")), f"{r['speedup_mcp']:.1f}x",
                         f"{r['speedup_mcp_cpu']:.1f}x",
                         f"{r['speedup_heapq']:.0f}x" if "speedup_heapq" in r else "-",
                         _fmt(r["expanded"]), f"{r['len_ours']:.3f}", f"{r['rel_mcp']:.1e}",
                         f"{r.get('rel_heapq', float('nan')):.1e}"])
        out += [table(["scenario", "cell m", "grid", "nodes", "ours ms", "ours CPU ms", "MCP ms", "MCP CPU ms",
                       "MCP ctor ms", "heapq ms", "MCP/ours", "MCP/ours CPU", "heapq/ours", "expanded", "length m",
                       "rel. diff MCP", "rel. diff heapq"], rows), ""]
        rows = [[r["scenario"], f"{r['cell_m']:g}", _ms(r.get("cert_s")), _ms(r.get("cert_cpu_s")),
                 _fmt(r.get("cert_expanded")),
                 f"{r.get('cert_len', float('nan')):.3f}", _fmt(r.get("cert_edges")),
                 _fmt(r.get("cert_graph_build_s")), r.get("cert_status", "-")] for r in data["astar"]]
        out += ["Our A* on the real certified graph (`acoplan.plan(sc, \"astar\")`, `time_s`):", "",
                table(["scenario", "cell m", "A* ms", "A* CPU ms (plan call)", "expanded", "length m", "free edges",
                       "graph build s", "status"], rows), ""]
    if data.get("aco_check"):
        out += ["## ACO: kernel vs plain-Python colony (tiny world, same random numbers)", "",
                table(["graph", "variant", "length m", "same path", "ant steps", "ants finished"],
                      [[r["graph"], r["variant"], f"{r['length_m']:.3f}", _fmt(r["same_path"]), _fmt(r["ant_steps"]),
                        _fmt(r["finished"])] for r in data["aco_check"]]), ""]
    if data.get("aco"):
        out += ["## ACO variants (layered graph, k = 2)", "",
                "run s = `acoplan.plan` wall time after a first run on the graph (which fills the lazy log(eta) "
                "cache); M steps/s = `info[\"ant_steps_per_s\"]` (kernel wall time); the Python colony runs "
                "the same config with fewer iterations (its path equals the kernel's for that config); "
                "speed-up = kernel rate / Python rate (same-work: the kernel timed on the Python colony's "
                "reduced config).", ""]
        rows = []
        for r in data["aco"]:
            rows.append([r["scenario"], f"{r['cell_m']:g}", r["variant"], f"{r['ants']}x{r['iterations']}",
                         f"{r['first_run_s']:.3f}", f"{r['run_s']:.3f}", f"{r['run_cpu_s']:.3f}",
                         f"{r['rate'] / 1e6:.2f}", f"{r['rate_cpu'] / 1e6:.2f}", f"{r['length_m']:.1f}",
                         f"{r['ref_ants']}x{r['ref_iterations']}", f"{r['ref_rate'] / 1e3:.1f}",
                         f"{r['speedup_ref']:.0f}x", f"{r['speedup_ref_same_work']:.0f}x",
                         f"{_fmt(r['ref_same_path'])} ({r.get('ref_finished', '-')} fin.)"])
        out += [table(["scenario", "cell m", "variant", "ants x it.", "first run s", "run s", "run CPU s",
                       "M steps/s", "M steps/s CPU", "length m", "Python ants x it.", "Python k steps/s",
                       "speed-up", "speed-up same work", "same path as kernel"], rows), ""]
    if data.get("refine"):
        out += ["## Refinement of the A* seed (trajopt.refine)", "",
                table(["scenario", "backend", "time s", "CPU s", "repeats", "first call s", "feasible", "status",
                       "length m", "seed length m", "iterations"],
                      [[r["scenario"], r["backend"], _fmt(r.get("time_s")), _fmt(r.get("cpu_s")),
                        _fmt(r.get("repeats")), _fmt(r.get("first_s")), _fmt(r.get("feasible")), r.get("status", "-"),
                        _fmt(r.get("length_m"), 1), _fmt(r.get("seed_length_m"), 1), _fmt(r.get("iterations"))]
                       for r in data["refine"]]), ""]
    if data.get("pipeline"):
        out += ["## Pipeline (fresh scenario and caches: grid, graph, plan, spline, refine)", "",
                table(["scenario", "planner", "grid s", "graph s", "build s", "plan s", "spline s", "refine s",
                       "total s", "length m", "spline free", "refined feasible"],
                      [[r["scenario"], r["planner"], _fmt(r["grid_s"]), _fmt(r["graph_s"]), _fmt(r["build_s"]),
                        _fmt(r["plan_s"]), _fmt(r["spline_s"]), _fmt(r.get("refine_s")), _fmt(r["total_s"]),
                        _fmt(r["length_m"], 1), _fmt(r.get("spline_free")), _fmt(r.get("refine_feasible"))]
                       for r in data["pipeline"]]), ""]
    sc = data.get("scaling")
    if sc:
        out += [f"## Scaling ({sc['scenario']}; one subprocess per size; peak = resident high-water mark above "
                f"the stage's start, {sc['cells'][0]['mem_method']})", ""]
        rows = []
        for r in sc["cells"]:
            rows.append([f"{r['cell_m']:g}", "x".join(map(str, r["shape"])), _fmt(r["nodes"]),
                         _fmt(r["grid"]["s"]), _fmt(r["grid26"]["s"]), _fmt(r["layered"]["s"]),
                         _fmt(r["grid"]["peak_mb"], 1), _fmt(r["grid26"]["peak_mb"], 1),
                         _fmt(r["layered"]["peak_mb"], 1), _ms(r["astar"]["s"]), _fmt(r["astar"]["peak_mb"], 1),
                         _fmt(r["astar"]["expanded"]), _fmt(r["aco"]["s"]), _fmt(r["aco"]["peak_mb"], 1),
                         f"{r['aco']['rate'] / 1e6:.2f}", _fmt(r["aco_first"]["s"])])
        out += [table(["cell m", "grid", "nodes", "grid s", "grid26 s", "layered s", "grid MB", "grid26 MB",
                       "layered MB", "A* ms", "A* MB", "A* expanded", "ACO s", "ACO MB", "ACO M steps/s",
                       "ACO first run s"], rows), ""]
        f = sc["fits"]
        out += ["Growth exponents (log-log slope against grid nodes; memory points below "
                f"{MEM_FLOOR_MB:g} MB left out as noise):", "",
                table(["stage", "time slope", "memory slope"],
                      [[k, _fmt(v["time_slope"], 2), _fmt(v["mem_slope"], 2)] for k, v in f.items() if k != "ants"]),
                ""]
        rows = [[_fmt(r["ants"]), _fmt(r["iterations"]), _fmt(r["s"]), f"{r['rate'] / 1e6:.2f}",
                 _fmt(r["peak_mb"], 2), _fmt(r["ant_steps"])] for r in sc["ants"]]
        out += [f"ACO (aco-proposed) against the colony size at {sc['ants'][0]['cell_m']:g} m "
                f"(slopes: time {_fmt(f['ants']['time_slope'], 2)}, memory {_fmt(f['ants']['mem_slope'], 2)}):", "",
                table(["ants", "iterations", "kernel s", "M steps/s", "peak MB", "ant steps"], rows), ""]
    wu = data.get("warmup")
    if wu:
        cold, cached = wu.get("cold"), wu["cached"]
        out += ["## Compile / warm-up (tiny world, fresh processes)", "",
                "cold = empty numba cache (everything compiles); cached = the cache filled (loaded from disk); "
                "steady = the second call in the same process." + ("" if cold else
                                                                    " Quick mode: the cold process is skipped."), ""]
        rows = []
        for key in ("build_grid", "grid26_graph", "layered_graph", "astar_nodes", "run_aco", "refine_scp"):
            k = cached.get(key)
            if k is None:
                continue
            c = cold.get(key) if cold else None
            steady = c["second_s"] if c else k["second_s"]
            rows.append([key, _fmt(c["first_s"]) if c else "-", _fmt(k["first_s"]), _fmt(steady),
                         _fmt(c["first_s"] - c["second_s"]) if c else "-", _fmt(k["first_s"] - k["second_s"])])
        out += [table(["stage", "cold first s", "cached first s", "steady s", "compile overhead s",
                       "cache-load overhead s"], rows), ""]
        line = f"import acoplan: cached {cached['import_acoplan_s']:.2f} s"
        if cold:
            line += f" (cold {cold['import_acoplan_s']:.2f} s)"
        line += f"; whole fresh process: cached {cached['process_s']:.1f} s"
        if cold:
            line += f", cold {cold['process_s']:.1f} s"
        out += [line + ".", ""]
    return "\n".join(out)


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = data["scaling"]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    nodes = np.array([r["nodes"] for r in sc["cells"]], dtype=float)
    series = [("build (grid + graphs)", np.array(sc["build_s"])),
              ("A* (certified grid26)", np.array([r["astar"]["s"] for r in sc["cells"]])),
              ("ACO proposed (run)", np.array([r["aco"]["s"] for r in sc["cells"]]))]
    for label, y in series:
        ax[0].loglog(nodes, y, "o-", label=f"{label}: slope {slope(nodes, y):.2f}")
    ref = nodes / nodes[0] * series[0][1][0]
    ax[0].loglog(nodes, ref, "k:", label="linear")
    ax[0].set(xlabel="grid nodes", ylabel="time s", title=f"time vs grid nodes ({sc['scenario']})")
    ax[0].legend(fontsize=8)
    mem = [("build peak", np.array(sc["build_mb"])),
           ("A* peak", np.array([r["astar"]["peak_mb"] for r in sc["cells"]])),
           ("ACO peak", np.array([r["aco"]["peak_mb"] for r in sc["cells"]]))]
    for label, y in mem:
        ok = y >= 1e-3
        if ok.any():
            yy = np.where(y >= MEM_FLOOR_MB, y, np.nan)
            ax[1].loglog(nodes[ok], y[ok], "o-", label=f"{label}: slope {_fmt(slope(nodes, yy), 2)}")
    ax[1].loglog(nodes, nodes / nodes[-1] * max(sc["build_mb"][-1], 1.0), "k:", label="linear")
    ax[1].set(xlabel="grid nodes", ylabel="peak MB above stage start", title="memory vs grid nodes")
    ax[1].legend(fontsize=8)
    ants = np.array([r["ants"] for r in sc["ants"]], dtype=float)
    t = np.array([r["s"] for r in sc["ants"]])
    m = np.array([r["peak_mb"] for r in sc["ants"]])
    ax[2].loglog(ants, t, "o-", label=f"ACO time: slope {slope(ants, t):.2f}")
    ax[2].loglog(ants, ants / ants[0] * t[0], "k:", label="linear")
    ax2 = ax[2].twinx()
    ax2.plot(ants, m, "s--", color="tab:red", label="peak MB")
    ax2.set_ylabel("peak MB", color="tab:red")
    ax[2].set_xticks(ants)
    ax[2].set_xticks([], minor=True)
    ax[2].set_xticklabels([f"{int(a)}" for a in ants])
    ax[2].set(xlabel="ants", ylabel="kernel s", title=f"ACO vs colony size ({sc['ants'][0]['cell_m']:g} m)")
    ax[2].legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _load_avg() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "-"


# ----------------------------------------------------------------------------- main
def run(quick: bool = False, out: Path | None = None, log=print, sections=None) -> dict:
    import numba

    import acoplan  # noqa: F401

    t_start = time.perf_counter()
    # the main job (2 minutes and more) runs in full mode, or when named
    sections = set(sections or ("astar", "aco", "refine", "pipeline", "replan", "scaling", "warmup", "raster")
                   + (() if quick else ("mainjob",)))
    data = {"meta": dict(when=time.strftime("%Y-%m-%d %H:%M:%S"), machine=platform.processor() or platform.machine(),
                         python=platform.python_version(), numba=numba.__version__, cpus=os.cpu_count(),
                         load_start=_load_avg(), quick=quick)}
    log("warming the kernels up ...")
    from acoplan.warmup import ensure_warm

    # a background warm-up (acoplan.warmup) must not share the machine with the measurements
    ensure_warm()
    _warm_kernels()
    grids = [(n, 100.0) for n in SCENARIOS] if quick else [(n, c) for c in CELLS for n in SCENARIOS]
    if "astar" in sections:
        data["astar"] = []
        for name, cell in grids:
            log(f"A*: {name} at {cell:g} m ...")
            data["astar"].append(astar_compare(load(name, cell), repeats=3 if quick else 7))
    if "aco" in sections:
        log("ACO: kernel vs reference on the tiny world ...")
        data["aco_check"] = aco_reference_check()
        data["aco"] = []
        aco_grids = [("complex", 100.0)] if quick else grids
        for name, cell in aco_grids:
            log(f"ACO: {name} at {cell:g} m ...")
            data["aco"] += aco_bench(load(name, cell), repeats=1 if quick else 5, ref_iterations=1 if quick else 2,
                                     ref_ants=None)
    if "refine" in sections:
        log("refinement ...")
        data["refine"] = []
        for name in (("complex",) if quick else SCENARIOS):
            data["refine"] += refine_section(name, repeats=1 if quick else 3,
                                             backends=("scp",) if quick else ("scp", "kto"), log=log)
    if "pipeline" in sections:
        log("pipeline ...")
        data["pipeline"] = []
        for name in (("complex",) if quick else SCENARIOS):
            for planner in (("aco-proposed",) if quick else ("astar", "aco-proposed")):
                data["pipeline"].append(pipeline_bench(name, planner, repeats=1 if quick else 2))
    if "replan" in sections:
        log("world build and replanning ...")
        data["replan"] = [replan_bench("complex", 100.0, n_starts=5 if quick else 10)]
        if not quick:
            data["replan"].append(replan_bench("complex", 50.0, n_starts=5))
    if "scaling" in sections:
        log("scaling (subprocesses) ...")
        if quick:
            data["scaling"] = scaling("complex", cells=(400.0, 200.0), ants=(10, 40), ants_cell=200.0,
                                      ants_iterations=20, log=log)
        else:
            data["scaling"] = scaling("complex", log=log)
    if "raster" in sections:
        log("a raster world: jacksboro (subprocess) ...")
        data["raster"] = _run_worker(["raster", "jacksboro"])
    if "warmup" in sections:
        log("compile / warm-up (subprocesses) ...")
        data["warmup"] = warmup(log=log, cold=not quick)
    if "mainjob" in sections:
        log("the README's main job, cold (empty numba cache, fresh --out) ...")
        data["mainjob"] = mainjob(log=log)
    data["meta"]["load_end"] = _load_avg()
    data["meta"]["elapsed_s"] = time.perf_counter() - t_start
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "perf.json").write_text(json.dumps(data, indent=1, default=float))
        md = render(data)
        (out / "perf.md").write_text(md + "\n")
        if data.get("scaling"):
            plot(data, out / "perf_scaling.png")
    return data


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.perf", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="a small subset in under a minute (smoke test)")
    p.add_argument("--out", type=Path, default=Path("results/perf"), help="output folder [results/perf]")
    p.add_argument("--sections", nargs="*", default=None,
                   help="subset of: astar aco refine pipeline replan scaling warmup raster mainjob (default all)")
    p.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.worker:
        kind, *rest = a.worker
        if kind == "scale-cell":
            res = worker_scale_cell(rest[0], float(rest[1]))
        elif kind == "scale-ants":
            res = worker_scale_ants(rest[0], float(rest[1]), int(rest[2]), int(rest[3]))
        elif kind == "warmup":
            res = worker_warmup()
        elif kind == "raster":
            res = worker_raster(*rest)
        elif kind == "refine":
            _warm_kernels()
            res = dict(rows=refine_bench(load(rest[0]), repeats=int(rest[2]), backends=(rest[1],)))
        else:
            raise SystemExit(f"unknown worker {kind}")
        print("PERFJSON " + json.dumps(res, default=float))
        return 0
    data = run(quick=a.quick, out=a.out, log=lambda m: print(m, flush=True), sections=a.sections)
    print()
    print(render(data))
    print(f"\nwritten: {a.out / 'perf.md'}, {a.out / 'perf.json'}"
          + (f", {a.out / 'perf_scaling.png'}" if data.get("scaling") else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
