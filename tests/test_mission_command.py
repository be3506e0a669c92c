"""``python -m trajopt.mission``: one command from a scenario to every mission file.

A small peak world (3 km x 2 km, one hill between start and goal) keeps the whole
pipeline to a few seconds; the bundled jacksboro mission is made in
tests/test_mission_clients.py.
"""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest

from trajopt.mission import main

SMALL = """\
name = "small"
description = "A small peak world for the mission command's tests: one hill between start and goal."
[world]
size_m = [3000.0, 2000.0, 800.0]
cell_m = 50.0
[terrain]
base_m = 0.0
peaks = [
  { x_m = 1500.0, y_m = 1000.0, h_m = 400.0, sx_m = 300.0, sy_m = 300.0 },
]
[mission]
start_m = [200.0, 1000.0, 120.0]
goal_m = [2800.0, 1000.0, 120.0]
clearance_m = 40.0
[vehicle]
v_max_mps = 15.0
a_max_mps2 = 3.0
min_turn_radius_m = 100.0
"""
GEO = """[geo]
origin_lat_deg = 46.5
origin_lon_deg = 7.5
"""
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def small_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("scenarios")
    (d / "small_geo.toml").write_text(SMALL + GEO)
    (d / "small_local.toml").write_text(SMALL)
    return d


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "trajopt.mission", *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=cwd or REPO)


def test_a_mission_in_one_command(small_files, tmp_path):
    out = tmp_path / "m"
    r = _cli(small_files / "small_geo.toml", "--out", out, "--tolerance-m", "5")
    assert r.returncode == 0, r.stdout + r.stderr
    text = r.stdout
    for word in ("length", "duration", "min clearance", "max height above ground", "waypoints", "feasible",
                 "mission ready"):
        assert word in text, f"{word!r} missing from the summary:\n{text}"
    assert len(text.splitlines()) <= 24  # one screen
    for name in ("trajectory.csv", "trajectory.json", "path.csv", "path.json", "mission.geojson", "mission.kml",
                 "mission.plan", "mission.waypoints", "scene.html", "altitude.png", "clearance.png", "speed.png",
                 "summary.txt"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for png in ("altitude.png", "clearance.png", "speed.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta = json.loads((out / "trajectory.json").read_text())
    assert meta["trajectory"]["feasible"] is True and meta["waypoints"]["certified"] is True
    assert meta["waypoints"]["tolerance_m"] == 5.0 and meta["waypoints"]["max_deviation_m"] <= 5.0
    plan = json.loads((out / "mission.plan").read_text())
    assert sum(it["command"] == 16 for it in plan["mission"]["items"]) == meta["waypoints"]["count"]
    assert f"waypoints {meta['waypoints']['count']}," in text
    assert (out / "summary.txt").read_text().strip() == text.strip()
    assert "<html" in (out / "scene.html").read_text()[:2000].lower()


def test_a_world_without_a_frame_gets_its_local_files(small_files, tmp_path, capsys):
    out = tmp_path / "local"
    assert main([str(small_files / "small_local.toml"), "--out", str(out), "--no-view"]) == 0
    text = capsys.readouterr().out
    assert "geographic formats not written" in text and "origin_lat_deg" in text
    assert (out / "trajectory.csv").is_file() and (out / "path.csv").is_file()
    for name in ("mission.geojson", "mission.kml", "mission.plan", "mission.waypoints"):
        assert not (out / name).exists()
    head = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert "lat_deg" not in head and "t_s" in head and "height_agl_m" in head


@pytest.mark.parametrize("args, says", [
    (["no-such-world"], "no such scenario"),
    (["./missing.toml"], "no such file"),
    (["{bad}"], "not valid TOML"),
    (["{small}", "--planner", "nope"], "unknown planner"),
    (["{small}", "--out", "{file}"], "--out"),
    (["{small}", "--out", ""], "--out: an empty path"),
    (["{small}", "--planner", "ompl"], "--planner ompl: the 'ompl' planner needs planner_name"),
])
def test_bad_input_is_one_line_and_status_2(small_files, tmp_path, capsys, args, says):
    (tmp_path / "bad.toml").write_text("this is [ not toml")
    (tmp_path / "a_file").write_text("x")
    argv = [a.format(bad=tmp_path / "bad.toml", small=small_files / "small_geo.toml", file=tmp_path / "a_file")
            for a in args]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert says in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_bad_option_values_exit_2_without_a_traceback(small_files, tmp_path):
    r = _cli(small_files / "small_geo.toml", "--out", tmp_path / "o", "--tolerance-m", "-1")
    assert r.returncode == 2 and "tolerance-m" in r.stderr and "Traceback" not in r.stderr
    for seed in ("-5", "1.5"):  # (a negative seed reached the planner and ended in a traceback, status 1)
        r = _cli(small_files / "small_geo.toml", "--out", tmp_path / "o", "--seed", seed)
        assert r.returncode == 2 and "--seed" in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = _cli("no-such-world", "--out", tmp_path / "o")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().startswith("error:") and len(r.stderr.strip().splitlines()) == 1


def test_console_script_is_registered():
    eps = {e.name: e.value for e in entry_points(group="console_scripts")}
    assert eps.get("acoplan-mission") == "trajopt.mission:main"


def test_a_mission_that_cannot_be_made_exits_1(small_files, tmp_path, capsys):
    """A wall higher than the world across it: the planner finds no path; the summary says so."""
    wall = SMALL.replace("h_m = 400.0, sx_m = 300.0, sy_m = 300.0", "h_m = 2000.0, sx_m = 200.0, sy_m = 100000.0")
    assert wall != SMALL
    (tmp_path / "wall.toml").write_text(wall + GEO)
    out = tmp_path / "wall"
    assert main([str(tmp_path / "wall.toml"), "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "FAILED: the planner astar found no path" in text
    assert not (out / "mission.plan").exists()


def test_a_file_that_cannot_be_written_is_status_2(small_files, tmp_path, capsys):
    out = tmp_path / "o"
    (out / "path.csv").mkdir(parents=True)  # a folder where the command writes a file
    assert main([str(small_files / "small_geo.toml"), "--out", str(out), "--no-view"]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and "path.csv" in err and len(err.strip().splitlines()) == 1


def test_an_earlier_runs_files_are_removed_and_coinciding_ends_fail(small_files, tmp_path, capsys):
    """A run into a folder that holds another run's mission removes those files first (an outside sweep:
    a failed run's folder kept the .plan of the run before beside its own summary); start == goal is no
    mission (it was a traceback)."""
    out = tmp_path / "m"
    assert main([str(small_files / "small_geo.toml"), "--out", str(out), "--no-view"]) == 0
    text = capsys.readouterr().out
    assert (out / "mission.plan").is_file() and "turns:" in text
    same = SMALL.replace("goal_m = [2800.0, 1000.0, 120.0]", "goal_m = [200.0, 1000.0, 120.0]")
    assert same != SMALL
    (tmp_path / "same.toml").write_text(same + GEO)
    assert main([str(tmp_path / "same.toml"), "--out", str(out), "--no-view"]) == 1
    text = capsys.readouterr().out
    assert "FAILED: start and goal coincide" in text and "removed an earlier run's files" in text
    assert not (out / "mission.plan").exists() and not (out / "trajectory.csv").exists()


def test_files_of_the_output_names_it_did_not_write_are_left_alone(small_files, tmp_path, capsys):
    """A folder holding the user's own summary.txt (no run of the command wrote it: no marker) is refused
    before any work, and the file is kept (an outside sweep: it was removed as 'an earlier run's')."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "summary.txt").write_text("my notes")
    assert main([str(small_files / "small_geo.toml"), "--out", str(out), "--no-view"]) == 2
    err = capsys.readouterr().err
    assert "summary.txt" in err and "not written by this command" in err and len(err.strip().splitlines()) == 1
    assert (out / "summary.txt").read_text() == "my notes" and not (out / "path.csv").exists()


def test_a_turn_that_runs_past_the_next_waypoint_is_not_covered():
    """The turn offsets bound a turn that ends before the next one starts; an arc that runs past a short
    next leg is not bounded by them, and the verdict says so (an outside sweep: 300 m off the legs against a
    121 m bound)."""
    import acoplan
    from acoplan.waypoints import waypoints_from_points
    from trajopt.mission import turns_covered

    sc = acoplan.Scenario.from_dict({
        "name": "flat", "world": {"size_m": [3000.0, 3000.0, 600.0], "cell_m": 100.0},
        "terrain": {"base_m": 0.0, "peaks": [{"x_m": 2900.0, "y_m": 2900.0, "h_m": 10.0, "sx_m": 50.0,
                                              "sy_m": 50.0}]},
        "mission": {"start_m": [100.0, 100.0, 300.0], "goal_m": [2000.0, 800.0, 300.0], "clearance_m": 30.0},
        "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 500.0}})
    pts = [[100.0, 100.0, 300.0], [1500.0, 100.0, 300.0], [1504.0, 103.0, 300.0], [2000.0, 800.0, 300.0]]
    wp = waypoints_from_points(sc, pts, turn_radius_m=500.0, min_acceptance_m=1.0)
    ok, why = turns_covered(sc, wp)
    assert not ok and "past where the next turn starts" in why, why
    # the same turn with a long next leg is bounded by the offsets (and the flat world covers them)
    wp = waypoints_from_points(sc, [[100.0, 100.0, 300.0], [1500.0, 100.0, 300.0], [2000.0, 800.0, 300.0]],
                               turn_radius_m=500.0, min_acceptance_m=1.0)
    ok, why = turns_covered(sc, wp)
    assert ok, why
