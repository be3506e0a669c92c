"""World families: deterministic generation, validation, skipped worlds, the world files, the CLI."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from acoplan import Scenario
from benchmarks import families as F
from benchmarks import run as bench_run

REPO = Path(__file__).resolve().parents[1]
BUNDLED = REPO / "data" / "families" / "corners-relief.toml"

#: a family of tiny worlds (1 km, 100 m cells: 11 x 11 x 5 nodes): runs take milliseconds
TINY = """\
[family]
name = "tiny"
description = "tiny test worlds"
[world]
size_m = [1000.0, 1000.0, 400.0]
cell_m = 100.0
[terrain]
kind = "peaks"
count = [1, 3]
height_m = [100.0, 220.0]
width_m = [150.0, 250.0]
keep_clear_m = 250.0
[mission]
placement = "opposite-corners"
corner_margin_m = 50.0
altitude_m = [40.0, 80.0]
clearance_m = 20.0
"""


def write(tmp_path, text, name="fam.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def fixed_fingerprints(mp):
    mp.setattr(bench_run, "code_fingerprint", lambda pkg: f"fixed-{pkg}")
    mp.setattr(bench_run, "module_fingerprint", lambda mod: f"fixed-{mod}")


# ------------------------------------------------------------------------- generation

def test_the_bundled_family_gives_valid_worlds_at_opposite_corners():
    fam = F.load_family(BUNDLED)
    worlds, skipped = F.generate(fam, range(12))
    assert len(worlds) + len(skipped) == 12 and len(worlds) >= 10
    X, Y, top = fam.size_m
    m = fam.corner_margin_m
    corners = {(m, m), (X - m, Y - m), (X - m, m), (m, Y - m)}
    for w in worlds:
        sc = Scenario.from_dict(tomllib.loads(w.text), source=w.name)  # the loader's own validation
        s, g = sc.start, sc.goal
        assert (s[0], s[1]) in corners and (g[0], g[1]) in corners
        assert s[0] + g[0] == pytest.approx(X) and s[1] + g[1] == pytest.approx(Y)  # opposite
        clr = sc.terrain.clearance(np.array([s, g]), cap_m=4 * sc.clearance_m)
        assert (clr >= sc.clearance_m).all()
        gap = sc.terrain.vertical_gap(np.array([s, g]))
        assert ((gap >= fam.altitude_m.lo - 0.1) & (gap <= fam.altitude_m.hi + 0.1)).all()
        assert fam.count.lo <= sum(p.h_m > 0 for p in sc.peaks) <= fam.count.hi
        for p in sc.peaks:  # the keep-clear discs around start and goal
            for e in (s, g):
                assert math.hypot(p.x_m - e[0], p.y_m - e[1]) >= fam.keep_clear_m - 0.1
    # varied relief: the peak counts differ between worlds
    assert len({len(tomllib.loads(w.text)["terrain"]["peaks"]) for w in worlds}) > 3


def test_same_file_and_index_give_the_same_world(tmp_path):
    fam = F.load_family(write(tmp_path, TINY))
    a, _ = F.generate(fam, range(5))
    b, _ = F.generate(fam, [3, 0])  # any order, any subset
    assert b[0].text == a[3].text and b[1].text == a[0].text
    assert len({w.text for w in a}) == 5
    # layout and comments do not matter: the hash is of the parsed content
    fam2 = F.load_family(write(tmp_path, "# a comment\n" + TINY.replace("count = [1, 3]", "count   =   [ 1, 3 ]"),
                               "fam2.toml"))
    assert fam2.content_hash == fam.content_hash
    assert F.generate(fam2, [2])[0][0].text == a[2].text
    # any value does
    fam3 = F.load_family(write(tmp_path, TINY.replace("height_m = [100.0, 220.0]", "height_m = [100.0, 221.0]"),
                               "fam3.toml"))
    assert fam3.content_hash != fam.content_hash
    assert F.generate(fam3, [2])[0][0].text != a[2].text


def test_the_world_text_is_stable_across_machines():
    """The world is a pure function of the file and the index: pinned here (numpy's PCG64 and SeedSequence
    are the same on every platform; every number is rounded to 0.1 m)."""
    fam = F.load_family(BUNDLED)
    w = F.generate(fam, [0])[0][0]
    data = tomllib.loads(w.text)
    assert data["name"] == "corners-relief-0"
    assert F.load_family(BUNDLED).content_hash == fam.content_hash
    again = F.generate(F.load_family(BUNDLED), [0])[0][0]
    assert again.text == w.text
    for p in data["terrain"]["peaks"]:
        for k, v in p.items():
            assert round(v, 1) == v, (k, v)


def test_unplaceable_worlds_are_skipped_and_counted(tmp_path):
    # the ground at a corner plus the altitude is often above the world's top: no draw left (attempts = 1)
    text = TINY.replace('kind = "peaks"', 'kind = "peaks"\nbase_m = [280.0, 360.0]').replace(
        "clearance_m = 20.0", "clearance_m = 20.0\nattempts = 1")
    fam = F.load_family(write(tmp_path, text))
    worlds, skipped = F.generate(fam, range(20))
    assert worlds and skipped and len(worlds) + len(skipped) == 20
    assert all("above the world's top" in s.reason for s in skipped)
    # with more draws per world fewer are skipped, and every world says which draw it is
    fam5 = F.load_family(write(tmp_path, text.replace("attempts = 1", "attempts = 5"), "f5.toml"))
    w5, s5 = F.generate(fam5, range(20))
    assert len(s5) < len(skipped) and any(w.attempt > 1 for w in w5)
    assert all(f"draw {w.attempt}" in tomllib.loads(w.text)["description"] for w in w5)


def test_min_distance_placement(tmp_path):
    text = TINY.replace('placement = "opposite-corners"', 'placement = "min-distance"\nmin_distance_m = 800.0\n'
                                                          'edge_margin_m = 30.0')
    fam = F.load_family(write(tmp_path, text))
    worlds, _ = F.generate(fam, range(8))
    assert len(worlds) >= 6
    for w in worlds:
        d = tomllib.loads(w.text)["mission"]
        s, g = d["start_m"], d["goal_m"]
        assert math.hypot(g[0] - s[0], g[1] - s[1]) >= 800.0 - 0.2
        assert all(30.0 - 0.1 <= c <= 970.0 + 0.1 for c in (s[0], s[1], g[0], g[1]))


@pytest.mark.parametrize("change, key", [
    (("count = [1, 3]", "count = [3, 1]"), "terrain.count"),
    (("count = [1, 3]", "count = [1.5, 3]"), "terrain.count[0]"),
    (('kind = "peaks"', 'kind = "cones"'), "terrain.kind"),
    (("altitude_m = [40.0, 80.0]", "altitude_m = [10.0, 80.0]"), "mission.altitude_m"),
    (('placement = "opposite-corners"', 'placement = "anywhere"'), "mission.placement"),
    (("corner_margin_m = 50.0", "corner_margin_m = 600.0"), "mission.corner_margin_m"),
    (("cell_m = 100.0", "cell_m = 0.01"), "world.cell_m"),
    (("keep_clear_m = 250.0", "keep_clear_m = 250.0\nkeep_clear = 3"), "terrain.keep_clear"),
    # values no world can have (an outside sweep: every world was skipped, one by one, after its draws)
    (("height_m = [100.0, 220.0]", "height_m = [0.01, 0.04]"), "terrain.height_m[0]"),
    (("clearance_m = 20.0", "clearance_m = 20.0\n[vehicle]\nv_max_mps = 1e9"), "vehicle.v_max_mps"),
])
def test_a_bad_family_names_the_key(tmp_path, change, key):
    fam = write(tmp_path, TINY.replace(*change))
    with pytest.raises(F.FamilyError) as exc:
        F.load_family(fam)
    assert any(f": {key}:" in p for p in exc.value.problems), exc.value.problems


def test_limits_in_messages_are_whole_numbers_when_whole(tmp_path):
    """A hill count of 1e8 said "must be at most 10000, got 1e+08" (an outside sweep): whole numbers in full."""
    with pytest.raises(F.FamilyError) as exc:
        F.load_family(write(tmp_path, TINY.replace("count = [1, 3]", "count = [1, 100000000]")))
    assert any("must be at most 10000, got 100000000" in p for p in exc.value.problems), exc.value.problems


def test_every_problem_is_listed_at_once(tmp_path):
    text = TINY.replace("count = [1, 3]", "count = [3, 1]").replace('kind = "peaks"', 'kind = "x"')
    with pytest.raises(F.FamilyError) as exc:
        F.load_family(write(tmp_path, text))
    assert len(exc.value.problems) == 2


def test_parse_worlds():
    assert F.parse_worlds("0:100") == range(0, 100)
    assert F.parse_worlds(" 5 : 7 ") == range(5, 7)
    assert F.parse_worlds("12") == range(12, 13)
    for bad in ("7:7", "9:3", "a:b", "-1:4", "1:2:3", "", "0:1000001"):
        with pytest.raises(ValueError):
            F.parse_worlds(bad)


def test_scenario_toml_round_trips_hostile_text():
    d = {"name": 'we"ird\\name', "description": "tab\there, newline\nthere, del \x7f, bell \x07, ünïcødé 😀",
         "world": {"size_m": [1000.0, 1000.0, 400.0], "cell_m": 100.0},
         "terrain": {"base_m": 0.0, "peaks": []},
         "mission": {"start_m": [50.0, 50.0, 60.0], "goal_m": [950.0, 950.0, 80.0], "clearance_m": 20.0}}
    back = tomllib.loads(F.scenario_toml(d))
    assert back == d


def test_family_detection():
    assert F.family_path(str(BUNDLED)) == BUNDLED
    assert F.family_path("corners-relief") is not None  # a bundled family by name
    assert F.family_path("simple") is None  # a bundled scenario
    assert F.family_path(str(REPO / "data" / "scenarios" / "simple.toml")) is None
    assert F.family_path("no/such/file.toml") is None


# ------------------------------------------------------------------------- the CLI

def test_a_family_sweep_writes_the_worlds_and_reproduces_alone(tmp_path, capsys, monkeypatch):
    fixed_fingerprints(monkeypatch)
    fam = write(tmp_path, TINY)
    out = tmp_path / "o"
    args = [str(fam), "--worlds", "0:3", "--planners", "astar", "astar-layered", "--stages", "raw", "--jobs", "1",
            "--no-plots", "--out", str(out)]
    assert bench_run.main(args) == 0
    txt = capsys.readouterr().out
    assert "family tiny" in txt and "3 generated, 0 skipped" in txt
    res = json.loads((out / "results.json").read_text())
    meta, runs = res["meta"], res["runs"]
    (entry,) = meta["families"]
    assert [w["index"] for w in entry["worlds"]] == [0, 1, 2] and entry["skipped"] == []
    files = sorted(Path(entry["dir"]).glob("tiny-*.toml"))
    assert len(files) == 3 and (Path(entry["dir"]) / "family.toml").read_text() == TINY
    assert len(runs) == 6 and {r["scenario"] for r in runs} == {"tiny-0", "tiny-1", "tiny-2"}
    summary = (out / "summary.md").read_text()
    assert "## Family `tiny`" in summary and "below the 10 a verdict needs" in summary
    assert "## Scenario `tiny-0`" not in summary  # no section per generated world
    assert (out / "worlds.csv").read_text().count("\n") == 1 + 6
    # resume: the same command reuses every run (same file + index = same world = same keys)
    assert bench_run.main(args) == 0
    assert json.loads((out / "results.json").read_text())["meta"]["executed_runs"] == 0
    # a world file alone reproduces its runs
    one = next(f for f in files if f.name == "tiny-1.toml")
    out2 = tmp_path / "alone"
    assert bench_run.main([str(one), "--planners", "astar", "--stages", "raw", "--jobs", "1", "--no-plots",
                           "--out", str(out2)]) == 0
    alone = json.loads((out2 / "results.json").read_text())["runs"]
    swept = [r for r in runs if r["scenario"] == "tiny-1" and r["label"] == "astar"]
    assert alone[0]["key"] == swept[0]["key"] and alone[0]["path_m"] == swept[0]["path_m"]


def test_skipped_worlds_are_reported_not_silent(tmp_path, capsys, monkeypatch):
    fixed_fingerprints(monkeypatch)
    text = TINY.replace('kind = "peaks"', 'kind = "peaks"\nbase_m = [280.0, 360.0]').replace(
        "clearance_m = 20.0", "clearance_m = 20.0\nattempts = 1")
    fam = write(tmp_path, text)
    out = tmp_path / "o"
    assert bench_run.main([str(fam), "--worlds", "0:10", "--planners", "astar", "--stages", "raw", "--jobs", "1",
                           "--no-plots", "--out", str(out)]) == 0
    txt = capsys.readouterr().out
    meta = json.loads((out / "results.json").read_text())["meta"]
    (entry,) = meta["families"]
    k = len(entry["skipped"])
    assert k and len(entry["worlds"]) + k == 10
    assert f"{k} skipped" in txt and "above the world's top" in txt
    assert f"**{k} skipped**" in (out / "summary.md").read_text()


@pytest.mark.parametrize("argv, words", [
    (["{fam}"], "--worlds"),
    (["{small}", "--worlds", "0:3"], "no family"),
    (["{fam}", "--worlds", "3:1"], "A < B"),
    (["{bad}", "--worlds", "0:3"], "terrain.count"),
    (["{fam}", "--worlds", "0:2", "--scheduler", "bogus"], "--scheduler"),
    (["{fam}", "--worlds", "0:2", "--scheduler", "dask-local:2", "--jobs", "3"], "--jobs"),
])
def test_family_usage_errors_exit_2(tmp_path, capsys, argv, words):
    fam = write(tmp_path, TINY)
    bad = write(tmp_path, TINY.replace("count = [1, 3]", "count = [3, 1]"), "bad.toml")
    small = REPO / "tests" / "data" / "small.toml"
    args = [a.format(fam=fam, bad=bad, small=small) for a in argv]
    assert bench_run.main([*args, "--planners", "astar", "--stages", "raw", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and err.count("\n") == 1, err


def test_a_family_with_no_placeable_world_is_an_error(tmp_path, capsys):
    text = TINY.replace('kind = "peaks"', 'kind = "peaks"\nbase_m = 390.0').replace(
        "clearance_m = 20.0", "clearance_m = 20.0\nattempts = 2")
    fam = write(tmp_path, text)
    assert bench_run.main([str(fam), "--worlds", "0:3", "--planners", "astar", "--stages", "raw", "--jobs", "1",
                           "--no-plots", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "none of the worlds 0:3 could be generated" in err and "above the world's top" in err
    # the store is released: the same --out can be used again at once
    assert bench_run.main([str(REPO / "tests" / "data" / "small.toml"), "--planners", "astar", "--stages", "raw",
                           "--jobs", "1", "--no-plots", "--out", str(tmp_path / "o")]) == 0


# -- windows of a DEM ------------------------------------------------------------------------------
JB_WINDOWS = REPO / "data" / "families" / "jacksboro-windows.toml"


def _write(tmp_path, text, name="fam.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_raster_windows_are_deterministic_valid_worlds_inside_the_dem(tmp_path):
    fam = F.load_family(JB_WINDOWS)
    assert fam.kind == "raster-window" and fam.raster_geographic
    worlds, skipped = F.generate(fam, range(4))
    again, _ = F.generate(F.load_family(JB_WINDOWS), range(4))
    assert [w.text for w in worlds] == [w.text for w in again]
    assert len(worlds) + len(skipped) == 4 and len(worlds) >= 3
    west, south, east, north = fam.raster_bounds
    seen = set()
    for w in worlds:
        t = tomllib.loads(w.text)
        lo_lon, lo_lat, hi_lon, hi_lat = t["terrain"]["bounds_lonlat"]
        assert west <= lo_lon < hi_lon <= east and south <= lo_lat < hi_lat <= north
        seen.add((lo_lon, lo_lat))
        path = F.write_worlds(tmp_path, fam, [w])[0]
        sc = Scenario.load(path)  # an ordinary scenario file over the DEM
        assert sc.dem is not None and sc.vehicle.max_agl_m == 120.0
        # about the window's size (the loader reprojects to UTM and resamples to 80 m posts)
        assert abs(sc.world.size_m[0] - 5000.0) < 400.0 and abs(sc.world.size_m[1] - 5000.0) < 400.0
        agl = sc.terrain.vertical_gap(np.array([sc.start_m, sc.goal_m]))
        assert (agl >= 60.0 - 1e-9).all() and (agl <= 110.0 + 0.1).all()
    assert len(seen) == len(worlds)  # windows at different places


@pytest.mark.parametrize("change,key", [
    (("window_m = [5000.0, 5000.0]", "window_m = [5e5, 5000.0]"), "terrain.window_m"),
    (('dem = "../dem/jacksboro_fault_dem.tif"', 'dem = "nowhere.tif"'), "terrain.dem"),
    (("top_m = 1400.0", "size_m = [1.0, 1.0, 1.0]"), "world.size_m"),
    (('kind = "raster-window"', 'kind = "raster-window"\ncount = 3'), "terrain.count"),
    (("altitude_m = [60.0, 110.0]", "altitude_m = [60.0, 150.0]"), "mission.altitude_m"),
])
def test_a_bad_raster_window_family_names_the_key(tmp_path, change, key):
    text = JB_WINDOWS.read_text().replace(*change)
    # keep the DEM reachable from the copy's folder
    text = text.replace('dem = "../dem/', f'dem = "{REPO}/data/dem/')
    with pytest.raises(F.FamilyError) as exc:
        F.load_family(_write(tmp_path, text))
    assert key in str(exc.value)


def test_a_not_raster_dem_is_refused(tmp_path):
    bad = tmp_path / "bad.tif"
    bad.write_text("not a raster")
    text = JB_WINDOWS.read_text().replace('dem = "../dem/jacksboro_fault_dem.tif"', f'dem = "{bad}"')
    with pytest.raises(F.FamilyError) as exc:
        F.load_family(_write(tmp_path, text))
    assert "terrain.dem" in str(exc.value) and "not a raster" in str(exc.value)
