import math

import numpy as np
import pytest

from acoplan import Scenario, ScenarioError
from conftest import DATA, small_dict


def test_bundled_scenarios_load_by_name():
    for name, n_peaks in (("simple", 10), ("complex", 30)):
        sc = Scenario.load(name)
        assert len(sc.peaks) == n_peaks
        assert sc.world.size_m == (10000.0, 10000.0, 2000.0)
        assert sc.world.cell_m == (100.0, 100.0, 100.0)


def test_bundled_straight_line_is_blocked():
    for name in ("simple", "complex"):
        sc = Scenario.load(name)
        t = np.linspace(0, 1, 4000)[:, None]
        line = sc.start + t * (sc.goal - sc.start)
        assert sc.terrain.clearance(line).min() < sc.clearance_m


def test_load_by_path_and_cell_vector(tmp_path):
    d = small_dict()
    d["world"]["cell_m"] = [100.0, 125.0, 50.0]
    import tomllib  # noqa: F401  (writing TOML by hand keeps the test dependency-free)

    text = """
name = "p"
[world]
size_m = [2000.0, 2000.0, 600.0]
cell_m = [100.0, 125.0, 50.0]
[terrain]
peaks = [ { x_m = 1000.0, y_m = 1000.0, h_m = 300.0, sx_m = 300.0, sy_m = 300.0 } ]
[mission]
start_m = [100.0, 100.0, 100.0]
goal_m = [1900.0, 1900.0, 100.0]
clearance_m = 20.0
"""
    f = tmp_path / "p.toml"
    f.write_text(text)
    sc = Scenario.load(f)
    assert sc.world.cell_m == (100.0, 125.0, 50.0)
    assert sc.base_m == 0.0
    assert sc.source == str(f)


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda d: d["mission"].pop("goal_m"), ["mission.goal_m", "missing"]),
        (lambda d: d["mission"].__setitem__("clearance_m", "fifty"), ["mission.clearance_m", "number"]),
        (lambda d: d["world"].__setitem__("size_m", [-1.0, 2000.0, 600.0]), ["world.size_m[0]", "positive"]),
        (lambda d: d["terrain"]["peaks"][1].__setitem__("h_m", math.nan), ["terrain.peaks[1].h_m", "finite"]),
        (lambda d: d["terrain"]["peaks"][0].__setitem__("sx_m", 0.0), ["terrain.peaks[0].sx_m", "positive"]),
        (lambda d: d["mission"].__setitem__("start_m", [2500.0, 100.0, 100.0]), ["mission.start_m", "outside"]),
        (lambda d: d["mission"].__setitem__("clearence_m", 3.0), ["mission.clearence_m", "unknown key"]),
        (lambda d: d["world"].__setitem__("cell_m", 0.0), ["world.cell_m", "positive"]),
        (lambda d: d["mission"].__setitem__("goal_m", [1000.0, 1000.0, 200.0]), ["mission.goal_m", "under the terrain"]),
        (lambda d: d["mission"].__setitem__("start_m", [100.0, 100.0, 10.0]), ["mission.start_m", "closer than"]),
        (lambda d: d.pop("terrain"), ["terrain", "missing section"]),
        (lambda d: d["terrain"].__setitem__("peaks", [{"x_m": 1.0}]), ["terrain.peaks[0].y_m", "missing"]),
    ],
)
def test_bad_scenarios_name_the_key(mutate, words):
    d = small_dict()
    mutate(d)
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(d, source="bad.toml")
    msg = str(exc.value)
    assert msg.startswith("bad.toml: ")
    for w in words:
        assert w in msg, msg


def test_too_close_says_by_how_much():
    d = small_dict()
    h = Scenario.from_dict(small_dict()).terrain.height(100.0, 100.0)
    d["mission"]["start_m"] = [100.0, 100.0, float(h) + 10.0]
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(d, source="x")
    # 10 m vertical gap on a gentle slope: about 10 m from the surface, 20 m short of 30
    assert "by 2" in str(exc.value) and "from the terrain" in str(exc.value)


def test_unknown_name_lists_known():
    with pytest.raises(ScenarioError, match="known names: .*simple"):
        Scenario.load("no-such-scenario")


def test_broken_files_fail_with_scenario_error():
    files = sorted((DATA / "broken").glob("*.toml"))
    assert len(files) >= 5
    for f in files:
        with pytest.raises(ScenarioError) as exc:
            Scenario.load(f)
        assert str(f) in str(exc.value)


def test_quick_clearance_check_never_claims_too_much():
    """The rigorous height bound that spares loading the exact clearance: whatever it calls clear is clear."""
    rng = np.random.default_rng(7)
    for name in ("complex", "simple"):
        sc = Scenario.load(name)
        xy = rng.uniform(0.0, 10_000.0, size=(400, 2))
        h = sc.terrain.height(xy[:, 0], xy[:, 1])
        pts = np.column_stack([xy, h + rng.uniform(1.0, 4.0 * sc.clearance_m, size=len(xy))])
        claimed = [sc._surely_clear(p, float(p[2] - hh)) for p, hh in zip(pts, h)]
        exact = sc.terrain.clearance(pts, cap_m=4.0 * sc.clearance_m)
        assert any(claimed) and not all(claimed)  # both outcomes occur here
        for ok, d in zip(claimed, exact):
            if ok:
                assert d >= sc.clearance_m


def test_loading_a_scenario_compiles_nothing(tmp_path):
    """Loading and validating a scenario runs no compiled kernel: with an empty numba cache it compiles none
    (a DEM world's per-cell bound tables are made by its first world, its start and goal checked with the
    spline's polynomials in numpy)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = ("from numba.core import event\n"
            "n = []\n"
            "class L(event.Listener):\n"
            "    def on_start(self, e): n.append(e.data['dispatcher'].py_func.__qualname__)\n"
            "    def on_end(self, e): pass\n"
            "event.register('numba:compile', L())\n"
            "import acoplan\n"
            "for s in ('complex', 'simple', 'jacksboro'):\n"
            "    acoplan.Scenario.load(s)\n"
            "print('COMPILED', n)\n")
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), ACOPLAN_BACKGROUND_WARMUP="0", PYTHONPATH=str(root))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=root, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "COMPILED []" in p.stdout, p.stdout
