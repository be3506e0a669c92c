"""acoplan.export (CSV + sidecar, GeoJSON, KML, QGC .plan, QGC WPL 110) and acoplan.waypoints.

Small worlds built in code, tracks made from the terrain itself (no planner, no refinement):
the formats' contents are compared with independent computations (pyproj directly, the
terrain's heights, exact point-segment distances, a brute-force fewest-waypoint search).
"""

from __future__ import annotations

import dataclasses
import csv
import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from acoplan import Scenario
from acoplan import export
from acoplan.collision import scenario_model
from acoplan.geo import NoGeoFrame, frame_of
from acoplan.waypoints import acceptance_radii, reduce_waypoints, waypoints_from_points


def _two_peaks(geo=True, **vehicle):
    """2 km x 1 km: two 300 m hills on the line y = 500, a saddle between them."""
    d = {"name": "two-peaks", "world": {"size_m": [2000.0, 1000.0, 800.0], "cell_m": 100.0},
         "terrain": {"base_m": 0.0, "peaks": [
             {"x_m": 600.0, "y_m": 500.0, "h_m": 300.0, "sx_m": 200.0, "sy_m": 200.0},
             {"x_m": 1400.0, "y_m": 500.0, "h_m": 300.0, "sx_m": 200.0, "sy_m": 200.0}]},
         "mission": {"start_m": [100.0, 500.0, 90.0], "goal_m": [1900.0, 500.0, 90.0], "clearance_m": 50.0},
         "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0, **vehicle}}
    if geo:
        d["geo"] = {"origin_lat_deg": 46.5, "origin_lon_deg": 7.5}
    return Scenario.from_dict(d)


@pytest.fixture(scope="module")
def sc():
    return _two_peaks()


@pytest.fixture(scope="module")
def sc_local():
    return _two_peaks(geo=False)


@pytest.fixture(scope="module")
def ridge_track(sc):
    """Over both hills at 90 m above the ground, samples every 5 m (certified free: checked below)."""
    x = np.arange(100.0, 1900.0 + 1e-9, 5.0)
    y = np.full_like(x, 500.0)
    return np.column_stack([x, y, sc.terrain.height(x, y) + 90.0])


class ArcTrajectory:
    """A duck-typed trajectory: a horizontal circle of radius R at constant speed v (no trajopt)."""

    def __init__(self, R=300.0, v=10.0, z=400.0, centre=(1000.0, 500.0), turns=0.25, n=200):
        self.R, self.v, self.z, self.c = R, v, z, np.asarray(centre, dtype=float)
        self.w = v / R
        self.times_s = np.linspace(0.0, turns * 2 * math.pi / self.w, n)
        self.positions_m = self(self.times_s)
        self.velocities_mps = self(self.times_s, 1)
        self.accelerations_mps2 = self(self.times_s, 2)
        self.status, self.feasible, self.message = "success", True, "synthetic arc"

    def __call__(self, t, derivative=0):
        t = np.asarray(t, dtype=float)
        a = self.w * t - math.pi / 2  # starts south of the centre, moving east (counter-clockwise)
        R, w = self.R, self.w
        if derivative == 0:
            return np.column_stack([self.c[0] + R * np.cos(a), self.c[1] + R * np.sin(a), np.full_like(a, self.z)])
        if derivative == 1:
            return np.column_stack([-R * w * np.sin(a), R * w * np.cos(a), np.zeros_like(a)])
        return np.column_stack([-R * w * w * np.cos(a), -R * w * w * np.sin(a), np.zeros_like(a)])


def _seg_dist(p, a, b):
    """Exact distance of points p (K, 3) from the segment a-b (written apart from the module's)."""
    ab = b - a
    L2 = float(ab @ ab)
    out = []
    for q in p:
        t = 0.0 if L2 == 0 else min(1.0, max(0.0, float((q - a) @ ab) / L2))
        out.append(float(np.linalg.norm(q - (a + t * ab))))
    return np.array(out)


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    return head, {h: np.array([float(r[i]) if r[i] else np.nan for r in rows[1:]]) for i, h in enumerate(head)}


# -- waypoints ------------------------------------------------------------------------------------

def test_fewest_waypoints_match_a_brute_force_search(sc):
    """Free space (400 m above a flat corner of the world): the count equals an exhaustive search's."""
    s = np.linspace(0.0, 1.0, 41)
    P = np.column_stack([100 + 1700 * s, 500 + 60 * np.sin(3 * math.pi * s), np.full_like(s, 700.0)])
    tol = 8.0
    wp = reduce_waypoints(sc, P, tolerance_m=tol, max_candidates=400)
    assert wp.certified and wp.status == "success"
    n = len(P)
    ok = np.zeros((n, n), dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            ok[i, j] = j == i + 1 or _seg_dist(P[i + 1:j], P[i], P[j]).max() <= tol
    # fewest edges 0 -> n-1 by dynamic programming over the DAG
    best = np.full(n, 10 ** 9)
    best[0] = 0
    for j in range(1, n):
        best[j] = min(best[i] + 1 for i in range(j) if ok[i, j])
    assert wp.count == best[-1] + 1
    assert wp.count < n  # a reduction happened
    np.testing.assert_array_equal(wp.positions_m[0], P[0])
    np.testing.assert_array_equal(wp.positions_m[-1], P[-1])
    # the reported deviation is the true one, within the tolerance
    dev = [_seg_dist(P[i + 1:j], P[i], P[j]).max() if j > i + 1 else 0.0
           for i, j in zip(wp.sample_index[:-1], wp.sample_index[1:])]
    assert max(dev) <= tol
    assert wp.max_deviation_m == pytest.approx(max(dev), abs=1e-9)


def test_tolerance_trades_waypoints_for_deviation(sc, ridge_track):
    fine = reduce_waypoints(sc, ridge_track, tolerance_m=2.0)
    coarse = reduce_waypoints(sc, ridge_track, tolerance_m=20.0)
    assert fine.certified and coarse.certified
    assert fine.count > coarse.count >= 3
    assert fine.max_deviation_m <= 2.0 and coarse.max_deviation_m <= 20.0
    assert coarse.max_deviation_m > 2.0


def test_legs_through_the_terrain_are_refused(sc, ridge_track):
    """A tolerance that allows any chord: only the certified segment test keeps the legs free."""
    model = scenario_model(sc)
    assert model.path_free(ridge_track).all()
    assert not model.segments_free(ridge_track[:1], ridge_track[-1:])[0]  # the straight line hits the hills
    wp = reduce_waypoints(sc, ridge_track, tolerance_m=5000.0)
    assert wp.certified and wp.count > 2
    assert model.path_free(wp.positions_m).all()
    assert wp.check.collision_free and wp.check.min_clearance_m >= sc.clearance_m - 1e-6
    assert wp.info["legs_refused"] > 0


def test_the_ceiling_refuses_legs_over_the_saddle(ridge_track):
    """max_agl_m = 150: the track (90 m above ground) is under it, a chord over the saddle is not."""
    free = _two_peaks()
    capped = _two_peaks(max_agl_m=150.0)
    a = reduce_waypoints(free, ridge_track, tolerance_m=5000.0)
    b = reduce_waypoints(capped, ridge_track, tolerance_m=5000.0)
    assert a.certified and b.certified
    assert b.count > a.count
    # independently: every leg of the capped mission stays under the ceiling (dense samples)
    for p, q in zip(b.positions_m[:-1], b.positions_m[1:]):
        t = np.linspace(0.0, 1.0, 400)[:, None]
        pts = p + t * (q - p)
        assert (pts[:, 2] - capped.terrain.height(pts[:, 0], pts[:, 1])).max() <= 150.0 + 1e-6
    # ... and the free one's do not all (the ceiling made the difference)
    over = []
    for p, q in zip(a.positions_m[:-1], a.positions_m[1:]):
        t = np.linspace(0.0, 1.0, 400)[:, None]
        pts = p + t * (q - p)
        over.append((pts[:, 2] - free.terrain.height(pts[:, 0], pts[:, 1])).max())
    assert max(over) > 150.0


def test_acceptance_radius_formula():
    # a 90 degree turn with R = 200 m: R tan(45 deg) = 200 m; the ends get the floor
    r, ang = acceptance_radii([[0, 0, 0], [1000, 0, 0], [1000, 1000, 0]], 200.0, 10.0)
    np.testing.assert_allclose(ang, [0.0, math.pi / 2, 0.0], atol=1e-12)
    np.testing.assert_allclose(r, [10.0, 200.0, 10.0])
    # capped by half the shorter adjacent leg
    r, _ = acceptance_radii([[0, 0, 0], [1000, 0, 0], [1000, 100, 0]], 200.0, 10.0)
    assert r[1] == pytest.approx(50.0)
    # a 30 degree turn
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    r, _ = acceptance_radii([[0, 0, 0], [1000, 0, 0], [1000 + 1000 * c, 1000 * s, 0]], 200.0, 10.0)
    assert r[1] == pytest.approx(200.0 * math.tan(math.radians(15)))


def test_turn_offset_counts_the_acceptance_radius_written(sc):
    """A turn flown at radius R from an acceptance radius a starts |a - R tan(Δψ/2)| away from the tangent
    point, which ends it that times sin(Δψ) off the next leg: with a floor of 500 m the old figure,
    R (1 - cos(Δψ/2)) alone, said 0.57 m for turns cutting tens of metres (an outside sweep)."""
    c, s_ = math.cos(math.radians(20)), math.sin(math.radians(20))
    pts = [[1000.0, 1000.0, 900.0], [3000.0, 1000.0, 900.0], [3000.0 + 2000.0 * c, 1000.0 + 2000.0 * s_, 900.0]]
    tight = waypoints_from_points(sc, pts, turn_radius_m=200.0, min_acceptance_m=1.0)
    arc = 200.0 * (1.0 - math.cos(math.radians(10)))
    assert tight.acceptance_radius_m[1] == pytest.approx(200.0 * math.tan(math.radians(10)))
    assert tight.max_turn_offset_m == pytest.approx(arc)
    wide = waypoints_from_points(sc, pts, turn_radius_m=200.0, min_acceptance_m=500.0)
    assert wide.acceptance_radius_m[1] == pytest.approx(500.0)
    shift = (500.0 - 200.0 * math.tan(math.radians(10))) * math.sin(math.radians(20))
    assert wide.max_turn_offset_m == pytest.approx(arc + shift) and wide.max_turn_offset_m > 150.0


def test_bad_arguments_are_named(sc, ridge_track):
    with pytest.raises(ValueError, match="tolerance_m"):
        reduce_waypoints(sc, ridge_track, tolerance_m=0.0)
    with pytest.raises(TypeError, match="tolerance_m"):
        reduce_waypoints(sc, ridge_track, tolerance_m=True)
    with pytest.raises(ValueError, match="max_candidates"):
        reduce_waypoints(sc, ridge_track, max_candidates=1)
    with pytest.raises(ValueError, match="at least two"):
        reduce_waypoints(sc, ridge_track[:1])


# -- CSV and sidecar --------------------------------------------------------------------------------

def test_csv_of_a_path_in_a_world_without_a_frame(tmp_path, sc_local, ridge_track):
    out = export.write_csv(tmp_path / "path.csv", sc_local, ridge_track)
    head, cols = _read_csv(out)
    assert head == ["s_m", "x_m", "y_m", "z_m", "curvature_per_m", "heading_deg", "alt_amsl_m", "height_agl_m"]
    np.testing.assert_array_equal(np.column_stack([cols["x_m"], cols["y_m"], cols["z_m"]]), ridge_track)
    np.testing.assert_allclose(cols["height_agl_m"], 90.0, atol=1e-9)
    np.testing.assert_allclose(cols["heading_deg"], 90.0)  # due east: 90 degrees from north
    meta = json.loads((tmp_path / "path.json").read_text())
    assert meta["frame"]["geographic"] is None
    assert meta["scenario"]["sha256"] == export.scenario_digest(sc_local)
    assert [c["name"] for c in meta["columns"]] == head
    assert meta["limits"]["clearance_m"] == 50.0 and meta["limits"]["max_agl_m"] is None
    # lat/lon demanded without a frame: refused, nothing written
    with pytest.raises(NoGeoFrame, match="geographic frame"):
        export.write_csv(tmp_path / "geo.csv", sc_local, ridge_track, geo=True)
    assert not (tmp_path / "geo.csv").exists() and not (tmp_path / "geo.json").exists()


def test_csv_of_a_trajectory(tmp_path, sc):
    tr = ArcTrajectory()
    export.write_csv(tmp_path / "t.csv", sc, tr, limits={"v_max_mps": 20.0})
    head, cols = _read_csv(tmp_path / "t.csv")
    for c in ("t_s", "vx_mps", "ax_mps2", "speed_mps", "accel_mps2", "curvature_per_m", "heading_deg", "lat_deg",
              "lon_deg", "alt_amsl_m", "height_agl_m"):
        assert c in head
    np.testing.assert_array_equal(cols["t_s"], tr.times_s)
    np.testing.assert_allclose(cols["speed_mps"], 10.0, rtol=1e-12)
    np.testing.assert_allclose(cols["accel_mps2"], 10.0 ** 2 / 300.0, rtol=1e-12)
    np.testing.assert_allclose(cols["curvature_per_m"], 1.0 / 300.0, rtol=1e-9)
    # counter-clockwise from south of the centre: heading east (90) turning left to north (0 / 360)
    v = tr.velocities_mps
    want = np.mod(np.degrees(np.arctan2(v[:, 0], v[:, 1])), 360.0)
    np.testing.assert_allclose(cols["heading_deg"], want, atol=1e-9)
    assert cols["heading_deg"][0] == pytest.approx(90.0)
    # lat/lon: an independent pyproj conversion from the world's CRS
    from pyproj import Transformer

    fr = frame_of(sc)
    lon, lat = Transformer.from_crs(fr.crs, "EPSG:4326", always_xy=True).transform(
        tr.positions_m[:, 0] + fr.origin_x, tr.positions_m[:, 1] + fr.origin_y)
    np.testing.assert_allclose(cols["lat_deg"], lat, atol=1e-9)
    np.testing.assert_allclose(cols["lon_deg"], lon, atol=1e-9)
    meta = json.loads((tmp_path / "t.json").read_text())
    assert meta["trajectory"]["status"] == "success" and meta["limits"]["v_max_mps"] == 20.0
    units = {c["name"]: c["unit"] for c in meta["columns"]}
    assert units["t_s"] == "s" and units["ax_mps2"] == "m/s^2" and units["curvature_per_m"] == "1/m"
    assert meta["frame"]["geographic"]["origin_lat_deg"] == pytest.approx(46.5)


def test_scenario_digest_is_stable_and_sensitive():
    a, b = _two_peaks(), _two_peaks()
    assert export.scenario_digest(a) == export.scenario_digest(b)
    assert export.scenario_digest(_two_peaks(max_agl_m=150.0)) != export.scenario_digest(a)
    assert export.scenario_digest(a.replace(clearance_m=60.0)) != export.scenario_digest(a)


# -- GeoJSON, KML ---------------------------------------------------------------------------------------

def test_geojson(tmp_path, sc, ridge_track):
    wp = reduce_waypoints(sc, ridge_track)
    path = export.write_geojson(tmp_path / "m.geojson", sc, ridge_track, wp)
    doc = json.loads(path.read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc  # RFC 7946: no crs member
    line = [f for f in doc["features"] if f["geometry"]["type"] == "LineString"]
    points = [f for f in doc["features"] if f["geometry"]["type"] == "Point"]
    assert len(line) == 1 and len(points) == wp.count
    coords = np.array(line[0]["geometry"]["coordinates"])
    assert coords.shape == (len(ridge_track), 3)
    lla = frame_of(sc).to_lonlat_alt(ridge_track)
    np.testing.assert_allclose(coords[:, :2], lla[:, :2], atol=1e-9)  # [lon, lat]
    np.testing.assert_allclose(coords[:, 2], ridge_track[:, 2], atol=1e-3)
    assert 7.5 < coords[:, 0].min() and 46.5 < coords[:, 1].min()  # east and north of the origin
    pc = np.array([f["geometry"]["coordinates"] for f in points])
    want = frame_of(sc).to_lonlat_alt(wp.positions_m)
    np.testing.assert_allclose(pc[:, :2], want[:, :2], atol=1e-8)
    np.testing.assert_allclose(pc[:, 2], want[:, 2], atol=1e-3)  # (written to the millimetre)
    assert doc["bbox"][0] == pytest.approx(min(coords[:, 0].min(), pc[:, 0].min()))


def test_kml(tmp_path, sc, ridge_track):
    wp = reduce_waypoints(sc, ridge_track)
    root = ET.parse(export.write_kml(tmp_path / "m.kml", sc, ridge_track, wp)).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    modes = [e.text for e in root.iterfind(".//k:altitudeMode", ns)]
    assert modes and set(modes) == {"absolute"}
    line = root.find(".//k:LineString/k:coordinates", ns).text.split()
    assert len(line) == len(ridge_track)
    lon, lat, alt = map(float, line[10].split(","))
    want = frame_of(sc).to_lonlat_alt(ridge_track[10])
    assert (lon, lat) == pytest.approx(tuple(want[:2]), abs=1e-8) and alt == pytest.approx(want[2], abs=1e-3)
    assert len(root.findall(".//k:Point", ns)) == wp.count


# -- autopilot missions -------------------------------------------------------------------------------

def test_qgc_plan(tmp_path, sc, ridge_track):
    wp = reduce_waypoints(sc, ridge_track)
    path = export.write_qgc_plan(tmp_path / "m.plan", sc, wp)

    def no_nan(tok):
        raise AssertionError(f"non-JSON number {tok} in the .plan")

    doc = json.loads(path.read_text(), parse_constant=no_nan)
    m = doc["mission"]
    assert doc["fileType"] == "Plan" and m["version"] == 2 and m["cruiseSpeed"] == 20.0
    items = m["items"]
    nav = [it for it in items if it["command"] == 16]
    assert len(nav) == wp.count and [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    assert items[0]["command"] == 178 and items[0]["params"][1] == 20.0  # no vertical limits: cruise throughout
    assert len(items) == wp.count + 1
    lla = frame_of(sc).to_lonlat_alt(wp.positions_m)
    for it, (lon, lat, alt), r in zip(nav, lla, wp.acceptance_radius_m):
        assert it["command"] == 16 and it["frame"] == 0 and it["AltitudeMode"] == 2
        assert it["params"][4] == pytest.approx(lat, abs=1e-9) and it["params"][5] == pytest.approx(lon, abs=1e-9)
        assert it["params"][6] == pytest.approx(alt, abs=1e-3) and it["Altitude"] == it["params"][6]
        assert it["params"][1] == pytest.approx(r, abs=1e-3)
    home = m["plannedHomePosition"]
    assert home[:2] == pytest.approx([lla[0, 1], lla[0, 0]], abs=1e-9)
    assert home[2] == pytest.approx(float(sc.terrain.height(np.array([100.0]), np.array([500.0]))[0]), abs=1e-6)


def test_qgc_wpl(tmp_path, sc, ridge_track):
    wp = reduce_waypoints(sc, ridge_track)
    lines = export.write_qgc_wpl(tmp_path / "m.waypoints", sc, wp).read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [ln.split("\t") for ln in lines[1:]]
    assert all(len(r) == 12 for r in rows) and len(rows) == wp.count + 2  # home, speed, waypoints
    assert [int(r[0]) for r in rows] == list(range(len(rows)))
    assert rows[0][1] == "1" and rows[1][3] == "178"
    lla = frame_of(sc).to_lonlat_alt(wp.positions_m)
    got = np.array([[float(r[9]), float(r[8]), float(r[10])] for r in rows[2:]])
    np.testing.assert_allclose(got[:, :2], lla[:, :2], atol=1e-8)
    np.testing.assert_allclose(got[:, 2], lla[:, 2], atol=1e-3)


def test_missions_that_break_the_clearance_are_refused(tmp_path, sc):
    through = np.array([sc.start, sc.goal])  # the straight line: through both hills
    w = waypoints_from_points(sc, through)
    assert not w.certified and w.status == "not_free"
    # a dense track through the hills cannot be reduced to certified legs either
    dense = sc.start + np.linspace(0.0, 1.0, 200)[:, None] * (sc.goal - sc.start)
    r = reduce_waypoints(sc, dense)
    assert not r.certified and r.status == "not_certified" and "not certified free" in r.message
    with pytest.raises(export.ExportRefused):
        export.write_qgc_plan(tmp_path / "r.plan", sc, r)
    assert not (tmp_path / "r.plan").exists()
    for write, name in ((export.write_qgc_plan, "a.plan"), (export.write_qgc_wpl, "a.waypoints"),
                        (lambda p, s, x: export.write_geojson(p, s, None, x), "a.geojson"),
                        (lambda p, s, x: export.write_kml(p, s, None, x), "a.kml")):
        for given in (through, w):
            with pytest.raises(export.ExportRefused, match="not certified collision-free"):
                write(tmp_path / name, sc, given)
            assert not (tmp_path / name).exists()


def test_geographic_formats_refuse_without_a_frame(tmp_path, sc_local, ridge_track):
    wp = reduce_waypoints(sc_local, ridge_track)
    assert wp.certified
    calls = {"m.geojson": lambda p: export.write_geojson(p, sc_local, ridge_track, wp),
             "m.kml": lambda p: export.write_kml(p, sc_local, ridge_track),
             "m.plan": lambda p: export.write_qgc_plan(p, sc_local, wp),
             "m.waypoints": lambda p: export.write_qgc_wpl(p, sc_local, wp)}
    for name, call in calls.items():
        with pytest.raises(NoGeoFrame, match="needs a geographic frame .*origin_lat_deg"):
            call(tmp_path / name)
        assert not (tmp_path / name).exists()
    # the local formats still work
    assert export.write_csv(tmp_path / "ok.csv", sc_local, ridge_track).exists()


def test_legs_that_would_climb_or_sink_too_fast_are_slowed(tmp_path, ridge_track):
    """max_climb 3 m/s, max_sink 2 m/s at 20 m/s cruise: the steep legs get DO_CHANGE_SPEED items."""
    sc = _two_peaks(max_climb_mps=3.0, max_sink_mps=2.0)
    wp = reduce_waypoints(sc, ridge_track, tolerance_m=10.0)
    items = export.mission_items(sc, wp)
    # fly the mission as an autopilot would: a speed item sets the speed of the legs that follow
    speed, legs = None, []
    nav = []
    for it in items:
        if it["command"] == 178:
            speed = it["params"][1]
        else:
            if nav:
                legs.append(speed)
            nav.append(it)
    assert len(nav) == wp.count and len(legs) == wp.count - 1
    d = np.diff(wp.positions_m, axis=0)
    rate = np.array(legs) * d[:, 2] / np.linalg.norm(d, axis=1)
    assert rate.max() <= 3.0 + 1e-9 and rate.min() >= -2.0 - 1e-9
    # and read as the speed over the ground, as ArduPilot and PX4 fly DO_CHANGE_SPEED's ground speed
    rate = np.array(legs) * d[:, 2] / np.linalg.norm(d[:, :2], axis=1)
    assert rate.max() <= 3.0 + 1e-9 and rate.min() >= -2.0 - 1e-9
    assert max(legs) == 20.0 and min(legs) < 20.0  # only the steep legs were slowed
    assert sum(it["command"] == 178 for it in items) > 1
    # the .plan and the .waypoints carry the same items
    plan = export.to_qgc_plan(sc, wp)
    assert [it["command"] for it in plan["mission"]["items"]] == [it["command"] for it in items]
    rows = export.to_qgc_wpl(sc, wp).splitlines()[2:]
    assert [int(r.split("\t")[3]) for r in rows] == [it["command"] for it in items]


def test_acoplan_exports_without_trajopt():
    """acoplan never imports trajopt (nor Drake): the exports take a trajectory duck-typed."""
    import subprocess
    import sys

    code = ("import sys, acoplan.export, acoplan.waypoints; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('trajopt', 'pydrake')]; print(bad)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_geojson_across_the_antimeridian_is_cut_and_boxed_as_rfc_7946_says():
    """A world placed across 180 degrees: the track is a MultiLineString cut there (each part ending
    on the antimeridian), and the bbox's west edge lies east of its east edge (RFC 7946 3.1.9, 5.2),
    instead of a LineString jumping 360 degrees and a box around the whole globe."""
    d = _two_peaks(geo=False).to_dict()
    d["geo"] = {"origin_lat_deg": -45.0, "origin_lon_deg": 179.995}
    sc = Scenario.from_dict(d, source="antimeridian.toml")
    fr = frame_of(sc)
    xs = np.linspace(0.0, 2000.0, 41)
    path = np.column_stack([xs, np.full_like(xs, 500.0), np.full_like(xs, 900.0)])
    lon = fr.to_lonlat_alt(path)[:, 0]
    assert lon.min() < -179.99 and lon.max() > 179.99  # the track does cross
    doc = export.to_geojson(sc, path)
    g = doc["features"][0]["geometry"]
    assert g["type"] == "MultiLineString" and len(g["coordinates"]) == 2
    a, b = g["coordinates"]
    assert a[-1][0] == 180.0 and b[0][0] == -180.0 and a[-1][1:] == b[0][1:]
    assert all(c[0] > 0 for c in a) and all(c[0] < 0 for c in b)
    assert sum(len(p) for p in g["coordinates"]) == len(path) + 2
    west, south, _, east, north, _ = doc["bbox"]
    assert west > 179.99 and -180.0 < east < -179.97 and west > east and south < north
    # a track that does not cross stays one LineString with an ordinary box
    plain = export.to_geojson(sc, path[:5])
    assert plain["features"][0]["geometry"]["type"] == "LineString"
    assert plain["bbox"][0] <= plain["bbox"][3]


def test_the_turn_radius_is_the_tightest_the_vehicle_flies_at_cruise_speed(ridge_track):
    """Legs written at v_max turn at no less than v_max^2 / a_max (an outside sweep: turns computed at 50 m
    for legs at 60 m/s with a_max 0.2 m/s^2, which turn at 18 km)."""
    from acoplan.waypoints import cruise_turn_radius

    sc = _two_peaks()
    v = sc.vehicle
    assert cruise_turn_radius(v) == max(v.min_turn_radius_m, v.v_max_mps ** 2 / v.a_max_mps2)
    slow = dataclasses.replace(v, a_max_mps2=0.5)
    assert cruise_turn_radius(slow) == pytest.approx(v.v_max_mps ** 2 / 0.5)
    wp = reduce_waypoints(sc.replace(vehicle=slow), ridge_track, tolerance_m=10.0)
    assert wp.turn_radius_m == pytest.approx(v.v_max_mps ** 2 / 0.5)


def test_an_acceptance_radius_is_never_written_as_0(sc):
    """MAVLink reads an acceptance radius of 0 as the autopilot's default: a radius under 0.5 mm (a tiny
    tolerance) is written as 1 mm, not rounded to 0 (an outside sweep)."""
    pts = [[100.0, 100.0, 700.0], [1000.0, 150.0, 700.0], [1900.0, 300.0, 700.0]]  # above both hills
    wp = waypoints_from_points(sc, pts, turn_radius_m=200.0, min_acceptance_m=1e-4)  # the ends get the floor
    assert wp.certified, wp.message
    assert wp.acceptance_radius_m.min() < 5e-4
    radii = [it["params"][1] for it in export.mission_items(sc, wp) if it["command"] == 16]
    assert min(radii) == 0.001
