"""acoplan.plots (altitude, clearance and speed profiles) and the report's figures built on it."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import matplotlib

matplotlib.use("Agg", force=True)

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from conftest import small_dict  # noqa: E402

from acoplan import Scenario, plots  # noqa: E402
from acoplan.collision import scenario_model  # noqa: E402


@pytest.fixture(scope="module")
def sc():
    return Scenario.from_dict(small_dict(), source="small-test")


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _path():
    """Start to goal over the middle hill, 60 m above the hill's top line."""
    return np.array([[100.0, 100.0, 100.0], [700.0, 800.0, 420.0], [1000.0, 1000.0, 570.0],
                     [1400.0, 1300.0, 420.0], [1900.0, 1900.0, 120.0]])


def _line(ax, gid):
    found = [ln for ln in ax.lines if ln.get_gid() == gid]
    assert len(found) == 1, (gid, [ln.get_gid() for ln in ax.lines])
    return found[0]


def _gids(ax):
    return {a.get_gid() for a in list(ax.lines) + list(ax.collections) if a.get_gid()}


def _with_ceiling(sc, agl):
    if any(f.name == "max_agl_m" for f in dataclasses.fields(sc.vehicle)):
        return dataclasses.replace(sc, vehicle=dataclasses.replace(sc.vehicle, max_agl_m=agl))

    class WithCeiling:  # before Vehicle had the field: the profile reads it with getattr
        def __init__(self, base):
            self._b = base
            self.vehicle = type("V", (), {"max_agl_m": agl})()

        def __getattr__(self, k):
            return getattr(self._b, k)

    return WithCeiling(sc)


def _legend_outside(fig, ax):
    fig.canvas.draw()
    leg = ax.get_legend()
    assert leg is not None
    lb = leg.get_window_extent()
    ab = ax.get_window_extent()
    assert lb.x0 >= ab.x1 - 1, f"the legend ({lb}) overlaps the axes ({ab})"
    return [t.get_text() for t in leg.get_texts()]


def test_altitude_profile_draws_the_terrain_below_the_path(sc):
    path = _path()
    fig, ax = plt.subplots()
    plots.altitude_profile(sc, {"astar": path}, ax=ax)
    s, q = plots.profile_samples(path, min(sc.world.cell_m[:2]) / 4.0)
    terrain = _line(ax, "terrain:astar")
    np.testing.assert_allclose(terrain.get_xdata(), s)
    # the terrain line is the terrain's height at the path's xy, sample by sample
    np.testing.assert_allclose(terrain.get_ydata(), sc.terrain.height(q[:, 0], q[:, 1]))
    line = _line(ax, "path:astar")
    np.testing.assert_allclose(line.get_ydata(), q[:, 2])
    assert line.get_color() == plots.planner_color("astar")
    # the distance is the distance flown (3D), not the horizontal one
    assert s[-1] == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    # the clearance band spans terrain .. terrain + clearance
    band = [c for c in ax.collections if c.get_gid() == "band:astar"][0]
    ys = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
    h = sc.terrain.height(q[:, 0], q[:, 1])
    assert ys.max() == pytest.approx(h.max() + sc.clearance_m, abs=1e-6)
    assert not any(g.startswith("ceiling") for g in _gids(ax))  # no max_agl_m: no ceiling
    texts = _legend_outside(fig, ax)
    assert {"astar", "start", "goal"} <= set(texts)
    assert not any("ceiling" in t for t in texts)


def test_altitude_profile_ceiling_only_when_set(sc):
    path = _path()
    fig, ax = plt.subplots()
    plots.altitude_profile(_with_ceiling(sc, 150.0), path, ax=ax)
    s, q = plots.profile_samples(path, min(sc.world.cell_m[:2]) / 4.0)
    ceiling = _line(ax, "ceiling:path")
    np.testing.assert_allclose(ceiling.get_ydata(), sc.terrain.height(q[:, 0], q[:, 1]) + 150.0)
    assert any("ceiling (terrain + 150 m AGL)" == t for t in _legend_outside(fig, ax))


def test_altitude_profile_several_paths_keep_their_planner_colours(sc):
    path = _path()
    other = path + [0.0, 0.0, 40.0]
    fig, ax = plt.subplots()
    plots.altitude_profile(sc, {"aco-proposed": path, "refined(spline(aco-proposed))": other, "astar": other},
                           ax=ax)
    a = _line(ax, "path:aco-proposed")
    r = _line(ax, "path:refined(spline(aco-proposed))")
    b = _line(ax, "path:astar")
    assert a.get_color() == r.get_color() == plots.PLANNER_COLORS["aco-proposed"]
    assert b.get_color() == plots.PLANNER_COLORS["astar"]
    assert r.get_linewidth() > a.get_linewidth()  # the stage shows in the line, not the colour
    for name in ("aco-proposed", "astar"):
        assert f"terrain:{name}" in _gids(ax)


def test_clearance_profile_is_the_certified_clearance(sc):
    path = _path()
    low = path.copy()
    low[2, 2] = sc.terrain.height(1000.0, 1000.0) + 10.0  # 10 m over the summit: a violation
    fig, ax = plt.subplots()
    plots.clearance_profile(sc, {"astar": path, "low": low}, ax=ax)
    s, q = plots.profile_samples(path, min(sc.world.cell_m[:2]) / 4.0)
    got = _line(ax, "clearance:astar").get_ydata()
    np.testing.assert_allclose(got, scenario_model(sc).values(q, 4 * sc.clearance_m))
    # exact where it matters: equal to the Euclidean distance to the terrain below 4 x the clearance
    exact = np.asarray(sc.terrain.clearance(q))
    near = exact < 3 * sc.clearance_m
    assert near.any()
    np.testing.assert_allclose(got[near], exact[near], atol=0.05)
    assert (got <= exact + 1e-6).all()  # a lower bound everywhere
    req = _line(ax, "required")
    assert set(req.get_ydata()) == {sc.clearance_m}
    assert "violations:low" in _gids(ax) and "violations:astar" not in _gids(ax)
    texts = _legend_outside(fig, ax)
    assert f"required clearance {sc.clearance_m:g} m" in texts
    assert any(t.startswith("violations (") for t in texts)


class _Curve:
    """A trajectory duck-typed: times_s and a call traj(t, derivative) (no trajopt)."""

    def __init__(self):
        from scipy.interpolate import CubicHermiteSpline

        self.times_s = np.linspace(0.0, 100.0, 51)
        t = self.times_s
        p = np.stack([10 * t - 0.02 * t**2, 3 * np.sin(t / 10), 100 + 0.5 * t], axis=1)
        v = np.stack([10 - 0.04 * t, 0.3 * np.cos(t / 10), np.full_like(t, 0.5)], axis=1)
        self.positions_m = p
        self._c = CubicHermiteSpline(t, p, v)

    def __call__(self, t, derivative=0):
        return self._c(t, derivative)


def test_clearance_profile_stays_a_lower_bound_deep_under_the_terrain(sc):
    """A path straight through a hill: deeper than need_m under it the curve was floored at -need (-201 m
    for a true -857 m; an outside sweep); it is now no higher than the signed clearance anywhere."""
    h = float(sc.terrain.height(1000.0, 1000.0))
    path = np.array([[200.0, 1000.0, 20.0], [1000.0, 1000.0, 20.0], [1800.0, 1000.0, 20.0]])
    assert h > 20.0 + 4 * sc.clearance_m  # deeper than the default need under the summit
    fig, ax = plt.subplots()
    plots.clearance_profile(sc, {"through": path}, ax=ax)
    s, q = plots.profile_samples(path, min(sc.world.cell_m[:2]) / 4.0)
    got = _line(ax, "clearance:through").get_ydata()
    signed = np.asarray(sc.terrain.clearance(q, cap_m=np.inf))
    assert got.min() < -4 * sc.clearance_m - 1.0
    assert (got <= signed + 1e-6).all()
    plt.close(fig)


def test_speed_profile_against_limits():
    traj = _Curve()
    axs = plots.speed_profile(traj, 12.0, 0.5, max_climb_mps=2.0, max_sink_mps=1.5)
    ax_v, ax_a = axs
    sp = _line(ax_v, "speed")
    t = sp.get_xdata()
    assert set(traj.times_s) <= set(t)  # the samples and points between them
    np.testing.assert_allclose(sp.get_ydata(), np.linalg.norm(traj(t, 1), axis=1))
    np.testing.assert_allclose(_line(ax_a, "accel").get_ydata(), np.linalg.norm(traj(t, 2), axis=1))
    np.testing.assert_allclose(_line(ax_v, "vz").get_ydata(), traj(t, 1)[:, 2])
    assert set(_line(ax_v, "v_max").get_ydata()) == {12.0}
    assert set(_line(ax_a, "a_max").get_ydata()) == {0.5}
    assert set(_line(ax_v, "climb").get_ydata()) == {2.0}
    assert set(_line(ax_v, "sink").get_ydata()) == {-1.5}
    _legend_outside(ax_v.figure, ax_v)


def test_speed_profile_from_sample_arrays_and_no_climb_limits():
    class Samples:
        times_s = np.array([0.0, 1.0, 2.0])
        velocities_mps = np.array([[0.0, 0, 0], [3.0, 4.0, 0], [0, 0, 0]])
        accelerations_mps2 = np.array([[1.0, 0, 0], [0, 0, 0], [-1.0, 0, 0]])

    fig, ax = plt.subplots()
    ax_v, ax_a = plots.speed_profile(Samples(), 10.0, 2.0, ax=ax)
    assert ax_v is ax and ax_a is not ax  # acceleration on a twin axis
    np.testing.assert_allclose(_line(ax_v, "speed").get_ydata(), [0.0, 5.0, 0.0])
    assert not {"climb", "sink"} & _gids(ax_v)
    with pytest.raises(ValueError, match="v_max_mps"):
        plots.speed_profile(Samples(), 0.0, 2.0)
    with pytest.raises(ValueError, match="max_sink_mps"):
        plots.speed_profile(Samples(), 1.0, 2.0, max_sink_mps=-1.0)


def test_bad_paths_are_named(sc):
    with pytest.raises(ValueError, match=r"paths\['p'\]"):
        plots.altitude_profile(sc, {"p": np.zeros((4, 2))})
    with pytest.raises(ValueError, match="empty"):
        plots.clearance_profile(sc, {})


def test_planner_colours_are_one_per_planner_and_stable():
    assert plots.base_planner("refined(spline(ompl-rrtstar@1s))") == "ompl-rrtstar"
    assert plots.planner_color("refined(spline(aco-proposed))") == plots.planner_color("aco-proposed")
    assert len(set(plots.PLANNER_COLORS.values())) == len(plots.PLANNER_COLORS)
    assert plots.stage_of("refined(spline(astar))") == "refined" and plots.stage_of("spline(x)") == "spline"
    assert plots.line_style("ompl-bitstar@5s")["linestyle"] == "--"
    # a name outside the table: the same colour in every process (crc32, not hash())
    code = "from acoplan.plots import planner_color; print(planner_color('my-plugin-planner'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == plots.planner_color("my-plugin-planner")


def test_plots_import_neither_trajopt_nor_drake():
    code = ("import sys, acoplan.plots; bad = [m for m in ('trajopt', 'pydrake') if m in sys.modules]; "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


# -- the report's figures ---------------------------------------------------------------------------

def _records(sc):
    """Fake runs of two seeds: aco-proposed (seeded) and astar (deterministic), raw and refined."""
    from scipy.interpolate import CubicHermiteSpline

    base = _path()
    runs = []
    for idx, (seed, dz) in enumerate(((11, 0.0), (22, 30.0), (33, 60.0))):
        p = base + [0.0, 0.0, dz]
        runs.append({"stage": "raw", "planner": "aco-proposed", "label": "aco-proposed", "seed_index": idx,
                     "seed": seed, "status": "success", "length_m": 3000.0 + dz, "path_m": p.tolist(),
                     "history": [{"best_so_far_m": 3100.0 - k + dz} for k in range(5)]})
    runs.append({"stage": "raw", "planner": "astar", "label": "astar", "seed_index": 0, "seed": None,
                 "status": "success", "length_m": 2950.0, "path_m": base.tolist(), "history": []})
    t = np.linspace(0.0, 200.0, 41)
    c = CubicHermiteSpline(t[[0, -1]], base[[0, -1]], np.zeros((2, 3)))
    for planner, idx in (("spline(aco-proposed)", 1), ("astar", 0)):
        runs.append({"stage": "refined", "planner": planner, "label": f"refined({planner})", "seed_index": idx,
                     "seed": 22, "status": "success", "feasible": True, "path_m": c(t).tolist(),
                     "times_s": t.tolist(), "velocities_mps": c(t, 1).tolist(),
                     "accelerations_mps2": c(t, 2).tolist()})
    return runs


def test_report_figures_seed_colours_legends(sc):
    from benchmarks import figures

    runs = _records(sc)
    idx, why = figures.chosen_seed(runs)
    assert idx == 1 and "seed index 1 (seed 22)" in why and "median" in why  # lengths 3000, 3030, 3060

    fig = plt.figure(figsize=(14, 6))
    figures.paths_figure(fig, sc, runs, (idx, why))
    ax3, ax2 = fig.axes[0], fig.axes[1]
    assert why in ax2.get_title()
    cols = {ln.get_label(): ln.get_color() for ln in ax2.lines}
    assert cols["aco-proposed"] == plots.planner_color("aco-proposed")
    assert cols["astar"] == plots.planner_color("astar")  # deterministic: its only run is drawn
    drawn = [ln for ln in ax2.lines if ln.get_label() == "aco-proposed"][0]
    assert drawn.get_xdata()[1] == 700.0
    texts = _legend_outside(fig, ax2)
    assert {"aco-proposed", "astar", "start", "goal"} <= set(texts)

    fig2, ax = plt.subplots()
    figures.convergence(ax, runs)
    assert ax.lines[0].get_color() == plots.planner_color("aco-proposed")
    _legend_outside(fig2, ax)

    fig3 = plt.figure(figsize=(13, 8))
    assert figures.profiles_figure(fig3, sc, runs, (idx, why)) == 2
    ax_alt = fig3.axes[0]
    assert why in ax_alt.get_title()
    # the altitude panel is acoplan.plots.altitude_profile of the refined trajectories
    gids = _gids(ax_alt)
    assert {"path:refined(spline(aco-proposed))", "terrain:refined(spline(aco-proposed))",
            "path:refined(astar)"} <= gids
    _legend_outside(fig3, ax_alt)


def test_a_dem_world_figure_shows_its_relief():
    """The jacksboro DEM: the top view is a hillshade of the raster at (about) its post spacing."""
    from benchmarks import figures

    sc = Scenario.load("jacksboro")
    n = figures._relief_n(sc)
    assert n >= 2 * sc.world.size_m[0] / sc.terrain.feature_m  # two nodes per post spacing (capped at 400)
    fig = plt.figure(figsize=(14, 6))
    figures.paths_figure(fig, sc, [], (0, "seed index 0"))
    ax2 = fig.axes[1]
    img = ax2.get_images()
    assert len(img) == 1
    rgb = np.asarray(img[0].get_array())
    assert rgb.shape[:2] == (n, n)
    # a hillshade: the brightness varies across the ridges far more than the height colours alone
    assert np.ptp(rgb[..., :3].mean(axis=-1)) > 0.4


def test_performance_profiles_share_one_legend_and_the_planner_colours():
    from benchmarks import figures
    from benchmarks.stats import StageTable

    labels = ["aco-proposed", "astar", "ompl-rrtstar@1s"]
    score = np.array([[100.0, 101.0, 110.0], [100.0, 99.0, np.inf], [120.0, 100.0, 105.0]])
    ones = np.ones_like(score)
    tables = [StageTable(stage=st, labels=labels, worlds=["a", "b", "c"], names=["a", "b", "c"], score=score,
                         best_run=score, runs=ones, ok=np.isfinite(score).astype(float)) for st in ("raw", "spline")]
    fig = plt.figure(figsize=(12, 4.8))
    assert figures.performance_profiles(fig, tables, "fam") == 6
    axs = [ax for ax in fig.axes]
    assert axs[0].get_legend() is None  # one legend, right of the last panel
    texts = _legend_outside(fig, axs[-1])
    assert texts == labels
    for ax in axs:
        cols = {ln.get_label(): ln for ln in ax.lines}
        assert cols["astar"].get_color() == plots.planner_color("astar")
        assert cols["ompl-rrtstar@1s"].get_linestyle() == "--"
