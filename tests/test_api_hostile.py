"""The cases of the hostile-user report on check_path, spline_path and the metrics, one test each.

Every misuse ends in a ValueError or TypeError whose message names the argument, quickly and
before anything large is allocated; ordinary calls keep their results.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

import acoplan
from acoplan import metrics
from acoplan.collision import PathCheck, check_path
from acoplan.metrics import MAX_SAMPLES, resample_polyline
from acoplan.smoothing import spline_path

SMALL = Path(__file__).parent / "data" / "small.toml"
S = [100.0, 200.0, 300.0]


@pytest.fixture(scope="module")
def sc():
    return acoplan.Scenario.load(SMALL)


def names(exc_info, *args) -> None:
    """The raised message names every one of ``args`` (as a word)."""
    msg = str(exc_info.value)
    for a in args:
        assert re.search(rf"(?<![\w]){re.escape(a)}(?![\w])", msg), (a, msg)


# -- spline_path with fewer than two distinct points ------------------------------------------------

@pytest.mark.parametrize("path", [[S, S, S], [S, S], [S], np.zeros((0, 3)),
                                  [S, [S[0] + 1e-10, S[1], S[2]], S]])
def test_spline_of_fewer_than_two_distinct_points_names_path(path):
    with pytest.raises(ValueError) as e:
        spline_path(path)
    names(e, "path")
    assert "strictly increasing" not in str(e.value)  # not scipy's message
    assert "distinct" in str(e.value)


# -- spline_path option validation ------------------------------------------------------------------

@pytest.mark.parametrize("kw, exc, arg", [
    (dict(max_repairs=-1), ValueError, "max_repairs"),
    (dict(max_repairs=True), TypeError, "max_repairs"),
    (dict(max_repairs=2.0), TypeError, "max_repairs"),
    (dict(spacing_m=0.0), ValueError, "spacing_m"),
    (dict(spacing_m=-5.0), ValueError, "spacing_m"),
    (dict(spacing_m=np.nan), ValueError, "spacing_m"),
    (dict(spacing_m=np.inf), ValueError, "spacing_m"),
    (dict(spacing_m=True), TypeError, "spacing_m"),
    (dict(spacing_m="5"), TypeError, "spacing_m"),
    (dict(parametrization="arc"), ValueError, "parametrization"),
    (dict(parametrization=None), TypeError, "parametrization"),
    (dict(bc_type="clamped"), ValueError, "bc_type"),
    (dict(bc_type=np.array([1, 2])), TypeError, "bc_type"),
    (dict(repair=1), TypeError, "repair"),
    (dict(repair="yes"), TypeError, "repair"),
    (dict(repair=True), ValueError, "repair"),  # needs a scenario
    (dict(scenario="small"), TypeError, "scenario"),
    (dict(max_samples=0), ValueError, "max_samples"),
    (dict(max_samples=True), TypeError, "max_samples"),
])
def test_spline_options_are_validated(kw, exc, arg):
    with pytest.raises(exc) as e:
        spline_path([S, [900.0, 800.0, 300.0]], **kw)
    names(e, arg)


def test_spline_accepts_numpy_scalars_and_flags(sc):
    p = np.array([[50.0, 50.0, 350.0], [500.0, 900.0, 380.0], [950.0, 950.0, 380.0]])
    ref = spline_path(p, scenario=sc, repair=False, max_repairs=3, spacing_m=5.0)
    alt = spline_path(p, scenario=sc, repair=np.bool_(False), max_repairs=np.int64(3), spacing_m=np.float32(5.0))
    np.testing.assert_array_equal(ref.samples_m, alt.samples_m)
    assert ref.collision_free == alt.collision_free


# -- unbounded sample arrays ------------------------------------------------------------------------

def test_check_path_refuses_too_many_samples_quickly(sc):
    path = np.array([[50.0, 50.0, 350.0], [950.0, 950.0, 380.0]])
    t = time.perf_counter()
    with pytest.raises(ValueError) as e:
        check_path(sc, path, spacing_m=1e-6)
    assert time.perf_counter() - t < 1.0
    names(e, "spacing_m", "max_samples")
    msg = str(e.value)
    assert f"{MAX_SAMPLES:,}" in msg and "samples" in msg
    fit = float(re.search(r"spacing_m >= ([0-9.e+-]+) would fit", msg).group(1))
    assert check_path(sc, path, spacing_m=fit).collision_free in (True, False)  # the suggested spacing fits
    # the limit is a keyword away
    big = check_path(sc, path, spacing_m=0.01, max_samples=200_000)
    assert big.min_clearance_m == check_path(sc, path, spacing_m=0.01, max_samples=10**6).min_clearance_m


def test_spline_and_resample_refuse_too_many_samples_quickly(sc):
    path = np.array([[50.0, 50.0, 350.0], [500.0, 900.0, 380.0], [950.0, 950.0, 380.0]])
    for call in (lambda: spline_path(path, spacing_m=1e-6),
                 lambda: spline_path(path, spacing_m=1e-6, scenario=sc),
                 lambda: resample_polyline(path, 1e-6)):
        t = time.perf_counter()
        with pytest.raises(ValueError) as e:
            call()
        assert time.perf_counter() - t < 1.0
        names(e, "spacing_m", "max_samples")
        assert "would fit" in str(e.value)
    with pytest.raises(ValueError) as e:
        spline_path(path, max_samples=50)
    names(e, "max_samples")
    # overflowing lengths are refused the same way, not allocated
    with pytest.raises(ValueError) as e:
        check_path(sc, [[0.0, 0.0, 0.0], [1e300, 0.0, 0.0]])
    names(e, "path", "max_samples")


# -- check_path is proportionate on many random points ----------------------------------------------

def test_check_path_on_random_points_computes_few_exact_clearances(sc, monkeypatch):
    rng = np.random.default_rng(0)
    path = rng.uniform(0.0, sc.size, (2000, 3))
    dense = resample_polyline(path, 5.0)
    cap = PathCheck.clearance_cap_m(sc)
    brute = sc.terrain.clearance(dense, cap_m=cap)  # what check_path used to compute for every sample
    k = int(np.argmin(brute))
    exact_calls = []
    real = sc.terrain.clearance

    def counting(points, cap_m=1000.0):
        exact_calls.append(len(np.asarray(points).reshape(-1, 3)))
        return real(points, cap_m=cap_m)

    monkeypatch.setattr(sc.terrain, "clearance", counting)
    rep = check_path(sc, path)
    monkeypatch.undo()
    # the same minimum, at the same sample, from exact clearances of a small fraction of the samples
    assert rep.min_clearance_m == brute[k]
    assert rep.worst_point_m == tuple(dense[k])
    assert sum(exact_calls) < 0.1 * len(dense), (sum(exact_calls), len(dense))


def test_min_clearance_far_from_the_terrain_is_documented(sc):
    # every sample far above the terrain: at least the cap away, and the value is the exact minimum
    # over the samples (test_collision: ..._far_from_the_terrain_is_the_exact_minimum)
    path = np.array([[100.0, 100.0, 395.0], [900.0, 100.0, 395.0], [900.0, 900.0, 395.0]])
    sc_low = sc.replace(clearance_m=5.0)  # cap = max(4 * 5, 200) = 200 m
    cap = PathCheck.clearance_cap_m(sc_low)
    dense = resample_polyline(path, 5.0)
    true = sc_low.terrain.clearance(dense, cap_m=1e6)
    assert true.min() >= cap
    rep = check_path(sc_low, path)
    assert rep.collision_free
    assert rep.min_clearance_m >= true.min() and rep.min_clearance_m >= cap
    assert rep.min_clearance_m in set(true.tolist())


# -- non-finite and wrongly shaped paths ------------------------------------------------------------

BAD_PATHS = [
    ([[0.0, 0.0, np.nan], [1.0, 1.0, 1.0]], ValueError),
    ([[0.0, 0.0, np.inf], [1.0, 1.0, 1.0]], ValueError),
    (np.zeros(3), ValueError),
    (np.zeros((4, 2)), ValueError),
    (np.zeros((2, 3, 1)), ValueError),
    ([[0.0, 1.0, 2.0], [1.0, 2.0]], ValueError),  # ragged
    ([["a", "b", "c"], ["d", "e", "f"]], TypeError),
    ([["1", "2", "3"], ["4", "5", "6"]], TypeError),  # numeric strings are not numbers either
    ("path.csv", TypeError),
    (np.ones((3, 3), dtype=bool), TypeError),
    ([[1.0, True, 2.0], [3.0, 4.0, 5.0]], TypeError),  # a bool among the numbers
    (np.ones((2, 3)) * 1j, TypeError),
    (None, ValueError),
    ({"x": 1}, ValueError),
]


@pytest.mark.parametrize("bad, exc", BAD_PATHS)
def test_bad_paths_name_path(sc, bad, exc):
    calls = [lambda: check_path(sc, bad), lambda: spline_path(bad), lambda: metrics.path_length(bad),
             lambda: metrics.smoothness(bad), lambda: metrics.geometry_metrics(bad),
             lambda: metrics.resample_polyline(bad, 5.0)]
    for call in calls:
        with pytest.raises(exc) as e:
            call()
        names(e, "path")
    with pytest.raises(ValueError) as e:
        check_path(sc, np.zeros((0, 3)))
    names(e, "path")


def test_check_path_scenario_and_model_are_validated(sc):
    p = [[50.0, 50.0, 350.0], [950.0, 950.0, 380.0]]
    for bad in (None, "small", acoplan.world_for(sc), 5):
        with pytest.raises(TypeError) as e:
            check_path(bad, p)
        names(e, "scenario")
    with pytest.raises(TypeError) as e:
        check_path(sc, p, model="fast")
    names(e, "model")
    other = acoplan.Scenario.load("simple")
    with pytest.raises(ValueError) as e:
        check_path(sc, p, model=acoplan.collision.scenario_model(other))
    names(e, "model")


# -- booleans are not numbers; numpy scalars are --------------------------------------------------------

def test_booleans_are_not_numbers_numpy_scalars_are(sc):
    p = np.array([[50.0, 50.0, 350.0], [950.0, 950.0, 380.0]])
    for kw, arg in ((dict(spacing_m=True), "spacing_m"), (dict(max_samples=True), "max_samples"),
                    (dict(spacing_m=np.bool_(True)), "spacing_m")):
        with pytest.raises(TypeError) as e:
            check_path(sc, p, **kw)
        names(e, arg)
    for fn, kw, arg in ((metrics.dedupe, dict(tol_m=False), "tol_m"),
                        (metrics.turning_points, dict(tol_rad=True), "tol_rad"),
                        (metrics.resample_polyline, dict(spacing_m=True), "spacing_m")):
        with pytest.raises(TypeError) as e:
            fn(p, **kw) if "spacing_m" not in kw else fn(p, kw["spacing_m"])
        names(e, arg)
    ref = check_path(sc, p, spacing_m=5.0)
    for spacing in (np.float64(5.0), np.float32(5.0), np.int64(5), 5):
        assert check_path(sc, p, spacing_m=spacing, max_samples=np.int32(10**6)) == ref
    assert metrics.turning_points(p, tol_rad=np.float32(1e-3)) == 0


# -- the second outside sweep: wrong types that ended in AttributeError deep inside ---------------------

@pytest.mark.parametrize("call, arg", [
    (lambda sc: acoplan.world_for(None), "scenario"),
    (lambda sc: acoplan.world_for(sc).problem(scenario="simple"), "scenario"),
    (lambda sc: sc.replace(vehicle={"v_max_mps": 3.0}), "vehicle"),
    (lambda sc: sc.replace(world=(1.0, 2.0)), "world"),
    (lambda sc: sc.replace(peaks=[{"x_m": 1.0}]), "peaks"),
    (lambda sc: sc.replace(geo="x"), "geo"),
    (lambda sc: sc.replace(no_such_field=1), "no_such_field"),
])
def test_wrong_types_are_type_errors_naming_the_argument(sc, call, arg):
    with pytest.raises(TypeError) as e:
        call(sc)
    names(e, arg)


def test_refine_of_something_that_is_no_scenario_is_a_type_error():
    import trajopt

    for bad in ("saddle", None):
        with pytest.raises(TypeError) as e:
            trajopt.refine(bad, np.zeros((3, 3)))
        names(e, "scenario")


def test_replace_keeps_working_with_its_own_types(sc):
    assert len(sc.replace(peaks=list(sc.peaks)[:1]).peaks) == 1
    assert sc.replace(vehicle=sc.vehicle, world=sc.world).world == sc.world


def test_a_tube_radius_past_the_grid_is_the_whole_plane(sc):
    import dataclasses

    from acoplan.aco import ACOConfig

    world = acoplan.world_for(sc)
    base = dataclasses.replace(ACOConfig(), n_ants=3, n_iterations=3)
    huge = world.plan("aco-proposed", config=dataclasses.replace(base, tube_radius=10**9), seed=1)
    whole = world.plan("aco-proposed", config=dataclasses.replace(base, tube_radius=max(world.shape)), seed=1)
    assert huge.success and np.array_equal(huge.path, whole.path)


def test_a_colony_too_large_for_memory_is_refused_before_allocating(sc):
    """n_ants = 10**9 ended in numba's MemoryError from inside the kernel (an outside sweep)."""
    import dataclasses

    from acoplan.aco import ACOConfig

    big = dataclasses.replace(ACOConfig(), n_ants=10**9, n_iterations=3)
    with pytest.raises(ValueError, match=r"n_ants.*GiB|GiB.*n_ants"):
        acoplan.plan(sc, "aco-proposed", config=big, seed=0)


def test_trajopt_submodules_are_attributes_after_a_plain_import():
    import subprocess
    import sys

    code = "import trajopt; print(trajopt.gcs.reference.__name__, trajopt.kto.__name__)"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       cwd=Path(__file__).resolve().parents[1])
    assert p.returncode == 0 and p.stdout.split() == ["reference", "trajopt.kto"], p.stderr[-1500:]


def test_a_goal_at_the_clearance_off_the_grid_says_why_it_cannot_be_joined():
    d = {"name": "flat", "world": {"size_m": [500.0, 500.0, 200.0], "cell_m": 20.0}, "terrain": {"base_m": 0.0},
         "mission": {"start_m": [100.0, 100.0, 20.0], "goal_m": [300.0, 150.0, 20.0], "clearance_m": 20.0}}
    sc = acoplan.Scenario.from_dict(d, source="flat.toml")
    r = acoplan.plan(sc, "astar")
    assert not r.success and "within 1 m of the clearance" in r.message and "goal" in r.message
    ok = acoplan.plan(sc.replace(goal_m=(300.0, 150.0, 25.0)), "astar")
    assert ok.success, ok.message
