"""Compile every kernel once, so that the first real call does not wait for numba.

    python -m acoplan.warmup          # after installing; about half a minute on 2 cores

numba compiles a kernel the first time it is called and caches the machine code
on disk (``__pycache__`` beside the sources, or numba's user-wide cache for a
read-only install); every later process loads it in milliseconds. The kernels'
argument types do not depend on the scenario, so planning once on a tiny world
fills the cache for every world of the built-in terrain kinds.
"""

from __future__ import annotations

import sys
import time

__all__ = ["warm_up"]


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


def warm_up(log=print) -> float:
    """Run every compiled stage once on a tiny world; returns the seconds it took."""
    import dataclasses

    from . import aco, plan
    from .smoothing import spline_path

    t0 = time.perf_counter()
    sc = _tiny()
    steps = [("A* (grid, both graphs)", lambda: plan(sc, "astar")),
             ("A* on the layered graph", lambda: plan(sc, "astar-layered"))]
    for name in aco.CONFIGS:
        cfg = dataclasses.replace(aco.CONFIGS[name], n_ants=4, n_iterations=3)
        steps.append((name, lambda cfg=cfg, name=name: plan(sc, name, seed=0, config=cfg)))
    steps.append(("spline check", lambda: spline_path(plan(sc, "astar").path, scenario=sc)))
    # the raster kind's kernels (GeoTIFF worlds): the same small relief as bicubic posts
    dem = sc.with_terrain(_tiny_raster())
    steps.append(("A* and the colony over a raster", lambda: (plan(dem, "astar"), plan(
        dem, "aco-proposed", seed=0, config=dataclasses.replace(aco.CONFIGS["aco-proposed"], n_ants=4,
                                                                n_iterations=3)))))
    # a ceiling above ground adds its own certification kernel
    low = sc.replace(vehicle=dataclasses.replace(sc.vehicle, max_agl_m=150.0))
    steps.append(("A* under a ceiling above ground", lambda: plan(low, "astar")))
    try:
        import ompl  # noqa: F401  (OMPL's compiled validity checks, when the extra is installed)
    except ImportError:
        pass
    else:
        steps.append(("OMPL's compiled checks", lambda: plan(sc, "ompl-rrtconnect", seed=0, time_s=0.2)))
    for label, fn in steps:
        t = time.perf_counter()
        fn()
        log(f"  {label}: {time.perf_counter() - t:.1f} s")
    try:
        from trajopt import refine  # the refinement's kernels, when trajopt is installed beside acoplan
    except ImportError:
        pass
    else:
        t = time.perf_counter()
        refine(sc, plan(sc, "astar").path)
        log(f"  refinement: {time.perf_counter() - t:.1f} s")
    return time.perf_counter() - t0


def main() -> int:
    print("compiling acoplan's kernels (once; later processes load them from the cache) ...")
    print(f"done in {warm_up():.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
