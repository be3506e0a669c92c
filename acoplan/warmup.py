"""Compile every kernel once, so that the first real call does not wait for numba.

    python -m acoplan.warmup            # after installing; the README's set-up command runs it
    python -m acoplan.warmup --jobs 1   # in this process only (default: one process per core, up to 2)

numba compiles a kernel the first time it is called and caches the machine code
on disk (``__pycache__`` beside the sources, ``NUMBA_CACHE_DIR`` when set, or
numba's user-wide cache for a read-only install); every later process loads it
in milliseconds. The kernels' argument types do not depend on the scenario, so
planning once on tiny worlds fills the cache for every world of the built-in
terrain kinds.

The work is split in two parts that share almost no kernel (the raster
terrain's chain in one, the planners' kernels and the peak terrain's chain with
the checks built on it in the other), so two processes compile it in about half
the time. numba compiles under a process-wide lock, so
threads would not help.

A process that builds its first world while the cache is cold (no completed
warm-up recorded for these sources and this cache) starts the warm-up in the
background, once (a lock file keeps concurrent processes from starting several):
the process compiles what it calls itself, the background fills the cache with
the rest (the planners' kernels first), so the next planner it calls is loaded,
not compiled. ``ACOPLAN_BACKGROUND_WARMUP=0`` turns that off.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["warm_up", "ensure_warm", "is_warm", "start_background", "wait_background", "PARTS"]

#: the environment variable that turns the background warm-up at import off ("0")
ENV_BACKGROUND = "ACOPLAN_BACKGROUND_WARMUP"
_MARK = "acoplan-kernels.warm"
_FAILED = "acoplan-warmup.failed"
_LOCK = "acoplan-warmup.lock"
_LOCK_STALE_S = 900.0


# -- the tiny worlds ------------------------------------------------------------------------------
def _tiny():
    from .scenario import Scenario

    return Scenario.from_dict({
        "name": "warmup",
        "world": {"size_m": [1000.0, 1000.0, 400.0], "cell_m": 100.0},
        "terrain": {"base_m": 0.0, "peaks": [{"x_m": 500.0, "y_m": 500.0, "h_m": 250.0, "sx_m": 150.0,
                                              "sy_m": 150.0}]},
        "mission": {"start_m": [50.0, 50.0, 60.0], "goal_m": [950.0, 950.0, 80.0], "clearance_m": 20.0},
    }, source="<warmup>")


def _tiny_raster():
    import numpy as np

    from .terrain.raster import RasterTerrain

    xs = np.arange(11) * 100.0
    h = 250.0 * np.exp(-(((xs[:, None] - 500.0) / 150.0) ** 2) - ((xs[None, :] - 500.0) / 150.0) ** 2)
    return RasterTerrain(h, 0.0, 0.0, 100.0, 100.0)


def _free_graph(kind: str):
    """A search graph with every node and edge free, made by hand: the planners' kernels compile on
    it without the certification chain of any terrain (their argument types are those of every
    real graph)."""
    import itertools

    import numpy as np

    from .grid import Grid, SearchGraph

    shape = (6, 5, 4)
    cell = np.full(3, 100.0)
    n = int(np.prod(shape))
    if kind == "grid26":
        dirs = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)], dtype=np.int64)
    else:
        dirs = np.array([(1, u, v) for u in range(-2, 3) for v in range(-2, 3)], dtype=np.int64)
    ijk = np.stack(np.unravel_index(np.arange(n), shape), axis=-1)
    dst = ijk[:, None, :] + dirs[None, :, :]
    edge_ok = np.all((dst >= 0) & (dst < np.array(shape)), axis=-1)
    grid = Grid(shape=shape, cell_m=cell, free=np.ones(shape, dtype=bool), value=np.full(shape, 1e3), model=None)
    offsets = ((dirs[:, 0] * shape[1] + dirs[:, 1]) * shape[2] + dirs[:, 2]).astype(np.int64)
    start = np.array([0.0, 200.0, 100.0])
    goal = np.array([500.0, 200.0, 200.0])
    s_node = np.array([grid.flat(np.array([0, 2, 1]))], dtype=np.int64)
    g_node = np.array([grid.flat(np.array([5, 2, 2]))], dtype=np.int64)
    extra = {} if kind == "grid26" else dict(axis=0, sign=1, layer0=0, n_layers=shape[0], k_window=2)
    return SearchGraph(kind, grid, dirs, offsets, np.linalg.norm(dirs * cell, axis=1), edge_ok, start, goal,
                       s_node, np.zeros(1), g_node, np.zeros(1), False, **extra)


# -- the steps, in two parts ----------------------------------------------------------------------
def _planner_kernels():
    import dataclasses

    from . import aco
    from .astar import astar_nodes

    for kind in ("grid26", "layered"):
        g = _free_graph(kind)
        astar_nodes(g)
        for cfg in aco.PLANNER_CONFIGS.values():
            aco.run_aco(g, dataclasses.replace(cfg, n_ants=3, n_iterations=2), seed=0)


def _peaks_world():
    from . import plan
    from .smoothing import spline_path

    sc = _tiny()
    plan(sc, "astar")
    plan(sc, "astar-layered")
    spline_path(plan(sc, "astar").path, scenario=sc)
    sc.terrain.clearance(sc.start_m)


def _ceiling():
    import dataclasses

    from . import plan

    sc = _tiny()
    plan(sc.replace(vehicle=dataclasses.replace(sc.vehicle, max_agl_m=150.0)), "astar")


def _raster_world():
    import dataclasses

    from . import aco, plan

    sc = _tiny()
    dem = sc.with_terrain(_tiny_raster())
    plan(dem, "astar")
    plan(dem, "aco-proposed", seed=0, config=dataclasses.replace(aco.CONFIGS["aco-proposed"], n_ants=4,
                                                                 n_iterations=3))
    dem.terrain.clearance(dem.start_m)
    low = dem.replace(vehicle=dataclasses.replace(dem.vehicle, max_agl_m=150.0))
    plan(low, "astar")


def _ompl():
    try:
        import ompl  # noqa: F401  (OMPL's compiled validity checks, when the extra is installed)
    except ImportError:
        return
    from . import plan

    plan(_tiny(), "ompl-rrtconnect", seed=0, time_s=0.2)


def _refinement():
    try:
        from trajopt import refine  # the refinement's kernels, when trajopt is installed beside acoplan
    except ImportError:
        return
    from . import plan

    sc = _tiny()
    refine(sc, plan(sc, "astar").path)


#: (label, step) lists, one per process: the raster terrain's chain (the largest: its surface search
#: and Bernstein bounds) in one, everything else in the other, starting with the planners' kernels
#: (what a process that is planning calls next)
PARTS = (
    (("the planners' kernels (A*, every colony)", _planner_kernels),
     ("a peak world (clearance, certified edges, A*, spline check)", _peaks_world),
     ("a ceiling above ground", _ceiling),
     ("OMPL's compiled checks", _ompl),
     ("the refinement", _refinement)),
    (("a raster world (its terrain chain, A*, the colony, a ceiling)", _raster_world),),
)


def _child_env() -> dict:
    """The environment of a warm-up process: no background warm-up of its own, and this acoplan first on
    its path (the same sources, however the parent found them)."""
    env = dict(os.environ, **{ENV_BACKGROUND: "0"})
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _run_part(steps, log) -> None:
    for label, fn in steps:
        t = time.perf_counter()
        fn()
        log(f"  {label}: {time.perf_counter() - t:.1f} s")


# -- where the record of a completed warm-up lives ------------------------------------------------
def _cache_dir(cache_dir=None) -> Path | None:
    """Where the record of a warm-up lives: ``cache_dir``, else ``NUMBA_CACHE_DIR`` when set, else
    the package's ``__pycache__`` (where numba caches the kernels); None if it cannot be written."""
    env = cache_dir or os.environ.get("NUMBA_CACHE_DIR")
    d = Path(env) if env else Path(__file__).resolve().parent / "__pycache__"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return d if os.access(d, os.W_OK) else None


def _signature() -> str:
    import numba

    from ._kernel_cache import sources_hash

    return f"{sources_hash()} numba {numba.__version__} python {sys.version.split()[0]}"


def _marked(name: str, cache_dir=None, sig: str | None = None) -> bool:
    """Does the record ``name`` beside the cache name these sources (``sig``, default the current ones)?"""
    d = _cache_dir(cache_dir)
    if d is None:
        return False
    try:
        return (d / name).read_text().strip() == (sig or _signature())
    except OSError:
        return False


def is_warm(cache_dir=None) -> bool:
    """Has a complete warm-up filled the kernel cache (``cache_dir``, default as numba's) for these
    sources?"""
    return _marked(_MARK, cache_dir)


def _record_warm() -> None:
    d = _cache_dir()
    if d is not None:
        tmp = d / f"{_MARK}.{os.getpid()}.tmp"
        tmp.write_text(_signature() + "\n")
        os.replace(tmp, d / _MARK)


def warm_up(log=print, jobs: int | None = None, record: bool = True) -> float:
    """Compile every kernel (on tiny worlds); returns the seconds it took.

    ``jobs``: processes (default: 2 on a machine with 2 or more cores, else 1); with 1 the parts run
    one after the other in this process. A completed warm-up is recorded (:func:`is_warm`) unless
    ``record`` is off."""
    t0 = time.perf_counter()
    jobs = min(len(PARTS), os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"warm_up: jobs must be >= 1, got {jobs}")
    if jobs == 1:
        for steps in PARTS:
            _run_part(steps, log)
    else:
        env = _child_env()
        procs = [subprocess.Popen([sys.executable, "-m", "acoplan.warmup", "--part", str(i)], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                 for i in range(len(PARTS))]
        failed = []
        for i, p in enumerate(procs):
            out, _ = p.communicate()
            for line in out.splitlines():
                log(line)
            if p.returncode != 0:
                failed.append(i)
        if failed:
            raise RuntimeError(f"warm_up: part(s) {failed} failed (output above)")
    if record:
        _record_warm()
    return time.perf_counter() - t0


# -- the background warm-up at import -------------------------------------------------------------
def _lock_path(cache_dir=None) -> Path | None:
    d = _cache_dir(cache_dir)
    return None if d is None else d / _LOCK


def _running(lock: Path) -> bool:
    """Is the warm-up named by the lock file alive (and not stale)?"""
    try:
        pid = int(lock.read_text().split()[0])
        age = time.time() - lock.stat().st_mtime
    except (OSError, ValueError, IndexError):
        return False
    if age > _LOCK_STALE_S:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def start_background() -> bool:
    """Start the warm-up in a background process if the cache is cold and none is running; True if
    one was started. Nothing happens with ``ACOPLAN_BACKGROUND_WARMUP=0``, numba's JIT disabled, or
    a cache that cannot be written."""
    if os.environ.get(ENV_BACKGROUND, "1") == "0" or os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return False
    lock = _lock_path()
    sig = _signature()
    # warm already, or a background warm-up of these sources failed: not again at every world
    if lock is None or _marked(_MARK, sig=sig) or _marked(_FAILED, sig=sig):
        return False
    if lock.exists():
        if _running(lock):
            return False
        lock.unlink(missing_ok=True)
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except OSError:
        return False  # another process got there first
    env = _child_env()
    try:
        p = subprocess.Popen([sys.executable, "-m", "acoplan.warmup", "--background", str(lock)], env=env,
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    except OSError:
        os.close(fd)
        lock.unlink(missing_ok=True)
        return False
    os.write(fd, f"{p.pid}\n".encode())
    os.close(fd)
    return True


def wait_background(timeout_s: float = 600.0, cache_dir=None) -> bool:
    """Wait for a running background warm-up (of ``cache_dir``, default as numba's) to finish; True if
    none is running (any more)."""
    lock = _lock_path(cache_dir)
    end = time.monotonic() + float(timeout_s)
    while lock is not None and lock.exists() and _running(lock):
        if time.monotonic() > end:
            return False
        time.sleep(0.1)
    return True


def ensure_warm(jobs: int | None = None, log=None) -> float:
    """Wait for a background warm-up, then, if the cache is still cold, warm it up (:func:`warm_up`, on
    ``jobs`` processes); returns the seconds spent compiling (0 when it was warm). ``log(line)`` hears
    of a compilation before it starts and after it ends."""
    wait_background()
    if is_warm():
        return 0.0
    if log:
        log("compiling acoplan's kernels first (an empty numba cache) ...")
    t = warm_up(log=lambda _line: None, jobs=jobs)
    if log:
        log(f"compiled in {t:.1f} s")
    return t


def _background(lock: Path) -> int:
    try:
        os.nice(5)  # below the process that is planning
    except OSError:
        pass
    try:
        sig = _signature()
        # the parts in parallel only where a core is left beside the process that is planning
        warm_up(log=lambda *_: None, jobs=max(1, min(len(PARTS), (os.cpu_count() or 1) - 1)), record=False)
        if _signature() == sig:
            _record_warm()
        else:
            # the sources changed while it compiled: what it cached may hold the old code of another module
            # (the hazard acoplan._kernel_cache guards against at import), so none of it is kept
            from ._kernel_cache import drop_cache

            drop_cache()
        return 0
    except Exception:  # noqa: BLE001  (recorded, so that the next worlds do not start it again)
        try:
            (lock.parent / _FAILED).write_text(_signature() + "\n")
        except OSError:
            pass
        return 1
    finally:
        lock.unlink(missing_ok=True)


def main(argv=None) -> int:
    os.environ[ENV_BACKGROUND] = "0"  # this is the warm-up: no other one from the worlds it builds
    ap = argparse.ArgumentParser(prog="python -m acoplan.warmup", description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=None, help="processes (default: 2 if the machine has 2 cores)")
    ap.add_argument("--part", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--background", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.background is not None:
        return _background(Path(args.background))
    if args.part is not None:
        if not 0 <= args.part < len(PARTS):
            ap.error(f"--part must be in 0..{len(PARTS) - 1}")
        _run_part(PARTS[args.part], lambda s: print(s, flush=True))
        return 0
    if args.jobs is not None and args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    print("compiling acoplan's kernels (once; later processes load them from the cache) ...")
    print(f"done in {warm_up(jobs=args.jobs):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
